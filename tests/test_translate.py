"""The iLTL-to-LDBA translator against the reference evaluator, on random formulas and words."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from automata import formula as fm
from automata.ldba import LDBAError, check_ldba
from automata.semantics import evaluate
from automata.syntax import parse
from automata.translator import TranslationLimitError, translate

PROPS = [fm.prop(n) for n in "abc"]


def random_formula(rng: np.random.Generator, depth: int) -> fm.Formula:
    """A random formula over a, b, c with every operator, bounded ones included."""
    if depth == 0 or rng.random() < 0.2:
        r = rng.random()
        if r < 0.05:
            return fm.TRUE if rng.random() < 0.5 else fm.FALSE
        return PROPS[rng.integers(3)]
    op = rng.integers(16)
    a = random_formula(rng, depth - 1)
    if op == 0:
        return ~a
    if op == 1:
        return fm.X(a)
    if op == 2:
        return fm.F(a)
    if op == 3:
        return fm.G(a)
    if op == 4:
        lo = int(rng.integers(0, 2))
        return (fm.F if rng.random() < 0.5 else fm.G)(a, (lo, lo + int(rng.integers(0, 3))))
    b = random_formula(rng, depth - 1)
    binary = [
        lambda: a & b, lambda: a | b, lambda: fm.implies(a, b), lambda: fm.iff(a, b),
        lambda: fm.xor(a, b), lambda: fm.U(a, b), lambda: fm.R(a, b), lambda: fm.W(a, b),
        lambda: fm.M(a, b), lambda: fm.U(a, b, int(rng.integers(0, 3))),
        lambda: fm.R(a, b, (1, 2)),
    ]
    return binary[int(op - 5)]()


def random_word(rng: np.random.Generator) -> tuple[list[int], list[int]]:
    prefix = rng.integers(0, 8, size=int(rng.integers(0, 5))).tolist()
    loop = rng.integers(0, 8, size=int(rng.integers(1, 5))).tolist()
    return prefix, loop


def letter_sets(word: list[int], aps: tuple[fm.Formula, ...]) -> list[set[fm.Formula]]:
    return [{p for p in PROPS if x >> PROPS.index(p) & 1} for x in word]


def ldba_letter(x: int, aps: tuple[fm.Formula, ...]) -> int:
    """Re-index a letter over (a, b, c) to the automaton's own AP order."""
    return sum(1 << i for i, p in enumerate(aps) if x >> PROPS.index(p) & 1)


def check_agreement(
    phi: fm.Formula, words: list[tuple[list[int], list[int]]], construction: str = "auto"
) -> int:
    auto = translate(phi, construction=construction)
    check_ldba(auto)
    accepted = 0
    for prefix, loop in words:
        expected = evaluate(phi, letter_sets(prefix, auto.aps), letter_sets(loop, auto.aps))
        got = auto.accepts([ldba_letter(x, auto.aps) for x in prefix],
                           [ldba_letter(x, auto.aps) for x in loop])
        assert got == expected, f"{phi} on {prefix} ({loop})^w: LDBA {got}, evaluator {expected}"
        accepted += bool(got)
    return accepted


def test_twenty_thousand_formula_word_pairs():
    rng = np.random.default_rng(20240613)
    accepted = mixed = 0
    for _ in range(400):
        phi = random_formula(rng, 4)
        k = check_agreement(phi, [random_word(rng) for _ in range(50)])
        accepted += k
        mixed += 0 < k < 50
    # the pairs are informative: both verdicts are common, and many formulas get both
    assert 4_000 <= accepted <= 16_000 and mixed >= 100, (accepted, mixed)


@pytest.mark.parametrize("construction", ["master", "breakpoint"])
@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), depth=st.integers(1, 5))
def test_translation_matches_evaluator_property(construction, seed, depth):
    # Each construction on its own (auto keeps the smaller, so it tests only the winners).
    rng = np.random.default_rng(seed)
    phi = random_formula(rng, depth)
    check_agreement(phi, [random_word(rng) for _ in range(20)], construction)


@pytest.mark.parametrize(
    "text",
    ["G a", "F a", "G F a", "F G a", "a U b", "G(a -> F b)", "GFa & GFb", "a W b", "a M b",
     "a R b", "X X a", "F[2:4] a", "G[0:3] (a | X b)", "a U[<=2] b", "(a U b) U c",
     "GF(a & XXa) | GF(!a & XX!a)", "FG(a | b) | FG(!a | Xb)", "true", "false", "a & !a"],
)
def test_classic_formulas(text):
    phi = parse(text)
    rng = np.random.default_rng(len(text))
    check_agreement(phi, [random_word(rng) for _ in range(200)])


