"""Reading and writing LDBAs in the Hanoi Omega-Automata format (HOA v1).

The format is specified at https://adl.github.io/hoaf/. See ``docs/hoa.md`` for what is written
and what is read.

* :func:`to_hoa` writes an :class:`~automata.ldba.LDBA` as HOA text with explicit transition
  labels over AP indices and state-based Büchi acceptance. HOA has no epsilon-edges, so an
  epsilon-jump ``q -> t`` followed by a letter ``s`` is written as the letter edge
  ``q -s-> delta(t, s)``, the way Owl writes LDBAs (``docs/corrections.md``, section 2).
* :func:`from_hoa` reads a non-alternating HOA automaton with Büchi acceptance (state-based or
  transition-based) and rebuilds an LDBA with epsilon-edges, undoing that folding: the
  accepting component ``Q_A`` is the set of states from which only deterministic states can
  be reached (it must hold every accepting state), and every edge from the initial component
  ``Q_I`` into ``Q_A`` becomes an epsilon-jump to a state of ``Q_A`` whose letter edges are
  those edges. That last step is :func:`ldba_from_buchi`, for any semi-deterministic
  state-based Büchi automaton given by its edges.

The reader is a tokenizer and a recursive-descent parser of its own: no text is ever given to
``eval``. Syntax errors (and errors tied to a place in the text) are
:class:`toolkit.errors.ParseError` with ``file:line:column``; automata that are not
limit-deterministic are :class:`automata.ldba.LDBAError`, naming the state.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Sequence, Set
from typing import Any

from automata.ldba import LDBA, Edge, LDBAError, check_ldba, live_states, new_manager, reachable
from toolkit.errors import IltlError, ParseError

__all__ = ["to_hoa", "from_hoa", "ldba_from_buchi", "MAX_LABEL_DEPTH", "MAX_IMPLICIT_APS"]

#: Parentheses and negations nest at most this deep in a label or acceptance condition.
MAX_LABEL_DEPTH = 200
#: Implicit labels need ``2**n_aps`` edges per state; refuse them beyond this many APs.
MAX_IMPLICIT_APS = 16


# ================================================================================================
# writing
# ================================================================================================


def _quote(text: str) -> str:
    """A HOA (C-like) double-quoted string."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _folded_edges(ldba: LDBA) -> list[list[tuple[Any, int]]]:
    """Each state's letter edges with its epsilon-jumps folded in and parallel edges merged.

    ``q``'s edges are its own letter edges and, for each epsilon-target ``t``, the letter edges
    of ``t``: the jump ``q -> t`` followed by letter ``s`` becomes ``q -s-> delta(t, s)``.
    Edges to the same target are merged into one (their guards or-ed); false guards dropped.
    """
    bdd = ldba.bdd
    out: list[list[tuple[Any, int]]] = []
    for q in range(ldba.n_states):
        merged: dict[int, Any] = {}
        sources = [ldba.edges[q]] + [ldba.edges[t] for t in ldba.epsilon[q]]
        for edges in sources:
            for e in edges:
                merged[e.target] = merged[e.target] | e.guard if e.target in merged else e.guard
        out.append([(g, t) for t, g in merged.items() if g != bdd.false])
    return out


def _is_deterministic(bdd: Any, edges: Sequence[tuple[Any, int]]) -> bool:
    seen = bdd.false
    for g, _ in edges:
        if (seen & g) != bdd.false:
            return False
        seen |= g
    return True


def to_hoa(ldba: LDBA) -> str:
    """The HOA v1 text of ``ldba`` (no trailing newline).

    Epsilon-jumps are folded into letter edges (see the module docstring), so the text has
    ``n_states`` states numbered as in ``ldba``; a state that only epsilon-edges entered is
    unreachable in it. APs are written with :func:`automata.syntax.to_text`; labels are
    explicit Boolean formulas over AP indices (``t`` for true); acceptance is state-based
    Büchi (``{0}`` on accepting states). ``properties:`` says ``deterministic`` or
    ``semi-deterministic`` and ``complete`` only when the written automaton is so.
    """
    from automata.syntax import to_text

    bdd = ldba.bdd
    n = ldba.n_states
    folded = _folded_edges(ldba)
    det = [_is_deterministic(bdd, es) for es in folded]
    deterministic = all(det)
    # semi-deterministic: every state reachable from an accepting state is deterministic
    semi = all(det[q] for q in reachable([[t for _, t in es] for es in folded], ldba.accepting))
    complete = n > 0 and all(_union(bdd, es) == bdd.true for es in folded)

    props = ["trans-labels", "explicit-labels", "state-acc"]
    if deterministic:
        props.append("deterministic")
    elif semi:
        props.append("semi-deterministic")
    if complete:
        props.append("complete")

    lines = ["HOA: v1"]
    if ldba.name:
        lines.append(f"name: {_quote(ldba.name)}")
    lines.append('tool: "iltl"')
    lines.append(f"States: {n}")
    if n:
        lines.append(f"Start: {ldba.initial}")
    lines.append(" ".join([f"AP: {ldba.n_aps}", *(_quote(to_text(a)) for a in ldba.aps)]))
    lines.append("acc-name: Buchi")
    lines.append("Acceptance: 1 Inf(0)")
    lines.append("properties: " + " ".join(props))
    lines.append("--BODY--")
    for q in range(n):
        head = f"State: {q}"
        if ldba.state_names:
            head += " " + _quote(ldba.state_name(q))
        if q in ldba.accepting:
            head += " {0}"
        lines.append(head)
        for g, t in folded[q]:
            lines.append(f"[{ldba.guard_text(g)}] {t}")
    lines.append("--END--")
    return "\n".join(lines)


