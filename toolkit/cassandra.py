"""Reader and writer for Tony Cassandra's ``.pomdp`` file format.

The whole format is supported (see ``docs/file-format.md``):

* preamble: ``discount:``, ``values: reward|cost``, ``states:``/``actions:``/``observations:`` as
  a count or a list of names, ``start:`` as a distribution, a state, ``uniform``,
  ``start include:`` and ``start exclude:``;
* ``T:``, ``O:`` and ``R:`` entries in all three shapes (single entry, row, matrix), ``*``
  wildcards, the ``identity`` and ``uniform`` matrices, and the ``reset`` row of pomdp-solve
  and gym-pomdps (the row becomes the start distribution);
* ``R: a : s : s' : o`` rewards, reduced to ``R[a, s]`` by expectation over ``s'`` and ``o``;
  ``values: cost`` negates them;
* comments ``#`` to the end of the line. A comment of the form ``#@region NAME: s1 s2 ...``
  names a region of states; other readers ignore it, :func:`write_pomdp` writes it.

Later entries override earlier ones, cell by cell, as in pomdp-solve. Entities are referred to
by name or by 0-based index. Parse errors are :class:`toolkit.errors.ParseError` and say
``file:line:column: what was expected``.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from toolkit.errors import ModelError, ParseError
from toolkit.fileio import atomic_write_text
from toolkit.model import DENSE_LIMIT, POMDP, Storage, renormalize_rows

_TOKEN = re.compile(r"[^\s:]+|:")
_COMMENT = re.compile(r"#[^\n]*")
_REGION = re.compile(r"^[ \t]*#@region[ \t]+([^\s:]+)[ \t]*:([^\n]*)$", re.MULTILINE)
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_INT = re.compile(r"\d+")
_PREAMBLE = ("discount", "values", "states", "actions", "observations", "start")
_ENTRY = ("T", "O", "R")

#: The largest count ``states:``, ``actions:`` and ``observations:`` may give (a count makes
#: that many names and per-action arrays: a mistyped huge one must not exhaust the memory).
_MAX_COUNT = {"states": 2**21, "actions": 2**16, "observations": 2**20}

#: A block write of zeros larger than this many cells is kept as a "clear" event in the sparse
#: path instead of being expanded cell by cell.
_MAX_EXPANSION = 50_000_000

Sel = int | slice  # one index, or ``slice(None)`` for the wildcard '*'
_ALL = slice(None)


class PomdpFileWarning(UserWarning):
    """A file deviates from the format in a way the reader tolerates (e.g. missing discount)."""


def read_pomdp(
    path: str | os.PathLike[str],
    *,
    renormalize: bool = False,
    storage: Storage = "auto",
) -> POMDP:
    """Read a ``.pomdp`` file into a validated :class:`POMDP`.

    ``renormalize=True`` divides rows of T, O and the start distribution by their sums, for the
    many classic files whose probabilities are rounded to a few digits. Errors in the file raise
    :class:`ParseError` (``file:line:column: message``); a file that parses but is not a valid
    model raises :class:`ModelError` naming the file and the offending row.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as e:
        raise ParseError(f"cannot read: {e.strerror}", file=str(p)) from None
    return parse_pomdp(text, file=str(p), renormalize=renormalize, storage=storage, name=p.stem)


def parse_pomdp(
    text: str,
    *,
    file: str = "<string>",
    renormalize: bool = False,
    storage: Storage = "auto",
    name: str = "",
) -> POMDP:
    """Parse the text of a ``.pomdp`` file; see :func:`read_pomdp`."""
    parser = _Parser(text, file)
    raw = parser.parse()
    try:
        return raw.build(renormalize=renormalize, storage=storage, name=name)
    except ModelError as e:
        raise ModelError(f"{file}: {e}") from None


# -- tokens ------------------------------------------------------------------------------------


