"""Sizes and times on the scaling families of Spot's genltl: ours beside Spot's and Owl's.

Run: .venv/bin/python benchmarks/genltl.py [--families and-gf,or-gf,...] [--max-n 32]
     [--timeout 30] [--memory-mb 4000] [--state-limit N] [--json FILE] [--seed S]

One row per family and size ``n`` in 1, 2, 4, 8, 16, 32 (up to ``--max-n``), with the formulas
of :mod:`automata.families`:

* ours: states of :func:`automata.translate` (a state-based Büchi LDBA without a sink) and
  its seconds;
* Spot: ``spot.translate(f, 'Buchi', 'SBAcc')`` (B: state-based Büchi, small) and
  ``spot.translate(f, 'Buchi', 'SBAcc', 'deterministic')`` (D: state-based Büchi, deterministic
  where Spot can), states and seconds, ``*`` where the automaton is not semi-deterministic
  (``spot.is_semi_deterministic``). Spot's Python API has no semi-deterministic option
  (``translate`` rejects ``'semi-deterministic'``), so the fair comparison for an LDBA is the
  smaller of B and D among those that are semi-deterministic;
* ratios ours / that Spot automaton (``-`` where neither is semi-deterministic), of states
  and of seconds;
* Owl: the SEJK16 LDBA size of ``../shared/automata-sizes/`` (transition-based Büchi, no
  sink) where the same formula is there, up to the names of the propositions and the order of
  the operands of ``&`` and ``|`` (compared in negation normal form); ``-`` where it is not.

Every translation runs in a fresh child process (spawn) with ``--timeout`` seconds of wall
clock after its imports and an address-space limit of ``--memory-mb`` (``RLIMIT_AS``), so an
exponential family ends its row with ``timeout``, ``memory`` (a ``MemoryError``, or the child
killed by a signal under the limit) or ``limit`` (``--state-limit`` states, our
``TranslationLimitError``) and the family stops there; a Spot column that times out stays
``skip`` for the larger sizes of that family. Seconds are the translation alone, measured in
the child after one warm-up translation of an unrelated formula (no start-up, imports or
lazy initialisation).

Spot is the PyPI distribution ``spottl``, a benchmark-only extra (``pip install -e '.[bench]'``);
without it the Spot columns are left out. ``--seed`` is accepted for uniformity with the other
benchmarks; nothing here is random.
"""

from __future__ import annotations

import argparse
import itertools
import json
import multiprocessing as mp
import os
import platform
import resource
import shlex
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from automata.families import FAMILIES, family
from automata.formula import And, Const, Formula, Or, Prop, atoms, fold
from automata.syntax import parse
from automata.transform import nnf
from toolkit.errors import IltlError
from toolkit.fileio import atomic_write_text

SIZES = Path(__file__).resolve().parents[1].parent / "shared" / "automata-sizes"
NS = (1, 2, 4, 8, 16, 32)
STOPS = ("timeout", "memory", "limit")
#: Seconds a child may take to start and import before its clock starts.
STARTUP_S = 120.0
#: Translated once in each child before the timed translation (propositions of its own).
WARM_UP = "G F w0 & F G w1 | (w2 U w3)"

# -- the child processes ---------------------------------------------------------------------


