"""Fuzzing of every reader: mutated inputs either load or end in one clean IltlError line.

Run: .venv/bin/python benchmarks/fuzz_readers.py [--cases N] [--seed S] [--readers R ...]
     [--timeout SECONDS] [--memory-mb MB] [--max-seed-bytes B] [--save DIR]

Readers: ``pomdp`` (Cassandra files, ``toolkit.cassandra.read_pomdp``), ``hoa`` (the path
``iltl translate FILE.hoa`` takes), ``iltl`` (``automata.syntax.parse``), ``learned`` (a
policy JSON and its npz, through ``toolkit.cli.load_policy``), ``fsc`` (finite-state
controller JSON), ``sarsop`` (SARSOP ``.policy``), ``prism`` and ``drn`` (through stormpy;
left out when stormpy does not import). Seeds are the shared model files (``../shared/models``,
if present), files the project writes, and stormpy's example files; each case applies one to
three mutations (bytes flipped, lines dropped or duplicated, numbers replaced by huge, negative,
NaN or non-numeric values, truncation, other encodings, NUL bytes, ...). All randomness comes
from ``numpy.random.Generator`` seeded by ``(--seed, reader, case)``, so case ``i`` of a reader
is the same file in every run.

Each reader's cases run in a forked worker process with ``RLIMIT_AS`` (``--memory-mb`` above
the worker's start) and a per-case ``SIGALRM`` (``--timeout``); the parent kills a worker that
stops answering and goes on with the next case. Outcomes: ``loaded``; ``error`` (an IltlError
whose message is one line naming the file; a ParseError of a text format also has a line
number where the reader knows it, ``no line`` counts those that do not); ``bad error`` (an
IltlError with several lines or without the file name); ``traceback`` (any other exception: a
bug); ``timeout``; ``memory`` (MemoryError); ``crash`` (the worker died). The table prints, per
reader, the counts, the slowest case and the largest growth of the worker's peak RSS, then the
first tracebacks. ``--save DIR`` writes every failing case's files there, one folder per case.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import multiprocessing as mp
import os
import re
import resource
import shutil
import signal
import sys
import tempfile
import time
import traceback
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED_MODELS = REPO.parent / "shared" / "models"

READERS = ("pomdp", "hoa", "iltl", "learned", "fsc", "sarsop", "prism", "drn")
FAILURES = ("bad error", "traceback", "timeout", "memory", "crash")

FORMULAS = (
    "G (P(hazard) < 0.1) & F (P(goal) > 0.8)",
    "F G (P(S1) < 0.1) | F G (P(S2) > 0.8)",
    "G(a -> F b)",
    "G(safe -> F goal)",
    'G F (P("tiger-left") > 0.9)',
    "G (P(hazard) < 0.5) & F G (P(goal) > 0.5)",
    "true",
    "X X (b[s1] * P(goal) + 0.5 >= 0.25) U[2,5] !F (P(x) <= 1/3)",
    "(a U b) R (c W d)",
    "F[1,3] G (E[reward] > 2 & P(hazard) = 0)",
)
HOA_FORMULAS = (
    "G (P(hazard) < 0.1) & F (P(goal) > 0.8)",
    "F G (P(S1) < 0.1) | F G (P(S2) > 0.8)",
    "G(a -> F b)",
    "G (P(hazard) < 0.5) & F G (P(goal) > 0.5)",
)
GRID: dict[str, Any] = dict(width=3, height=3, hazard=((1, 1),), goal=((2, 2),),
                            absorbing=((2, 2),))
LEARN_FORMULA = "G (P(hazard) < 0.5) & F G (P(goal) > 0.5)"
TIGER_FSC = {"kind": "finite-state-controller", "initial": 0, "nodes": [
    {"action": "listen", "next": {"tiger-left": 1, "tiger-right": 0}},
    {"action": "open-left", "next": {"tiger-left": 0, "tiger-right": 1}}]}


# -- mutations ---------------------------------------------------------------------------------

_NUMBER = re.compile(rb"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_BAD_NUMBERS = (b"1e308", b"1e400", b"-1e400", b"-1", b"-0.5", b"-0", b"nan", b"NaN", b"inf",
                b"-inf", b"Infinity", b"abc", b"0x1F", b"1e-400", b"99999999999999999999999",
                b"2", b"0", b"1.5", b"", b"1,5", b"\xff", b"null", b'"x"', b"[]", b"{}",
                b"9" * 400, b"1e", b".", b"--1", b"1_000")


def _lines(data: bytes) -> list[bytes]:
    return data.splitlines(keepends=True) or [b""]


def flip_bytes(data: bytes, rng: np.random.Generator) -> bytes:
    if not data:
        return bytes([int(rng.integers(256))])
    b = bytearray(data)
    for _ in range(int(rng.integers(1, 6))):
        i = int(rng.integers(len(b)))
        b[i] ^= int(rng.integers(1, 256))
    return bytes(b)


def drop_lines(data: bytes, rng: np.random.Generator) -> bytes:
    ls = _lines(data)
    for _ in range(int(rng.integers(1, 4))):
        if len(ls) > 1:
            del ls[int(rng.integers(len(ls)))]
    return b"".join(ls)


def duplicate_lines(data: bytes, rng: np.random.Generator) -> bytes:
    ls = _lines(data)
    for _ in range(int(rng.integers(1, 4))):
        i = int(rng.integers(len(ls)))
        ls.insert(int(rng.integers(len(ls) + 1)), ls[i])
    return b"".join(ls)


def swap_lines(data: bytes, rng: np.random.Generator) -> bytes:
    ls = _lines(data)
    i, j = (int(x) for x in rng.integers(len(ls), size=2))
    ls[i], ls[j] = ls[j], ls[i]
    return b"".join(ls)


def replace_numbers(data: bytes, rng: np.random.Generator) -> bytes:
    spans = [m.span() for m in _NUMBER.finditer(data)]
    if not spans:
        return flip_bytes(data, rng)
    k = min(len(spans), int(rng.integers(1, 4)))
    chosen = sorted(int(x) for x in rng.choice(len(spans), size=k, replace=False))
    out, last = [], 0
    for c in chosen:
        s, e = spans[c]
        out += [data[last:s], _BAD_NUMBERS[int(rng.integers(len(_BAD_NUMBERS)))]]
        last = e
    out.append(data[last:])
    return b"".join(out)


def truncate(data: bytes, rng: np.random.Generator) -> bytes:
    return data[: int(rng.integers(len(data) + 1))]


def reencode(data: bytes, rng: np.random.Generator) -> bytes:
    text = data.decode("utf-8", errors="replace")
    how = int(rng.integers(6))
    if how == 0:
        return text.encode("utf-16")
    if how == 1:
        return text.encode("utf-16-le")
    if how == 2:
        return b"\xef\xbb\xbf" + data  # UTF-8 byte-order mark
    if how == 3:
        return ("\u00e9\u00fc " + text).encode("latin-1", errors="replace")
    i = int(rng.integers(len(data) + 1))
    bad = (b"\xff\xfe", b"\xc3\x28", b"\xed\xa0\x80", b"\x80", b"\xf4\x90\x80\x80")
    return data[:i] + bad[int(rng.integers(len(bad)))] + data[i:]


def insert_nul(data: bytes, rng: np.random.Generator) -> bytes:
    i = int(rng.integers(len(data) + 1))
    return data[:i] + b"\x00" * int(rng.integers(1, 4)) + data[i:]


def splice_tokens(data: bytes, rng: np.random.Generator) -> bytes:
    """A token of the file copied to a random place (names and keywords where they do not go)."""
    toks = re.findall(rb"[^\s:,{}\[\]()]+|[:,{}\[\]()]", data)
    if not toks:
        return insert_nul(data, rng)
    t = toks[int(rng.integers(len(toks)))]
    i = int(rng.integers(len(data) + 1))
    return data[:i] + b" " + t + b" " + data[i:]


def empty(data: bytes, rng: np.random.Generator) -> bytes:
    return [b"", b"\n", b" ", b"\x00", b"{}", b"[]", b"null"][int(rng.integers(7))]


MUTATORS: dict[str, Callable[[bytes, np.random.Generator], bytes]] = {
    "flip": flip_bytes, "drop-lines": drop_lines, "dup-lines": duplicate_lines,
    "swap-lines": swap_lines, "numbers": replace_numbers, "numbers2": replace_numbers,
    "truncate": truncate, "encoding": reencode, "nul": insert_nul, "splice": splice_tokens,
}


def mutate(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """One to three mutations of ``data``, and their names."""
    if rng.random() < 0.01:
        return empty(data, rng), "empty"
    names = list(MUTATORS)
    done = []
    for _ in range(int(rng.integers(1, 4))):
        name = names[int(rng.integers(len(names)))]
        data = MUTATORS[name](data, rng)
        done.append(name)
    return data, "+".join(done)


def mutate_npz(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """Arrays of a policy's npz changed: dropped, reshaped, NaN, wrong type, out of range."""
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    key = sorted(arrays)[int(rng.integers(len(arrays)))]
    a = arrays[key]
    how = int(rng.integers(8))
    kinds = ("drop", "reshape", "nan", "float->str", "huge", "negative", "empty", "scalar")
    if how == 0:
        del arrays[key]
    elif how == 1:
        arrays[key] = a.reshape(-1)[: max(0, a.size - 1)]
    elif how == 2:
        b = a.astype(float)
        if b.size:
            b.reshape(-1)[int(rng.integers(b.size))] = np.nan
        arrays[key] = b
    elif how == 3:
        arrays[key] = a.astype(str)
    elif how == 4:
        b = a.astype(np.int64) if a.dtype.kind in "iub" else a.copy()
        if b.size:
            b.reshape(-1)[int(rng.integers(b.size))] = 2**62 if b.dtype.kind in "iu" else 1e308
        arrays[key] = b
    elif how == 5:
        b = a.astype(np.int64) if a.dtype.kind in "iub" else a.copy()
        if b.size:
            b.reshape(-1)[int(rng.integers(b.size))] = -3
        arrays[key] = b
    elif how == 6:
        arrays[key] = np.zeros((0,) + a.shape[1:], dtype=a.dtype)
    else:
        arrays[key] = np.array(7)
    out = io.BytesIO()
    np.savez(out, **arrays)
    return out.getvalue(), f"npz-{kinds[how]}:{key}"


