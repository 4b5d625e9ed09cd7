"""Learn, verify, refine: the constrained learner checked by the exact verifier, round by round.

The learner's figures are estimates on its own sampled belief graph; the executed policy meets
beliefs the graph never recorded, where its choices rest on neighbours' values. This loop
(counterexample-guided refinement, as the FSC synthesis tools of the field do it) closes the
gap between the two:

1. learn for a while (:class:`toolkit.learner.LearnerSession`);
2. verify the policy of that moment exactly (:func:`verification.exact.verify_exact`): sound
   bounds ``[lower, upper]`` on *its* satisfaction probability, and the explored belief graph;
3. stop when the bounds meet the learner's estimate -- ``upper - lower <= gap`` and ``|lower -
   estimate| <= gap`` -- or the budget is spent;
4. otherwise take the **counterexamples** -- beliefs of the verified graph where the policy
   acted without a recorded belief of its own, ranked by how likely the policy reaches them
   times the satisfaction it does not prove there (``1 - lower`` at that node) -- add them to
   the learner's graph as new roots of exploration, and go to 1.

The returned policy is the one with the best verified lower bound over the rounds, and its
figures are the verifier's: ``lower``/``upper`` sound, the learner's ``graph_satisfaction`` an
estimate named as one.

Examples
--------
>>> import numpy as np
>>> from automata.translator import translate
>>> from toolkit.domains import exact_landmark_gridworld
>>> from toolkit.product import product
>>> m = exact_landmark_gridworld(3, 3, hazard=((1, 1),), goal=((2, 2),), absorbing=((2, 2),))
>>> P = product(m, translate("G (P(hazard) < 0.5) & F (P(goal) > 0.5)"))
>>> res = learn_verified(P, rng=np.random.default_rng(0), max_seconds=10)
>>> res.stopped, round(res.lower, 4), round(res.upper, 4), round(res.learned.graph_satisfaction, 4)
('met', 0.9305, 0.9305, 0.9305)
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp

from toolkit.checks import check_rng
from toolkit.errors import IltlError
from toolkit.learned import LearnedPolicy
from toolkit.learner import LearnerConfig, LearnerSession, LearnResult, delegated, learn
from toolkit.product import Product
from verification.exact import BeliefGraph, verify_exact
from verification.mdp import chain_buchi_probability, max_buchi
from verification.result import VerificationResult

#: Shares of the budget: the first round's learning, its verification, and each later round's.
FIRST_LEARN, FIRST_VERIFY, LATER_LEARN, LATER_VERIFY = 0.4, 0.2, 0.1, 0.1
#: No round starts with less than this share of the budget left.
MIN_ROUND = 0.05


@dataclasses.dataclass(frozen=True)
class RefineRound:
    """One round: the learner's estimate on its graph, the verifier's sound bounds for that
    round's policy, and how many counterexample beliefs went back to the learner."""

    round: int
    seconds: float  # since the start, at the end of the round
    graph_satisfaction: float  # estimate (the learner's graph), not a bound
    lower: float  # sound
    upper: float  # sound
    learner_beliefs: int
    verified_nodes: int
    counterexamples: int

    def line(self) -> str:
        return (f"round {self.round} ({self.seconds:.1f} s): verified satisfaction of this "
                f"policy in [{self.lower:.4f}, {self.upper:.4f}] (sound), learner's estimate "
                f"on its graph {self.graph_satisfaction:.4f}; {self.learner_beliefs} learner "
                f"beliefs, {self.verified_nodes} verified nodes"
                + (f", {self.counterexamples} counterexamples added" if self.counterexamples
                   else ""))


