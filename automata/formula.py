"""iLTL formulas: an immutable abstract syntax tree with structural equality.

The paper's iLTL (eq. ``def:iltl syntax``) is ``phi ::= f | !phi | phi & phi | X phi |
phi U_T phi`` with atomic propositions ``f`` (real functions of the belief, "``f(b) > 0``").
This module has that core and the usual derived operators as nodes of their own, so that text
prints back as written:

* atoms: :class:`Const` (``true``/``false``), :class:`Prop` (an abstract proposition, bound to
  nothing), :class:`Rel` (a relation over beliefs, ``P(hazard) < 0.1``);
* Boolean: :class:`Not`, :class:`And`, :class:`Or` (n-ary, flattened), :class:`Xor`,
  :class:`Implies`, :class:`Equiv`;
* temporal: :class:`Next`, :class:`Finally`, :class:`Globally`, :class:`Until`,
  :class:`Release` (these four optionally bounded by an interval ``[lo, hi]``, ``hi=None`` for
  infinity: the paper's ``U_T`` is ``[0, T]``), :class:`WeakUntil`, :class:`StrongRelease`.

Semantics (corrected, see ``docs/language.md``): ``sigma |= phi U[lo:hi] psi`` iff there is
``t`` with ``lo <= t <= hi``, ``sigma^t |= psi`` and ``sigma^t' |= phi`` for every ``t' < t``.

Nodes are frozen dataclasses; equality is structural, the hash is computed once from the
children's hashes, and every algorithm on formulas in this package is iterative, so deep
formulas (unrolled bounds) never hit Python's recursion limit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Sequence
from typing import Any, ClassVar, Literal, TypeAlias, TypeVar

import sympy
from sympy.core.relational import Relational
from sympy.logic.boolalg import BooleanAtom

from automata.propositions import FormulaError, to_expr

__all__ = [
    "Formula",
    "Const",
    "Prop",
    "Rel",
    "Not",
    "And",
    "Or",
    "Xor",
    "Implies",
    "Equiv",
    "Next",
    "Finally",
    "Globally",
    "Until",
    "Release",
    "WeakUntil",
    "StrongRelease",
    "TRUE",
    "FALSE",
    "FormulaError",
    "RelOp",
    "Bound",
    "as_formula",
    "prop",
    "rel",
    "X",
    "F",
    "G",
    "U",
    "R",
    "W",
    "M",
    "implies",
    "iff",
    "xor",
    "conj",
    "disj",
    "atoms",
    "fold",
    "iter_nodes",
    "size",
]

RelOp: TypeAlias = Literal["<", "<=", ">", ">="]
Bound: TypeAlias = "int | tuple[int, int | None] | None"
_MIRROR: dict[str, RelOp] = {"<": ">", "<=": ">=", ">": "<", ">=": "<="}
_COMPLEMENT: dict[str, RelOp] = {"<": ">=", "<=": ">", ">": "<=", ">=": "<"}

T = TypeVar("T")


class Formula:
    """Base class of iLTL formulas. Combine with ``&``, ``|``, ``^`` (xor) and ``~`` (not).

    The node classes are frozen dataclasses. A class that only names a kind of node, with the
    fields of its (dataclass) base, has no decorator of its own: it inherits the base's
    ``__init__``, fields and frozen ``__setattr__``.
    """

    _hash: int
    _depth: int
    #: The formula-valued fields, in order (the children).
    _child_fields: ClassVar[tuple[str, ...]] = ()

    # -- structure ------------------------------------------------------------------------

    @property
    def children(self) -> tuple[Formula, ...]:
        """The direct subformulas, left to right."""
        return tuple(getattr(self, f) for f in self._child_fields)

    def _data(self) -> tuple[Any, ...]:
        """The non-formula fields (names, bounds, expressions)."""
        return ()

    def with_children(self, children: Sequence[Formula]) -> Formula:
        """The same node with its children replaced (``children`` in the order above)."""
        if not self._child_fields:
            return self
        return dataclasses.replace(  # type: ignore[type-var]
            self, **dict(zip(self._child_fields, children, strict=True))
        )

    @property
    def depth(self) -> int:
        """Height of the syntax tree (an atom has depth 1)."""
        return self._depth

    @property
    def is_atom(self) -> bool:
        """Whether this is an atomic proposition (:class:`Prop` or :class:`Rel`)."""
        return False

    def __post_init__(self) -> None:
        self._finish()

    def _finish(self) -> None:
        """Check the children and record the hash and depth (after ``__init__``)."""
        kids = self.children
        for k in kids:
            if not isinstance(k, Formula):
                raise FormulaError(f"{type(self).__name__}: {k!r} is not a Formula")
        h = hash((type(self).__name__, self._data(), tuple(k._hash for k in kids)))
        object.__setattr__(self, "_hash", h)
        object.__setattr__(self, "_depth", 1 + max((k._depth for k in kids), default=0))

    # -- equality, hashing, pickling --------------------------------------------------------

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        if self is other:
            return True
        if not isinstance(other, Formula):
            return NotImplemented
        stack: list[tuple[Formula, Formula]] = [(self, other)]
        while stack:
            a, b = stack.pop()
            if a is b:
                continue
            if type(a) is not type(b) or a._hash != b._hash or a._data() != b._data():
                return False
            ka, kb = a.children, b.children
            if len(ka) != len(kb):
                return False
            stack.extend(zip(ka, kb, strict=True))
        return True

    def __ne__(self, other: object) -> bool:
        eq = self.__eq__(other)
        return eq if eq is NotImplemented else not eq

    def __reduce__(self) -> tuple[Any, ...]:
        fields = dataclasses.fields(self)  # type: ignore[arg-type]
        return (type(self), tuple(getattr(self, f.name) for f in fields))

    # -- operators --------------------------------------------------------------------------

    def __and__(self, other: object) -> Formula:
        return conj(self, other)

    def __rand__(self, other: object) -> Formula:
        return conj(other, self)

    def __or__(self, other: object) -> Formula:
        return disj(self, other)

    def __ror__(self, other: object) -> Formula:
        return disj(other, self)

    def __xor__(self, other: object) -> Formula:
        return Xor(self, as_formula(other))

    def __rxor__(self, other: object) -> Formula:
        return Xor(as_formula(other), self)

    def __invert__(self) -> Formula:
        return Not(self)

    # -- printing ---------------------------------------------------------------------------

    def __str__(self) -> str:
        from automata.syntax import to_text

        return to_text(self)

    def __repr__(self) -> str:
        return f"parse({str(self)!r})"

    def _repr_latex_(self) -> str:
        from automata.syntax import to_latex

        return "$" + to_latex(self) + "$"


# -- atoms --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Const(Formula):
    """``true`` or ``false``."""

    value: bool

    def __post_init__(self) -> None:
        if not isinstance(self.value, bool):
            raise FormulaError(f"Const needs a bool, got {self.value!r}")
        self._finish()

    def _data(self) -> tuple[Any, ...]:
        return (self.value,)


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Prop(Formula):
    """An abstract atomic proposition ``p`` (an identifier or a ``"quoted"`` name).

    It is bound to nothing: fine for translation and rendering, an error where a model must
    label beliefs (write a relation over beliefs instead, or substitute one).
    """

    name: str

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise FormulaError(f"a proposition name must be a non-empty string, got {self.name!r}")
        self._finish()

    @property
    def is_atom(self) -> bool:
        return True

    def _data(self) -> tuple[Any, ...]:
        return (self.name,)


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Rel(Formula):
    """A relation over beliefs, ``lhs op rhs``: one atomic proposition, evaluated as written.

    ``lhs`` and ``rhs`` are sympy expressions over belief symbols (``b[s]``, ``P(S)``,
    ``entropy(b)``; see :mod:`automata.propositions`); numbers are exact Rationals. The paper's
    bare function ``f`` is ``Rel(f, ">", 0)``. A relation with a number on the left and none on
    the right is stored mirrored (``0.1 > P(h)`` is ``P(h) < 0.1``). Strict and non-strict
    relations differ (at equality), and ``Not(Rel(...))`` is the negated truth value, which
    is not the relation with ``-f`` (see :meth:`complement`).
    """

    lhs: sympy.Expr
    op: RelOp
    rhs: sympy.Expr

    def __post_init__(self) -> None:
        if self.op not in _MIRROR:
            raise FormulaError(f"relation operator must be one of < <= > >=, got {self.op!r}")
        lhs, rhs = to_expr(self.lhs), to_expr(self.rhs)
        op = self.op
        if lhs.is_number and not rhs.is_number:
            lhs, rhs, op = rhs, lhs, _MIRROR[op]
        object.__setattr__(self, "lhs", lhs)
        object.__setattr__(self, "rhs", rhs)
        object.__setattr__(self, "op", op)
        self._finish()

    @property
    def is_atom(self) -> bool:
        return True

    def _data(self) -> tuple[Any, ...]:
        return (self.lhs, self.op, self.rhs)

    @property
    def function(self) -> sympy.Expr:
        """``lhs - rhs``: the relation holds iff this compares with 0 by ``op``."""
        return self.lhs - self.rhs

    def complement(self) -> Rel:
        """The relation with the complementary operator (``<`` <-> ``>=``, ``>`` <-> ``<=``).

        It agrees with ``Not(self)`` wherever both sides are defined numbers; where the value
        is undefined (NaN: ``0/0``), every relation is false, so the two differ.
        """
        return Rel(self.lhs, _COMPLEMENT[self.op], self.rhs)


# -- Boolean connectives ------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class _Unary(Formula):
    arg: Formula
    _child_fields: ClassVar[tuple[str, ...]] = ("arg",)


class Not(_Unary):
    """``!phi``: the negated truth value (for a relation, not the relation with ``-f``)."""


def _flatten(cls: type, args: Sequence[Formula]) -> tuple[Formula, ...]:
    out: list[Formula] = []
    for a in args:
        if type(a) is cls:
            out.extend(a.args)  # type: ignore[attr-defined]
        else:
            out.append(a)
    return tuple(out)


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class _NAry(Formula):
    args: tuple[Formula, ...]

    @property
    def children(self) -> tuple[Formula, ...]:
        return self.args

    def with_children(self, children: Sequence[Formula]) -> Formula:
        return type(self)(tuple(children))

    def __post_init__(self) -> None:
        args = _flatten(type(self), tuple(self.args))
        if len(args) < 2:
            raise FormulaError(f"{type(self).__name__} needs at least two operands")
        object.__setattr__(self, "args", args)
        self._finish()


class And(_NAry):
    """``phi1 & phi2 & ...`` (n-ary; nested conjunctions are flattened)."""


class Or(_NAry):
    """``phi1 | phi2 | ...`` (n-ary; nested disjunctions are flattened)."""


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class _Binary(Formula):
    left: Formula
    right: Formula
    _child_fields: ClassVar[tuple[str, ...]] = ("left", "right")


class Xor(_Binary):
    """``phi xor psi``."""


class Implies(_Binary):
    """``phi -> psi`` (that is ``!phi | psi``)."""


class Equiv(_Binary):
    """``phi <-> psi``."""


# -- temporal operators -------------------------------------------------------------------------


def _check_bounds(name: str, lo: object, hi: object) -> None:
    if isinstance(lo, bool) or not isinstance(lo, int) or lo < 0:
        raise FormulaError(f"{name}: the lower bound must be an integer >= 0, got {lo!r}")
    if hi is not None:
        if isinstance(hi, bool) or not isinstance(hi, int):
            raise FormulaError(f"{name}: the upper bound must be an integer or None, got {hi!r}")
        if hi < lo:
            raise FormulaError(f"{name}: empty interval [{lo}:{hi}] (upper bound below lower)")


class _Bounded(Formula):
    lo: int
    hi: int | None

    @property
    def is_bounded(self) -> bool:
        """Whether the operator has a bound (an interval other than ``[0, infinity)``)."""
        return self.lo != 0 or self.hi is not None

    def _data(self) -> tuple[Any, ...]:
        return (self.lo, self.hi)

    def __post_init__(self) -> None:
        _check_bounds(type(self).__name__, self.lo, self.hi)
        self._finish()


class Next(_Unary):
    """``X phi``: ``phi`` holds at the next step (``sigma^1 |= phi``)."""


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class _BoundedUnary(_Bounded):
    arg: Formula
    lo: int = 0
    hi: int | None = None
    _child_fields: ClassVar[tuple[str, ...]] = ("arg",)


class Finally(_BoundedUnary):
    """``F[lo:hi] phi``: ``phi`` holds at some ``t`` with ``lo <= t <= hi`` (``true U phi``)."""


class Globally(_BoundedUnary):
    """``G[lo:hi] phi``: ``phi`` holds at every ``t`` with ``lo <= t <= hi`` (``!F!phi``)."""


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class _BoundedBinary(_Bounded):
    left: Formula
    right: Formula
    lo: int = 0
    hi: int | None = None
    _child_fields: ClassVar[tuple[str, ...]] = ("left", "right")


class Until(_BoundedBinary):
    """``phi U[lo:hi] psi``: some ``t`` in ``[lo, hi]`` has ``psi``, and ``phi`` holds at every
    ``t' < t`` (strictly before ``t``; corrections, section 1)."""


