"""Time-to-value of the unconstrained solver (formula ``true``) beside SARSOP's figures.

For each model, run :func:`toolkit.pbvi.solve_unconstrained` for ``factor`` times SARSOP's
time (at least ``--min-seconds``) and report when its lower bound at ``p0`` first reached
SARSOP's lower bound (../shared/anchors/README.md), or the value it had at the time limit.

    .venv/bin/python benchmarks/unconstrained.py              # Tiger, Hallway2, Tag, RS(7,8)
    .venv/bin/python benchmarks/unconstrained.py --models tag --factor 2
    .venv/bin/python benchmarks/unconstrained.py --models tag --seed 1

BLAS is held to one thread (the products are small; with several threads OpenBLAS spends
more time synchronising than computing, ten times slower on a loaded 2-core machine).
SARSOP's times are CPU seconds on a machine of the same kind; ours are wall-clock seconds of
this process, so compare ratios on a quiet machine.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from toolkit.cassandra import read_pomdp  # noqa: E402
from toolkit.domains import rocksample, tag, tiger  # noqa: E402
from toolkit.model import POMDP  # noqa: E402
from toolkit.pbvi import solve_unconstrained  # noqa: E402

SHARED = Path(__file__).resolve().parents[1].parent / "shared"

#: name -> (SARSOP CPU seconds, SARSOP lower bound) from ../shared/anchors/README.md
SARSOP = {
    "tiger": (0.0, 19.3711),
    "hallway2": (60.0, 0.352),
    "tag": (65.0, -6.20),
    "rocksample78": (60.0, 21.11),
}


def load(name: str) -> POMDP | None:
    if name == "tiger":
        return tiger()
    if name == "tag":
        return tag()
    if name == "rocksample78":
        return rocksample(7, 8)
    if name == "hallway2":
        path = SHARED / "models" / "sarsop_examples" / "Hallway2.pomdp"
        return read_pomdp(path, renormalize=True) if path.exists() else None
    raise SystemExit(f"unknown model {name!r} (known: {', '.join(SARSOP)})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=list(SARSOP))
    ap.add_argument("--factor", type=float, default=2.0, help="time limit / SARSOP time")
    ap.add_argument("--min-seconds", type=float, default=10.0)
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("--seed", type=int, default=0, help="seed of the deep trials' generator")
    args = ap.parse_args(argv)
    rows = []
    for name in args.models:
        model = load(name)
        if model is None:
            print(f"{name}: model file not available, skipped", file=sys.stderr)
            continue
        sarsop_s, sarsop_lb = SARSOP[name]
        limit = max(args.min_seconds, args.factor * sarsop_s)
        r = solve_unconstrained(
            model, max_seconds=limit, rng=np.random.default_rng(args.seed), progress=args.progress
        )
        t = r.time_to(sarsop_lb)
        ours = (f"{t:.1f} s" if np.isfinite(t)
                else f"not reached: {r.lower:.4g} at {r.seconds:.0f} s")
        ratio = (f"{t / sarsop_s:.2f}" if sarsop_s > 0 else "-") if np.isfinite(t) else "-"
        rows.append((name, f"{sarsop_lb:g}", f"{r.lower:.5g} / {r.upper:.5g}", ours,
                     f"{sarsop_s:g} s", ratio))
        print(f"{name}: done, lower {r.lower:.6g} upper {r.upper:.6g}", file=sys.stderr)
    head = ("model", "SARSOP lower", "our lower / upper at end", "our time to SARSOP lower",
            "SARSOP time", "ratio")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for row in rows:
        print("| " + " | ".join(row) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
