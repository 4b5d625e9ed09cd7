"""The constrained learner on a noisy grid world, against the north-then-east heuristic.

Learns a policy for the paper's formula on a grid world (default ``gridworld-exits``, the
demo's; ``--model gridworld`` for the plain one, where no policy truly satisfies the formula
and only the horizon rule's figure is meaningful) and judges it and the heuristic the same way:
satisfaction by ``verification.montecarlo.verify_montecarlo`` (horizon 200, epsilon-moves
resolved by the verifier for both) and discounted reward by ``toolkit.evaluate``.

    .venv/bin/python benchmarks/learner_grid.py [--model gridworld-exits] [--seconds 25]
        [--runs 2000] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from automata.translator import translate
from toolkit.demo import go_to_goal
from toolkit.domains import DOMAINS
from toolkit.evaluate import discounted_return
from toolkit.learner import learn
from toolkit.product import product
from verification.montecarlo import verify_montecarlo

PAPER = "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", choices=["gridworld-exits", "gridworld"],
                    default="gridworld-exits")
    ap.add_argument("--seconds", type=float, default=25.0)
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    model = DOMAINS[args.model]()
    P = product(model, translate(PAPER))
    t = time.perf_counter()
    res = learn(P, rng=np.random.default_rng(args.seed), max_seconds=args.seconds)
    learn_s = time.perf_counter() - t
    print(res.summary())
    for n in res.notes:
        print("  note:", n)
    rows = []
    for name, pol in (("heuristic", go_to_goal(model)), ("learned", res.policy)):
        t = time.perf_counter()
        v = verify_montecarlo(P, pol, runs=args.runs, horizon=200,
                              rng=np.random.default_rng(1))
        mc_s = time.perf_counter() - t
        est = discounted_return(P, pol, runs=args.runs, horizon=150,
                                rng=np.random.default_rng(2))
        rows.append((name, v.value, v.lower, v.upper, mc_s, est.mean, est.stderr))
    print(f"\nlearning: {learn_s:.1f} s, estimate: satisfaction {res.graph_satisfaction:.4f}, "
          f"value {res.graph_value:.2f}")
    print(f"{'policy':10} {'MC sat':>7} {'99% CP interval':>19} {'MC s':>6} "
          f"{'reward':>8} {'+-se':>5}")
    for name, val, lo, hi, s_, rew, se in rows:
        print(f"{name:10} {val:7.4f} [{lo:.4f}, {hi:.4f}] {s_:6.1f} {rew:8.2f} {se:5.2f}")


if __name__ == "__main__":
    main()