def _limit_memory(memory_mb: int) -> None:
    if memory_mb > 0:
        _, hard = resource.getrlimit(resource.RLIMIT_AS)
        soft = memory_mb * 2**20
        if hard != resource.RLIM_INFINITY:
            soft = min(soft, hard)
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def _child(kind: str, text: str, state_limit: int, memory_mb: int, conn: Any) -> None:
    """Translate ``text`` with ``kind`` (``ours``, ``spot-B``, ``spot-D``); send
    ``("ready",)`` after the imports, then ``(status, states, seconds, extra)``."""
    sec = None
    try:
        if kind == "ours":
            from automata.syntax import parse as parse_
            from automata.translator import TranslationLimitError, translate

            phi = parse_(text)
            translate(parse_(WARM_UP))
            _limit_memory(memory_mb)
            conn.send(("ready",))
            t = time.perf_counter()
            try:
                a = translate(phi, state_limit=state_limit)
            except TranslationLimitError:
                conn.send(("limit", None, time.perf_counter() - t, None))
                return
            conn.send(("ok", a.n_states, time.perf_counter() - t, None))
        else:
            import spot

            f = spot.formula(text)
            opts = ("Buchi", "SBAcc", "deterministic") if kind == "spot-D" else (
                "Buchi", "SBAcc")
            spot.translate(spot.formula(WARM_UP), *opts)
            _limit_memory(memory_mb)
            conn.send(("ready",))
            t = time.perf_counter()
            aut = spot.translate(f, *opts)
            sec = time.perf_counter() - t
            semidet = bool(spot.is_semi_deterministic(aut))
            conn.send(("ok", int(aut.num_states()), sec, semidet))
    except MemoryError:
        conn.send(("memory", None, sec, None))
    except Exception as e:  # a failure of one translation is a row, not the end of the run
        conn.send(("error", None, sec, f"{type(e).__name__}: {e}"[:200]))


def run_one(kind: str, text: str, *, timeout: float, memory_mb: int,
            state_limit: int) -> dict[str, Any]:
    """One translation in a fresh spawned child: ``{"status", "states", "seconds", ...}``."""
    ctx = mp.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(kind, text, state_limit, memory_mb, send),
                       daemon=True)
    proc.start()
    send.close()
    out: dict[str, Any] = {"status": "error", "states": None, "seconds": None}
    try:
        if not recv.poll(STARTUP_S):
            out["status"] = "timeout"
            out["note"] = f"no start in {STARTUP_S:.0f} s"
            return out
        msg = recv.recv()
        if msg[0] != "ready":  # failed before its clock started (bad text, missing module)
            out.update(status=msg[0], note=msg[3])
            return out
        t = time.perf_counter()
        if not recv.poll(timeout):
            out.update(status="timeout", seconds=time.perf_counter() - t)
            return out
        status, states, seconds, extra = recv.recv()
        out.update(status=status, states=states, seconds=seconds)
        if kind.startswith("spot") and status == "ok":
            out["semi_deterministic"] = extra
        elif extra is not None:
            out["note"] = extra
        return out
    except EOFError:
        # died without a word: under RLIMIT_AS this is an allocation that failed in C code
        proc.join(5)
        out["status"] = "memory" if memory_mb > 0 else "error"
        out["note"] = f"child exit code {proc.exitcode}"
        return out
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join()
        recv.close()


# -- Owl's sizes, matched up to renaming and the order of & and | -----------------------------


def _canon(phi: Formula, names: Callable[[Prop], str]) -> str:
    def node(f: Formula, kids: tuple[str, ...]) -> str:
        if isinstance(f, Prop):
            return names(f)
        if isinstance(f, Const):
            return "1" if f.value else "0"
        if isinstance(f, And | Or):
            kids = tuple(sorted(kids))
        lo, hi = getattr(f, "lo", None), getattr(f, "hi", None)
        bound = f"[{lo}:{hi}]" if lo is not None else ""
        return f"{type(f).__name__}{bound}({','.join(kids)})"

    return fold(phi, node)


def _shape(phi: Formula) -> str:
    return _canon(phi, lambda p: "p")


