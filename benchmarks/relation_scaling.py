"""Benchmark: parsing and labelling ``max``/``min`` relations over n beliefs (n = 16 ... 1024).

"Confident about the state", ``max(b[s0], ..., b[s(n-1)]) > 0.9``, is the commonest belief
proposition; its cost must grow about linearly in n (sympy's own ``Max`` compares its
arguments pairwise, which took 172 s for n = 256). For each n and for ``max(...) > 0.9`` and
``min(...) < 0.001`` over the n states of an n-state model, the table gives the seconds to
parse the text, to build the labeler (binding and code generation, :func:`automata.labeler`)
and to label a batch of beliefs (best of several calls, after one warm-up), and checks the
labels against a direct numpy computation. Run with
``.venv/bin/python benchmarks/relation_scaling.py`` (``--sizes 16,64`` for a quick look).
This is a script, not a timed test: times depend on the machine, hence the load average.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time

import numpy as np

from automata import labeler, parse
from toolkit.model import POMDP

#: name -> (function, operator, threshold as a function of n, numpy reduction)
RELATIONS = {
    "max > 0.9": ("max", ">", lambda n: 0.9, np.max),
    "min < 0.5/n": ("min", "<", lambda n: 0.5 / n, np.min),
}


def model(n_states: int) -> POMDP:
    states = [f"s{i}" for i in range(n_states)]
    return POMDP.create(states, ["stay"], ["o"], np.eye(n_states)[None, :, :],
                        np.ones((n_states, 1)), np.zeros(n_states), 0.95,
                        name=f"bench{n_states}")


def relation_text(func: str, n: int, op: str, threshold: float) -> str:
    return f"{func}(" + ", ".join(f"b[s{i}]" for i in range(n)) + f") {op} {threshold!r}"


def beliefs(n_states: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """Beliefs of three kinds, so that both relations take both truth values: a clear winner
    (max > 0.9), nearly uniform (min > 0.5/n), and sparse (min = 0, no winner)."""
    B = rng.dirichlet(np.full(n_states, 0.05), size=count)
    kind = rng.integers(0, 3, size=count)
    sharp = kind == 0
    B[sharp] *= 0.05
    B[sharp, rng.integers(0, n_states, size=int(sharp.sum()))] += 0.95
    flat = kind == 1
    noisy = 1.0 + 0.2 * rng.random((int(flat.sum()), n_states))
    B[flat] = noisy / noisy.sum(axis=1, keepdims=True)
    return B


def best_seconds(fn, repeat: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="16,64,256,1024",
                    help="comma-separated numbers of arguments")
    ap.add_argument("--beliefs", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]

    rng = np.random.default_rng(args.seed)
    parse("true")  # builds the grammar's parser once, outside the timings
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print("command: " + shlex.join([sys.executable, *sys.argv]))
    print(f"load average (1, 5, 15 min): {load}")
    print(f"{args.beliefs} beliefs per labelling call, best of {args.repeat} (seconds)\n")
    print(f"| {'relation':<12} | {'n':>5} | {'parse s':>8} | {'build s':>8} | "
          f"{'label s':>8} | {'true':>5} | {'agrees':>6} |")
    print(f"|{'-' * 14}|{'-' * 7}|{'-' * 10}|{'-' * 10}|{'-' * 10}|{'-' * 7}|{'-' * 8}|")
    ok = True
    for n in sizes:
        m = model(n)
        B = beliefs(n, args.beliefs, rng)
        for name, (func, op, at, reduce) in RELATIONS.items():
            threshold = at(n)
            text = relation_text(func, n, op, threshold)
            t0 = time.perf_counter()
            phi = parse(text)
            t_parse = time.perf_counter() - t0
            t0 = time.perf_counter()
            lab = labeler(phi, m)
            t_build = time.perf_counter() - t0
            t_label = best_seconds(lambda lab=lab, B=B: lab.labels(B), args.repeat)
            got = lab.labels(B)[:, 0]
            values = reduce(B, axis=1)
            want = values > threshold if op == ">" else values < threshold
            agrees = bool(np.array_equal(got, want))
            ok &= agrees
            print(f"| {name:<12} | {n:>5} | {t_parse:>8.3f} | {t_build:>8.3f} | "
                  f"{t_label:>8.4f} | {int(got.sum()):>5} | {'yes' if agrees else 'NO':>6} |")
            sys.stdout.flush()
    print("\nload average after (1, 5, 15 min): "
          + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
