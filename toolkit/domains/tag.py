"""Tag (Pineau, Gordon & Thrun, 2003), as in the classic ``tag-avoid.pomdp`` / ``TagAvoid.pomdp``.

Source: J. Pineau, G. Gordon and S. Thrun, "Point-based value iteration: an anytime algorithm
for POMDPs", IJCAI 2003; the rules below are those of the widely distributed file
``tag-avoid.pomdp`` (pomdp.org, PAYNT, SARSOP's ``examples/POMDP/TagAvoid.pomdp``), which
:func:`tag` reproduces exactly, state for state, with its default arguments.

The map has 29 cells, numbered row by row from the bottom (``x`` grows to the east, ``y`` to
the north)::

    y=4                 26 27 28
    y=3                 23 24 25
    y=2                 20 21 22
    y=1  10 11 12 13 14 15 16 17 18 19
    y=0   0  1  2  3  4  5  6  7  8  9
    x=    0  1  2  3  4  5  6  7  8  9

States are (robot cell, opponent cell or *tagged*): ``29 x 30 = 870`` states, in the order
``r<i>_o<j>`` for ``j = 0..28`` then ``r<i>_tagged``, robot-major (state index
``30 * i + j``, with ``j = 29`` for *tagged*). Rules:

* ``North South East West`` move the robot one cell, deterministically; a move into a wall
  leaves it in place. Each costs ``step_cost`` (-1).
* While the robot moves, the opponent moves away from the robot's (pre-move) position: along
  each axis on which they differ it steps away with probability ``away_prob / 2`` (0.4);
  along an axis on which they agree it steps either way with probability ``away_prob / 4``
  (0.2) each; otherwise (``1 - away_prob``, 0.2) it stays. A step into a wall leaves it where
  it is.
* ``Catch`` in the opponent's cell tags it (``tag_reward``, +10) and moves to ``r<i>_tagged``;
  elsewhere it costs ``tag_penalty`` (-10) and nothing moves (not even the opponent).
* The tagged states are absorbing: every action leaves the robot in place; moves still cost
  ``step_cost`` and ``Catch`` gives 0.
* Observations ``o0 .. o28`` give the robot's cell exactly; ``yes`` is observed instead when
  a move ends with the opponent in the robot's cell. A tagged state shows the robot's cell,
  and so does every state after ``Catch`` (a ``Catch`` that ends untagged has missed, so this
  only matters for ``Z`` entries that cannot be reached).
* The initial belief is uniform over the 841 untagged states.

Differences from the file and from the paper:

* The paper ends the episode on a successful tag; the file (and this generator) make the
  tagged states absorbing instead.
* The file's start probabilities are printed as ``0.00118906`` (1/841 to 8 decimals).
* In 4 of the 841 (robot, opponent) pairs the file's opponent moves break the rule above, in
  the same way for all four move actions, so :func:`tag` does not copy them (16 rows of T):
  robot 19 / opponent 19 (file: stay 1/2, cells 9 and 18 1/4 each), robot 27 / opponent 27
  (file: stay 1/2, cells 24, 26, 28 1/6 each), robot 27 / opponent 24 (file: stay 0.4, cell
  21 only 0.2) and robot 25 / opponent 23 (file: the 0.2 for stepping north to 26 goes to 25,
  two cells east, instead). No consistent rule reproduces these and the other 837 pairs.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from toolkit.domains._common import check_discount, check_probability, check_real
from toolkit.model import POMDP

#: Rows of the Tag map, bottom first: (y, first x, last x) of each row of open cells.
MAP_ROWS: tuple[tuple[int, int, int], ...] = ((0, 0, 9), (1, 0, 9), (2, 5, 7), (3, 5, 7), (4, 5, 7))

ACTIONS = ("North", "South", "East", "West", "Catch")
#: (dx, dy) of North, South, East, West.
MOVES = ((0, 1), (0, -1), (1, 0), (-1, 0))


def tag_cells() -> list[tuple[int, int]]:
    """The ``(x, y)`` coordinates of the 29 cells, in cell-number order."""
    return [(x, y) for y, x0, x1 in MAP_ROWS for x in range(x0, x1 + 1)]


def tag(
    discount: float = 0.95,
    *,
    away_prob: float = 0.8,
    step_cost: float = -1.0,
    tag_reward: float = 10.0,
    tag_penalty: float = -10.0,
) -> POMDP:
    """The Tag POMDP (870 states, 5 actions, 30 observations); rules in the module docstring.

    ``away_prob`` is the probability that the opponent tries to move away from the robot on a
    move step (0.8). Raises :class:`toolkit.errors.ModelError` for a discount outside
    ``(0, 1]``, an ``away_prob`` outside ``[0, 1]`` or non-finite rewards. The state region
    ``"tagged"`` holds the 29 tagged states.
    """
    gamma = check_discount(discount)
    p_away = check_probability("away_prob", away_prob)
    r_step = check_real("step_cost", step_cost)
    r_tag = check_real("tag_reward", tag_reward)
    r_miss = check_real("tag_penalty", tag_penalty)

    cells = tag_cells()
    n = len(cells)  # 29; opponent index n stands for "tagged"
    n_states = n * (n + 1)
    neighbour = _neighbours(cells)
    T = _transitions(n, neighbour, _opponent_moves(np.array(cells), neighbour, p_away))
    Z = _observations(n)

    robot, opp = _robot_and_opponent(n)
    R = np.full((len(ACTIONS), n_states), r_step)
    R[4] = np.where(opp == n, 0.0, np.where(robot == opp, r_tag, r_miss))
    p0 = np.where(opp == n, 0.0, 1.0 / (n * n))

    states = [f"r{r}_o{o}" if o < n else f"r{r}_tagged" for r in range(n) for o in range(n + 1)]
    observations = [f"o{i}" for i in range(n)] + ["yes"]
    return POMDP.create(states, ACTIONS, observations, T, Z, R, gamma, p0,
                        regions={"tagged": _index(n, np.arange(n), np.full(n, n)).tolist()},
                        name="tag", storage="sparse")


def _index(n: int, r: np.ndarray, o: np.ndarray) -> np.ndarray:
    """State indices of (robot cell, opponent value) pairs; opponent value ``n``: tagged."""
    return r * (n + 1) + o


def _robot_and_opponent(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The robot cell and the opponent value of every state, in state order."""
    return np.repeat(np.arange(n), n + 1), np.tile(np.arange(n + 1), n)