@dataclasses.dataclass(frozen=True)
class RefineResult:
    """What :func:`learn_verified` returns: the policy with the best verified lower bound, its
    learner result and exact verification, every round, and why the loop stopped
    (``"met"``: the verified bounds met the estimate within ``gap``; ``"exact"``: nothing
    left to explore or refine; ``"budget"``: time ran out)."""

    policy: LearnedPolicy
    learned: LearnResult
    verified: VerificationResult
    rounds: tuple[RefineRound, ...]
    stopped: str
    seconds: float
    best_round: int = 1  # the round whose policy is returned

    @property
    def lower(self) -> float:
        """Sound lower bound on the returned policy's satisfaction probability."""
        return float(self.verified.lower)

    @property
    def upper(self) -> float:
        """Sound upper bound on the returned policy's satisfaction probability."""
        return float(self.verified.upper)

    def summary(self) -> str:
        return (f"learn-verify-refine: {len(self.rounds)} rounds in {self.seconds:.1f} s, "
                f"stopped: {self.stopped}; returned the policy of round {self.best_round}: "
                "verified "
                f"satisfaction in [{self.lower:.4f}, {self.upper:.4f}] (sound bounds), learner's "
                f"estimate {self.learned.graph_satisfaction:.4f} (on its graph)")


def learn_verified(product: Product, config: LearnerConfig | None = None, *,
                   rng: np.random.Generator, max_seconds: float = 120.0, gap: float = 0.01,
                   max_counterexamples: int = 1000, verify_nodes: int = 300_000,
                   progress: Callable[[RefineRound], None] | None = None,
                   learner_progress: Any = None, **options: Any) -> RefineResult:
    """Learn a policy and verify it exactly, refining with the verifier's counterexamples
    until the verified lower bound meets the learner's estimate within ``gap`` or
    ``max_seconds`` (learning and verification together) are spent (module docstring).

    ``config`` and ``options`` are the learner's (:func:`toolkit.learner.learn`);
    ``verify_nodes`` bounds each exact verification; ``progress`` is called with each
    :class:`RefineRound`. For the trivial constraint (formula ``true``) there is nothing to
    refine: one :func:`~toolkit.learner.learn` and one verification.
    """
    t0 = time.perf_counter()
    check_rng(rng, IltlError)
    if not max_seconds > 0:
        raise IltlError(f"max_seconds = {max_seconds!r}: must be positive")
    if not 0 <= gap < 1:
        raise IltlError(f"gap = {gap!r}: must lie in [0, 1)")
    learn_rng, _ = rng.spawn(2)
    opts = dict(options, max_seconds=max_seconds)
    session = None if delegated(product, config, **opts) else LearnerSession(
        product, config, rng=learn_rng, progress=learner_progress, **opts)
    deadline = t0 + max_seconds
    rounds: list[RefineRound] = []
    best: tuple[LearnResult, VerificationResult] | None = None
    best_round = 1
    stopped = "budget"
    while True:
        k = len(rounds) + 1
        learn_s = (FIRST_LEARN if k == 1 else LATER_LEARN) * max_seconds
        verify_s = (FIRST_VERIFY if k == 1 else LATER_VERIFY) * max_seconds
        if k == 1:  # small budgets: the first verification gets up to half of it (5 s at most)
            verify_s = max(verify_s, min(5.0, 0.5 * max_seconds))
        left = deadline - time.perf_counter()
        learn_s = min(learn_s, max(0.0, left - verify_s))
        res = (session.run(learn_s) if session is not None else
               learn(product, config, rng=learn_rng, progress=learner_progress, **dict(
                   opts, max_seconds=learn_s)))
        graphs: list[BeliefGraph] = []
        ver_s = max(1.0, min(verify_s, deadline - time.perf_counter()))
        ver = verify_exact(product, res.policy, max_seconds=ver_s, max_nodes=verify_nodes,
                           compare_max=False, on_graph=graphs.append)
        # met: the verifier pins the policy's satisfaction and it agrees with the estimate (an
        # estimate below the verified figure means the learner has not found its way yet)
        met = ver.upper - ver.lower <= gap and abs(ver.lower - res.graph_satisfaction) <= gap
        # the best verified lower bound; among equal ones the later round (it learned more)
        if best is None or ver.lower >= best[1].lower:
            best, best_round = (res, ver), k
        done = session is None or (res.converged and not ver.details.get("frontier"))
        cex = 0
        more = time.perf_counter() + MIN_ROUND * max_seconds < deadline
        if not (met or done) and more and graphs and session is not None:
            B, Q, w = counterexamples(graphs[0], res.policy, max_counterexamples)
            cex = session.add_beliefs(B, Q, w) if Q.size else 0
        rnd = RefineRound(k, time.perf_counter() - t0, float(res.graph_satisfaction),
                          float(ver.lower), float(ver.upper), int(res.nodes),
                          int(ver.nodes or 0), cex)
        rounds.append(rnd)
        if progress is not None:
            progress(rnd)
        if met or done:
            stopped = "met" if met else "exact"
            if best_round != k:  # an earlier round's policy verified higher: that one returns
                stopped += f" (round {k}; round {best_round} verified higher and is returned)"
            break
        if not more:
            break
    assert best is not None
    return RefineResult(best[0].policy, best[0], best[1], tuple(rounds), stopped,
                        time.perf_counter() - t0, best_round)