# -- seeds and readers --------------------------------------------------------------------------


@dataclass
class Seed:
    """An input: files by name, the one the reader is given, and a label for the table."""

    label: str
    files: dict[str, bytes]
    entry: str


@dataclass
class Reader:
    name: str
    seeds: list[Seed]
    load: Callable[[Path], Any]
    text_format: bool = True


def _quiet(call: Callable[[], Any]) -> Any:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return call()


def _shared_pomdp_files(max_bytes: int) -> list[Path]:
    if not SHARED_MODELS.is_dir():
        return []
    files = [*SHARED_MODELS.glob("*/*.pomdp"), *SHARED_MODELS.glob("*/*.POMDP")]
    return sorted((f for f in files if f.stat().st_size <= max_bytes),
                  key=lambda f: (f.stat().st_size, str(f)))


def build_reader(name: str, work: Path, *, max_seed_bytes: int = 100_000,
                 max_shared: int | None = None) -> Reader | None:
    """The seeds and the load function of one reader (None: the reader is not available)."""
    from toolkit.errors import IltlError  # noqa: F401  (imported before the worker forks)

    work.mkdir(parents=True, exist_ok=True)
    if name == "pomdp":
        from toolkit.cassandra import read_pomdp
        from toolkit.cli import main as cli_main

        seeds = []
        for dom in ("tiger", "gridworld", "reachavoid", "patrol", "rocksample:4,4"):
            out = work / f"{dom.replace(':', '_').replace(',', '_')}.pomdp"
            argv = ["domain", dom, "-o", str(out)]
            _quiet(lambda: cli_main(argv))  # noqa: B023  (called at once)
            if out.exists() and out.stat().st_size <= max_seed_bytes:
                seeds.append(Seed(f"domain:{dom}", {"case.pomdp": out.read_bytes()},
                                  "case.pomdp"))
        shared = _shared_pomdp_files(max_seed_bytes)
        for f in shared[:max_shared]:
            seeds.append(Seed(f"shared:{f.name}", {"case.pomdp": f.read_bytes()}, "case.pomdp"))
        return Reader(name, seeds, lambda p: read_pomdp(p))
    if name == "hoa":
        from automata.hoa import from_hoa
        from automata.translator import translate

        seeds = [Seed(f"to_hoa:{f}", {"case.hoa": translate(f).to_hoa().encode()}, "case.hoa")
                 for f in HOA_FORMULAS]
        # from_hoa reads text: bytes that are not UTF-8 reach it as lone surrogates. (The
        # command line's own decoding is checked by tests/test_fuzz_readers.py.)
        return Reader(name, seeds, lambda p: from_hoa(
            p.read_bytes().decode("utf-8", "surrogateescape"), file=str(p)))
    if name == "iltl":
        from automata.syntax import parse

        seeds = [Seed(f"formula:{f}", {"formula.txt": f.encode()}, "formula.txt")
                 for f in FORMULAS]
        return Reader(name, seeds,
                      lambda p: parse(p.read_bytes().decode("utf-8", "surrogateescape")))
    if name in ("learned", "fsc", "sarsop"):
        from automata.translator import translate
        from toolkit.cli import load_policy
        from toolkit.domains import exact_landmark_gridworld, tiger
        from toolkit.product import product

        tprod = product(tiger(), translate("true"))
        if name == "learned":
            from toolkit.learner import learn

            prod = product(exact_landmark_gridworld(**GRID), translate(LEARN_FORMULA))
            pol = learn(prod, rng=np.random.default_rng(0)).policy
            js, npz = pol.save(work / "pol")
            seeds = [Seed("LearnedPolicy.save", {"pol.json": js.read_bytes(),
                                                 "pol.npz": npz.read_bytes()}, "pol.json")]
            return Reader(name, seeds, lambda p: load_policy(str(p), prod))
        if name == "fsc":
            fsc2 = {"kind": "finite-state-controller", "nodes": [
                {"action": "listen", "next": {"tiger-left": 0, "tiger-right": 0}}]}
            seeds = [Seed("fsc:tiger", {"fsc.json": json.dumps(TIGER_FSC, indent=1).encode()},
                          "fsc.json"),
                     Seed("fsc:tiger-1", {"fsc.json": json.dumps(fsc2).encode()}, "fsc.json")]
            return Reader(name, seeds, lambda p: load_policy(str(p), tprod))
        from toolkit.policy import alpha_policy, write_sarsop_policy

        write_sarsop_policy(alpha_policy([[-1.5, 10.0], [10.0, -1.5], [0.25, 0.125]], [1, 2, 0]),
                            work / "t.policy", "tiger")
        seeds = [Seed("write_sarsop_policy", {"case.policy": (work / "t.policy").read_bytes()},
                      "case.policy")]
        return Reader(name, seeds, lambda p: load_policy(str(p), tprod))
    if name in ("prism", "drn"):
        try:
            import stormpy.examples.files as ex  # type: ignore[import-not-found,unused-ignore]

            from toolkit.prism import read_drn, read_prism
        except ImportError:
            return None
        if name == "prism":
            src = Path(ex.prism_pomdp_maze)
            seeds = [Seed(f"stormpy:{src.name}", {"case.prism": src.read_bytes()}, "case.prism")]
            return Reader(name, seeds, lambda p: _quiet(lambda: read_prism(p, discount=0.9)))
        src = Path(ex.drn_pomdp_maze)
        seeds = [Seed(f"stormpy:{src.name}", {"case.drn": src.read_bytes()}, "case.drn")]
        return Reader(name, seeds, lambda p: _quiet(lambda: read_drn(p)))
    raise ValueError(f"unknown reader {name!r}")