def _union(bdd: Any, edges: Sequence[tuple[Any, int]]) -> Any:
    u = bdd.false
    for g, _ in edges:
        u |= g
    return u


# ================================================================================================
# tokenizer
# ================================================================================================


@dataclasses.dataclass(frozen=True)
class _Tok:
    kind: str  # HEADER IDENT BOOL INT STRING ANAME BODY END EOF, or a punctuation character
    value: Any
    line: int
    column: int


_TOKEN_RE = re.compile(
    r"""
    (?P<ws>[ \t\r\n]+)
  | (?P<sep>--(?:BODY|END|ABORT)--)
  | (?P<header>[A-Za-z_][0-9A-Za-z_-]*:)
  | (?P<ident>[A-Za-z_][0-9A-Za-z_.-]*)
  | (?P<int>[0-9]+)
  | (?P<aname>@[0-9A-Za-z_-]+)
  | (?P<punct>[!&|()\[\]{}])
    """,
    re.VERBOSE,
)
_ESCAPES = {"n": "\n", "t": "\t", "r": "\r", "0": "\0"}


class _Lexer:
    """Turns HOA text into tokens; raises :class:`ParseError` with line and column."""

    def __init__(self, text: str, file: str) -> None:
        self.text = text
        self.file = file
        self.line_starts = [0] + [m.end() for m in re.finditer("\n", text)]

    def where(self, pos: int) -> tuple[int, int]:
        import bisect

        i = bisect.bisect_right(self.line_starts, pos) - 1
        return i + 1, pos - self.line_starts[i] + 1

    def error(self, message: str, pos: int) -> ParseError:
        line, col = self.where(pos)
        return ParseError(message, file=self.file, line=line, column=col)

    def tokens(self) -> list[_Tok]:
        text, pos, out = self.text, 0, []
        n = len(text)
        while pos < n:
            if text.startswith("/*", pos):
                pos = self._comment(pos)
                continue
            if text[pos] == '"':
                value, end = self._string(pos)
                out.append(self._tok("STRING", value, pos))
                pos = end
                continue
            m = _TOKEN_RE.match(text, pos)
            if m is None:
                raise self.error(f"unexpected character {text[pos]!r}", pos)
            kind = m.lastgroup
            s = m.group()
            if kind == "sep":
                if s == "--ABORT--":
                    raise self.error("the automaton was aborted by its producer (--ABORT--)", pos)
                out.append(self._tok(s[2:-2], s, pos))
            elif kind == "header":
                out.append(self._tok("HEADER", s[:-1], pos))
            elif kind == "ident":
                out.append(self._tok("BOOL" if s in ("t", "f") else "IDENT", s, pos))
            elif kind == "int":
                if len(s) > 10 or int(s) >= 2**31:
                    raise self.error(f"integer {s} is too large (HOA integers are < 2^31)", pos)
                out.append(self._tok("INT", int(s), pos))
            elif kind in ("aname", "punct"):
                out.append(self._tok("ANAME" if kind == "aname" else s, s, pos))
            pos = m.end()
        out.append(self._tok("EOF", None, n))
        return out

    def _tok(self, kind: str, value: Any, pos: int) -> _Tok:
        line, col = self.where(pos)
        return _Tok(kind, value, line, col)

    def _comment(self, start: int) -> int:
        depth, pos, text = 0, start, self.text
        while pos < len(text):
            if text.startswith("/*", pos):
                depth += 1
                pos += 2
            elif text.startswith("*/", pos):
                depth -= 1
                pos += 2
                if depth == 0:
                    return pos
            else:
                pos += 1
        raise self.error("unterminated comment /* ... */", start)

    def _string(self, start: int) -> tuple[str, int]:
        text, pos = self.text, start + 1
        chars: list[str] = []
        while pos < len(text):
            c = text[pos]
            if c == '"':
                return "".join(chars), pos + 1
            if c == "\\":
                if pos + 1 >= len(text):
                    break
                nxt = text[pos + 1]
                chars.append(_ESCAPES.get(nxt, nxt))
                pos += 2
                continue
            chars.append(c)
            pos += 1
        raise self.error("unterminated string", start)


# ================================================================================================
# parser
# ================================================================================================

# Label expressions and acceptance conditions are parsed into small trees of tuples:
# ("t",) ("f",) ("ap", i, tok) ("alias", name, tok) ("not", x) ("and", [xs]) ("or", [xs]);
# ("Inf"/"Fin", set, negated, tok) for acceptance atoms.


@dataclasses.dataclass
class _State:
    tok: _Tok
    name: str | None
    marks: frozenset[int]
    label: Any  # state label (a BDD) or None
    edges: list[tuple[Any, int, frozenset[int], _Tok]]  # (guard BDD, target, marks, token)


