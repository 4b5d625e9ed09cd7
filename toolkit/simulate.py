"""Sampling from a POMDP: a generative model, a batched stepper and a Gymnasium-style environment.

All randomness comes from a :class:`numpy.random.Generator` passed in; nothing here touches a
global random state. Sampling uses inverse transform on per-row cumulative sums laid end to end
(row ``s`` owns the keys in ``(s, s + 1]``), so one :func:`numpy.searchsorted` draws successors
for a whole batch of runs, for dense and sparse models alike.

Rewards are the model's expected immediate rewards ``R[a, s]`` (files with rewards that depend on
``s'`` or ``o`` are reduced to this expectation when they are read).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from toolkit import belief as _belief
from toolkit.errors import ModelError
from toolkit.model import POMDP


class _RowSampler:
    """Draws a column index from chosen rows of a row-stochastic matrix, vectorised."""

    def __init__(self, m: Any) -> None:
        csr = sp.csr_array(m, dtype=float, copy=True)
        csr.eliminate_zeros()
        counts = np.diff(csr.indptr)
        rows = np.repeat(np.arange(csr.shape[0]), counts)
        csum = np.cumsum(csr.data)
        before = np.concatenate(([0.0], csum))[csr.indptr[:-1]]
        within = csum - np.repeat(before, counts)
        totals = np.repeat(np.maximum(within[np.maximum(csr.indptr[1:] - 1, 0)], 1e-300), counts)
        self.keys = rows + within / totals  # row r's keys lie in (r, r + 1], the last one r + 1
        self.cols = csr.indices.astype(np.intp)
        # r + u can round up to r + 1 for large r; never let a draw leave its row.
        self.last = np.maximum(csr.indptr[1:] - 1, 0)

    def sample(self, rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        u = rng.random(rows.shape[0])
        idx = np.searchsorted(self.keys, rows + u, side="right")
        return self.cols[np.minimum(idx, self.last[rows])]


@dataclass(frozen=True)
class Step:
    """The outcome of one step of one or many runs."""

    state: np.ndarray  # s'
    observation: np.ndarray  # o ~ Z[a, s', .]
    reward: np.ndarray  # R[a, s]


class Simulator:
    """The POMDP's generative model ``(s, a) -> (s', o, r)``, for one run or a batch of runs."""

    def __init__(self, model: POMDP) -> None:
        self.model = model
        self._T = [_RowSampler(m) for m in model.T]
        self._Z = [_RowSampler(model.Z[a]) for a in range(model.n_actions)]
        self._p0 = _RowSampler(model.p0[None, :])

    def initial_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` hidden states drawn from ``p0``."""
        if n < 0:
            raise ModelError(f"number of runs must be non-negative, got {n}")
        return self._p0.sample(np.zeros(n, dtype=np.intp), rng)

    def step(
        self, states: np.ndarray | int, actions: np.ndarray | int | str, rng: np.random.Generator
    ) -> Step:
        """Advance runs in ``states`` by ``actions`` (one action for all, or one per run)."""
        model = self.model
        s = np.atleast_1d(np.asarray(states, dtype=np.intp))
        if s.size and (s.min() < 0 or s.max() >= model.n_states):
            raise ModelError(f"state index out of range 0..{model.n_states - 1}")
        if isinstance(actions, str | int | np.integer):
            acts = np.full(s.shape, model.action_index(actions), dtype=np.intp)
        else:
            acts = np.asarray(actions, dtype=np.intp)
            if acts.shape != s.shape:
                raise ModelError("one action per run: actions and states must have one shape")
            if acts.size and (acts.min() < 0 or acts.max() >= model.n_actions):
                raise ModelError(f"action index out of range 0..{model.n_actions - 1}")
        nxt = np.empty_like(s)
        obs = np.empty_like(s)
        for a in np.unique(acts):  # a loop over actions, not over runs
            sel = acts == a
            nxt[sel] = self._T[a].sample(s[sel], rng)
            obs[sel] = self._Z[a].sample(nxt[sel], rng)
        return Step(nxt, obs, model.R[acts, s])


@dataclass(frozen=True)
class Trajectory:
    """One simulated run: hidden states, actions, observations, rewards and beliefs."""

    states: np.ndarray  # (steps + 1,)
    actions: np.ndarray  # (steps,)
    observations: np.ndarray  # (steps,)
    rewards: np.ndarray  # (steps,)
    beliefs: np.ndarray  # (steps + 1, S)

    def discounted_return(self, discount: float) -> float:
        return float(np.sum(self.rewards * discount ** np.arange(self.rewards.size)))


def rollout(
    model: POMDP,
    policy: Callable[[np.ndarray], int | str],
    steps: int,
    rng: np.random.Generator,
    simulator: Simulator | None = None,
) -> Trajectory:
    """Simulate ``steps`` steps of ``policy`` (a function of the belief) from ``p0``."""
    if steps < 0:
        raise ModelError(f"steps must be non-negative, got {steps}")
    sim = simulator or Simulator(model)
    s = int(sim.initial_states(1, rng)[0])
    b = model.p0.copy()
    states, acts, obs, rews, beliefs = [s], [], [], [], [b]
    for _ in range(steps):
        a = model.action_index(policy(b))
        out = sim.step(s, a, rng)
        s, o = int(out.state[0]), int(out.observation[0])
        b = _belief.update(model, b, a, o)
        states.append(s)
        acts.append(a)
        obs.append(o)
        rews.append(float(out.reward[0]))
        beliefs.append(b)
    return Trajectory(
        np.array(states), np.array(acts, dtype=np.intp), np.array(obs, dtype=np.intp),
        np.array(rews), np.array(beliefs),
    )


class POMDPEnv:
    """A Gymnasium-style environment that shows observations only, never the hidden state.

    ``reset()`` returns ``(None, info)``: a POMDP has no observation before the first action
    (the initial belief ``p0`` stands for it). ``step(action)`` returns
    ``(observation, reward, terminated, truncated, info)`` with observation and action indices;
    ``terminated`` is always False (the models have no terminal states) and ``truncated`` is
    True once ``max_steps`` steps were taken. The generator is passed in, or made from
    ``reset(seed=...)`` as Gymnasium does.
    """

    def __init__(
        self, model: POMDP, rng: np.random.Generator, max_steps: int | None = None
    ) -> None:
        if max_steps is not None and max_steps < 1:
            raise ModelError(f"max_steps must be positive, got {max_steps}")
        self.model = model
        self.rng = rng
        self.max_steps = max_steps
        self.n_actions = model.n_actions
        self.n_observations = model.n_observations
        self._sim = Simulator(model)
        self._state: int | None = None
        self._t = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[None, dict[str, Any]]:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._state = int(self._sim.initial_states(1, self.rng)[0])
        self._t = 0
        return None, {}

    def step(self, action: int | str) -> tuple[int, float, bool, bool, dict[str, Any]]:
        if self._state is None:
            raise ModelError("call reset() before step()")
        out = self._sim.step(self._state, action, self.rng)
        self._state = int(out.state[0])
        self._t += 1
        truncated = self.max_steps is not None and self._t >= self.max_steps
        return int(out.observation[0]), float(out.reward[0]), False, truncated, {}