@dataclass
class Case:
    files: dict[str, bytes]
    entry: str
    mutation: str


def make_case(reader: Reader, seed: int, index: int) -> Case:
    """Case ``index`` of ``reader``: the same bytes for the same ``seed`` in every run."""
    rng = np.random.default_rng([seed, READERS.index(reader.name), index])
    s = reader.seeds[int(rng.integers(len(reader.seeds)))]
    files = dict(s.files)
    target = s.entry
    npz = [k for k in files if k.endswith(".npz")]
    if npz and rng.random() < 0.4:
        target = npz[0]
        if rng.random() < 0.5:
            data, how = mutate_npz(files[target], rng)
            files[target] = data
            return Case(files, s.entry, f"{s.label} {target}:{how}")
    files[target], how = mutate(files[target], rng)
    return Case(files, s.entry, f"{s.label} {target}:{how}")


# -- running -----------------------------------------------------------------------------------


class _Timeout(BaseException):
    pass


def _on_alarm(signum: int, frame: Any) -> None:
    raise _Timeout


def classify(reader: Reader, exc: BaseException | None, folder: Path) -> tuple[str, str]:
    """The outcome of a case and a one-line description of its exception."""
    from toolkit.errors import FormulaSyntaxError, IltlError, ParseError

    if exc is None:
        return "loaded", ""
    if isinstance(exc, _Timeout):
        return "timeout", ""
    if isinstance(exc, MemoryError):
        return "memory", "MemoryError"
    if isinstance(exc, IltlError):
        msg = str(exc)
        head = msg.splitlines()[0] if msg else ""
        if reader.name == "iltl":
            # A formula has no file; a syntax error shows the caret under its first line.
            ok = isinstance(exc, FormulaSyntaxError) or "\n" not in msg
            ok = ok and (not isinstance(exc, ParseError) or exc.line is not None)
        else:
            ok = "\n" not in msg and str(folder) in msg
        if not ok:
            return "bad error", f"{type(exc).__name__}: {msg[:300]!r}"
        if isinstance(exc, ParseError) and exc.line is None and reader.text_format:
            return "error, no line", head[:200]
        return "error", head[:200]
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
    return "traceback", f"{type(exc).__name__}: {str(exc)[:200]}{where}"


