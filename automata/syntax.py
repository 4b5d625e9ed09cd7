"""Text syntax of iLTL: a lark (LALR) grammar, the parser, and text and LaTeX printers.

Plain LTL is read as Spot reads it (``!``, ``&``, ``|``, ``->``, ``<->``, ``xor``, ``X``, ``F``,
``G``, ``U``, ``R``, ``W``, ``M``, ``true``, ``false``, ``1``, ``0``, identifiers, ``"quoted"``
propositions, ``F[n:m]``, ``G[n:m]``, ``X[n]``; ``GFa`` is ``G F a``). On top of it: bounded
``U[n:m]`` / ``R[n:m]``, the shorthand ``[<=T]`` for ``[0:T]`` (the paper's ``U_T``), and
relations over beliefs written inline::

    F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)
    G (b[s3]*b[s4] >= 0.02 -> F[0:5] entropy(b) <= 0.5)
    F G (0.1 - P(hazard))          # the paper's bare function: "> 0"

The parser builds formulas and sympy expressions directly from the parse (an inline
transformer: no recursion over the tree); no user string is ever given to ``eval``, ``exec``,
``sympify`` or ``parse_expr``. Numbers are exact Rationals built from their digits. Limits
against hostile input: :data:`MAX_LENGTH` characters, brackets nested at most
:data:`MAX_DEPTH` deep (checked by a scan before parsing), syntax trees at most
:data:`MAX_DEPTH` deep and arithmetic at most :data:`MAX_EXPR_DEPTH` deep, and bounds on the
size of numbers. Errors are :class:`FormulaSyntaxError` (a :class:`toolkit.errors.ParseError`)
and show the formula with a caret under the offending position. See ``docs/language.md``.
"""

from __future__ import annotations

import dataclasses
import functools
import re
import threading
from collections.abc import Callable
from typing import Any

import sympy
from lark import Lark, Token
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from automata.formula import (
    FALSE,
    TRUE,
    And,
    Const,
    Equiv,
    Finally,
    Formula,
    Globally,
    Implies,
    Next,
    Not,
    Or,
    Prop,
    Rel,
    Release,
    StrongRelease,
    Until,
    WeakUntil,
    Xor,
    fold,
)
from automata.propositions import (
    BeliefOf,
    EntropyOf,
    FormulaError,
    P,
    ProbOf,
    belief,
    check_expression,
    check_power,
    check_product,
    decimal_to_rational,
    entropy,
    min_max,
)
from toolkit.errors import FormulaSyntaxError

__all__ = [
    "parse",
    "parse_expression",
    "to_text",
    "to_latex",
    "expr_to_text",
    "expr_to_latex",
    "FormulaSyntaxError",
    "MAX_LENGTH",
    "MAX_DEPTH",
    "MAX_EXPR_DEPTH",
    "GRAMMAR",
]

#: Longest formula text accepted by :func:`parse` (characters).
MAX_LENGTH = 100_000
#: Deepest nesting of brackets and of formula syntax trees accepted by :func:`parse`.
MAX_DEPTH = 1000
#: Deepest nesting of arithmetic inside one relation.
MAX_EXPR_DEPTH = 100

GRAMMAR = r"""
start: formula

?formula: equiv
?equiv: or_
      | or_ IMPLIES equiv       -> implies
      | or_ EQUIV equiv         -> equiv
?or_: xor_
    | or_ OR xor_               -> or_
?xor_: and_
     | xor_ XOR and_            -> xor_
?and_: until
     | and_ AND until           -> and_
?until: unary
      | unary BINOP [bound] until    -> binary
?unary: relation
      | NOT unary               -> not_
      | UNOP [bound] unary      -> unary_temporal
?relation: sum
         | sum (RELOP sum)+     -> relation
?sum: product
    | sum PLUS product          -> add
    | sum MINUS product         -> sub
?product: neg
        | product STAR neg      -> mul
        | product SLASH neg     -> div
?neg: power
    | MINUS neg                 -> negate
?power: atom
      | atom POW neg            -> power
?atom: NUMBER                   -> number
     | "(" formula ")"
     | IDENT                    -> ident
     | STRING                   -> quoted
     | TRUE                     -> true
     | FALSE                    -> false
     | B_OPEN name "]"          -> belief
     | P_OPEN name ("," name)* ")"   -> prob
     | IDENT "(" formula ("," formula)* ")"   -> call
?name: NAME | STRING
bound: LSQB NUMBER ":" NUMBER "]"       -> b_range
     | LSQB NUMBER ":" [DOLLAR] "]"     -> b_from
     | LSQB RELOP NUMBER "]"            -> b_upto
     | LSQB NUMBER "]"                  -> b_single

IMPLIES: "->" | "=>"
EQUIV: "<->" | "<=>"
OR: "||" | "|" | "\\/"
AND: "&&" | "&" | "/\\"
XOR: "xor"
NOT: "!" | "~"
UNOP: "F" | "G" | "X"
BINOP: "U" | "R" | "W" | "M"
RELOP: "<=" | ">=" | "<" | ">"
PLUS: "+"
MINUS: "-"
STAR: "*"
SLASH: "/"
POW: "^" | "**"
TRUE: "true"
FALSE: "false"
LSQB: "["
DOLLAR: "$"
B_OPEN.2: /b[ \t\r\n]*\[/
P_OPEN.2: /P[ \t\r\n]*\(/
NUMBER: /(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?/
IDENT: /[a-zA-EH-LN-QSTVYZ_][a-zA-EH-WYZ0-9_]*/
STRING: /"(?:[^"\\]|\\[\s\S])*"/
NAME: /[^\s,()\[\]"]+/

%ignore /\s+/
"""

