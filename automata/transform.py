"""Language-preserving transformations: negation normal form, unrolling, simplification.

All functions are pure and iterative (no recursion over the formula), and share identical
subformulas, so their results are DAGs linear in the size of the input.

* :func:`nnf` pushes negations down to the atoms. A negated relation stays ``!(f > 0)``: the
  negated truth value, which is not ``f <= 0`` where ``f`` is undefined (NaN), and never
  ``-f > 0`` (corrections, section 1). ``->``, ``<->`` and ``xor`` are expanded.
* :func:`unroll` replaces bounded operators by nested ``X`` (corrections, section 1):
  ``phi U[0:0] psi = psi``, ``phi U[0:k] psi = psi | (phi & X(phi U[0:k-1] psi))``, and for a
  lower bound ``lo > 0``: ``phi U[lo:hi] psi = phi & X(phi U[lo-1:hi-1] psi)``.
* :func:`simplify` folds constants and applies a few safe identities; the language (the set of
  words satisfying the formula) is unchanged.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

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
    as_formula,
    fold,
)
from automata.propositions import FormulaError

__all__ = ["nnf", "unroll", "simplify", "substitute", "MAX_UNROLL_NODES"]

#: :func:`unroll` refuses to create more new nodes than this (``F[0:10**9] p`` ...).
MAX_UNROLL_NODES = 1_000_000


def _and(*fs: Formula) -> Formula:
    return fs[0] if len(fs) == 1 else And(fs)


def _or(*fs: Formula) -> Formula:
    return fs[0] if len(fs) == 1 else Or(fs)


# -- negation normal form -----------------------------------------------------------------------


def nnf(phi: Formula) -> Formula:
    """Negation normal form: ``!`` only in front of atoms; only ``& | X U R W M F G`` remain.

    ``!X a = X !a``, ``!(a U b) = !a R !b``, ``!(a W b) = !a M !b``, ``!F a = G !a``, and the
    bounded forms keep their interval (``!(a U[l:h] b) = !a R[l:h] !b``).
    """

    def node(f: Formula, kids: tuple[tuple[Formula, Formula], ...]) -> tuple[Formula, Formula]:
        """(positive form, negated form) of ``f``."""
        if isinstance(f, Const):
            return f, Const(not f.value)
        if isinstance(f, Prop | Rel):
            return f, Not(f)
        if isinstance(f, Not):
            pos, neg = kids[0]
            return neg, pos
        if isinstance(f, And):
            return _and(*(k[0] for k in kids)), _or(*(k[1] for k in kids))
        if isinstance(f, Or):
            return _or(*(k[0] for k in kids)), _and(*(k[1] for k in kids))
        if isinstance(f, Implies):
            (ap, an), (bp, bn) = kids
            return _or(an, bp), _and(ap, bn)
        if isinstance(f, Equiv):
            (ap, an), (bp, bn) = kids
            return _or(_and(ap, bp), _and(an, bn)), _or(_and(ap, bn), _and(an, bp))
        if isinstance(f, Xor):
            (ap, an), (bp, bn) = kids
            return _or(_and(ap, bn), _and(an, bp)), _or(_and(ap, bp), _and(an, bn))
        if isinstance(f, Next):
            ap, an = kids[0]
            return Next(ap), Next(an)
        if isinstance(f, Finally):
            ap, an = kids[0]
            return Finally(ap, f.lo, f.hi), Globally(an, f.lo, f.hi)
        if isinstance(f, Globally):
            ap, an = kids[0]
            return Globally(ap, f.lo, f.hi), Finally(an, f.lo, f.hi)
        (ap, an), (bp, bn) = kids
        if isinstance(f, Until):
            return Until(ap, bp, f.lo, f.hi), Release(an, bn, f.lo, f.hi)
        if isinstance(f, Release):
            return Release(ap, bp, f.lo, f.hi), Until(an, bn, f.lo, f.hi)
        if isinstance(f, WeakUntil):
            return WeakUntil(ap, bp), StrongRelease(an, bn)
        if isinstance(f, StrongRelease):
            return StrongRelease(ap, bp), WeakUntil(an, bn)
        raise FormulaError(f"nnf: unknown node {type(f).__name__}")

    return fold(phi, node)[0]


# -- unrolling of bounded operators -------------------------------------------------------------


class _Budget:
    def __init__(self, limit: int) -> None:
        self.left = limit

    def spend(self, n: int, what: Formula) -> None:
        self.left -= n
        if self.left < 0:
            raise FormulaError(
                f"unrolling {type(what).__name__}[{getattr(what, 'lo', 0)}:"
                f"{getattr(what, 'hi', None)}] would create too many nodes; "
                "raise max_nodes or use a smaller bound"
            )


def _unroll_until(a: Formula, b: Formula, lo: int, hi: int | None) -> Formula:
    """``a U[lo:hi] b`` with X only (``hi=None`` ends in an unbounded ``U``)."""
    if hi is None:
        f: Formula = Until(a, b)
        span = 0
    else:
        span = hi - lo
        f = b  # a U[0:0] b
        for _ in range(span):
            f = Or((b, And((a, Next(f)))))
    for _ in range(lo):
        f = And((a, Next(f)))
    return f


def _unroll_release(a: Formula, b: Formula, lo: int, hi: int | None) -> Formula:
    """``a R[lo:hi] b`` = ``!(!a U[lo:hi] !b)``, pushed through: dual of the above."""
    if hi is None:
        f: Formula = Release(a, b)
    else:
        f = b
        for _ in range(hi - lo):
            f = And((b, Or((a, Next(f)))))
    for _ in range(lo):
        f = Or((a, Next(f)))
    return f


def _unroll_unary(a: Formula, lo: int, hi: int | None, unbounded: Callable[[Formula], Formula],
                  join: Callable[[tuple[Formula, ...]], Formula]) -> Formula:
    """``F[lo:hi] a`` (``unbounded=Finally``, ``join=Or``) or ``G[lo:hi] a`` (``Globally``,
    ``And``) with X only: ``a join X(a join ...)`` over the span, behind ``X^lo``."""
    if hi is None:
        f: Formula = unbounded(a)
    else:
        f = a
        for _ in range(hi - lo):
            f = join((a, Next(f)))
    for _ in range(lo):
        f = Next(f)
    return f


def unroll(phi: Formula, *, max_nodes: int = MAX_UNROLL_NODES) -> Formula:
    """Replace every bounded ``U``, ``R``, ``F``, ``G`` by nested ``X`` (no bounds remain).

    Follows the corrected definition (corrections, section 1): ``phi U[0:0] psi = psi``,
    ``phi U[0:k] psi = psi | (phi & X(phi U[0:k-1] psi))``, ``phi U[lo:hi] psi =
    phi & X(phi U[lo-1:hi-1] psi)`` for ``lo > 0``; ``F[lo:hi] = true U[lo:hi]`` and
    ``G = !F!`` (simplified: ``F[0:k] a = a | X F[0:k-1] a``, ``F[lo:hi] a = X F[lo-1:hi-1] a``).
    An unbounded upper end (``[lo:$]``) leaves ``X^lo`` of the unbounded operator. Raises
    :class:`FormulaError` when more than ``max_nodes`` nodes would be created.
    """
    budget = _Budget(max_nodes)

    def node(f: Formula, kids: tuple[Formula, ...]) -> Formula:
        g = f.with_children(kids) if kids != f.children else f
        if isinstance(g, Until | Release | Finally | Globally) and g.is_bounded:
            span = (g.hi - g.lo) if g.hi is not None else 0
            budget.spend(3 * span + 2 * g.lo + 1, g)
            if isinstance(g, Until):
                return _unroll_until(g.left, g.right, g.lo, g.hi)
            if isinstance(g, Release):
                return _unroll_release(g.left, g.right, g.lo, g.hi)
            if isinstance(g, Finally):
                return _unroll_unary(g.arg, g.lo, g.hi, Finally, Or)
            return _unroll_unary(g.arg, g.lo, g.hi, Globally, And)
        return g

    return fold(phi, node)


# -- simplification -----------------------------------------------------------------------------


def _const(f: Formula) -> bool | None:
    return f.value if isinstance(f, Const) else None


def _simplify_nary(f: And | Or, kids: tuple[Formula, ...]) -> Formula:
    is_and = isinstance(f, And)
    unit, zero = (TRUE, FALSE) if is_and else (FALSE, TRUE)
    out: dict[Formula, None] = {}
    for k in kids:
        parts = k.args if type(k) is type(f) else (k,)
        for p in parts:
            if p == zero:
                return zero
            if p == unit:
                continue
            out.setdefault(p, None)
    items = list(out)
    seen = set(items)
    for p in items:
        if Not(p) in seen:
            return zero
    if not items:
        return unit
    if len(items) == 1:
        return items[0]
    return And(tuple(items)) if is_and else Or(tuple(items))


def _rel_constant(r: Rel) -> Formula:
    """Fold a relation between numbers when sympy decides it exactly."""
    d = r.lhs - r.rhs
    if not d.is_number:
        return r
    sign = {"<": d.is_negative, ">": d.is_positive, "<=": d.is_nonpositive, ">=": d.is_nonnegative}
    v = sign[r.op]
    if v is None:
        return r
    return TRUE if v else FALSE


def _simplify_node(f: Formula, kids: tuple[Formula, ...]) -> Formula:
    """One simplification step at ``f``, whose children are already ``kids`` (simplified)."""
    if isinstance(f, Rel):
        return _rel_constant(f)
    if not kids:
        return f
    for kinds, rule in _RULES:
        if isinstance(f, kinds):
            return rule(f, kids)
    return f.with_children(kids)


def _simplify_not(f: Formula, kids: tuple[Formula, ...]) -> Formula:
    a = kids[0]
    if isinstance(a, Const):
        return Const(not a.value)
    if isinstance(a, Not):
        return a.arg
    return Not(a)


def _simplify_implies(f: Formula, kids: tuple[Formula, ...]) -> Formula:
    a, b = kids
    if _const(a) is not None:
        return b if a == TRUE else TRUE
    if _const(b) is not None:
        return TRUE if b == TRUE else _simplify_node(Not(a), (a,))
    return TRUE if a == b else Implies(a, b)


def _simplify_equiv(f: Formula, kids: tuple[Formula, ...]) -> Formula:
    """``<->`` and ``xor`` (its negation)."""
    a, b = kids
    ca, cb = _const(a), _const(b)
    flip = isinstance(f, Xor)
    if ca is not None or cb is not None:
        c, other = (ca, b) if ca is not None else (cb, a)
        if c != flip:
            return other
        return _simplify_node(Not(other), (other,))
    if a == b:
        return FALSE if flip else TRUE
    return type(f)(a, b)  # type: ignore[call-arg]


def _simplify_next(f: Formula, kids: tuple[Formula, ...]) -> Formula:
    a = kids[0]
    return a if isinstance(a, Const) else Next(a)


def _simplify_unary(f: Finally | Globally, kids: tuple[Formula, ...]) -> Formula:
    """``F[lo:hi]`` and ``G[lo:hi]``."""
    a = kids[0]
    if isinstance(a, Const):
        return a  # F[l:h] true = true, G[l:h] false = false, and dually
    if f.lo == 0 and f.hi == 0:
        return a
    if not f.is_bounded and type(a) is type(f) and not a.is_bounded:
        return a  # F F a = F a, G G a = G a
    if not f.is_bounded and isinstance(a, Globally | Finally) and not a.is_bounded:
        inner = a.arg
        if type(inner) is type(f) and not inner.is_bounded:
            return a  # F G F a = G F a, G F G a = F G a
    return type(f)(a, f.lo, f.hi)


def _simplify_until(f: Until | Release, kids: tuple[Formula, ...]) -> Formula:
    """``U[lo:hi]`` and ``R[lo:hi]``."""
    a, b = kids
    is_until = isinstance(f, Until)
    if f.lo == 0 and f.hi == 0:
        return b
    if not f.is_bounded:
        if _const(b) is not None:
            return b  # a U true = true, a U false = false, a R b likewise
        if is_until and a == FALSE:
            return b
        if is_until and a == TRUE:
            return Finally(b)
        if not is_until and a == TRUE:
            return b
        if not is_until and a == FALSE:
            return Globally(b)
        if a == b:
            return a
    elif f.lo == 0:
        if is_until and b == FALSE:
            return FALSE
        if is_until and b == TRUE:
            return TRUE
        if not is_until and b == TRUE:
            return TRUE
        if not is_until and b == FALSE:
            return FALSE
    return type(f)(a, b, f.lo, f.hi)


def _simplify_weak(f: WeakUntil | StrongRelease, kids: tuple[Formula, ...]) -> Formula:
    """``a W b`` and its dual ``a M b``."""
    a, b = kids
    weak = isinstance(f, WeakUntil)
    zero, unit = (TRUE, FALSE) if weak else (FALSE, TRUE)
    if b == zero or a == zero:
        return zero  # a W true = true W b = true, a M false = false M b = false
    if a == unit or a == b:
        return b  # false W b = b, true M b = b, a W a = a M a = a
    if b == unit:
        return Globally(a) if weak else Finally(a)  # a W false = G a, a M true = F a
    return type(f)(a, b)


#: The simplification rule of each kind of node with children (relations are folded apart).
_RULES: tuple[tuple[Any, Callable[[Any, tuple[Formula, ...]], Formula]], ...] = (
    (Not, _simplify_not),
    (And | Or, _simplify_nary),
    (Implies, _simplify_implies),
    (Equiv | Xor, _simplify_equiv),
    (Next, _simplify_next),
    (Finally | Globally, _simplify_unary),
    (Until | Release, _simplify_until),
    (WeakUntil | StrongRelease, _simplify_weak),
)


def simplify(phi: Formula) -> Formula:
    """A simpler formula with the same language.

    Folds ``true``/``false`` and relations between numbers (decided exactly by sympy),
    flattens and deduplicates ``&``/``|`` (``a & !a = false``), removes double negation, and
    uses ``F F a = F a``, ``G G a = G a``, ``F G F a = G F a``, ``G F G a = F G a``,
    ``F[0:0] a = a``, ``a U true = true``, ``false U a = a``, ``true U a = F a``, ...
    """
    return fold(phi, _simplify_node)


# -- substitution -------------------------------------------------------------------------------


def substitute(phi: Formula, mapping: Mapping[str | Formula, object]) -> Formula:
    """Replace atoms: keys are abstract propositions (or their names) or relations, values
    anything :func:`automata.formula.as_formula` accepts (a parsed formula, a relation ...).

    Use it to define abstract propositions, e.g. ``substitute(parse("G safe"),
    {"safe": parse("P(hazard) < 0.1")})``.
    """
    table: dict[Formula, Formula] = {}
    for k, v in mapping.items():
        key = Prop(k) if isinstance(k, str) else k
        if not (isinstance(key, Formula) and key.is_atom):
            raise FormulaError(f"substitute: {k!r} is not an atomic proposition")
        table[key] = as_formula(v)

    def node(f: Formula, kids: tuple[Formula, ...]) -> Formula:
        if f.is_atom:
            return table.get(f, f)
        return f.with_children(kids) if kids != f.children else f

    return fold(phi, node)
