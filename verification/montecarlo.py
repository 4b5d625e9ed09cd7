"""Monte Carlo verification: simulate the true POMDP under a policy and estimate P(Büchi).

Each run draws a hidden state from ``p0`` and steps the TRUE model
(:class:`toolkit.simulate.Simulator`); the policy only sees the belief, which the Bayes filter
(:func:`toolkit.belief.update`, the paper's eq. "belief update") tracks from the observations;
the LDBA reads the label of the belief being left (``docs/corrections.md``, section 2). All of
this is vectorised over a batch of runs: hidden states ``(N,)``, beliefs ``(N, S)`` and
automaton states. The policy, the filter and the model step are the closed loop of
:mod:`toolkit.simulate` (:class:`~toolkit.simulate.Runs`); this module adds the verdicts.

Epsilon-moves. When the controller leaves them to the verifier (the ``"optimal"`` rule of
:func:`toolkit.policy.as_controller`), every run of the LDBA on the belief word is followed at
once: a boolean matrix ``(N, n_states)`` holds the set of automaton states the LDBA can be in
(the initial-component run plus the accepting-component runs that jumped at some earlier
step). Otherwise one automaton state per run is tracked and the policy's epsilon-actions
(product action ``>= A``) move it without a time step.

Deciding a run. A run is decided *exactly* as soon as

* some tracked automaton state is an *accepting sink* -- every state reachable from it is
  accepting and has guards covering all letters, so every continuation is accepted; or
* every tracked state is *rejecting* -- the sink ``-1`` or a state from which no accepting
  cycle of the automaton graph is reachable; or
* the belief is *absorbing*: the hidden state is one that every action keeps with probability
  1 and the belief is exactly the point mass on it (:func:`absorbing_states`). The belief word
  is then constant, ``x x x ...``, and the automaton decides it on its graph restricted to the
  letter ``x`` (:meth:`AutomatonTables.constant_word`). With one tracked automaton state and
  the policy's own jumps, a run is decided there once no jump is left open.

Runs still undecided after ``horizon`` steps are judged by the *horizon rule*: accepted when
an automaton run that was already alive ``window`` steps before the end visited an accepting
state in those last ``window`` steps and is still alive at the end (jumps made inside the
window do not count: a fresh jump would make ``F G p`` look satisfied after any single step
with ``p``). The result reports how many runs each way decided them.

What the result calls what. ``lower`` and ``upper`` are a *sound* confidence interval for
``P(satisfy)``: the undecided runs count as failing for the lower end and as satisfying for
the upper end (Clopper--Pearson on each side), so no horizon assumption enters. The horizon
rule's share of accepted runs is ``estimate`` (``value`` too, for compatibility), named by
``estimate_kind``, with ``estimate_interval`` an interval for that judgement only.

Statistics come from :mod:`verification.stats`: Clopper--Pearson and Wilson intervals, the
Okamoto (Chernoff--Hoeffding) sample size for a requested precision, and Wald's SPRT for
``P >= p`` (the SPRT tests the horizon rule's judgement of the runs it cannot decide).

Parallelism. Runs are split into chunks of ``batch`` runs, each with its own child generator
spawned from the ``rng`` passed in, so the result depends on the seed, ``runs`` and ``batch``
but not on the number of workers. Chunks go to any object with ``submit(fn, *args)`` whose
futures have ``result()``: a :class:`concurrent.futures.Executor` (a local
:class:`~concurrent.futures.ProcessPoolExecutor` is made when ``workers > 1``) or a Dask
``distributed.Client``. What is sent pickles: the model's fields, the LDBA as a table of guard
cubes (its BDD manager does not pickle), the policy (with ``cloudpickle`` when plain pickle
fails, e.g. for lambdas); each worker rebuilds the product once and caches it.
"""

from __future__ import annotations

import atexit
import dataclasses
import functools
import math
import pickle
import sys
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from automata.ldba import reachable
from toolkit.checks import check_int, check_rng
from toolkit.model import POMDP
from toolkit.policy import Controller, FiniteStateController, PolicyError
from toolkit.product import Product
from toolkit.simulate import ClosedLoop, Runs, closed_loop
from verification.result import VerificationResult
from verification.stats import (
    MonteCarloError,
    check_confidence,
    check_sprt,
    clopper_pearson,
    okamoto_sample_size,
    sprt_boundaries,
    sprt_first_decision,
)
from verification.stats import interval as _interval

__all__ = [
    "AutomatonTables",
    "ChunkResult",
    "MonteCarloError",
    "SPRTResult",
    "automaton_tables",
    "sprt",
    "verify_montecarlo",
]

#: Outcome codes of one run (bit 0: accepted). Codes 0, 1, 4 and 5 are exact decisions (4 and
#: 5: at an absorbing belief), 2 and 3 the horizon rule's judgement.
REJECTED_EXACTLY, ACCEPTED_EXACTLY, REJECTED_BY_HORIZON, ACCEPTED_BY_HORIZON = 0, 1, 2, 3
REJECTED_ABSORBED, ACCEPTED_ABSORBED = 4, 5

#: Default cap on batch * n_states (beliefs held per chunk): 2^22 floats = 32 MiB.
_BATCH_CELLS = 1 << 22