_KEYWORDS = frozenset({"true", "false", "xor"})
_IDENT_RE = re.compile(r"[a-zA-EH-LN-QSTVYZ_][a-zA-EH-WYZ0-9_]*")
_NAME_RE = re.compile(r'[^\s,()\[\]"\\]+')


# -- errors -----------------------------------------------------------------------------------


class _Problem(Exception):
    def __init__(self, message: str, pos: int) -> None:
        super().__init__(message)
        self.message = message
        self.pos = pos


# -- parse-time values ------------------------------------------------------------------------


class _V:
    """A parse value: a formula or an expression, with its start offset and tree depth."""

    __slots__ = ("f", "e", "pos", "depth", "acc", "kind")

    def __init__(self, f: Formula | None, e: Any, pos: int, depth: int) -> None:
        self.f = f
        self.e = e
        self.pos = pos
        self.depth = depth
        # operands of an n-ary operator still being collected (left recursion, in place)
        self.acc: list[Any] | None = None
        self.kind = ""


def _pos(x: Any) -> int:
    if isinstance(x, _V):
        return x.pos
    if isinstance(x, Token):
        return x.start_pos or 0
    return 0


_FUNCS: dict[str, tuple[int, int | None]] = {
    "exp": (1, 1),
    "log": (1, 1),
    "ln": (1, 1),
    "sqrt": (1, 1),
    "abs": (1, 1),
    "min": (1, None),
    "max": (1, None),
    "entropy": (1, 1),
}


