"""Speed of Monte Carlo verification: belief steps per second with 1 and 2 worker processes.

Run: .venv/bin/python benchmarks/verify_montecarlo.py [--runs N] [--horizon H] [--batch B]

A belief step is one Bayes update of one run (plus its automaton step, policy action and
simulator step). Models: Tag (870 states, sparse) and the noisy 4 x 4 grid world (16 states,
dense), each under its QMDP policy (alpha vectors Q(a, .) of the underlying MDP, vectorised
over runs). The formulas keep every run going to the horizon, so all runs cost the same.
BLAS is limited to one thread per process (set before numpy loads) so that the 1- and
2-worker figures compare processes, not BLAS threads. ``seconds`` is wall time (process start
included); ``chunk s`` is the simulation time summed over chunks (over both workers for 2): with
two free cores, ``seconds`` for 2 workers is about half of ``chunk s``.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from automata.translator import translate  # noqa: E402
from toolkit.domains import gridworld, tag  # noqa: E402
from toolkit.model import POMDP  # noqa: E402
from toolkit.policy import AlphaVectorPolicy  # noqa: E402
from toolkit.product import product  # noqa: E402
from verification.montecarlo import verify_montecarlo  # noqa: E402


def qmdp(model: POMDP, iterations: int = 500) -> AlphaVectorPolicy:
    """The QMDP policy: one alpha vector Q(a, .) per action, from value iteration on the MDP."""
    V = np.zeros(model.n_states)
    Q = np.zeros((model.n_actions, model.n_states))
    for _ in range(iterations):
        Q = np.array([model.R[a] + model.discount * np.asarray(model.T[a] @ V).ravel()
                      for a in range(model.n_actions)])
        V = Q.max(axis=0)
    return AlphaVectorPolicy(Q, np.arange(model.n_actions))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=4000, help="runs on Tag (default 4000)")
    ap.add_argument("--grid-runs", type=int, default=40000,
                    help="runs on the grid world (default 40000)")
    ap.add_argument("--horizon", type=int, default=100)
    ap.add_argument("--batch", type=int, default=1000, help="runs per chunk (default 1000)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cases = [
        ("tag", tag(), "G F (P(tagged) > 0.5)", args.runs),
        ("gridworld", gridworld(), "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)",
         args.grid_runs),
    ]
    print(f"{'model':<10} {'S':>5} {'workers':>7} {'runs':>6} {'horizon':>7} "
          f"{'belief steps':>12} {'seconds':>8} {'chunk s':>8} {'steps/s':>10} {'P':>7}  interval")
    for name, model, formula, runs in cases:
        prod = product(model, translate(formula))
        pol = qmdp(model)
        for workers in (1, 2):
            t = time.perf_counter()
            r = verify_montecarlo(prod, pol, runs=runs, horizon=args.horizon,
                                  batch=args.batch, workers=workers, progress=False,
                                  rng=np.random.default_rng(args.seed))
            secs = time.perf_counter() - t
            steps = r.details["belief_steps"]
            print(f"{name:<10} {model.n_states:>5} {workers:>7} {r.runs:>6} {args.horizon:>7} "
                  f"{steps:>12} {secs:>8.2f} {r.details['chunk_seconds']:>8.2f} "
                  f"{steps / secs:>10.0f} {r.value:>7.4f}  "
                  f"[{r.lower:.4f}, {r.upper:.4f}]")


if __name__ == "__main__":
    main()