def run_case(reader: Reader, case: Case, folder: Path, timeout: float) -> tuple[str, str, float]:
    """Write ``case`` into ``folder`` and run the reader on it under a SIGALRM watchdog."""
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    for k, v in case.files.items():
        (folder / k).write_bytes(v)
    exc: BaseException | None = None
    old = signal.signal(signal.SIGALRM, _on_alarm)
    t = time.perf_counter()
    try:
        signal.setitimer(signal.ITIMER_REAL, timeout)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                reader.load(folder / case.entry)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
    except BaseException as e:  # noqa: BLE001  (every exception is an outcome here)
        if isinstance(e, KeyboardInterrupt):
            raise
        exc = e
    finally:
        signal.signal(signal.SIGALRM, old)
    seconds = time.perf_counter() - t
    outcome, what = classify(reader, exc, folder)
    return outcome, what, seconds


def _max_rss_kb() -> int:
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def _vm_size() -> int | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _worker(conn: Any, reader: Reader, seed: int, start: int, stop: int, timeout: float,
            memory_mb: int, work: Path) -> None:
    vm = _vm_size()
    if vm is not None and memory_mb > 0:
        limit = vm + memory_mb * 2**20
        with contextlib.suppress(ValueError, OSError):
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    devnull = os.open(os.devnull, os.O_WRONLY)  # Storm writes to the C streams
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    for i in range(start, stop):
        before = _max_rss_kb()
        case = make_case(reader, seed, i)
        outcome, what, seconds = run_case(reader, case, work / f"case-{os.getpid()}", timeout)
        conn.send((i, outcome, case.mutation, what, seconds, _max_rss_kb() - before))
    conn.send(None)
    conn.close()


