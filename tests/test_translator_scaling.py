"""The translator on formulas that grow: the implication index, the successors of long
disjunctions and conjunctions, the successor bound, the jump-guess budget, the time and
memory budgets, and the two BDD backends (which must give the same automata)."""

from __future__ import annotations

import importlib.util
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from automata import translator as tr
from automata.bdd import BACKENDS, factors, new_manager, shape, support, top
from automata.ldba import check_ldba
from automata.syntax import parse
from automata.translator import TranslationLimitError, translate
from tests.test_translate import _agree_on_own_aps, _built_states, random_formula
from toolkit.errors import LDBAError, TranslationBudgetError

HAVE_CUDD = importlib.util.find_spec("dd.cudd") is not None
needs_cudd = pytest.mark.skipif(not HAVE_CUDD, reason="dd.cudd does not import here")


def _disj(n: int, fmt: str) -> str:
    return " | ".join(fmt.format(i=i) for i in range(n))


def _conj(n: int, fmt: str) -> str:
    return " & ".join(fmt.format(i=i) for i in range(n))


# -- the implication index ----------


def test_implied_pairs_equal_all_pairs_by_brute_force():
    # The index only skips pairs that share no leaf; it must find every pair the full
    # quadratic check finds, in the same order.
    from automata.transform import unroll

    rng = np.random.default_rng(5)
    found = 0
    for _ in range(80):
        core = tr._Core()
        aps: list = []
        ids: dict = {}
        roots = [tr._to_core(unroll(random_formula(rng, 3)), core, aps, ids) for _ in range(3)]
        subs = sorted(core.subformulas(roots))
        brute = [(i, j) for i in subs for j in subs if i != j and core.implies(i, j)]
        assert core.implied_pairs(subs) == brute
        found += len(brute)
    assert found > 100


def test_leaves_are_the_literals_and_constants_of_a_formula():
    core = tr._Core()
    a, b = core.lit(0, True), core.lit(1, False)
    f = core.U(core.F(a), core.G(core.disj([a, b])))
    assert core.leaves(f) == {a, b}
    assert core.leaves(tr.TT) == {tr.TT}


# -- successors of long chains ----------


def _states(builder) -> list:
    """The formula states of a built construction: initial-component states and the
    safety parts of accepting-component states."""
    states = [k[1] for k in builder.keys if isinstance(k, tuple)]
    states += [k.safety for k in builder.keys if hasattr(k, "safety")]
    return list(dict.fromkeys(states))


@pytest.mark.parametrize("text", [
    _disj(20, "F p{i}"),
    _disj(18, "F p{i}") + " | G q",
    _conj(17, "G F p{i}"),
    _conj(16, "F G p{i}"),
    _disj(16, "X p{i}"),
    _conj(16, "X p{i}") + " & G r",
])
def test_chain_successors_agree_with_composition(text, monkeypatch):
    # The same automaton, up to the order of its states, with the part-by-part successors
    # (the default for 16 and more parts) and with one composition of the whole state.
    chained = translate(text)
    monkeypatch.setattr(tr, "CHAIN_PARTS", 10**9)
    composed = translate(text)
    assert chained.n_states == composed.n_states
    assert sum(map(len, chained.edges)) == sum(map(len, composed.edges))
    assert len(chained.accepting) == len(composed.accepting)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_chain_successors_equal_the_composed_successors(seed):
    # On random states: the same (guard, successor) pairs as the composition, as sets.
    rng = np.random.default_rng(seed)
    chains = 0
    for _, sym, builder in _built_states(rng, 6):
        for u in _states(builder):
            parts, kind, rest = sym._chain(u)
            got = {(s, g) for g, s in sym._merged(sym._chain_successors(parts, kind, rest))}
            want = {(s, g) for g, s in sym._merged(sym._raw_successors(u))}
            assert got == want
            chains += bool(parts)
    # A random formula's first state is usually a conjunction or disjunction.
    assert chains > 0