class _Builder:
    """Inline LALR callbacks: build formulas and sympy expressions as rules are reduced."""

    def __init__(self) -> None:
        self.max_depth = MAX_DEPTH
        self.max_expr_depth = MAX_EXPR_DEPTH
        self.want_expr = False

    # helpers ------------------------------------------------------------------------------

    def _formula(self, f: Formula, pos: int, depth: int) -> _V:
        if depth > self.max_depth:
            raise _Problem(f"formula nested deeper than {self.max_depth} levels", pos)
        return _V(f, None, pos, depth)

    def _expr(self, e: Any, pos: int, depth: int) -> _V:
        if depth > self.max_expr_depth:
            raise _Problem(f"arithmetic nested deeper than {self.max_expr_depth} levels", pos)
        try:
            check_expression(e)
        except FormulaError as err:
            raise _Problem(str(err), pos) from None
        return _V(None, e, pos, depth)

    def _finalize(self, v: _V) -> None:
        if v.acc is None:
            return
        acc, kind = v.acc, v.kind
        v.acc = None
        if kind == "and":
            v.f = And(tuple(acc))
        elif kind == "or":
            v.f = Or(tuple(acc))
        elif kind == "add":
            v.e = self._checked(sympy.Add(*acc), v.pos)
        else:
            try:
                check_product(acc)
            except FormulaError as err:
                raise _Problem(str(err), v.pos) from None
            v.e = self._checked(sympy.Mul(*acc), v.pos)

    def _checked(self, e: Any, pos: int) -> Any:
        try:
            check_expression(e)
        except FormulaError as err:
            raise _Problem(str(err), pos) from None
        return e

    def _collect(self, kind: str, left: _V, item: Any, right: _V) -> _V:
        depth = 1 + max(left.depth, right.depth) if left.acc is None or left.kind != kind else (
            max(left.depth, right.depth + 1)
        )
        limit = self.max_depth if kind in ("and", "or") else self.max_expr_depth
        if depth > limit:
            what = "formula" if kind in ("and", "or") else "arithmetic"
            raise _Problem(f"{what} nested deeper than {limit} levels", right.pos)
        if left.acc is not None and left.kind == kind:
            left.acc.append(item)
            left.depth = depth
            return left
        first = self.as_formula(left) if kind in ("and", "or") else self.as_expr(left)
        v = _V(None, None, left.pos, depth)
        v.acc, v.kind = [first, item], kind
        return v

    def as_formula(self, v: _V) -> Formula:
        self._finalize(v)
        if v.f is not None:
            return v.f
        e = v.e
        if e.is_number:
            positive = e.is_positive
            if positive is not None:
                return TRUE if positive else FALSE
        try:
            return Rel(e, ">", sympy.Integer(0))
        except FormulaError as err:
            raise _Problem(str(err), v.pos) from None

    def as_expr(self, v: _V) -> Any:
        self._finalize(v)
        if v.e is not None:
            return v.e
        f = v.f
        if isinstance(f, Prop):
            raise _Problem(
                f"{to_text(f)!s} is a proposition, not a number; arithmetic is over b[state], "
                "P(states), entropy(b), numbers and functions",
                v.pos,
            )
        raise _Problem("expected a number or belief expression here, found a formula", v.pos)

    # formulas -----------------------------------------------------------------------------

    def start(self, c: list[Any]) -> _V:
        v: _V = c[0]
        self._finalize(v)
        if self.want_expr:
            return v
        return _V(self.as_formula(v), None, v.pos, v.depth)

    def _binop(self, cls: type, c: list[Any]) -> _V:
        left, right = c[0], c[2]
        f = cls(self.as_formula(left), self.as_formula(right))
        return self._formula(f, left.pos, 1 + max(left.depth, right.depth))

    def implies(self, c: list[Any]) -> _V:
        return self._binop(Implies, c)

    def equiv(self, c: list[Any]) -> _V:
        return self._binop(Equiv, c)

    def or_(self, c: list[Any]) -> _V:
        return self._collect("or", c[0], self.as_formula(c[2]), c[2])

    def and_(self, c: list[Any]) -> _V:
        return self._collect("and", c[0], self.as_formula(c[2]), c[2])

    def xor_(self, c: list[Any]) -> _V:
        return self._binop(Xor, c)

    def binary(self, c: list[Any]) -> _V:
        left, op, bound, right = c
        name = str(op)
        lo, hi = 0, None
        if bound is not None:
            if name in ("W", "M"):
                raise _Problem(f"{name} takes no bound (only U, R, F and G do)", bound[3])
            lo, hi = self._interval(name, bound)
        a, b = self.as_formula(left), self.as_formula(right)
        f: Formula
        if name == "U":
            f = Until(a, b, lo, hi)
        elif name == "R":
            f = Release(a, b, lo, hi)
        elif name == "W":
            f = WeakUntil(a, b)
        else:
            f = StrongRelease(a, b)
        return self._formula(f, left.pos, 1 + max(left.depth, right.depth))

    def not_(self, c: list[Any]) -> _V:
        v = c[1]
        return self._formula(Not(self.as_formula(v)), _pos(c[0]), v.depth + 1)

    def unary_temporal(self, c: list[Any]) -> _V:
        op, bound, v = c
        name = str(op)
        arg = self.as_formula(v)
        f: Formula
        if name == "X":
            n = 1
            if bound is not None:
                kind, lo, hi, where = bound
                if kind != "single":
                    raise _Problem("X takes a count, as in X[3] p", where)
                n = lo
            if n > self.max_depth:
                raise _Problem(f"X[{n}] is deeper than {self.max_depth} levels", _pos(op))
            for _ in range(n):
                arg = Next(arg)
            return self._formula(arg, _pos(op), v.depth + n)
        lo, hi = (0, None) if bound is None else self._interval(name, bound)
        f = Finally(arg, lo, hi) if name == "F" else Globally(arg, lo, hi)
        return self._formula(f, _pos(op), v.depth + 1)

    def _interval(self, name: str, bound: tuple[str, int, int | None, int]) -> tuple[
        int, int | None
    ]:
        kind, lo, hi, where = bound
        if kind == "single":
            raise _Problem(f"{name} takes an interval [lo:hi] or [<=T], not a count", where)
        if hi is not None and hi < lo:
            raise _Problem(f"empty interval [{lo}:{hi}]: the upper bound is below the lower",
                           where)
        return lo, hi

    # bounds -------------------------------------------------------------------------------

    def _int(self, tok: Token) -> int:
        s = str(tok)
        if not s.isdigit():
            raise _Problem(f"a bound must be a whole number, got {s}", _pos(tok))
        if len(s) > 30:
            raise _Problem("bound too large", _pos(tok))
        return int(s)

    def b_range(self, c: list[Any]) -> tuple[str, int, int | None, int]:
        return ("range", self._int(c[1]), self._int(c[2]), _pos(c[0]))

    def b_from(self, c: list[Any]) -> tuple[str, int, int | None, int]:
        return ("range", self._int(c[1]), None, _pos(c[0]))

    def b_upto(self, c: list[Any]) -> tuple[str, int, int | None, int]:
        if str(c[1]) != "<=":
            raise _Problem(f"a bound is [<=T] or [lo:hi], not [{c[1]}...]", _pos(c[1]))
        return ("range", 0, self._int(c[2]), _pos(c[0]))

    def b_single(self, c: list[Any]) -> tuple[str, int, int | None, int]:
        n = self._int(c[1])
        return ("single", n, n, _pos(c[0]))

    # relations and arithmetic -------------------------------------------------------------

    def relation(self, c: list[Any]) -> _V:
        vs, ops = c[0::2], c[1::2]
        exprs = [self.as_expr(v) for v in vs]
        rels: list[Formula] = []
        for i, op in enumerate(ops):
            try:
                rels.append(Rel(exprs[i], str(op), exprs[i + 1]))  # type: ignore[arg-type]
            except FormulaError as err:
                raise _Problem(str(err), _pos(op)) from None
        f = rels[0] if len(rels) == 1 else And(tuple(rels))
        return self._formula(f, vs[0].pos, 1 + max(v.depth for v in vs))

    def add(self, c: list[Any]) -> _V:
        return self._collect("add", c[0], self.as_expr(c[2]), c[2])

    def sub(self, c: list[Any]) -> _V:
        return self._collect("add", c[0], -self.as_expr(c[2]), c[2])

    def mul(self, c: list[Any]) -> _V:
        return self._collect("mul", c[0], self.as_expr(c[2]), c[2])

    def div(self, c: list[Any]) -> _V:
        x = self.as_expr(c[2])
        if x == 0:
            raise _Problem("division by zero", _pos(c[1]))
        return self._collect("mul", c[0], sympy.Pow(x, -1), c[2])

    def negate(self, c: list[Any]) -> _V:
        v = c[1]
        return self._expr(-self.as_expr(v), _pos(c[0]), v.depth + 1)

    def power(self, c: list[Any]) -> _V:
        base, expo = self.as_expr(c[0]), self.as_expr(c[2])
        try:
            check_power(base, expo)
        except FormulaError as err:
            raise _Problem(str(err), _pos(c[1])) from None
        if base == 0 and expo.is_number and expo.is_negative:
            raise _Problem("division by zero", _pos(c[1]))
        return self._expr(sympy.Pow(base, expo), c[0].pos, 1 + max(c[0].depth, c[2].depth))

    def number(self, c: list[Any]) -> _V:
        tok = c[0]
        try:
            r = decimal_to_rational(str(tok))
        except FormulaError as err:
            raise _Problem(str(err), _pos(tok)) from None
        return self._expr(r, _pos(tok), 1)

    def ident(self, c: list[Any]) -> _V:
        return self._formula(Prop(str(c[0])), _pos(c[0]), 1)

    def quoted(self, c: list[Any]) -> _V:
        name = _unquote(c[0])
        if not name:
            raise _Problem("empty proposition name", _pos(c[0]))
        return self._formula(Prop(name), _pos(c[0]), 1)

    def true(self, c: list[Any]) -> _V:
        return self._formula(TRUE, _pos(c[0]), 1)

    def false(self, c: list[Any]) -> _V:
        return self._formula(FALSE, _pos(c[0]), 1)

    def _names(self, toks: list[Any]) -> list[str]:
        out = []
        for t in toks:
            name = _unquote(t) if t.type == "STRING" else str(t)
            if not name:
                raise _Problem("empty state or region name", _pos(t))
            out.append(name)
        return out

    def belief(self, c: list[Any]) -> _V:
        (name,) = self._names(c[1:])
        return self._expr(belief(name), _pos(c[0]), 1)

    def prob(self, c: list[Any]) -> _V:
        return self._expr(P(*self._names(c[1:])), _pos(c[0]), 1)

    def call(self, c: list[Any]) -> _V:
        tok, args = c[0], c[1:]
        name = str(tok)
        if name not in _FUNCS:
            known = ", ".join(sorted(_FUNCS))
            raise _Problem(f"unknown function {name!r} (functions: {known})", _pos(tok))
        lo, hi = _FUNCS[name]
        if len(args) < lo or (hi is not None and len(args) > hi):
            want = str(lo) if lo == hi else f"at least {lo}"
            raise _Problem(f"{name} takes {want} argument(s), got {len(args)}", _pos(tok))
        depth = 1 + max(a.depth for a in args)
        if name == "entropy":
            a = args[0]
            if not (isinstance(a.f, Prop) and a.f.name == "b"):
                raise _Problem("entropy takes the belief: write entropy(b)", a.pos)
            return self._expr(entropy(), _pos(tok), 1)
        xs = [self.as_expr(a) for a in args]
        try:
            if name == "exp":
                e: Any = sympy.exp(xs[0])
            elif name in ("log", "ln"):
                if xs[0] == 0:
                    raise _Problem("log(0) is undefined", args[0].pos)
                e = sympy.log(xs[0])
            elif name == "sqrt":
                e = sympy.sqrt(xs[0])
            elif name == "abs":
                e = sympy.Abs(xs[0])
            else:  # sympy's own Min(*xs) compares every pair of arguments: see min_max
                e = min_max(sympy.Min if name == "min" else sympy.Max, xs)
        except (TypeError, ValueError) as err:
            raise _Problem(f"{name}: {err}", _pos(tok)) from None
        return self._expr(e, _pos(tok), depth)


