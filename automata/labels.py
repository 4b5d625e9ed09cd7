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
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy

from automata.formula import Formula, Prop, Rel, atoms
from automata.propositions import Feature, FormulaError, bind_expression
from toolkit.errors import ModelError

if TYPE_CHECKING:
    from toolkit.model import POMDP

__all__ = ["Labeler", "labeler", "pack_labels"]


def _vmin(*xs: Any) -> Any:
    return functools.reduce(np.minimum, xs)


def _vmax(*xs: Any) -> Any:
    return functools.reduce(np.maximum, xs)


_VMIN = sympy.Function("_vmin")
_VMAX = sympy.Function("_vmax")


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

    def labels(self, beliefs: Any) -> np.ndarray:
        """Bit matrix ``(n, k)``: entry ``[i, j]`` is whether proposition ``j`` holds at
        belief ``i`` (the rows of ``beliefs``, an ``(n, S)`` array)."""
        B = np.asarray(beliefs, dtype=float)
        if B.ndim != 2 or B.shape[1] != self.n_states:
            raise ModelError(
                f"beliefs must be an (n, {self.n_states}) array for this model, "
                f"got shape {B.shape}"
            )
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
                lhs = np.broadcast_to(np.asarray(values[2 * j], dtype=float), (n,))
                rhs = np.broadcast_to(np.asarray(values[2 * j + 1], dtype=float), (n,))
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

    def label(self, belief: Any) -> np.ndarray:
        """Bit vector ``(k,)`` of ``L(b)`` for one belief ``b`` (a vector over the states)."""
        b = np.asarray(belief, dtype=float)
        if b.ndim != 1:
            raise ModelError(f"a belief is a vector of {self.n_states} numbers, got {b.shape}")
        return self.labels(b[None, :])[0]

    def letter(self, belief: Any) -> frozenset[Rel]:
        """``L(b)`` as the set of propositions that hold at ``b`` (paper, eq. ``labels``)."""
        bits = self.label(belief)
        return frozenset(p for p, v in zip(self.propositions, bits, strict=True) if v)

    def codes(self, beliefs: Any) -> np.ndarray:
        """Labels of a batch packed into integers: bit ``j`` is proposition ``j``."""
        return pack_labels(self.labels(beliefs))


def pack_labels(bits: np.ndarray) -> np.ndarray:
    """Pack a bit matrix ``(n, k)`` (``k <= 64``) into ``uint64`` codes, bit ``j`` = column j."""
    bits = np.asarray(bits, dtype=bool)
    k = bits.shape[-1]
    if k > 64:
        raise FormulaError(f"cannot pack {k} propositions into 64-bit codes")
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
    tup = bound.expr.replace(sympy.Min, _VMIN).replace(sympy.Max, _VMAX)
    fn = sympy.lambdify(
        bound.symbols,
        list(tup.args),
        modules=[{"_vmin": _vmin, "_vmax": _vmax}, "numpy"],
        cse=True,
    )
    return Labeler(tuple(rels), model.n_states, m, bound.features, fn)