class Release(_BoundedBinary):
    """``phi R[lo:hi] psi`` = ``!(!phi U[lo:hi] !psi)``: every ``t`` in ``[lo, hi]`` has
    ``psi`` unless ``phi`` held at some ``t' < t``."""


class WeakUntil(_Binary):
    """``phi W psi`` = ``(phi U psi) | G phi``."""


class StrongRelease(_Binary):
    """``phi M psi`` = ``psi U (phi & psi)``."""


TRUE = Const(True)
FALSE = Const(False)


# -- coercion and constructors ------------------------------------------------------------------


def as_formula(x: object) -> Formula:
    """Coerce ``x`` into a formula.

    A :class:`Formula` is returned as is; ``True``/``False`` become constants; a string is the
    abstract proposition of that *name* (text is parsed by :func:`automata.syntax.parse`,
    never here); a sympy relation ``<, <=, >, >=`` becomes a :class:`Rel`; any other sympy
    expression or number ``f`` is the paper's bare function, ``f > 0``.
    """
    if isinstance(x, Formula):
        return x
    if isinstance(x, bool | BooleanAtom):
        return TRUE if bool(x) else FALSE
    if isinstance(x, str):
        return Prop(x)
    if isinstance(x, Relational):
        op = x.rel_op
        if op not in _MIRROR:
            raise FormulaError(f"relation {op} is not supported; use < <= > >=")
        return Rel(x.lhs, op, x.rhs)
    if isinstance(x, int | float | sympy.Expr):
        return Rel(to_expr(x), ">", sympy.Integer(0))
    raise FormulaError(f"cannot use {type(x).__name__} {x!r} as a formula")


