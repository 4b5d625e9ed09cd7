"""Speed of the batched Bayes filter and simulator on the built-in domains.

Run: .venv/bin/python benchmarks/belief_filter.py [--batch N]
Prints beliefs updated per second (one observation each, and all observations at once with
belief.successors) and simulator steps per second, for dense and sparse models.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from toolkit import belief
from toolkit.domains import gridworld, rocksample, tag, tiger
from toolkit.simulate import Simulator


def _best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=1000, help="beliefs per call (default 1000)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    models = [tiger(), gridworld(), tag(), rocksample(7, 8)]
    print(f"{'model':<12} {'S':>6} {'T':<6} {'batch':>6} {'update/s':>12} "
          f"{'successors/s':>13} {'sim steps/s':>12}")
    for m in models:
        n = args.batch if m.n_states < 5000 else max(1, args.batch // 10)
        B = rng.dirichlet(np.ones(m.n_states), size=n)
        pred = belief.observation_probabilities(m, B, 0)
        obs = pred.argmax(axis=1)
        t_upd = _best(lambda B=B, m=m, obs=obs: belief.update(m, B, 0, obs))
        t_all = _best(lambda B=B, m=m: belief.successors(m, B, 0))
        sim = Simulator(m)
        s = sim.initial_states(100_000, rng)
        t_sim = _best(lambda s=s, sim=sim: sim.step(s, 0, rng))
        print(f"{m.name:<12} {m.n_states:>6} {'sparse' if m.is_sparse else 'dense':<6} {n:>6} "
              f"{n / t_upd:>12,.0f} {n / t_all:>13,.0f} {s.size / t_sim:>12,.0f}")


if __name__ == "__main__":
    main()