@dataclass
class Stats:
    reader: str
    cases: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    slowest: float = 0.0
    slowest_case: str = ""
    rss_kb: int = 0
    examples: list[tuple[int, str, str, str]] = field(default_factory=list)

    def add(self, i: int, outcome: str, mutation: str, what: str, seconds: float,
            rss_kb: int) -> None:
        self.cases += 1
        self.counts[outcome] = self.counts.get(outcome, 0) + 1
        if seconds > self.slowest:
            self.slowest, self.slowest_case = seconds, f"#{i} {mutation}"
        self.rss_kb = max(self.rss_kb, rss_kb)
        if outcome in FAILURES or (outcome == "error, no line" and self.counts[outcome] <= 3):
            self.examples.append((i, outcome, mutation, what))

    @property
    def failures(self) -> int:
        return sum(self.counts.get(k, 0) for k in FAILURES)


def run_reader(reader: Reader, cases: int, *, seed: int = 0, timeout: float = 10.0,
               memory_mb: int = 2048, work: Path, start: int = 0) -> Stats:
    """Cases ``start .. start + cases - 1`` of ``reader`` in forked workers (module docstring)."""
    ctx = mp.get_context("fork")
    st = Stats(reader.name)
    i, stop = start, start + cases
    while i < stop:
        recv, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_worker, args=(send, reader, seed, i, stop, timeout,
                                                 memory_mb, work), daemon=True)
        proc.start()
        send.close()
        while True:
            msg: Any = None
            alive = False
            try:
                if recv.poll(timeout + 30):
                    msg = recv.recv()
                    alive = True
            except (EOFError, OSError):
                alive = False
            if not alive:  # died (crash) or stuck past the watchdog (timeout)
                hung = proc.is_alive()
                proc.kill()
                proc.join()
                st.add(i, "timeout" if hung else "crash", make_case(reader, seed, i).mutation,
                       "" if hung else f"exit code {proc.exitcode}", timeout if hung else 0.0,
                       0)
                i += 1
                break
            if msg is None:
                proc.join()
                i = stop
                break
            st.add(*msg)
            i = msg[0] + 1
        recv.close()
    return st


