"""Hypothesis strategies for small random models, shared by the learner's tests."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st


def transitions(draw: st.DrawFn, S: int, A: int) -> np.ndarray:
    """``T[a, s]``: one or two successors per state and action, weights 1 to 3 (rationals)."""
    T = np.zeros((A, S, S))
    for a in range(A):
        for s in range(S):
            succ = draw(st.lists(st.integers(0, S - 1), min_size=1, max_size=2, unique=True))
            w = draw(st.lists(st.integers(1, 3), min_size=len(succ), max_size=len(succ)))
            T[a, s, succ] = np.array(w, float) / sum(w)
    return T


def rewards(draw: st.DrawFn, S: int, A: int, low: int, high: int) -> np.ndarray:
    """``R[a, s]``, integers in ``[low, high]``."""
    vals = draw(st.lists(st.integers(low, high), min_size=A * S, max_size=A * S))
    return np.array(vals, float).reshape(A, S)


def region(draw: st.DrawFn, S: int) -> list[int]:
    """A proper non-empty subset of the states."""
    return draw(st.lists(st.integers(0, S - 1), min_size=1, max_size=S - 1, unique=True))