def test_chain_splits_a_state_into_its_literals():
    sym = tr._Symbolic(tr._Core(), 0)
    x = [sym.tvar(j) for j in range(4)]
    parts, kind, rest = sym._chain(x[0] | x[1] | (x[2] & x[3]))
    assert kind == "or" and parts == [x[0], x[1]] and rest == (x[2] & x[3])
    parts, kind, rest = sym._chain(x[0] & ~x[1] & (x[2] | x[3]))
    assert kind == "and" and parts == [x[0], ~x[1]] and rest == (x[2] | x[3])


# -- the successor bound ----------


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_width_bound_is_an_upper_bound(seed):
    rng = np.random.default_rng(seed)
    checked = 0
    for _, sym, builder in _built_states(rng, 3):
        for u in _states(builder):
            assert sym.width_bound(u) >= len(sym._raw_successors(u))
            checked += 1
    assert checked > 0


def test_width_bound_is_tight_for_a_conjunction_of_eventualities():
    # F p0 & ... & F p(n-1): every subset of the p's can still be pending, and true.
    n = 6
    core = tr._Core()
    root = core.conj(core.F(core.lit(i, True)) for i in range(n))
    sym = tr._Symbolic(core, n)
    u = sym.normalize(sym.enc(root))
    assert sym.width_bound(u) == 2**n == len(sym._raw_successors(u))


def test_a_state_with_too_many_successors_is_refused_at_once():
    with pytest.raises(TranslationLimitError, match="may have up to"):
        translate(_conj(24, "F p{i}"), state_limit=1000)


# -- formulas that grow ----------