def test_paper_example_has_two_jumps():
    auto = translate(parse("F G (P(S1) < 0.1) | F G (P(S2) > 0.8)"))
    check_ldba(auto)
    assert auto.n_states == 3 and len(auto.epsilon_edges) == 2
    assert len(auto.initial_component) == 1 and len(auto.accepting) == 2
    q0 = auto.initial
    assert [e.target for e in auto.edges[q0]] == [q0]  # the initial state waits
    for _, t in auto.epsilon_edges:  # each jump commits to one of the two G's
        assert t in auto.accepting and [e.target for e in auto.edges[t]] == [t]


def test_state_limit_stops_explosion():
    phi = parse(" & ".join(f"(F G p{i} | G F q{i})" for i in range(5)))
    with pytest.raises(TranslationLimitError, match="state limit of 10"):
        translate(phi, state_limit=10)
    with pytest.raises(LDBAError, match="positive"):
        translate(phi, state_limit=0)


def test_unreduced_translation_is_also_correct():
    rng = np.random.default_rng(5)
    for _ in range(30):
        phi = random_formula(rng, 3)
        auto = translate(phi, reduce=False)
        check_ldba(auto)
        small = translate(phi)
        assert small.n_states <= auto.n_states
        for prefix, loop in (random_word(rng) for _ in range(30)):
            pl = [ldba_letter(x, auto.aps) for x in prefix]
            ll = [ldba_letter(x, auto.aps) for x in loop]
            assert auto.accepts(pl, ll) == small.accepts(pl, ll)


def _core_to_formula(core, i, aps):
    """Back from the translator's internal NNF to a Formula, for the evaluator."""
    n = core.nodes[i]
    k = n[0]
    constants = {"tt": fm.TRUE, "ff": fm.FALSE}
    if k in constants:
        return constants[k]
    if k == "lit":
        return aps[n[1]] if n[2] else ~aps[n[1]]
    if k in ("and", "or"):
        parts = [_core_to_formula(core, a, aps) for a in sorted(n[1])]
        return fm.conj(*parts) if k == "and" else fm.disj(*parts)
    args = [_core_to_formula(core, a, aps) for a in n[1:]]
    return {"X": fm.X, "F": fm.F, "G": fm.G, "U": fm.U, "R": fm.R, "W": fm.W, "M": fm.M}[k](*args)


def test_syntactic_implications_are_sound():
    # The normalisation of states relies on _Core.implies: every claimed implication must hold
    # on every word (checked with the reference evaluator on random lasso words).
    from automata.formula import atoms
    from automata.transform import unroll
    from automata.translator import _Core, _to_core

    rng = np.random.default_rng(11)
    claimed = 0
    for _ in range(60):
        core = _Core()
        aps: list = []
        ids: dict = {}
        roots = [_to_core(unroll(random_formula(rng, 3)), core, aps, ids) for _ in range(3)]
        subs = sorted(core.subformulas(roots))
        words = [random_word(rng) for _ in range(25)]
        for i in subs:
            for j in subs:
                if i == j or not core.implies(i, j):
                    continue
                claimed += 1
                fi, fj = _core_to_formula(core, i, aps), _core_to_formula(core, j, aps)
                props = tuple(atoms(fm.conj(fi, fj, *PROPS)))
                for pre, loop in words:
                    if evaluate(fi, letter_sets(pre, props), letter_sets(loop, props)):
                        assert evaluate(fj, letter_sets(pre, props), letter_sets(loop, props)), (
                            f"{fi} does not imply {fj} on {pre} ({loop})^w")
    assert claimed > 50


def _agree_on_own_aps(phi: fm.Formula, rng: np.random.Generator, n_words: int) -> None:
    """Translate ``phi`` (any propositions) and compare with the evaluator on random lassos."""
    auto = translate(phi)
    check_ldba(auto)
    k = len(auto.aps)
    for _ in range(n_words):
        pre = rng.integers(0, 1 << k, size=int(rng.integers(0, 5))).tolist()
        loop = rng.integers(0, 1 << k, size=int(rng.integers(1, 5))).tolist()

        def sets(word: list[int]) -> list[set[fm.Formula]]:
            return [{p for i, p in enumerate(auto.aps) if x >> i & 1} for x in word]

        expected = evaluate(phi, sets(pre), sets(loop))
        assert auto.accepts(pre, loop) == expected, f"{phi} on {pre} ({loop})^w"


def test_benchmark_formulas_match_evaluator():
    # The Dwyer and parametrised formulas exercise the size reductions (letter conditions kept
    # whole in jump disjuncts, thinned acceptance, redundant GF obligations, atom elimination).
    import json

    from tests.conftest import shared_path

    table = json.loads(shared_path("automata-sizes", "owl_spot_sizes.json").read_text())
    rng = np.random.default_rng(4)
    for row in table:
        _agree_on_own_aps(parse(row["formula"]), rng, 25)


