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
import functools
import json
import math
import re
from collections.abc import Callable, Iterable, Sequence
from fractions import Fraction
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy
from sympy.core.operations import ShortCircuit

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
    "min_max",
    "build_node",
    "replace_atoms",
    "rewrite_tree",
    "rebuilt_if_changed",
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
        e = replace_atoms(x, {f: _float_to_rational(float(f)) for f in floats}) if floats else x
    else:
        raise FormulaError(f"cannot use {type(x).__name__} {x!r} as a belief expression")
    check_expression(e)
    return _rebuild(e)


def _rebuild_once(e: Any) -> Any:
    return rewrite_tree(e, lambda x, args: build_node(x.func, args))


def _rebuild(e: Any) -> Any:
    """Rebuild ``e`` bottom-up with sympy's automatic evaluation, until nothing changes.

    sympy keeps some unevaluated shapes (``Min(0, -(x - y))`` from ``-Max(...)``) that no text
    parses to; after this canonicalisation, printing and parsing give the same expression.
    """
    for _ in range(4):
        new = _rebuild_once(e)
        if new == e:
            return e
        check_expression(new)
        e = new
    return e


# -- min and max without pairwise comparisons ---------------------------------------------------
#
# sympy's Max(*xs) keeps the arguments that no other one dominates, testing every pair with
# symbolic inequalities (``MinMaxBase._find_localzeros``, about a millisecond a pair): max over
# 256 beliefs took 172 s to parse. Here a pair is first probed numerically: values of both
# arguments at a few points of their symbols' domains where one is clearly above the other and
# clearly below elsewhere prove that no sound test (sympy's are sound) can order them, so
# sympy's test would say "unrelated" and is skipped. Only the other pairs are compared by
# sympy, and the result is the very expression sympy builds.

#: Number of sample points at which arguments are probed.
_PROBE_POINTS = 32

_Probe = tuple[np.ndarray, np.ndarray]  # values (NaN where undefined or untrusted), scale
_UFUNCS = ((sympy.Add, np.add), (sympy.Mul, np.multiply), (sympy.Min, np.minimum),
           (sympy.Max, np.maximum))


class _Prober:
    """Values of expressions at sample points of their symbols' domains, with the largest
    magnitude met in computing them (rounding errors are far below 1e-7 of it); None for an
    expression it cannot evaluate. Logarithms and non-integer powers of values near 0 are
    ill-conditioned: NaN there, as where the value is undefined."""

    def __init__(self) -> None:
        self.memo: dict[Any, _Probe | None] = {}
        self.rng = np.random.default_rng(0)

    def symbol(self, x: sympy.Symbol) -> np.ndarray | None:
        """Samples inside the domain of ``x``, spread over 1e-6 .. 1e6 in size (so that small
        thresholds, offsets and factors show), or None unless the domain is an interval of
        reals."""
        if not (x.is_real and x.is_integer is None and x.is_rational is None
                and x.is_algebraic is None):
            return None
        vals = 10.0 ** self.rng.uniform(-6.0, 6.0, _PROBE_POINTS)
        if x.is_nonpositive:
            return -vals
        if x.is_nonnegative:
            return vals
        return vals * self.rng.choice([-1.0, 1.0], _PROBE_POINTS)

    def __call__(self, e: Any) -> _Probe | None:
        if e in self.memo:
            return self.memo[e]
        kids: list[_Probe] = []
        for a in e.args:
            k = self(a)
            if k is None:
                self.memo[e] = None
                return None
            kids.append(k)
        with np.errstate(all="ignore"):
            out = self._node(e, kids)
        if out is not None:
            v = np.where(np.isfinite(out[0]), out[0], np.nan)
            out = (v, np.fmax(out[1], np.abs(v)))
        self.memo[e] = out
        return out

    def _node(self, e: Any, kids: list[_Probe]) -> _Probe | None:
        vals = [k[0] for k in kids]
        scale = functools.reduce(np.maximum, [k[1] for k in kids], np.zeros(_PROBE_POINTS))
        if isinstance(e, sympy.Symbol):
            s = self.symbol(e)
            return None if s is None else (s, np.abs(s))
        if isinstance(e, sympy.Rational | sympy.Float) or e is sympy.E:
            x = float(e)
            return np.full(_PROBE_POINTS, x), np.full(_PROBE_POINTS, abs(x))
        if isinstance(e, sympy.Abs | sympy.exp):
            return (np.abs(vals[0]) if isinstance(e, sympy.Abs) else np.exp(vals[0])), scale
        if isinstance(e, sympy.Add | sympy.Mul | sympy.Min | sympy.Max):
            ufunc = next(f for c, f in _UFUNCS if isinstance(e, c))
            return functools.reduce(ufunc, vals), scale
        if not isinstance(e, sympy.Pow | sympy.log):
            return None
        base, near_zero = vals[0], 1e-3 * (1.0 + kids[0][1])
        if isinstance(e, sympy.log):
            v = np.where(base > near_zero, np.log(base), np.nan)
        elif e.exp.is_Integer and e.exp > 0:
            v = np.power(base, vals[1])
        elif e.exp.is_Integer:
            v = np.where(np.abs(base) > near_zero, np.power(base, vals[1]), np.nan)
        else:
            v = np.where(base > near_zero, np.power(base, vals[1]), np.nan)
        return v, scale


