"""``min``/``max`` relations: the same expressions as sympy's ``Min``/``Max``, evaluated on
beliefs as a brute-force numpy computation says, printed and read back to equal formulas, and
with hundreds of arguments (timings are in ``benchmarks/relation_scaling.py``, not here)."""

from __future__ import annotations

import numpy as np
import pytest
import sympy
from automata_strategies import expressions, numbers
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from automata import Rel, atoms, belief, labeler, parse, substitute, to_latex, to_text
from automata.propositions import min_max
from automata.simplex import restrict_to_simplex
from automata.translator import translate
from toolkit.model import POMDP

N_STATES = 8
_settings = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _model(n: int) -> POMDP:
    states = [f"s{i}" for i in range(n)]
    return POMDP.create(states, ["stay"], ["o"], np.eye(n)[None, :, :], np.ones((n, 1)),
                        np.zeros(n), 0.95, regions={"low": states[: n // 2]})


MODEL = _model(N_STATES)


def _beliefs(n: int, rng: np.random.Generator, count: int = 60) -> np.ndarray:
    """Random beliefs, with vertices, a uniform belief and ties between entries."""
    B = rng.dirichlet(np.full(n, 0.5), size=count)
    B[:n] = np.eye(n)
    B[n] = 1.0 / n
    B[n + 1, :] = 0.0
    B[n + 1, :2] = 0.5
    return B


# -- an independent model of min/max trees: text and numpy values ---------------------------
#
# A tree is ("b", i) for b[s_i], ("c", k) for the number k/100, or (func, [children]).

_leaves = st.one_of(
    st.integers(0, N_STATES - 1).map(lambda i: ("b", i)),
    st.integers(-150, 150).map(lambda k: ("c", k)),
)
trees = st.recursive(
    _leaves,
    lambda kids: st.tuples(st.sampled_from(["max", "min"]), st.lists(kids, min_size=1,
                                                                      max_size=5)),
    max_leaves=14,
)


def _number(k: int) -> str:
    return ("-" if k < 0 else "") + f"{abs(k) // 100}.{abs(k) % 100:02d}"


def _text(t: tuple) -> str:
    kind, x = t
    if kind == "b":
        return f"b[s{x}]"
    if kind == "c":
        return _number(x)
    return f"{kind}(" + ", ".join(_text(c) for c in x) + ")"


def _value(t: tuple, B: np.ndarray) -> np.ndarray:
    kind, x = t
    if kind == "b":
        return B[:, x]
    if kind == "c":
        return np.full(B.shape[0], x / 100)
    stacked = np.stack([_value(c, B) for c in x])
    return stacked.max(axis=0) if kind == "max" else stacked.min(axis=0)


def _compare(lhs: np.ndarray, op: str, rhs: float) -> np.ndarray:
    return {"<": lhs < rhs, "<=": lhs <= rhs, ">": lhs > rhs, ">=": lhs >= rhs}[op]


def _check_labels(phi: Rel, value: np.ndarray, op: str, rhs: float, B: np.ndarray) -> None:
    """The labeler agrees with the brute force wherever rounding cannot matter."""
    got = labeler([phi], MODEL if B.shape[1] == N_STATES else _model(B.shape[1])).labels(B)
    want = _compare(value, op, rhs)
    clear = np.abs(value - rhs) > 1e-9
    assert (got[clear, 0] == want[clear]).all()


# -- sympy's expression, built without pairwise comparisons ---------------------------------


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(expressions, numbers), min_size=1, max_size=7),
       st.sampled_from([sympy.Min, sympy.Max]), st.booleans())
def test_min_max_builds_what_sympy_builds(xs, cls, nest) -> None:
    if nest and len(xs) > 2:  # a Max inside a Min (or the reverse) takes sympy's collapse step
        other = sympy.Max if cls is sympy.Min else sympy.Min
        xs = [other(*xs[:2]), *xs[2:]]
    want = cls(*xs)
    got = min_max(cls, xs)
    assert got == want
    assert type(got) is type(want) and got.args == want.args


@pytest.mark.parametrize("cls", [sympy.Min, sympy.Max])
def test_min_max_keeps_sympys_simplifications(cls) -> None:
    a, c = belief("a"), belief("c")
    half = sympy.Rational(1, 2)
    cases = [[a], [a, a, c], [a, cls(c, half)], [a, sympy.Integer(-1)], [a, a + 1], [a, 2 * a],
             [a, sympy.Min(a, c)], [a, sympy.Max(a, c)], [half, sympy.Integer(3), a]]
    for xs in cases:
        assert min_max(cls, xs) == cls(*xs), xs


# -- evaluation on beliefs against brute force ------------------------------------------------


@_settings
@given(trees, st.sampled_from(["<", "<=", ">", ">="]), st.integers(-50, 150),
       st.integers(0, 2**32 - 1))
def test_relations_evaluate_as_numpy_says(tree, op, k, seed) -> None:
    phi = parse(f"{_text(tree)} {op} {_number(k)}")
    B = _beliefs(N_STATES, np.random.default_rng(seed))
    _check_labels(phi, _value(tree, B), op, k / 100, B)


@_settings
@given(trees, st.integers(1, 3), st.integers(-100, 100), st.integers(0, 2**32 - 1))
def test_min_max_inside_arithmetic(tree, a, k, seed) -> None:
    phi = parse(f"{a}*{_text(tree)} - {_number(k)} > 0")
    B = _beliefs(N_STATES, np.random.default_rng(seed))
    _check_labels(phi, a * _value(tree, B) - k / 100, ">", 0.0, B)


@pytest.mark.parametrize(
    ("text", "printed", "value"),
    [
        ("max(b[s0]) > 0.5", "b[s0] > 0.5", lambda B: B[:, 0]),
        ("max(b[s0], b[s0], b[s1], b[s0]) > 0.5", "max(b[s0], b[s1]) > 0.5",
         lambda B: np.maximum(B[:, 0], B[:, 1])),
        ("max(b[s0], max(b[s1], b[s2])) > 0.5", "max(b[s0], b[s1], b[s2]) > 0.5",
         lambda B: B[:, :3].max(axis=1)),
        ("max(b[s0], 0.5) > 0.6", "max(0.5, b[s0]) > 0.6", lambda B: np.maximum(B[:, 0], 0.5)),
        ("max(b[s0], -1) > 0.5", "b[s0] > 0.5", lambda B: B[:, 0]),  # beliefs are >= 0
        ("min(b[s1], b[s0], 0.25) <= 0.2", "min(0.25, b[s0], b[s1]) <= 0.2",
         lambda B: np.minimum(np.minimum(B[:, 0], B[:, 1]), 0.25)),
        ("2*max(b[s0], b[s1]) - 0.1 > 0", "2*max(b[s0], b[s1]) - 0.1 > 0",
         lambda B: 2 * np.maximum(B[:, 0], B[:, 1]) - 0.1),
        ("-max(b[s0], b[s1]) < -0.5", "-max(b[s0], b[s1]) < -0.5",
         lambda B: -np.maximum(B[:, 0], B[:, 1])),
        ("max(min(b[s0], b[s1]), b[s0]) > 0.3", "b[s0] > 0.3", lambda B: B[:, 0]),
        ("max(P(low), b[s7], min(b[s0], b[s7])) > 0.3", "max(b[s7], P(low)) > 0.3",
         lambda B: np.maximum(B[:, :4].sum(axis=1), B[:, 7])),
    ],
)
def test_special_shapes_parse_print_and_evaluate(text, printed, value) -> None:
    phi = parse(text)
    assert to_text(phi) == printed
    assert parse(printed) == phi
    assert isinstance(phi, Rel)
    B = _beliefs(N_STATES, np.random.default_rng(0))
    threshold = float(phi.rhs)
    _check_labels(phi, value(B), phi.op, threshold, B)


def test_parsed_relations_equal_the_ones_built_with_sympy() -> None:
    b = [belief(f"s{i}") for i in range(3)]
    assert parse("max(b[s2], b[s0], b[s1]) > 0.5") == Rel(sympy.Max(*b), ">", sympy.Rational(1, 2))
    assert parse("min(b[s0], 0.3) < 0.2") == Rel(sympy.Min(b[0], sympy.Rational(3, 10)), "<",
                                                sympy.Rational(1, 5))


# -- round trips --------------------------------------------------------------------------------


@_settings
@given(trees, st.data())
def test_text_round_trip_and_argument_order(tree, data) -> None:
    phi = parse(f"{_text(tree)} > 0.3")
    again = parse(to_text(phi))
    assert again == phi and hash(again) == hash(phi)
    assert to_text(again) == to_text(phi)
    assert to_latex(phi)
    if tree[0] in ("max", "min"):  # min and max are commutative: argument order is not kept
        shuffled = (tree[0], data.draw(st.permutations(tree[1])))
        assert parse(f"{_text(shuffled)} > 0.3") == phi


# -- many arguments ---------------------------------------------------------------------------


@pytest.mark.parametrize("n", [256, 1024])
@pytest.mark.parametrize(("func", "op", "threshold"), [("max", ">", 0.9), ("min", "<", 0.0005)])
def test_hundreds_of_arguments(n, func, op, threshold) -> None:
    bs = [f"b[s{i}]" for i in range(n)]
    rng = np.random.default_rng(n)
    text = f"{func}({', '.join(rng.permutation(bs))}) {op} {threshold}"
    phi = parse(text)
    assert isinstance(phi, Rel) and isinstance(phi.lhs, sympy.Min | sympy.Max)
    assert set(phi.lhs.args) == {belief(f"s{i}") for i in range(n)}
    assert parse(to_text(phi)) == phi == parse(text)
    B = _beliefs(n, rng, count=n + 200)
    B[-100:] = 1.0 / n  # min above 0.0005 for n = 256, below it for n = 1024
    B[-50:, 0] += 0.95
    B[-50:] /= B[-50:].sum(axis=1, keepdims=True)  # max > 0.9
    values = B.max(axis=1) if func == "max" else B.min(axis=1)
    _check_labels(phi, values, op, threshold, B)


def test_many_arguments_with_a_number_and_a_nested_min() -> None:
    n = 256
    inner = "min(b[s0], b[s1])"
    text = f"max({inner}, {', '.join(f'b[s{i}]' for i in range(2, n))}, 0.004) > 0.0045"
    phi = parse(text)
    assert len(phi.lhs.args) == n  # the number and the min are kept: neither is dominated
    assert parse(to_text(phi)) == phi
    B = _beliefs(n, np.random.default_rng(1), count=400)
    B[-100:] = 1.0 / n
    values = np.maximum(np.maximum(np.minimum(B[:, 0], B[:, 1]), B[:, 2:].max(axis=1)), 0.004)
    _check_labels(phi, values, ">", 0.0045, B)


# -- linearity: max is not linear, so the simplex check leaves it alone -----------------------


def test_simplex_treats_max_as_nonlinear() -> None:
    phi = parse("G (max(b[s0], b[s1]) > 0.9 | P(low) < 0.2)")
    auto = translate(phi)
    _, report = restrict_to_simplex(auto, MODEL)
    names = [str(a) for a in auto.aps]
    assert report.nonlinear_aps == (names.index("max(b[s0], b[s1]) > 0.9"),)
    assert set(atoms(phi)) == set(auto.aps)


def test_substitution_and_complement_keep_the_relation() -> None:
    n = 256
    confident = parse(f"max({', '.join(f'b[s{i}]' for i in range(n))}) > 0.9")
    low = parse("P(low) > 0.5")
    phi = substitute(parse("G (safe -> F done)"), {"safe": confident, "done": low})
    assert confident in atoms(phi)
    assert phi == parse(f"G ({to_text(confident)} -> F (P(low) > 0.5))")
    assert confident.complement() == parse(to_text(confident).replace(">", "<="))