@pytest.mark.parametrize(
    "small, big",
    [("F G a", "F G a & G F a"), ("G a", "G a & G F a"), ("F G a", "a & F G a | F G a"),
     ("(F G a | G F b) & (F G c | G F a)", "(F G a | G F b) & (F G c | G F a) & (G F b | F a)")],
)
def test_equivalent_formulas_get_no_larger_automata(small, big):
    # Each pair has one language: redundant obligations and atoms must not cost states.
    a, b = translate(parse(small)), translate(parse(big))
    assert a.aps == b.aps
    rng = np.random.default_rng(3)
    for _ in range(100):
        pre = rng.integers(0, 1 << len(a.aps), size=int(rng.integers(0, 4))).tolist()
        loop = rng.integers(0, 1 << len(a.aps), size=int(rng.integers(1, 4))).tolist()
        assert a.accepts(pre, loop) == b.accepts(pre, loop)
    assert b.n_states <= a.n_states


def _simple_cycles(succ: list[list[int]]) -> list[list[int]]:
    """Every simple cycle once, starting from its smallest state (brute force)."""
    out: list[list[int]] = []

    def walk(path: list[int]) -> None:
        for t in succ[path[-1]]:
            if t == path[0]:
                out.append(list(path))
            elif t > path[0] and t not in path:
                walk([*path, t])

    for q in range(len(succ)):
        walk([q])
    return out


def test_thinned_acceptance_keeps_every_accepting_cycle():
    # Brute force over small random graphs: a cycle (simple or not) visits an accepting state
    # before thinning iff it does after, so exactly the same runs are accepting.
    from automata.ldba import new_manager
    from automata.reductions import Graph, thin_acceptance

    bdd = new_manager(1)
    rng = np.random.default_rng(8)
    for _ in range(300):
        n = int(rng.integers(1, 7))
        succ = [sorted(set(rng.integers(0, n, size=int(rng.integers(0, 3))).tolist()))
                for _ in range(n)]
        acc = {q for q in range(n) if rng.random() < 0.5}
        g = Graph([[(bdd.true, t) for t in ts] for ts in succ], [[] for _ in range(n)],
                  set(acc), set(), 0, [str(q) for q in range(n)], set())
        thin = thin_acceptance(g).accepting
        assert thin <= acc

        # Every cycle is a union of simple cycles sharing states; a set of states meets the
        # cycles of a run iff it meets one of its simple cycles, so simple cycles suffice.
        for cyc in _simple_cycles(succ):
            assert bool(acc & set(cyc)) == bool(thin & set(cyc)), (succ, acc, thin, cyc)


def test_jump_disjuncts_cover_each_state_exactly():
    # The jumps are computed per disjunct: the disjuncts of a state must each imply it and
    # together be it (as BDDs), and the elimination of atoms must keep states monotone.
    from automata.formula import atoms
    from automata.transform import unroll
    from automata.translator import _Builder, _Core, _Symbolic, _to_core

    rng = np.random.default_rng(21)
    checked = 0
    for _ in range(40):
        phi = random_formula(rng, 4)
        core = _Core()
        aps = list(atoms(phi))
        root = _to_core(unroll(phi), core, aps, {a: i for i, a in enumerate(aps)})
        sym = _Symbolic(core, len(aps))
        builder = _Builder(sym, 2000, "master")
        try:
            builder.build(root)
        except TranslationLimitError:
            continue
        for key in builder.keys:
            if not (isinstance(key, tuple) and key[0] == "I"):
                continue
            u = key[1]
            for v in sym.temporal_support(u):  # monotone: raising an atom never hurts
                assert (sym.bdd.let({f"t{v}": False}, u) & ~u) == sym.false
            cubes = builder._cubes(u)
            if cubes is None:
                continue
            union = sym.false
            for c in cubes:
                assert (c & ~u) == sym.false
                union |= c
            assert union == u
            checked += 1
    assert checked > 20


def _built_states(rng: np.random.Generator, n_formulas: int, mode: str = "master"):
    """(formula, sym, builder) of a construction on random formulas (those reaching the
    state limit are skipped)."""
    from automata.formula import atoms
    from automata.transform import unroll
    from automata.translator import _Builder, _Core, _Symbolic, _to_core

    out = []
    for _ in range(n_formulas):
        phi = random_formula(rng, 4)
        core = _Core()
        aps = list(atoms(phi))
        root = _to_core(unroll(phi), core, aps, {a: i for i, a in enumerate(aps)})
        sym = _Symbolic(core, len(aps))
        builder = _Builder(sym, 2000, mode)
        try:
            builder.build(root)
        except TranslationLimitError:
            continue
        out.append((phi, sym, builder))
    return out