def _local_zeros(cls: Any, values: Iterable[Any]) -> list[Any]:
    """The arguments that no other one dominates, as sympy's ``_find_localzeros`` finds them.

    The same greedy pass over ``values`` in the same order, with the same pairwise test
    (``cls._is_connected``), except for pairs that :class:`_Prober` shows to be unrelated (see
    above). Which zeros a new value replaces depends on each pair alone, so skipping pairs
    known to be unrelated changes nothing.
    """
    items = list(values)
    prober = _Prober()
    Z = np.full((len(items), _PROBE_POINTS), np.nan)  # the zeros' values, row by row
    S = np.zeros((len(items), _PROBE_POINTS))  # and their scales
    alive = np.zeros(len(items), dtype=bool)
    zeros: list[Any] = []
    for v in items:
        m = len(zeros)
        probe = prober(v)
        maybe = alive[:m].copy()
        if probe is not None and m:
            d = Z[:m] - probe[0]
            tol = 1e-7 * (1.0 + S[:m] + probe[1])
            maybe &= ~((d > tol).any(axis=1) & (d < -tol).any(axis=1))
        is_new = True
        beaten: list[int] = []
        for i in np.flatnonzero(maybe):
            z = zeros[i]
            if v is z:
                is_new = False
                continue
            con = cls._is_connected(v, z)
            if con:
                is_new = False
                if con is True or con == cls:
                    beaten.append(int(i))
        alive[beaten] = False
        if is_new or beaten:
            zeros.append(v)
            alive[m] = True
            if probe is not None:
                Z[m], S[m] = probe
    return [z for z, keep in zip(zeros, alive, strict=False) if keep]


def min_max(cls: Any, args: Iterable[sympy.Expr]) -> sympy.Expr:
    """``cls(*args)`` for ``cls`` sympy's ``Min`` or ``Max``: the very expression sympy builds,
    without comparing symbolically the pairs of arguments that are plainly unrelated.

    Why the same expression and not a cheaper canonical form of our own: sympy rebuilds
    ``Max`` with its own evaluation wherever it rebuilds a tree (``xreplace``, ``subs``,
    ``replace``), and tests and users compare parsed formulas with ``sympy.Max(...)``; an
    expression that is already sympy's canonical form stays equal through all of that.
    The steps are sympy's (``MinMaxBase.__new__``): flatten and drop identities, collapse
    nested ``Min``/``Max`` (only when some argument is one: otherwise that step only sorts),
    keep the arguments that no other one dominates (:func:`_local_zeros`), sort.
    """
    items = list(args)
    for a in items:
        if not isinstance(a, sympy.Basic):
            raise TypeError(f"{cls.__name__}: {a!r} is not a sympy expression")
    try:
        flat = frozenset(cls._new_args_filter(items))
    except ShortCircuit:
        return cls.zero
    if any(isinstance(a, sympy.Min | sympy.Max) for a in flat):
        zeros = _local_zeros(cls, cls._collapse_arguments(flat))
    else:
        zeros = _local_zeros(cls, sympy.ordered(flat))
    return cls(*zeros, evaluate=False)


def build_node(func: Any, args: Sequence[Any]) -> Any:
    """``func(*args)`` with sympy's evaluation; ``Min`` and ``Max`` through :func:`min_max`."""
    if func is sympy.Max or func is sympy.Min:
        return min_max(func, args)
    return func(*args)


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
    tup = replace_atoms(sympy.Tuple(*exprs), mapping)
    return BoundExpression(tup, tuple(features.values()), tuple(features))


def rewrite_tree(e: Any, node: Callable[[Any, list[Any]], Any],
                 atom: Callable[[Any], Any] | None = None) -> Any:
    """``e`` rewritten bottom-up, each distinct subexpression once: an atom (no arguments)
    becomes ``atom(x)`` (itself by default), any other node ``x`` becomes
    ``node(x, rewritten arguments)``. The one tree walk of :func:`replace_atoms`, the
    canonical rebuild and the labeller's numpy min/max."""
    memo: dict[Any, Any] = {}

    def walk(x: Any) -> Any:
        if not x.args:
            return x if atom is None else atom(x)
        if x not in memo:
            memo[x] = node(x, [walk(a) for a in x.args])
        return memo[x]

    return walk(e)


def rebuilt_if_changed(x: Any, args: list[Any], func: Any = None) -> Any:
    """``x`` itself when ``args`` are its own arguments, else ``func(*args)`` (by default
    :func:`build_node` of ``x``'s class): a :func:`rewrite_tree` rule that keeps unchanged
    subtrees as they are."""
    if all(a is b for a, b in zip(args, x.args, strict=True)):
        return x
    return build_node(x.func, args) if func is None else func(*args)


def replace_atoms(e: Any, mapping: dict[Any, Any]) -> Any:
    """``e.xreplace(mapping)`` for a mapping of atoms (symbols, numbers), rebuilding the
    changed nodes through :func:`build_node`.

    Why not ``xreplace``: it rebuilds every ``Max`` it changes with sympy's pairwise
    evaluation (quadratic in the number of arguments).
    """
    return rewrite_tree(e, rebuilt_if_changed, lambda x: mapping.get(x, x))