@dataclasses.dataclass
class _Automaton:
    """What the parser read, before the LDBA is built."""

    n_states: int
    start: int | None
    start_tok: _Tok | None
    aps: list[Any]  # the distinct atomic propositions, in order of first appearance
    bdd: Any
    accepting_marks: Callable[[frozenset[int]], bool]  # is an edge with these marks accepting
    states: dict[int, _State]
    name: str


#: The leaves of a label expression: t / f, an AP index, an @alias.
_LABEL_LEAVES: dict[str, Callable[[_Tok], Any]] = {
    "BOOL": lambda t: (t.value,),
    "INT": lambda t: ("ap", t.value, t),
    "ANAME": lambda t: ("alias", t.value, t),
}

#: Headers that may appear more than once.
_REPEATABLE = frozenset({"Start", "Alias", "properties"})


@dataclasses.dataclass
class _Header:
    """What the headers said (filled in as they are read)."""

    n_states: int | None = None
    starts: list[tuple[int, _Tok]] = dataclasses.field(default_factory=list)
    ap_names: list[tuple[str, _Tok]] | None = None
    aliases: dict[str, tuple[Any, _Tok]] = dataclasses.field(default_factory=dict)
    acceptance: tuple[int, Any, _Tok] | None = None
    acc_name: list[str] | None = None
    name: str = ""


