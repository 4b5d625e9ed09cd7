"""Sampling from a POMDP: a generative model, the closed-loop runner and a Gymnasium-style
environment.

* :class:`Simulator`: the generative model ``(s, a) -> (s', o, r)``, batched over runs.
* :func:`simulate`: the one closed-loop runner (as POMDPs.jl's ``simulate(sim, pomdp, policy,
  updater)``): a policy on the product (or a bare model), the Bayes filter, the LDBA read on the
  label of the belief being left and the policy's epsilon-moves, over the true model, for many
  runs at once. :class:`ClosedLoop` is the loop built once (policy as a controller, simulator);
  :class:`Runs` its batched state (hidden states, beliefs, LDBA states, policy memory), which
  the Monte Carlo verifier steps itself between its verdicts; :class:`HistoryRecorder` records
  each run's rows (``iltl run``'s trace); :func:`rollout` is one recorded run on a bare model.
  :func:`toolkit.evaluate.discounted_return` and :mod:`verification.montecarlo` run on it.
* :class:`POMDPEnv`: observations only, step by step.

All randomness comes from a :class:`numpy.random.Generator` passed in; nothing here touches a
global random state. Sampling uses inverse transform on per-row cumulative sums laid end to end
(row ``s`` owns the keys in ``(s, s + 1]``), so one :func:`numpy.searchsorted` draws successors
for a whole batch of runs, for dense and sparse models alike.

Rewards are the model's expected immediate rewards ``R[a, s]`` (files with rewards that depend on
``s'`` or ``o`` are reduced to this expectation when they are read).
"""

from __future__ import annotations

import dataclasses
from bisect import bisect_right
from collections.abc import Callable, Hashable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Protocol

import numpy as np
import scipy.sparse as sp

from toolkit import belief as _belief
from toolkit.checks import check_int, check_rng
from toolkit.errors import ModelError
from toolkit.model import POMDP
from toolkit.policy import (
    AlphaVectorPolicy,
    BeliefPolicy,
    EpsilonRule,
    FiniteStateController,
    PolicyError,
    as_controller,
)
from toolkit.product import Product


class RowSampler:
    """Draws a column index from chosen rows of a row-stochastic matrix, vectorised
    (:meth:`sample`) or one at a time (:meth:`draw`)."""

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

    @cached_property
    def _lists(self) -> tuple[list[float], list[int], list[int]]:
        return self.keys.tolist(), self.cols.tolist(), self.last.tolist()

    def draw(self, row: int, u: float) -> int:
        """One column of ``row`` for one uniform number ``u`` (scalar, for one-at-a-time
        callers such as tree search: no array is built)."""
        keys, cols, last = self._lists
        return cols[min(bisect_right(keys, row + u), last[row])]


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
        self._T = [RowSampler(m) for m in model.T]
        self._Z = [RowSampler(model.Z[a]) for a in range(model.n_actions)]
        self._p0 = RowSampler(model.p0[None, :])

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
        """``sum_t discount^t r_t`` over the run's steps."""
        return float(np.sum(self.rewards * discount ** np.arange(self.rewards.size)))


# -- the closed loop: policy, Bayes filter, LDBA and epsilon-moves over the true model ----------


class Acting(Protocol):
    """What the closed loop asks of a policy: a :class:`toolkit.policy.Controller`, or the
    adapter of a plain belief policy when there is no product (:func:`closed_loop` on a model)."""

    @property
    def memory0(self) -> Hashable: ...

    @property
    def epsilon_by_verifier(self) -> bool: ...

    @property
    def has_memory(self) -> bool: ...

    @property
    def vectorised(self) -> bool: ...

    def act(self, b: np.ndarray, q: int, memory: Hashable = None) -> int: ...

    def next_memory(self, memory: Hashable, action: int, observation: int) -> Hashable: ...

    def act_batch(self, B: np.ndarray, Q: np.ndarray) -> np.ndarray: ...

    def act_batch_memory(self, B: np.ndarray, Q: np.ndarray,
                         memories: list[Hashable]) -> np.ndarray: ...


