"""A monitor for "take action ``a`` only when condition ``c`` is believed": flagged copies.

Belief constraints speak about beliefs of *states*, but many safety rules speak about *actions*:
"sample a rock only when you are 90 % sure it is good", "tag only when you are 90 % sure the
opponent is here". :func:`flag_actions` turns such a rule into a state region of an equivalent
model, so that the rule becomes an iLTL formula: ``G (P(flagged) < 0.1)`` ("never take a
flagged action with probability 0.1 or more of a violation"), or the co-safe
``(P(flagged) < 0.1) U (P(done) > 0.9)``.

Construction. ``flags[a]`` is the set ``V_a`` of states in which taking ``a`` is a
*violation*. The result has the original states ``s`` and, for each state ``s'`` that can be
entered right after a violation (``T[a](s, s') > 0`` for some ``s`` in ``V_a``), a flagged copy
``s'@<region>`` (appended after the originals, in the order of ``s'``). Then:

* from ``s`` (original or copy of ``s``) under ``a``: if ``s`` is in ``V_a`` the successors are
  the flagged copies of the original successors, with the original probabilities; otherwise
  they are the original (unflagged) successors;
* a copy has its original's rewards ``R[a](s)`` and observation probabilities ``Z[a](s', .)``:
  the flag is **not observable**;
* ``p0`` puts no mass on copies; every region of the model holds both copies of its states,
  and the new region ``region`` holds exactly the flagged copies.

So the belief of ``region`` after a step with action ``a`` from belief ``b`` and observation
``o`` is the posterior probability that the step was a violation,
``P(s in V_a | b, a, o)`` -- the prior ``sum_{s in V_a} b(s)`` when ``o`` carries no
information about the violation -- and it goes back to 0 after a step that cannot be a
violation. Folding each copy onto its original (:func:`original_states`) gives back the
original model's belief, step for step.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import scipy.sparse as sp

from toolkit.errors import ModelError
from toolkit.model import POMDP

#: Separator between a state's name and the region in the name of its flagged copy.
COPY_SEPARATOR = "@"


def flag_actions(
    model: POMDP,
    flags: Mapping[int | str, Any],
    region: str = "flagged",
    name: str | None = None,
) -> POMDP:
    """``model`` with flagged copies of the states entered right after a violation.

    ``flags`` maps an action (name or index) to the states in which taking it is a violation:
    a boolean mask of length ``S`` or an iterable of state names or indices. ``region`` names
    the flagged copies (it must not be a region of ``model`` already); ``name`` is the new
    model's name (default ``"<model.name>+<region>"``). See the module docstring for the
    construction. T stays sparse if ``model``'s is.

    Raises :class:`toolkit.errors.ModelError` naming ``model``, ``flags`` or ``region`` for a
    model that is not a :class:`POMDP`, unknown actions or states, masks of the wrong length,
    a region name that is empty or already used, or copy names that clash with state names.
    """
    if not isinstance(model, POMDP):
        raise ModelError(f"model must be a POMDP, got {type(model).__name__}")
    if not isinstance(region, str) or not region or any(c.isspace() for c in region):
        raise ModelError(f"region must be a non-empty name without spaces, got {region!r}")
    if region in model.regions:
        raise ModelError(f"region = {region!r}: the model already has a region of that name")
    violation = _violation_masks(model, flags)
    S = model.n_states
    entered = np.zeros(S, dtype=bool)
    for a, mask in enumerate(violation):
        if mask.any():
            rows = sp.csr_array(model.T[a])[np.flatnonzero(mask)]
            entered[np.unique(rows.indices[rows.data > 0])] = True
    copied = np.flatnonzero(entered)
    n_new = S + copied.size
    origin = np.concatenate([np.arange(S), copied])
    copy_of = np.full(S, -1, dtype=np.int64)
    copy_of[copied] = S + np.arange(copied.size)

    T = _flagged_transitions(model, violation, copied, copy_of, origin)
    states = [*model.states, *(f"{model.states[s]}{COPY_SEPARATOR}{region}" for s in copied)]
    clash = set(states[S:]) & set(model.states)
    if clash:
        raise ModelError(f"region = {region!r}: copy name {sorted(clash)[0]!r} is already a "
                         "state of the model; choose another region name")
    def both(members: tuple[int, ...]) -> list[int]:
        copies = copy_of[np.asarray(members, dtype=np.int64)]
        return [*members, *copies[copies >= 0].tolist()]

    regions = {r: both(members) for r, members in model.regions.items()}
    regions[region] = list(range(S, n_new))
    p0 = np.concatenate([model.p0, np.zeros(copied.size)])
    return POMDP.create(
        states, model.actions, model.observations, T, model.Z[:, origin, :], model.R[:, origin],
        model.discount, p0, regions=regions,
        name=f"{model.name}+{region}" if name is None else name,
        storage="sparse" if model.is_sparse else "auto",
    )


def _flagged_transitions(model: POMDP, violation: list[np.ndarray], copied: np.ndarray,
                         copy_of: np.ndarray, origin: np.ndarray) -> list[sp.csr_array]:
    """``T[a]`` of the flagged model: every state's row is its original's, sent to the flagged
    copies of the successors where ``a`` is a violation and to the originals elsewhere."""
    S, n_new = model.n_states, origin.size
    to_copy = sp.csr_array((np.ones(copied.size), (copied, copy_of[copied])), shape=(S, n_new))
    to_self = sp.eye_array(S, n_new, format="csr")
    lift = sp.csr_array((np.ones(n_new), (np.arange(n_new), origin)), shape=(n_new, S))
    T = []
    for a, mask in enumerate(violation):
        rows = lift @ sp.csr_array(model.T[a])
        hit = sp.diags_array(mask[origin].astype(float))
        miss = sp.diags_array((~mask[origin]).astype(float))
        Ta = sp.csr_array(hit @ rows @ to_copy + miss @ rows @ to_self)
        Ta.eliminate_zeros()
        T.append(Ta)
    return T


def _violation_masks(model: POMDP, flags: Mapping[int | str, Any]) -> list[np.ndarray]:
    """One boolean mask per action: the states in which taking it is a violation."""
    if not isinstance(flags, Mapping):
        raise ModelError(f"flags must map actions to states, got {type(flags).__name__}")
    S = model.n_states
    masks = [np.zeros(S, dtype=bool) for _ in model.actions]
    for key, states in flags.items():
        try:
            a = model.action_index(key)
        except ModelError as e:
            raise ModelError(f"flags: {e}") from None
        masks[a] |= _state_mask(model, states, f"flags[{key!r}]")
    return masks


def _state_mask(model: POMDP, states: Any, where: str) -> np.ndarray:
    """A boolean mask from a boolean array of length ``S`` or an iterable of names/indices."""
    S = model.n_states
    arr = np.asarray(states) if not isinstance(states, str) else None
    if arr is not None and arr.dtype == bool:
        if arr.shape != (S,):
            raise ModelError(f"{where}: a boolean mask needs shape ({S},), got {arr.shape}")
        return arr.copy()
    if isinstance(states, str) or not isinstance(states, Iterable):
        raise ModelError(f"{where}: expected a boolean mask or a list of states, got {states!r}")
    mask = np.zeros(S, dtype=bool)
    for s in states:
        if isinstance(s, bool) or not isinstance(s, str | int | np.integer):
            raise ModelError(f"{where}: states are names or indices, got {s!r}")
        try:
            mask[model.state_index(s if isinstance(s, str) else int(s))] = True
        except ModelError as e:
            raise ModelError(f"{where}: {e}") from None
    return mask


def original_states(model: POMDP, region: str = "flagged") -> np.ndarray:
    """For each state of a model made by :func:`flag_actions`, the index of its original.

    Originals map to themselves and each copy ``s@<region>`` to ``s``, so that
    ``np.add.at(folded, original_states(m), b)`` (or :func:`fold_beliefs`) gives the original
    model's belief.
    """
    ids = {n: i for i, n in enumerate(model.states)}
    out = np.arange(model.n_states)
    suffix = f"{COPY_SEPARATOR}{region}"
    for i in model.region(region):
        nm = model.states[i]
        if not nm.endswith(suffix) or nm[: -len(suffix)] not in ids:
            raise ModelError(f"state {nm!r} of region {region!r} is not a flagged copy")
        out[i] = ids[nm[: -len(suffix)]]
    return out


def fold_beliefs(B: Any, origin: np.ndarray) -> np.ndarray:
    """Beliefs ``B`` (one ``(S_new,)`` or a batch ``(N, S_new)``, dense or scipy sparse) of a
    flagged model as dense ``(N, S_original)`` beliefs of the original model; ``origin`` is
    :func:`original_states` (originals first, then the copies, as :func:`flag_actions` makes
    them)."""
    n_orig = int(np.count_nonzero(origin == np.arange(origin.size)))
    if sp.issparse(B):
        B = sp.csr_array(B).toarray()
    B = np.atleast_2d(np.asarray(B, dtype=float))
    out = B[:, :n_orig].copy()
    out[:, origin[n_orig:]] += B[:, n_orig:]  # each original has at most one copy
    return out


def with_regions(model: POMDP, regions: Mapping[str, Iterable[int | str]],
                 name: str | None = None) -> POMDP:
    """``model`` with extra named regions (state names or indices); existing names refused."""
    known = set(model.regions) & set(regions)
    if known:
        raise ModelError(f"regions: the model already has a region {sorted(known)[0]!r}")
    merged = dict(model.regions)
    merged.update({r: tuple(model.state_index(s) for s in members)
                   for r, members in regions.items()})
    return dataclasses.replace(model, regions=merged,
                               name=model.name if name is None else name)


__all__ = [
    "COPY_SEPARATOR",
    "flag_actions",
    "fold_beliefs",
    "original_states",
    "with_regions",
]
