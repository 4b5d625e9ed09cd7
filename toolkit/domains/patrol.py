"""A patrol task: visit the patrol regions in turn, with noisy position sensing, never near a
hazard in belief.

Source: the robot patrol / surveillance tasks of temporal-logic planning (visit ``A`` and ``B``
infinitely often, avoid hazards: Ding, Smith, Belta & Rus, 2014, for POMDPs; Bouton,
Tumova & Kochenderfer, 2020) in the setting of the iLTL paper: the specification
:data:`PATROL_FORMULA`,

    G F (P(A) > 0.9) & G F (P(B) > 0.9) & G (P(hazard) < 0.05)

asks the robot to be confident, again and again, that it is in ``A`` and in ``B``, and never to
give the hazard a belief of 5 % or more (not merely never to enter it).

Layout: cells ``(x, y)``, ``x`` growing east, ``y`` north. The default 6 x 6 floor::

    y=5   A  .  .  .  .  C        A, B, C patrol regions (exact readings)
    y=4   .  .  .  .  .  .        H hazard: two 2 x 2 machines
    y=3   .  H  H  .  H  H        S start cells, p0 uniform over them
    y=2   .  H  H  .  H  H
    y=1   .  .  .  .  .  .
    y=0   S  S  .  .  .  B
         x=0 1  2  3  4  5

States are (cell, schedule): the schedule is the region due next, in the order ``A, B, C,
A, ...`` (``A, B, A, ...`` without ``C``). State ``c<x>_<y>_<R>`` with ``R`` the due region;
index ``phase * width * height + y * width + x``. A step that ends in a cell of the due
region advances the schedule. The schedule is a deterministic function of the path, and the
robot learns it from its exact readings in the regions.

Dynamics: actions ``north south east west scan``. A move succeeds with probability ``1 -
slip`` and otherwise leaves the robot where it was (wheel slip); a move into the boundary
leaves it in place. ``scan`` does not move.

Sensing, one observation per step: ``o<x>_<y>`` for each cell outside the hazard, and
``hazard`` for the hazard cells (29 observations by default). After a move the reading is the
robot's own cell with probability ``sensor_accuracy`` and otherwise a uniformly chosen
neighbouring cell (4-neighbourhood; a hazard neighbour reads ``hazard``), and exact in the
patrol regions. ``scan`` reads the robot's cell exactly.

Rewards: ``step_cost`` (-1) every step, plus ``visit_reward`` (10, times the probability of
arriving) for a step that advances the schedule. So satisfying policies differ in
reward: by the time they spend scanning, by their routes, and by whether they also patrol
``C`` (the formula does not ask for it; the schedule pays only for visits in turn).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import scipy.sparse as sp

from toolkit.domains._common import (
    Cell,
    check_cells,
    check_discount,
    check_int,
    check_probability,
    check_real,
    grid_moves,
)
from toolkit.errors import ModelError
from toolkit.model import POMDP
from toolkit.policy import BeliefPolicy

PATROL_FORMULA = "G F (P(A) > 0.9) & G F (P(B) > 0.9) & G (P(hazard) < 0.05)"

ACTIONS = ("north", "south", "east", "west", "scan")
#: (dx, dy) of each action.
MOVES = ((0, 1), (0, -1), (1, 0), (-1, 0), (0, 0))
#: Largest floor (cells).
MAX_CELLS = 400

CellsArg = Cell | Iterable[Cell] | None

DEFAULT_HAZARD = ((1, 2), (2, 2), (1, 3), (2, 3), (4, 2), (5, 2), (4, 3), (5, 3))


def patrol(
    width: int = 6,
    height: int = 6,
    A: CellsArg = ((0, 5),),
    B: CellsArg = ((5, 0),),
    C: CellsArg = ((5, 5),),
    hazard: CellsArg = DEFAULT_HAZARD,
    start: CellsArg = ((0, 0), (1, 0)),
    slip: float = 0.1,
    sensor_accuracy: float = 0.8,
    discount: float = 0.95,
    *,
    step_cost: float = -1.0,
    visit_reward: float = 10.0,
    name: str = "patrol",
) -> POMDP:
    """The patrol floor (layout and rules in the module docstring).

    ``A``, ``B``, ``C`` (``None`` or empty: no third region), ``hazard`` and ``start`` are one
    ``(x, y)`` cell or a list of cells. The model has ``width * height * k`` states for ``k``
    regions (108 by default), 5 actions, and one observation per cell outside the hazard plus
    ``hazard``; regions ``A``, ``B``, (``C``), ``hazard`` and ``start`` (every schedule phase).

    Raises :class:`toolkit.errors.ModelError` naming the parameter for: sizes below 2 or above
    ``MAX_CELLS`` cells, cells outside the floor or listed twice, regions that overlap each
    other or the hazard, an empty ``A`` or ``B``, no start cell or one in the hazard,
    probabilities outside ``[0, 1]``, a discount outside ``(0, 1]`` or non-finite rewards.
    """
    w, h = check_int("width", width, 2), check_int("height", height, 2)
    if w * h > MAX_CELLS:
        raise ModelError(f"width x height = {w * h} cells: at most {MAX_CELLS} allowed")
    patrols, hz, st = _layout(w, h, A, B, C, hazard, start)
    p_slip = check_probability("slip", slip)
    acc = check_probability("sensor_accuracy", sensor_accuracy)
    gamma = check_discount(discount)
    r_step, r_visit = check_real("step_cost", step_cost), check_real("visit_reward", visit_reward)

    n, k = w * h, len(patrols)
    due = np.zeros((k, n), dtype=bool)  # due[p, c]: arriving in c advances phase p
    for p, cells in enumerate(patrols):
        due[p, cells] = True
    moves = _cell_moves(w, h, p_slip)
    T, R = _schedule(moves, due, r_step, r_visit)
    token, Z_cell = _readings(w, h, acc, hz, np.concatenate(patrols))
    Z = np.tile(Z_cell, (1, k, 1))
    p0 = np.zeros(k * n)
    p0[st] = 1.0 / len(st)

    letters = "ABC"[:k]
    idx = np.arange(n)
    cell_names = [f"c{x}_{y}" for x, y in zip(idx % w, idx // w, strict=True)]
    states = [f"{c}_{letters[p]}" for p in range(k) for c in cell_names]
    every = lambda cells: [p * n + int(c) for p in range(k) for c in cells]  # noqa: E731
    regions = {letters[p]: every(patrols[p]) for p in range(k)}
    regions.update(hazard=every(hz), start=every(st))
    return POMDP.create(states, ACTIONS, token, T, Z, R, gamma, p0, regions=regions,
                        name=name, storage="sparse")


def _layout(w: int, h: int, A: CellsArg, B: CellsArg, C: CellsArg, hazard: CellsArg,
            start: CellsArg) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """The checked patrol regions (A, B[, C]), hazard and start cells as cell indices."""
    flat = lambda cs: np.array([y * w + x for x, y in cs], dtype=np.int64)  # noqa: E731
    regions = {"A": check_cells("A", A, w, h), "B": check_cells("B", B, w, h),
               "C": check_cells("C", C, w, h)}
    hz = check_cells("hazard", hazard, w, h)
    for r in ("A", "B"):
        if not regions[r]:
            raise ModelError(f"{r}: at least one cell is needed")
    seen: dict[Cell, str] = {c: "hazard" for c in hz}
    for r, cells in regions.items():
        for c in cells:
            if c in seen:
                raise ModelError(f"{r}: cell {c} is also in {seen[c]}")
            seen[c] = r
    st = check_cells("start", start, w, h)
    if not st:
        raise ModelError("start: at least one start cell is needed")
    if set(st) & set(hz):
        raise ModelError(f"start: cell {sorted(set(st) & set(hz))[0]} is a hazard cell")
    patrols = [flat(regions[r]) for r in "ABC" if regions[r]]
    return patrols, flat(hz), flat(st)


def _targets(w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    """``target[a, c]``: the cell that action ``a`` aims at from ``c`` (``c`` at the boundary
    and for ``scan``), and ``inside[a, c]``: whether that cell is in the floor."""
    return grid_moves(w, h, MOVES)


def _cell_moves(w: int, h: int, p_slip: float) -> list[sp.csr_array]:
    """The robot's cell under each action: the move with probability ``1 - p_slip``, else
    stay; ``scan`` stays."""
    n = w * h
    idx = np.arange(n)
    target, _ = _targets(w, h)
    stay = sp.eye_array(n, format="csr")
    out = []
    for a in range(len(ACTIONS)):
        go = sp.csr_array((np.ones(n), (idx, target[a])), shape=(n, n))
        m = stay if a == 4 else sp.csr_array((1.0 - p_slip) * go + p_slip * stay)
        m.eliminate_zeros()
        out.append(m)
    return out


def _schedule(moves: list[sp.csr_array], due: np.ndarray, r_step: float,
              r_visit: float) -> tuple[list[sp.csr_array], np.ndarray]:
    """``T[a]`` on (phase, cell) states, phase-major: a step of phase ``p`` that ends in one
    of its due cells moves to phase ``p + 1`` (cyclically); ``R[a]``: the step cost plus the
    visit reward times the probability of such a step."""
    k, n = due.shape
    T, R = [], np.full((len(moves), k * n), r_step)
    for a, m in enumerate(moves):
        blocks: list[list[sp.csr_array | None]] = [[None] * k for _ in range(k)]
        for p in range(k):  # k >= 2, so p + 1 (mod k) is another phase
            blocks[p][p] = sp.csr_array(m @ sp.diags_array((~due[p]).astype(float)))
            arrive = sp.csr_array(m @ sp.diags_array(due[p].astype(float)))
            blocks[p][(p + 1) % k] = arrive
            R[a, p * n:(p + 1) * n] += r_visit * np.asarray(arrive.sum(axis=1)).ravel()
        Ta = sp.csr_array(sp.block_array(blocks, format="csr"))
        Ta.eliminate_zeros()
        T.append(Ta)
    return T, R


def _readings(w: int, h: int, acc: float, hazard: np.ndarray,
              exact: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Observation names and ``Z[a, c, o]`` over cells: after a move, the own cell's token with
    probability ``acc``, else a uniform neighbour's (exact at ``exact`` cells); after
    ``scan``, the own token. Hazard cells share the token ``hazard`` (the last one)."""
    n = w * h
    idx = np.arange(n)
    safe = np.setdiff1d(idx, hazard)
    token = np.full(n, safe.size, dtype=np.int64)
    token[safe] = np.arange(safe.size)
    names = [f"o{c % w}_{c // w}" for c in safe] + ["hazard"]
    own = np.zeros((n, safe.size + 1))
    own[idx, token] = 1.0
    target, inside = _targets(w, h)
    near = np.zeros((n, safe.size + 1))
    for d in range(4):
        np.add.at(near, (idx[inside[d]], token[target[d][inside[d]]]), 1.0)
    near /= near.sum(axis=1, keepdims=True)
    noisy = acc * own + (1.0 - acc) * near
    noisy[exact] = own[exact]
    Z = np.stack([noisy] * 4 + [own])
    return names, Z


