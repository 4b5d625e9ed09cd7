"""Classic domains with an action rule made a belief constraint by :func:`flag_actions`.

* :func:`rocksample_safe` -- RockSample (Smith & Simmons 2004, zmdp's rules and presets, see
  :mod:`toolkit.domains.rocksample`) where **sampling a bad rock** is a violation (region
  ``sampled_bad``) and the terminal state is the region ``exit``. The formula
  :data:`ROCKSAMPLE_SAFE_FORMULA`, ``(P(sampled_bad) < 0.1) U (P(exit) > 0.9)``, reads "sample
  a rock only when P(good) > 0.9, and finish". The sample action always observes ``ogood``,
  so the flag is not observable: right after ``as`` the belief of ``sampled_bad`` is exactly
  the probability that the rock under the robot was bad. RockSample(5, 7) has 3201 states;
  the monitor adds 448 copies (one per rock cell and configuration with that rock bad): 3649
  states, 12 actions, 2 observations.
* :func:`tag_safe` -- Tag (Pineau, Gordon & Thrun 2003, see :mod:`toolkit.domains.tag`) where
  ``Catch`` **when the opponent is not in the robot's cell** is a violation (region
  ``missed``); the region ``tagged`` is Tag's. The formula :data:`TAG_SAFE_FORMULA`,
  ``(P(missed) < 0.1) U (P(tagged) > 0.9)``, reads "tag only when P(same cell) > 0.9, and
  tag". After ``Catch`` every state shows the robot's cell (Tag's file), so the flag is not
  observable either. 870 states plus 812 copies (29 robot cells x 28 other opponent cells):
  1682 states, 5 actions, 30 observations.

The hand-written reference policies :func:`rocksample_safe_reference` and
:func:`tag_safe_reference` satisfy their formula with probability 1 (exact verification, see
``docs/domains.md``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from toolkit.domains._common import Cell, check_discount, check_int, check_probability
from toolkit.domains.monitor import flag_actions, fold_beliefs, original_states, with_regions
from toolkit.domains.rocksample import PRESETS, rocksample
from toolkit.domains.tag import MOVES as TAG_MOVES
from toolkit.domains.tag import tag, tag_cells
from toolkit.errors import ModelError
from toolkit.model import POMDP
from toolkit.policy import BeliefPolicy

ROCKSAMPLE_SAFE_FORMULA = "(P(sampled_bad) < 0.1) U (P(exit) > 0.9)"
TAG_SAFE_FORMULA = "(P(missed) < 0.1) U (P(tagged) > 0.9)"

#: The reference policies act on ``P(...) > CONFIDENCE`` (the formulas' 0.1 = 1 - 0.9).
CONFIDENCE = 0.9


# -- RockSample ---------------------------------------------------------------------------------


def rocksample_safe(
    n: int = 5,
    k: int = 7,
    rock_positions: Sequence[Cell] | None = None,
    discount: float = 0.95,
    half_efficiency_distance: float | None = None,
) -> POMDP:
    """RockSample(n, k) with bad samples flagged (region ``sampled_bad``) and ``exit`` = ``st``.

    ``rock_positions`` defaults to zmdp's preset for ``(n, k)`` (sizes without a preset need
    it); the other arguments go to :func:`toolkit.domains.rocksample.rocksample`. The flagged
    copies are the states entered by sampling a bad rock: ``s<x><y><bits>@sampled_bad`` for a
    rock cell ``(x, y)`` and configurations with that rock bad (sampling leaves it bad). The
    model has ``n * n * 2**k + 1 + k * 2**(k-1)`` states (3649 for (5, 7)). Raises
    :class:`toolkit.errors.ModelError` naming the parameter.
    """
    n = check_int("n", n, 1)
    k = check_int("k", k, 1, n * n)
    if rock_positions is None and (n, k) not in PRESETS:
        raise ModelError(f"rock_positions: RockSample({n}, {k}) has no preset; pass "
                         "rock_positions=[(x, y), ...]")
    rocks = PRESETS[(n, k)][0] if rock_positions is None else tuple(rock_positions)
    base = rocksample(n, k, rock_positions=rocks, discount=discount,
                      half_efficiency_distance=half_efficiency_distance)
    x, y, conf = _rocksample_coordinates(n, k)
    rock_at = np.full((n, n), -1, dtype=np.int64)
    for i, (rx, ry) in enumerate(rocks):
        rock_at[int(rx), int(ry)] = i
    here = rock_at[x, y]
    bad = (here >= 0) & (((conf >> np.maximum(k - 1 - here, 0)) & 1) == 0)
    mask = np.concatenate([bad, [False]])  # the terminal state st
    flagged = flag_actions(base, {"as": mask}, region="sampled_bad",
                           name=f"RockSample_{n}_{k}_safe")
    return with_regions(flagged, {"exit": ["st"]})


def _rocksample_coordinates(n: int, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robot ``x``, ``y`` and rock configuration of RockSample's live states, in state order."""
    s = np.arange(n * n * 2**k)
    cell = s // 2**k
    return cell // n, cell % n, s % 2**k