def _unquote(tok: Any) -> str:
    body = str(tok)[1:-1]
    return re.sub(r"\\([\s\S])", r"\1", body)


_BUILDER = _Builder()
_LOCK = threading.Lock()


@functools.cache
def _parser() -> Lark:
    return Lark(
        GRAMMAR,
        parser="lalr",
        lexer="contextual",
        transformer=_BUILDER,
        maybe_placeholders=True,
        propagate_positions=False,
        cache=False,
    )


def _prescan(text: str, max_depth: int) -> None:
    depth = 0
    in_string = False
    escaped = False
    for i, ch in enumerate(text):
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
            continue
        if ch == '"':
            in_string = True
        elif ch in "([":
            depth += 1
            if depth > max_depth:
                raise FormulaSyntaxError(
                    f"brackets nested deeper than {max_depth} levels", text, i
                )
        elif ch in ")]":
            depth -= 1


_FRIENDLY = {
    "IDENT": "a proposition",
    "NUMBER": "a number",
    "STRING": "a quoted name",
    "NAME": "a state or region name",
    "$END": "the end",
}


def _describe_expected(expected: set[str]) -> str:
    if {"IDENT", "NUMBER"} <= expected:
        return "expected a formula or an expression"
    shown = []
    for name in sorted(expected):
        if name in _FRIENDLY:
            shown.append(_FRIENDLY[name])
            continue
        try:
            pat = _parser().get_terminal(name).pattern
        except KeyError:
            continue
        if pat.type == "str":
            shown.append(repr(pat.value))
        else:
            shown.append(name.lower())
    if not shown or len(shown) > 8:
        return ""
    return "expected " + ", ".join(shown)


