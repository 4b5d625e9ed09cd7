"""Localise-then-reach: a drone must become confident where a moving ground agent is before it
enters the goal corner, and then enter it.

The task is the iLTL paper's motivating kind of constraint, "be confident about the hidden
state before acting": the formula (:func:`localise_formula`) is

    ((P(goal) < 0.5) U (max(P(a0), ..., P(a15)) > 0.9)) & F (P(goal) > 0.5)

on a ``width x height`` grid (default 4 x 4, so 16 drone cells x 16 agent cells = 256 states).

Layout: cells ``(x, y)``, index ``y * width + x``, ``x`` growing east and ``y`` north. State
``d<drone>_a<agent>`` (index ``drone * cells + agent``). Actions ``north south east west stay``
move the drone; with probability ``drone_slip`` it stays put instead (default 0: the drone's
cell is known). The ground agent stays with probability ``1 - p_move`` and otherwise moves to a
uniformly chosen 4-neighbour of its cell. The goal cell (default the north-east corner) is
absorbing for the drone: the task ends there (rewards 0), while the agent keeps moving.

Sensing (after each move, of the new state), 6 observations ``none here north south east
west``:

* the agent in the drone's cell: ``here`` with probability ``p_detect``, else ``none``;
* the agent in a neighbouring cell in direction ``d``: ``d`` with probability ``p_adjacent``,
  a false ``here`` with probability ``p_false``, else ``none``;
* the agent further away: a false ``here`` with probability ``p_false``, else ``none``.

Rewards: ``step_cost`` (-1) a step outside the goal, plus ``goal_reward`` (100, times the
probability of arriving) for the step that enters the goal; 0 in the goal. ``p0``: the drone at
``start`` (default the south-west corner), the agent uniform over all cells.

Regions: ``goal`` (the drone in the goal cell) and ``a<k>`` (the agent in cell ``k``) for
``k = 0 .. cells - 1``.

The default (``p_move = 0.2``, ``p_detect = 0.9``, ``p_adjacent = 0.7``, ``p_false = 0.05``) is
the noisy variant: a single ``here`` from a cell the agent was believed in with probability
``1/16`` gives about 0.55, so a policy has to stay and look again (hunt) before it may go.
:func:`hunter_reference` is such a hand-written policy.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from toolkit.domains._common import (
    Cell,
    check_cell,
    check_discount,
    check_int,
    check_probability,
    check_real,
    grid_moves,
)
from toolkit.domains.gridworld import ACTIONS, MOVES  # the drone moves as the grid robot
from toolkit.errors import ModelError
from toolkit.model import POMDP
from toolkit.policy import BeliefPolicy

OBSERVATIONS = ("none", "here", "north", "south", "east", "west")

#: Largest grid (cells); the model has cells^2 states.
MAX_CELLS = 49


def localise_formula(cells: int = 16, threshold: float = 0.9) -> str:
    """The task's iLTL formula for a grid of ``cells`` cells: confident (``max_k P(a_k) >
    threshold``) before the goal, then the goal."""
    props = ", ".join(f"P(a{k})" for k in range(cells))
    return f"((P(goal) < 0.5) U (max({props}) > {threshold})) & F (P(goal) > 0.5)"


def localise(
    width: int = 4,
    height: int = 4,
    p_move: float = 0.2,
    p_detect: float = 0.9,
    p_adjacent: float = 0.7,
    p_false: float = 0.05,
    discount: float = 0.95,
    *,
    goal: Cell | None = None,
    start: Cell = (0, 0),
    drone_slip: float = 0.0,
    step_cost: float = -1.0,
    goal_reward: float = 100.0,
    name: str = "localise",
) -> POMDP:
    """The localise-then-reach POMDP (layout and rules in the module docstring).

    Raises :class:`toolkit.errors.ModelError` naming the parameter for sizes below 1 or above
    :data:`MAX_CELLS` cells, cells outside the grid, the start in the goal, probabilities
    outside ``[0, 1]`` (or ``p_adjacent + p_false > 1``), a bad discount or non-finite rewards.
    """
    w = check_int("width", width, 1)
    h = check_int("height", height, 1)
    n = w * h
    if n > MAX_CELLS:
        raise ModelError(f"width x height = {n} cells: at most {MAX_CELLS} allowed")
    g_cell = check_cell("goal", goal if goal is not None else (w - 1, h - 1), w, h)
    s_cell = check_cell("start", start, w, h)
    if g_cell == s_cell:
        raise ModelError(f"start = {s_cell}: must differ from the goal cell")
    pm, pd, pa, pf, ds = (check_probability(k, v) for k, v in (
        ("p_move", p_move), ("p_detect", p_detect), ("p_adjacent", p_adjacent),
        ("p_false", p_false), ("drone_slip", drone_slip)))
    if pa + pf > 1.0:
        raise ModelError(f"p_adjacent + p_false = {pa + pf}: must be at most 1")
    gamma = check_discount(discount)
    r_step, r_goal = check_real("step_cost", step_cost), check_real("goal_reward", goal_reward)
    gi, si = g_cell[1] * w + g_cell[0], s_cell[1] * w + s_cell[0]
    moves, inside = _moves(w, h)
    T = _transitions(n, gi, moves, _walk(moves, inside, pm), ds)
    Z = _observations(n, moves, inside, pd, pa, pf)
    arrive = np.stack([(1.0 - ds) * (moves[a] == gi) for a in range(len(ACTIONS))])
    R = np.repeat(r_step + r_goal * arrive, n, axis=1)  # (A, drone * n + agent)
    R[:, gi * n:(gi + 1) * n] = 0.0
    p0 = np.zeros(n * n)
    p0[si * n:(si + 1) * n] = 1.0 / n
    states = [f"d{d}_a{g}" for d in range(n) for g in range(n)]
    idx = np.arange(n * n)
    regions: dict[str, Any] = {"goal": idx[idx // n == gi].tolist()}
    regions.update({f"a{k}": idx[idx % n == k].tolist() for k in range(n)})
    return POMDP.create(states, ACTIONS, OBSERVATIONS, T, Z, R, gamma, p0, regions=regions,
                        name=name)


def _moves(w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    """``moves[a, c]``: the cell that action ``a`` leads to from ``c`` (the boundary blocks);
    ``inside[a, c]``: whether that cell is a real neighbour (not blocked)."""
    return grid_moves(w, h, MOVES)


def _walk(moves: np.ndarray, inside: np.ndarray, p_move: float) -> np.ndarray:
    """The agent's random walk as a dense ``(cells, cells)`` matrix."""
    n = moves.shape[1]
    W = np.zeros((n, n))
    deg = inside[:4].sum(axis=0)
    for a in range(4):
        c = np.flatnonzero(inside[a])
        W[c, moves[a, c]] += p_move / deg[c]
    W[np.arange(n), np.arange(n)] += np.where(deg > 0, 1.0 - p_move, 1.0)
    return W