def _floor(model: POMDP) -> tuple[int, int, int, np.ndarray, list[np.ndarray]]:
    """``(width, height, phases, hazard cells, due cells of each phase)`` of a patrol model."""
    try:
        parts = [s[1:].split("_") for s in model.states]
        xs, ys = (np.array([int(p[i]) for p in parts]) for i in (0, 1))
        letters = list(dict.fromkeys(p[2] for p in parts))
    except (ValueError, IndexError):
        raise ModelError(f"model {model.name!r} was not made by patrol") from None
    w, h, k = int(xs.max()) + 1, int(ys.max()) + 1, len(letters)
    if model.n_states != w * h * k or model.actions != ACTIONS or "hazard" not in model.regions:
        raise ModelError(f"model {model.name!r} was not made by patrol")
    cells = lambda r: np.unique(np.asarray(model.region(r)) % (w * h))  # noqa: E731
    return w, h, k, cells("hazard"), [cells(r) for r in letters]


def patrol_reference(model: POMDP) -> BeliefPolicy:
    """Scan until the cell is known, then take a step of a shortest hazard-free path to the due
    region.

    If the belief's support holds more than one cell: ``scan`` (an exact reading). Otherwise
    (the cell ``c`` and the schedule are known): the first move, in the order ``north south
    east west``, of a shortest path from ``c`` that avoids the hazard to the region due next.
    A move only ever aims at a cell outside the hazard and a slip leaves the robot in place, so
    the hazard's belief stays 0, and every belief is a point mass or one step from one: the
    belief graph is finite (exact verification gives the exact value). Vectorised.
    """
    w, h, k, hazard, due = _floor(model)
    n = w * h
    target, inside = _targets(w, h)
    blocked = np.zeros(n, dtype=bool)
    blocked[hazard] = True
    usable = inside[:4] & ~blocked[target[:4]]  # (4, n): moves that aim at a free cell
    first = np.full((k, n), 4, dtype=np.int64)
    for p in range(k):
        dist = np.full(n, np.inf)
        dist[due[p]] = 0.0
        for _ in range(n):  # Bellman-Ford sweeps over hazard-free moves
            dist = np.minimum(dist, np.where(usable, 1.0 + dist[target[:4]], np.inf).min(0))
        after = np.where(usable, dist[target[:4]], np.inf)
        first[p] = np.where(np.isfinite(after.min(axis=0)), np.argmin(after, axis=0), 4)

    def batch(B: np.ndarray) -> np.ndarray:
        P = np.atleast_2d(np.asarray(B, dtype=float)).reshape(-1, k, n)
        cell_mass = P.sum(axis=1)
        known = np.count_nonzero(cell_mass > 0, axis=1) == 1
        cell = np.argmax(cell_mass, axis=1)
        phase = np.argmax(P.sum(axis=2), axis=1)
        return np.where(known, first[phase, cell], 4).astype(np.int64)

    return BeliefPolicy(lambda b: int(batch(b)[0]), batch, name="patrol reference")