def prop(name: str) -> Prop:
    """The abstract proposition named ``name``."""
    return Prop(name)


def rel(lhs: object, op: RelOp, rhs: object = 0) -> Rel:
    """The relation ``lhs op rhs`` (default ``rhs = 0``)."""
    return Rel(lhs, op, rhs)


def _bounds(name: str, bound: Bound) -> tuple[int, int | None]:
    if bound is None:
        return 0, None
    if isinstance(bound, tuple):
        if len(bound) != 2:
            raise FormulaError(f"{name}: a bound is T or (lo, hi), got {bound!r}")
        lo, hi = bound
        _check_bounds(name, lo, hi)
        return lo, hi
    _check_bounds(name, 0, bound)
    return 0, bound


def X(phi: object, n: int = 1) -> Formula:
    """``X phi`` (``n`` times: Spot's ``X[n] phi``)."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise FormulaError(f"X: the count must be an integer >= 0, got {n!r}")
    f = as_formula(phi)
    for _ in range(n):
        f = Next(f)
    return f


def F(phi: object, bound: Bound = None) -> Formula:
    """``F phi``; ``F(phi, T)`` is the paper's ``F_T`` (``[0, T]``); ``F(phi, (lo, hi))``."""
    lo, hi = _bounds("F", bound)
    return Finally(as_formula(phi), lo, hi)