class _Parser:
    def __init__(self, text: str, file: str) -> None:
        self.text = text
        self.file = file
        self.stripped = _COMMENT.sub("", text)
        self.tok: list[str] = _TOKEN.findall(self.stripped)
        self.n = len(self.tok)
        self.pos = 0
        self.raw = _RawModel()
        self.extra_colon_warned = False

    # Locating a token is only needed for an error, so positions are not kept while tokenizing.
    def _where(self, index: int) -> tuple[int, int]:
        if index >= self.n:
            lines = self.stripped.split("\n")
            return len(lines), len(lines[-1]) + 1
        it: Iterator[re.Match[str]] = _TOKEN.finditer(self.stripped)
        for k, m in enumerate(it):
            if k == index:
                start = m.start()
                line = self.stripped.count("\n", 0, start) + 1
                col = start - (self.stripped.rfind("\n", 0, start) + 1) + 1
                return line, col
        raise AssertionError("token index beyond the end")

    def error(self, message: str, index: int | None = None) -> ParseError:
        i = self.pos if index is None else index
        line, col = self._where(i)
        found = repr(self.tok[i]) if i < self.n else "end of file"
        return ParseError(f"{message}, found {found}", file=self.file, line=line, column=col)

    def peek(self, k: int = 0) -> str | None:
        i = self.pos + k
        return self.tok[i] if i < self.n else None

    def next(self) -> str:
        if self.pos >= self.n:
            raise self.error("unexpected end of file")
        t = self.tok[self.pos]
        self.pos += 1
        return t

    def colon(self, after: str) -> None:
        if self.peek() != ":":
            raise self.error(f"expected ':' after {after}")
        self.pos += 1

    def number(self, what: str) -> float:
        if self.peek() == ":" and _NUMBER.fullmatch(self.peek(1) or ""):
            # POMDPFiles.jl writes "T: a : s : s' : p"; accept the extra colon.
            if not self.extra_colon_warned:
                warnings.warn(f"{self.file}: ':' before a number read as white space",
                              PomdpFileWarning, stacklevel=5)
                self.extra_colon_warned = True
            self.pos += 1
        t = self.peek()
        if t is None or not _NUMBER.fullmatch(t):
            raise self.error(f"expected a number ({what})")
        self.pos += 1
        return float(t)

    def numbers(self, count: int, what: str) -> np.ndarray:
        toks = self.tok[self.pos : self.pos + count]
        for k, t in enumerate(toks):
            if not _NUMBER.fullmatch(t):
                raise self.error(f"expected a number ({what}, {count} numbers)", self.pos + k)
        if len(toks) < count:
            raise self.error(f"expected {count} numbers ({what}), file ends after {len(toks)}",
                             self.n)
        self.pos += count
        return np.array(toks, dtype=float)

    def at_section(self, k: int = 0) -> bool:
        """Whether the token at pos+k starts a preamble item or an entry."""
        t = self.peek(k)
        if t is None:
            return True
        nxt = self.peek(k + 1)
        if t in _ENTRY or t in _PREAMBLE:
            return nxt == ":" or (t == "start" and nxt in ("include", "exclude"))
        return False

    # -- grammar -------------------------------------------------------------------------------

    def parse(self) -> _RawModel:
        raw = self.raw
        for m in _REGION.finditer(self.text):
            raw.region_specs.append((m.group(1), m.group(2).split(), m.start()))
        while self.pos < self.n:
            t = self.tok[self.pos]
            if t in _ENTRY and self.peek(1) == ":":
                self._require_sizes()
                self.pos += 2
                {"T": self._transition, "O": self._observation, "R": self._reward}[t]()
            elif t in _PREAMBLE and self.at_section():
                if raw.seen_entry:
                    raise self.error(f"'{t}:' must come before the T:, O: and R: entries")
                if t in raw.given:
                    raise self.error(f"'{t}:' given a second time")
                raw.given.add(t)
                self.pos += 1
                getattr(self, "_" + t)()
            else:
                raise self.error(self._keywords_expected())
        if raw.states is None or raw.actions is None or raw.observations is None:
            missing = [k for k in ("states", "actions", "observations") if getattr(raw, k) is None]
            raise ParseError(f"missing {', '.join(k + ':' for k in missing)}", file=self.file)
        return raw

    @staticmethod
    def _keywords_expected() -> str:
        return "expected 'T:', 'O:', 'R:' or one of " + ", ".join(f"'{k}:'" for k in _PREAMBLE)

    def _discount(self) -> None:
        self.colon("'discount'")
        self.raw.discount = self.number("the discount factor")

    def _values(self) -> None:
        self.colon("'values'")
        t = self.peek()
        if t in ("reward", "cost"):
            self.raw.values = t
        elif t == "rewards":
            warnings.warn(f"{self.file}: 'values: rewards' read as 'values: reward'",
                          PomdpFileWarning, stacklevel=4)
            self.raw.values = "reward"
        else:
            raise self.error("expected 'reward' or 'cost' after 'values:'")
        self.pos += 1

    def _names(self, kind: str) -> tuple[str, ...]:
        self.colon(f"'{kind}'")
        first = self.peek()
        if first is not None and _INT.fullmatch(first) and self.at_section(1):
            self.pos += 1
            count = int(first) if len(first) <= 12 else _MAX_COUNT[kind] + 1
            if count < 1:
                raise self.error(f"the number of {kind} must be at least 1", self.pos - 1)
            if count > _MAX_COUNT[kind]:
                raise self.error(f"the number of {kind} must be at most {_MAX_COUNT[kind]}",
                                 self.pos - 1)
            return tuple(str(i) for i in range(count))
        names: list[str] = []
        while not self.at_section():
            if self.peek(1) == ":":
                if names and names[-1] in (*_ENTRY, *_PREAMBLE):
                    raise self.error(f"expected ':' after '{names[-1]}'", self.pos - 1)
                raise self.error(self._keywords_expected())
            t = self.next()
            if t == ":":
                raise self.error(f"expected a name in the list of {kind}", self.pos - 1)
            names.append(t)
        if not names:
            raise self.error(f"expected a count or a list of names after '{kind}:'")
        seen: set[str] = set()
        for k, nm in enumerate(names):
            if nm in seen or nm == "*":
                what = "duplicate" if nm in seen else "reserved"
                raise self.error(f"{what} name {nm!r} in '{kind}:'", self.pos - len(names) + k)
            seen.add(nm)
        return tuple(names)

    def _states(self) -> None:
        self.raw.states = self._names("states")
        self.raw.state_ids = {n: i for i, n in enumerate(self.raw.states)}

    def _actions(self) -> None:
        self.raw.actions = self._names("actions")
        self.raw.action_ids = {n: i for i, n in enumerate(self.raw.actions)}

    def _observations(self) -> None:
        self.raw.observations = self._names("observations")
        self.raw.obs_ids = {n: i for i, n in enumerate(self.raw.observations)}

    def _start(self) -> None:
        raw = self.raw
        if raw.states is None:
            raise self.error("'start' must come after 'states:'", self.pos - 1)
        n_s = len(raw.states)
        mode = self.peek()
        if mode in ("include", "exclude"):
            self.pos += 1
            self.colon(f"'start {mode}'")
            chosen: list[int] = []
            while not self.at_section():
                chosen.append(self._index("state", raw.states, raw.state_ids))
            if not chosen:
                raise self.error(f"expected states after 'start {mode}:'")
            mask = np.zeros(n_s, dtype=bool)
            mask[chosen] = True
            if mode == "exclude":
                mask = ~mask
            if not mask.any():
                raise self.error("'start exclude:' excludes every state", self.pos - 1)
            raw.p0 = mask / mask.sum()
            return
        self.colon("'start'")
        t = self.peek()
        if t == "uniform":
            self.pos += 1
            raw.p0 = np.full(n_s, 1.0 / n_s)
        elif t is not None and _NUMBER.fullmatch(t) and not (
            _INT.fullmatch(t) and self.at_section(1) and n_s > 1
        ):
            raw.p0 = self.numbers(n_s, "the start distribution over the states")
        else:
            p0 = np.zeros(n_s)
            p0[self._index("state", raw.states, raw.state_ids)] = 1.0
            raw.p0 = p0

    def _require_sizes(self) -> None:
        raw = self.raw
        if raw.states is None or raw.actions is None or raw.observations is None:
            raise self.error("'states:', 'actions:' and 'observations:' must come before entries")
        if not raw.seen_entry:
            raw.begin_entries()

    def _index(self, kind: str, names: tuple[str, ...], ids: dict[str, int]) -> int:
        t = self.next()
        i = ids.get(t)
        if i is not None:
            return i
        i = _small_index(t, len(names))
        if i is not None:
            return i
        shown = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
        raise self.error(f"expected a {kind} name or index (one of {shown})", self.pos - 1)

    def _sel(self, kind: str) -> Sel:
        if self.peek() == "*":
            self.pos += 1
            return _ALL
        raw = self.raw
        if kind == "action":
            return self._index(kind, raw.actions, raw.action_ids)  # type: ignore[arg-type]
        if kind == "state":
            return self._index(kind, raw.states, raw.state_ids)  # type: ignore[arg-type]
        return self._index(kind, raw.observations, raw.obs_ids)  # type: ignore[arg-type]

    def _transition(self) -> None:
        raw, start = self.raw, self.pos - 2
        n_s = raw.n_s
        a = self._sel("action")
        if self.peek() == ":":
            self.pos += 1
            s = self._sel("state")
            if self.peek() == ":":
                self.pos += 1
                s2 = self._sel("state")
                raw.write_T(a, s, s2, self.number("a transition probability"), start)
                return
            t = self.peek()
            if t == "uniform":
                self.pos += 1
                raw.write_T(a, s, _ALL, np.full(n_s, 1.0 / n_s), start)
            elif t == "reset":
                self.pos += 1
                raw.write_T(a, s, _ALL, raw.start_distribution(), start)
            else:
                raw.write_T(a, s, _ALL, self.numbers(n_s, "a row of T"), start)
            return
        t = self.peek()
        if t == "identity":
            self.pos += 1
            raw.write_T_identity(a, start)
        elif t == "uniform":
            self.pos += 1
            raw.write_T(a, _ALL, _ALL, np.full((n_s, n_s), 1.0 / n_s), start)
        elif t == "reset":
            self.pos += 1
            raw.write_T(a, _ALL, _ALL, np.tile(raw.start_distribution(), (n_s, 1)), start)
        else:
            m = self.numbers(n_s * n_s, "the matrix of T").reshape(n_s, n_s)
            raw.write_T(a, _ALL, _ALL, m, start)

    def _observation(self) -> None:
        raw = self.raw
        n_s, n_o = raw.n_s, raw.n_o
        a = self._sel("action")
        if self.peek() == ":":
            self.pos += 1
            s2 = self._sel("state")
            if self.peek() == ":":
                self.pos += 1
                o = self._sel("observation")
                raw.Z[a, s2, o] = self.number("an observation probability")
                return
            if self.peek() == "uniform":
                self.pos += 1
                raw.Z[a, s2, :] = 1.0 / n_o
            else:
                raw.Z[a, s2, :] = self.numbers(n_o, "a row of O")
            return
        t = self.peek()
        if t == "uniform":
            self.pos += 1
            raw.Z[a, :, :] = 1.0 / n_o
        elif t == "identity":
            if n_s != n_o:
                raise self.error("'identity' observations need as many observations as states")
            self.pos += 1
            raw.Z[a, :, :] = np.eye(n_s)
        else:
            raw.Z[a, :, :] = self.numbers(n_s * n_o, "the matrix of O").reshape(n_s, n_o)

    def _reward(self) -> None:
        raw = self.raw
        n_s, n_o = raw.n_s, raw.n_o
        a = self._sel("action")
        self.colon("the action")
        s = self._sel("state")
        if self.peek() != ":":
            m = self.numbers(n_s * n_o, "the reward matrix over end states and observations")
            raw.write_R(a, s, _ALL, _ALL, m.reshape(n_s, n_o))
            return
        self.pos += 1
        s2 = self._sel("state")
        if self.peek() != ":":
            raw.write_R(a, s, s2, _ALL, self.numbers(n_o, "a row of rewards over observations"))
            return
        self.pos += 1
        o = self._sel("observation")
        raw.write_R(a, s, s2, o, self.number("a reward"))


