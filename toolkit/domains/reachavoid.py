"""A slippery reach-avoid grid with poor observations (the POMDP synthesis benchmarks' kind).

Source: the "obstacles" / "avoid" family of benchmarks for finite-state controller synthesis
(PAYNT: Andriushchenko, Češka, Junges, Katoen & Stupinský, CAV 2021; the grid POMDPs of
Norman, Parker & Zou, 2017): a robot on an ``n x n`` grid must reach a goal cell without
falling into an obstacle, knowing little more than whether it is touching a wall. Under
:data:`REACHAVOID_FORMULA`, ``!(P(bad) > 0.5) U (P(goal) > 0.5)``, the satisfaction
probability of a policy is that of reaching the goal before an obstacle (both are read exactly).

Layout: cells ``(x, y)``, ``x = 0 .. n-1`` growing east, ``y`` growing north; state
``c<x>_<y>`` (index ``y * n + x``). The default 11 x 11 grid (121 states)::

    y=10  .  .  .  .  .  G  .  .  .  .  .     G goal (n // 2, n - 1)
    ...                                        X obstacles: the row y = n // 2 from x = 2
    y=5   .  .  X  X  X  .  X  X  X  .  .        to n - 3, with a one-cell gap at x = n // 2
    ...                                        S start cells: uniform over
    y=0   .  .  .  .  S  S  S  .  .  .  .        (n // 2 - 1 .. n // 2 + 1, 0)
         x=0 1  2  3  4  5  6  7  8  9  10

The short way leads through the gap, between two obstacles; the safe way goes round the ends
of the barrier along a side wall (twice as long).

Dynamics: actions ``north south east west``. With probability ``1 - slip`` the robot goes
where the action says (a move into the boundary leaves it in place); with probability ``slip``
it moves to a uniformly chosen neighbouring cell (4-neighbourhood, inside the grid) of its
current cell. Obstacle cells (region ``bad``) and the goal cell (region ``goal``) are
absorbing.

Sensing (deterministic, on arrival): in an obstacle ``bad``, in the goal ``goal``; elsewhere
which of the four sides of the cell are the grid's boundary: ``walls-none`` in the interior,
``walls-S`` on the south edge, ``walls-SW`` in the south-west corner, ... (letters in the order
N E S W; only patterns that occur are observations: 9 for ``n >= 3``, so 11 observations).
Obstacles are not sensed from next door.

Rewards: ``step_cost`` (-1) a step outside the absorbing cells, plus ``goal_reward`` (50,
times the probability of arriving) for the step that enters the goal; 0 in absorbing cells.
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

REACHAVOID_FORMULA = "!(P(bad) > 0.5) U (P(goal) > 0.5)"

ACTIONS = ("north", "south", "east", "west")
#: (dx, dy) of each action.
MOVES = ((0, 1), (0, -1), (1, 0), (-1, 0))
#: Largest side; T is sparse, Z dense (n * n x at most 18).
MAX_SIDE = 100

CellsArg = Cell | Iterable[Cell] | None


def reachavoid(
    n: int = 11,
    obstacles: CellsArg = None,
    goal: Cell | None = None,
    start: CellsArg = None,
    slip: float = 0.15,
    discount: float = 0.95,
    *,
    step_cost: float = -1.0,
    goal_reward: float = 50.0,
    name: str = "reachavoid",
) -> POMDP:
    """The ``n x n`` reach-avoid grid (layout and rules in the module docstring).

    ``obstacles`` (cells), ``goal`` (one cell) and ``start`` (cells; ``p0`` is uniform over
    them) default to the layout of the module docstring, scaled with ``n``. The model has
    ``n * n`` states, 4 actions and at most 18 observations (11 for ``n >= 3``); regions
    ``bad``, ``goal`` and ``start``.

    Raises :class:`toolkit.errors.ModelError` naming the parameter for: ``n`` below 2 or above
    ``MAX_SIDE``, cells outside the grid or listed twice, a goal or start cell that is an
    obstacle, a start cell that is the goal, no start cell, ``slip`` outside ``[0, 1]``, a
    discount outside ``(0, 1]`` or non-finite rewards.
    """
    n = check_int("n", n, 2, MAX_SIDE)
    bad, gl, st = _layout(n, obstacles, goal, start)
    p_slip = check_probability("slip", slip)
    gamma = check_discount(discount)
    r_step = check_real("step_cost", step_cost)
    r_goal = check_real("goal_reward", goal_reward)

    cells = n * n
    absorbing = np.zeros(cells, dtype=bool)
    absorbing[bad] = True
    absorbing[gl] = True
    T = _transitions(n, p_slip, absorbing)
    Z, observations = _observations(n, bad, gl)
    R = np.where(absorbing, 0.0, r_step)[None, :] + r_goal * np.stack(
        [np.asarray(Ta[:, [gl]].sum(axis=1)).ravel() * ~absorbing for Ta in T])
    p0 = np.zeros(cells)
    p0[st] = 1.0 / len(st)

    idx = np.arange(cells)
    states = [f"c{x}_{y}" for x, y in zip(idx % n, idx // n, strict=True)]
    regions = {"bad": bad.tolist(), "goal": [gl], "start": st.tolist()}
    return POMDP.create(states, ACTIONS, observations, T, Z, R, gamma, p0, regions=regions,
                        name=name, storage="sparse")


def _layout(n: int, obstacles: CellsArg, goal: Cell | None,
            start: CellsArg) -> tuple[np.ndarray, int, np.ndarray]:
    """Checked obstacle, goal and start cells as state indices (defaults of the docstring)."""
    mid = n // 2
    if obstacles is None:
        obstacles = [(x, mid) for x in range(2, n - 2) if x != mid]
    if goal is None:
        goal = (mid, n - 1)
    if start is None:
        start = [(x, 0) for x in (mid - 1, mid, mid + 1) if 0 <= x < n]
    ob = check_cells("obstacles", obstacles, n, n)
    (gl,) = check_cells("goal", [goal], n, n)
    st = check_cells("start", start, n, n)
    if gl in ob:
        raise ModelError(f"goal = {gl}: the goal cell is an obstacle")
    if not st:
        raise ModelError("start: at least one start cell is needed")
    for c in st:
        if c in ob or c == gl:
            raise ModelError(f"start: cell {c} is an obstacle or the goal")
    flat = lambda cs: np.array([y * n + x for x, y in cs], dtype=np.int64)  # noqa: E731
    return flat(ob), int(flat([gl])[0]), flat(st)


def _neighbours(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``target[a, s]``: the cell reached by move ``a`` (``s`` itself at the boundary) and
    ``inside[a, s]``: whether that move stays inside the grid."""
    return grid_moves(n, n, MOVES)