def _reference_successors(sym, u):
    """The successors of a state by enumerating the paths through the letter variables one by
    one (cofactors through ``let``), grouping equal normalised successors in the order first
    met: what ``_Symbolic.successors`` computes on raw nodes, order included."""
    bdd = sym.bdd
    sub = {f"p{i}": bdd.var(f"a{i}") for i in range(sym.n_aps)}
    for j in sym.temporal_support(u):
        sub[f"t{j}"] = sym.af(j)
    f = bdd.let(sub, u)
    groups: dict = {}
    stack = [(f, bdd.true)]
    while stack:
        g, guard = stack.pop()
        var = g.var
        if var is None or var[0] != "a":
            g = sym.normalize(g)
            groups[g] = groups.get(g, bdd.false) | guard
            continue
        v = bdd.var(var)
        stack.append((bdd.let({var: False}, g), guard & ~v))
        stack.append((bdd.let({var: True}, g), guard & v))
    return [(guard, s) for s, guard in groups.items()]


def test_successors_match_path_enumeration():
    # Guards and successors, in the same order (the order numbers the states), against the
    # letter-by-letter enumeration; and each letter has exactly one successor, af's cofactor.
    rng = np.random.default_rng(31)
    checked = 0
    for _, sym, builder in _built_states(rng, 40):
        bdd = sym.bdd
        states = [k[1] for k in builder.keys if isinstance(k, tuple)]
        states += [k.safety for k in builder.keys if hasattr(k, "safety")]
        for u in dict.fromkeys(states):
            got = sym.successors(u)
            assert got == _reference_successors(sym, u)
            for x in range(1 << sym.n_aps):
                letter = {f"a{i}": bool(x >> i & 1) for i in range(sym.n_aps)}
                hits = [s for guard, s in got if bdd.let(letter, guard) == bdd.true]
                assert len(hits) == 1
            checked += 1
    assert checked > 100


def _reference_normalize(sym, u):
    """``_Symbolic.normalize`` as first written: every implied pair substituted through
    ``let`` (choosing by support size and node count), then the atom elimination."""
    core, bdd = sym.core, sym.bdd
    atoms = [(f"t{j}", j) for j in sym.temporal_support(u)]
    atoms += [(v, core.lit(int(v[1:]), True)) for v in sorted(bdd.support(u)) if v[0] == "p"]
    f = u
    if len(atoms) <= 1:
        return f
    for vi, i in atoms:
        if vi[0] != "t":
            continue
        for vj, j in atoms:
            if i != j and core.implies(i, j):
                xi, xj = bdd.var(vi), bdd.var(vj)
                fa = bdd.let({vi: xi & xj}, f)
                if vj[0] == "t":
                    fb = bdd.let({vj: xj | xi}, f)
                    if (len(bdd.support(fb)), fb.dag_size) < (len(bdd.support(fa)), fa.dag_size):
                        fa = fb
                f = fa
    for v, _ in atoms:
        pairs = [(vi, vj) for vi, i in atoms for vj, j in atoms
                 if i != j and core.implies(i, j) and v in (vi, vj)]
        if not pairs:
            continue
        c = bdd.true
        for vi, vj in pairs:
            c &= ~bdd.var(vi) | bdd.var(vj)
        values = sorted({False for vi, _ in pairs if vi == v} | {True for _, vj in pairs
                                                                 if vj == v})
        base = f & c
        for value in values:
            g = bdd.let({v: value}, f)
            if g != f and g & c == base:
                f = g
                break
    return f


def test_normalize_matches_reference():
    rng = np.random.default_rng(32)
    checked = 0
    for _, sym, _builder in _built_states(rng, 40):
        for u in list(sym._norm):
            sym._norm.clear()  # computed afresh, not read from the cache
            assert sym.normalize(u) == _reference_normalize(sym, u)
            checked += 1
    assert checked > 100


def test_constructions_agree_when_no_state_jumps():
    # translate(construction="auto") keeps the master automaton without building the
    # breakpoint one when no state needed a jump: the two are then the same automaton.
    from automata.translator import _translate_one

    rng = np.random.default_rng(33)
    same = 0
    for _ in range(60):
        phi = random_formula(rng, 4)
        try:
            _, _, jumped = _translate_one(phi, 2000, True, "master")
        except TranslationLimitError:
            continue
        if jumped:
            continue
        master = str(translate(phi, construction="master"))
        assert str(translate(phi, construction="breakpoint")) == master
        assert str(translate(phi)) == master
        same += 1
    assert same > 10
