"""Atomic propositions over beliefs: belief symbols, exact numbers, checked sympy expressions.

An iLTL atomic proposition is a real function ``f`` of the belief ``b`` (a point of the simplex
over the model's states); the paper's convention is "``f`` holds at ``b`` iff ``f(b) > 0``"
(eq. ``def:iltl syntax``). Users also write relations directly (``P(hazard) < 0.1``); those
become :class:`automata.formula.Rel` atoms, built from the sympy expressions of this module.

Expressions are sympy expressions over three kinds of *belief symbols*:

* ``b[s]`` (:class:`BeliefOf`) -- the belief of one state, by name (or index, see below);
* ``P(S)`` (:class:`ProbOf`) -- the sum of ``b`` over a set of states: named regions and/or
  states, e.g. ``P(hazard)``, ``P(s1, s2)``;
* ``entropy(b)`` (:class:`EntropyOf`) -- ``-sum_s b[s] log b[s]`` (with ``0 log 0 = 0``).

Before binding to a model, a name is just a string; :func:`bind_expression` resolves it:
inside ``P(...)`` a name is a region if the model has such a region, else a state; inside
``b[...]`` it is a state. A name that is no state name but a non-negative integer is a state
index (models built from counts name their states ``"0"``, ``"1"``, ... anyway).

The allowed operations are ``+ - * /``, powers, ``exp``, ``log``, ``sqrt``, ``min``, ``max`` and
``abs`` (see :func:`check_expression`). Numbers are exact: decimals are sympy Rationals built
by :func:`decimal_to_rational` from their digits (``0.1`` is ``1/10``), and floats coming from
Python code are converted the same way from their shortest decimal form.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Iterable
from fractions import Fraction
from typing import TYPE_CHECKING, Any

import sympy

from toolkit.errors import FormulaError, ModelError

if TYPE_CHECKING:
    from toolkit.model import POMDP

__all__ = [
    "BeliefSymbol",
    "BeliefOf",
    "ProbOf",
    "EntropyOf",
    "FormulaError",
    "belief",
    "P",
    "entropy",
    "decimal_to_rational",
    "to_expr",
    "check_expression",
    "belief_symbols",
    "Feature",
    "BoundExpression",
    "bind_expression",
    "MAX_NUMBER_BITS",
]

#: Numbers in expressions (numerators and denominators) may have at most this many bits;
#: larger ones are refused, so that a hostile ``9^9^9`` cannot make sympy compute for hours.
MAX_NUMBER_BITS = 4096

#: Decimal literals may have at most this many digits (and an exponent of at most 1000).
MAX_LITERAL_DIGITS = 400


# -- belief symbols ---------------------------------------------------------------------------


class BeliefSymbol(sympy.Symbol):
    """Base class of the belief symbols; the symbol's name encodes its data (JSON strings)."""

    __slots__ = ()

    def __new__(cls, name: str, **assumptions: Any) -> BeliefSymbol:
        assumptions.setdefault("nonnegative", True)
        obj: BeliefSymbol = super().__new__(cls, name, **assumptions)
        return obj

    @property
    def states(self) -> tuple[str, ...]:
        """The state or region names this symbol refers to (empty for entropy)."""
        raise NotImplementedError


class BeliefOf(BeliefSymbol):
    """``b[s]``: the belief of the state named (or indexed) ``s``."""

    __slots__ = ()

    @property
    def state(self) -> str:
        return str(json.loads(self.name[2:-1]))

    @property
    def states(self) -> tuple[str, ...]:
        return (self.state,)


class ProbOf(BeliefSymbol):
    """``P(S)``: the probability of a set of states (regions and/or states, union)."""

    __slots__ = ()

    @property
    def states(self) -> tuple[str, ...]:
        return tuple(str(x) for x in json.loads("[" + self.name[2:-1] + "]"))


class EntropyOf(BeliefSymbol):
    """``entropy(b)``: the Shannon entropy of the belief, in nats."""

    __slots__ = ()

    @property
    def states(self) -> tuple[str, ...]:
        return ()


def _check_name(name: object) -> str:
    if isinstance(name, bool) or not isinstance(name, str | int):
        raise FormulaError(f"a state or region name must be a string, got {name!r}")
    if isinstance(name, int):
        if name < 0:
            raise FormulaError(f"state index {name} is negative")
        name = str(name)
    if not name:
        raise FormulaError("state and region names must be non-empty")
    return name


def belief(state: str | int) -> sympy.Expr:
    """The belief symbol ``b[state]`` (a state name, or an index)."""
    return BeliefOf("b[" + json.dumps(_check_name(state)) + "]")


def P(*states: str | int) -> sympy.Expr:
    """The symbol ``P(S)``: the sum of the belief over regions and/or states ``S`` (a union).

    Names are sorted and deduplicated, so ``P("a", "b")`` is ``P("b", "a")``.
    """
    if len(states) == 1 and isinstance(states[0], list | tuple | set | frozenset):
        states = tuple(states[0])
    if not states:
        raise FormulaError("P() needs at least one state or region")
    names = sorted({_check_name(s) for s in states})
    return ProbOf("P(" + ",".join(json.dumps(n) for n in names) + ")")