class OwlSizes:
    """Owl's SEJK16 LDBA sizes from ``../shared/automata-sizes`` (empty where it is absent)."""

    def __init__(self, folder: Path) -> None:
        self.by_shape: dict[str, list[tuple[Formula, int, str]]] = {}
        self.count = 0
        entries: list[tuple[str, int, str]] = []
        table = folder / "owl_spot_sizes.json"
        if table.exists():
            for r in json.loads(table.read_text()):
                entries.append((r["formula"], r["owl_ldba_SEJK16"], r["set"]))
        big = folder / "owl-ldba-sejk16-785.json"
        if big.exists():
            for r in json.loads(big.read_text()):
                entries.append((r["formula"], r["properties"]["size"], "785"))
        for text, size, where in entries:
            try:
                phi = nnf(parse(text))
            except IltlError:
                continue
            if any(not isinstance(a, Prop) for a in atoms(phi)):
                continue
            self.by_shape.setdefault(_shape(phi), []).append((phi, size, where))
            self.count += 1

    def lookup(self, text: str, max_props: int = 7) -> tuple[int, str] | None:
        """(Owl's size, its set) for the formula ``text``, or None."""
        phi = nnf(parse(text))
        candidates = self.by_shape.get(_shape(phi), [])
        if not candidates:
            return None
        ours = [a for a in atoms(phi) if isinstance(a, Prop)]
        if len(ours) > max_props:
            return None
        target = _canon(phi, lambda p: p.name)
        for owl, size, where in candidates:
            theirs = [a for a in atoms(owl) if isinstance(a, Prop)]
            if len(theirs) != len(ours):
                continue
            for perm in itertools.permutations(ours):
                mapping = {a: b.name for a, b in zip(theirs, perm, strict=True)}
                if _canon(owl, mapping.__getitem__) == target:
                    return size, where
        return None


# -- the table -------------------------------------------------------------------------------


def _states(r: dict[str, Any] | None) -> str:
    if r is None:
        return "skip"
    if r["status"] != "ok":
        return str(r["status"])
    star = "*" if r.get("semi_deterministic") is False else ""
    return f"{r['states']}{star}"


def _sec(r: dict[str, Any] | None) -> str:
    if r is None or r["seconds"] is None or r["status"] not in ("ok", "limit", "timeout"):
        return "-"
    return f"{r['seconds']:.4f}" if r["status"] != "timeout" else f">{r['seconds']:.0f}"


def _fair(row: dict[str, Any]) -> dict[str, Any] | None:
    """The smaller of Spot's B and D automata among the semi-deterministic ones, or None."""
    ok = [r for r in (row.get("spot-B"), row.get("spot-D"))
          if r is not None and r["status"] == "ok" and r.get("semi_deterministic")]
    return min(ok, key=lambda r: (r["states"], r["seconds"])) if ok else None


def _ratio(a: dict[str, Any], b: dict[str, Any] | None, key: str) -> str:
    if b is None or a["status"] != "ok" or b["status"] != "ok" or not b[key]:
        return "-"
    return f"{a[key] / b[key]:.2f}"


def _revision() -> str:
    """The commit of the working tree, with ``+ changes`` where files differ from it."""
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, text=True,
                              capture_output=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, text=True, capture_output=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (head or "unknown") + (" + uncommitted changes" if dirty.strip() else "")


def _sizes(max_n: int) -> list[int]:
    ns = [n for n in NS if n <= max_n]
    if max_n not in ns and max_n < NS[-1]:
        ns.append(max_n)
    return ns


def _arguments() -> tuple[argparse.Namespace, list[str]]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--families", default=",".join(FAMILIES),
                    help="comma-separated family names (default: all of automata.families)")
    ap.add_argument("--max-n", type=int, default=32)
    ap.add_argument("--n", metavar="LIST", default="",
                    help="comma-separated sizes instead of 1, 2, 4, ... up to --max-n "
                         "(e.g. 9,10,11,12)")
    ap.add_argument("--timeout", type=float, default=30.0,
                    help="seconds of wall clock per translation (default 30)")
    ap.add_argument("--memory-mb", type=int, default=4000,
                    help="address-space limit of each child in MiB, 0 for none (default 4000)")
    ap.add_argument("--state-limit", type=int, default=20_000,
                    help="our translation's state limit (default 20000)")
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON (atomically)")
    ap.add_argument("--seed", type=int, default=0, help="accepted for uniformity; unused")
    args = ap.parse_args()
    names = [f.strip() for f in args.families.split(",") if f.strip()]
    unknown = [f for f in names if f not in FAMILIES]
    if unknown:
        raise SystemExit(f"unknown families: {', '.join(unknown)}; known: "
                         f"{', '.join(FAMILIES)}")
    if args.max_n < 1 or args.timeout <= 0 or args.memory_mb < 0 or args.state_limit < 1:
        raise SystemExit("--max-n, --timeout and --state-limit must be positive, "
                         "--memory-mb at least 0")
    try:
        args.sizes = ([int(x) for x in args.n.split(",") if x.strip()] if args.n
                      else _sizes(args.max_n))
    except ValueError:
        raise SystemExit(f"--n: not a comma-separated list of sizes: {args.n!r}") from None
    if any(n < 1 for n in args.sizes):
        raise SystemExit("--n: sizes must be positive")
    return args, names