def _lark_error(err: UnexpectedInput, text: str) -> FormulaSyntaxError:
    if isinstance(err, UnexpectedCharacters):
        pos = err.pos_in_stream or 0
        ch = text[pos] if pos < len(text) else ""
        return FormulaSyntaxError(f"unexpected character {ch!r}", text, pos)
    if isinstance(err, UnexpectedToken):
        tok = err.token
        expected = _describe_expected(set(err.expected))
        if tok.type == "$END":
            reason = "unexpected end of formula"
            pos = len(text)
        else:
            reason = f"unexpected {str(tok)!r}"
            pos = tok.start_pos or 0
        return FormulaSyntaxError(reason + ("; " + expected if expected else ""), text, pos)
    if isinstance(err, UnexpectedEOF):
        return FormulaSyntaxError("unexpected end of formula", text, len(text))
    return FormulaSyntaxError(str(err).splitlines()[0], text, 0)


def _run(
    text: str, max_length: int, max_depth: int, max_expr_depth: int, want_expr: bool = False
) -> _V:
    if not isinstance(text, str):
        raise TypeError(f"parse() needs a string, got {type(text).__name__}")
    if len(text) > max_length:
        raise FormulaSyntaxError(
            f"formula is {len(text)} characters long; the limit is {max_length}",
            text,
            max_length,
        )
    _prescan(text, max_depth)
    if not text.strip():
        raise FormulaSyntaxError("empty formula", text, 0)
    with _LOCK:
        parser = _parser()
        _BUILDER.max_depth = max_depth
        _BUILDER.max_expr_depth = min(max_expr_depth, max_depth)
        _BUILDER.want_expr = want_expr
        try:
            value: _V = parser.parse(text)  # type: ignore[assignment]
        except _Problem as p:
            raise FormulaSyntaxError(p.message, text, p.pos) from None
        except UnexpectedInput as err:
            raise _lark_error(err, text) from None
        except RecursionError:
            raise FormulaSyntaxError("formula nested too deeply", text, 0) from None
        finally:
            _BUILDER.max_depth = MAX_DEPTH
            _BUILDER.max_expr_depth = MAX_EXPR_DEPTH
            _BUILDER.want_expr = False
    return value


def parse(
    text: str,
    *,
    max_length: int = MAX_LENGTH,
    max_depth: int = MAX_DEPTH,
    max_expr_depth: int = MAX_EXPR_DEPTH,
) -> Formula:
    """Parse iLTL text into a :class:`Formula` (see ``docs/language.md`` for the grammar).

    Raises :class:`FormulaSyntaxError` (a :class:`toolkit.errors.ParseError`) for text that
    does not parse or exceeds the limits; the message shows the caret.

    Examples
    --------
    >>> phi = parse("G (P(hazard) < 0.1) & F (P(goal) > 0.8)")
    >>> phi
    parse('G (P(hazard) < 0.1) & F (P(goal) > 0.8)')
    >>> type(phi).__name__, to_text(phi)
    ('And', 'G (P(hazard) < 0.1) & F (P(goal) > 0.8)')
    >>> try:
    ...     parse("F (P(goal) > ")
    ... except FormulaSyntaxError as e:
    ...     print(e.line, e.column, str(e).splitlines()[0])
    1 14 1:14: unexpected end of formula; expected a formula or an expression
    """
    v = _run(text, max_length, max_depth, max_expr_depth)
    assert v.f is not None
    return v.f


def parse_expression(text: str, *, max_length: int = MAX_LENGTH) -> sympy.Expr:
    """Parse an arithmetic belief expression (``b[s1]*P(goal)``) into a sympy expression."""
    v = _run(text, max_length, MAX_DEPTH, MAX_EXPR_DEPTH, want_expr=True)
    if v.e is None:
        raise FormulaSyntaxError("expected an arithmetic expression, found a formula", text,
                                 v.pos)
    return v.e


# -- text printing ----------------------------------------------------------------------------

# formula precedence levels (higher binds tighter)
_L_EQUIV, _L_OR, _L_XOR, _L_AND, _L_UNTIL, _L_UNARY, _L_REL, _L_ATOM = 1, 2, 3, 4, 5, 6, 7, 8
# expression precedence levels
_E_ADD, _E_MUL, _E_NEG, _E_POW, _E_ATOM = 1, 2, 3, 4, 5


def _quote(name: str) -> str:
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _prop_text(name: str) -> str:
    if _IDENT_RE.fullmatch(name) and name not in _KEYWORDS:
        return name
    return _quote(name)


def _name_text(name: str) -> str:
    return name if _NAME_RE.fullmatch(name) else _quote(name)


def _decimal(r: sympy.Rational) -> str | None:
    """Exact decimal text of ``r`` if its denominator is 2^a 5^b, else None."""
    p, q = int(r.p), int(r.q)
    a = b = 0
    while q % 2 == 0:
        q //= 2
        a += 1
    while q % 5 == 0:
        q //= 5
        b += 1
    if q != 1:
        return None
    k = max(a, b)
    n = abs(p) * (2 ** (k - a)) * (5 ** (k - b))  # |r| = n / 10^k
    sign = "-" if p < 0 else ""
    if k == 0:
        return sign + str(n)
    digits = str(n)
    if k <= 12:
        digits = digits.rjust(k + 1, "0")
        return f"{sign}{digits[:-k]}.{digits[-k:]}"
    stripped = digits.rstrip("0")
    e = len(digits) - len(stripped) - k
    mant = stripped[0] + ("." + stripped[1:] if len(stripped) > 1 else "")
    return f"{sign}{mant}e{e + len(stripped) - 1}"