@dataclass(frozen=True, eq=False)
class _BeliefActs:
    """A policy of the belief alone (``b -> action`` index or name), run on a bare model."""

    model: POMDP
    fn: Callable[[np.ndarray], Any]
    batch: Callable[[np.ndarray], Any] | None = None
    memory0: Hashable = None
    epsilon_by_verifier: bool = False

    @property
    def has_memory(self) -> bool:
        return False

    @property
    def vectorised(self) -> bool:
        return self.batch is not None

    def act(self, b: np.ndarray, q: int, memory: Hashable = None) -> int:
        return self.model.action_index(self.fn(b))

    def next_memory(self, memory: Hashable, action: int, observation: int) -> Hashable:
        return memory

    def act_batch(self, B: np.ndarray, Q: np.ndarray) -> np.ndarray:
        assert self.batch is not None
        return np.asarray(self.batch(np.atleast_2d(B)), dtype=np.int64)

    def act_batch_memory(self, B: np.ndarray, Q: np.ndarray,
                         memories: list[Hashable]) -> np.ndarray:
        return np.array([self.act(b, int(q)) for b, q in zip(B, Q, strict=True)],
                        dtype=np.int64)


def _belief_acts(model: POMDP, policy: Any) -> _BeliefActs:
    """``policy`` (alpha vectors, a :class:`~toolkit.policy.BeliefPolicy` or a function of the
    belief) as the loop runs it on a bare model; a batch form where it has one."""
    if isinstance(policy, AlphaVectorPolicy):
        policy.check(model)
        return _BeliefActs(model, policy, policy.act_batch)
    if isinstance(policy, BeliefPolicy):
        return _BeliefActs(model, policy.fn, policy.batch)
    if callable(policy):
        return _BeliefActs(model, policy)
    raise PolicyError(f"without a product the policy must be a function of the belief, alpha "
                      f"vectors or a finite-state controller, got {type(policy).__name__}")


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """A policy closed around the true model, built once for any number of runs (:class:`Runs`).

    ``product`` is None for a bare model (no LDBA is tracked). ``fsc`` is set when a
    finite-state controller that plays model actions only is run from its tables
    (``fsc_actions``, ``fsc_next``), vectorised over runs. ``automaton_step(q, letters)`` steps
    the tracked LDBA states (default: the LDBA's own ``step_batch``; the Monte Carlo verifier
    passes its lookup tables). ``eps_source[k] -> eps_target[k]`` is epsilon-action ``A + k``;
    ``limit`` is one more than the largest product action the policy may name (epsilon-actions
    only when it plays its own).
    """

    model: POMDP
    product: Product | None
    controller: Acting
    simulator: Simulator
    fsc: FiniteStateController | None = None
    automaton_step: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    eps_source: np.ndarray = dataclasses.field(init=False, repr=False)
    eps_target: np.ndarray = dataclasses.field(init=False, repr=False)
    fsc_actions: np.ndarray | None = dataclasses.field(init=False, repr=False)
    fsc_next: np.ndarray | None = dataclasses.field(init=False, repr=False)
    limit: int = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        eps = np.array(self.product.epsilon_actions if self.product is not None else (),
                       dtype=np.int64).reshape(-1, 2)
        fsc = self.fsc
        derived: dict[str, Any] = {
            "eps_source": eps[:, 0], "eps_target": eps[:, 1],
            "fsc_actions": None if fsc is None else np.asarray(fsc.actions, dtype=np.int64),
            "fsc_next": None if fsc is None else np.asarray(fsc.transitions, dtype=np.int64),
            "limit": self.model.n_actions + (0 if self.controller.epsilon_by_verifier
                                             else eps.shape[0]),
        }
        if self.automaton_step is None and self.product is not None:
            derived["automaton_step"] = self.product.ldba.step_batch
        for k, v in derived.items():
            object.__setattr__(self, k, v)

    def start(self, n: int, rng: np.random.Generator, *, track: bool = True) -> Runs:
        """``n`` fresh runs at ``(p0, q0)``, hidden states drawn from ``p0`` by ``rng``."""
        return Runs(self, n, rng, track=track)