class _Parser:
    def __init__(self, text: str, file: str) -> None:
        self.lexer = _Lexer(text, file)
        self.file = file
        self.toks = self.lexer.tokens()
        self.i = 0
        self.depth = 0
        self.n_sets = 0  # the number of acceptance sets, once the header is read

    # -- helpers ----------------------------------------------------------------------------

    @property
    def tok(self) -> _Tok:
        return self.toks[self.i]

    def advance(self) -> _Tok:
        t = self.toks[self.i]
        if t.kind != "EOF":
            self.i += 1
        return t

    def error(self, message: str, tok: _Tok | None = None) -> ParseError:
        tok = tok or self.tok
        return ParseError(message, file=self.file, line=tok.line, column=tok.column)

    def describe(self, tok: _Tok) -> str:
        if tok.kind == "EOF":
            return "end of input"
        if tok.kind == "HEADER":
            return f"header {tok.value + ':'!r}"
        if tok.kind == "STRING":
            return "a string"
        if tok.kind in ("BODY", "END"):
            return f"--{tok.kind}--"
        return repr(str(tok.value))

    def expect(self, kind: str, what: str) -> _Tok:
        if self.tok.kind != kind:
            raise self.error(f"expected {what}, found {self.describe(self.tok)}")
        return self.advance()

    # -- label expressions ------------------------------------------------------------------

    def _sum_of_products(self, atom: Callable[[], Any]) -> Any:
        """``atom (& atom)* (| atom (& atom)*)*``, ``&`` binding tighter: one atom, or
        ``("and", [...])`` and ``("or", [...])`` trees. One function for both levels, so that
        each nesting level costs few stack frames."""
        terms = []
        while True:
            factors = [atom()]
            while self.tok.kind == "&":
                self.advance()
                factors.append(atom())
            terms.append(factors[0] if len(factors) == 1 else ("and", factors))
            if self.tok.kind != "|":
                return terms[0] if len(terms) == 1 else ("or", terms)
            self.advance()

    def _nest(self) -> None:
        """Step over a ``!`` or ``(``, one level deeper (the caller steps back out)."""
        self.depth += 1
        if self.depth > MAX_LABEL_DEPTH:
            raise self.error(f"expression nested more than {MAX_LABEL_DEPTH} deep")
        self.advance()

    def _parenthesised(self, atom: Callable[[], Any]) -> Any:
        self._nest()
        out = self._sum_of_products(atom)
        self.expect(")", "')'")
        self.depth -= 1
        return out

    def label_expr(self) -> Any:
        return self._sum_of_products(self.label_atom)

    def label_atom(self) -> Any:
        t = self.tok
        leaf = _LABEL_LEAVES.get(t.kind)
        if leaf is not None:
            self.advance()
            return leaf(t)
        if t.kind == "!":
            self._nest()
            out = ("not", self.label_atom())
            self.depth -= 1
            return out
        if t.kind == "(":
            return self._parenthesised(self.label_atom)
        raise self.error(
            f"expected a label expression (t, f, an AP number, an @alias, '!' or '('), "
            f"found {self.describe(t)}"
        )

    # -- acceptance conditions --------------------------------------------------------------

    def acc_expr(self) -> Any:
        return self._sum_of_products(self.acc_atom)

    def acc_atom(self) -> Any:
        t = self.tok
        if t.kind == "BOOL":
            self.advance()
            return (t.value,)
        if t.kind == "(":
            return self._parenthesised(self.acc_atom)
        if t.kind == "IDENT" and t.value in ("Inf", "Fin"):
            self.advance()
            self.expect("(", "'(' after " + t.value)
            neg = False
            if self.tok.kind == "!":
                self.advance()
                neg = True
            k = self.expect("INT", "an acceptance set number")
            self.expect(")", "')'")
            return (t.value, k.value, neg, k)
        raise self.error(f"expected an acceptance condition (Inf(n), Fin(n), t, f, '('), "
                         f"found {self.describe(t)}")

    # -- the automaton ----------------------------------------------------------------------

    def automaton(self) -> _Automaton:
        """The whole automaton: header, ``--BODY--``, states, ``--END--``."""
        self._version()
        hd = self._headers()
        body = self.tok
        if body.kind != "BODY":
            raise self.error(f"expected a header or --BODY--, found {self.describe(body)}")
        self.advance()

        # atomic propositions, aliases, acceptance
        aps, ap_index = self._atomic_propositions(hd.ap_names or [])
        n_hoa_aps = len(hd.ap_names or [])
        bdd = new_manager(len(aps))
        alias_bdds: dict[str, Any] = {}
        for aname, (expr, _) in hd.aliases.items():
            alias_bdds[aname] = self._eval(expr, bdd, ap_index, n_hoa_aps, alias_bdds)
        accepting_marks = self._acceptance(hd.acceptance, hd.acc_name, body)

        states: dict[int, _State] = {}
        while self.tok.kind == "HEADER" and self.tok.value == "State":
            state = self._state(states, bdd, ap_index, n_hoa_aps, alias_bdds)
            states[state.tok.value] = state
        end = self.tok
        if end.kind != "END":
            raise self.error(f"expected 'State:' or --END--, found {self.describe(end)}")
        self.advance()
        if self.tok.kind != "EOF":
            raise self.error("text after --END--: from_hoa reads a single automaton")
        n_states, (start, start_tok) = self._state_numbers(hd, states)
        return _Automaton(n_states, start, start_tok, aps, bdd, accepting_marks, states, hd.name)

    def _version(self) -> None:
        first = self.tok
        if first.kind != "HEADER" or first.value != "HOA":
            raise self.error("expected 'HOA: v1' at the start of the automaton")
        self.advance()
        version = self.expect("IDENT", "a format version (v1)")
        if not re.fullmatch(r"v1(\.[0-9]+)?", version.value):
            raise self.error(f"unsupported HOA version {version.value!r} (this reader reads v1)",
                             version)

    def _headers(self) -> _Header:
        """The headers after ``HOA: v1``, up to ``--BODY--``."""
        hd = _Header()
        seen: dict[str, _Tok] = {}
        while self.tok.kind == "HEADER":
            h = self.advance()
            key = h.value
            if key in seen and key not in _REPEATABLE:
                raise self.error(f"header {key}: appears twice (first at line "
                                 f"{seen[key].line})", h)
            seen[key] = h
            if key == "HOA":
                raise self.error("'HOA:' may appear only once, at the start", h)
            if key in ("States", "Start", "AP", "Alias"):
                self._structure_header(key, hd)
            elif key == "Acceptance":
                count = self.expect("INT", "the number of acceptance sets")
                hd.acceptance = (count.value, self.acc_expr(), count)
            elif key == "acc-name":
                parts = [self.expect("IDENT", "an acceptance name").value]
                while self.tok.kind in ("IDENT", "INT", "BOOL"):
                    parts.append(str(self.advance().value))
                hd.acc_name = parts
            elif key == "name":
                hd.name = self.expect("STRING", "a double-quoted name").value
            elif key in ("tool", "properties") or key[0].islower():
                # informative headers: they do not change the automaton's language
                while self.tok.kind in ("IDENT", "INT", "BOOL", "STRING"):
                    self.advance()
            else:
                raise self.error(
                    f"unsupported header {key}: (a header starting with an upper-case letter "
                    "may change the automaton's meaning, so it cannot be ignored)", h)
        return hd

    def _structure_header(self, key: str, hd: _Header) -> None:
        """The value of a ``States:``, ``Start:``, ``AP:`` or ``Alias:`` header."""
        if key == "States":
            hd.n_states = self.expect("INT", "the number of states").value
        elif key == "Start":
            s = self.expect("INT", "an initial state number")
            if self.tok.kind == "&":
                raise self.error("Start: with '&' (a conjunction of initial states) is "
                                 "universal branching; alternating automata are not "
                                 "supported")
            hd.starts.append((s.value, s))
        elif key == "AP":
            count = self.expect("INT", "the number of atomic propositions")
            names: list[tuple[str, _Tok]] = []
            while self.tok.kind == "STRING":
                s = self.advance()
                names.append((s.value, s))
            if len(names) != count.value:
                raise self.error(f"AP: declares {count.value} atomic propositions but "
                                 f"lists {len(names)} names", count)
            hd.ap_names = names
        else:
            a = self.expect("ANAME", "an alias name (@name)")
            if a.value in hd.aliases:
                raise self.error(f"alias {a.value} is defined twice", a)
            expr = self.label_expr()
            self._check_aliases(expr, hd.aliases)
            hd.aliases[a.value] = (expr, a)

    def _state(self, states: dict[int, _State], bdd: Any, ap_index: list[int], n_aps: int,
               aliases: dict[str, Any]) -> _State:
        """One ``State:`` of the body with its edges (``states``: those read before)."""
        st_tok = self.advance()
        label = None
        if self.tok.kind == "[":
            label = self._label(bdd, ap_index, n_aps, aliases)
        q_tok = self.expect("INT", "a state number")
        q = q_tok.value
        if q in states:
            raise self.error(f"state {q} is defined twice (first at line "
                             f"{states[q].tok.line})", q_tok)
        sname = self.advance().value if self.tok.kind == "STRING" else None
        state = _State(q_tok, sname, self._acc_sig(), label, [])
        labeled: list[bool] = []
        while self.tok.kind in ("[", "INT"):
            guard = None
            if self.tok.kind == "[":
                if label is not None:
                    raise self.error(f"state {q} has a state label, so its edges may not "
                                     "have labels")
                guard = self._label(bdd, ap_index, n_aps, aliases)
            labeled.append(guard is not None)
            t_tok = self.expect("INT", "the target state of an edge")
            if self.tok.kind == "&":
                raise self.error("an edge to a conjunction of states ('&') is universal "
                                 "branching; alternating automata are not supported")
            emarks = self._acc_sig()
            state.edges.append((guard if guard is not None else label, t_tok.value,
                                emarks, t_tok))
        if labeled and any(labeled) and not all(labeled):
            raise self.error(f"state {q} mixes labeled and unlabeled edges", st_tok)
        if labeled and label is None and not any(labeled):
            self._implicit(state, bdd, n_aps, ap_index, st_tok)
        return state

    def _state_numbers(self, hd: _Header, states: dict[int, _State]
                       ) -> tuple[int, tuple[int | None, _Tok | None]]:
        """``States:`` (or the number of states used) and the initial state with its token,
        checking that every state named exists and that there is at most one initial one."""
        n_states = hd.n_states
        used: list[tuple[int, _Tok]] = [(q, s.tok) for q, s in states.items()]
        used += [(t, tok) for s in states.values() for (_, t, _, tok) in s.edges]
        used += hd.starts
        if n_states is None:
            n_states = 1 + max((q for q, _ in used), default=-1)
        for q, tok in used:
            if q >= n_states:
                raise self.error(f"state {q} does not exist (States: {n_states}, so states "
                                 f"are 0..{n_states - 1})", tok)
        distinct = sorted({s for s, _ in hd.starts})
        if len(distinct) > 1:
            raise self.error(f"{len(distinct)} initial states ({', '.join(map(str, distinct))}); "
                             "an LDBA has exactly one initial state", hd.starts[1][1])
        return n_states, (hd.starts[0] if hd.starts else (None, None))

    def _label(self, bdd: Any, ap_index: list[int], n_aps: int, aliases: dict[str, Any]) -> Any:
        self.advance()  # "["
        expr = self.label_expr()
        self.expect("]", "']' closing the label")
        return self._eval(expr, bdd, ap_index, n_aps, aliases)

    def _acc_sig(self) -> frozenset[int]:
        if self.tok.kind != "{":
            return frozenset()
        self.advance()
        marks = []
        while self.tok.kind == "INT":
            marks.append(self.advance())
        self.expect("}", "an acceptance set number or '}'")
        if marks:
            bad = [m for m in marks if m.value >= self.n_sets]
            if bad:
                raise self.error(f"acceptance set {bad[0].value} does not exist (Acceptance: "
                                 f"declares {self.n_sets} sets)", bad[0])
        return frozenset(m.value for m in marks)

    def _implicit(self, state: _State, bdd: Any, n_aps: int, ap_index: list[int],
                  st_tok: _Tok) -> None:
        """Implicit labels: the i-th edge reads the letter whose bit j is AP j (HOA spec)."""
        if n_aps > MAX_IMPLICIT_APS:
            raise self.error(f"state {state.tok.value} uses implicit labels with {n_aps} APs; "
                             f"only up to {MAX_IMPLICIT_APS} are supported", st_tok)
        want = 1 << n_aps
        if len(state.edges) != want:
            raise self.error(
                f"state {state.tok.value} has unlabeled edges (implicit labels), so it needs "
                f"exactly 2^{n_aps} = {want} edges, one per letter, but has {len(state.edges)}",
                st_tok)
        out = []
        for letter, (_, t, marks, tok) in enumerate(state.edges):
            g = bdd.true
            for j in range(n_aps):
                v = bdd.var(f"a{ap_index[j]}")
                g &= v if letter >> j & 1 else ~v
            out.append((g, t, marks, tok))
        state.edges = out

    def _check_aliases(self, expr: Any, aliases: dict[str, Any]) -> None:
        stack = [expr]
        while stack:
            e = stack.pop()
            if e[0] == "alias" and e[1] not in aliases:
                raise self.error(f"alias {e[1]} is not defined (an alias must be defined "
                                 "before it is used)", e[2])
            if e[0] == "not":
                stack.append(e[1])
            elif e[0] in ("and", "or"):
                stack.extend(e[1])

    def _eval(self, expr: Any, bdd: Any, ap_index: list[int], n_aps: int,
              aliases: dict[str, Any]) -> Any:
        kind = expr[0]
        if kind in ("t", "f"):
            return bdd.true if kind == "t" else bdd.false
        if kind == "ap":
            i = expr[1]
            if i >= n_aps:
                declared = f"0..{n_aps - 1}" if n_aps else "none"
                raise self.error(f"label refers to AP {i}, but AP: declares {n_aps} atomic "
                                 f"propositions ({declared})", expr[2])
            return bdd.var(f"a{ap_index[i]}")
        if kind == "alias":
            if expr[1] not in aliases:
                raise self.error(f"alias {expr[1]} is not defined", expr[2])
            return aliases[expr[1]]
        if kind == "not":
            return ~self._eval(expr[1], bdd, ap_index, n_aps, aliases)
        parts = [self._eval(e, bdd, ap_index, n_aps, aliases) for e in expr[1]]
        out = parts[0]
        for p in parts[1:]:
            out = out & p if kind == "and" else out | p
        return out

    def _atomic_propositions(self, names: list[tuple[str, _Tok]]) -> tuple[list[Any], list[int]]:
        """Parse AP names as iLTL atoms; equal atoms share one index (``ap_index[hoa_i]``)."""
        from automata.syntax import FormulaSyntaxError, parse

        aps: list[Any] = []
        index: dict[Any, int] = {}
        ap_index: list[int] = []
        for i, (text, tok) in enumerate(names):
            try:
                f = parse(text)
            except FormulaSyntaxError as err:
                raise self.error(f"AP {i} {_quote(text)} is not an iLTL atomic proposition: "
                                 f"{err.reason}", tok) from None
            except IltlError as err:
                raise self.error(f"AP {i} {_quote(text)} is not an iLTL atomic proposition: "
                                 f"{str(err).splitlines()[0]}", tok) from None
            if not f.is_atom:
                raise self.error(f"AP {i} {_quote(text)} is not a single atomic proposition "
                                 f"(it parses as the formula {f})", tok)
            if f not in index:
                index[f] = len(aps)
                aps.append(f)
            ap_index.append(index[f])
        return aps, ap_index

    def _acceptance(self, acceptance: tuple[int, Any, _Tok] | None, acc_name: list[str] | None,
                    body: _Tok) -> Callable[[frozenset[int]], bool]:
        """A predicate on an edge's marks: whether the edge is Büchi-accepting."""
        if acceptance is None:
            if acc_name and acc_name[0] == "Buchi":
                self.n_sets = 1
                return lambda marks: 0 in marks
            raise self.error("missing header Acceptance: (mandatory in HOA; for Büchi write "
                             "'Acceptance: 1 Inf(0)')", body)
        n_sets, cond, tok = acceptance
        self.n_sets = n_sets
        # cond is t, f, or a disjunction of Inf(x) / Inf(!x): Büchi on the union of sets
        atoms = cond[1] if cond[0] == "or" else [cond]
        if cond[0] in ("t", "f"):
            value = cond[0] == "t"
            return lambda marks: value
        if all(a[0] == "Inf" for a in atoms):
            for a in atoms:
                if a[1] >= n_sets:
                    raise self.error(f"acceptance set {a[1]} does not exist (Acceptance: "
                                     f"declares {n_sets} sets)", a[3])
            sets = [(a[1], a[2]) for a in atoms]
            return lambda marks: any((k in marks) != neg for k, neg in sets)
        named = f" ({' '.join(acc_name)})" if acc_name else ""
        raise self.error(f"unsupported acceptance condition {_acc_text(cond)}{named}: only "
                         "Büchi acceptance (Acceptance: 1 Inf(0)) is supported", tok)


