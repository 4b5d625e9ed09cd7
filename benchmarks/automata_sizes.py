"""LDBA sizes: ours (state-based Büchi) beside Owl's and Spot's, on the shared formula sets.

Run: .venv/bin/python benchmarks/automata_sizes.py [--set dwyer|parametrised|owl785|all]
     [--details] [--state-limit N]

Owl's figures (../shared/automata-sizes/) count states of transition-based Büchi LDBAs without
a sink state; Spot's are `ltl2tgba -B` (state-based Büchi, not always semi-deterministic). Ours
are state-based Büchi LDBAs without a sink. A transition-based automaton can be smaller by up
to a factor of (1 + the number of accepting marks needed): one state with an accepting self-loop
(GF a: 1 state) needs an extra accepting state when acceptance sits on states (2 states).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from automata.ldba import check_ldba
from automata.syntax import parse
from automata.translator import TranslationLimitError, translate

SIZES = Path(__file__).resolve().parents[1].parent / "shared" / "automata-sizes"


def _run(formula: str, limit: int) -> tuple[int | None, float, str]:
    t = time.perf_counter()
    try:
        a = translate(parse(formula), state_limit=limit)
        check_ldba(a)
        return a.n_states, time.perf_counter() - t, ""
    except TranslationLimitError as e:
        return None, time.perf_counter() - t, str(e)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", default="all", choices=["dwyer", "parametrised", "owl785", "all"])
    ap.add_argument("--details", action="store_true", help="one row per formula")
    ap.add_argument("--state-limit", type=int, default=20_000)
    args = ap.parse_args()
    if not SIZES.exists():
        raise SystemExit(f"{SIZES} not found")
    table = json.loads((SIZES / "owl_spot_sizes.json").read_text())
    sets = {"dwyer": "DWYER", "parametrised": "PARAMETRISED"}
    summary = []
    for key, name in sets.items():
        if args.set not in (key, "all"):
            continue
        rows = [r for r in table if r["set"] == name]
        ours_total = owl_total = spot_total = 0
        worst = 0.0
        if args.details:
            print(f"\n{name}\n{'#':>3} {'ours':>5} {'owl':>5} {'spot':>5} {'sec':>6}  formula")
        for k, r in enumerate(rows, 1):
            n, sec, err = _run(r["formula"], args.state_limit)
            worst = max(worst, sec)
            ours_total += n or 0
            owl_total += r["owl_ldba_SEJK16"]
            spot_total += r["spot_B"]
            if args.details:
                print(f"{k:>3} {n if n is not None else 'limit':>5} {r['owl_ldba_SEJK16']:>5} "
                      f"{r['spot_B']:>5} {sec:>6.2f}  {r['formula']}")
        summary.append((name, len(rows), ours_total, owl_total, spot_total, worst))
    if args.set in ("owl785", "all"):
        data = json.loads((SIZES / "owl-ldba-sejk16-785.json").read_text())
        ours_total = owl_total = 0
        worst = 0.0
        failures = 0
        rows785 = []
        for r in data:
            n, sec, err = _run(r["formula"], args.state_limit)
            worst = max(worst, sec)
            if n is None:
                failures += 1
            ours_total += n or 0
            owl_total += r["properties"]["size"]
            rows785.append((n, r["properties"]["size"], sec, r["formula"]))
        if args.details:
            # The 785 set is long: only the formulas where we are larger than Owl, worst first.
            print(f"\nOWL-785, where ours > Owl\n{'ours':>5} {'owl':>5} {'sec':>6}  formula")
            for n, owl, sec, f in sorted(rows785, key=lambda x: (x[1] - (x[0] or 0), x[3])):
                if n is None or n > owl:
                    print(f"{n if n is not None else 'limit':>5} {owl:>5} {sec:>6.2f}  {f}")
        slow = max(rows785, key=lambda x: x[2])
        print(f"\nslowest of the 785: {slow[2]:.2f} s, {slow[0]} states: {slow[3]}")
        summary.append((f"OWL-785 ({failures} over limit)", len(data), ours_total, owl_total,
                        None, worst))
    print(f"\n{'set':<28} {'formulas':>8} {'ours':>7} {'owl SEJK16':>11} {'spot -B':>8} "
          f"{'slowest s':>10}")
    for name, n, ours, owl, spot, worst in summary:
        print(f"{name:<28} {n:>8} {ours:>7} {owl:>11} {spot if spot is not None else '-':>8} "
              f"{worst:>10.2f}")


if __name__ == "__main__":
    main()