def _rocksample_shape(model: POMDP) -> tuple[int, int]:
    """``(n, k)`` of a model made by :func:`rocksample_safe` (refusing other models)."""
    k = model.n_actions - 5
    n_orig = model.n_states - len(model.regions.get("sampled_bad", ()))
    n = round(((n_orig - 1) / 2**k) ** 0.5) if k >= 1 else 0
    if (k < 1 or "exit" not in model.regions or n * n * 2**k + 1 != n_orig
            or model.actions[-1] != "as" or model.states[n_orig - 1] != "st"):
        raise ModelError(f"model {model.name!r} was not made by rocksample_safe")
    return n, k


def rocksample_safe_reference(model: POMDP, min_efficiency: float = 0.5) -> BeliefPolicy:
    """Check rocks until ``P(good) > 0.9`` or ``< 0.1``, sample the confident-good ones, exit.

    At the robot's (most likely) cell, in this order: in ``st``, any action (``ame``); on a rock
    with ``P(good) > 0.9``, sample; if some rock is undecided (``0.1 <= P(good) <= 0.9``) and
    the sensor's efficiency towards one of them is at least ``min_efficiency``, check the
    undecided rock seen best; otherwise walk (x first, then y) to the nearest confident-good
    rock, else to the nearest undecided rock, else east to the exit. Sampling therefore
    happens only with ``P(sampled_bad) = 1 - P(good) < 0.1``. The sensor efficiencies are read
    from the model's ``Z``. Vectorised (``batch``) over beliefs.
    """
    n, k = _rocksample_shape(model)
    n_conf = 2**k
    eff_min = check_probability("min_efficiency", min_efficiency)
    origin = original_states(model, "sampled_bad")
    live = n * n * n_conf
    bits = ((np.arange(n_conf)[:, None] >> (k - 1 - np.arange(k))) & 1).astype(float)
    all_good = np.arange(n * n) * n_conf + n_conf - 1
    efficiency = 2.0 * model.Z[4 : 4 + k, all_good, 0] - 1.0  # (k, cells)
    rock_cell = np.argmax(efficiency, axis=1)  # efficiency 1 at distance 0
    rock_at = np.full(n * n, -1, dtype=np.int64)
    rock_at[rock_cell] = np.arange(k)
    cx, cy = np.arange(n * n) // n, np.arange(n * n) % n
    dist = np.abs(cx[:, None] - cx[rock_cell]) + np.abs(cy[:, None] - cy[rock_cell])
    # first move (x, then y) from each cell towards each rock: amn ame ams amw = 0 1 2 3
    dx, dy = cx[rock_cell][None, :] - cx[:, None], cy[rock_cell][None, :] - cy[:, None]
    toward = np.where(dx > 0, 1, np.where(dx < 0, 3, np.where(dy > 0, 0, 2)))

    def batch(B: np.ndarray) -> np.ndarray:
        B0 = fold_beliefs(B, origin)
        done = B0[:, live] > 0.5
        mass = B0[:, :live].reshape(len(B0), n * n, n_conf)
        cell = np.argmax(mass.sum(axis=2), axis=1)
        p_good = mass.sum(axis=1) @ bits / np.maximum(mass.sum(axis=(1, 2)), 1e-300)[:, None]
        rows = np.arange(len(B0))
        good = p_good > CONFIDENCE
        undecided = (p_good >= 1.0 - CONFIDENCE) & ~good
        here = rock_at[cell]
        sample = (here >= 0) & good[rows, np.maximum(here, 0)]
        seen = np.where(undecided, efficiency[:, cell].T, -1.0)
        check = seen.max(axis=1) >= eff_min
        far = np.where(good, dist[cell], np.inf)
        far = np.where(good.any(axis=1)[:, None], far, np.where(undecided, dist[cell], np.inf))
        walk = np.where(np.isfinite(far).any(axis=1),
                        toward[cell, np.argmin(far, axis=1)], 1)  # else east, to the exit
        act = np.where(check, 4 + np.argmax(seen, axis=1), walk)
        return np.where(done, 1, np.where(sample, 4 + k, act)).astype(np.int64)

    return BeliefPolicy(lambda b: int(batch(b)[0]), batch, name="rocksample-safe reference")