def _acc_text(cond: Any) -> str:
    kind = cond[0]
    if kind in ("t", "f"):
        return kind
    if kind in ("Inf", "Fin"):
        return f"{kind}({'!' if cond[2] else ''}{cond[1]})"
    op = " & " if kind == "and" else " | "
    return op.join(f"({_acc_text(c)})" if c[0] in ("and", "or") else _acc_text(c)
                   for c in cond[1])


# ================================================================================================
# building the LDBA
# ================================================================================================


def from_hoa(text: str, *, file: str = "<string>", assume_good_for_mdps: bool = False) -> LDBA:
    """Read one HOA v1 automaton with Büchi acceptance into an :class:`LDBA`.

    Supported: the headers ``HOA``, ``States`` (optional: it is then inferred), ``Start``
    (one initial state; none means the empty language), ``AP`` (names parsed as iLTL atoms by
    :func:`automata.syntax.parse`; equal atoms are merged), ``Alias``, ``Acceptance`` (Büchi:
    ``Inf(0)``, also ``t``, ``f`` and disjunctions of ``Inf(x)``/``Inf(!x)``), ``acc-name``,
    ``name``, ``tool``, ``properties`` and any lower-case header (ignored); explicit, state
    and implicit labels; state-based and transition-based acceptance marks; comments;
    ``--ABORT--`` (an error). Transition-based acceptance is made state-based by giving the
    targets of accepting edges an accepting copy; states that are unreachable or cannot reach
    an accepting cycle are dropped.

    The result's accepting component ``Q_A`` is the largest set of states closed under
    successors and deterministic: the states from which no nondeterministic state can be
    reached. It must hold every accepting state ("not semi-deterministic" otherwise). Edges
    from the other states ``Q_I`` into ``Q_A`` are grouped into sets with disjoint guards,
    and each group becomes an epsilon-jump to a ``Q_A`` state with exactly those letter edges
    (an existing state with the same edges, else a fresh non-accepting one, shared between
    states that need the same one): the inverse of the folding :func:`to_hoa` does. The
    edges that stay within ``Q_I`` must be deterministic ("not limit-deterministic"
    otherwise).

    Good for MDPs: a limit-deterministic automaton can accept the right language and still
    make the verifier's ``"optimal"`` epsilon rule wrong, when its jumps must guess the future
    (see ``docs/hoa.md``). Whether an imported automaton is good for MDPs is not checked, so
    the result is marked ``good_for_mdps=True`` only when it has no epsilon-edges (it is then
    deterministic: nothing to guess) or when the caller passes ``assume_good_for_mdps=True``
    (the caller's responsibility: for instance for Owl's ``ltl2ldba`` automata, built for
    MDPs). Otherwise :func:`toolkit.policy.as_controller` refuses the ``"optimal"`` rule on
    it. This holds for the text :func:`to_hoa` writes too: HOA has no place for the mark.

    Raises :class:`toolkit.errors.ParseError` (``file:line:column: message``) for text that
    is not valid or not supported HOA, and :class:`LDBAError` for an automaton that is not
    limit-deterministic.
    """
    if not isinstance(text, str):
        raise LDBAError(f"from_hoa expects HOA text (str), got {type(text).__name__}")
    aut = _Parser(text, file).automaton()
    ldba = _build(aut, file)
    trusted = bool(assume_good_for_mdps) or ldba.is_deterministic
    return ldba if ldba.good_for_mdps == trusted else dataclasses.replace(
        ldba, good_for_mdps=trusted)