def main() -> None:
    args, names = _arguments()
    try:
        import spot

        spot_version: str | None = str(spot.version())
    except ImportError:
        spot_version = None
    load = os.getloadavg()
    command = " ".join(shlex.quote(a) for a in [Path(sys.executable).name, *sys.argv])
    print(f"command: {command}")
    revision = _revision()
    print(f"tree: {revision}")
    print(f"load average: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} "
          f"({os.cpu_count()} cores); python {platform.python_version()}")
    print(f"spot: {spot_version}" if spot_version else
          "spot: not installed (pip install -e '.[bench]')")
    owl = OwlSizes(SIZES)
    print(f"owl: {owl.count} formulas from {SIZES}" if owl.count else f"owl: {SIZES} not found")
    print(f"timeout {args.timeout:g} s, memory {args.memory_mb} MiB, "
          f"state limit {args.state_limit} per translation\n")

    cols = ["family", "n", "ours", "sec"]
    if spot_version:
        cols += ["spot B", "sec", "spot D", "sec", "st/sd", "s/sd"]
    cols += ["owl"]
    widths = [max(len(c), w) for c, w in zip(cols, [22, 3, 8, 8] + [8] * (len(cols) - 4),
                                              strict=True)]
    widths[0] = max(len(n) for n in names + ["family"])
    print("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in
                    enumerate(zip(cols, widths, strict=True))))
    rows: list[dict[str, Any]] = []
    limits = {"timeout": args.timeout, "memory_mb": args.memory_mb,
              "state_limit": args.state_limit}
    for name in names:
        spot_dead: set[str] = set()
        for n in args.sizes:
            text = family(name, n)
            ours = run_one("ours", text, **limits)
            row: dict[str, Any] = {"family": name, "n": n, "formula": text, "ours": ours}
            cells = [name, str(n), _states(ours), _sec(ours)]
            if spot_version:
                for kind in ("spot-B", "spot-D"):
                    r = None if kind in spot_dead else run_one(kind, text, **limits)
                    if r is not None and r["status"] in STOPS:
                        spot_dead.add(kind)
                    row[kind] = r
                    cells += [_states(r), _sec(r)]
                fair = _fair(row)
                cells += [_ratio(ours, fair, "states"), _ratio(ours, fair, "seconds")]
            found = owl.lookup(text) if owl.count else None
            row["owl_sejk16"] = None if found is None else {"states": found[0], "set": found[1]}
            cells.append("-" if found is None else str(found[0]))
            rows.append(row)
            print("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in
                            enumerate(zip(cells, widths, strict=True))), flush=True)
            if ours["status"] in STOPS:
                break
    if spot_version:
        print("\n* = Spot's automaton is not semi-deterministic; st/sd, s/sd: ours / the "
              "smaller semi-deterministic one of spot B and D, states and seconds")
    print("owl: SEJK16 LDBA states (transition-based, no sink) where the formula is in the "
          "shared data, else -")
    load_end = os.getloadavg()
    print(f"load average at the end: {load_end[0]:.2f} {load_end[1]:.2f} {load_end[2]:.2f}")
    if args.json:
        meta = {"command": command, "tree": revision, "load_average": list(load),
                "load_average_end": list(load_end), "spot": spot_version,
                "python": platform.python_version(), "seed": args.seed,
                "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **limits}
        atomic_write_text(args.json, json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
