"""Speed of exact verification: (b, q) nodes explored per second, and the time to solve.

Run: .venv/bin/python benchmarks/verify_explore.py [--nodes N] [--repeat R]
Explores Tag (870 states, 5 actions, 30 observations) under simple policies with
``verification.exact.explore`` and prints nodes/s, edges, depth reached and the time of the
finite-graph analysis (graph_bounds); then the same for the all-actions belief MDP
(explore_all_actions + max_buchi) and for Tiger. Numbers are the best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from automata.translator import translate
from toolkit.domains import tag, tiger
from toolkit.domains.tag import tag_cells
from toolkit.policy import BeliefPolicy, as_controller
from toolkit.product import product
from verification.exact import explore, explore_all_actions, graph_bounds


def _tag_chaser() -> Callable[[np.ndarray], int]:
    """Belief-argmax rule: move toward the most likely opponent cell; Catch when there."""
    cells = np.array(tag_cells())
    n = len(cells)

    def act(b: np.ndarray) -> int:
        s = int(np.argmax(b))
        r, o = divmod(s, n + 1)
        if o == n or o == r:
            return 4  # Catch
        dx, dy = cells[o] - cells[r]
        if dx:
            return 2 if dx > 0 else 3  # East / West
        return 0 if dy > 0 else 1  # North / South

    return act


def _best(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=50_000, help="node budget (default 50000)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per row (default 3)")
    args = ap.parse_args()

    tag_m = tag()
    tag_p = product(tag_m, translate("G F (P(tagged) > 0.5)"))
    tiger_p = product(tiger(), translate('G F (P("tiger-left") > 0.9)'))
    north = BeliefPolicy(lambda b: 0, batch=lambda B: np.zeros(len(B), dtype=np.int64),
                         name="always North")
    rows: list[tuple[str, str, Any, Any, float]] = [
        ("tag", "always North (batched)", tag_p, as_controller(north, tag_p), 1e-12),
        ("tag", "always North (batched)", tag_p, as_controller(north, tag_p), 0.0),
        ("tag", "always North (per belief)", tag_p, as_controller(lambda b: 0, tag_p), 1e-12),
        ("tag", "chase argmax (per belief)", tag_p, as_controller(_tag_chaser(), tag_p), 1e-12),
        ("tag", "all actions (belief MDP)", tag_p, None, 1e-12),
        ("tiger", "always listen", tiger_p, as_controller(lambda b: 0, tiger_p), 1e-12),
        ("tiger", "all actions (belief MDP)", tiger_p, None, 1e-12),
    ]
    print(f"{'model':<6} {'policy':<27} {'tol':>6} {'nodes':>7} {'edges':>7} {'depth':>6} "
          f"{'complete':>8} {'nodes/s':>9} {'solve s':>8} {'lower':>8} {'upper':>8}")
    for model, name, prod, ctl, tol in rows:
        if ctl is None:
            def run(prod: Any = prod, tol: float = tol) -> Any:
                return explore_all_actions(prod, tolerance=tol, max_nodes=args.nodes)
        else:
            def run(prod: Any = prod, ctl: Any = ctl, tol: float = tol) -> Any:
                return explore(prod, ctl, tolerance=tol, max_nodes=args.nodes)
        t_exp, g = _best(run, args.repeat)
        t_sol, b = _best(lambda g=g: graph_bounds(g), 1)
        print(f"{model:<6} {name:<27} {tol:>6.0e} {g.n_nodes:>7} {g.n_edges:>7} "
              f"{int(g.depths.max()):>6} {str(g.complete):>8} {g.n_nodes / t_exp:>9,.0f} "
              f"{t_sol:>8.2f} {b.lower:>8.4f} {b.upper:>8.4f}")


if __name__ == "__main__":
    main()