def _neighbours(cells: list[tuple[int, int]]) -> np.ndarray:
    """``neighbour[d, i]``: the cell reached from ``i`` by move ``d`` (``i`` itself if
    blocked)."""
    where = {c: i for i, c in enumerate(cells)}
    return np.array(
        [[where.get((x + dx, y + dy), i) for i, (x, y) in enumerate(cells)] for dx, dy in MOVES]
    )


def _opponent_moves(xy: np.ndarray, neighbour: np.ndarray, p_away: float) -> np.ndarray:
    """``opponent[r, o, o']``: the opponent's move from ``o`` while the robot (at ``r``)
    moves: away from it along each axis (``p_away / 2``; ``p_away / 4`` either way along an
    axis where they agree), else it stays."""
    n = xy.shape[0]
    opponent = np.zeros((n, n, n))
    ri, oi = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    opponent[ri, oi, oi] += 1.0 - p_away
    for axis, (plus, minus) in enumerate(((2, 3), (0, 1))):  # x: East/West, y: North/South
        diff = xy[oi, axis] - xy[ri, axis]
        for d, sign in ((plus, 1), (minus, -1)):
            prob = np.where(diff * sign > 0, p_away / 2, np.where(diff == 0, p_away / 4, 0.0))
            np.add.at(opponent, (ri, oi, neighbour[d][oi]), prob)
    return opponent


def _transitions(n: int, neighbour: np.ndarray, opponent: np.ndarray) -> list[sp.csr_array]:
    """``T[a]``: the four moves (robot by ``neighbour``, opponent by ``opponent``), then
    ``Catch`` (tags in the opponent's cell, nothing moves elsewhere); tagged states absorb."""
    n_states = n * (n + 1)
    ri, oi = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    live_r, live_o = ri.ravel(), oi.ravel()
    live = _index(n, live_r, live_o)
    tag_states = _index(n, np.arange(n), np.full(n, n))
    T = []
    for d in range(4):
        rows = np.repeat(live, n)
        cols = _index(n, np.repeat(neighbour[d][live_r], n), np.tile(np.arange(n), n * n))
        vals = opponent.reshape(-1)
        keep = vals > 0
        rows = np.concatenate([rows[keep], tag_states])
        cols = np.concatenate([cols[keep], tag_states])
        vals = np.concatenate([vals[keep], np.ones(n)])
        T.append(sp.csr_array((vals, (rows, cols)), shape=(n_states, n_states)))
    caught = live_r == live_o
    catch_to = np.where(caught, _index(n, live_r, np.full_like(live_r, n)), live)
    rows = np.concatenate([live, tag_states])
    cols = np.concatenate([catch_to, tag_states])
    T.append(sp.csr_array((np.ones(n_states), (rows, cols)), shape=(n_states, n_states)))
    return T


def _observations(n: int) -> np.ndarray:
    """``Z[a, s', o]``: the robot's cell, or ``yes`` (index ``n``) where a move ends in the
    opponent's cell."""
    robot, opp = _robot_and_opponent(n)
    n_states = robot.size
    Z = np.zeros((len(ACTIONS), n_states, n + 1))
    Z[:, np.arange(n_states), robot] = 1.0
    together = np.flatnonzero(robot == opp)
    Z[:4, together, robot[together]] = 0.0
    Z[:4, together, n] = 1.0
    return Z
