"""Labels of beliefs: the paper's ``L(b)`` (eq. ``labels``), for one belief or a batch.

``L(b) = {f atomic proposition of phi | f holds at b}``: here a bit vector over the formula's
atomic propositions (:func:`automata.formula.atoms` order), for one belief (shape ``(k,)``)
or for a batch (``(n, k)``: ``10^5`` beliefs in one call, through numpy functions that sympy's
``lambdify`` generates from the bound expressions -- from expression trees, never from text).

Relations are evaluated exactly as written: ``P(goal) > 0.8`` and ``P(goal) >= 0.8`` differ at
``P(goal) = 0.8``; the paper's bare function ``f`` is ``f > 0``. Arithmetic is IEEE double
precision on the given belief vectors; a relation whose value is undefined (NaN) is false.
An optional ``margin`` gives robust labels: a relation counts as true only when it holds with
room ``margin`` (``lhs > rhs`` needs ``lhs - rhs > margin``, ``lhs <= rhs`` needs
``lhs - rhs <= -margin``); a negative margin widens instead.

Only relations over beliefs can label beliefs: an abstract proposition (``p``) has no value
at a belief, and :func:`labeler` refuses it, naming it.

Support propositions. Some relations are questions about the belief's *support* only: a
combination of belief quantities with nonnegative coefficients and no constant compared with
0 (``b[s] > 0``, ``P(S) > 0``, ``b[s] <= 0``, ``2 b[s] + P(S) > 0``, ``entropy(b) > 0``), and
``P(S)`` compared with 1 (``P(S) >= 1``, ``P(S) < 1``: the support lies inside ``S``). Given
a boolean support mask (``labels(B, support=...)``), their truth is read from the mask and
not from the floating-point values, which may have underflowed to 0 for states that are in
the support (:mod:`verification.exact` tracks the support structurally). Without a mask, and
with a nonzero ``margin`` (which makes ``b[s] > 0`` mean ``b[s] > margin``), every relation
is evaluated from the values.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy
from sympy.polys.polyerrors import GeneratorsNeeded

from automata.formula import Formula, Prop, Rel, atoms
from automata.propositions import (
    Feature,
    FormulaError,
    bind_expression,
    rebuilt_if_changed,
    rewrite_tree,
)
from toolkit.errors import ModelError

if TYPE_CHECKING:
    from toolkit.model import POMDP

__all__ = ["Labeler", "SupportRule", "labeler", "pack_labels", "support_rule"]


def _vmin(*xs: Any) -> Any:
    return functools.reduce(np.minimum, xs)


def _vmax(*xs: Any) -> Any:
    return functools.reduce(np.maximum, xs)


_VMIN = sympy.Function("_vmin")
_VMAX = sympy.Function("_vmax")


def _numpy_min_max(e: Any) -> Any:
    """``e`` with each ``Min``/``Max`` as ``_vmin``/``_vmax``: numpy reductions over the
    columns, linear in the number of arguments (sympy would print a nested ``Piecewise``).

    Why not ``e.replace(sympy.Max, _VMAX)``: it first rebuilds a ``Max`` whose arguments
    changed (a ``Min`` among them) with sympy's evaluation, which compares them pairwise.
    """
    def node(x: Any, args: list[Any]) -> Any:
        if isinstance(x, sympy.Max):
            return _VMAX(*args)
        if isinstance(x, sympy.Min):
            return _VMIN(*args)
        return rebuilt_if_changed(x, args, x.func)

    return rewrite_tree(e, node)


def _feature_values(B: np.ndarray, features: Sequence[Feature]) -> list[np.ndarray]:
    cols: list[np.ndarray] = []
    ent: np.ndarray | None = None
    for feat in features:
        if feat.kind == "entropy":
            if ent is None:
                with np.errstate(divide="ignore", invalid="ignore"):
                    logs = np.log(np.where(B > 0, B, 1.0))
                ent = -np.add.reduce(np.where(B > 0, B * logs, 0.0), axis=1)
            cols.append(ent)
        elif len(feat.states) == 1:
            cols.append(B[:, feat.states[0]])
        else:
            cols.append(np.add.reduce(B[:, list(feat.states)], axis=1))
    return cols


@dataclasses.dataclass(frozen=True)
class SupportRule:
    """How the truth of one relation follows from the support of the belief alone.

    ``kind == "any"``: the test is whether some term of ``terms`` has all its features
    positive (a sum feature is positive iff the support meets its states, the entropy iff the
    support has two states or more). ``kind == "within"``: whether the support lies inside the
    states of the one feature ``terms[0][0]`` (its sum is then 1). ``holds`` is ``"always"``,
    ``"never"``, ``"if"`` (the test) or ``"unless"`` (its negation).
    """

    kind: str
    terms: tuple[tuple[int, ...], ...]
    holds: str


# (relation's operator, sign of the polynomial) -> holds, for "any": d = sign * (a sum of
# products of nonnegative features with positive coefficients), which is >= 0 and is > 0
# exactly when the test holds.
_ANY = {(">", 1): "if", (">=", 1): "always", ("<", 1): "never", ("<=", 1): "unless",
        (">", -1): "never", (">=", -1): "unless", ("<", -1): "if", ("<=", -1): "always"}
# For "within": d = sign * c * (P(S) - 1) with c > 0; P(S) - 1 <= 0, = 0 exactly when the test
# holds.
_WITHIN = {(">", 1): "never", (">=", 1): "if", ("<", 1): "unless", ("<=", 1): "always",
           (">", -1): "unless", (">=", -1): "always", ("<", -1): "never", ("<=", -1): "if"}


def _sign(c: Any) -> int:
    if isinstance(c, sympy.Expr) and c.is_number:
        if c.is_positive:
            return 1
        if c.is_negative:
            return -1
    return 0


def support_rule(difference: sympy.Expr, op: str, symbols: Sequence[sympy.Symbol],
                 features: Sequence[Feature]) -> SupportRule | None:
    """The :class:`SupportRule` of the relation ``difference op 0`` over bound feature
    ``symbols`` (:func:`automata.propositions.bind_expression`), or None when its truth is
    not a function of the support. Only small polynomials are examined (powers up to 16)."""
    if not difference.free_symbols or any(
            not (p.exp.is_Integer and 0 < p.exp <= 16) for p in difference.atoms(sympy.Pow)):
        return None
    try:
        poly = sympy.Poly(difference, *symbols)
    except (sympy.PolynomialError, GeneratorsNeeded):
        return None
    const = sympy.Integer(0)
    terms: list[tuple[tuple[int, ...], Any]] = []
    for monom, coeff in poly.terms():
        if not any(monom):
            const = coeff
        else:
            terms.append((tuple(i for i, e in enumerate(monom) if e), coeff))
    signs = {_sign(c) for _, c in terms}
    if not terms or 0 in signs or len(signs) != 1:
        return None
    sign = signs.pop()
    if const == 0:
        return SupportRule("any", tuple(t for t, _ in terms), _ANY[(op, sign)])
    if len(terms) != 1:
        return None
    idx, coeff = terms[0]
    if len(idx) != 1 or poly.degree(symbols[idx[0]]) != 1 or features[idx[0]].kind != "sum":
        return None
    if (const + coeff).is_zero is not True:
        return None
    return SupportRule("within", (idx,), _WITHIN[(op, sign)])


def _support_test(rule: SupportRule, support: np.ndarray, features: Sequence[Feature]
                  ) -> np.ndarray:
    """The rule's test on each row of a boolean support matrix ``(n, S)``."""
    if rule.kind == "within":
        outside = np.ones(support.shape[1], dtype=bool)
        outside[list(features[rule.terms[0][0]].states)] = False
        return np.asarray(~support[:, outside].any(axis=1))
    out = np.zeros(support.shape[0], dtype=bool)
    for term in rule.terms:
        ok = np.ones(support.shape[0], dtype=bool)
        for f in term:
            feat = features[f]
            if feat.kind == "entropy":
                ok &= support.sum(axis=1) >= 2
            else:
                ok &= support[:, list(feat.states)].any(axis=1)
        out |= ok
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class Labeler:
    """Computes ``L(b)`` for the atomic propositions ``propositions`` on one model.

    Build with :func:`labeler`. ``labels(B)`` labels a batch, ``label(b)`` one belief (the
    same code, so the two agree bit for bit), ``letter(b)`` gives the set form.
    """

    propositions: tuple[Rel, ...]
    n_states: int
    margin: float
    features: tuple[Feature, ...]
    _fn: Callable[..., Any] = dataclasses.field(repr=False)
    #: One entry per proposition: its :class:`SupportRule`, or None (a question of values).
    support_rules: tuple[SupportRule | None, ...] = ()

    def labels(self, beliefs: Any, support: Any = None) -> np.ndarray:
        """Bit matrix ``(n, k)``: entry ``[i, j]`` is whether proposition ``j`` holds at
        belief ``i`` (the rows of ``beliefs``, an ``(n, S)`` array).

        ``support``, if given, is a boolean ``(n, S)`` mask of each belief's support (it may
        hold states whose value underflowed to 0); the support propositions (module
        docstring) are then decided from it. Without a nonzero margin only."""
        B = np.asarray(beliefs, dtype=float)
        if B.ndim != 2 or B.shape[1] != self.n_states:
            raise ModelError(
                f"beliefs must be an (n, {self.n_states}) array for this model, "
                f"got shape {B.shape}"
            )
        out = self._value_labels(B)
        if support is not None and self.margin == 0.0 and any(self.support_rules):
            mask = np.asarray(support, dtype=bool)
            if mask.shape != B.shape:
                raise ModelError(f"the support mask must have the shape of the beliefs "
                                 f"{B.shape}, got {mask.shape}")
            for j, rule in enumerate(self.support_rules):
                if rule is None:
                    continue
                if rule.holds in ("always", "never"):
                    out[:, j] = rule.holds == "always"
                else:
                    test = _support_test(rule, mask, self.features)
                    out[:, j] = test if rule.holds == "if" else ~test
        return out

    def _value_labels(self, B: np.ndarray) -> np.ndarray:
        n = B.shape[0]
        k = len(self.propositions)
        out = np.zeros((n, k), dtype=bool)
        if k == 0 or n == 0:
            return out
        with np.errstate(all="ignore"):
            cols = _feature_values(B, self.features)
            values = self._fn(*cols)
            m = self.margin
            for j, prop in enumerate(self.propositions):
                lhs = np.asarray(values[2 * j], dtype=float)  # (n,) or a scalar: the
                rhs = np.asarray(values[2 * j + 1], dtype=float)  # comparison broadcasts
                op = prop.op
                if m == 0.0:
                    if op == "<":
                        res = lhs < rhs
                    elif op == "<=":
                        res = lhs <= rhs
                    elif op == ">":
                        res = lhs > rhs
                    else:
                        res = lhs >= rhs
                else:
                    d = lhs - rhs
                    if op == "<":
                        res = d < -m
                    elif op == "<=":
                        res = d <= -m
                    elif op == ">":
                        res = d > m
                    else:
                        res = d >= m
                out[:, j] = res
        return out

    def label(self, belief: Any, support: Any = None) -> np.ndarray:
        """Bit vector ``(k,)`` of ``L(b)`` for one belief ``b`` (a vector over the states);
        ``support`` as in :meth:`labels`, one boolean per state."""
        b = np.asarray(belief, dtype=float)
        if b.ndim != 1:
            raise ModelError(f"a belief is a vector of {self.n_states} numbers, got {b.shape}")
        mask = None if support is None else np.asarray(support, dtype=bool)[None, :]
        return self.labels(b[None, :], mask)[0]

    def letter(self, belief: Any) -> frozenset[Rel]:
        """``L(b)`` as the set of propositions that hold at ``b`` (paper, eq. ``labels``)."""
        bits = self.label(belief)
        return frozenset(p for p, v in zip(self.propositions, bits, strict=True) if v)

    def codes(self, beliefs: Any, support: Any = None) -> np.ndarray:
        """Labels of a batch packed into integers: bit ``j`` is proposition ``j``
        (``support`` as in :meth:`labels`)."""
        return pack_labels(self.labels(beliefs, support))


