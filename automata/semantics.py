"""Reference semantics: a direct evaluator of iLTL on ultimately periodic (lasso) words.

A lasso word is a finite ``prefix`` followed by a non-empty ``loop`` repeated forever:
``sigma = prefix loop loop loop ...``. Its letters are either sets of atomic propositions
that hold (the paper's ``L(b)``, eq. ``labels``) or beliefs, which are labelled first through
a model (:func:`automata.labels.labeler`).

The satisfaction relation is the paper's (section "Time-Dependent Safety Constraints") with
the corrections of ``docs/language.md``:

* ``sigma |= f`` iff ``f`` holds at ``sigma(0)``; ``sigma |= !phi`` iff not ``sigma |= phi``;
* ``sigma |= X phi`` iff ``sigma^1 |= phi``;
* ``sigma |= phi U[lo:hi] psi`` iff some ``t`` with ``lo <= t <= hi`` has ``sigma^t |= psi``
  and ``sigma^t' |= phi`` for every ``t' < t`` (``hi = None``: no upper bound);
* ``phi R[lo:hi] psi`` = ``!(!phi U[lo:hi] !psi)``, ``F`` = ``true U``, ``G`` = ``!F!``,
  ``phi W psi`` = ``(phi U psi) | G phi``, ``phi M psi`` = ``psi U (phi & psi)``.

The word has ``n = len(prefix) + len(loop)`` distinct positions; every subformula's truth is
computed at each of them, bottom-up (no recursion): unbounded operators as least or greatest
fixpoints of their one-step expansions, bounded ones straight from the definition above.
This module shares no code with the automata; the translator's tests check against it.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from automata.formula import (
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
    atoms,
    fold,
)
from automata.propositions import FormulaError

if TYPE_CHECKING:
    from toolkit.model import POMDP

__all__ = ["evaluate", "evaluate_positions", "Letter"]

#: A letter: the set of atomic propositions that hold (strings name abstract propositions),
#: or a mapping from propositions to truth values.
Letter = Collection[Formula | str] | Mapping[Formula | str, bool]


def _letter_set(letter: Any) -> set[Formula]:
    if isinstance(letter, Mapping):
        items: Iterable[Any] = (k for k, v in letter.items() if v)
    else:
        items = letter
    out: set[Formula] = set()
    for x in items:
        if isinstance(x, str):
            out.add(Prop(x))
        elif isinstance(x, Formula) and x.is_atom:
            out.add(x)
        else:
            raise FormulaError(f"a letter holds atomic propositions or names, got {x!r}")
    return out


class _Word:
    def __init__(self, n_prefix: int, n_loop: int) -> None:
        self.k = n_prefix
        self.p = n_loop
        self.n = n_prefix + n_loop
        self.succ = np.array([i + 1 for i in range(self.n - 1)] + [n_prefix], dtype=np.intp)

    def pos(self, i: int, t: int) -> int:
        """Position of time ``i + t`` for the word position ``i`` (0 <= i < n)."""
        j = i + t
        if j < self.n:
            return j
        return self.k + (j - self.k) % self.p


def _lfp(w: _Word, step: Any) -> np.ndarray:
    """Least fixpoint of ``res[i] = step(i, res[succ(i)])``, from all-false."""
    return _fixpoint(w, step, False)


def _gfp(w: _Word, step: Any) -> np.ndarray:
    """Greatest fixpoint of ``res[i] = step(i, res[succ(i)])``, from all-true."""
    return _fixpoint(w, step, True)


def _fixpoint(w: _Word, step: Any, start: bool) -> np.ndarray:
    res = np.full(w.n, start, dtype=bool)
    changed = True
    while changed:  # monotone: at most n + 1 rounds, 2 in practice (backwards sweeps)
        changed = False
        for i in range(w.n - 1, -1, -1):
            v = bool(step(i, res[w.succ[i]]))
            if v != res[i]:
                res[i] = v
                changed = True
    return res


def _horizon(w: _Word, lo: int, hi: int | None) -> tuple[int, int]:
    """An interval ``[lo', hi']`` that decides ``U[lo:hi]`` on this word.

    For ``t >= len(prefix)`` the position of time ``i + t`` repeats with period ``len(loop)``,
    so a smallest witness ``t`` of ``U[lo:hi]`` lies below ``max(lo, len(prefix)) + len(loop)``,
    and a lower bound beyond ``len(prefix) + len(loop)`` may be lowered by whole loops (the
    positions visited before it stay the same set).
    """
    base = w.k + w.p
    if lo > base:
        shift = ((lo - base) // w.p) * w.p
        lo -= shift
        hi = None if hi is None else hi - shift
    cap = max(lo, w.k) + w.p
    return lo, cap if hi is None else min(hi, cap)


def _bounded_until(w: _Word, a: np.ndarray, b: np.ndarray, lo: int, hi: int | None) -> np.ndarray:
    """``a U[lo:hi] b`` at every position, straight from the definition."""
    lo2, hi2 = _horizon(w, lo, hi)
    res = np.zeros(w.n, dtype=bool)
    for i in range(w.n):
        for t in range(hi2 + 1):
            j = w.pos(i, t)
            if t >= lo2 and b[j]:
                res[i] = True
                break
            if not a[j]:
                break
    return res


def _node(
    f: Formula, kids: tuple[np.ndarray, ...], w: _Word, letters: list[set[Formula]]
) -> np.ndarray:
    n = w.n
    if isinstance(f, Const):
        return np.full(n, f.value, dtype=bool)
    if isinstance(f, Prop | Rel):
        return np.array([f in letters[i] for i in range(n)], dtype=bool)
    if isinstance(f, Not):
        return ~kids[0]
    if isinstance(f, And):
        return np.logical_and.reduce(kids)
    if isinstance(f, Or):
        return np.logical_or.reduce(kids)
    if isinstance(f, Xor):
        return kids[0] ^ kids[1]
    if isinstance(f, Implies):
        return ~kids[0] | kids[1]
    if isinstance(f, Equiv):
        return kids[0] == kids[1]
    if isinstance(f, Next):
        return kids[0][w.succ]
    if isinstance(f, Finally):
        if f.is_bounded:
            return _bounded_until(w, np.ones(n, dtype=bool), kids[0], f.lo, f.hi)
        a = kids[0]
        return _lfp(w, lambda i, nxt: a[i] or nxt)
    if isinstance(f, Globally):
        if f.is_bounded:
            return ~_bounded_until(w, np.ones(n, dtype=bool), ~kids[0], f.lo, f.hi)
        a = kids[0]
        return _gfp(w, lambda i, nxt: a[i] and nxt)
    if isinstance(f, Until):
        a, b = kids
        if f.is_bounded:
            return _bounded_until(w, a, b, f.lo, f.hi)
        return _lfp(w, lambda i, nxt: b[i] or (a[i] and nxt))
    if isinstance(f, Release):
        a, b = kids
        if f.is_bounded:
            return ~_bounded_until(w, ~a, ~b, f.lo, f.hi)
        return _gfp(w, lambda i, nxt: b[i] and (a[i] or nxt))
    if isinstance(f, WeakUntil):
        a, b = kids
        return _gfp(w, lambda i, nxt: b[i] or (a[i] and nxt))
    if isinstance(f, StrongRelease):
        a, b = kids
        return _lfp(w, lambda i, nxt: b[i] and (a[i] or nxt))
    raise FormulaError(f"cannot evaluate {type(f).__name__}")


def _letters(
    phi: Formula,
    word: Sequence[Any],
    model: POMDP | None,
    margin: float,
) -> list[set[Formula]]:
    if model is None:
        return [_letter_set(x) for x in word]
    from automata.labels import labeler

    props = tuple(a for a in atoms(phi))
    lab = labeler(props, model, margin=margin)
    bits = lab.labels(np.asarray(word, dtype=float).reshape(len(word), model.n_states))
    return [{p for p, v in zip(props, row, strict=True) if v} for row in bits]


def evaluate_positions(phi: Formula, prefix: Sequence[Any], loop: Sequence[Any], *,
                       model: POMDP | None = None, margin: float = 0.0) -> np.ndarray:
    """Truth of ``phi`` at each position ``0 .. len(prefix) + len(loop) - 1`` of the lasso.

    Without ``model``, letters are sets of atoms (or names of abstract propositions), or
    mappings from atoms to truth values. With ``model``, letters are beliefs (vectors over the
    model's states), labelled with :func:`automata.labels.labeler` (``margin`` as there).
    """
    if len(loop) == 0:
        raise FormulaError("the loop of a lasso word must not be empty")
    word = list(prefix) + list(loop)
    letters = _letters(phi, word, model, margin)
    w = _Word(len(prefix), len(loop))
    return fold(phi, lambda f, kids: _node(f, kids, w, letters))


def evaluate(phi: Formula, prefix: Sequence[Any], loop: Sequence[Any], *,
             model: POMDP | None = None, margin: float = 0.0) -> bool:
    """Whether the lasso word ``prefix loop loop ...`` satisfies ``phi`` (at time 0)."""
    return bool(evaluate_positions(phi, prefix, loop, model=model, margin=margin)[0])