def entropy() -> sympy.Expr:
    """The symbol ``entropy(b)``."""
    return EntropyOf("entropy(b)")


# -- exact numbers ----------------------------------------------------------------------------

_DECIMAL = re.compile(r"([+-]?)(\d*)(?:\.(\d*))?(?:[eE]([+-]?\d+))?")


def decimal_to_rational(text: str) -> sympy.Rational:
    """The exact Rational of a decimal literal (``"0.1"`` -> ``1/10``, ``"2.5e-3"``).

    Built from the digits by integer arithmetic; no string is handed to sympy. Raises
    :class:`FormulaError` for malformed, overlong or out-of-range literals.
    """
    m = _DECIMAL.fullmatch(text)
    if m is None or not (m.group(2) or m.group(3)):
        raise FormulaError(f"malformed number {text!r}")
    sign, whole, frac, exp = m.group(1), m.group(2), m.group(3) or "", m.group(4)
    digits = (whole + frac).lstrip("0") or "0"
    if len(digits) > MAX_LITERAL_DIGITS:
        raise FormulaError(f"number with {len(digits)} digits: at most {MAX_LITERAL_DIGITS}")
    e = int(exp) if exp is not None and len(exp.lstrip("+-")) <= 6 else None
    if exp is not None and (e is None or abs(e) > 1000):
        raise FormulaError(f"number {text!r}: exponent out of range (at most 1000 in size)")
    e = (e or 0) - len(frac)
    n = int(digits)
    if sign == "-":
        n = -n
    if e >= 0:
        return sympy.Rational(n * 10**e)
    return sympy.Rational(n, 10 ** (-e))


def _float_to_rational(x: float) -> sympy.Rational:
    if not math.isfinite(x):
        raise FormulaError(f"{x!r} is not a finite number")
    return decimal_to_rational(repr(float(x)))


def to_expr(x: Any) -> sympy.Expr:
    """Coerce a Python number or sympy expression into a canonical, checked sympy expression.

    Floats become the Rational of their shortest decimal form (``0.1`` -> ``1/10``); the result
    is checked by :func:`check_expression`. Strings are refused: text goes through
    :func:`automata.syntax.parse`, never through sympy's parsers.
    """
    if isinstance(x, bool):
        raise FormulaError(f"{x!r} is a truth value, not a number")
    if isinstance(x, int):
        e: Any = sympy.Integer(x)
    elif isinstance(x, float):
        e = _float_to_rational(x)
    elif isinstance(x, Fraction):
        e = sympy.Rational(x.numerator, x.denominator)
    elif isinstance(x, sympy.Basic):
        if not isinstance(x, sympy.Expr):
            raise FormulaError(f"{x} is not an arithmetic expression")
        floats = x.atoms(sympy.Float)
        e = x.xreplace({f: _float_to_rational(float(f)) for f in floats}) if floats else x
    else:
        raise FormulaError(f"cannot use {type(x).__name__} {x!r} as a belief expression")
    check_expression(e)
    return _rebuild(e)


def _rebuild_once(x: Any, memo: dict[Any, Any]) -> Any:
    if not x.args or isinstance(x, BeliefSymbol | sympy.Rational):
        return x
    if x not in memo:
        memo[x] = x.func(*(_rebuild_once(a, memo) for a in x.args))
    return memo[x]


def _rebuild(e: Any) -> Any:
    """Rebuild ``e`` bottom-up with sympy's automatic evaluation, until nothing changes.

    sympy keeps some unevaluated shapes (``Min(0, -(x - y))`` from ``-Max(...)``) that no text
    parses to; after this canonicalisation, printing and parsing give the same expression.
    """
    for _ in range(4):
        new = _rebuild_once(e, {})
        if new == e:
            return e
        check_expression(new)
        e = new
    return e


_ALLOWED_FUNCS = sympy.exp | sympy.log | sympy.Min | sympy.Max | sympy.Abs


def _number_bits(r: sympy.Rational) -> int:
    return max(int(r.p).bit_length(), int(r.q).bit_length())


def check_expression(e: Any) -> None:
    """Check that ``e`` is a real expression this project can print, bind and evaluate.

    Allowed: Rational numbers (at most :data:`MAX_NUMBER_BITS` bits), ``E``, belief symbols,
    ``+``, ``*``, powers, ``exp``, ``log``, ``min``, ``max``, ``abs``. Refused, with a
    :class:`FormulaError`: other symbols, other functions, and undefined or complex values
    (``1/0``, ``log(0)``, ``sqrt(-1)``).
    """
    stack: list[Any] = [e]
    while stack:
        node = stack.pop()
        if isinstance(node, BeliefSymbol):
            continue
        if isinstance(node, sympy.Symbol):
            raise FormulaError(
                f"symbol {node} is not a belief quantity; use b[s], P(S) or entropy(b)"
            )
        if node is sympy.zoo or node is sympy.nan or node in (sympy.oo, -sympy.oo):
            raise FormulaError("the expression is undefined (division by zero or log(0))")
        if node is sympy.I:
            raise FormulaError("the expression is not real (square root or log of a negative)")
        if isinstance(node, sympy.Rational):
            if _number_bits(node) > MAX_NUMBER_BITS:
                raise FormulaError(f"a number in the expression is too large ({MAX_NUMBER_BITS}"
                                   " bits at most)")
            continue
        if node is sympy.E:
            continue
        if isinstance(node, sympy.Number | sympy.NumberSymbol):
            raise FormulaError(f"unsupported number {node}")
        if isinstance(node, sympy.Add | sympy.Mul | sympy.Pow | _ALLOWED_FUNCS):
            stack.extend(node.args)
            continue
        name = getattr(getattr(node, "func", None), "__name__", type(node).__name__)
        raise FormulaError(f"unsupported function or operation {name} in a belief expression")