@pytest.mark.parametrize("n", [20, 64])
def test_gf_conjunction_needs_no_guessing(n):
    a = translate(_conj(n, "G F p{i}"))
    check_ldba(a)
    assert a.n_states == n + 1 and a.is_deterministic
    letter_all = (1 << n) - 1
    assert a.accepts([], [letter_all])
    assert not a.accepts([], [letter_all & ~(1 << (n // 2))])


def test_fg_conjunction_guesses_one_jump():
    n = 20
    a = translate(_conj(n, "F G p{i}"))
    check_ldba(a)
    assert a.accepts([0, 0], [(1 << n) - 1])
    assert not a.accepts([], [(1 << n) - 1, (1 << n) - 2])


def test_long_f_disjunction_has_two_states():
    n = 2000
    a = translate(_disj(n, "F p{i}"))
    check_ldba(a)
    assert a.n_states == 2 and len(a.aps) == n
    assert a.accepts([0, 0, 1 << (n - 1)], [0])
    assert not a.accepts([0], [0])


@pytest.mark.parametrize("text", [
    _conj(5, "G F p{i}") + " & " + _conj(3, "F G q{i}"),
    _disj(17, "F p{i}") + " & G F q",
    "G (" + _disj(16, "p{i}") + " -> F r)",
    _conj(4, "(F p{i} | G q{i})"),
])
def test_grown_formulas_match_the_evaluator(text):
    _agree_on_own_aps(parse(text), np.random.default_rng(3), 150)


def test_jump_guess_budget_stops_the_translation(monkeypatch):
    monkeypatch.setattr(tr, "MAX_JUMP_GUESSES", 5)
    with pytest.raises(TranslationLimitError, match="jump guesses"):
        translate("G F a & F G b & G (c -> F d)", construction="master")


# -- time and memory budgets ----------


def test_time_budget_stops_a_long_translation():
    with pytest.raises(TranslationBudgetError, match="time limit of 0.001 s"):
        translate(_conj(14, "F p{i}"), max_seconds=0.001)


def test_memory_budget_stops_a_growing_translation(monkeypatch):
    # The resident memory is faked to grow by 1 MB a read (and the clock by 20 ms, so that
    # every check reads it): the budget of 4 MB must stop it.
    reads = itertools.count()
    ticks = itertools.count()
    monkeypatch.setattr(tr, "_rss_bytes", lambda: next(reads) * 2**20)
    monkeypatch.setattr(tr.time, "monotonic", lambda: 0.02 * next(ticks))
    with pytest.raises(TranslationBudgetError, match="memory limit of 4 MB"):
        translate(_conj(6, "(F p{i} | G q{i})"), max_memory_mb=4)


def test_budget_errors_are_not_a_silent_fallback(monkeypatch):
    # The second construction of "auto" hitting the budget ends the translation; it does
    # not quietly keep the first construction's automaton.
    calls = []
    real = tr._translate_one

    def second_runs_out(phi, limit, reduce, mode, budget, backend, guesses):
        calls.append(mode)
        if mode == "breakpoint":
            raise TranslationBudgetError("the translation ran past its time limit of 1 s")
        return real(phi, limit, reduce, mode, budget, backend, guesses)

    monkeypatch.setattr(tr, "_translate_one", second_runs_out)
    with pytest.raises(TranslationBudgetError):
        translate("G (a -> F b) & F G c")
    assert calls == ["master", "breakpoint"]


@pytest.mark.parametrize("kw", [{"max_seconds": 0}, {"max_seconds": -1.0},
                                {"max_memory_mb": 0}, {"max_memory_mb": "10"}])
def test_budgets_are_checked(kw):
    with pytest.raises(LDBAError, match="must be a positive number"):
        translate("F a", **kw)


# -- the BDD backends ----------


def test_backend_names_are_checked(monkeypatch):
    with pytest.raises(LDBAError, match="unknown BDD backend"):
        new_manager(1, "sylvan")
    monkeypatch.setenv("ILTL_BDD", "buddy")
    with pytest.raises(LDBAError, match="ILTL_BDD"):
        new_manager(1)


@pytest.mark.parametrize("backend", BACKENDS)
def test_node_walks_match_the_backend(backend):
    if backend == "cudd" and not HAVE_CUDD:
        pytest.skip("dd.cudd does not import here")
    bdd = new_manager(5, backend)
    x = [bdd.var(f"a{i}") for i in range(5)]
    rng = np.random.default_rng(2)
    for _ in range(200):
        u = bdd.true if rng.random() < 0.5 else bdd.false
        for _ in range(6):
            v = x[int(rng.integers(5))]
            v = ~v if rng.random() < 0.5 else v
            u = (u & v) if rng.random() < 0.5 else (u | v)
            if rng.random() < 0.3:
                u = ~u
        assert shape(bdd, u) == (set(bdd.support(u)), u.dag_size)
        assert support(bdd, u) == set(bdd.support(u))
        if u != bdd.true and u != bdd.false:
            level, lo, hi = top(u)
            var = bdd.var_at_level(level)
            assert lo == bdd.let({var: False}, u) and hi == bdd.let({var: True}, u)


def _benchmark_formulas() -> list[str]:
    texts = [
        "G F a & G F b", "F G a | G F b", "G (a -> F b)", "(a U b) R c", "G (a -> X (b U c))",
        "F (a & X (b & X F c))", "G F a -> G F b", "(F a | G b) & (F b | G c)",
        _conj(8, "G F p{i}"), _disj(17, "F p{i}"), _conj(4, "F G p{i}"),
        "G (a | F b) & F G c", "a W (b M c)", "X X X a | G (b -> X c)",
    ]
    try:
        import json

        from tests.conftest import shared_path

        table = json.loads(shared_path("automata-sizes", "owl_spot_sizes.json").read_text())
        texts += [r["formula"] for r in table if r["set"] == "DWYER"][:30]
    except Exception:  # noqa: BLE001 - the shared data is optional
        pass
    return texts


@needs_cudd
def test_cudd_and_python_backends_give_the_same_automata():
    # Same states, edges, guards, names and acceptance: the HOA text is identical.
    for text in _benchmark_formulas():
        phi = parse(text)
        a = translate(phi, backend="cudd")
        b = translate(phi, backend="python")
        assert a.to_hoa() == b.to_hoa(), text


@pytest.mark.parametrize("text, states", [
    (_disj(32, "G F p{i}"), 2),
    (_conj(32, "F G p{i}"), 2),
])
def test_recurrences_are_merged(text, states):
    # G F a | G F b is G F (a | b): one recurrence, whatever the number of operands.
    assert translate(text).n_states == states


@pytest.mark.parametrize("text, merged", [
    ("G F a | G F b | F c", "G F (a | b) | F c"),
    ("F G a & F G b & G F c", "F G (a & b) & G F c"),
    ("(G F a | G F b) & (F G c & F G a)", "G F (a | b) & F G (c & a)"),
])
def test_merged_recurrences_keep_the_language(text, merged):
    assert translate(text).n_states == translate(merged).n_states
    _agree_on_own_aps(parse(text), np.random.default_rng(0), 300)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_guessable_subformulas_are_subformulas_of_the_state(seed):
    # A literal's fields are a proposition index and a sign: read as node numbers, they
    # once added unrelated F-formulas to the guesses (2^n guesses for G F (p0 | ... | pn)).
    rng = np.random.default_rng(seed)
    checked = 0
    for _, sym, builder in _built_states(rng, 4):
        for u in _states(builder):
            mus, inside = builder._guessable(u)
            subs = sym.closure(u)
            assert set(mus) <= subs
            assert all(inside[x] <= subs for x in mus)
            checked += 1
    assert checked > 0


def test_or_gf_guesses_one_recurrence(monkeypatch):
    seen: list[int] = []
    real = tr._Builder._guessable

    def spy(self, u, context=None):
        mus, inside = real(self, u, context)
        seen.append(len(mus))
        return mus, inside

    monkeypatch.setattr(tr._Builder, "_guessable", spy)
    translate(_disj(12, "G F p{i}"), construction="master")
    assert seen and max(seen) == 1


@pytest.mark.parametrize("name, n, at_most", [("gh-r", 8, 1000), ("sejk-j", 16, 100)])
def test_wide_states_get_jumps_per_disjunct(name, n, at_most):
    # States with hundreds of disjuncts (cubes) still get their jumps disjunct by disjunct:
    # with 64 as the limit, gh-r(8) had 3,352 states and sejk-j(16) ran out of guesses.
    from automata.families import family

    phi = parse(family(name, n))
    a = translate(phi)
    check_ldba(a)
    assert a.n_states <= at_most
    _agree_on_own_aps(phi, np.random.default_rng(1), 60)


# -- conjunctive factors of wide states ----------


def _random_function(bdd, rng: np.random.Generator, names: list[str]):
    """A random function of ``names``: a random set of their minterms."""
    f = bdd.false
    for bits in itertools.product([False, True], repeat=len(names)):
        if rng.random() < 0.4:
            m = bdd.true
            for v, b in zip(names, bits, strict=True):
                m &= bdd.var(v) if b else ~bdd.var(v)
            f |= m
    return f


def _brute_force_blocks(bdd, u) -> list[set[str]]:
    """The finest blocks of consecutive levels that ``u`` factors over, by quantification:
    a cut is valid where ``u`` is the conjunction of its projections above and below."""
    names = sorted(support(bdd, u), key=bdd.level_of_var)
    cuts = [0]
    for j in range(1, len(names)):
        above, below = set(names[:j]), set(names[j:])
        if (bdd.exist(below, u) & bdd.exist(above, u)) == u:
            cuts.append(j)
    cuts.append(len(names))
    return [set(names[a:b]) for a, b in itertools.pairwise(cuts) if a < b]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 100_000),
       backend=st.sampled_from([b for b in BACKENDS if b == "python" or HAVE_CUDD]))
def test_factors_are_the_finest_consecutive_blocks(seed, backend):
    rng = np.random.default_rng(seed)
    bdd = new_manager(0, backend=backend)
    names = [f"x{i}" for i in range(8)]
    bdd.declare(*names)
    # A product of random functions over consecutive blocks, or one random function.
    bounds = sorted(rng.choice(np.arange(1, 8), size=int(rng.integers(0, 4)), replace=False))
    u = bdd.true
    for a, b in itertools.pairwise([0, *bounds, 8]):
        u &= _random_function(bdd, rng, names[a:b])
    parts = factors(bdd, u)
    product = bdd.true
    for f in parts:
        product &= f
    assert product == u
    if u == bdd.true or u == bdd.false:
        assert parts == [u]
    else:
        assert [support(bdd, f) for f in parts] == _brute_force_blocks(bdd, u)


def _formulas_through_factors() -> list[str]:
    from automata.families import family

    rng = np.random.default_rng(7)
    out = [family("gh-r", 3), "(G F a | F G b) & G (c | X F d) & (F e | G f)",
           "(F G a | G F b) & (c U d) & G (e -> F a)"]
    out += [f"({random_formula(rng, 3)}) & ({random_formula(rng, 3)})" for _ in range(30)]
    return out


def test_factor_jumps_keep_the_language(monkeypatch):
    # With one disjunct allowed per state, every wide state goes through its factors.
    monkeypatch.setattr(tr, "CUBE_LIMIT", 1)
    calls = []
    real = tr._Builder._factor_jumps

    def spy(self, parts, context):
        calls.append(len(parts))
        return real(self, parts, context)

    monkeypatch.setattr(tr._Builder, "_factor_jumps", spy)
    rng = np.random.default_rng(11)
    for text in _formulas_through_factors():
        try:
            _agree_on_own_aps(parse(text), rng, 80)
        except TranslationLimitError:
            continue
    assert len(calls) >= 10


@pytest.mark.parametrize("name, n, states", [
    ("gh-r", 11, 2000),      # 2^11 disjuncts: ran out of jump guesses
    ("ms-phi-r", 10, 400),   # non-minimal path sets: ran out of jump guesses
    ("ms-phi-s", 10, 800),
])
def test_wide_conjunctions_translate(name, n, states):
    from automata.families import family

    phi = parse(family(name, n))
    a = translate(phi)
    check_ldba(a)
    assert a.n_states < states
    _agree_on_own_aps(phi, np.random.default_rng(2), 20)


# -- jumps from recurrent states only ----------


def _on_a_cycle(builder, q: int) -> bool:
    """Brute force: ``q`` reaches itself through initial-component edges."""
    inside = builder.initial_component
    seen, todo = set(), [t for _, t in builder.edges[q] if t in inside]
    while todo:
        t = todo.pop()
        if t == q:
            return True
        if t not in seen:
            seen.add(t)
            todo.extend(x for _, x in builder.edges[t] if x in inside)
    return False


@pytest.mark.parametrize("seed", range(4))
def test_jumps_leave_only_recurrent_states(seed):
    # A run spends only finitely many steps in transient states, and the Master Theorem's
    # guess for a word holds from every late enough position: their jumps are never needed.
    rng = np.random.default_rng(seed)
    jumping = 0
    for _, _, builder in _built_states(rng, 30):
        for q in builder.initial_component:
            if builder.eps[q]:
                assert _on_a_cycle(builder, q)
                jumping += 1
    assert jumping > 0


def test_transient_states_need_no_guesses():
    # The initial state of (G F p0) U G (...) is transient; its guesses were most of the work.
    from automata.families import family

    a = translate(family("sejk-f", 3))
    check_ldba(a)
    assert a.n_states <= 29
    _agree_on_own_aps(parse(family("sejk-f", 3)), np.random.default_rng(4), 200)


def test_a_state_whose_trial_runs_out_still_jumps(monkeypatch):
    # With one guess for the trial in _place, every state stays in the initial component,
    # and the recurrent ones get their jumps with the full budget afterwards.
    monkeypatch.setattr(tr, "PLACE_GUESSES", 1)
    trials = []
    real = tr._Builder._place

    def spy(self, u):
        key = real(self, u)
        trials.append(key)
        return key

    monkeypatch.setattr(tr._Builder, "_place", spy)
    rng = np.random.default_rng(5)
    for text in ["G F a & F G b", "G (a -> F b) & F G c", "(G F a | F G b) & G F c",
                 "F G a | G F (b & X c)", *[str(random_formula(rng, 3)) for _ in range(12)]]:
        _agree_on_own_aps(parse(text), rng, 120)
    assert any(isinstance(k, tuple) and k[0] == "I" for k in trials)


# -- what canonical guesses have ----------


def _holds(core, i: int, aps, word: list[set]) -> bool:
    """Core formula ``i`` on the lasso ``word^omega`` (the evaluator, by text)."""
    from automata.semantics import evaluate

    text = tr._core_text(core, i, [str(a) for a in aps])
    return evaluate(parse(text), [], word)


@pytest.mark.parametrize("seed", range(3))
def test_canonical_guesses_have_the_links(seed):
    # The X of a word (its mu-formulas true infinitely often) and its Y (nu-formulas true
    # almost always) obey every link the searches rely on, on random formulas and words.
    from automata.formula import atoms

    rng = np.random.default_rng(seed)
    checked = 0
    for phi, sym, builder in _built_states(rng, 25):
        core, aps = sym.core, list(atoms(phi))
        for key in builder.keys:
            if not (isinstance(key, tuple) and key[0] == "I"):
                continue
            mus, _ = builder._guessable(key[1])
            links = builder._canonical_links(mus)
            nus = [j for j in sym.closure(key[1]) if core.kind(j) in tr._NU]
            for _ in range(6):
                loop = [{a for a in aps if rng.random() < 0.5}
                        for _ in range(int(rng.integers(1, 5)))]
                shifts = [loop[p:] + loop[:p] for p in range(len(loop))]
                xc = {x for x in mus if any(_holds(core, x, aps, w) for w in shifts)}
                yc = {y for y in nus if all(_holds(core, y, aps, w) for w in shifts)}
                for x in xc:
                    assert links.needs_x[x] <= xc and links.needs_y[x] <= yc
                for y in yc:
                    assert links.implied_by(y) <= xc
                checked += len(xc) + len(yc)
    assert checked > 50


def test_nested_until_chains_guess_only_their_recurrences():
    # With every U of the chain in X, sejk-f's guesses range over the F p_i alone: 22,314
    # search nodes at n = 4 in all (81,686 before), and an automaton of 37 states.
    from automata.families import family

    seen: list[int] = []
    real = tr._Builder._count_guess

    def count(self):
        seen.append(1)
        return real(self)

    phi = parse(family("sejk-f", 4))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(tr._Builder, "_count_guess", count)
        a = translate(phi, construction="master")
    check_ldba(a)
    assert a.n_states <= 37 and len(seen) < 40_000
    _agree_on_own_aps(phi, np.random.default_rng(6), 150)


def test_the_second_construction_has_the_smaller_guess_budget(monkeypatch):
    # gh-r(11): the master construction gets through in seconds; with the full budget, the
    # breakpoint construction then ground through 200,000 guesses for nothing.
    seen = []
    real = tr._translate_one

    def spy(phi, limit, reduce, mode, budget, backend, guesses=None):
        seen.append((mode, guesses))
        return real(phi, limit, reduce, mode, budget, backend, guesses)

    monkeypatch.setattr(tr, "_translate_one", spy)
    translate("G F a & F G b & G (c -> F d)")
    assert seen == [("master", tr.MAX_JUMP_GUESSES), ("breakpoint", tr.SECOND_GUESSES)]
    monkeypatch.setattr(tr, "SECOND_GUESSES", 3)
    a = translate("(G F a | F G b) & (G F b | F G c)")  # the second one runs out: the first
    check_ldba(a)
    assert a.n_states == translate("(G F a | F G b) & (G F b | F G c)",
                                   construction="master").n_states