def _letter_text(bdd: Any, guard: Any, aps: Sequence[Any]) -> str:
    """One letter of ``guard``, as the list of its true APs."""
    from automata.syntax import to_text

    pick = bdd.pick(guard) or {}
    true = [to_text(aps[int(v[1:])]) for v, val in sorted(pick.items()) if val]
    return "{" + ", ".join(true) + "}"


_Node = tuple[int, bool]  # a HOA state, and whether it is its accepting copy


def _build(aut: _Automaton, file: str) -> LDBA:
    """The LDBA of a parsed automaton: acceptance made state-based, states that are
    unreachable or cannot reach an accepting cycle dropped, then :func:`ldba_from_buchi`."""
    aps = tuple(aut.aps)
    if aut.start is None:
        # no initial state: the empty language (as the translator writes it)
        return LDBA.empty(aps, aut.bdd, aut.name)
    init: _Node = (aut.start, False)
    succ, accepting = _state_based(aut, init)
    good = live_states(succ, accepting)  # every node is reachable from init
    if init not in good:
        return LDBA.empty(aps, aut.bdd, aut.name)
    nodes = sorted(good)
    num = {v: i for i, v in enumerate(nodes)}
    names = []
    for q, flag in nodes:
        st = aut.states.get(q)
        base = st.name if st is not None and st.name is not None else str(q)
        names.append(base + " [accepting copy]" if flag else base)
    return ldba_from_buchi(
        aps, aut.bdd, num[init],
        [[(g, num[w]) for w, g in succ[v].items() if w in good] for v in nodes],
        {num[v] for v in accepting if v in good},
        names=names, name=aut.name, file=file,
        labels=[f"state {q}" + (" (its copy entered by accepting edges)" if flag else "")
                for q, flag in nodes],
    )