def pack_labels(bits: np.ndarray) -> np.ndarray:
    """Pack a bit matrix ``(n, k)`` (``k <= 64``) into ``uint64`` codes, bit ``j`` = column j."""
    bits = np.asarray(bits, dtype=bool)
    k = bits.shape[-1]
    if k > 64:
        raise FormulaError(f"cannot pack {k} propositions into 64-bit codes")
    if k < 63:  # a matrix product in int64 is exact here, and much faster
        return np.asarray(bits.astype(np.int64) @ (np.int64(1) << np.arange(k, dtype=np.int64)),
                          dtype=np.int64).astype(np.uint64)
    weights = np.left_shift(np.uint64(1), np.arange(k, dtype=np.uint64))
    return (bits.astype(np.uint64) * weights).sum(axis=-1, dtype=np.uint64)


def labeler(
    formula: Formula | Sequence[Formula],
    model: POMDP,
    *,
    margin: float = 0.0,
) -> Labeler:
    """Bind the atomic propositions of ``formula`` (or a sequence of atoms) to ``model``.

    Each relation's belief symbols are resolved against the model's state names and named
    regions; unknown names raise :class:`toolkit.errors.ModelError` naming them, abstract
    propositions and constants raise :class:`automata.propositions.FormulaError`.

    Examples
    --------
    >>> from automata import parse
    >>> from toolkit.domains import tiger
    >>> lab = labeler(parse("G (P(tiger-left) > 0.9) | F (P(tiger-right) < 0.2)"), tiger())
    >>> B = np.array([[0.95, 0.05], [0.5, 0.5]])
    >>> lab.labels(B)   # one row per belief, one column per atomic proposition
    array([[ True,  True],
           [False, False]])
    >>> lab.codes(B).tolist()   # the same as letters: bit i is proposition i
    [3, 0]
    """
    props = atoms(formula) if isinstance(formula, Formula) else tuple(formula)
    rels: list[Rel] = []
    for p in props:
        if isinstance(p, Prop):
            raise FormulaError(
                f"proposition {p} is abstract (not a relation over beliefs), so it has no "
                "value at a belief; write a relation such as P(region) > 0.5 instead"
            )
        if not isinstance(p, Rel):
            raise FormulaError(f"{p!r} is not an atomic proposition")
        rels.append(p)
    m = float(margin)
    if not np.isfinite(m):
        raise FormulaError(f"margin must be a finite number, got {margin!r}")
    exprs: list[sympy.Expr] = []
    for r in rels:
        exprs.extend((r.lhs, r.rhs))
    bound = bind_expression(exprs, model)
    tup = _numpy_min_max(bound.expr)
    fn = sympy.lambdify(
        bound.symbols,
        list(tup.args),
        modules=[{"_vmin": _vmin, "_vmax": _vmax}, "numpy"],
        cse=True,
    )
    rules = tuple(
        support_rule(lhs - rhs, r.op, bound.symbols, bound.features)
        for r, lhs, rhs in zip(rels, tup.args[0::2], tup.args[1::2], strict=True)
    ) if m == 0.0 else ()
    return Labeler(tuple(rels), model.n_states, m, bound.features, fn, rules)
