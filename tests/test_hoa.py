"""HOA export and import (automata.hoa): round trips on random formulas, hand-written inputs,
the folding of epsilon-jumps and its inverse, and the errors for invalid or unsupported HOA."""

from __future__ import annotations

import copy
import dataclasses
import functools
import itertools
import pickle
import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_gfm import GUESS as COIN_GUESS

from automata import formula as fm
from automata.hoa import from_hoa, ldba_from_buchi, to_hoa
from automata.ldba import LDBA, LDBAError, check_ldba, new_manager
from automata.semantics import evaluate
from automata.syntax import parse, to_text
from automata.translator import TranslationLimitError, translate
from toolkit.errors import ParseError

NAMES = "abc"
PROPS = [fm.prop(n) for n in NAMES]


# -- helpers ---------------------------------------------------------------------------------


def relabel(x: int, aut: LDBA, names: str = NAMES) -> int:
    """A letter over ``names`` (bit i: ``names[i]``) in ``aut``'s own AP order, by AP text."""
    return sum(1 << i for i, ap in enumerate(aut.aps) if x >> names.index(to_text(ap)) & 1)


def accepts(aut: LDBA, prefix: list[int], loop: list[int], names: str = NAMES) -> bool:
    return aut.accepts([relabel(x, aut, names) for x in prefix],
                       [relabel(x, aut, names) for x in loop])


def lassos(n_letters: int, max_prefix: int = 2, max_loop: int = 3):
    """Every lasso word with a prefix of at most ``max_prefix`` and a loop of at most
    ``max_loop`` letters from ``0 .. n_letters - 1``."""
    letters = range(n_letters)
    for lp in range(max_prefix + 1):
        for ll in range(1, max_loop + 1):
            for prefix in itertools.product(letters, repeat=lp):
                for loop in itertools.product(letters, repeat=ll):
                    yield list(prefix), list(loop)


def letter_names(x: int, names: str) -> set[str]:
    return {n for i, n in enumerate(names) if x >> i & 1}


def same_language_as(aut: LDBA, formula: str, names: str, **kw: int) -> None:
    """``aut`` accepts exactly the lasso words (of ``lassos(**kw)``) that satisfy ``formula``."""
    phi = parse(formula)
    for prefix, loop in lassos(1 << len(names), **kw):
        want = evaluate(phi, [letter_names(x, names) for x in prefix],
                        [letter_names(x, names) for x in loop])
        assert accepts(aut, prefix, loop, names) == want, (formula, prefix, loop)


def body_lines(hoa: str) -> list[str]:
    return hoa.split("--BODY--\n", 1)[1].rsplit("\n--END--", 1)[0].splitlines()


HEAD = 'HOA: v1\nStates: {n}\nStart: 0\nAP: {aps}\nacc-name: Buchi\nAcceptance: 1 Inf(0)\n'


def hoa(body: str, n: int = 2, aps: str = '1 "a"', head: str = HEAD) -> str:
    return head.format(n=n, aps=aps) + "--BODY--\n" + body.strip() + "\n--END--\n"


# -- random round trips ----------------------------------------------------------------------

_unary = [lambda a: ~a, fm.X, fm.F, fm.G]
_binary = [
    lambda a, b: a & b, lambda a, b: a | b, fm.implies, fm.iff, fm.xor,
    fm.U, fm.R, fm.W, fm.M,
]


def _grow(children: st.SearchStrategy[fm.Formula]) -> st.SearchStrategy[fm.Formula]:
    unary = st.tuples(st.sampled_from(_unary), children).map(lambda t: t[0](t[1]))
    binary = st.tuples(st.sampled_from(_binary), children, children).map(
        lambda t: t[0](t[1], t[2]))
    return unary | binary


formulas = st.recursive(st.sampled_from(PROPS), _grow, max_leaves=6)
words = st.tuples(st.lists(st.integers(0, 7), max_size=4),
                  st.lists(st.integers(0, 7), min_size=1, max_size=4))