def G(phi: object, bound: Bound = None) -> Formula:
    """``G phi``; ``G(phi, T)`` is the paper's ``G_T``; ``G(phi, (lo, hi))``."""
    lo, hi = _bounds("G", bound)
    return Globally(as_formula(phi), lo, hi)


def U(phi: object, psi: object, bound: Bound = None) -> Formula:
    """``phi U psi``; ``U(phi, psi, T)`` is the paper's ``U_T``; ``U(phi, psi, (lo, hi))``."""
    lo, hi = _bounds("U", bound)
    return Until(as_formula(phi), as_formula(psi), lo, hi)


def R(phi: object, psi: object, bound: Bound = None) -> Formula:
    """``phi R psi`` (optionally bounded like :func:`U`)."""
    lo, hi = _bounds("R", bound)
    return Release(as_formula(phi), as_formula(psi), lo, hi)


def W(phi: object, psi: object) -> Formula:
    """``phi W psi`` (weak until)."""
    return WeakUntil(as_formula(phi), as_formula(psi))


def M(phi: object, psi: object) -> Formula:
    """``phi M psi`` (strong release)."""
    return StrongRelease(as_formula(phi), as_formula(psi))


def implies(phi: object, psi: object) -> Formula:
    """``phi -> psi``."""
    return Implies(as_formula(phi), as_formula(psi))