def counterexamples(graph: BeliefGraph, policy: LearnedPolicy,
                    limit: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Up to ``limit`` product beliefs of a verified ``graph`` where ``policy`` acted without a
    recorded belief of its own: ``(beliefs, automaton states, weights)``, most important first.

    Importance is ``reach * (1 - lower)``: how likely the policy reaches the node (its
    discounted occupancy from the initial node, 0.99 a step) times the satisfaction the
    verified graph does not prove from it (``lower``: the frontier rejecting). Decided nodes
    and nodes the policy had recorded are skipped."""
    n = graph.n_nodes
    S = graph.product.model.n_states
    empty = (np.zeros((0, S)), np.zeros(0, dtype=np.int64), np.zeros(0))
    if n == 0 or limit <= 0:
        return empty
    reach = _occupancy(graph)
    lower = _node_lower(graph)
    score = reach * (1.0 - lower)
    score[graph.automaton_states < 0] = 0.0
    order = np.argsort(-score, kind="stable")
    order = order[score[order] > 0][:20 * limit]  # the candidates, checked in one batch
    if order.size == 0:
        return empty
    B, Q = _acting_beliefs(graph, order)
    keep = ~policy.records_batch(B, Q)
    # one entry per product belief, the most important first
    _, first = np.unique(np.column_stack([Q[keep], B[keep]]), axis=0, return_index=True)
    pick = np.flatnonzero(keep)[np.sort(first)][:limit]
    if pick.size == 0:
        return empty
    w = score[order[pick]]
    return B[pick], Q[pick], w / w.sum()


def _acting_beliefs(graph: BeliefGraph, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The product beliefs where the policy acted at nodes ``idx``: a learned policy's own
    tracked ``(b, q)`` (its memory; with the epsilon-moves left to the verifier, the
    verifier's ``q`` may differ from it), else the node's."""
    B = np.asarray(graph.beliefs[idx].toarray())
    Q = graph.automaton_states[idx].astype(np.int64)
    for k, i in enumerate(idx):
        m = graph.memories[int(i)]
        if isinstance(m, tuple) and len(m) == 4 and isinstance(m[2], bytes):
            B[k] = np.frombuffer(m[2], dtype=np.float64)
            Q[k] = int(m[1])
    return B, Q


def _occupancy(graph: BeliefGraph, discount: float = 0.99, steps: int = 500) -> np.ndarray:
    """Discounted visit frequencies from node 0 along the graph's edges (choices of an MDP
    node share its mass equally)."""
    n = graph.n_nodes
    choices = np.maximum(np.diff(graph.choice_start), 1)
    w = graph.prob / choices[graph.src]
    M = sp.csr_array((w, (graph.dst, graph.src)), shape=(n, n))
    x = np.zeros(n)
    x[0] = 1.0
    occ = x.copy()
    for _ in range(steps):
        x = discount * (M @ x)
        occ += x
        if x.sum() < 1e-9:
            break
    return occ


def _node_lower(graph: BeliefGraph) -> np.ndarray:
    """The sound lower value of every node (frontier rejecting)."""
    mdp = graph.to_finite_mdp("reject")
    if graph.nondeterministic:
        v, _ = max_buchi(mdp)
        return np.asarray(v, dtype=float)
    P = sp.csr_array(mdp.transitions[mdp.row_start[:-1]], shape=(mdp.n_states,) * 2)
    return np.asarray(chain_buchi_probability(P, mdp.accepting), dtype=float)


__all__ = ["RefineResult", "RefineRound", "counterexamples", "learn_verified"]
