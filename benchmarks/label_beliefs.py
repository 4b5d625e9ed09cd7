"""Benchmark: labels L(b) (paper, eq. "labels") of 10^5 beliefs of a 10-state model in one call.

Prints a table (best and median of several repetitions, after one warm-up call) for a linear,
a nonlinear and a mixed set of propositions, and checks the target: the nonlinear proposition
labels 10^5 beliefs in under 50 ms. Run with ``.venv/bin/python benchmarks/label_beliefs.py``.
This is a script, not a timed test: times depend on the machine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from automata import labeler, parse
from toolkit.model import POMDP

CASES = {
    "linear: P(hazard) < 0.1, P(goal) > 0.8": "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)",
    "nonlinear: b[s3]*b[s4] + exp(-P(hazard)) - sqrt(b[s1]) >= 0.02": (
        "G (b[s3]*b[s4] + exp(-P(hazard)) - sqrt(b[s1]) >= 0.02)"
    ),
    "entropy(b) <= 1.5": "F (entropy(b) <= 1.5)",
    "mixed: 6 propositions": (
        "G (P(hazard) < 0.1 & b[s3]*b[s4] >= 0.02 & entropy(b) <= 1.5"
        " & max(b[s0], b[s9]) > 0.3 & log(P(goal) + 0.01) > -2 & P(goal)^2 / (1 + b[s5]) > 0.1)"
    ),
}
TARGET = "nonlinear: b[s3]*b[s4] + exp(-P(hazard)) - sqrt(b[s1]) >= 0.02"
TARGET_MS = 50.0


def model(n_states: int = 10) -> POMDP:
    states = [f"s{i}" for i in range(n_states)]
    return POMDP.create(
        states,
        ["stay"],
        ["o"],
        np.eye(n_states)[None, :, :],
        np.ones((n_states, 1)),
        np.zeros(n_states),
        0.95,
        regions={"hazard": states[:3], "goal": states[-2:]},
        name="bench10",
    )


def time_call(fn, repeat: int) -> list[float]:
    fn()  # warm-up
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1000)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--beliefs", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    m = model()
    rng = np.random.default_rng(args.seed)
    B = rng.dirichlet(np.ones(m.n_states), size=args.beliefs)
    print(f"{args.beliefs} beliefs of a {m.n_states}-state model, best/median of "
          f"{args.repeat} calls (ms)\n")
    print(f"| {'propositions':<66} | {'k':>2} | {'build ms':>8} | {'best ms':>8} | "
          f"{'median ms':>9} | {'beliefs/s':>10} |")
    print(f"|{'-' * 68}|{'-' * 4}|{'-' * 10}|{'-' * 10}|{'-' * 11}|{'-' * 12}|")
    ok = True
    for name, text in CASES.items():
        t0 = time.perf_counter()
        lab = labeler(parse(text), m)
        build = (time.perf_counter() - t0) * 1000
        times = time_call(lambda lab=lab: lab.labels(B), args.repeat)
        best, med = min(times), statistics.median(times)
        rate = args.beliefs / (best / 1000)
        print(f"| {name:<66} | {len(lab.propositions):>2} | {build:>8.1f} | {best:>8.2f} | "
              f"{med:>9.2f} | {rate:>10.3g} |")
        if name == TARGET and args.beliefs == 100_000:
            ok = best < TARGET_MS
    single = labeler(parse(CASES[TARGET]), m)
    one = time_call(lambda: single.label(B[0]), 200)
    print(f"\none belief, nonlinear proposition: best {min(one) * 1000:.1f} us, "
          f"median {statistics.median(one) * 1000:.1f} us")
    verdict = "meets" if ok else "MISSES"
    print(f"target: nonlinear proposition, 10^5 beliefs under {TARGET_MS:g} ms: {verdict}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
