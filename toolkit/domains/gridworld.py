"""A noisy grid world with hazard and goal regions, for iLTL (belief-LTL) constraints.

Source: the textbook robot-navigation grid (Russell & Norvig's 4x3 world; Cassandra, Kaelbling
& Littman, 1994, "Acting optimally in partially observable stochastic domains", for grid
navigation with noisy position sensing), in the setting of the iLTL paper: the specification asks to
keep the believed probability of the ``hazard`` region low and to drive the believed
probability of the ``goal`` region high; both are named regions of the model.

Layout: cells ``(x, y)`` with ``x = 0 .. width-1`` growing to the east and ``y = 0 ..
height-1`` growing to the north. State ``c<x>_<y>`` (index ``y * width + x``, row by row from
the bottom-left); observation ``o<x>_<y>`` (a position reading). The default 4 x 4 world::

    y=3   L  .  .  G        S start (0, 0), p0 concentrated there
    y=2   .  H  .  .        H hazard (1, 2)
    y=1   .  .  .  .        G goal (3, 3)
    y=0   S  .  .  L        L landmarks (0, 3) and (3, 0): exact position readings
         x=0 1  2  3

Dynamics: actions ``north south east west stay``. With probability ``1 - slip`` the robot
goes where the action says (bumping into the boundary leaves it in place); with probability
``slip`` it slips to a neighbouring cell (4-neighbourhood) of its current cell chosen
uniformly. Cells listed in ``absorbing`` keep the robot forever.

Sensing: on arrival in a cell the robot reads its own cell with probability
``sensor_accuracy`` and otherwise a uniformly chosen neighbouring cell; at a landmark the
reading is exact. ``landmarks="all"`` (or :func:`exact_landmark_gridworld`) makes every
reading exact, so that every belief after the first observation is a point mass and the set
of reachable beliefs is finite (``p0`` plus the ``width * height`` point masses).

Rewards (action-independent, the paper's ``r(s)``): every step costs ``step_cost``, plus
``goal_reward`` in a goal cell and ``hazard_penalty`` in a hazard cell.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, Literal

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

ACTIONS = ("north", "south", "east", "west", "stay")
#: (dx, dy) of each action.
MOVES = ((0, 1), (0, -1), (1, 0), (-1, 0), (0, 0))

#: Largest grid (cells); Z is stored densely as 5 x cells x cells.
MAX_CELLS = 1600

CellsArg = Cell | Iterable[Cell] | None


def gridworld(
    width: int = 4,
    height: int = 4,
    hazard: CellsArg = ((1, 2),),
    goal: CellsArg = ((3, 3),),
    landmarks: CellsArg | Literal["all"] = ((0, 3), (3, 0)),
    start: CellsArg = ((0, 0),),
    slip: float = 0.1,
    sensor_accuracy: float = 0.8,
    discount: float = 0.95,
    *,
    step_cost: float = -1.0,
    goal_reward: float = 10.0,
    hazard_penalty: float = -10.0,
    absorbing: CellsArg = (),
    name: str = "gridworld",
) -> POMDP:
    """A ``width x height`` grid-world POMDP (layout and rules in the module docstring).

    ``hazard``, ``goal``, ``landmarks``, ``start`` and ``absorbing`` are one ``(x, y)`` cell or
    a list of cells; ``landmarks="all"`` makes every cell a landmark. ``p0`` is uniform over
    the ``start`` cells. The regions ``"hazard"``, ``"goal"`` and ``"start"`` are named in
    ``model.regions``.

    Raises :class:`toolkit.errors.ModelError` naming the parameter for: sizes below 1 or above
    ``MAX_CELLS`` cells, cells outside the grid or listed twice, a cell both hazard and goal, no
    start cell, ``slip`` or ``sensor_accuracy`` outside ``[0, 1]``, a discount outside
    ``(0, 1]`` or non-finite rewards.
    """
    w = check_int("width", width, 1)
    h = check_int("height", height, 1)
    n = w * h
    if n > MAX_CELLS:
        raise ModelError(f"width x height = {w} x {h} = {n} cells: at most {MAX_CELLS} allowed")
    hz, gl, lm, st, ab = _check_regions(w, h, hazard, goal, landmarks, start, absorbing)
    p_slip = check_probability("slip", slip)
    acc = check_probability("sensor_accuracy", sensor_accuracy)
    gamma = check_discount(discount)
    r_step = check_real("step_cost", step_cost)
    r_goal = check_real("goal_reward", goal_reward)
    r_hazard = check_real("hazard_penalty", hazard_penalty)

    spread = _neighbour_spread(w, h)
    T = _transitions(w, h, spread, p_slip, _flat(ab, w))
    Z = _readings(spread, acc, _flat(lm, w))
    R = np.full(n, r_step)
    R[_flat(hz, w)] += r_hazard
    R[_flat(gl, w)] += r_goal
    p0 = np.zeros(n)
    p0[_flat(st, w)] = 1.0 / len(st)

    idx = np.arange(n)
    x, y = idx % w, idx // w
    states = [f"c{cx}_{cy}" for cx, cy in zip(x, y, strict=True)]
    observations = [f"o{cx}_{cy}" for cx, cy in zip(x, y, strict=True)]
    regions = {"hazard": _flat(hz, w).tolist(), "goal": _flat(gl, w).tolist(),
               "start": _flat(st, w).tolist()}
    return POMDP.create(states, ACTIONS, observations, T, Z, R, gamma, p0, regions=regions,
                        name=name)


def _check_regions(
    w: int, h: int, hazard: CellsArg, goal: CellsArg, landmarks: CellsArg | Literal["all"],
    start: CellsArg, absorbing: CellsArg,
) -> tuple[tuple[Cell, ...], ...]:
    """The checked cells ``(hazard, goal, landmarks, start, absorbing)`` of :func:`gridworld`."""
    hz = check_cells("hazard", hazard, w, h)
    gl = check_cells("goal", goal, w, h)
    both = sorted(set(hz) & set(gl))
    if both:
        raise ModelError(f"cell {both[0]} is both a hazard and a goal cell")
    if isinstance(landmarks, str):
        if landmarks != "all":
            raise ModelError(f"landmarks must be cells or 'all', got {landmarks!r}")
        lm: tuple[Cell, ...] = tuple((x, y) for y in range(h) for x in range(w))
    else:
        lm = check_cells("landmarks", landmarks, w, h)
    st = check_cells("start", start, w, h)
    if not st:
        raise ModelError("start: at least one start cell is needed")
    ab = check_cells("absorbing", absorbing, w, h)
    return hz, gl, lm, st, ab


def _flat(cells: Iterable[Cell], w: int) -> np.ndarray:
    """State indices of cells in a grid of width ``w``."""
    return np.array([y * w + x for x, y in cells], dtype=np.int64)


def _neighbour_spread(w: int, h: int) -> sp.csr_array:
    """The 4-neighbourhood adjacency, normalised per row (where a slip or a wrong reading goes);
    rows without neighbours (1 x 1) stay put."""
    n = w * h
    idx = np.arange(n)
    target, inside = grid_moves(w, h, MOVES[:4])
    rows = np.concatenate([idx[ok] for ok in inside])
    cols = np.concatenate([t[ok] for t, ok in zip(target, inside, strict=True)])
    deg = np.bincount(rows, minlength=n).astype(float)
    lonely = idx[deg == 0]
    return sp.csr_array(
        (
            np.concatenate([1.0 / deg[rows], np.ones(lonely.size)]),
            (np.concatenate([rows, lonely]), np.concatenate([cols, lonely])),
        ),
        shape=(n, n),
    )


def _transitions(w: int, h: int, spread: sp.csr_array, p_slip: float,
                 absorbing: np.ndarray) -> list[sp.csr_array]:
    """``T[a]`` for each action of :data:`MOVES`: the intended move (blocked at the boundary)
    or, with probability ``p_slip``, a slip to a neighbour; absorbing cells keep the robot."""
    n = w * h
    idx = np.arange(n)
    moving = np.ones(n)
    moving[absorbing] = 0.0
    keep, trap = sp.diags_array(moving), sp.diags_array(1.0 - moving)
    T = []
    for target in grid_moves(w, h, MOVES)[0]:  # blocked moves stay in place
        intended = sp.csr_array((np.ones(n), (idx, target)), shape=(n, n))
        Ta = keep @ ((1.0 - p_slip) * intended + p_slip * spread) + trap
        Ta = sp.csr_array(Ta)
        Ta.eliminate_zeros()
        T.append(Ta)
    return T


def _readings(spread: sp.csr_array, acc: float, exact: np.ndarray) -> np.ndarray:
    """``Z[s', o]``: the own cell with probability ``acc``, otherwise a neighbour uniformly;
    exact at the ``exact`` cells (landmarks)."""
    n = spread.shape[0]
    Z = acc * np.eye(n) + (1.0 - acc) * spread.toarray()
    Z[exact, :] = 0.0
    Z[exact, exact] = 1.0
    return Z


def exact_landmark_gridworld(
    width: int = 4,
    height: int = 4,
    hazard: CellsArg = ((1, 2),),
    goal: CellsArg = ((3, 3),),
    start: CellsArg = ((0, 0),),
    slip: float = 0.1,
    discount: float = 0.95,
    **kwargs: Any,
) -> POMDP:
    """:func:`gridworld` with every cell a landmark: position readings are always exact.

    Every belief after the first observation is then a point mass, so the reachable belief
    set is finite (at most ``p0`` and the ``width * height`` point masses) -- useful for tests
    that enumerate beliefs. Further keyword arguments go to :func:`gridworld`.
    """
    if "landmarks" in kwargs or "sensor_accuracy" in kwargs:
        raise ModelError(
            "exact_landmark_gridworld fixes landmarks='all' and sensor_accuracy=1; "
            "use gridworld for other sensors"
        )
    name = kwargs.pop("name", "exact-landmark-gridworld")
    return gridworld(
        width,
        height,
        hazard,
        goal,
        "all",
        start,
        slip,
        1.0,
        discount,
        name=name,
        **kwargs,
    )


def exits_gridworld(slip: float = 0.1, sensor_accuracy: float = 0.8,
                    discount: float = 0.95) -> POMDP:
    """The demo's grid world: :func:`gridworld` whose hazard and goal end the task.

    The 4x4 grid of :func:`gridworld` (hazard at (1, 2), goal at (3, 3), noisy readings, exact
    readings at the landmarks (0, 3) and (3, 0)), with the hazard and the goal absorbing and
    read exactly: a robot in the hazard stays there, and knows it. Under the paper's formula
    ``F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)`` a policy's satisfaction probability is then
    the probability of reaching the goal rather than the hazard (in the plain
    :func:`gridworld` the robot keeps slipping out of the goal, so no policy keeps
    ``P(goal) > 0.8`` for ever). Beliefs are continuous until absorption.
    """
    return gridworld(
        4, 4, hazard=((1, 2),), goal=((3, 3),),
        landmarks=((0, 3), (3, 0), (1, 2), (3, 3)), slip=slip,
        sensor_accuracy=sensor_accuracy, discount=discount,
        absorbing=((1, 2), (3, 3)), name="gridworld-exits",
    )