def _export_import_preserves_acceptance(phi: fm.Formula, ws: list, checked: list[int]) -> None:
    try:
        aut = translate(phi)
    except TranslationLimitError:  # pragma: no cover - not with six leaves
        return
    text = to_hoa(aut)
    back = from_hoa(text)
    check_ldba(back)
    assert "--END--" in text and back.n_aps == aut.n_aps
    for prefix, loop in ws:
        assert accepts(back, prefix, loop) == accepts(aut, prefix, loop), (
            f"{phi} on {prefix} ({loop})^w\n{text}")
    checked.append(len(ws))
    # exporting the re-imported automaton and importing it again changes nothing
    assert to_hoa(from_hoa(to_hoa(back))) == to_hoa(back)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(phi=formulas, ws=st.lists(words, min_size=16, max_size=16))
def test_export_import_preserves_acceptance(phi, ws):
    _export_import_preserves_acceptance(phi, ws, [])


def test_round_trip_checks_words():
    # The property above must not pass by checking nothing (every example returning early):
    # run its body on a run of its own and count the words it compared.
    checked: list[int] = []

    @settings(max_examples=25, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(phi=formulas, ws=st.lists(words, min_size=16, max_size=16))
    def run(phi, ws):
        _export_import_preserves_acceptance(phi, ws, checked)

    run()
    assert len(checked) >= 20 and sum(checked) >= 20 * 16


@pytest.mark.parametrize("text", ["G(a -> F b)", "F G a | G F b", "a U (b R c)", "G F a & F G b",
                                  "X(a W b) M c", "true", "false", "G a", "F a"])
def test_classic_round_trips_on_all_short_words(text):
    aut = translate(parse(text))
    back = from_hoa(to_hoa(aut))
    for prefix, loop in lassos(8, max_prefix=1, max_loop=2):
        assert accepts(back, prefix, loop) == accepts(aut, prefix, loop), (text, prefix, loop)


# -- export ----------------------------------------------------------------------------------

PAPER = "F G (P(S1) < 0.1) | F G (P(S2) > 0.8)"


def test_paper_example_export():
    aut = translate(parse(PAPER))
    assert len(aut.epsilon_edges) == 2
    text = to_hoa(aut)
    head = text.split("--BODY--")[0].splitlines()
    assert head[0] == "HOA: v1"
    assert f'name: "{PAPER}"' in head
    assert f"Start: {aut.initial}" in head and "States: 3" in head
    assert 'AP: 2 "P(S1) < 0.1" "P(S2) > 0.8"' in head
    assert "acc-name: Buchi" in head and "Acceptance: 1 Inf(0)" in head
    props = next(h for h in head if h.startswith("properties:")).split()[1:]
    assert {"trans-labels", "explicit-labels", "state-acc", "semi-deterministic"} <= set(props)
    assert "deterministic" not in props and "complete" not in props
    # no epsilon: every body line is a state or a labelled letter edge to one state
    for line in body_lines(text):
        assert re.fullmatch(r'State: \d+( "[^"]*")?( \{0\})?|\[[0-9t!&| ()]+\] \d+', line), line
    # the jumps are folded into the initial state's letter edges
    q0 = aut.initial
    block = text.split(f"State: {q0} ")[1].split("State:")[0]
    targets = sorted(int(x) for x in re.findall(r"\] (\d+)", block))
    assert targets == sorted([q0, *aut.epsilon[q0]])
    assert str(aut) == text and aut.to_hoa() == text
    # and importing unfolds them again: the same automaton
    back = from_hoa(text)
    assert back.n_states == 3 and len(back.epsilon_edges) == 2
    assert back.accepting == aut.accepting and back.initial_component == aut.initial_component
    assert [to_text(a) for a in back.aps] == ["P(S1) < 0.1", "P(S2) > 0.8"]
    assert isinstance(back.aps[0], fm.Rel)
    assert back.name == PAPER and to_hoa(back) == text


def test_deterministic_and_complete_properties():
    text = to_hoa(translate(parse("G F a")))
    props = re.search(r"properties: (.*)", text).group(1).split()
    assert "deterministic" in props and "complete" in props
    assert "semi-deterministic" not in props


def test_zero_aps_and_true_labels():
    aut = translate(parse("true"))
    text = to_hoa(aut)
    assert "AP: 0\n" in text and "[t] " in text
    back = from_hoa(text)
    assert back.n_aps == 0 and back.accepts([], [0])


def test_zero_states():
    empty = LDBA((fm.prop("a"),), 0, (), (), frozenset(), frozenset(), new_manager(1))
    text = to_hoa(empty)
    assert "States: 0" in text and "Start:" not in text and 'AP: 1 "a"' in text
    assert text.endswith("--BODY--\n--END--")
    back = from_hoa(text)  # no initial state: the empty language
    assert not back.accepting and not any(back.edges) and not back.accepts([], [1])


def test_unsatisfiable_formula():
    aut = translate(parse("a & !a"))
    back = from_hoa(to_hoa(aut))
    assert not back.accepting and not back.accepts([], [0])


def test_quotes_and_backslashes_are_escaped():
    a, b = fm.prop('say "hi"'), fm.prop("back\\slash")
    aut = translate(fm.G(fm.F(a)) & fm.F(b))
    text = to_hoa(aut)
    assert r'"\"say \\\"hi\\\"\""' in text
    back = from_hoa(text)
    assert set(back.aps) == {a, b}


# -- import: hand-written automata -----------------------------------------------------------


def test_state_based_buchi():
    # GF a, deterministic with an accepting state
    aut = from_hoa(hoa("""
        State: 0 "wait"
        [0] 1
        [!0] 0
        State: 1 "seen a" {0}
        [0] 1
        [!0] 0
    """))
    assert aut.is_deterministic and aut.n_states == 2 and aut.accepting == {1}
    assert aut.state_names == ("wait", "seen a")
    same_language_as(aut, "G F a", "a")


def test_transition_based_buchi():
    # GF a with one state and an accepting edge: the edge's target gets an accepting copy
    aut = from_hoa(hoa("""
        State: 0
        [0] 0 {0}
        [!0] 0
    """, n=1))
    assert aut.is_deterministic and aut.n_states == 2 and len(aut.accepting) == 1
    same_language_as(aut, "G F a", "a")


def test_mixed_state_and_transition_acceptance_without_states_header():
    # the HOA specification's example for GFa | G(b <-> Xa); it has no States: header
    text = """HOA: v1
name: "GFa | G(b <-> Xa)"
Start: 0
acc-name: Buchi
Acceptance: 1 Inf(0)
AP: 2 "a" "b"
properties: explicit-labels trans-labels
--BODY--
State: 0
 [t] 1
 [1] 2
 [!1] 3
State: 1 "GFa"
 [0] 1 {0}
 [!0] 1
State: 2 "a & G(b <-> Xa)" {0}
 [0&1] 2
 [0&!1] 3
State: 3 "!a & G(b <-> Xa)" {0}
 [!0&1] 2
 [!0&!1] 3
--END--"""
    aut = from_hoa(text)
    assert aut.name == "GFa | G(b <-> Xa)"
    assert not aut.is_deterministic and aut.initial in aut.initial_component
    same_language_as(aut, "G F a | G(b <-> X a)", "ab", max_prefix=2, max_loop=2)


def test_aliases_comments_and_spacing():
    text = """HOA: v1 /* a comment /* nested */ still a comment */
States: 2 Start: 0 AP: 2 "a" "b"
Alias: @a 0
Alias: @b 1
Alias: @ab @a & @b
acc-name: Buchi Acceptance: 1 Inf(0)
--BODY--
State: 0 [@ab] 1 [!@ab] 0
State: 1 {0} [@ab | !(@a | @b)] 1
--END--"""
    aut = from_hoa(text)
    same_language_as(aut, "!(a & b) U (a & b & X G(a <-> b))", "ab", max_prefix=2, max_loop=2)


def test_true_label_and_implicit_labels():
    explicit = from_hoa(hoa("""
        State: 0
        [!0 | !1] 0
        [0&1] 1
        State: 1 {0}
        [!0] 1
        [0] 0
    """, aps='2 "a" "b"'))
    # the same automaton with implicit labels for state 1: letters !a!b, a!b, !ab, ab
    implicit = from_hoa(hoa("""
        State: 0
        [!0 | !1] 0
        [0&1] 1
        State: 1 {0}
        1 0 1 0
    """, aps='2 "a" "b"'))
    for prefix, loop in lassos(4):
        assert explicit.accepts(prefix, loop) == implicit.accepts(prefix, loop)
    assert any(explicit.accepts(p, lp) for p, lp in lassos(4))


def test_state_labels():
    # state labels are labels of all outgoing edges: F G a with state 1 labelled a
    aut = from_hoa(hoa("""
        State: [t] 0
        0 1
        State: [0] 1 {0}
        1
    """))
    # the jump reads any letter before entering state 1: a fresh state carries that edge
    assert aut.n_states == 3 and len(aut.epsilon_edges) == 1
    same_language_as(aut, "F G a", "a")


def test_owl_style_ldba_for_FG_a():
    text = """HOA: v1
tool: "owl ltl2ldba" "21.0"
name: "FG a"
States: 2
Start: 0
acc-name: Buchi
Acceptance: 1 Inf(0)
properties: trans-labels explicit-labels trans-acc semi-deterministic
AP: 1 "a"
--BODY--
State: 0
[t] 0
[0] 1
State: 1
[0] 1 {0}
--END--"""
    aut = from_hoa(text)
    check_ldba(aut)
    # exactly the LDBA of the paper's construction: wait in 0, jump to 1, stay while a
    assert aut.n_states == 2 and aut.initial_component == {0} and aut.accepting == {1}
    assert aut.epsilon_edges == [(0, 1)]
    same_language_as(aut, "F G a", "a", max_prefix=3, max_loop=3)
    ref = translate(parse("F G a"))
    for prefix, loop in lassos(2, 3, 3):
        assert aut.accepts(prefix, loop) == ref.accepts(prefix, loop)
    # export folds the jump back: the same text, with state-based acceptance
    assert "[0] 1" in to_hoa(aut).split("State: 0")[1].split("State: 1")[0]


def test_fresh_jump_states_are_deduplicated():
    # both initial-component states enter the accepting part by an edge [0&1] 2 that no
    # accepting-component state has: one fresh state serves both
    body = """
        State: 0
        [!0] 0
        [0] 1
        [0&1] 2
        State: 1
        [t] 1
        [0&1] 2
        [1] 3
        State: 2 {0}
        [1] 2
        State: 3 {0}
        [!0] 3
    """
    aut = from_hoa(hoa(body, n=4, aps='2 "a" "b"'))
    check_ldba(aut)
    fresh = {q for q, n in enumerate(aut.state_names) if n.startswith("eps")}
    assert len(fresh) == 2 and not fresh & aut.accepting
    shared = set(aut.epsilon[0]) & set(aut.epsilon[1])
    assert len(shared) == 1 and shared <= fresh
    assert aut.initial_component == {0, 1} and aut.accepting == {2, 3}
    nba = {0: [(lambda x: not x & 1, 0), (lambda x: x & 1, 1), (lambda x: x & 3 == 3, 2)],
           1: [(lambda x: True, 1), (lambda x: x & 3 == 3, 2), (lambda x: x & 2, 3)],
           2: [(lambda x: x & 2, 2)], 3: [(lambda x: not x & 1, 3)]}
    for prefix, loop in lassos(4, 2, 2):
        assert aut.accepts(prefix, loop) == nba_accepts(nba, {2, 3}, prefix, loop)


def nba_accepts(edges, accepting, prefix, loop) -> bool:
    """A plain nondeterministic Büchi acceptor from state 0, for cross-checking."""
    word = prefix + loop
    n, start = len(word), len(prefix)

    def succ(node):
        q, pos = node
        nxt = pos + 1 if pos + 1 < n else start
        return [(t, nxt) for guard, t in edges[q] if guard(word[pos])]

    def reach(sources):
        seen, todo = set(sources), list(sources)
        while todo:
            for m in succ(todo.pop()):
                if m not in seen:
                    seen.add(m)
                    todo.append(m)
        return seen

    return any(node[0] in accepting and node in reach(succ(node)) for node in reach([(0, 0)]))


def test_equal_aps_are_merged():
    aut = from_hoa(hoa("""
        State: 0
        [0 & !1] 0
        State: 1
    """, aps='2 "P(S1) < 0.1" "0.1 > P(S1)"'))
    assert aut.n_aps == 1 and to_text(aut.aps[0]) == "P(S1) < 0.1"


def test_unknown_lowercase_headers_are_ignored():
    text = hoa("State: 0 {0}\n[t] 0", n=1).replace("--BODY--", 'spot-extra: 1 "x" y t\n--BODY--')
    assert from_hoa(text).accepts([], [1])


# -- import: errors ------------------------------------------------------------------------


def error(text: str, exc: type[Exception] = ParseError, file: str = "x.hoa") -> str:
    with pytest.raises(exc) as info:
        from_hoa(text, file=file)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


GOOD = hoa("State: 0\n[t] 0\n[0] 1\nState: 1 {0}\n[0] 1")


def test_missing_headers():
    assert error(GOOD.replace("HOA: v1\n", "")).startswith("x.hoa:1:1: expected 'HOA: v1'")
    msg = error(GOOD.replace("Acceptance: 1 Inf(0)\n", "").replace("acc-name: Buchi\n", ""))
    assert "missing header Acceptance:" in msg
    # acc-name: Buchi alone is accepted as Acceptance: 1 Inf(0)
    assert from_hoa(GOOD.replace("Acceptance: 1 Inf(0)\n", "")).accepting
    # States: is optional in HOA: inferred from the body
    assert from_hoa(GOOD.replace("States: 2\n", "")).n_states == 2


@pytest.mark.parametrize("acc, name", [
    ("2 Inf(0) & Inf(1)", "generalized-Buchi 2"),
    ("1 Fin(0)", "co-Buchi"),
    ("2 (Fin(0) & Inf(1))", "Rabin 1"),
])
def test_bad_acceptance(acc, name):
    text = GOOD.replace("Acceptance: 1 Inf(0)", f"Acceptance: {acc}").replace(
        "acc-name: Buchi", f"acc-name: {name}")
    msg = error(text)
    assert "unsupported acceptance condition" in msg and name in msg
    assert re.match(r"x\.hoa:6:\d+: ", msg)


@pytest.mark.parametrize("acc, marks", [
    ("2 Inf(1)", ("", "{1}")),
    ("1 Inf(!0)", ("{0}", "")),
    ("2 Inf(0) | Inf(1)", ("", "{1}")),
    ("2 (Inf(1))", ("", "{1}")),
])
def test_other_buechi_like_acceptance(acc, marks):
    text = hoa(f"State: 0 {marks[0]}\n[t] 0\n[0] 1\nState: 1 {marks[1]}\n[0] 1").replace(
        "Acceptance: 1 Inf(0)", f"Acceptance: {acc}").replace("acc-name: Buchi\n", "")
    same_language_as(from_hoa(text), "F G a", "a")


def test_trivial_acceptance():
    all_words = hoa("State: 0\n[t] 0", n=1).replace("Acceptance: 1 Inf(0)", "Acceptance: 0 t")
    same_language_as(from_hoa(all_words), "true", "a")
    body = "State: 0\n[t] 0\n[0] 1\nState: 1\n[0] 1"
    none = hoa(body).replace("Acceptance: 1 Inf(0)", "Acceptance: 0 f")
    assert not from_hoa(none).accepting


def test_two_start_lines():
    msg = error(GOOD.replace("Start: 0\n", "Start: 0\nStart: 1\n"))
    assert "2 initial states" in msg and "exactly one initial state" in msg
    assert msg.startswith("x.hoa:4:")
    assert "alternating" in error(GOOD.replace("Start: 0", "Start: 0&1"))


def test_label_referencing_missing_ap():
    msg = error(GOOD.replace('AP: 1 "a"', 'AP: 2 "a" "b"').replace("[0] 1\nState: 1",
                                                                      "[0 & !5] 1\nState: 1"))
    assert "AP 5" in msg and "declares 2" in msg
    assert msg.startswith("x.hoa:10:7:")


def test_not_semi_deterministic():
    text = hoa("""
        State: 0
        [t] 1
        State: 1 {0}
        [0] 1
        [t] 0
    """)
    msg = error(text, LDBAError)
    assert msg.startswith("x.hoa: not semi-deterministic: state 1 has overlapping edges")
    assert "{a}" in msg


def test_not_limit_deterministic():
    # F F G a written with two nondeterministic waiting states
    text = hoa("""
        State: 0
        [t] 0
        [t] 1
        State: 1
        [t] 1
        [0] 2
        State: 2 {0}
        [0] 2
    """, n=3)
    msg = error(text, LDBAError)
    assert "not limit-deterministic: state 0 has overlapping edges to state 0 and state 1" in msg


# Syntax errors: each row edits GOOD (``old`` becomes ``new``; ``\n`` is a newline) and gives
# where the error is reported and words of its message, separated by " | ".
SYNTAX_ERRORS = r"""
[0] 1\n                | [0] 1 $\n               | x.hoa:10:7:  | unexpected character '$'
"a"                    | "a                      | x.hoa:4:7:   | unterminated string
--BODY--               | /* oops\n--BODY--       | x.hoa:7:1:   | unterminated comment
[0] 1\n                | [0] 1\n--ABORT--\n      | x.hoa:11:1:  | aborted
[0] 1\n                | [0 &] 1\n               | x.hoa:10:5:  | expected a label expression
[0] 1\n                | [0] 1 & 0\n             | x.hoa:10:7:  | universal branching
--END--\n              | --END--\nHOA: v1        | x.hoa:14:1:  | single automaton
[0] 1\n                | [0] 7\n                 | x.hoa:10:5:  | state 7 does not exist
State: 1 {0}           | State: 0 {0}            | x.hoa:11:8:  | defined twice
{0}                    | {3}                     | x.hoa:11:11: | acceptance set 3 does not exist
States: 2              | States: 2\nStates: 2    | x.hoa:3:1:   | appears twice
States: 2              | Weird: 2                | x.hoa:2:1:   | unsupported header Weird:
HOA: v1                | HOA: v2                 | x.hoa:1:6:   | unsupported HOA version
AP: 1 "a"              | AP: 2 "a"               | x.hoa:4:5:   | declares 2 atomic propositions
"a"                    | "a & b"                 | x.hoa:4:7:   | not a single atomic proposition
"a"                    | "P(S1) <"               | x.hoa:4:7:   | AP 0 "P(S1) <" is not an iLTL
Start: 0               | Start: 0\nAlias: @x @y  | x.hoa:4:11:  | alias @y is not
[0] 1\n                | 1\n                     | x.hoa:8:1:   | mixes labeled and unlabeled
State: 1 {0}\n[0] 1    | State: 1 {0}\n1         | x.hoa:11:1:  | exactly 2^1 = 2 edges
State: 1 {0}           | State: [0] 1 {0}        | x.hoa:12:1:  | has a state label
"""


def _syntax_errors() -> list[tuple[str, str, str]]:
    rows = []
    for line in SYNTAX_ERRORS.strip().splitlines():
        old, new, where, words = (cell.strip().replace("\\n", "\n") for cell in line.split(" | "))
        assert old in GOOD, old
        rows.append((GOOD.replace(old, new), where, words))
    return rows


@pytest.mark.parametrize("text, where, words", _syntax_errors())
def test_syntax_errors_name_the_position(text, where, words):
    msg = error(text)
    assert msg.startswith(where) and words in msg, msg


def test_ldba_from_buchi_builds_what_from_hoa_reads():
    bdd = new_manager(1)
    a = bdd.var("a0")
    edges = [[(bdd.true, 0), (a, 1)], [(a, 1)]]  # GOOD's edges: 0 waits, then jumps into G a
    aut = ldba_from_buchi([parse("a")], bdd, 0, edges, {1}, names=["0", "1"])
    assert to_hoa(aut) == to_hoa(from_hoa(GOOD))
    assert aut.epsilon == ((1,), ()) and aut.initial_component == {0}
    with pytest.raises(LDBAError, match="not semi-deterministic: state 1 has overlapping"):
        ldba_from_buchi([parse("a")], bdd, 0, [[(a, 1)], [(a, 1), (bdd.true, 0)]], {1})


def test_non_string_input():
    with pytest.raises(LDBAError, match="expects HOA text"):
        from_hoa(b"HOA: v1")  # type: ignore[arg-type]


def test_hostile_inputs_give_clean_errors():
    deep = GOOD.replace("[0] 1\n", "[" + "!" * 5000 + "0] 1\n", 1)
    assert "nested more than" in error(deep)
    parens = GOOD.replace("[0] 1\n", "[" + "(" * 5000 + "0" + ")" * 5000 + "] 1\n", 1)
    assert "nested more than" in error(parens)
    assert "too large" in error(GOOD.replace("States: 2", "States: 99999999999"))
    # a huge declared state count costs nothing when the states are not listed
    assert from_hoa(GOOD.replace("States: 2", "States: 2000000000")).n_states == 2
    long_conj = GOOD.replace("[0] 1\n", "[" + "&".join(["0"] * 5000) + "] 1\n", 1)
    assert from_hoa(long_conj).n_states == 2


@functools.cache
def _mangle_source() -> str:
    return to_hoa(translate(parse("G(a -> F b) | F G c")))


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_mangled_hoa_never_crashes(data):
    """Cutting, duplicating or replacing a piece of valid HOA gives an automaton or a clean
    one-line error, never another exception."""
    src = _mangle_source()
    i = data.draw(st.integers(0, len(src)))
    j = data.draw(st.integers(i, min(len(src), i + 12)))
    piece = data.draw(st.sampled_from(["", src[i:j] * 2, "0", "!", "&", "[", "]", "{0}", "@x",
                                       '"', "/*", "State: 9", "--END--", "Start: 1", "\n"]))
    text = src[:i] + piece + src[j:]
    try:
        aut = from_hoa(text)
    except (ParseError, LDBAError) as err:
        assert "\n" not in str(err)
    else:
        check_ldba(aut)


# -- good for MDPs: which automata the verifier may resolve by maximising --------------------

# GUESS accepts every word, but the jump from state 0 must guess the second letter (verified
# on a coin flip in tests/test_gfm.py); here over the proposition "a".
GUESS = COIN_GUESS.replace('AP: 1 "P(heads) > 0.5"', 'AP: 1 "a"')


def test_imported_automata_with_jumps_are_not_trusted():
    guess = from_hoa(GUESS)
    assert guess.epsilon_edges and not guess.good_for_mdps and not guess.trusted_for_optimal
    same_language_as(guess, "true", "a")  # all words: the trouble is not the language
    assert from_hoa(GUESS, assume_good_for_mdps=True).good_for_mdps
    assert guess.to_dict()["good_for_mdps"] is False
    # the translator's automata are trusted; their HOA text, re-imported, is not (HOA has
    # no place for the mark) unless it is deterministic
    paper = translate(parse(PAPER))
    assert paper.good_for_mdps and paper.epsilon_edges and paper.to_dict()["good_for_mdps"]
    back = from_hoa(to_hoa(paper))
    assert not back.good_for_mdps and not back.trusted_for_optimal
    det = from_hoa(to_hoa(translate(parse("G F a & G b"))))
    assert det.is_deterministic and det.good_for_mdps and det.trusted_for_optimal
    # deterministic automata need no mark: nothing to guess
    assert dataclasses.replace(det, good_for_mdps=False).trusted_for_optimal


@pytest.mark.parametrize("assume", [False, True])
def test_copies_and_pickles_keep_the_automaton_and_its_mark(assume):
    for aut in (translate(parse(PAPER)), from_hoa(GUESS, assume_good_for_mdps=assume)):
        for other in (copy.copy(aut), copy.deepcopy(aut), pickle.loads(pickle.dumps(aut)),
                      dataclasses.replace(aut)):
            assert other.good_for_mdps == aut.good_for_mdps
            assert to_hoa(other) == to_hoa(aut) and other.to_text() == aut.to_text()
            assert other.aps == aut.aps and other.epsilon == aut.epsilon
            check_ldba(other)
            for prefix, loop in lassos(1 << aut.n_aps, max_prefix=1, max_loop=2):
                assert other.accepts(prefix, loop) == aut.accepts(prefix, loop)
    # a pickle has its own BDD manager, a shallow copy shares the immutable one
    aut = translate(parse(PAPER))
    assert pickle.loads(pickle.dumps(aut)).bdd is not aut.bdd and copy.copy(aut).bdd is aut.bdd