def _number_text(r: sympy.Rational) -> tuple[str, int]:
    if r.q == 1:
        return str(int(r.p)), (_E_NEG if r < 0 else _E_ATOM)
    d = _decimal(r)
    if d is not None:
        return d, (_E_NEG if r < 0 else _E_ATOM)
    return f"{int(r.p)}/{int(r.q)}", _E_MUL


def _minus(product_text: str) -> str:
    """``-`` before a product; ``-(a + b)*c`` would parse as ``(-a - b)*c``, so write
    ``-1*(a + b)*c`` when the product starts with a parenthesis."""
    return ("-1*" if product_text.startswith("(") else "-") + product_text


def _neg(e: Any) -> Any:
    """``-e`` without sympy rewriting it (``-Max(a, b)`` would become ``Min(-a, -b)``)."""
    if isinstance(e, sympy.Mul):
        coeff, rest = e.as_coeff_Mul()
        if coeff == -1:
            return rest
        return sympy.Mul(-coeff, rest)
    return -e


def _bounds_text(lo: int, hi: int | None) -> str:
    if lo == 0 and hi is None:
        return ""
    return f"[{lo}:{'$' if hi is None else hi}]"


_TEX_SPECIAL = {
    "\\": r"\textbackslash{}",
    "{": r"\{",
    "}": r"\}",
    "_": r"\_",
    "^": r"\^{}",
    "#": r"\#",
    "$": r"\$",
    "%": r"\%",
    "&": r"\&",
    "~": r"\~{}",
}


def _tex_name(name: str) -> str:
    return r"\text{" + "".join(_TEX_SPECIAL.get(c, c) for c in name) + "}"


def _tex_number(r: sympy.Rational) -> tuple[str, int]:
    text, level = _number_text(r)
    if "/" in text:
        sign = "-" if r < 0 else ""
        return sign + r"\frac{" + str(abs(int(r.p))) + "}{" + str(int(r.q)) + "}", _E_MUL
    if "e" in text:
        mant, exp = text.split("e")
        return mant + r" \cdot 10^{" + exp + "}", _E_MUL
    return text, level


def _tex_bounds(lo: int, hi: int | None) -> str:
    if lo == 0 and hi is None:
        return ""
    if lo == 0:
        return r"_{\le " + str(hi) + "}"
    if hi is None:
        return r"_{\ge " + str(lo) + "}"
    return "_{[" + str(lo) + "," + str(hi) + "]}"


# -- one printer, two notations -----------------------------------------------------------------
#
# Texts come with their precedence level (``_E_*`` for expressions, ``_L_*`` for formulas); an
# operand whose level is below what its place needs is parenthesised. The text notation reads
# back with :func:`parse`; the LaTeX one is the paper's.

_Text = tuple[str, int]


@dataclasses.dataclass(frozen=True)
class _Notation:
    """How a printer spells each construct; :func:`_expr` and :func:`_formula_node` do the
    rest (precedence and parentheses) the same way for both notations."""

    left: str  # parentheses
    right: str
    true: str
    false: str
    prop: Callable[[str], str]  # an abstract proposition's name
    relation: dict[str, str]  # < <= > >=
    negation: str  # before its operand
    unary: dict[type, str]  # X F G, before the bounds
    bounds: Callable[[int, int | None], str]
    binary: dict[type, str]  # & | xor -> <-> U R W M, with their spaces
    belief: Callable[[str], str]  # b[s]
    state: Callable[[str], str]  # a state or region name inside P(...)
    entropy: str
    e: str  # Euler's number
    number: Callable[[sympy.Rational], _Text]
    minus: Callable[[str], str]  # a leading minus sign, before a product
    product: Callable[[Any, _Notation], _Text]  # a sympy.Mul
    sqrt: tuple[str, str]
    reciprocal: Callable[[_Text, _Notation], _Text]  # 1/x
    power: Callable[[_Text, _Text, _Notation], _Text]  # base, exponent
    functions: dict[type[sympy.Basic], tuple[str, str, int]]  # exp log abs min max


def _paren(nt: _Notation, text: str) -> str:
    return nt.left + text + nt.right


def _wrap(nt: _Notation, s: _Text, level: int) -> str:
    return s[0] if s[1] >= level else _paren(nt, s[0])


