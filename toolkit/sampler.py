"""Sampling the product belief MDP through the simulator (the paper's eq. "empirical").

The learner of :mod:`toolkit.learner` never reads the belief MDP's transition law ``T_D``. From a
product state ``(b, q)`` and a model action ``a`` it draws ``n`` hidden states ``s ~ b``, steps
them through the simulator (:class:`toolkit.simulate.Simulator`, the POMDP's generative model)
and gets ``n`` observations ``o_1 .. o_n``; each is turned into a successor belief by the Bayes
filter (eq. "belief update"). The empirical law of eq. "empirical",
``T_D^(b, a, b') = (1/n) #{i : b'_i = b'}``, is what :class:`SampledSuccessors` returns: one row
per distinct observation with its frequency. The automaton part is ``q' = delta(q, L(b))``
(``docs/corrections.md``, section 2); an epsilon-action moves ``q`` only.

The Bayes filter needs ``T`` and ``Z`` (``docs/corrections.md``, section 5). It uses either

* ``"given"``: the model the user supplied (the simulator's own model), or
* ``"estimated"``: a model estimated from simulator data -- transition and observation counts
  with a symmetric Dirichlet prior (:func:`estimate_model`), for training in simulation where
  the simulator exposes its states.

:attr:`ProductSampler.filter_kind` says which one a sampler (and so a learning run) used.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

from toolkit.belief import bayes_actions, observation_probabilities, update_rows
from toolkit.errors import ModelError
from toolkit.model import POMDP
from toolkit.product import SINK, Product
from toolkit.simulate import Simulator

FilterKind = Literal["given", "estimated"]


@dataclasses.dataclass(frozen=True)
class SampledSuccessors:
    """Successors of a batch of ``(b, q, a)`` triples, flattened.

    Row ``k`` belongs to triple ``pair[k]``; it was reached by observation ``observations[k]``
    (``-1`` for an epsilon-action) with empirical frequency ``probabilities[k]`` (``count/n``,
    eq. "empirical"; the exact ``P(o | b, a)`` for :meth:`ProductSampler.exact`), and its product
    state is ``(beliefs[k], states[k])``. ``counts[k]`` is the number of draws (the exact case
    reports probabilities times ``n``). ``filter_probabilities[k]`` is ``P(o | b, a)`` under the
    filter model, the normaliser of the Bayes update (1 for epsilon-actions).
    """

    pair: np.ndarray
    observations: np.ndarray
    probabilities: np.ndarray
    counts: np.ndarray
    beliefs: np.ndarray
    states: np.ndarray
    filter_probabilities: np.ndarray
    n: int
    exact: bool


def _check_filter_kind(kind: str) -> FilterKind:
    if kind not in ("given", "estimated"):
        raise ModelError(f"filter_model = {kind!r}: use 'given' or 'estimated'")
    return kind  # type: ignore[return-value]


def estimate_model(
    model: POMDP,
    rng: np.random.Generator,
    *,
    samples_per_pair: int = 200,
    prior: float = 1e-3,
) -> POMDP:
    """A POMDP estimated from simulator data: counts with a symmetric Dirichlet prior.

    Every ``(s, a)`` pair is simulated ``samples_per_pair`` times through
    :class:`~toolkit.simulate.Simulator` (``model`` is used only as the simulator; its ``T`` and
    ``Z`` are not read here). ``T^[a, s, .]`` is the posterior mean of a Dirichlet with
    concentration ``prior`` on every successor plus the successor counts; ``Z^[a, s', .]`` the same
    with the observation counts of the draws that arrived in ``s'`` (rows without draws are
    uniform); rewards are the sample means. ``prior = 0`` is the maximum-likelihood estimate
    (rows without data are then uniform).
    """
    if samples_per_pair < 1:
        raise ModelError(f"samples_per_pair must be positive, got {samples_per_pair}")
    if not prior >= 0:
        raise ModelError(f"prior must be non-negative, got {prior!r}")
    S, A, n_obs = model.n_states, model.n_actions, model.n_observations
    sim = Simulator(model)
    t_counts = np.zeros((A, S, S))
    z_counts = np.zeros((A, S, n_obs))
    r_sums = np.zeros((A, S))
    states = np.repeat(np.arange(S), samples_per_pair)
    for a in range(A):  # a loop over actions; the draws for all states are one batch
        out = sim.step(states, a, rng)
        np.add.at(t_counts[a], (states, out.state), 1.0)
        np.add.at(z_counts[a], (out.state, out.observation), 1.0)
        r_sums[a] = np.bincount(states, weights=out.reward, minlength=S)
    T = t_counts + prior
    T = np.where(T.sum(axis=2, keepdims=True) > 0, T, 1.0)
    T /= T.sum(axis=2, keepdims=True)
    Z = z_counts + prior
    Z = np.where(Z.sum(axis=2, keepdims=True) > 0, Z, 1.0)
    Z /= Z.sum(axis=2, keepdims=True)
    R = r_sums / samples_per_pair
    return POMDP.create(
        model.states, model.actions, model.observations, list(T), Z, R, model.discount,
        model.p0, regions=dict(model.regions), name=f"{model.name or 'model'} (estimated)",
    )


class ProductSampler:
    """Draws successor product states through the simulator (eq. "empirical").

    ``filter_model`` picks the Bayes filter: ``"given"`` uses ``product.model``; ``"estimated"``
    uses :func:`estimate_model` (with ``samples_per_pair`` and ``prior``), built once here from
    simulator data drawn with ``rng``. The simulator is always ``product.model``'s.
    """

    def __init__(
        self,
        product: Product,
        *,
        filter_model: str = "given",
        rng: np.random.Generator | None = None,
        samples_per_pair: int = 200,
        prior: float = 1e-3,
    ) -> None:
        self.product = product
        self.filter_kind: FilterKind = _check_filter_kind(filter_model)
        self.simulator = Simulator(product.model)
        if self.filter_kind == "estimated":
            if rng is None:
                raise ModelError("filter_model='estimated' needs a random generator (rng)")
            self.filter: POMDP = estimate_model(
                product.model, rng, samples_per_pair=samples_per_pair, prior=prior
            )
        else:
            self.filter = product.model

    # -- helpers ------------------------------------------------------------------------------

    def _draw_states(self, B: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` hidden states from each belief row of ``B``: shape ``(N * n,)``, row-major."""
        cdf = np.cumsum(B, axis=1)
        cdf[:, -1] = np.maximum(cdf[:, -1], 1.0)  # rounding must not let a draw fall off the end
        u = rng.random((B.shape[0], n)) * cdf[:, -1:]
        # searchsorted per row, vectorised by offsetting each row's cdf by its row index
        N, S = B.shape
        keys = (cdf + np.arange(N)[:, None] * 2.0).ravel()
        idx = np.searchsorted(keys, (u + np.arange(N)[:, None] * 2.0).ravel(), side="right")
        return np.minimum(idx - np.repeat(np.arange(N) * S, n), S - 1)

    def _bayes(
        self, B: np.ndarray, a: int, obs: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Filter-model Bayes updates of rows ``B`` after ``a``, ``obs``, and their normalisers
        (:func:`toolkit.belief.update_rows`: zero rows where the probability is 0)."""
        out = update_rows(bayes_actions(self.filter)[a], B, a, obs)
        return out.beliefs, out.probabilities

    # -- the two kinds of successors ---------------------------------------------------------

    def sample(
        self,
        B: np.ndarray,
        Q: np.ndarray,
        action: int,
        n: int,
        rng: np.random.Generator,
    ) -> SampledSuccessors:
        """``n`` sampled successors of every ``(B[i], Q[i])`` under product action ``action``.

        Model actions go through the simulator; the distinct observations of each triple are
        its successors with their frequencies (eq. "empirical"). Observations the filter model
        gives probability 0 (possible only with an estimated filter and ``prior = 0``) are
        dropped and the frequencies renormalised. Epsilon-actions are deterministic.
        """
        if n < 1:
            raise ModelError(f"the number of samples n must be positive, got {n}")
        B = np.atleast_2d(np.asarray(B, dtype=float))
        Q = np.asarray(Q, dtype=np.int64).reshape(-1)
        N = B.shape[0]
        A = self.product.n_model_actions
        if action >= A:
            return self._epsilon(B, Q, action, n)
        s = self._draw_states(B, n, rng)
        step = self.simulator.step(s, action, rng)
        pair_of_draw = np.repeat(np.arange(N), n)
        n_obs = self.product.model.n_observations
        code = pair_of_draw * n_obs + step.observation
        uniq, counts = np.unique(code, return_counts=True)
        pair = uniq // n_obs
        obs = uniq % n_obs
        beliefs, norm = self._bayes(B[pair], action, obs)
        ok = norm > 0
        pair, obs, counts, beliefs, norm = pair[ok], obs[ok], counts[ok], beliefs[ok], norm[ok]
        totals = np.bincount(pair, weights=counts, minlength=N)
        q_next = self._q_next(B, Q)
        return SampledSuccessors(
            pair, obs.astype(np.int64), counts / totals[pair], counts.astype(float), beliefs,
            q_next[pair], norm, n, False,
        )

    def exact(self, B: np.ndarray, Q: np.ndarray, action: int) -> SampledSuccessors:
        """The exact successors (the ``n -> infinity`` limit of :meth:`sample`) under the filter
        model: every observation of positive probability with ``P(o | b, a)``."""
        B = np.atleast_2d(np.asarray(B, dtype=float))
        Q = np.asarray(Q, dtype=np.int64).reshape(-1)
        N = B.shape[0]
        A = self.product.n_model_actions
        if action >= A:
            return self._epsilon(B, Q, action, 1)
        P = observation_probabilities(self.filter, B, action)  # (N, O)
        pair, obs = np.nonzero(P > 0)
        beliefs, norm = self._bayes(B[pair], action, obs)
        q_next = self._q_next(B, Q)
        prob = P[pair, obs]
        prob = prob / np.bincount(pair, weights=prob, minlength=N)[pair]
        return SampledSuccessors(
            pair.astype(np.int64), obs.astype(np.int64), prob, prob.copy(), beliefs,
            q_next[pair], norm, 1, True,
        )

    def _q_next(self, B: np.ndarray, Q: np.ndarray) -> np.ndarray:
        out = np.full(Q.shape, SINK, dtype=np.int64)
        live = Q != SINK
        if live.any():
            out[live] = self.product.automaton_step(Q[live], B[live])
        return out

    def _epsilon(self, B: np.ndarray, Q: np.ndarray, action: int, n: int) -> SampledSuccessors:
        A = self.product.n_model_actions
        src, target = self.product.epsilon_actions[action - A]
        if np.any(Q != src):
            raise ModelError(
                f"epsilon-action {action} leaves LDBA state {src}, but some product states "
                f"have another state"
            )
        N = B.shape[0]
        return SampledSuccessors(
            np.arange(N), np.full(N, -1, dtype=np.int64), np.ones(N), np.full(N, float(n)),
            B.copy(), np.full(N, target, dtype=np.int64), np.ones(N), n, True,
        )


__all__ = ["FilterKind", "ProductSampler", "SampledSuccessors", "estimate_model"]