def iff(phi: object, psi: object) -> Formula:
    """``phi <-> psi``."""
    return Equiv(as_formula(phi), as_formula(psi))


def xor(phi: object, psi: object) -> Formula:
    """``phi xor psi``."""
    return Xor(as_formula(phi), as_formula(psi))


def conj(*phis: object) -> Formula:
    """The conjunction of the operands (``true`` for none, the operand itself for one)."""
    fs = [as_formula(p) for p in phis]
    if not fs:
        return TRUE
    return fs[0] if len(fs) == 1 else And(tuple(fs))


def disj(*phis: object) -> Formula:
    """The disjunction of the operands (``false`` for none, the operand itself for one)."""
    fs = [as_formula(p) for p in phis]
    if not fs:
        return FALSE
    return fs[0] if len(fs) == 1 else Or(tuple(fs))


# -- traversal ----------------------------------------------------------------------------------


def iter_nodes(phi: Formula) -> Iterator[Formula]:
    """The distinct subformulas of ``phi`` (by identity), in pre-order, left to right."""
    seen: set[int] = set()
    stack = [phi]
    while stack:
        f = stack.pop()
        if id(f) in seen:
            continue
        seen.add(id(f))
        yield f
        stack.extend(reversed(f.children))


def fold(phi: Formula, fn: Callable[[Formula, tuple[T, ...]], T]) -> T:
    """Post-order fold without recursion: ``fn(node, results_of_children)``.

    Shared subformulas (the same object) are computed once, so folds over unrolled formulas
    stay linear in the size of the DAG.
    """
    memo: dict[int, T] = {}
    keep: list[Formula] = []  # keep nodes alive so that ids stay unique
    stack: list[tuple[Formula, bool]] = [(phi, False)]
    while stack:
        f, ready = stack.pop()
        if id(f) in memo:
            continue
        if ready:
            memo[id(f)] = fn(f, tuple(memo[id(k)] for k in f.children))
            keep.append(f)
        else:
            stack.append((f, True))
            stack.extend((k, False) for k in reversed(f.children) if id(k) not in memo)
    return memo[id(phi)]


def atoms(phi: Formula) -> tuple[Formula, ...]:
    """The atomic propositions (:class:`Prop` and :class:`Rel`) of ``phi``, without repeats,
    in order of first appearance (left to right). This is the order of label bits."""
    out: dict[Formula, None] = {}
    for f in iter_nodes(phi):
        if f.is_atom:
            out.setdefault(f, None)
    return tuple(out)


def size(phi: Formula) -> int:
    """The number of nodes of the syntax tree (shared subformulas counted each time)."""
    return fold(phi, lambda f, ks: 1 + sum(ks))