def _state_based(aut: _Automaton, init: _Node) -> tuple[dict[_Node, dict[_Node, Any]],
                                                         set[_Node]]:
    """Transition-based acceptance made state-based, on the part reachable from ``init``:
    the successors of each node (target -> guard, parallel edges or-ed) and the accepting
    nodes. A state all of whose edges accept is an accepting state; the target of another
    accepting edge gets an accepting copy (flag True) with the same edges."""
    bdd = aut.bdd
    # HOA state -> (guard, target, accepting edge?) list
    # (states that the body does not list have no edges)
    trans: dict[int, list[tuple[Any, int, bool]]] = {
        q: [(g, t, bool(aut.accepting_marks(st.marks | m))) for g, t, m, _ in st.edges
            if g != bdd.false]
        for q, st in aut.states.items()
    }
    all_acc = {q: bool(es) and all(a for _, _, a in es) for q, es in trans.items()}
    succ: dict[_Node, dict[_Node, Any]] = {}
    todo = [init]
    while todo:
        node = todo.pop()
        if node in succ:
            continue
        q, _ = node
        out: dict[_Node, Any] = {}
        for g, t, acc in trans.get(q, []):
            m = (t, acc and not all_acc[q] and not all_acc.get(t, False))
            out[m] = out[m] | g if m in out else g
            if m not in succ:
                todo.append(m)
        succ[node] = out
    return succ, {v for v in succ if all_acc.get(v[0], False) or v[1]}