def belief_symbols(e: sympy.Expr) -> set[BeliefSymbol]:
    """The belief symbols that occur in ``e``."""
    return {s for s in e.free_symbols if isinstance(s, BeliefSymbol)}


def check_power(base: sympy.Expr, exponent: sympy.Expr) -> None:
    """Refuse ``base ^ exponent`` when both are numbers and the result would be huge."""
    if isinstance(base, sympy.Rational) and isinstance(exponent, sympy.Rational):
        if base == 0 or abs(base) == 1:
            return
        size = max(math.log2(abs(int(base.p)) + 1), math.log2(int(base.q) + 1))
        if abs(float(exponent)) * size > MAX_NUMBER_BITS:
            raise FormulaError(f"the number {base}^{exponent} is too large")


def check_product(factors: Iterable[sympy.Expr]) -> None:
    """Refuse a product whose numeric coefficient would be huge (checked before computing)."""
    bits = 0
    for f in factors:
        c = f.as_coeff_Mul()[0] if isinstance(f, sympy.Expr) else None
        if isinstance(c, sympy.Rational):
            bits += _number_bits(c)
    if bits > MAX_NUMBER_BITS:
        raise FormulaError(f"a number in the expression is too large ({MAX_NUMBER_BITS} bits"
                           " at most)")


# -- binding to a model ---------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Feature:
    """A belief quantity after binding: the sum of ``b`` over ``states`` or the entropy."""

    kind: str  # "sum" or "entropy"
    states: tuple[int, ...] = ()


@dataclasses.dataclass(frozen=True)
class BoundExpression:
    """An expression bound to a model: ``expr`` is over ``symbols``, each one a ``Feature``."""

    expr: sympy.Expr
    symbols: tuple[sympy.Symbol, ...]
    features: tuple[Feature, ...]


def _state_ref(model: POMDP, name: str, where: str) -> int:
    if name in model.states:
        return model.state_index(name)
    if name.isdigit() and name.isascii():
        i = int(name)
        if i < model.n_states:
            return i
        raise ModelError(
            f"state index {i} in {where} is out of range 0..{model.n_states - 1}"
        )
    shown = ", ".join(model.states[:10]) + (", ..." if model.n_states > 10 else "")
    raise ModelError(f"unknown state {name!r} in {where} (states: {shown})")


def resolve(symbol: BeliefSymbol, model: POMDP) -> Feature:
    """The :class:`Feature` of a belief symbol in ``model`` (ModelError for unknown names)."""
    from automata.syntax import expr_to_text

    where = expr_to_text(symbol)
    if isinstance(symbol, EntropyOf):
        return Feature("entropy")
    if isinstance(symbol, BeliefOf):
        return Feature("sum", (_state_ref(model, symbol.state, where),))
    idx: set[int] = set()
    for name in symbol.states:
        if name in model.regions:
            idx.update(model.regions[name])
        elif name in model.states or (name.isdigit() and name.isascii()):
            idx.add(_state_ref(model, name, where))
        else:
            regions = ", ".join(sorted(model.regions)) or "none"
            shown = ", ".join(model.states[:10]) + (", ..." if model.n_states > 10 else "")
            raise ModelError(
                f"unknown state or region {name!r} in {where} "
                f"(regions: {regions}; states: {shown})"
            )
    return Feature("sum", tuple(sorted(idx)))


def bind_expression(exprs: Iterable[sympy.Expr], model: POMDP) -> BoundExpression:
    """Bind expressions to ``model``: each belief symbol becomes a numbered feature symbol.

    Symbols that name the same set of states share one feature (``P(s1)`` and ``b[s1]``).
    Returns the expressions as a sympy ``Tuple`` over plain symbols ``f0, f1, ...``.
    """
    exprs = tuple(exprs)
    syms: set[BeliefSymbol] = set()
    for e in exprs:
        syms |= belief_symbols(e)
    features: dict[Feature, sympy.Symbol] = {}
    mapping: dict[BeliefSymbol, sympy.Symbol] = {}
    for s in sorted(syms, key=lambda s: (type(s).__name__, s.name)):
        feat = resolve(s, model)
        if feat not in features:
            features[feat] = sympy.Symbol(f"f{len(features)}", real=True)
        mapping[s] = features[feat]
    tup = sympy.Tuple(*exprs).xreplace(mapping)
    return BoundExpression(tup, tuple(features.values()), tuple(features))