# -- accumulating entries ----------------------------------------------------------------------


@dataclass
class _RawModel:
    """What the file says, before reduction to a POMDP. Later writes override earlier ones."""

    discount: float | None = None
    values: str = "reward"
    states: tuple[str, ...] | None = None
    actions: tuple[str, ...] | None = None
    observations: tuple[str, ...] | None = None
    p0: np.ndarray | None = None
    region_specs: list[tuple[str, list[str], int]] = field(default_factory=list)
    seen_entry: bool = False
    given: set[str] = field(default_factory=set)
    state_ids: dict[str, int] = field(default_factory=dict)
    action_ids: dict[str, int] = field(default_factory=dict)
    obs_ids: dict[str, int] = field(default_factory=dict)

    def begin_entries(self) -> None:
        assert self.states is not None and self.actions is not None
        assert self.observations is not None
        self.seen_entry = True
        self.n_s, self.n_a, self.n_o = len(self.states), len(self.actions), len(self.observations)
        self.dense = self.n_a * self.n_s * self.n_s <= DENSE_LIMIT
        if self.dense:
            self.T = np.zeros((self.n_a, self.n_s, self.n_s))
        else:
            # Sparse path: cells (flat index a*S*S + s*S + s', value) in write order, in chunks;
            # a large block of zeros is a "clear" event at a position in that order.
            self.cells_i: list[int] = []
            self.cells_v: list[float] = []
            self.chunks: list[tuple[np.ndarray, np.ndarray]] = []
            self.clears: list[tuple[int, Sel, Sel, Sel]] = []
            self.n_cells = 0
        self.Z = np.zeros((self.n_a, self.n_s, self.n_o))
        self.R_base = np.zeros((self.n_a, self.n_s))
        self.R_seq = np.zeros((self.n_a, self.n_s), dtype=np.int64)
        self.R_fine: list[tuple[Sel, Sel, Sel, Sel, Any, int]] = []
        self.seq = 0

    def start_distribution(self) -> np.ndarray:
        return self.p0 if self.p0 is not None else np.full(self.n_s, 1.0 / self.n_s)

    # T -----------------------------------------------------------------------------------------

    def write_T(self, a: Sel, s: Sel, s2: Sel, value: Any, where: int) -> None:
        if self.dense:
            self.T[a, s, s2] = value
            return
        n_s = self.n_s
        if isinstance(a, int) and isinstance(s, int) and isinstance(s2, int):
            self.cells_i.append((a * n_s + s) * n_s + s2)
            self.cells_v.append(value)
            return
        self._flush()
        arr = np.broadcast_to(np.asarray(value, dtype=float), self._block_shape(a, s, s2))
        if not arr.any() and arr.size > n_s:
            self.clears.append((self.n_cells, a, s, s2))
            return
        if arr.size > _MAX_EXPANSION:
            raise ModelError(
                f"an entry expands to {arr.size} transition cells, too many for sparse storage"
            )
        ai, si, s2i = np.meshgrid(
            self._range(a, self.n_a), self._range(s, n_s), self._range(s2, n_s), indexing="ij"
        )
        flat = ((ai * n_s + si) * n_s + s2i).ravel()
        self.chunks.append((flat, np.ascontiguousarray(arr).ravel()))
        self.n_cells += flat.size

    def write_T_identity(self, a: Sel, where: int) -> None:
        if self.dense:
            self.T[a] = np.eye(self.n_s)
            return
        self._flush()
        self.clears.append((self.n_cells, a, _ALL, _ALL))
        for ai in self._range(a, self.n_a):
            d = np.arange(self.n_s)
            self.chunks.append(((ai * self.n_s + d) * self.n_s + d, np.ones(self.n_s)))
            self.n_cells += self.n_s

    @staticmethod
    def _range(x: Sel, n: int) -> np.ndarray:
        return np.array([x]) if isinstance(x, int) else np.arange(n)

    def _block_shape(self, a: Sel, s: Sel, s2: Sel) -> tuple[int, ...]:
        return tuple(1 if isinstance(x, int) else n for x, n in ((a, self.n_a), (s, self.n_s),
                                                                 (s2, self.n_s)))

    def _flush(self) -> None:
        if self.cells_i:
            self.chunks.append((np.array(self.cells_i, dtype=np.int64),
                                np.array(self.cells_v, dtype=float)))
            self.n_cells += len(self.cells_i)
            self.cells_i, self.cells_v = [], []

    def _sparse_T(self) -> list[sp.csr_array]:
        self._flush()
        n_s, n_a = self.n_s, self.n_a
        if self.chunks:
            flat = np.concatenate([c[0] for c in self.chunks])
            vals = np.concatenate([c[1] for c in self.chunks])
        else:
            flat, vals = np.zeros(0, dtype=np.int64), np.zeros(0)
        keep = np.ones(flat.size, dtype=bool)
        for pos, a, s, s2 in self.clears:
            ai, rest = np.divmod(flat[:pos], n_s * n_s)
            si, s2i = np.divmod(rest, n_s)
            inside = np.ones(pos, dtype=bool)
            for sel, idx in ((a, ai), (s, si), (s2, s2i)):
                if isinstance(sel, int):
                    inside &= idx == sel
            keep[:pos] &= ~inside
        flat, vals = flat[keep], vals[keep]
        # The last write of a cell wins: unique over the reversed order keeps the last one.
        uniq, first_in_rev = np.unique(flat[::-1], return_index=True)
        vals = vals[::-1][first_in_rev]
        nz = vals != 0
        uniq, vals = uniq[nz], vals[nz]
        ai, rest = np.divmod(uniq, n_s * n_s)
        si, s2i = np.divmod(rest, n_s)
        mats = []
        for a in range(n_a):
            m = ai == a
            mats.append(sp.csr_array((vals[m], (si[m], s2i[m])), shape=(n_s, n_s)))
        return mats

    # R -----------------------------------------------------------------------------------------

    def write_R(self, a: Sel, s: Sel, s2: Sel, o: Sel, value: Any) -> None:
        self.seq += 1
        if s2 is _ALL and o is _ALL and np.ndim(value) == 0:
            self.R_base[a, s] = value
            self.R_seq[a, s] = self.seq
        else:
            self.R_fine.append((a, s, s2, o, value, self.seq))

    def _expected_R(self, T: list[Any], Z: np.ndarray) -> np.ndarray:
        """R[a, s] = sum over s', o of T[a, s, s'] Z[a, s', o] R(a, s, s', o)."""
        # T and Z rows are distributions here (the model is validated next), so cells that no
        # finer entry overrides contribute exactly base[a, s].
        R = self.R_base.copy()
        for a in range(self.n_a):
            fine = [f for f in self.R_fine if f[0] is _ALL or f[0] == a]
            if not fine:
                continue
            newest = np.zeros(self.n_s, dtype=np.int64)
            for _, s, _, _, _, seq in fine:
                newest[s] = np.maximum(newest[s], seq)
            for s in map(int, np.flatnonzero(newest > self.R_seq[a])):
                base_seq = self.R_seq[a, s]
                cell = np.full((self.n_s, self.n_o), self.R_base[a, s])
                for _, fs, s2, o, value, seq in fine:
                    if seq > base_seq and (fs is _ALL or fs == s):
                        cell[s2, o] = value
                row = T[a][[s], :].toarray()[0] if sp.issparse(T[a]) else T[a][s]
                R[a, s] = row @ (Z[a] * cell).sum(axis=1)
        return R

    # POMDP -------------------------------------------------------------------------------------

    def build(self, *, renormalize: bool, storage: Storage, name: str) -> POMDP:
        assert self.states is not None and self.actions is not None
        assert self.observations is not None
        if not self.seen_entry:
            self.begin_entries()
        if self.discount is None:
            warnings.warn("no 'discount:' in the file; using discount 1.0 as pomdp-solve does",
                          PomdpFileWarning, stacklevel=3)
            discount = 1.0
        else:
            discount = self.discount
        T = [self.T[a] for a in range(self.n_a)] if self.dense else self._sparse_T()
        Z = self.Z
        p0 = self.start_distribution()
        if renormalize:  # before the reduction of R, which needs distributions
            T, Z, p0 = renormalize_rows(T, Z, p0)
        R = self._expected_R(T, Z)
        if self.values == "cost":
            R = -R
        regions: dict[str, list[str | int]] = {}
        for rname, members, _ in self.region_specs:
            regions[rname] = [self.state_ids[m] if m in self.state_ids else _member(m, self.n_s)
                              for m in members]
        return POMDP.create(
            self.states, self.actions, self.observations, T, Z, R, discount, p0,
            regions=regions, name=name, storage=storage,
        )