# -- the automaton as plain tables ---------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class AutomatonTables:
    """The LDBA as plain arrays: what the simulation needs, picklable.

    ``cubes[q]`` lists ``(mask, value, target)``: letter ``x`` goes to ``target`` when
    ``x & mask == value``. ``table[q, x]`` (when the alphabet is small) is the same as a lookup
    table, ``-1`` for the rejecting sink. ``epsilon`` is the ``(n, n)`` epsilon adjacency;
    ``eps_source[k], eps_target[k]`` is product action ``A + k``. ``accepting_sink`` and
    ``rejecting`` (with epsilon-edges) / ``rejecting_no_eps`` (without) are the exactly
    decided states described in the module docstring.
    """

    n_states: int
    initial: int
    cubes: tuple[tuple[tuple[int, int, int], ...], ...]
    table: np.ndarray | None
    accepting: np.ndarray
    epsilon: np.ndarray
    eps_source: np.ndarray
    eps_target: np.ndarray
    accepting_sink: np.ndarray
    rejecting: np.ndarray
    rejecting_no_eps: np.ndarray
    ldba: Any = dataclasses.field(repr=False)
    _constant: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = dataclasses.field(
        default_factory=dict, repr=False)

    def constant_word(self, letter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the automaton does on the constant word ``letter letter letter ...``.

        Returns ``(good, good_no_eps, jumps)``, boolean arrays over the states: ``good[q]``
        when some run from ``q`` (epsilon-edges allowed, as in :meth:`LDBA.accepts`) accepts
        the word, ``good_no_eps[q]`` the same without epsilon-edges, and ``jumps[q]`` when an
        epsilon-edge can still be taken on a run from ``q``. From the LDBA's own analyses
        (:meth:`~automata.ldba.LDBA.dead_states`), cached per letter.
        """
        hit = self._constant.get(int(letter))
        if hit is None:
            x = int(letter)
            n, ldba = self.n_states, self.ldba
            word = ldba.successor_lists(letter=x)
            jumpers = {q for q in range(n) if self.epsilon[q].any()}
            jumps = np.array([not jumpers.isdisjoint(reachable(word, [q])) for q in range(n)],
                             dtype=bool)
            hit = (~_mask(n, ldba.dead_states(letter=x)),
                   ~_mask(n, ldba.dead_states(epsilon=False, letter=x)), jumps)
            self._constant[x] = hit
        return hit

    def step_state(self, q: int, letters: np.ndarray) -> np.ndarray:
        """``delta(q, x)`` for one state ``q >= 0`` and many letters; -1 is the sink."""
        if self.table is not None:
            return self.table[q, letters]
        out = np.full(letters.shape, -1, dtype=np.int64)
        for mask, value, target in self.cubes[q]:
            out[(letters & mask) == value] = target
        return out

    def step(self, states: np.ndarray, letters: np.ndarray) -> np.ndarray:
        """``delta(q_i, x_i)`` for many pairs; ``q_i = -1`` stays -1."""
        out = np.full(states.shape, -1, dtype=np.int64)
        for q in np.unique(states[states >= 0]):
            sel = states == q
            out[sel] = self.step_state(int(q), letters[sel])
        return out


def _mask(n: int, states: Iterable[int]) -> np.ndarray:
    out = np.zeros(n, dtype=bool)
    out[sorted(states)] = True
    return out


def automaton_tables(ldba: Any) -> AutomatonTables:
    """The :class:`AutomatonTables` of an :class:`~automata.ldba.LDBA`: its step table, epsilon
    arrays and dead and universal states, all from the LDBA's cached analyses."""
    n = ldba.n_states
    src, tgt = ldba.epsilon_arrays
    # Accepting sinks: every state reachable (letters and epsilon-edges) is accepting and
    # complete, so every continuation accepts.
    acc_sink = ldba.sccs.closed(ldba.accepting & ldba.complete_states)
    return AutomatonTables(
        n, int(ldba.initial), ldba.cubes, ldba.step_table(), _mask(n, ldba.accepting),
        ldba.epsilon_matrix, src, tgt, _mask(n, acc_sink), _mask(n, ldba.dead_states()),
        _mask(n, ldba.dead_states(epsilon=False)), ldba,
    )


# -- one chunk of runs ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class ChunkResult:
    """The outcome of one chunk: ``outcome[i]`` is one of the four codes of run ``i``."""

    outcome: np.ndarray
    belief_steps: int
    seconds: float


@dataclasses.dataclass(frozen=True, eq=False)
class _Context:
    """Everything a chunk needs, built once per verification (and once per worker)."""

    model: POMDP
    product: Product
    loop: ClosedLoop  # the policy, the simulator and the Bayes filter (toolkit.simulate)
    tables: AutomatonTables
    never: bool  # epsilon rule "never" for a policy that does not choose epsilon-moves
    own_epsilon: bool  # the policy chooses its epsilon-moves itself (the rule is ignored)
    absorbing: np.ndarray  # (S,) bool: states that every action keeps with probability 1

    @property
    def controller(self) -> Any:
        """The policy as the closed loop runs it (a :class:`toolkit.policy.Controller`)."""
        return self.loop.controller


def absorbing_states(model: POMDP) -> np.ndarray:
    """The indices of the states that every action keeps with probability exactly 1.

    A belief that is the point mass on such a state never changes again: ``e_s T[a] = e_s``
    and ``e_s * Z[a][:, o]`` normalises back to ``e_s`` exactly, in floating point too,
    whatever the action and the observation. The belief word is then constant.
    """
    import scipy.sparse as sp

    ok = np.ones(model.n_states, dtype=bool)
    for M in model.T:
        if sp.issparse(M):
            m = sp.csr_array(M)
            diag = np.asarray(m.diagonal())
            nnz = np.asarray((m != 0).sum(axis=1)).ravel()
        else:
            arr = np.asarray(M)
            diag = np.diagonal(arr)
            nnz = np.count_nonzero(arr, axis=1)
        ok &= (diag == 1.0) & (nnz == 1)
    return np.flatnonzero(ok)


def _make_context(product: Product, policy: Any, epsilon: Any,
                  tables: AutomatonTables | None = None) -> _Context:
    own_eps = isinstance(policy, Controller) or (
        hasattr(policy, "act") and not isinstance(policy, FiniteStateController)
    )
    tab = tables or automaton_tables(product.ldba)
    # A finite-state controller that plays model actions only runs from its tables, vectorised.
    loop = closed_loop(product, policy, epsilon=epsilon, automaton_step=tab.step)
    return _Context(
        product.model, product, loop, tab, epsilon == "never" and not own_eps, own_eps,
        np.isin(np.arange(product.model.n_states), absorbing_states(product.model)),
    )


def _epsilon_name(ctx: _Context, epsilon: Any) -> str:
    """Who resolved the epsilon-moves, for ``parameters["epsilon"]``: ``"optimal"`` (the
    verifier), ``"policy"`` (a policy that chooses its own jumps; the rule was ignored), or
    the rule used for a policy that does not choose them."""
    if ctx.controller.epsilon_by_verifier:
        return "optimal"
    if ctx.own_epsilon:
        return "policy"
    return epsilon if isinstance(epsilon, str) else "user rule"


def _absorbed(ctx: _Context, runs: Runs) -> np.ndarray:
    """Which active runs sit at an absorbing belief: the hidden state is absorbing (see
    :func:`absorbing_states`) and the belief is exactly the point mass on it."""
    out = np.zeros(runs.idx.size, dtype=bool)
    if runs.idx.size == 0 or not ctx.absorbing.any():
        return out
    rows = np.flatnonzero(ctx.absorbing[runs.s])
    if rows.size == 0:
        return out
    Bc = runs.B[rows]
    point = (Bc[np.arange(rows.size), runs.s[rows]] == 1.0) & (np.count_nonzero(Bc, axis=1) == 1)
    out[rows[point]] = True
    return out


def _set_step(tab: AutomatonTables, M: np.ndarray, letters: np.ndarray,
              carry: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Letter successors of state sets ``M`` (N, n); ``carry`` flags travel along the edges."""
    out = np.zeros_like(M)
    cout = None if carry is None else np.zeros_like(carry)
    for q in range(M.shape[1]):
        rows = np.flatnonzero(M[:, q])
        if rows.size == 0:
            continue
        tgt = tab.step_state(q, letters[rows])
        ok = tgt >= 0
        r, t = rows[ok], tgt[ok]
        out[r, t] = True
        if cout is not None and carry is not None:
            cout[r, t] |= carry[r, q]
    return out, cout


def simulate_chunk(ctx: _Context, n: int, rng: np.random.Generator, horizon: int,
                   window: int) -> ChunkResult:
    """Simulate ``n`` runs for at most ``horizon`` steps; the outcome code of each run."""
    t0 = time.perf_counter()
    if ctx.controller.epsilon_by_verifier:
        out, steps = _chunk_all_runs(ctx, n, rng, horizon, window)
    else:
        out, steps = _chunk_one_run(ctx, n, rng, horizon, window)
    return ChunkResult(out, steps, time.perf_counter() - t0)


_EXACTLY = (ACCEPTED_EXACTLY, REJECTED_EXACTLY)
_ABSORBED = (ACCEPTED_ABSORBED, REJECTED_ABSORBED)


def _decide(outcome: np.ndarray, runs: Runs, yes: np.ndarray, no: np.ndarray,
            codes: tuple[int, int]) -> np.ndarray | None:
    """Record the active runs decided ``yes`` (accepted, ``codes[0]``) or ``no`` (rejected,
    ``codes[1]``; ``yes`` wins) and drop them: the mask of the runs kept, None if none left."""
    dec = yes | no
    if not dec.any():
        return None
    outcome[runs.idx[yes]] = codes[0]
    outcome[runs.idx[no & ~yes]] = codes[1]
    keep = ~dec
    runs.keep(keep)
    return keep


def _absorbed_sets(ctx: _Context, runs: Runs, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The runs at an absorbing belief whose state set ``S`` accepts the constant belief word
    (some run of the LDBA does), and those whose set does not."""
    ab = _absorbed(ctx, runs)
    if not ab.any():
        return ab, ab
    rows = np.flatnonzero(ab)
    lt = ctx.product.letters(runs.B[rows])
    ok = np.zeros(rows.size, dtype=bool)
    for x in np.unique(lt):
        sel = lt == x
        ok[sel] = (S[rows[sel]] & ctx.tables.constant_word(int(x))[0]).any(axis=1)
    yes = np.zeros_like(ab)
    yes[rows[ok]] = True
    return yes, ab & ~yes


def _absorbed_one(ctx: _Context, runs: Runs) -> tuple[np.ndarray, np.ndarray]:
    """The runs at an absorbing belief that the constant belief word decides from their one
    tracked LDBA state (``q >= 0``: the sink was decided before), accepted and rejected."""
    ab = _absorbed(ctx, runs)
    if not ab.any():
        return ab, ab
    assert runs.q is not None
    yes = np.zeros_like(ab)
    no = np.zeros_like(ab)
    rows = np.flatnonzero(ab)
    lt = ctx.product.letters(runs.B[rows])
    for x in np.unique(lt):
        sel = rows[lt == x]
        good, good_no_eps, jumps = ctx.tables.constant_word(int(x))
        qq = runs.q[sel]
        if ctx.never:  # no jumps: one deterministic run of the automaton
            yes[sel], no[sel] = good_no_eps[qq], ~good_no_eps[qq]
        else:  # the policy's jumps are still open where jumps[q]: undecided there
            yes[sel], no[sel] = good[qq] & ~jumps[qq], ~good[qq]
    return yes, no


def _chunk_all_runs(ctx: _Context, n: int, rng: np.random.Generator, horizon: int,
                    window: int) -> tuple[np.ndarray, int]:
    """Follow every run of the LDBA at once (epsilon-moves resolved by the verifier)."""
    tab = ctx.tables
    runs = ctx.loop.start(n, rng, track=False)
    outcome = np.full(n, -1, dtype=np.int8)
    S = np.zeros((n, tab.n_states), dtype=bool)
    S[:, tab.initial] = True
    has_eps = bool(tab.epsilon.any())
    eps = tab.epsilon.astype(np.uint8)
    W: np.ndarray | None = None  # runs alive at the window's start, followed without new jumps
    V: np.ndarray | None = None  # ... and whether they visited an accepting state since
    w0 = horizon - window + 1
    steps = 0
    for t in range(horizon + 1):
        C = (S | ((S.astype(np.uint8) @ eps) > 0)) if has_eps else S
        acc = (C & tab.accepting_sink).any(axis=1)
        rej = ~(S & ~tab.rejecting).any(axis=1)
        if t == w0:
            W = S.copy()
            V = W & tab.accepting
        for verdict in range(2):
            # exact decisions first; then the absorbing beliefs, whose word is constant
            yes, no = (acc, rej) if verdict == 0 else _absorbed_sets(ctx, runs, S)
            keep = _decide(outcome, runs, yes, no, _ABSORBED if verdict else _EXACTLY)
            if keep is not None:
                S, C = S[keep], C[keep]
                if W is not None and V is not None:
                    W, V = W[keep], V[keep]
        if t == horizon or runs.idx.size == 0:
            break
        letters = ctx.product.letters(runs.B)
        # Policies under the "optimal" rule do not read q; give them a tracked state.
        a = runs.actions(np.argmax(S, axis=1))
        S, _ = _set_step(tab, C, letters)
        if W is not None and V is not None:
            W, V = _set_step(tab, W, letters, V)
            assert V is not None
            V |= W & tab.accepting
        runs.advance(a, rng)
        steps += runs.idx.size
    if runs.idx.size:
        assert W is not None and V is not None
        ok = (W & V & ~tab.rejecting).any(axis=1)
        outcome[runs.idx] = np.where(ok, ACCEPTED_BY_HORIZON, REJECTED_BY_HORIZON)
    return outcome, steps


def _chunk_one_run(ctx: _Context, n: int, rng: np.random.Generator, horizon: int,
                   window: int) -> tuple[np.ndarray, int]:
    """Track one automaton state per run; the policy takes its own epsilon-actions (the
    closed loop's :meth:`~toolkit.simulate.Runs.step`)."""
    tab = ctx.tables
    rejecting = tab.rejecting_no_eps if ctx.never else tab.rejecting
    # Index -1 (the sink) is the last entry of each mask.
    acc_sink = np.append(tab.accepting_sink, False)
    rej = np.append(rejecting, True)
    accepting = np.append(tab.accepting, False)
    runs = ctx.loop.start(n, rng)
    assert runs.q is not None
    outcome = np.full(n, -1, dtype=np.int8)
    visited = np.zeros(n, dtype=bool)
    w0 = horizon - window + 1
    steps = 0
    for t in range(horizon + 1):
        q = runs.q
        if t >= w0:
            visited |= accepting[q]
        keep = _decide(outcome, runs, acc_sink[q], rej[q], _EXACTLY)
        if keep is not None:
            visited = visited[keep]
        keep = _decide(outcome, runs, *_absorbed_one(ctx, runs), _ABSORBED)
        if keep is not None:
            visited = visited[keep]
        if t == horizon or runs.idx.size == 0:
            break
        runs.step(rng)
        steps += runs.idx.size
    if runs.idx.size:
        ok = visited & ~rej[runs.q]
        outcome[runs.idx] = np.where(ok, ACCEPTED_BY_HORIZON, REJECTED_BY_HORIZON)
    return outcome, steps


# -- shipping the work to other processes --------------------------------------------------------


def _payload(product: Product, policy: Any, epsilon: Any, tables: AutomatonTables) -> bytes:
    if isinstance(policy, Controller):
        raise PolicyError("a Controller is bound to one product and cannot be sent to worker "
                          "processes: pass the policy itself (workers > 1 or an executor)")
    model = product.model
    fields = {f.name: getattr(model, f.name) for f in dataclasses.fields(model)}
    fields["regions"] = dict(model.regions)
    data = {
        "model": fields, "ldba": product.ldba, "margin": product.labeler.margin,
        "policy": policy, "epsilon": epsilon, "tables": tables,
    }
    try:
        return pickle.dumps(data, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as first:  # lambdas, local classes: cloudpickle can send them by value
        try:
            import cloudpickle

            return bytes(cloudpickle.dumps(data, protocol=pickle.HIGHEST_PROTOCOL))
        except Exception:
            raise PolicyError(
                f"the policy cannot be sent to worker processes ({type(first).__name__}: "
                f"{first}); use workers=1, or a picklable policy"
            ) from None


_WORKER_CACHE: dict[str, _Context] = {}
# Free the cached products (and their BDD managers) before the interpreter tears modules down.
atexit.register(_WORKER_CACHE.clear)


def _worker_context(payload: bytes, token: str) -> _Context:
    ctx = _WORKER_CACHE.get(token)
    if ctx is None:
        from toolkit.product import product as make_product

        data = pickle.loads(payload)
        model = POMDP(**data["model"])
        prod = make_product(model, data["ldba"], margin=data["margin"])
        ctx = _make_context(prod, data["policy"], data["epsilon"], data["tables"])
        while len(_WORKER_CACHE) >= 2:  # one verification at a time, keep it small
            _WORKER_CACHE.pop(next(iter(_WORKER_CACHE)))
        _WORKER_CACHE[token] = ctx
    return ctx


def run_chunk(payload: bytes, token: str, index: int, n: int, rng: np.random.Generator,
              horizon: int, window: int) -> ChunkResult:
    """Worker entry point: simulate chunk ``index`` (``index`` only keeps task keys distinct)."""
    return simulate_chunk(_worker_context(payload, token), n, rng, horizon, window)


class _Runner:
    """Runs chunks inline, on a given executor, or on a local process pool it owns."""

    def __init__(self, product: Product, policy: Any, epsilon: Any, ctx: _Context,
                 executor: Any, workers: int, horizon: int, window: int) -> None:
        self.ctx = ctx
        self.horizon = horizon
        self.window = window
        self.own: ProcessPoolExecutor | None = None
        self.executor = executor
        if executor is None and workers > 1:
            self.own = ProcessPoolExecutor(max_workers=workers)
            self.executor = self.own
        if self.executor is not None:
            if not callable(getattr(self.executor, "submit", None)):
                raise MonteCarloError(
                    f"executor must have submit() (a concurrent.futures.Executor or a Dask "
                    f"Client), got {type(executor).__name__}")
            self.payload = _payload(product, policy, epsilon, ctx.tables)
            self.token = uuid.uuid4().hex
        self.index = 0

    def run(self, sizes: Sequence[int], rngs: Sequence[np.random.Generator]
            ) -> Iterator[ChunkResult]:
        """Chunk results in submission order (all chunks are submitted first)."""
        if self.executor is None:
            for n, g in zip(sizes, rngs, strict=True):
                yield simulate_chunk(self.ctx, n, g, self.horizon, self.window)
            return
        futures = []
        for n, g in zip(sizes, rngs, strict=True):
            futures.append(self.executor.submit(run_chunk, self.payload, self.token,
                                                self.index, n, g, self.horizon, self.window))
            self.index += 1
        for f in futures:
            yield f.result()

    def close(self) -> None:
        if self.own is not None:
            self.own.shutdown(wait=True, cancel_futures=True)


# -- progress ------------------------------------------------------------------------------------


def _progress_reporter(progress: Any, total: int, what: str) -> Callable[[int], None]:
    """``update(done)``: a callable ``progress(done, total)``, or a stderr bar when ``progress``
    is True, or None and stderr is a terminal (shown only once a run takes over a second)."""
    if callable(progress):
        return lambda done: progress(done, total)
    if progress is False or (progress is None and not sys.stderr.isatty()):
        return lambda done: None
    start = time.perf_counter()
    shown = [False]

    def update(done: int) -> None:
        el = time.perf_counter() - start
        if not shown[0] and el < 1.0 and done < total and progress is None:
            return
        shown[0] = True
        frac = done / total if total else 1.0
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r{what}: [{bar:<30}] {done}/{total} runs  {el:6.1f} s")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return update


# -- validation ----------------------------------------------------------------------------------


def _int(name: str, value: Any, minimum: int) -> int:
    """:func:`toolkit.checks.check_int`, raising :class:`MonteCarloError`."""
    return check_int(name, value, minimum, MonteCarloError)


def _common(product: Any, rng: Any, horizon: Any, window: Any, workers: Any, batch: Any,
            default_batch: int) -> tuple[int, int, int, int]:
    """The checked product and rng, and ``(horizon, window, workers, batch)``."""
    if not isinstance(product, Product):
        raise MonteCarloError(
            f"expected a Product (toolkit.product.product(model, ldba)), got "
            f"{type(product).__name__}")
    check_rng(rng, MonteCarloError)
    h = _int("horizon", horizon, 1)
    w = max(1, h // 2) if window is None else _int("window", window, 1)
    if w > h:
        raise MonteCarloError(f"window = {w} is longer than the horizon {h}")
    nw = _int("workers", workers, 1)
    cap = max(64, _BATCH_CELLS // max(1, product.model.n_states))
    b = min(default_batch, cap) if batch is None else _int("batch", batch, 1)
    return h, w, nw, b


def _spawn(rng: np.random.Generator, n: int) -> list[np.random.Generator]:
    """``n`` independent child generators of ``rng`` (SeedSequence spawning when available)."""
    try:
        return rng.spawn(n)
    except (TypeError, ValueError, AttributeError):  # a bit generator without a SeedSequence
        return [np.random.default_rng(int(s)) for s in rng.integers(0, 2**63, size=n)]


def _seed_info(rng: np.random.Generator) -> dict[str, Any]:
    ss = getattr(rng.bit_generator, "seed_seq", None)
    if ss is None or not hasattr(ss, "entropy"):
        return {"seed": None}
    return {"seed": ss.entropy, "spawn_key": tuple(ss.spawn_key)}


def _counts(outcome: np.ndarray) -> dict[str, int]:
    c = np.bincount(outcome.astype(np.int64), minlength=6)
    return {
        "accepted_exactly": int(c[ACCEPTED_EXACTLY] + c[ACCEPTED_ABSORBED]),
        "rejected_exactly": int(c[REJECTED_EXACTLY] + c[REJECTED_ABSORBED]),
        "accepted_by_horizon": int(c[ACCEPTED_BY_HORIZON]),
        "rejected_by_horizon": int(c[REJECTED_BY_HORIZON]),
        "decided_at_absorbing_belief": int(c[ACCEPTED_ABSORBED] + c[REJECTED_ABSORBED]),
    }


def _sound_interval(d: dict[str, int], n: int, confidence: float) -> tuple[float, float]:
    """The horizon-free interval: Clopper--Pearson lower end of the runs accepted exactly, upper
    end of the runs not rejected exactly. Each end fails with probability at most
    ``(1 - confidence) / 2`` (the exactly accepted share is at most ``P``, the not exactly
    rejected share at least ``P``), so both hold together with probability ``confidence``."""
    lo, _ = clopper_pearson(d["accepted_exactly"], n, confidence)
    _, hi = clopper_pearson(n - d["rejected_exactly"], n, confidence)
    return float(lo), float(hi)


def _estimate_kind(horizon: int, window: int, judged: int) -> str:
    kind = f"horizon rule (accepting in the last {window} of {horizon} steps)"
    if judged == 0:
        kind += "; every run was decided exactly, so it is the plain share of accepted runs"
    return kind


def _horizon_notes(d: dict[str, int], n: int, horizon: int, window: int,
                   lo: float, hi: float) -> list[str]:
    judged = d["accepted_by_horizon"] + d["rejected_by_horizon"]
    notes = []
    if judged == 0:
        notes.append("every run was decided exactly (an accepting or rejecting sink of the "
                     "automaton, or an absorbing belief)")
    else:
        notes.append(
            f"{judged} of {n} runs ({100 * judged / n:.3g}%) were not decided exactly within "
            f"{horizon} steps: the sound interval [{lo:.6g}, {hi:.6g}] counts them as failing, "
            f"then as satisfying; only the estimate judges them by the horizon rule (an "
            f"accepting state seen in the last {window} steps), a heuristic")
    k = d.get("decided_at_absorbing_belief", 0)
    if k:
        notes.append(f"{k} runs were decided at an absorbing belief (the point mass on a state "
                     "no action leaves: the belief word is constant from there on)")
    return notes


# -- the verifiers -------------------------------------------------------------------------------


def verify_montecarlo(
    product: Product,
    policy: Any,
    *,
    rng: np.random.Generator,
    epsilon: Any = "optimal",
    runs: int | None = None,
    precision: float = 0.01,
    confidence: float = 0.99,
    interval: str = "clopper-pearson",
    horizon: int = 100,
    window: int | None = None,
    executor: Any = None,
    workers: int = 1,
    batch: int | None = None,
    progress: Any = None,
) -> VerificationResult:
    """Bound ``P(satisfy)`` (the Büchi condition holds) of ``policy`` on ``product`` by simulation.

    ``runs`` independent runs of the true POMDP (default: the Okamoto / Chernoff--Hoeffding
    number for ``precision`` and ``confidence``, :func:`~verification.stats.okamoto_sample_size`)
    are each decided exactly (an accepting or rejecting sink, an absorbing belief) or not within
    ``horizon`` steps. ``lower`` / ``upper`` are the sound ``confidence`` interval for
    ``P(satisfy)``: Clopper--Pearson, the undecided runs counted as failing for ``lower`` and as
    satisfying for ``upper``. ``estimate`` (and ``value``) is the share of accepted runs with
    the undecided ones judged by the horizon rule over the last ``window`` steps (default
    ``horizon // 2``), a heuristic named by ``estimate_kind``; ``estimate_interval`` is a
    ``confidence`` interval (``interval="clopper-pearson"`` or ``"wilson"``) for the
    probability of that judgement, not for ``P(satisfy)``. ``epsilon`` is the epsilon rule of
    :func:`toolkit.policy.as_controller` (``parameters["epsilon"]`` says ``"policy"`` when the
    policy chooses its own jumps); ``details`` counts each kind of decision, ``notes`` says so.

    ``rng`` is the only source of randomness: chunk ``i`` of ``batch`` runs uses the ``i``-th
    generator spawned from it, so the result depends on the seed, ``runs`` and ``batch`` only.
    ``workers > 1`` runs chunks on a local process pool; ``executor`` (anything with
    ``submit``: a :class:`concurrent.futures.Executor` or a Dask ``distributed.Client``)
    overrides it. ``progress``: True for a bar on stderr, False for none, a callable
    ``progress(done, total)``, or None (a bar on a terminal, for runs longer than a second).

    Examples
    --------
    The grid of :func:`verification.exact.verify_exact`'s example, whose exact satisfaction
    probability for this policy is 0.885462: the 99% interval contains it.

    >>> from automata import translate
    >>> from toolkit.domains import exact_landmark_gridworld
    >>> from toolkit.product import product
    >>> m = exact_landmark_gridworld(3, 3, hazard=((1, 1),), goal=((2, 2),), absorbing=((2, 2),))
    >>> P = product(m, translate("G (P(hazard) < 0.5) & F (P(goal) > 0.5)"))
    >>> east, north = m.action_index("east"), m.action_index("north")
    >>> def edge(b):
    ...     return east if int(np.argmax(b)) % 3 < 2 else north
    >>> r = verify_montecarlo(P, edge, rng=np.random.default_rng(0), runs=500, horizon=30)
    >>> r.runs, r.confidence, r.lower <= 0.885462 <= r.upper
    (500, 0.99, True)
    >>> r.details["judged_by_horizon"]   # every run reached a sink or an absorbing belief
    0
    """
    start = time.perf_counter()
    method = interval
    c = check_confidence(confidence)
    interval_fn = functools.partial(_interval_checked, method)
    interval_fn(0, 1, c)  # validates the method name early
    h, w, nw, b = _common(product, rng, horizon, window, workers, batch, 4096)
    n, runs_from = _run_count(runs, precision, c)
    ctx = _make_context(product, policy, epsilon)
    sizes = [min(b, n - i) for i in range(0, n, b)]
    rngs = _spawn(rng, len(sizes))
    runner = _Runner(product, policy, epsilon, ctx, executor, nw, h, w)
    outcome, steps, sim_seconds = _run_chunks(runner, sizes, rngs,
                                              _progress_reporter(progress, n, "Monte Carlo"))
    k = int(np.count_nonzero(outcome & 1))
    est_lo, est_hi = interval_fn(k, n, c)
    d: dict[str, Any] = _counts(outcome)
    lo, hi = _sound_interval(d, n, c)
    judged = d["accepted_by_horizon"] + d["rejected_by_horizon"]
    notes = _horizon_notes(d, n, h, w, lo, hi)
    d.update({"judged_by_horizon": judged, "interval_horizon_free": [lo, hi],
              "horizon_estimate": k / n})
    seconds = time.perf_counter() - start
    d.update({"belief_steps": steps, "belief_steps_per_second": steps / seconds if seconds else
              math.inf, "chunks": len(sizes), "chunk_seconds": sim_seconds})
    if ctx.controller.epsilon_by_verifier:
        notes.append("epsilon-moves resolved by the verifier: every run of the LDBA on the "
                     "belief word was followed at once")
    params: dict[str, Any] = {
        "horizon": h, "window": w, "precision": float(precision), "runs_from": runs_from,
        "interval": method, "sound_interval": "clopper-pearson",
        **_run_parameters(ctx, epsilon, rng, nw, executor, runner), "batch": b,
    }
    return VerificationResult(
        method="montecarlo", value=k / n, lower=lo, upper=hi, confidence=c,
        seconds=seconds, runs=n, parameters=params, details=d, notes=tuple(notes),
        estimate=k / n, estimate_kind=_estimate_kind(h, w, judged),
        estimate_interval=(est_lo, est_hi),
    )


def _interval_checked(method: str, k: int, n: int, confidence: float) -> tuple[float, float]:
    lo, hi = _interval(method, k, n, confidence)
    return float(lo), float(hi)


def _run_count(runs: Any, precision: float, confidence: float) -> tuple[int, str]:
    """How many runs, and whence: ``runs`` itself, or Okamoto's number for ``precision`` (which
    is validated in both cases)."""
    n = okamoto_sample_size(precision, confidence)
    if runs is None:
        return n, "okamoto"
    return _int("runs", runs, 1), "given"


def _run_chunks(runner: _Runner, sizes: Sequence[int], rngs: Sequence[np.random.Generator],
                update: Callable[[int], None]) -> tuple[np.ndarray, int, float]:
    """Run every chunk: the outcome codes in run order, the belief steps and the seconds
    simulated (summed over chunks); ``update(done)`` after each chunk."""
    parts: list[np.ndarray] = []
    steps = 0
    sim_seconds = 0.0
    done = 0
    try:
        for res in runner.run(sizes, rngs):
            parts.append(res.outcome)
            steps += res.belief_steps
            sim_seconds += res.seconds
            done += res.outcome.size
            update(done)
    finally:
        runner.close()
    return np.concatenate(parts), steps, sim_seconds


def _run_parameters(ctx: _Context, epsilon: Any, rng: np.random.Generator, workers: int,
                    executor: Any, runner: _Runner) -> dict[str, Any]:
    """The ``parameters`` both verifiers report on how the runs were made."""
    return {
        "epsilon": _epsilon_name(ctx, epsilon), **_seed_info(rng),
        "workers": workers if executor is None else None,
        "executor": None if runner.executor is None else type(runner.executor).__name__,
    }


@dataclasses.dataclass(frozen=True)
class SPRTResult:
    """The outcome of Wald's SPRT of ``P >= threshold + indifference`` against
    ``P <= threshold - indifference``.

    ``decision`` is ``"accept"`` (the test concluded ``P >= threshold``; by Wald's inequality
    wrong with probability at most ``beta / (1 - alpha)`` when ``P <= threshold -
    indifference``), ``"reject"`` (concluded ``P < threshold``; wrong with probability at most
    ``alpha / (1 - beta)`` when ``P >= threshold + indifference``) or ``"undecided"``
    (``max_runs`` spent). ``runs`` is how many runs the test
    used and ``successes`` how many of them were accepting.
    """

    decision: str
    hypothesis: str
    threshold: float
    indifference: float
    alpha: float
    beta: float
    runs: int
    successes: int
    llr: float
    seconds: float
    parameters: dict[str, Any] = dataclasses.field(default_factory=dict)
    details: dict[str, Any] = dataclasses.field(default_factory=dict)
    notes: tuple[str, ...] = ()

    @property
    def estimate(self) -> float:
        return self.successes / self.runs if self.runs else math.nan

    def to_dict(self) -> dict[str, Any]:
        from verification.result import _jsonable

        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["method"] = "sprt"
        out["notes"] = list(self.notes)
        return dict(_jsonable(out))

    def to_json(self) -> str:
        import json

        return json.dumps(self.to_dict())

    def __str__(self) -> str:
        verdict = {"accept": "accepted", "reject": "rejected", "undecided": "undecided on"}
        lines = [f"sprt: {verdict[self.decision]} {self.hypothesis}  ({self.runs} runs, "
                 f"{self.successes} accepting, {self.seconds:.3g} s)"]
        lines.append(f"  parameters: threshold={self.threshold:g}, indifference="
                     f"{self.indifference:g}, alpha={self.alpha:g}, beta={self.beta:g}, " +
                     ", ".join(f"{k}={v}" for k, v in self.parameters.items()))
        if self.details:
            lines.append("  details: " + ", ".join(f"{k}={v}" for k, v in self.details.items()))
        lines.extend(f"  note: {x}" for x in self.notes)
        return "\n".join(lines)


def sprt(
    product: Product, policy: Any, threshold: float, *, rng: np.random.Generator,
    indifference: float = 0.01, alpha: float = 0.01, beta: float = 0.01,
    epsilon: Any = "optimal", max_runs: int = 100_000, horizon: int = 100,
    window: int | None = None, executor: Any = None, workers: int = 1,
    batch: int | None = None, progress: Any = None,
) -> SPRTResult:
    """Wald's sequential test of "is ``P >= threshold``?" with an indifference region.

    Tests ``H0: P >= threshold + indifference`` against ``H1: P <= threshold - indifference``
    (Younes & Simmons' formulation), run by run in simulation order, and stops at the first
    run where the log-likelihood ratio leaves Wald's band (:func:`verification.stats.
    sprt_boundaries`); ``max_runs`` caps the runs (then ``"undecided"``). Runs are simulated in
    chunks of ``batch`` (``workers`` or ``executor`` run several chunks at a time); chunk ``i``
    uses the ``i``-th generator spawned from ``rng``, so the decision does not depend on the
    number of workers. Other arguments are those of :func:`verify_montecarlo`.
    """
    start = time.perf_counter()
    p_lo, p_hi = check_sprt(threshold, indifference, alpha, beta)
    h, w, nw, b = _common(product, rng, horizon, window, workers, batch, 512)
    cap = _int("max_runs", max_runs, 1)
    ctx = _make_context(product, policy, epsilon)
    runner = _Runner(product, policy, epsilon, ctx, executor, nw, h, w)
    wave = nw if executor is None else max(nw, 2)
    tally = _SPRTTally(p_lo, p_hi, float(alpha), float(beta))
    _sprt_waves(tally, runner, rng, cap, b, wave, _progress_reporter(progress, cap, "SPRT"))
    from verification.stats import sprt_llr

    decision, succ, fail, steps, chunks = (tally.decision, tally.succ, tally.fail, tally.steps,
                                           tally.chunks)
    outcome = np.concatenate(tally.used) if tally.used else np.zeros(0, dtype=np.int8)
    d: dict[str, Any] = _counts(outcome)
    n = succ + fail
    notes: list[str] = []
    judged = d["accepted_by_horizon"] + d["rejected_by_horizon"]
    d["judged_by_horizon"] = judged
    if judged:
        notes.append(f"{judged} of {n} runs were judged by the horizon rule (an accepting state "
                     f"seen in the last {w} of {h} steps); the test is about that judgement")
    lo_b, hi_b = sprt_boundaries(alpha, beta)
    d.update({"llr_bounds": [lo_b, hi_b], "belief_steps": steps, "chunks": chunks})
    if decision == "continue":
        decision = "undecided"
        notes.append(f"max_runs = {cap} runs did not decide the test; raise max_runs or the "
                     "indifference")
    hyp = f"P >= {float(threshold):g}"
    return SPRTResult(
        decision=decision, hypothesis=hyp, threshold=float(threshold),
        indifference=float(indifference), alpha=float(alpha), beta=float(beta), runs=n,
        successes=succ, llr=float(sprt_llr(succ, fail, p_lo, p_hi)),
        seconds=time.perf_counter() - start,
        parameters={"horizon": h, "window": w, "max_runs": cap, "batch": b,
                    **_run_parameters(ctx, epsilon, rng, nw, executor, runner)},
        details=d, notes=tuple(notes),
    )


@dataclasses.dataclass
class _SPRTTally:
    """What an SPRT has used so far: the runs' outcome codes up to its decision, their
    successes and failures, belief steps and chunks; ``decision`` is ``"continue"`` until the
    log-likelihood ratio leaves Wald's band."""

    p_lo: float
    p_hi: float
    alpha: float
    beta: float
    decision: str = "continue"
    succ: int = 0
    fail: int = 0
    steps: int = 0
    chunks: int = 0
    used: list[np.ndarray] = dataclasses.field(default_factory=list)

    def add(self, res: ChunkResult) -> None:
        """Take a chunk's runs in order, up to the run that decides the test."""
        self.chunks += 1
        acc = (res.outcome & 1).astype(bool)
        self.decision, k = sprt_first_decision(acc, self.p_lo, self.p_hi, self.alpha,
                                               self.beta, self.succ, self.fail)
        part = res.outcome[:k]
        self.used.append(part)
        self.steps += res.belief_steps
        s = int(np.count_nonzero(part & 1))
        self.succ += s
        self.fail += part.size - s


def _sprt_waves(tally: _SPRTTally, runner: _Runner, rng: np.random.Generator, cap: int,
                batch: int, wave: int, update: Callable[[int], None]) -> None:
    """Simulate waves of ``wave`` chunks (``batch`` runs each, ``cap`` runs at most) until
    ``tally`` decides; chunks of the deciding wave after the decision are discarded."""
    submitted = 0
    try:
        while tally.decision == "continue" and submitted < cap:
            sizes: list[int] = []
            while len(sizes) < wave and submitted < cap:
                sizes.append(min(batch, cap - submitted))
                submitted += sizes[-1]
            for res in runner.run(sizes, _spawn(rng, len(sizes))):
                if tally.decision != "continue":
                    continue  # simulated in the same wave, after the decision: discarded
                tally.add(res)
                update(tally.succ + tally.fail)
    finally:
        runner.close()