def _transitions(n: int, goal: int, moves: np.ndarray, walk: np.ndarray,
                 slip: float) -> list[sp.csr_array]:
    """``T[a]`` on ``drone * n + agent``: the drone's move (the goal keeps it) times the walk."""
    Wc = sp.csr_array(walk)
    T = []
    for a in range(moves.shape[0]):
        D = np.zeros((n, n))
        D[np.arange(n), moves[a]] += 1.0 - slip
        D[np.arange(n), np.arange(n)] += slip
        D[goal] = 0.0
        D[goal, goal] = 1.0
        Ta = sp.csr_array(sp.kron(sp.csr_array(D), Wc, format="csr"))
        Ta.eliminate_zeros()
        T.append(Ta)
    return T


def _observations(n: int, moves: np.ndarray, inside: np.ndarray, p_detect: float,
                  p_adjacent: float, p_false: float) -> np.ndarray:
    """``Z[s', o]`` for ``s' = drone * n + agent`` (the same for every action)."""
    Z = np.zeros((n, n, len(OBSERVATIONS)))
    Z[:, :, 1] = p_false
    Z[:, :, 0] = 1.0 - p_false
    for k in range(4):  # the agent in the drone's neighbour in direction k
        d = np.flatnonzero(inside[k])
        Z[d, moves[k, d], 2 + k] = p_adjacent
        Z[d, moves[k, d], 0] = 1.0 - p_adjacent - p_false
    d = np.arange(n)
    Z[d, d, 1] = p_detect
    Z[d, d, 0] = 1.0 - p_detect
    Z[d, d, 2:] = 0.0
    return Z.reshape(n * n, len(OBSERVATIONS))


def hunter_reference(model: POMDP, threshold: float = 0.9, margin: float = 0.02) -> BeliefPolicy:
    """A hand-written policy for :func:`localise` models: hunt, then go.

    While the agent's most likely cell has probability at most ``threshold + margin``, fly to
    that cell (never through the goal) and stay there looking; once it is above, fly to the
    goal. The drone's cell is the most likely one of its marginal.
    """
    n = int(round(np.sqrt(model.n_states)))
    goal_states = np.asarray(model.regions["goal"])
    gi = int(goal_states[0]) // n
    w = _grid_width(model, n)

    # hunting never enters the goal: an agent believed in the goal cell is watched from the
    # goal's west (or east) neighbour, where it is seen as adjacent
    lookout = gi - 1 if gi % w > 0 else (gi + 1 if w > 1 else gi)

    def batch(B: np.ndarray) -> np.ndarray:
        P = np.asarray(B, dtype=float).reshape(-1, n, n)
        drone = P.sum(axis=2).argmax(axis=1)
        agent = P.sum(axis=1)
        go = agent.max(axis=1) > threshold + margin
        look = agent.argmax(axis=1)
        target = np.where(go, gi, np.where(look == gi, lookout, look))
        return np.array([_toward(int(d), int(t), gi, w, bool(g)) for d, t, g in
                         zip(drone, target, go, strict=True)])

    return BeliefPolicy(lambda b: int(batch(np.asarray(b)[None, :])[0]), batch,
                        name="hunter (localise, then reach)")


def _grid_width(model: POMDP, n: int) -> int:
    """The grid's width, read off the model: ``north`` from cell 0 leads to cell ``width``
    (a one-row grid: stays, width ``n``)."""
    row = model.T[0][[0]]
    dense = np.asarray(row.todense() if sp.issparse(row) else row).ravel()
    north = int(np.flatnonzero(dense).max()) // n
    return north if north > 0 else n


def _toward(d: int, t: int, goal: int, w: int, go: bool) -> int:
    """The action from cell ``d`` toward cell ``t`` (x first, then y), entering the goal only
    when ``go``; ``stay`` at the target."""
    if d == t:
        return 4
    dx, dy = t % w - d % w, t // w - d // w
    options = []
    if dx:
        options.append((2 if dx > 0 else 3, d + (1 if dx > 0 else -1)))
    if dy:
        options.append((0 if dy > 0 else 1, d + (w if dy > 0 else -w)))
    for a, cell in options:
        if cell != goal or go:
            return a
    return 4


__all__ = ["ACTIONS", "OBSERVATIONS", "hunter_reference", "localise", "localise_formula"]