def _expr(e: Any, nt: _Notation) -> _Text:
    """A belief expression in notation ``nt``, with its precedence level."""
    if isinstance(e, BeliefOf):
        return nt.belief(e.state), _E_ATOM
    if isinstance(e, ProbOf):
        return "P(" + ", ".join(nt.state(n) for n in e.states) + ")", _E_ATOM
    if isinstance(e, EntropyOf):
        return nt.entropy, _E_ATOM
    if isinstance(e, sympy.Rational):
        return nt.number(e)
    if e is sympy.E:
        return nt.e, _E_ATOM
    if isinstance(e, sympy.Add):
        parts: list[str] = []
        for i, t in enumerate(e.as_ordered_terms()):
            if t.could_extract_minus_sign():
                body = _wrap(nt, _expr(_neg(t), nt), _E_MUL)
                parts.append(nt.minus(body) if i == 0 else " - " + body)
            else:
                parts.append((" + " if i else "") + _wrap(nt, _expr(t, nt), _E_MUL))
        return "".join(parts), _E_ADD
    if isinstance(e, sympy.Mul):
        return nt.product(e, nt)
    if isinstance(e, sympy.Pow):
        base, expo = e.args
        if expo == sympy.Rational(1, 2):
            return nt.sqrt[0] + _expr(base, nt)[0] + nt.sqrt[1], _E_ATOM
        if expo.is_Rational and expo.is_negative:
            return nt.reciprocal(_expr(sympy.Pow(base, -expo), nt), nt)
        return nt.power(_expr(base, nt), _expr(expo, nt), nt)
    for kind, (open_, close, level) in nt.functions.items():
        if isinstance(e, kind):
            return open_ + ", ".join(_expr(a, nt)[0] for a in e.args) + close, level
    raise FormulaError(f"cannot print {type(e).__name__} {e}")


def _text_product(e: Any, nt: _Notation) -> _Text:
    coeff, _ = e.as_coeff_Mul()
    if coeff.is_negative:
        s = _expr(_neg(e), nt)
        if s[1] >= _E_NEG:
            return "-" + s[0], _E_NEG
        if s[1] == _E_MUL:
            return _minus(s[0]), _E_MUL
        return "-1*(" + s[0] + ")", _E_MUL
    # Each divisor is printed on its own (x/3/(b + 2)), so that the text parses back to
    # the same flat product: sympy would distribute 3*(b + 2) inside one divisor.
    numer: list[str] = []
    denom: list[_Text] = []
    for f in e.as_ordered_factors():
        if isinstance(f, sympy.Rational):
            if f.q != 1 and _decimal(f) is None:
                if f.p != 1:
                    numer.append(str(int(f.p)))
                denom.append((str(int(f.q)), _E_ATOM))
            else:
                numer.append(_number_text(f)[0])
        elif isinstance(f, sympy.Pow) and f.exp.is_Rational and f.exp.is_negative:
            denom.append(_expr(sympy.Pow(f.base, -f.exp), nt))
        else:
            numer.append(_wrap(nt, _expr(f, nt), _E_NEG))
    if not denom and len(numer) == 1:
        (single,) = e.as_ordered_factors()
        return _expr(single, nt)
    text = "*".join(numer) if numer else "1"
    for d in denom:
        text += "/" + _wrap(nt, d, _E_POW)
    return text, _E_MUL


def _tex_product(e: Any, nt: _Notation) -> _Text:
    coeff, _ = e.as_coeff_Mul()
    if coeff.is_negative:
        return "-" + _wrap(nt, _expr(_neg(e), nt), _E_MUL), _E_NEG
    numer: list[str] = []
    denom: list[str] = []
    for f in e.as_ordered_factors():
        if isinstance(f, sympy.Rational) and f.q != 1 and _decimal(f) is None:
            if f.p != 1:
                numer.append(str(int(f.p)))
            denom.append(str(int(f.q)))
        elif isinstance(f, sympy.Pow) and f.exp.is_Rational and f.exp.is_negative:
            denom.append(_wrap(nt, _expr(sympy.Pow(f.base, -f.exp), nt), _E_NEG))
        else:
            numer.append(_wrap(nt, _expr(f, nt), _E_NEG))
    top = r" \cdot ".join(numer) if numer else "1"
    if denom:
        return r"\frac{" + top + "}{" + r" \cdot ".join(denom) + "}", _E_ATOM
    return top, _E_MUL


_FormulaText = tuple[str, int, Formula]


def _operand(nt: _Notation, s: _FormulaText, level: int, under_temporal: bool) -> str:
    text, lvl, f = s
    if lvl < level or (under_temporal and isinstance(f, Rel)):
        return _paren(nt, text)
    return text


def _formula_node(nt: _Notation, f: Formula, kids: tuple[_FormulaText, ...]) -> _FormulaText:
    """One node of a formula in notation ``nt`` (for :func:`fold`), from its children's texts."""
    if isinstance(f, Const):
        return (nt.true if f.value else nt.false), _L_ATOM, f
    if isinstance(f, Prop):
        return nt.prop(f.name), _L_ATOM, f
    if isinstance(f, Rel):
        text = f"{_expr(f.lhs, nt)[0]} {nt.relation[f.op]} {_expr(f.rhs, nt)[0]}"
        return text, _L_REL, f
    if isinstance(f, Not):
        return nt.negation + _operand(nt, kids[0], _L_UNARY, True), _L_UNARY, f
    if isinstance(f, Next | Finally | Globally):
        op = nt.unary[type(f)]
        if not isinstance(f, Next):
            op += nt.bounds(f.lo, f.hi)
        return op + " " + _operand(nt, kids[0], _L_UNARY, True), _L_UNARY, f
    sep = nt.binary.get(type(f))
    if sep is None:
        raise FormulaError(f"cannot print {type(f).__name__}")
    if isinstance(f, And | Or):
        level = _L_AND if isinstance(f, And) else _L_OR
        return sep.join(_operand(nt, k, level + 1, False) for k in kids), level, f
    if isinstance(f, Xor):
        left = _operand(nt, kids[0], _L_XOR, False)
        return left + sep + _operand(nt, kids[1], _L_XOR + 1, False), _L_XOR, f
    right = kids[1]
    if isinstance(f, Implies | Equiv):  # right-associative
        same = type(right[2]) is type(f)
        r = _operand(nt, right, _L_EQUIV if same else _L_EQUIV + 1, False)
        return _operand(nt, kids[0], _L_EQUIV + 1, False) + sep + r, _L_EQUIV, f
    # U R W M: right-associative among equal operators with equal bounds
    if isinstance(f, Until | Release):
        sep = sep[:-1] + nt.bounds(f.lo, f.hi) + " "
    rf = right[2]
    same = type(rf) is type(f) and rf._data() == f._data()
    r = _operand(nt, right, _L_UNTIL if same else _L_UNTIL + 1, True)
    return _operand(nt, kids[0], _L_UNARY, True) + sep + r, _L_UNTIL, f