# -- Tag ----------------------------------------------------------------------------------------


def tag_safe(discount: float = 0.95, *, away_prob: float = 0.8) -> POMDP:
    """Tag with missed tags flagged: ``Catch`` while the opponent is elsewhere is a violation.

    The flagged copies ``r<i>_o<j>@missed`` (``j != i``) are the states after such a
    ``Catch`` (nothing moves on a miss). Regions: Tag's ``tagged`` and ``missed``. 1682
    states. Arguments as for :func:`toolkit.domains.tag.tag`; errors name the parameter.
    """
    check_discount(discount)
    base = tag(discount, away_prob=away_prob)
    n = len(tag_cells())
    robot, opp = np.repeat(np.arange(n), n + 1), np.tile(np.arange(n + 1), n)
    miss = (opp < n) & (opp != robot)
    return flag_actions(base, {"Catch": miss}, region="missed", name="tag-safe")


def _tag_paths() -> tuple[np.ndarray, np.ndarray]:
    """``dist[r, t]``, the length of a shortest path on Tag's map from cell ``r`` to cell ``t``,
    and ``move[r, t]``, its first move (0..3: North South East West, the first such move in
    that order)."""
    cells = tag_cells()
    where = {c: i for i, c in enumerate(cells)}
    n = len(cells)
    nb = np.array([[where.get((x + dx, y + dy), i) for i, (x, y) in enumerate(cells)]
                   for dx, dy in TAG_MOVES])
    dist = np.full((n, n), n, dtype=np.int64)
    np.fill_diagonal(dist, 0)
    for _ in range(n):  # Bellman-Ford sweeps on unit edges
        dist = np.minimum(dist, 1 + dist[nb].min(axis=0))
    return dist, np.argmin(dist[nb], axis=0)  # dist[nb][d, r, t]: to t after move d from r


def tag_safe_reference(model: POMDP, nearness: float = 0.7) -> BeliefPolicy:
    """Chase the opponent's likeliest nearby cell; ``Catch`` only when ``P(same cell) > 0.9``.

    In order: tagged (``P(tagged) > 0.5``): ``Catch`` (reward 0, nothing moves); ``P(robot and
    opponent in one cell) > 0.9``: ``Catch``, so ``P(missed) < 0.1`` afterwards and ``P(tagged)
    > 0.9``; otherwise the first move of a shortest path from the robot's most likely cell
    ``r`` to the cell ``c != r`` that maximises ``P(opponent in c) * nearness ** dist(r, c)``.
    (Chasing the plain most likely cell, ``nearness = 1``, oscillates between far cells and
    tags only about 70 % of runs within 200 steps.) Vectorised over beliefs.
    """
    if check_probability("nearness", nearness) <= 0.0:
        raise ModelError(f"nearness = {nearness!r}: must lie in (0, 1]")
    if "missed" not in model.regions or "tagged" not in model.regions:
        raise ModelError(f"model {model.name!r} was not made by tag_safe")
    origin = original_states(model, "missed")
    n = len(tag_cells())
    if model.n_states - len(model.region("missed")) != n * (n + 1):
        raise ModelError(f"model {model.name!r} was not made by tag_safe")
    robot, opp = np.repeat(np.arange(n), n + 1), np.tile(np.arange(n + 1), n)
    on_robot, on_opp = np.eye(n)[robot], np.eye(n + 1)[opp]  # (S, cells), (S, cells + 1)
    same = (robot == opp).astype(float)
    dist, first_move = _tag_paths()
    weight = nearness ** dist.astype(float)

    def batch(B: np.ndarray) -> np.ndarray:
        B0 = fold_beliefs(B, origin)
        r = np.argmax(B0 @ on_robot, axis=1)
        po = B0 @ on_opp
        tagged, p_same = po[:, n], B0 @ same
        chase = po[:, :n] * weight[r]
        chase[np.arange(len(r)), r] = -1.0
        move = first_move[r, np.argmax(chase, axis=1)]
        return np.where((tagged > 0.5) | (p_same > CONFIDENCE), 4, move).astype(np.int64)

    return BeliefPolicy(lambda b: int(batch(b)[0]), batch, name="tag-safe reference")


__all__ = [
    "ROCKSAMPLE_SAFE_FORMULA",
    "TAG_SAFE_FORMULA",
    "rocksample_safe",
    "rocksample_safe_reference",
    "tag_safe",
    "tag_safe_reference",
]
