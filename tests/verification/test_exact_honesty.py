"""Honest numbers of the exact verifier (issue 10, item 4).

Support propositions (``b[s] > 0``, ``P(S) > 0``, ``b[s] <= 0``, ``P(S) >= 1``) are decided from
the structurally tracked support, not from floating-point values that underflow; merging never
joins beliefs with different labels and is reported when it joins beliefs that are not bitwise
equal. References are independent exact-rational (``fractions.Fraction``) computations.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from automata import labeler, parse
from automata.translator import translate
from toolkit.domains import tiger
from toolkit.model import POMDP
from toolkit.policy import as_controller
from toolkit.product import EpsilonMove, product
from verification.exact import explore, verify_exact

LISTEN = 0


def _tiger(formula: str, **kw):
    prod = product(tiger(), translate(formula))
    return verify_exact(prod, lambda b: LISTEN, compare_max=False, **kw)


def chain(p: float, q: float, b0: float = 1.0) -> POMDP:
    """One action, one observation: the belief is ``b_{t+1} = b_t T`` normalised, with
    ``T = [[p, 1 - p], [q, 1 - q]]``; ``b_t(s0) = L + (b0 - L) (p - q)^t``,
    ``L = q / (1 - p + q)``."""
    return POMDP.create(["s0", "s1"], ["go"], ["o"], [[[p, 1 - p], [q, 1 - q]]],
                        [[[1.0], [1.0]]], [[0.0, 0.0]], 0.9, [b0, 1 - b0])


def _integer_chain(model: POMDP) -> tuple[list[list[int]], list[int]]:
    """The model's stored doubles as exact integers: ``M = D T`` and ``u0 = D0 p0`` (the
    doubles are dyadic rationals, so a power of two clears every denominator)."""
    fr = [[Fraction(float(x)) for x in row] for row in np.asarray(model.T_dense()[0])]
    b0 = [Fraction(float(x)) for x in model.p0]
    D = max(x.denominator for row in fr for x in row)
    D0 = max(x.denominator for x in b0)
    return [[int(x * D) for x in row] for row in fr], [int(x * D0) for x in b0]


def exact_crossing(model: POMDP, c: Fraction, limit: int = 5000) -> int | None:
    """The first ``t`` with ``b_t(s0) <= c``, by exact integer arithmetic on the unnormalised
    filter ``u_{t+1} = u_t M`` (``b_t(s0) = u_t[0] / (u_t[0] + u_t[1])``); None within
    ``limit`` steps."""
    M, u = _integer_chain(model)
    for t in range(limit):
        if c.denominator * u[0] <= c.numerator * (u[0] + u[1]):
            return t
        u = [u[0] * M[0][0] + u[1] * M[1][0], u[0] * M[0][1] + u[1] * M[1][1]]
    return None


def exact_decreasing(model: POMDP) -> bool:
    """Whether ``b_t(s0)`` decreases for ever: ``b_{t+1} = f(b_t)`` with the increasing
    Moebius map ``f`` (its determinant ``M00 M11 - M01 M10`` is positive), so one step down
    means every step down."""
    M, u = _integer_chain(model)
    u1 = [u[0] * M[0][0] + u[1] * M[1][0], u[0] * M[0][1] + u[1] * M[1][1]]
    det = M[0][0] * M[1][1] - M[0][1] * M[1][0]
    return det > 0 and u1[0] * (u[0] + u[1]) < u[0] * (u1[0] + u1[1])


# -- (a) support propositions are decided from the support -----------------------------------------


@pytest.mark.parametrize(
    ("formula", "want"),
    [
        ('G (b["tiger-right"] > 0)', 1.0),  # the reproducer: was [0.5, 0.5]
        ('G (b["tiger-left"] > 0 & b["tiger-right"] > 0)', 1.0),
        ('G (P("tiger-right") > 0)', 1.0),
        ('G (3 * b["tiger-right"] > 0)', 1.0),
        ('F (b["tiger-right"] <= 0)', 0.0),  # "b[s] = 0" ever: never
        ('F !(b["tiger-left"] > 0)', 0.0),
        ('G (P("tiger-left") < 1)', 1.0),  # P(S) < 1 iff the support leaves S
        ('F (P("tiger-right") >= 1)', 0.0),
        ("G (entropy(b) > 0)", 1.0),  # entropy > 0 iff two states in the support
    ],
)
def test_tiger_support_propositions_hold_surely(formula: str, want: float) -> None:
    """Under always-listen both states stay in the support forever (the state never changes
    and every reading has positive probability in both states), so each formula has the
    value ``want``, although the belief of one state falls below the double range after
    about 430 consistent readings."""
    r = _tiger(formula)
    assert r.lower == r.upper == r.value
    assert abs(r.value - want) < 1e-12
    assert r.details["frontier"] == 0


def test_tiger_float_propositions_are_unchanged() -> None:
    """The same walk, a proposition about values: still the gambler's-ruin value (and G F of
    a value proposition still 0.5), so tracking the support does not change float labels."""
    r = _tiger('F (P("tiger-left") > 0.9)')
    assert abs(r.value - (0.5 + 0.5 * (0.15 / 0.85) ** 2)) < 1e-12 and r.lower == r.upper
    r = _tiger('G F (P("tiger-left") > 0.9)')
    assert abs(r.value - 0.5) < 1e-9 and r.lower == r.upper


def _three_states() -> POMDP:
    """Tiger with three doors: state a says "o0" with 0.85, b and c say "o1" with 0.85; the
    state never changes. Region bc = {b, c}."""
    Z = [[0.85, 0.15], [0.15, 0.85], [0.15, 0.85]]
    return POMDP.create(["a", "b", "c"], ["listen"], ["o0", "o1"], [np.eye(3)], [Z],
                        [[0.0, 0.0, 0.0]], 0.9, [0.5, 0.25, 0.25], regions={"bc": ["b", "c"]})


@pytest.mark.parametrize(
    ("formula", "want"),
    [
        ("G (P(bc) > 0)", 1.0),
        ("F (P(bc) <= 0)", 0.0),
        ("G (P(a) > 0) & G (P(b, c) > 0)", 1.0),
        ("G (P(bc) < 1)", 1.0),
        ("F (b[a] >= 1)", 0.0),
    ],
)
def test_support_propositions_over_a_region(formula: str, want: float) -> None:
    prod = product(_three_states(), translate(formula))
    r = verify_exact(prod, lambda b: 0, compare_max=False)
    assert r.lower == r.upper and r.details["frontier"] == 0
    assert abs(r.value - want) < 1e-12


def test_structural_support_survives_underflow_in_the_graph() -> None:
    """Every node of the always-listen graph has both states in its support (the BeliefGraph
    keeps them, with value 0 where the double underflowed), and the graph says how many
    beliefs have such entries."""
    prod = product(tiger(), translate('G (b["tiger-right"] > 0)'))
    g = explore(prod, as_controller(lambda b: LISTEN, prod))
    assert g.complete
    support = np.diff(g.beliefs.indptr)
    live = g.automaton_states >= 0
    assert (support[live] == 2).all()
    B = g.beliefs.toarray()
    assert g.flushed_nodes == int((B[live] == 0).any(axis=1).sum()) > 0


def test_labeler_takes_the_support() -> None:
    """The one support-aware entry point: ``labels(B, support=...)`` overrides exactly the
    support propositions; without a support mask, the labels are the float ones."""
    model = _three_states()
    f = parse("P(bc) > 0 & b[a] <= 0 & P(bc) >= 1 & P(bc) > 0.5 & 2 * b[b] + b[c] > 0")
    lab = labeler(f, model)
    B = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    support = np.array([[True, True, False], [True, True, False], [False, False, True]])
    plain = lab.labels(B)
    assert plain.tolist() == [[False, False, False, False, False],
                              [True, True, True, True, True],
                              [True, True, True, True, True]]
    got = lab.labels(B, support=support)
    assert got.tolist() == [[True, False, False, False, True],
                            [True, False, False, True, True],
                            [True, True, True, True, True]]
    # A margin makes "> 0" a value question again (b > margin): no override.
    robust = labeler(f, model, margin=1e-3)
    assert robust.labels(B, support=support).tolist() == robust.labels(B).tolist()


def test_unrepresentable_successors_become_frontier() -> None:
    """State R says "o1" with probability 1/2, L never does; the state never changes. Given L,
    b(R) halves with every "o0" until the double underflows; the observation "o1" keeps a
    positive (but unrepresentable) probability, so that node cannot be expanded honestly:
    it is frontier, reported, and the bounds contain the true value 1 of G (b[R] > 0) |
    F (b[R] > 0.9) (given R, "o1" comes surely and then b = (0, 1))."""
    model = POMDP.create(["L", "R"], ["listen"], ["o0", "o1"], [np.eye(2)],
                         [[[1.0, 0.0], [0.5, 0.5]]], [[0.0, 0.0]], 0.9, [0.5, 0.5])
    prod = product(model, translate("G (b[R] > 0) | F (b[R] > 0.9)"))
    r = verify_exact(prod, lambda b: 0, compare_max=False)
    assert r.details["underflow_frontier"] >= 1
    assert r.details["frontier"] >= r.details["underflow_frontier"]
    assert r.lower <= 1.0 <= r.upper and r.lower >= 0.5 - 1e-12
    assert any("underflow" in n for n in r.notes)


# -- (b) merging never changes a label ---------------------------------------------------------


CHAIN_CASES = [
    # (p, q, formula): the chain b_t = 0.5 + 0.5 * 0.98^t, and a dyadic one with
    # b_t = 0.5 + 0.5 * (31/32)^t (exact in binary).
    (0.99, 0.01, "G (b[s0] > 0.5 + 1e-11)"),  # the reproducer: was [1, 1]
    (0.99, 0.01, "G (b[s0] > 0.5 + 1e-10)"),
    (0.99, 0.01, "G (b[s0] > 0.5 + 1e-12)"),
    (0.99, 0.01, "G (b[s0] > 0.5 + 1e-13)"),
    (0.99, 0.01, "F G (b[s0] < 0.5 + 1e-12)"),
    (0.99, 0.01, "G F (b[s0] <= 0.5 + 1e-12)"),
    (1 - 2**-6, 2**-6, "G (b[s0] > 0.5 + 1e-11)"),
    (1 - 2**-6, 2**-6, "G (b[s0] > 0.5 + 1e-13)"),
    (1 - 2**-6, 2**-6, "F (b[s0] <= 0.5 + 1e-12)"),
    (1 - 2**-6, 2**-6, "G (b[s0] > 0.5 + 1e-6)"),
]


@pytest.mark.parametrize(("p", "q", "formula"), CHAIN_CASES)
def test_converging_chain_threshold_is_decided_by_the_crossing(p: float, q: float,
                                                               formula: str) -> None:
    """Exact reference: the belief decreases for ever and crosses ``c`` (exact integer
    arithmetic on the model's doubles), so ``G (b > c)`` fails (0) and ``F G (b < c)``,
    ``G F (b <= c)``, ``F (b <= c)`` hold (1). Before the fix, merging at relative 1e-12
    closed a loop above ``c`` and gave the opposite."""
    model = chain(p, q)
    c = Fraction(formula.split("0.5 + ")[1].rstrip(")")) + Fraction(1, 2)
    assert exact_decreasing(model)
    t = exact_crossing(model, c)
    assert t is not None and t > 0
    want = 0.0 if formula.startswith("G (") else 1.0
    r = verify_exact(product(model, translate(formula)), lambda b: 0, compare_max=False)
    assert r.lower == r.upper == want, (r.lower, r.upper)


def test_merging_reports_what_it_joined() -> None:
    """Tiger's rounding-noise copies (different orders of the same readings) are merged, and
    the result says how many were not bitwise equal and by how much they differed; with
    tolerance 0 nothing but identical beliefs is merged and nothing is reported."""
    r = _tiger('G F (P("tiger-left") > 0.9)')
    n, d = r.details["merged_inexact"], r.details["largest_merge_difference"]
    assert n > 0 and 0 < d <= r.parameters["tolerance"]
    assert any("merged within relative tolerance" in s for s in r.notes)
    r0 = _tiger('G F (P("tiger-left") > 0.9)', tolerance=0.0, max_nodes=20_000)
    assert r0.details["merged_inexact"] == 0 and r0.details["largest_merge_difference"] == 0
    assert not any("merged within" in s for s in r0.notes)


def test_default_tolerance_is_a_few_ulps() -> None:
    r = _tiger('G F (P("tiger-left") > 0.9)')
    assert r.parameters["tolerance"] <= 1e-14
    assert r.nodes < 2000  # rounding noise is still merged: the walk closes as before


# -- hypothesis: random dyadic chains against exact rationals -----------------------------------


dyadic = st.integers(0, 64).map(lambda k: k / 64)


def _closed_form_labels(p: Fraction, q: Fraction, b0: Fraction, c: Fraction
                        ) -> tuple[list[bool], bool]:
    """The labels ``[b_t(s0) > c]``: an exact prefix (rational iteration of the filter) and
    the constant label of the tail, from ``|b_t - L| = |b0 - L| |r|^t`` with ``r = p - q``."""
    r = p - q
    L = q / (1 - r)
    prefix = []
    b, bound = b0, abs(b0 - L)
    while bound >= abs(c - L) / 2:
        prefix.append(b > c)
        b = b * p + (1 - b) * q
        bound *= abs(r)
    return prefix, L > c


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(dyadic, st.one_of(st.integers(-62, 62), st.integers(48, 62)), dyadic, st.integers(1, 9),
       st.one_of(st.integers(6, 12), st.integers(11, 12)), st.booleans(),
       st.sampled_from(["G (b[s0] > {c})", "F G (b[s0] > {c})", "G F !(b[s0] > {c})",
                        "F !(b[s0] > {c})"]))
@example(q=2 / 64, k=55, b0=0.25, mant=1, ex=12, above=True, shape="G (b[s0] > {c})")
@example(q=2 / 64, k=55, b0=0.25, mant=1, ex=12, above=True, shape="G F !(b[s0] > {c})")
def test_random_chains_match_exact_labels(q: float, k: int, b0: float, mant: int, ex: int,
                                          above: bool, shape: str) -> None:
    """Chains with ``r = p - q = k/64`` (often close to 1: slow convergence), limits ``L``
    away from 0 and 1, and thresholds ``m 10^-e`` (``e`` in 6..12) above or below ``L``:
    close enough that merging at the old relative 1e-12 closed false loops, far enough
    from every belief that doubles decide every label (the rows are exact, the update is
    affine with slope ``r``, so the rounding error stays below ``4.4e-16 / (1 - |r|)``,
    at most ``1.4e-14``)."""
    p = q + k / 64
    assume(0 <= p <= 1)
    P, Q, B0 = Fraction(p), Fraction(q), Fraction(b0)
    r = P - Q
    L = Q / (1 - r)
    assume(Fraction(1, 16) <= L <= Fraction(15, 16))
    text = f"{float(L + (1 if above else -1) * Fraction(mant, 10**ex)):.17g}"
    c = Fraction(text)  # the threshold the formula says, exactly
    prefix, tail = _closed_form_labels(P, Q, B0, c)
    # Room for the floats: every prefix belief is 3e-14 away from c (the tail is |c - L| / 2
    # away), twice the bound on the rounding error.
    b = B0
    for _ in prefix:
        assume(abs(b - c) > Fraction(3, 10**14))
        b = b * P + (1 - b) * Q
    labels = [*prefix, tail]
    truth = {
        "G (b[s0] > {c})": all(labels),
        "F G (b[s0] > {c})": tail,
        "G F !(b[s0] > {c})": not tail,
        "F !(b[s0] > {c})": not all(labels),
    }[shape]
    formula = shape.format(c=text)
    res = verify_exact(product(chain(p, q, b0), translate(formula)), lambda b: 0,
                       compare_max=False, max_nodes=20_000)
    assert res.lower == res.upper == float(truth), (formula, res.lower, res.upper)


@st.composite
def support_chains(draw):
    """Three states, one action, one observation; transition rows of weights 0, 1, 2 (many
    zeros). A transient part leaks at least a fifth of its mass per step, so its beliefs
    fall below the double range within a few thousand steps."""
    rows = []
    for _ in range(3):
        w = draw(st.lists(st.sampled_from([0, 0, 1, 2]), min_size=3, max_size=3))
        assume(sum(w) > 0)
        rows.append([Fraction(x, sum(w)) for x in w])
    b0 = draw(st.lists(st.integers(0, 3), min_size=3, max_size=3))
    assume(sum(b0) > 0)
    return rows, [Fraction(x, sum(b0)) for x in b0]


def _exact_supports(rows, b0) -> tuple[list[frozenset[int]], int]:
    """Supports of ``b_t`` by exact rational iteration until one repeats: the sequence is
    then periodic (the support of ``b T`` is a function of the support of ``b``). Returns
    the sequence up to the repeat and the index where the cycle starts."""
    b = list(b0)
    seen: dict[frozenset[int], int] = {}
    seq: list[frozenset[int]] = []
    while True:
        s = frozenset(i for i, x in enumerate(b) if x > 0)
        if s in seen:
            return seq, seen[s]
        seen[s] = len(seq)
        seq.append(s)
        nxt = [sum(b[i] * rows[i][j] for i in range(3)) for j in range(3)]
        tot = sum(nxt)
        b = [x / tot for x in nxt]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(support_chains(), st.integers(0, 2), st.sampled_from(
    ["G (b[{s}] > 0)", "F (b[{s}] <= 0)", "G F (P({s}, {t}) > 0)", "F G (P({s}, {t}) < 1)"]))
@example(chain_data=([[Fraction(0), Fraction(1, 2), Fraction(1, 2)], [Fraction(0), Fraction(1),
                       Fraction(0)], [Fraction(1), Fraction(0), Fraction(0)]],
                     [Fraction(1, 2), Fraction(0), Fraction(1, 2)]), s=0, shape="G (b[{s}] > 0)")
def test_random_chains_support_labels_match_exact(chain_data, s: int, shape: str) -> None:
    """Exploration ends where the doubles do (values converge and merge, or flush to 0);
    the support labels must be those of the exact rational beliefs all along."""
    rows, b0 = chain_data
    t = (s + 1) % 3
    seq, start = _exact_supports(rows, b0)
    atom = {
        "G (b[{s}] > 0)": lambda S: s in S,
        "F (b[{s}] <= 0)": lambda S: s not in S,
        "G F (P({s}, {t}) > 0)": lambda S: bool(S & {s, t}),
        "F G (P({s}, {t}) < 1)": lambda S: not S <= {s, t},
    }[shape]
    labels, cycle = [atom(S) for S in seq], [atom(S) for S in seq[start:]]
    truth = {
        "G (b[{s}] > 0)": all(labels),
        "F (b[{s}] <= 0)": any(labels),
        "G F (P({s}, {t}) > 0)": any(cycle),
        "F G (P({s}, {t}) < 1)": all(cycle),
    }[shape]
    model = POMDP.create(3, 1, 1, [[[float(x) for x in row] for row in rows]],
                         [[[1.0]] * 3], [[0.0] * 3], 0.9, [float(x) for x in b0])
    formula = shape.format(s=s, t=t)
    res = verify_exact(product(model, translate(formula)), lambda b: 0, compare_max=False,
                       max_nodes=20_000)
    assert res.lower == res.upper == float(truth), (rows, b0, formula, res.lower, res.upper)


# -- parameters -----------------------------------------------------------------------------------


class _OwnJumps:
    """A policy that chooses its own epsilon-moves (like a learned one): listen, and jump
    whenever an epsilon-edge leaves the current automaton state."""

    def __init__(self, prod) -> None:
        self.prod = prod

    def act(self, b, q):
        eps = self.prod.epsilon_actions_at(q)
        if eps:
            return EpsilonMove(self.prod.epsilon_actions[eps[0] - self.prod.n_model_actions][1])
        return LISTEN


def test_epsilon_parameter_says_who_chooses_the_jumps() -> None:
    prod = product(tiger(), translate('F G (P("tiger-left") > 0.9)'))
    assert prod.epsilon_actions  # the formula has jumps to choose
    own = verify_exact(prod, _OwnJumps(prod), compare_max=False, max_nodes=2000)
    assert own.details["graph"] == "chain" and own.parameters["epsilon"] == "policy"
    ver = verify_exact(prod, lambda b: LISTEN, compare_max=False, max_nodes=2000)
    assert ver.details["graph"].startswith("mdp") and ver.parameters["epsilon"] == "optimal"
    never = verify_exact(prod, lambda b: LISTEN, epsilon="never", compare_max=False,
                         max_nodes=2000)
    assert never.parameters["epsilon"] == "never"
    assert math.isfinite(own.value)


# -- the structural update equals the plain one where nothing underflows -------------------------


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_structural_update_agrees_with_the_vectorised_one(seed: int) -> None:
    """The kernel's structural update (support propagated through the patterns of T and Z,
    tiny values flushed) gives the same successors as its plain one on beliefs whose values
    are far from underflow, and keeps a state whose value is an explicit zero in the support
    of its successors."""
    import scipy.sparse as sp

    from tests.conftest import random_model
    from toolkit.belief import BayesAction, _csr, _sparse_successors, sparse_successors

    rng = np.random.default_rng(seed)
    model = random_model(rng, 7, 2, 3, zeros=0.5)
    B = rng.random((6, 7)) * (rng.random((6, 7)) < 0.6)
    B[:, 0] += 0.1
    B /= B.sum(axis=1, keepdims=True)
    rows = np.arange(6)
    for a in range(model.n_actions):
        act = BayesAction(model.T[a], model.Z[a])
        fast = _sparse_successors(_csr(B, 7), act, rows, False)
        slow = _sparse_successors(_csr(B, 7), act, rows, True)
        assert not slow.lost.size
        np.testing.assert_array_equal(slow.start, fast.start)  # the same successors per row
        for got, want in zip(slow, fast, strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-14, atol=0)
        # A structural entry with value 0: same values, the state stays in the support.
        Bz = sp.csr_array(B)
        Bz.data[Bz.indptr[0]] = 0.0  # row 0 keeps its first state with value 0
        Bz.data[Bz.indptr[0]:Bz.indptr[1]] /= Bz.data[Bz.indptr[0]:Bz.indptr[1]].sum()
        u = sparse_successors(Bz, act)
        s0 = int(Bz.indices[Bz.indptr[0]])
        reach = set(np.flatnonzero(np.asarray(model.T_dense()[a])[s0] > 0).tolist())
        seen = set()
        for j in range(u.start[0], u.start[1]):
            seen |= set(u.cols[u.ptr[j]:u.ptr[j + 1]].tolist())
        assert reach & set(np.flatnonzero(np.asarray(model.Z[a]).sum(axis=1) > 0)) <= seen