def closed_loop(
    target: Product | POMDP, policy: Any, *, epsilon: EpsilonRule = "first",
    simulator: Simulator | None = None,
    automaton_step: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> ClosedLoop:
    """The :class:`ClosedLoop` of ``policy`` on ``target``: a product (``policy`` through
    :func:`toolkit.policy.as_controller` with the ``epsilon`` rule), or a bare model (a
    function of the belief, alpha vectors or a finite-state controller; no LDBA)."""
    if isinstance(target, Product):
        model, prod = target.model, target
        ctrl: Acting = as_controller(policy, target, epsilon=epsilon)
        plain = epsilon in ("optimal", "never")
    elif isinstance(target, POMDP):
        model, prod, plain = target, None, True
        if isinstance(policy, FiniteStateController):
            policy.check(model)
            ctrl = _BeliefActs(model, lambda b: 0)  # never asked: the tables below play
        else:
            ctrl = _belief_acts(model, policy)
    else:
        raise ModelError(f"expected a Product or a POMDP, got {type(target).__name__}")
    fsc = policy if isinstance(policy, FiniteStateController) and plain else None
    return ClosedLoop(model, prod, ctrl, simulator or Simulator(model), fsc, automaton_step)


def _check_actions(a: Any, n: int, limit: int) -> np.ndarray:
    """The policy's actions as an int array of ``n`` indices in ``0..limit-1``, or a clear error."""
    arr = np.asarray(a)
    if arr.shape != (n,):
        raise PolicyError(f"the policy's batch form returned shape {arr.shape} for {n} beliefs; "
                          f"one action index per belief is needed")
    if not np.issubdtype(arr.dtype, np.integer):
        if not np.issubdtype(arr.dtype, np.floating) or not np.all(np.mod(arr, 1) == 0):
            raise PolicyError(f"the policy returned {arr.dtype} values, not action indices")
    out = arr.astype(np.int64)
    bad = (out < 0) | (out >= limit)
    if bad.any():
        raise PolicyError(f"the policy chose action {int(out[bad][0])}, but only actions "
                          f"0..{limit - 1} exist here: a policy for another model?")
    return out


class Runs:
    """The batched closed-loop state of the active runs of a :class:`ClosedLoop`.

    ``idx`` are the runs' numbers (:meth:`keep` drops runs), ``s`` their hidden states, ``B``
    their beliefs ``(N, S)``, ``q`` their tracked LDBA states (None without a product or with
    ``track=False``), ``mem`` the policy's memory (an array of nodes for a tabled finite-state
    controller, a list for other controllers with memory, else None) and ``t`` the time step.
    """

    def __init__(self, loop: ClosedLoop, n: int, rng: np.random.Generator, *,
                 track: bool = True) -> None:
        self.loop = loop
        self.t = 0
        self.idx = np.arange(n)
        self.s = loop.simulator.initial_states(n, rng)
        self.B = np.tile(loop.model.p0, (n, 1))
        self.q: np.ndarray | None = None
        if track and loop.product is not None:
            self.q = np.full(n, loop.product.initial_state, dtype=np.int64)
        c = loop.controller
        if loop.fsc is not None:
            self.mem: Any = np.full(n, loop.fsc.initial, dtype=np.int64)
        elif c.has_memory:
            self.mem = [c.memory0] * n
        else:
            self.mem = None

    def keep(self, keep: np.ndarray) -> None:
        """Keep the runs where the boolean mask ``keep`` is true (drop the decided ones)."""
        self.idx = self.idx[keep]
        self.s = self.s[keep]
        self.B = self.B[keep]
        if self.q is not None:
            self.q = self.q[keep]
        if isinstance(self.mem, np.ndarray):
            self.mem = self.mem[keep]
        elif self.mem is not None:
            self.mem = [m for m, k in zip(self.mem, keep, strict=True) if k]

    def actions(self, q: np.ndarray | None = None, rows: np.ndarray | None = None) -> np.ndarray:
        """Product actions of the runs ``rows`` (all when None) at LDBA states ``q`` (default:
        the tracked ones), checked to be in range."""
        loop = self.loop
        c = loop.controller
        if q is None:
            q = self.q if self.q is not None else np.full(self.idx.size, -1, dtype=np.int64)
            q = q if rows is None else q[rows]
        if loop.fsc_actions is not None:
            mem = self.mem if rows is None else self.mem[rows]
            return loop.fsc_actions[mem]
        B = self.B if rows is None else self.B[rows]
        if c.vectorised:
            return _check_actions(c.act_batch(B, q), B.shape[0], loop.limit)
        sel = range(len(self.idx)) if rows is None else rows
        mem = self.mem
        if mem is not None:
            acts = c.act_batch_memory(B, q, [mem[i] for i in sel])
            return _check_actions(np.asarray(acts, dtype=np.int64), B.shape[0], loop.limit)
        out = [c.act(self.B[i], int(qi), None) for i, qi in zip(sel, q, strict=True)]
        return _check_actions(np.array(out, dtype=np.int64), B.shape[0], loop.limit)

    def epsilon_memory(self, rows: np.ndarray, acts: np.ndarray) -> None:
        """The policy's memory after the epsilon-actions ``acts`` of runs ``rows``."""
        if isinstance(self.mem, list):
            c = self.loop.controller
            for i, a in zip(rows, acts, strict=True):
                self.mem[i] = c.next_memory(self.mem[i], int(a), -1)

    def play(self, recorder: HistoryRecorder | None = None) -> np.ndarray:
        """The model actions of the runs, after the epsilon-moves the policy takes first (each
        moves the tracked LDBA state without a time step; at most one per LDBA state)."""
        a = self.actions()
        q = self.q
        if q is None:
            return a
        A = self.loop.model.n_actions
        src, tgt = self.loop.eps_source, self.loop.eps_target
        for _ in range(self.loop.product.ldba.n_states + 1):  # type: ignore[union-attr]
            e = np.flatnonzero(a >= A)
            if e.size == 0:
                return a
            k = a[e] - A
            wrong = src[k] != q[e]
            if wrong.any():
                i = int(np.flatnonzero(wrong)[0])
                raise PolicyError(f"the policy chose epsilon-action {int(a[e][i])} at LDBA state "
                                  f"{int(q[e][i])}, where it is not enabled")
            self.epsilon_memory(e, a[e])
            q[e] = tgt[k]
            if recorder is not None:
                recorder.jumped(self, e, a[e])
            a[e] = self.actions(q[e], e)
        raise PolicyError("the policy keeps choosing epsilon-moves without a model action")

    def advance(self, a: np.ndarray, rng: np.random.Generator) -> Step:
        """One step of the true model by model actions ``a`` and of the Bayes filter (eq.
        "belief update"), and the policy's memory; the tracked LDBA states are left alone."""
        loop = self.loop
        step = loop.simulator.step(self.s, a, rng)
        self.s = step.state
        obs = step.observation
        B = self.B
        for act in np.unique(a):
            sel = a == act
            B[sel] = _belief.update(loop.model, B[sel], int(act), obs[sel])
        if loop.fsc_next is not None:
            self.mem = loop.fsc_next[self.mem, obs]
        elif isinstance(self.mem, list):
            c = loop.controller
            self.mem = [c.next_memory(m, int(x), int(o))
                        for m, x, o in zip(self.mem, a, obs, strict=True)]
        self.t += 1
        return step

    def step(self, rng: np.random.Generator, recorder: HistoryRecorder | None = None) -> Step:
        """One closed-loop step: the policy's epsilon-moves and action, the LDBA step on the
        label of the belief being left, the true model and the Bayes filter."""
        a = self.play(recorder)
        if self.q is not None:
            assert self.loop.product is not None and self.loop.automaton_step is not None
            self.q = self.loop.automaton_step(self.q, self.loop.product.letters(self.B))
        out = self.advance(a, rng)
        if recorder is not None:
            recorder.stepped(self, a, out)
        return out


# -- histories -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class HistoryStep:
    """One row of a run's history: a model step, or an epsilon-move (``observation`` None, no
    reward, at the time ``t`` of the step it precedes). ``state``, ``q`` and ``belief`` are
    those after the row (``q`` None without a product, ``belief`` None unless recorded)."""

    t: int
    action: int
    action_name: str
    observation: int | None
    reward: float
    state: int
    q: int | None
    belief: np.ndarray | None = None

    @property
    def epsilon(self) -> bool:
        """Whether the row is an epsilon-move of the LDBA."""
        return self.observation is None


class HistoryRecorder:
    """Records what :func:`simulate` ran, run by run (as POMDPs.jl's ``HistoryRecorder``).

    ``runs`` limits the recording to those run numbers (default: all); ``beliefs=False`` keeps
    no beliefs. ``initial[i]`` is run ``i``'s start ``(state, q, belief)``; ``history(i)`` its
    rows (:class:`HistoryStep`), epsilon-moves included; ``trajectory(i)`` its model steps as a
    :class:`Trajectory`.
    """

    def __init__(self, runs: Sequence[int] | None = None, *, beliefs: bool = True) -> None:
        self.only = None if runs is None else {int(i) for i in runs}
        self.beliefs = beliefs
        self.initial: dict[int, tuple[int, int | None, np.ndarray | None]] = {}
        self.rows: dict[int, list[HistoryStep]] = {}

    def _rows(self, runs: Runs, rows: Iterable[int]) -> Iterator[tuple[int, int]]:
        for r in rows:
            i = int(runs.idx[r])
            if self.only is None or i in self.only:
                yield int(r), i

    def _at(self, runs: Runs, r: int) -> tuple[int, int | None, np.ndarray | None]:
        q = None if runs.q is None else int(runs.q[r])
        return int(runs.s[r]), q, runs.B[r].copy() if self.beliefs else None

    def start(self, runs: Runs) -> None:
        """Record the runs' initial states (called once, before the first step)."""
        for r, i in self._rows(runs, range(runs.idx.size)):
            self.initial[i] = self._at(runs, r)
            self.rows[i] = []

    def _name(self, runs: Runs, a: int) -> str:
        prod = runs.loop.product
        return prod.action_name(a) if prod is not None else runs.loop.model.actions[a]

    def jumped(self, runs: Runs, rows: np.ndarray, acts: np.ndarray) -> None:
        """Record the epsilon-actions ``acts`` that runs ``rows`` just took."""
        act = dict(zip((int(r) for r in rows), (int(a) for a in acts), strict=True))
        for r, i in self._rows(runs, rows):
            s, q, b = self._at(runs, r)
            self.rows[i].append(HistoryStep(runs.t, act[r], self._name(runs, act[r]), None, 0.0,
                                            s, q, b))

    def stepped(self, runs: Runs, acts: np.ndarray, step: Step) -> None:
        """Record the model step ``acts`` -> ``step`` the runs just took."""
        for r, i in self._rows(runs, range(runs.idx.size)):
            s, q, b = self._at(runs, r)
            a = int(acts[r])
            self.rows[i].append(HistoryStep(runs.t - 1, a, self._name(runs, a),
                                            int(step.observation[r]), float(step.reward[r]),
                                            s, q, b))

    def history(self, run: int = 0) -> list[HistoryStep]:
        """The rows of run ``run``, in order."""
        return self.rows[run]

    def trajectory(self, run: int = 0) -> Trajectory:
        """Run ``run``'s model steps (epsilon-moves left out) as a :class:`Trajectory`."""
        s0, _, b0 = self.initial[run]
        if b0 is None:
            raise ModelError("a trajectory needs the beliefs: HistoryRecorder(beliefs=True)")
        steps = [h for h in self.rows[run] if not h.epsilon]
        return Trajectory(
            np.array([s0] + [h.state for h in steps]),
            np.array([h.action for h in steps], dtype=np.intp),
            np.array([h.observation for h in steps], dtype=np.intp),
            np.array([h.reward for h in steps], dtype=float),
            np.array([b0] + [h.belief for h in steps]),
        )


# -- simulate ------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Simulation:
    """What :func:`simulate` ran: the closed loop, the runs' state after the last step and each
    run's discounted return ``sum_t gamma^t r_t`` (epsilon-moves earn nothing)."""

    loop: ClosedLoop
    runs: Runs
    returns: np.ndarray
    horizon: int


def simulate(
    target: Product | POMDP, policy: Any, rng: np.random.Generator, *, runs: int = 1,
    horizon: int = 100, recorder: HistoryRecorder | None = None,
    epsilon: EpsilonRule = "first", simulator: Simulator | None = None,
) -> Simulation:
    """Run ``policy`` in closed loop for ``horizon`` steps, ``runs`` runs at once (batched).

    Each run draws its hidden state from ``p0`` and steps the true model; the policy sees the
    belief (the Bayes filter) and the tracked LDBA state, which reads the label of the belief
    being left and takes the policy's epsilon-moves (``epsilon`` rule of
    :func:`toolkit.policy.as_controller` for policies that do not choose them). ``target`` is a
    product or a bare model (then no LDBA, and ``policy`` is a function of the belief);
    ``policy`` may also be a :class:`ClosedLoop` already built. ``recorder`` (a
    :class:`HistoryRecorder`) sees every row. ``rng`` is the only source of randomness.

    Examples
    --------
    A thousand runs of ten steps of Tiger, always listening (a function of the belief):

    >>> from toolkit.domains import tiger
    >>> m = tiger()
    >>> sim = simulate(m, lambda b: "listen", np.random.default_rng(0), runs=1000, horizon=10)
    >>> sim.returns.shape, sim.horizon
    ((1000,), 10)
    >>> bool(np.allclose(sim.returns, -(1 - 0.95**10) / (1 - 0.95)))  # -1 a step, discounted
    True

    With a recorder, the rows of each run (see :func:`rollout` for one run):

    >>> rec = HistoryRecorder()
    >>> _ = simulate(m, lambda b: "listen", np.random.default_rng(0), horizon=3, recorder=rec)
    >>> [m.actions[a] for a in rec.trajectory(0).actions]
    ['listen', 'listen', 'listen']
    """
    check_rng(rng)
    n = check_int("runs", runs, 1)
    h = check_int("horizon", horizon, 0)
    loop = policy if isinstance(policy, ClosedLoop) else closed_loop(
        target, policy, epsilon=epsilon, simulator=simulator)
    state = loop.start(n, rng)
    if recorder is not None:
        recorder.start(state)
    gamma = loop.model.discount
    total = np.zeros(n)
    for t in range(h):
        total += gamma**t * state.step(rng, recorder).reward
    return Simulation(loop, state, total, h)


def rollout(
    model: POMDP,
    policy: Callable[[np.ndarray], int | str],
    steps: int,
    rng: np.random.Generator,
    simulator: Simulator | None = None,
) -> Trajectory:
    """Simulate ``steps`` steps of ``policy`` (a function of the belief) from ``p0``: one run of
    :func:`simulate` on the bare model, recorded."""
    if steps < 0:
        raise ModelError(f"steps must be non-negative, got {steps}")
    rec = HistoryRecorder()
    simulate(model, policy, rng, horizon=steps, recorder=rec, simulator=simulator)
    return rec.trajectory(0)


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