def save_failures(reader: Reader, st: Stats, seed: int, folder: Path) -> None:
    for i, outcome, _mutation, what in st.examples:
        if outcome not in FAILURES:
            continue
        case = make_case(reader, seed, i)
        d = folder / f"{reader.name}-{i:05d}-{outcome.replace(' ', '-')}"
        d.mkdir(parents=True, exist_ok=True)
        for k, v in case.files.items():
            (d / k).write_bytes(v)
        (d / "README.txt").write_text(f"reader {reader.name}, seed {seed}, case {i}\n"
                                      f"mutation {case.mutation}\n{outcome}: {what}\n")


def iter_readers(names: list[str], work: Path, max_seed_bytes: int,
                 max_shared: int | None = None) -> Iterator[Reader | str]:
    for name in names:
        r = build_reader(name, work / name, max_seed_bytes=max_seed_bytes,
                         max_shared=max_shared)
        yield r if r is not None else name


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=10_000, help="cases per reader (10000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--readers", nargs="+", default=list(READERS), choices=READERS)
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds per case (10)")
    ap.add_argument("--memory-mb", type=int, default=2048,
                    help="address space a worker may add (2048; 0: no limit)")
    ap.add_argument("--max-seed-bytes", type=int, default=100_000,
                    help="largest shared model file used as a seed (100000)")
    ap.add_argument("--save", type=Path, default=None, help="write failing cases here")
    ap.add_argument("--examples", type=int, default=5, help="failures shown per reader (5)")
    args = ap.parse_args(argv)
    print("command:", " ".join([Path(sys.executable).name, *sys.argv]))
    print("load average at start: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()),
          f"({os.cpu_count()} CPUs)")
    if not SHARED_MODELS.is_dir():
        print(f"note: {SHARED_MODELS} not found; .pomdp seeds are the built-in domains only")
    cols = ("loaded", "error", "error, no line", *FAILURES)
    head = f"{'reader':<8} {'seeds':>5} {'cases':>6} " + " ".join(
        f"{c:>{max(len(c), 6)}}" for c in cols) + \
        f" {'slowest s':>9} {'max RSS MB':>10} {'wall s':>7}"
    rows: list[tuple[str, Stats | None]] = []
    failing = 0
    with tempfile.TemporaryDirectory(prefix="iltl-fuzz-") as tmp:
        for r in iter_readers(args.readers, Path(tmp), args.max_seed_bytes):
            if isinstance(r, str):
                rows.append((f"{r:<8} (skipped: stormpy does not import)", None))
                continue
            t = time.perf_counter()
            st = run_reader(r, args.cases, seed=args.seed, timeout=args.timeout,
                            memory_mb=args.memory_mb, work=Path(tmp) / r.name)
            wall = time.perf_counter() - t
            line = f"{r.name:<8} {len(r.seeds):>5} {st.cases:>6} " + " ".join(
                f"{st.counts.get(c, 0):>{max(len(c), 6)}}" for c in cols) + \
                f" {st.slowest:>9.3f} {st.rss_kb / 1024:>10.1f} {wall:>7.1f}"
            rows.append((line, st))
            print(line, flush=True)
            failing += st.failures
            if args.save is not None and st.examples:
                save_failures(r, st, args.seed, args.save)
    print()
    print(head)
    for line, _ in rows:
        print(line)
    print("load average at end: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    for _, done in rows:
        if done is None:
            continue
        print(f"{done.reader}: slowest case {done.slowest:.3f} s ({done.slowest_case})")
        for i, outcome, mutation, what in done.examples[: args.examples]:
            print(f"  #{i} {outcome} [{mutation}] {what}")
    print(f"{failing} failing cases" + (f" (saved under {args.save})" if args.save and failing
                                        else ""))
    return 1 if failing else 0


if __name__ == "__main__":
    raise SystemExit(main())