_TEXT = _Notation(
    left="(",
    right=")",
    true="true",
    false="false",
    prop=_prop_text,
    relation={op: op for op in ("<", "<=", ">", ">=")},
    negation="!",
    unary={Next: "X", Finally: "F", Globally: "G"},
    bounds=_bounds_text,
    binary={And: " & ", Or: " | ", Xor: " xor ", Implies: " -> ", Equiv: " <-> ",
            Until: " U ", Release: " R ", WeakUntil: " W ", StrongRelease: " M "},
    belief=lambda s: "b[" + _name_text(s) + "]",
    state=_name_text,
    entropy="entropy(b)",
    e="exp(1)",
    number=_number_text,
    minus=_minus,
    product=_text_product,
    sqrt=("sqrt(", ")"),
    reciprocal=lambda d, nt: ("1/" + _wrap(nt, d, _E_POW), _E_MUL),
    power=lambda b, x, nt: (_wrap(nt, b, _E_ATOM) + "^" + _wrap(nt, x, _E_POW), _E_POW),
    functions={sympy.exp: ("exp(", ")", _E_ATOM), sympy.log: ("log(", ")", _E_ATOM),
               sympy.Abs: ("abs(", ")", _E_ATOM), sympy.Min: ("min(", ")", _E_ATOM),
               sympy.Max: ("max(", ")", _E_ATOM)},
)

_LATEX = _Notation(
    left=r"\left(",
    right=r"\right)",
    true=r"\mathrm{true}",
    false=r"\mathrm{false}",
    prop=_tex_name,
    relation={"<": "<", "<=": r"\le", ">": ">", ">=": r"\ge"},
    negation=r"\lnot ",
    unary={Next: r"\bigcirc", Finally: r"\Diamond", Globally: r"\Box"},
    bounds=_tex_bounds,
    binary={And: r" \land ", Or: r" \lor ", Xor: r" \oplus ", Implies: r" \rightarrow ",
            Equiv: r" \leftrightarrow ", Until: r" \mathbin{\mathcal{U}} ",
            Release: r" \mathbin{\mathcal{R}} ", WeakUntil: r" \mathbin{\mathcal{W}} ",
            StrongRelease: r" \mathbin{\mathcal{M}} "},
    belief=lambda s: "b(" + _tex_name(s) + ")",
    state=_tex_name,
    entropy="H(b)",
    e="e",
    number=_tex_number,
    minus=lambda body: "-" + body,
    product=_tex_product,
    sqrt=(r"\sqrt{", "}"),
    reciprocal=lambda d, nt: (r"\frac{1}{" + d[0] + "}", _E_ATOM),
    power=lambda b, x, nt: ("{" + _wrap(nt, b, _E_ATOM) + "}^{" + x[0] + "}", _E_POW),
    functions={sympy.exp: (r"e^{", "}", _E_POW),
               sympy.log: (r"\log\left(", r"\right)", _E_ATOM),
               sympy.Abs: (r"\left|", r"\right|", _E_ATOM),
               sympy.Min: (r"\min\left(", r"\right)", _E_ATOM),
               sympy.Max: (r"\max\left(", r"\right)", _E_ATOM)},
)


def expr_to_text(e: Any) -> str:
    """The text of a belief expression, in the syntax :func:`parse` reads back."""
    return _expr(e, _TEXT)[0]


def expr_to_latex(e: Any) -> str:
    """LaTeX of a belief expression (``b(s)``, ``P(S)``, ``H(b)`` for the entropy)."""
    return _expr(e, _LATEX)[0]


def to_text(phi: Formula) -> str:
    """Canonical text of ``phi``, with minimal but safe parentheses; :func:`parse` reads it
    back to an equal formula. Relations under temporal operators are parenthesised:
    ``F G (P(hazard) < 0.1)``."""
    return fold(phi, functools.partial(_formula_node, _TEXT))[0]


def to_latex(phi: Formula) -> str:
    """LaTeX of ``phi`` in the paper's notation (``\\Diamond``, ``\\Box``, ``\\bigcirc``,
    ``\\mathcal{U}`` with subscript bounds), without surrounding ``$``."""
    return fold(phi, functools.partial(_formula_node, _LATEX))[0]