def _transitions(n: int, p_slip: float, absorbing: np.ndarray) -> list[sp.csr_array]:
    """``T[a]``: the intended move with probability ``1 - p_slip``, else a uniformly chosen
    neighbour; absorbing cells keep the robot."""
    cells = n * n
    idx = np.arange(cells)
    target, inside = _neighbours(n)
    deg = inside.sum(axis=0)
    rows = np.concatenate([idx[inside[d]] for d in range(4)])
    cols = np.concatenate([target[d][inside[d]] for d in range(4)])
    spread = sp.csr_array((1.0 / deg[rows], (rows, cols)), shape=(cells, cells))
    keep, trap = sp.diags_array((~absorbing).astype(float)), sp.diags_array(absorbing * 1.0)
    T = []
    for a in range(4):
        intended = sp.csr_array((np.ones(cells), (idx, target[a])), shape=(cells, cells))
        Ta = sp.csr_array(keep @ ((1.0 - p_slip) * intended + p_slip * spread) + trap)
        Ta.eliminate_zeros()
        T.append(Ta)
    return T


def _observations(n: int, bad: np.ndarray, goal: int) -> tuple[np.ndarray, list[str]]:
    """``Z`` (action-independent, ``(S, O)``: the wall pattern of each cell, ``bad`` or
    ``goal``) and the observation names: the patterns that occur outside the absorbing cells, then
    ``bad`` and ``goal``."""
    _, inside = _neighbours(n)
    bits = np.array([8, 2, 4, 1])  # of the moves north south east west: N=8 E=4 S=2 W=1
    pattern = ((~inside) * bits[:, None]).sum(axis=0)
    live = np.ones(n * n, dtype=bool)
    live[bad] = False
    live[goal] = False
    used = np.unique(pattern[live])
    letters = [(8, "N"), (4, "E"), (2, "S"), (1, "W")]
    names = ["walls-" + ("".join(c for bit, c in letters if p & bit) or "none") for p in used]
    obs = np.searchsorted(used, pattern)
    obs[bad] = len(used)
    obs[goal] = len(used) + 1
    Z = np.zeros((n * n, len(used) + 2))
    Z[np.arange(n * n), obs] = 1.0
    return Z, [*names, "bad", "goal"]


def reach_avoid_values(model: POMDP, reach_discount: float = 0.999, *, tol: float = 1e-12,
                       max_iterations: int = 100_000) -> np.ndarray:
    """``Q[a, s]``: the fully observable MDP's best ``E[reach_discount ** t ; goal reached at
    t before bad]`` after action ``a`` in ``s`` (value iteration; 1 in ``goal``, 0 in
    ``bad``). ``reach_discount < 1`` breaks ties between safe routes in favour of short ones."""
    rho = check_probability("reach_discount", reach_discount)
    goal, bad = list(model.region("goal")), list(model.region("bad"))
    V = np.zeros(model.n_states)
    V[goal] = 1.0
    Q = np.zeros((model.n_actions, model.n_states))
    for _ in range(max_iterations):
        Q = rho * np.stack([np.asarray(Ta @ V) for Ta in model.T])
        new = Q.max(axis=0)
        new[goal], new[bad] = 1.0, 0.0
        if np.max(np.abs(new - V)) <= tol:
            break
        V = new
    return Q


def reachavoid_reference(model: POMDP, reach_discount: float = 0.999) -> BeliefPolicy:
    """QMDP on the reach-avoid MDP: at belief ``b``, the action maximising ``b . Q[a]`` with
    ``Q`` of :func:`reach_avoid_values` (ties to the first action). It goes round the barrier
    of the default layout along a side wall, where the boundary keeps it localised."""
    if "goal" not in model.regions or "bad" not in model.regions:
        raise ModelError(f"model {model.name!r} has no regions 'goal' and 'bad'")
    Qt = reach_avoid_values(model, reach_discount).T.copy()

    def batch(B: np.ndarray) -> np.ndarray:
        return np.argmax(np.atleast_2d(B) @ Qt, axis=1).astype(np.int64)

    return BeliefPolicy(lambda b: int(batch(b)[0]), batch, name="reachavoid reference (QMDP)")