def _small_index(token: str, n: int) -> int | None:
    """``token`` as an index below ``n``, or None (a digit string too long for any index is
    not turned into a number: int() refuses beyond 4,300 digits)."""
    if _INT.fullmatch(token) and len(token) < 19 and int(token) < n:
        return int(token)
    return None


def _member(token: str, n_s: int) -> int:
    i = _small_index(token, n_s)
    if i is not None:
        return i
    raise ModelError(f"#@region names unknown state {token!r}")


# -- writer ------------------------------------------------------------------------------------

#: Matrices up to this many entries are written as matrices, larger ones entry by entry.
_MATRIX_LIMIT = 1024


def _num(x: float) -> str:
    return repr(float(x))


def _names_line(kind: str, names: tuple[str, ...]) -> str:
    if names == tuple(str(i) for i in range(len(names))):
        return f"{kind}: {len(names)}"
    if len(names) == 1 and _INT.fullmatch(names[0]):
        raise ModelError(f"a single {kind[:-1]} named {names[0]!r} cannot be written "
                         "(it would read as a count)")
    return f"{kind}: " + " ".join(names)


def format_pomdp(model: POMDP) -> str:
    """The model as the text of a ``.pomdp`` file (rewards written as ``values: reward``).

    Numbers are written with ``repr``, so reading the text back gives the same floats.
    """
    n_s, n_o = model.n_states, model.n_observations
    out: list[str] = [f"# {model.name or 'POMDP'} written by iltl", ""]
    for rname, members in model.regions.items():
        out.append(f"#@region {rname}: " + " ".join(model.states[i] for i in members))
    out += [
        f"discount: {_num(model.discount)}",
        "values: reward",
        _names_line("states", model.states),
        _names_line("actions", model.actions),
        _names_line("observations", model.observations),
        "start: " + " ".join(_num(x) for x in model.p0),
        "",
    ]
    st, ob = model.states, model.observations
    for a, act in enumerate(model.actions):
        m = model.T[a]
        if not sp.issparse(m) and n_s * n_s <= _MATRIX_LIMIT:
            out.append(f"T: {act}")
            out += [" ".join(_num(x) for x in row) for row in m]
        else:
            coo = sp.coo_array(m)
            order = np.lexsort((coo.col, coo.row))
            for i, j, v in zip(coo.row[order], coo.col[order], coo.data[order], strict=True):
                out.append(f"T: {act} : {st[i]} : {st[j]} {_num(v)}")
    out.append("")
    same_z = all(np.array_equal(model.Z[0], model.Z[a]) for a in range(model.n_actions))
    for a, act in enumerate(["*"] if same_z else model.actions):
        z = model.Z[a]
        if n_s * n_o <= _MATRIX_LIMIT:
            out.append(f"O: {act}")
            out += [" ".join(_num(x) for x in row) for row in z]
        else:
            for i, j in zip(*np.nonzero(z), strict=True):
                out.append(f"O: {act} : {st[i]} : {ob[j]} {_num(z[i, j])}")
    out.append("")
    for a, act in enumerate(model.actions):
        for i in np.flatnonzero(model.R[a]):
            out.append(f"R: {act} : {st[i]} : * : * {_num(model.R[a, i])}")
    out.append("")
    return "\n".join(out)


def write_pomdp(model: POMDP, path: str | os.PathLike[str]) -> None:
    """Write ``model`` to ``path`` atomically (a temporary file, then a rename)."""
    atomic_write_text(path, format_pomdp(model))
