"""The Bayes filter over beliefs (the paper's eq. "belief update").

For a belief ``b``, action ``a`` and observation ``o``::

    b'(s') = Z[a, s', o] * sum_s T[a, s, s'] b(s)  /  P(o | b, a)
    P(o | b, a) = sum_s' Z[a, s', o] * sum_s T[a, s, s'] b(s)

Every function here takes one belief (shape ``(S,)``) or a batch of beliefs (shape ``(N, S)``)
and works by matrix products, never by a Python loop over beliefs. Dense and sparse models are
handled alike (``B @ T[a]`` with a sparse ``T[a]`` returns a dense array).

An observation of probability zero has no Bayes update; :func:`update` then raises
:class:`~toolkit.errors.ZeroProbabilityObservation` naming the action and the observation, and
:func:`successors` reports probability 0 with an all-zero row, never a NaN belief.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from toolkit.errors import ModelError, ZeroProbabilityObservation
from toolkit.model import POMDP


def _beliefs(model: POMDP, b: np.ndarray) -> np.ndarray:
    b = np.asarray(b, dtype=float)
    if b.ndim not in (1, 2) or b.shape[-1] != model.n_states:
        raise ModelError(
            f"a belief must have shape ({model.n_states},) or (N, {model.n_states}), "
            f"got {b.shape}"
        )
    return b


def predict(model: POMDP, b: np.ndarray, action: int | str) -> np.ndarray:
    """The predicted state distribution ``b T[a]`` before the observation."""
    a = model.action_index(action)
    b = _beliefs(model, b)
    return np.asarray(b @ model.T[a])


def observation_probabilities(model: POMDP, b: np.ndarray, action: int | str) -> np.ndarray:
    """``P(o | b, a)`` for every observation: shape ``(O,)``, or ``(N, O)`` for a batch."""
    a = model.action_index(action)
    return predict(model, b, a) @ model.Z[a]


def update(
    model: POMDP, b: np.ndarray, action: int | str, observation: int | str | np.ndarray
) -> np.ndarray:
    """The Bayes update of ``b`` after ``action`` and ``observation`` (eq. "belief update").

    ``b`` may be a batch ``(N, S)``; ``observation`` is then one observation for all, or an
    array of ``N`` observation indices. Raises :class:`ZeroProbabilityObservation` if the
    observation has probability zero for any belief.
    """
    a = model.action_index(action)
    b = _beliefs(model, b)
    pred = predict(model, b, a)
    if isinstance(observation, np.ndarray) and observation.ndim == 1:
        if b.ndim != 2 or observation.shape[0] != b.shape[0]:
            raise ModelError("an array of observations needs a batch of as many beliefs")
        obs = observation.astype(np.intp)
        if obs.size and (obs.min() < 0 or obs.max() >= model.n_observations):
            raise ModelError(f"observation index out of range 0..{model.n_observations - 1}")
        unnorm = pred * model.Z[a][:, obs].T
    else:
        o = model.observation_index(observation)  # type: ignore[arg-type]
        obs = np.full(b.shape[0] if b.ndim == 2 else 1, o, dtype=np.intp)
        unnorm = pred * model.Z[a][:, o]
    norm = unnorm.sum(axis=-1, keepdims=True)
    zero = np.flatnonzero(norm <= 0)
    if zero.size:
        raise ZeroProbabilityObservation(model.actions[a], model.observations[obs[zero[0]]])
    return unnorm / norm


class Successors(NamedTuple):
    """All observation successors of a batch of beliefs under one action.

    ``probabilities[n, o]`` is ``P(o | b_n, a)``; ``beliefs[n, o]`` is the Bayes update of
    ``b_n`` for ``o`` where that probability is positive, and all zeros where it is 0.
    """

    probabilities: np.ndarray
    beliefs: np.ndarray


def successors(model: POMDP, b: np.ndarray, action: int | str) -> Successors:
    """Bayes updates for every observation at once: shapes ``(N, O)`` and ``(N, O, S)``.

    A single belief ``(S,)`` gives shapes ``(O,)`` and ``(O, S)``. This is the belief MDP's
    transition law T_D (the paper's Definition "belief MDP") restricted to ``b``.
    """
    a = model.action_index(action)
    b = _beliefs(model, b)
    single = b.ndim == 1
    pred = predict(model, np.atleast_2d(b), a)  # (N, S)
    joint = pred[:, None, :] * model.Z[a].T[None, :, :]  # (N, O, S)
    prob = joint.sum(axis=2)
    safe = np.where(prob > 0, prob, 1.0)
    beliefs = joint / safe[:, :, None]
    if single:
        return Successors(prob[0], beliefs[0])
    return Successors(prob, beliefs)


def expected_reward(model: POMDP, b: np.ndarray, action: int | str) -> np.ndarray | float:
    """``r_D(b, a) = sum_s b(s) R[a, s]`` (the paper's Definition "belief MDP")."""
    a = model.action_index(action)
    out = _beliefs(model, b) @ model.R[a]
    return float(out) if np.ndim(out) == 0 else out
