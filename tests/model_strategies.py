"""Hypothesis strategies for small random models, shared by the learner's tests."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from toolkit.model import POMDP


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


def observed_model(draw: st.DrawFn, states: tuple[int, int], actions: tuple[int, int],
                   reward: tuple[int, int], name: str, mixed_start: bool = False) -> POMDP:
    """A fully observable model (the observation is the state) with a region ``goal``:
    ``states`` and ``actions`` ranges of sizes, rewards in the ``reward`` range; it starts in
    state 0, or with ``mixed_start`` possibly in a mixture of states 0 and 1."""
    S = draw(st.integers(*states))
    A = draw(st.integers(*actions))
    T = transitions(draw, S, A)
    R = rewards(draw, S, A, *reward)
    goal = region(draw, S)
    p0 = np.zeros(S)
    if not mixed_start or draw(st.booleans()):
        p0[0] = 1.0
    else:
        p0[[0, 1]] = [0.25, 0.75] if draw(st.booleans()) else [0.5, 0.5]
    return POMDP.create(S, A, S, T, np.eye(S), R, 0.9, p0, regions={"goal": goal}, name=name)
