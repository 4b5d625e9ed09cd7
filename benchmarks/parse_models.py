"""Parse time of every model file in ../shared/models/ (target: RockSample_7_8 under 10 s).

Run: .venv/bin/python benchmarks/parse_models.py [--repeat N] [FILTER]
Prints one row per file: size, states/actions/observations, storage, best-of-N seconds, and
whether the file loads strictly, needs --renormalize, or is rejected (with the reason).
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

from toolkit.cassandra import PomdpFileWarning, read_pomdp
from toolkit.errors import IltlError, ModelError

MODELS = Path(__file__).resolve().parents[1].parent / "shared" / "models"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("filter", nargs="?", default="", help="only files whose path contains this")
    ap.add_argument("--repeat", type=int, default=1, help="best of N timings (default 1)")
    args = ap.parse_args()
    if not MODELS.exists():
        raise SystemExit(f"{MODELS} not found")
    files = sorted([*MODELS.glob("*/*.pomdp"), *MODELS.glob("*/*.POMDP")])
    files = [f for f in files if args.filter in str(f)]
    print(f"{'file':<46} {'MB':>6} {'S':>6} {'A':>3} {'O':>3} {'T':<6} {'seconds':>8}  status")
    total = 0.0
    for f in files:
        best, status, m = float("inf"), "", None
        for _ in range(args.repeat):
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", PomdpFileWarning)
                try:
                    try:
                        m = read_pomdp(f)
                        status = "ok"
                    except ModelError:
                        m = read_pomdp(f, renormalize=True)
                        status = "ok with --renormalize"
                except IltlError as e:
                    status = "rejected: " + str(e).split(": ", 1)[1][:60]
            best = min(best, time.perf_counter() - t)
        total += best
        size = f.stat().st_size / 1e6
        name = f"{f.parent.name}/{f.name}"
        blank = f"{'':>6} {'':>3} {'':>3} {'':<6}"
        dims = (f"{m.n_states:>6} {m.n_actions:>3} {m.n_observations:>3} "
                f"{'sparse' if m.is_sparse else 'dense':<6}") if m else blank
        print(f"{name:<46} {size:>6.2f} {dims} {best:>8.3f}  {status}")
    print(f"{len(files)} files, {total:.2f} s in all")


if __name__ == "__main__":
    main()
