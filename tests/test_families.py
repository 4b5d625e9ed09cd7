"""The scaling families of ``automata.families``: they parse, use the documented propositions,
and mean what their definitions say on lasso words (checked against the reference evaluator
``automata.semantics.evaluate`` with conditions written here independently); where Spot is
installed, each family is equivalent to Spot's ``genltl`` pattern of the same name."""

from __future__ import annotations

import doctest
import re
from collections.abc import Callable

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import automata.families as families
from automata import atoms, evaluate, parse
from automata.families import FAMILIES, family, ms_example, sejk_f
from toolkit.errors import FormulaError, IltlError

# Number of distinct propositions of each family for size n: written from the definitions,
# not from the code. A new family must get an entry here.
PROPS: dict[str, Callable[[int], int]] = {
    "and-f": lambda n: n,
    "or-g": lambda n: n,
    "and-fg": lambda n: n,
    "or-fg": lambda n: n,
    "and-gf": lambda n: n,
    "or-gf": lambda n: n,
    "gh-q": lambda n: n + 1,
    "gh-r": lambda n: n + 1,
    "u-left": lambda n: n,
    "u-right": lambda n: n,
    "r-left": lambda n: n,
    "r-right": lambda n: n,
    "gf-implies": lambda n: n + 1,
    "gf-equiv": lambda n: n + 1,
    "gf-implies-xn": lambda n: 1,
    "gf-equiv-xn": lambda n: 1,
    "go-theta": lambda n: n + 2,
    "ccj-alpha": lambda n: 2 * n,
    "ccj-beta": lambda n: 2,
    "ccj-beta-prime": lambda n: 2,
    "ms-phi-h": lambda n: 2,
    "ms-phi-r": lambda n: 2 * n + 2,
    "ms-phi-s": lambda n: 2 * n + 2,
    "ms-example": lambda n: 2 * n,
    "fxg-or": lambda n: n + 1,
    "gxf-and": lambda n: n + 1,
    "tv-f1": lambda n: 2,
    "tv-f2": lambda n: 2,
    "tv-g1": lambda n: 2,
    "tv-g2": lambda n: 2,
    "tv-uu": lambda n: n + 1,
    "sejk-f": lambda n: n + 2,
    "sejk-j": lambda n: 2 * n,
    "sejk-k": lambda n: 2 * n,
    "kv-psi": lambda n: 4,
    "kr-n": lambda n: 2 * n + 2,
    "rv-counter": lambda n: 2,
    "rv-counter-linear": lambda n: 2,
    "rv-counter-carry": lambda n: 3,
    "rv-counter-carry-linear": lambda n: 3,
    "pps-arbiter-standard": lambda n: 2 * n,
    "pps-arbiter-strict": lambda n: 2 * n,
}

Word = tuple[list[frozenset[str]], list[frozenset[str]]]


def test_every_family_has_an_expected_proposition_count() -> None:
    assert set(FAMILIES) == set(PROPS)
    assert len(FAMILIES) >= 40


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_family_parses_with_propositions_in_order(name: str) -> None:
    for n in range(1, 7):
        text = family(name, n)
        assert text == FAMILIES[name](n) == family(name, n)  # pure
        phi = parse(text)
        names = [str(a) for a in atoms(phi)]
        assert names == [f"p{i}" for i in range(PROPS[name](n))], (name, n, text)
        # only the operators the module promises (Spot reads the same text)
        assert re.fullmatch(r"(?:p\d+|[ !&|()XFGURWM]|->|<->)+", text), text


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_family_grows_with_n(name: str) -> None:
    sizes = [len(family(name, n)) for n in range(1, 7)]
    assert sizes == sorted(sizes) and sizes[0] < sizes[-1], sizes


@pytest.mark.parametrize("bad", ["", "and_gf", "AND-GF", "and-gf ", "sejk-patterns"])
def test_unknown_family_is_one_line(bad: str) -> None:
    with pytest.raises(FormulaError) as e:
        family(bad, 2)
    assert isinstance(e.value, IltlError) and isinstance(e.value, ValueError)
    assert "\n" not in str(e.value) and repr(bad) in str(e.value)
    assert "and-gf" in str(e.value)  # the known names are listed