def ldba_from_buchi(aps: Sequence[Any], bdd: Any, initial: int,
                    edges: Sequence[Sequence[tuple[Any, int]]], accepting: Set[int], *,
                    names: Sequence[str] = (), name: str = "", file: str = "",
                    labels: Sequence[str] | None = None) -> LDBA:
    """The LDBA of a semi-deterministic state-based Büchi automaton without epsilon-edges.

    ``edges[q]`` lists ``(guard, target)`` (BDDs of ``bdd`` over the letter variables of
    :func:`automata.ldba.new_manager`), ``accepting`` the Büchi states. The accepting component
    ``Q_A`` is the largest successor-closed deterministic set (the states from which no
    nondeterministic state is reachable); it must hold the accepting states. Each state of the
    rest, ``Q_I``, keeps its edges within ``Q_I`` (they must be deterministic) and gets one
    epsilon-jump per group of its edges into ``Q_A`` with disjoint guards, to a ``Q_A`` state
    with exactly those edges: an existing one, else a fresh non-accepting state (named
    ``eps0``, ``eps1``, ...), shared between states that need the same one. This undoes the
    folding of :func:`to_hoa`; :func:`from_hoa` builds its result so.

    ``names`` become the state names; ``labels[q]`` is how errors name state ``q`` (default
    ``state q``), after ``file``. Raises :class:`LDBAError` ("not semi-deterministic", "not
    limit-deterministic") when there is no such LDBA.
    """
    n = len(edges)
    where = f"{file}: " if file else ""
    text = list(labels) if labels is not None else [f"state {i}" for i in range(n)]
    nondet = {i: bad for i in range(n) if (bad := _overlap(bdd, edges[i])) is not None}
    qa = _deterministic_part(edges, nondet, accepting, text, where, bdd, aps)
    # Q_I: the rest; its letter edges within Q_I must be deterministic, its edges into Q_A
    # become epsilon-jumps to Q_A states carrying them (the inverse of to_hoa's folding)
    by_edges: dict[frozenset[tuple[int, int]], int] = {}
    for i in sorted(qa):
        by_edges.setdefault(_edge_key(edges[i]), i)
    fresh: list[list[tuple[Any, int]]] = []
    new_edges: list[Sequence[tuple[Any, int]]] = []
    epsilon: list[list[int]] = []
    for i in range(n):
        if i in qa:
            new_edges.append(edges[i])
            epsilon.append([])
            continue
        inner = [(g, t) for g, t in edges[i] if t not in qa]
        bad = _overlap(bdd, inner)
        if bad is not None:
            t1, t2, both = bad
            raise LDBAError(
                f"{where}not limit-deterministic: {text[i]} has overlapping edges to "
                f"{text[t1]} and {text[t2]} (on letter {_letter_text(bdd, both, aps)}), "
                "and all three can reach nondeterministic states; outside the deterministic "
                "accepting part an LDBA may branch only by epsilon-jumps into it")
        eps: list[int] = []
        for grp in _disjoint_groups(bdd, [(g, t) for g, t in edges[i] if t in qa]):
            gk = _edge_key(grp)
            if gk not in by_edges:
                by_edges[gk] = n + len(fresh)
                fresh.append(grp)
            if by_edges[gk] not in eps:
                eps.append(by_edges[gk])
        new_edges.append(inner)
        epsilon.append(eps)
    new_edges += fresh
    epsilon += [[] for _ in fresh]
    ldba = LDBA(
        aps=tuple(aps),
        initial=initial,
        edges=tuple(tuple(Edge(g, t) for g, t in es) for es in new_edges),
        epsilon=tuple(tuple(e) for e in epsilon),
        accepting=frozenset(accepting),
        initial_component=frozenset(set(range(n)) - qa),
        bdd=bdd,
        state_names=(*names, *(f"eps{k}" for k in range(len(fresh)))) if names else (),
        name=name,
    )
    check_ldba(ldba)
    return ldba


def _overlap(bdd: Any, es: Sequence[tuple[Any, int]]) -> tuple[int, int, Any] | None:
    """The first two edges with overlapping guards: their targets and the common letters."""
    for a in range(len(es)):
        for b in range(a):
            both = es[a][0] & es[b][0]
            if both != bdd.false:
                return es[b][1], es[a][1], both
    return None


def _edge_key(es: Sequence[tuple[Any, int]]) -> frozenset[tuple[int, int]]:
    return frozenset((int(g), t) for g, t in es)


def _disjoint_groups(bdd: Any, es: Sequence[tuple[Any, int]]) -> list[list[tuple[Any, int]]]:
    """``es`` split greedily, in order, into groups whose guards are pairwise disjoint."""
    groups: list[list[tuple[Any, int]]] = []
    unions: list[Any] = []
    for g, t in es:
        for k, u in enumerate(unions):
            if (u & g) == bdd.false:
                groups[k].append((g, t))
                unions[k] = u | g
                break
        else:
            groups.append([(g, t)])
            unions.append(g)
    return groups


def _deterministic_part(edges: Sequence[Sequence[tuple[Any, int]]],
                        nondet: dict[int, tuple[int, int, Any]], accepting: Set[int],
                        text: Sequence[str], where: str, bdd: Any, aps: Sequence[Any]
                        ) -> set[int]:
    """``Q_A``: the states from which no state of ``nondet`` is reachable (the largest
    successor-closed deterministic set). Raises :class:`LDBAError` naming the first
    nondeterministic state reachable from an accepting state outside it."""
    back: list[list[int]] = [[] for _ in edges]
    for i, es in enumerate(edges):
        for _, t in es:
            back[t].append(i)
    qa = set(range(len(edges))) - reachable(back, nondet)
    for a in sorted(accepting - qa):
        # breadth first, so the error names the nearest nondeterministic state
        seen_i, frontier = {a}, [a]
        while frontier:
            i = frontier.pop(0)
            if i in nondet:
                t1, t2, both = nondet[i]
                via = "" if i == a else f" and is reachable from the accepting {text[a]}"
                raise LDBAError(
                    f"{where}not semi-deterministic: {text[i]} has overlapping edges to "
                    f"{text[t1]} and {text[t2]} (on letter "
                    f"{_letter_text(bdd, both, aps)}){via}; states reachable from accepting "
                    "states must be deterministic")
            for _, t in edges[i]:
                if t not in seen_i:
                    seen_i.add(t)
                    frontier.append(t)
    return qa