@pytest.mark.parametrize("n", [0, -1, -100])
def test_size_below_one_is_refused(n: int) -> None:
    with pytest.raises(FormulaError, match=r"needs n >= 1, got -?\d+$"):
        family("and-gf", n)


@pytest.mark.parametrize("n", [True, 2.0, "2", None])
def test_size_must_be_an_integer(n: object) -> None:
    with pytest.raises(FormulaError, match="integer"):
        family("or-gf", n)  # type: ignore[arg-type]


def test_two_argument_families() -> None:
    assert family("sejk-f", 2) == sejk_f(2, 2)
    assert family("ms-example", 3) == ms_example(3, 3)
    assert [str(a) for a in atoms(parse(sejk_f(0, 3)))] == ["p0", "p1"]
    assert [str(a) for a in atoms(parse(ms_example(1, 4)))] == [f"p{i}" for i in range(5)]
    with pytest.raises(FormulaError):
        sejk_f(-1, 0)
    with pytest.raises(FormulaError):
        ms_example(0, 2)


def test_families_is_read_only() -> None:
    with pytest.raises(TypeError):
        FAMILIES["mine"] = lambda n: "p0"  # type: ignore[index]


def test_docstring_examples() -> None:
    result = doctest.testmod(families, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 40
    assert result.failed == 0


def test_some_formulas_exactly() -> None:
    assert family("and-gf", 2) == "G F p0 & G F p1"
    assert family("gh-r", 1) == "G F p0 | F G p1"
    assert family("u-left", 1) == "p0"
    assert family("r-right", 4) == "p0 R (p1 R (p2 R p3))"
    assert family("go-theta", 1) == "!(G F p0 -> G (p1 -> F p2))"


# -- meaning on lasso words ------------------------------------------------------------------


def lassos(k: int, max_prefix: int = 3, max_loop: int = 4) -> st.SearchStrategy[Word]:
    letter = st.frozensets(st.sampled_from([f"p{i}" for i in range(k)]))
    return st.tuples(st.lists(letter, max_size=max_prefix),
                     st.lists(letter, min_size=1, max_size=max_loop))


def at(w: Word, t: int) -> frozenset[str]:
    """The letter at absolute time ``t`` of ``prefix loop loop ...``."""
    prefix, loop = w
    return prefix[t] if t < len(prefix) else loop[(t - len(prefix)) % len(loop)]


def positions(w: Word) -> range:
    """Times whose suffixes are all the suffixes of the word."""
    return range(len(w[0]) + len(w[1]))


def inf(w: Word, p: str) -> bool:
    """``p`` holds infinitely often: somewhere in the loop."""
    return any(p in x for x in w[1])


def fin_not(w: Word, p: str) -> bool:
    """``p`` holds from some time on: everywhere in the loop."""
    return all(p in x for x in w[1])


def holds(name: str, n: int, w: Word) -> bool:
    return evaluate(parse(family(name, n)), w[0], w[1])


def p(i: int) -> str:
    return f"p{i}"


SIZES = st.integers(1, 4)


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_fairness_families_mean_what_they_say(data: st.DataObject) -> None:
    n = data.draw(SIZES)
    w = data.draw(lassos(n + 1))
    assert holds("and-gf", n, w) == all(inf(w, p(i)) for i in range(n))
    assert holds("or-gf", n, w) == any(inf(w, p(i)) for i in range(n))
    assert holds("and-fg", n, w) == all(fin_not(w, p(i)) for i in range(n))
    assert holds("or-fg", n, w) == any(fin_not(w, p(i)) for i in range(n))
    fair = all(inf(w, p(i)) for i in range(n))
    assert holds("gf-implies", n, w) == (not fair or inf(w, p(n)))
    assert holds("gf-equiv", n, w) == (fair == inf(w, p(n)))
    assert holds("gh-r", n, w) == all(inf(w, p(i)) or fin_not(w, p(i + 1)) for i in range(n))


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_reachability_and_safety_families(data: st.DataObject) -> None:
    n = data.draw(SIZES)
    w = data.draw(lassos(n + 1))
    ts = positions(w)
    assert holds("and-f", n, w) == all(any(p(i) in at(w, t) for t in ts) for i in range(n))
    assert holds("or-g", n, w) == any(all(p(i) in at(w, t) for t in ts) for i in range(n))
    assert holds("gh-q", n, w) == all(any(p(i) in at(w, t) for t in ts)
                                      or all(p(i + 1) in at(w, t) for t in ts)
                                      for i in range(n))


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_paired_families_of_sejk16(data: st.DataObject) -> None:
    n = data.draw(SIZES)
    w = data.draw(lassos(2 * n))
    lhs = all(inf(w, p(i)) for i in range(n))
    assert holds("sejk-j", n, w) == (not lhs or all(inf(w, p(n + i)) for i in range(n)))
    assert holds("sejk-k", n, w) == all(inf(w, p(2 * i)) or fin_not(w, p(2 * i + 1))
                                        for i in range(n))


def _subsequence(w: Word, props: list[str]) -> bool:
    """Times ``t1 <= t2 <= ...`` with ``props[i]`` at ``t_i`` (the ``F (a & F (b & ...))``)."""
    horizon = len(w[0]) + len(w[1]) * (len(props) + 1)
    t = 0
    for q in props:
        while t < horizon and q not in at(w, t):
            t += 1
        if t == horizon:
            return False
    return True


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_ccj_families(data: st.DataObject) -> None:
    n = data.draw(SIZES)
    w = data.draw(lassos(2 * n, max_prefix=4, max_loop=5))
    assert holds("ccj-alpha", n, w) == (_subsequence(w, [p(i) for i in range(n)])
                                        and _subsequence(w, [p(n + i) for i in range(n)]))
    horizon = len(w[0]) + len(w[1])

    def run(q: str) -> bool:  # q at n consecutive times, from some time on
        return any(all(q in at(w, t + k) for k in range(n)) for t in range(horizon))

    expected = run(p(0)) and run(p(1))
    assert holds("ccj-beta", n, w) == expected
    assert holds("ccj-beta-prime", n, w) == expected


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_tabakov_vardi_families(data: st.DataObject) -> None:
    n = data.draw(SIZES)
    w = data.draw(lassos(2, max_prefix=4, max_loop=5))
    ts = positions(w)
    some = all(p(0) not in at(w, t) or any(p(1) in at(w, t + k) for k in range(n)) for t in ts)
    every = all(p(0) not in at(w, t) or all(p(1) in at(w, t + k) for k in range(n)) for t in ts)
    assert holds("tv-f1", n, w) == holds("tv-f2", n, w) == some
    assert holds("tv-g1", n, w) == holds("tv-g2", n, w) == every


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_xn_families(data: st.DataObject) -> None:
    n = data.draw(SIZES)
    w = data.draw(lassos(1, max_prefix=3, max_loop=6))
    loop_times = range(len(w[0]), len(w[0]) + len(w[1]))

    def now_then(t: int) -> tuple[bool, bool]:
        return "p0" in at(w, t), "p0" in at(w, t + n)

    assert holds("gf-implies-xn", n, w) == any(not a or b for a, b in map(now_then, loop_times))
    assert holds("gf-equiv-xn", n, w) == any(a == b for a, b in map(now_then, loop_times))


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_go_theta(data: st.DataObject) -> None:
    n = data.draw(SIZES)
    w = data.draw(lassos(n + 2))
    ts = positions(w)
    fair = all(inf(w, p(i)) for i in range(n))
    # G (q -> F r) fails iff some q is never followed (now or later) by r
    horizon = len(w[0]) + 2 * len(w[1])
    responds = all(p(n) not in at(w, t) or any(p(n + 1) in at(w, u) for u in range(t, horizon))
                   for t in ts)
    assert holds("go-theta", n, w) == (fair and not responds)


def _until(w: Word, a: Callable[[int], bool], b: Callable[[int], bool]) -> Callable[[int], bool]:
    """``a U b`` at each time, by looking one loop round past the start."""
    span = len(w[0]) + len(w[1])

    def at_t(t: int) -> bool:
        for u in range(t, t + span + len(w[1])):
            if b(u):
                return True
            if not a(u):
                return False
        return False

    return at_t


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_until_chains(data: st.DataObject) -> None:
    n = data.draw(st.integers(1, 4))
    w = data.draw(lassos(n))

    def prop(i: int) -> Callable[[int], bool]:
        return lambda t: p(i) in at(w, t)

    right = prop(n - 1)
    for i in range(n - 2, -1, -1):
        right = _until(w, prop(i), right)
    left = prop(0)
    for i in range(1, n):
        left = _until(w, left, prop(i))
    assert holds("u-right", n, w) == right(0)
    assert holds("u-left", n, w) == left(0)

    def negated(i: int) -> Callable[[int], bool]:
        return lambda t: p(i) not in at(w, t)

    # a R b = !(!a U !b): the dual chains
    nright = negated(n - 1)
    for i in range(n - 2, -1, -1):
        nright = _until(w, negated(i), nright)
    assert holds("r-right", n, w) == (not nright(0))


# -- the same formulas as Spot's genltl, where Spot is installed ------------------------------


def _spot_name_to_ours(name: str, fam: str, n: int) -> str:
    """Our proposition for genltl's proposition ``name`` in family ``fam`` of size ``n`` (the
    correspondences the docstrings state)."""
    m = re.fullmatch(r"([a-z])(\d*)", name)
    assert m, name
    letter, k = m.group(1), int(m.group(2) or 0)
    index: int
    if fam in ("fxg-or", "gxf-and"):
        index = k
    elif fam in ("gf-implies", "gf-equiv"):
        index = n if letter == "z" else k - 1
    elif fam == "go-theta":
        index = {"q": n, "r": n + 1}.get(letter, k - 1)
    elif fam == "ccj-alpha" or fam in ("ms-example", "sejk-j"):
        index = k - 1 if letter in "pa" else n + k - 1
    elif fam in ("ccj-beta", "ccj-beta-prime") or fam.startswith("tv-f") or fam.startswith(
            "tv-g"):
        index = {"p": 0, "q": 1}[letter]
    elif fam == "ms-phi-h" or fam in ("gf-implies-xn", "gf-equiv-xn"):
        index = {"a": 0, "b": 1}[letter]
    elif fam in ("ms-phi-r", "ms-phi-s"):
        index = 2 * (n - k) + (letter == "b")
    elif fam == "sejk-k":
        index = 2 * k - 2 + (letter == "b")
    elif fam == "sejk-f":
        index = n - k if letter == "a" else n + 1
    elif fam == "kv-psi":
        index = "abcd".index(letter)
    elif fam == "kr-n":
        index = {"c": 0, "d": 1}[letter] if letter in "cd" else 2 * k + (letter == "b")
    elif fam.startswith("rv-"):
        index = {"b": 0, "m": 1, "c": 2}[letter]
    elif fam.startswith("pps-"):
        index = k - 1 if letter == "i" else n + k - 1
    else:  # p1 .. pn
        index = k - 1
    return f"p{index}"


HEAVY = ("kr-n", "kv-psi", "rv-", "pps-", "ms-phi-h", "sejk-f")


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_same_as_genltl(name: str) -> None:
    spot = pytest.importorskip("spot")
    gen = pytest.importorskip("spot.gen")
    ids = {gen.ltl_pattern_name(getattr(gen, x)): getattr(gen, x)
           for x in dir(gen) if x.startswith("LTL_") and x not in ("LTL_BEGIN", "LTL_END")}
    pid = ids[name]

    for n in range(1, 3 if name.startswith(HEAVY) else 4):
        ref = (gen.ltl_pattern(pid, n, n) if gen.ltl_pattern_argc(pid) == 2
               else gen.ltl_pattern(pid, n))

        def rename(f, n=n):  # Spot's formula objects
            if f._is(spot.op_ap):
                return spot.formula.ap(_spot_name_to_ours(f.ap_name(), name, n))
            return f.map(rename)

        assert spot.are_equivalent(spot.formula(family(name, n)), rename(ref)), (name, n)
