"""The POMDP model: named states, actions and observations with their probabilities.

A :class:`POMDP` is the paper's tuple ``(S, A, T, p0, r, gamma, O, Omega)`` (section
"Preliminaries"), generalised the usual way:

* ``T[a][s, s']`` -- transition probabilities, one row-stochastic ``S x S`` matrix per action;
  a dense :class:`numpy.ndarray` or a :class:`scipy.sparse.csr_array`, chosen by size;
* ``Z[a, s', o]`` -- probability of observing ``o`` on arriving in ``s'`` after ``a``; the
  paper's ``Omega(s', o)`` is the case where ``Z[a]`` is the same for every action;
* ``R[a, s]`` -- expected immediate reward of ``a`` in ``s``; the paper's ``r(s)`` is the case
  where ``R[a]`` is the same for every action;
* ``discount`` -- the paper's ``gamma``; ``p0`` -- the initial belief.

Models are immutable: the arrays are read-only views and the dataclass is frozen. Validation
happens once, in ``__post_init__``; every error names the offending action, state or
observation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from functools import cached_property
from types import MappingProxyType
from typing import Any, Literal, TypeAlias

import numpy as np
import scipy.sparse as sp

from toolkit.errors import ModelError

Matrix: TypeAlias = "np.ndarray | sp.csr_array"
Storage = Literal["auto", "dense", "sparse"]

#: Rows of T, Z and p0 must sum to 1 within this tolerance (unless renormalised on request).
ROW_SUM_TOL = 1e-9

#: ``storage="auto"`` keeps T dense up to this many entries (A * S * S); 2**24 float64 is 128 MiB.
DENSE_LIMIT = 2**24

#: ... and below it, goes sparse anyway for models of at least this many states whose T has at
#: most SPARSE_DENSITY non-zeros, because the sparse products are then faster.
SPARSE_MIN_STATES = 256
SPARSE_DENSITY = 0.05


def _freeze(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.flags.writeable = False
    return a


def _freeze_sparse(m: sp.csr_array) -> sp.csr_array:
    m = sp.csr_array(m, dtype=float, copy=True)
    m.sum_duplicates()
    m.sort_indices()
    for arr in (m.data, m.indices, m.indptr):
        arr.flags.writeable = False
    return m


def _check_names(kind: str, names: Sequence[str]) -> tuple[str, ...]:
    names = tuple(names)
    if not names:
        raise ModelError(f"a POMDP needs at least one {kind}")
    seen: dict[str, int] = {}
    for i, n in enumerate(names):
        if not isinstance(n, str) or not n:
            raise ModelError(f"{kind} {i}: names must be non-empty strings, got {n!r}")
        if any(c.isspace() for c in n) or ":" in n or "#" in n or n == "*":
            raise ModelError(f"{kind} {i}: name {n!r} contains whitespace, ':' or '#', or is '*'")
        if n in seen:
            raise ModelError(f"duplicate {kind} name {n!r} ({kind}s {seen[n]} and {i})")
        seen[n] = i
    return names


@dataclasses.dataclass(frozen=True, eq=False)
class POMDP:
    """A validated, immutable POMDP. Build one with :meth:`POMDP.create` or a reader."""

    states: tuple[str, ...]
    actions: tuple[str, ...]
    observations: tuple[str, ...]
    T: tuple[Any, ...]
    Z: np.ndarray
    R: np.ndarray
    discount: float
    p0: np.ndarray
    regions: Mapping[str, tuple[int, ...]] = dataclasses.field(
        default_factory=lambda: MappingProxyType({})
    )
    name: str = ""

    # -- construction -------------------------------------------------------------------------

    @classmethod
    def create(
        cls,
        states: Sequence[str] | int,
        actions: Sequence[str] | int,
        observations: Sequence[str] | int,
        T: Any,
        Z: Any,
        R: Any,
        discount: float,
        p0: Any | None = None,
        *,
        regions: Mapping[str, Iterable[int | str]] | None = None,
        name: str = "",
        renormalize: bool = False,
        storage: Storage = "auto",
    ) -> POMDP:
        """Build and validate a model from array-likes.

        ``states``, ``actions`` and ``observations`` are name lists or counts (counts are named
        ``"0"``, ``"1"``, ...). ``T`` is an ``(A, S, S)`` array or a sequence of ``A`` matrices
        (dense or sparse); ``Z`` is ``(A, S, O)``, or ``(S, O)`` for action-independent
        observations (the paper's Omega); ``R`` is ``(A, S)``, or ``(S,)`` for the paper's r(s).
        ``p0`` defaults to uniform. ``regions`` maps a region name to state names or indices.

        ``renormalize=True`` divides each row of T, Z and p0 by its sum (for files written with
        rounded probabilities); rows that sum to 0 are still an error. ``storage`` picks dense
        or sparse T; ``"auto"`` goes sparse for large or sparse models (see ``DENSE_LIMIT``).

        Examples
        --------
        The Tiger problem: listening is right 85% of the time, opening a door resets.

        >>> m = POMDP.create(
        ...     ["tiger-left", "tiger-right"], ["listen", "open-left"], ["hear-left", "hear-right"],
        ...     T=[np.eye(2), np.full((2, 2), 0.5)],
        ...     Z=[[[0.85, 0.15], [0.15, 0.85]], [[0.5, 0.5], [0.5, 0.5]]],
        ...     R=[[-1, -1], [-100, 10]], discount=0.95, regions={"danger": ["tiger-left"]})
        >>> m
        POMDP(2 states, 2 actions, 2 observations, discount=0.95, dense T)
        >>> m.p0, m.region("danger"), m.action_index("open-left")
        (array([0.5, 0.5]), (0,), 1)

        Rows that are not distributions are refused with one line:

        >>> POMDP.create(2, 1, 1, T=[[[0.5, 0.4], [0, 1]]], Z=[[1], [1]], R=[0, 1],
        ...              discount=0.9)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
            ...
        toolkit.errors.ModelError: T[0, 0, :]: transition probabilities sum to 0.9, not 1 ...
        """
        states = _names(states)
        actions = _names(actions)
        observations = _names(observations)
        n_s, n_a = len(states), len(actions)
        mats = _as_matrices(T, n_a)
        Za = np.asarray(Z, dtype=float)
        if Za.ndim == 2:
            Za = np.broadcast_to(Za, (n_a, *Za.shape))
        Ra = np.asarray(R, dtype=float)
        if Ra.ndim == 1:
            Ra = np.broadcast_to(Ra, (n_a, Ra.shape[0]))
        pa = np.full(n_s, 1.0 / n_s) if p0 is None else np.asarray(p0, dtype=float)
        if renormalize:
            mats, Za, pa = renormalize_rows(mats, Za, pa)
        mats = _choose_storage(mats, n_s, storage)
        reg: dict[str, tuple[int, ...]] = {}
        for rname, members in (regions or {}).items():
            idx = []
            for m in members:
                idx.append(_lookup("state", states, m) if isinstance(m, str) else int(m))
            reg[rname] = tuple(sorted(set(idx)))
        return cls(
            states=states,
            actions=actions,
            observations=observations,
            T=tuple(mats),
            Z=Za,
            R=Ra,
            discount=float(discount),
            p0=pa,
            regions=MappingProxyType(reg),
            name=name,
        )

    def __post_init__(self) -> None:
        st = _check_names("state", self.states)
        ac = _check_names("action", self.actions)
        ob = _check_names("observation", self.observations)
        checked = {
            "states": st,
            "actions": ac,
            "observations": ob,
            "T": _checked_transitions(self.T, st, ac),
            "Z": _checked_observations(self.Z, st, ac, ob),
            "R": _checked_rewards(self.R, st, ac),
            "discount": _checked_discount(self.discount),
            "p0": _checked_initial_belief(self.p0, st),
            "regions": _checked_regions(self.regions, len(st)),
        }
        for field, value in checked.items():
            object.__setattr__(self, field, value)

    # -- sizes and names ----------------------------------------------------------------------

    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    @property
    def n_observations(self) -> int:
        return len(self.observations)

    @property
    def is_sparse(self) -> bool:
        """Whether T is stored as scipy.sparse matrices."""
        return sp.issparse(self.T[0])

    def state_index(self, state: int | str) -> int:
        """Index of a state given by name or index; unknown names raise ModelError."""
        return _lookup("state", self.states, state, self._state_ids)

    def action_index(self, action: int | str) -> int:
        return _lookup("action", self.actions, action, self._action_ids)

    def observation_index(self, observation: int | str) -> int:
        return _lookup("observation", self.observations, observation, self._obs_ids)

    def region(self, name: str) -> tuple[int, ...]:
        """State indices of a named region (e.g. ``"hazard"``)."""
        try:
            return self.regions[name]
        except KeyError:
            known = ", ".join(sorted(self.regions)) or "none"
            raise ModelError(f"unknown region {name!r} (regions: {known})") from None

    @cached_property
    def _state_ids(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.states)}

    @cached_property
    def _action_ids(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.actions)}

    @cached_property
    def _obs_ids(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.observations)}

    # -- derived arrays -----------------------------------------------------------------------

    def T_dense(self) -> np.ndarray:
        """T as one dense ``(A, S, S)`` array (refused for models too large to hold densely)."""
        n_s = self.n_states
        if self.n_actions * n_s * n_s > 4 * DENSE_LIMIT:
            raise ModelError(
                f"T of {self.n_actions} x {n_s} x {n_s} is too large to make dense; "
                "use model.T[a] (sparse) instead"
            )
        return np.stack([m.toarray() if sp.issparse(m) else np.asarray(m) for m in self.T])

    @property
    def nnz(self) -> int:
        """Number of non-zero transition probabilities."""
        return int(sum(m.nnz if sp.issparse(m) else np.count_nonzero(m) for m in self.T))

    def with_storage(self, storage: Storage) -> POMDP:
        """The same model with T stored dense or sparse."""
        mats = _choose_storage(list(self.T), self.n_states, storage)
        return dataclasses.replace(self, T=tuple(mats))

    def allclose(self, other: POMDP, atol: float = 1e-12) -> bool:
        """Same names, regions and numbers (within ``atol``), whatever the storage."""
        if (self.states, self.actions, self.observations) != (
            other.states,
            other.actions,
            other.observations,
        ) or dict(self.regions) != dict(other.regions):
            return False
        if abs(self.discount - other.discount) > atol:
            return False
        for x, y in zip(self.T, other.T, strict=True):
            diff = (sp.csr_array(x) - sp.csr_array(y)).data
            if diff.size and np.max(np.abs(diff)) > atol:
                return False
        return bool(
            np.allclose(self.Z, other.Z, rtol=0, atol=atol)
            and np.allclose(self.R, other.R, rtol=0, atol=atol)
            and np.allclose(self.p0, other.p0, rtol=0, atol=atol)
        )

    def __repr__(self) -> str:
        kind = "sparse" if self.is_sparse else "dense"
        label = f"{self.name!r}, " if self.name else ""
        return (
            f"POMDP({label}{self.n_states} states, {self.n_actions} actions, "
            f"{self.n_observations} observations, discount={self.discount:g}, {kind} T)"
        )


# -- helpers -----------------------------------------------------------------------------------


def _names(x: Sequence[str] | int) -> tuple[str, ...]:
    if isinstance(x, int | np.integer):
        if x < 1:
            raise ModelError(f"a count of states, actions or observations must be >= 1, got {x}")
        return tuple(str(i) for i in range(int(x)))
    return tuple(x)


def _lookup(
    kind: str, names: tuple[str, ...], key: int | str, ids: dict[str, int] | None = None
) -> int:
    if isinstance(key, int | np.integer) and not isinstance(key, bool):
        if 0 <= key < len(names):
            return int(key)
        raise ModelError(f"{kind} index {key} out of range 0..{len(names) - 1}")
    ids = ids if ids is not None else {n: i for i, n in enumerate(names)}
    try:
        if not isinstance(key, str):
            raise TypeError
        return ids[key]
    except (KeyError, TypeError):
        shown = ", ".join(names[:10]) + (", ..." if len(names) > 10 else "")
        raise ModelError(f"unknown {kind} {key!r} (known: {shown})") from None


def _checked_transitions(T: Any, st: tuple[str, ...], ac: tuple[str, ...]) -> tuple[Any, ...]:
    """T frozen (dense or sparse, as given), one row-stochastic ``S x S`` matrix per action."""
    n_s, n_a = len(st), len(ac)
    mats = tuple(T)
    if len(mats) != n_a:
        raise ModelError(f"T has {len(mats)} matrices, expected one per action ({n_a})")
    frozen = []
    for a, m in zip(ac, mats, strict=True):
        if m.shape != (n_s, n_s):
            raise ModelError(f"T[{a}] has shape {m.shape}, expected ({n_s}, {n_s})")
        if sp.issparse(m):
            m = _freeze_sparse(m)
            vals, rows = m.data, np.repeat(np.arange(n_s), np.diff(m.indptr))
            cols = m.indices
        else:
            m = _freeze(m)
            rows, cols = np.nonzero(~np.isfinite(m) | (m < 0))
            vals = m[rows, cols]
        bad = np.flatnonzero(~np.isfinite(vals) | (vals < 0))
        if bad.size:
            i = bad[0]
            raise ModelError(
                f"T[{a}, {st[rows[i]]}, {st[cols[i]]}] = {float(vals[i])!r}: "
                "probabilities must be finite and non-negative"
            )
        sums = np.asarray(m.sum(axis=1)).ravel()
        _check_rows(sums, lambda i, a=a: f"T[{a}, {st[i]}, :]", "transition probabilities")
        frozen.append(m)
    return tuple(frozen)


def _checked_observations(
    Z: Any, st: tuple[str, ...], ac: tuple[str, ...], ob: tuple[str, ...]
) -> np.ndarray:
    """Z frozen, ``(A, S, O)`` with rows that are distributions."""
    n_s, n_a, n_o = len(st), len(ac), len(ob)
    Z = _freeze(Z)
    if Z.shape != (n_a, n_s, n_o):
        raise ModelError(f"Z has shape {Z.shape}, expected (A, S, O) = ({n_a}, {n_s}, {n_o})")
    bad_idx = np.argwhere(~np.isfinite(Z) | (Z < 0))
    if bad_idx.size:
        a, s, o = bad_idx[0]
        raise ModelError(
            f"Z[{ac[a]}, {st[s]}, {ob[o]}] = {float(Z[a, s, o])!r}: "
            "probabilities must be finite and non-negative"
        )
    for ai in range(n_a):
        _check_rows(
            Z[ai].sum(axis=1),
            lambda i, ai=ai: f"Z[{ac[ai]}, {st[i]}, :]",
            "observation probabilities",
        )
    return Z


def _checked_rewards(R: Any, st: tuple[str, ...], ac: tuple[str, ...]) -> np.ndarray:
    """R frozen, ``(A, S)`` and finite."""
    R = _freeze(R)
    if R.shape != (len(ac), len(st)):
        raise ModelError(f"R has shape {R.shape}, expected (A, S) = ({len(ac)}, {len(st)})")
    bad_idx = np.argwhere(~np.isfinite(R))
    if bad_idx.size:
        a, s = bad_idx[0]
        raise ModelError(f"R[{ac[a]}, {st[s]}] = {float(R[a, s])!r}: rewards must be finite")
    return R


def _checked_discount(discount: Any) -> float:
    d = float(discount)
    if not (0.0 < d <= 1.0):
        raise ModelError(f"discount = {discount!r}: must lie in (0, 1]")
    return d


def _checked_initial_belief(p0: Any, st: tuple[str, ...]) -> np.ndarray:
    """p0 frozen, a distribution over the states."""
    p0 = _freeze(p0)
    if p0.shape != (len(st),):
        raise ModelError(f"p0 has shape {p0.shape}, expected ({len(st)},)")
    bad = np.flatnonzero(~np.isfinite(p0) | (p0 < 0))
    if bad.size:
        i = int(bad[0])
        raise ModelError(f"p0[{st[i]}] = {float(p0[i])!r}: must be finite and non-negative")
    _check_rows(np.array([p0.sum()]), lambda i: "p0", "initial belief")
    return p0


def _checked_regions(
    regions: Mapping[str, Iterable[int]], n_s: int
) -> MappingProxyType[str, tuple[int, ...]]:
    """Regions as sorted tuples of state indices (read-only mapping)."""
    reg: dict[str, tuple[int, ...]] = {}
    for rname, members in dict(regions).items():
        if not isinstance(rname, str) or not rname:
            raise ModelError(f"region names must be non-empty strings, got {rname!r}")
        idx = tuple(sorted({int(i) for i in members}))
        if idx and (idx[0] < 0 or idx[-1] >= n_s):
            raise ModelError(f"region {rname!r} names state index outside 0..{n_s - 1}")
        reg[rname] = idx
    return MappingProxyType(reg)


def _check_rows(sums: np.ndarray, where: Any, what: str) -> None:
    bad = np.flatnonzero(np.abs(sums - 1.0) > ROW_SUM_TOL)
    if bad.size:
        i = int(bad[0])
        more = f" (and {bad.size - 1} more rows)" if bad.size > 1 else ""
        raise ModelError(
            f"{where(i)}: {what} sum to {float(sums[i])!r}, not 1 within {ROW_SUM_TOL:g}{more}; "
            "pass renormalize=True (--renormalize) to divide rows by their sums"
        )


def _as_matrices(T: Any, n_a: int) -> list[Any]:
    if sp.issparse(T):
        raise ModelError("T must be one matrix per action, not a single sparse matrix")
    if isinstance(T, np.ndarray):
        if T.ndim != 3:
            raise ModelError(f"T has shape {T.shape}, expected (A, S, S)")
        return [T[a] for a in range(T.shape[0])]
    mats = list(T)
    return [m if sp.issparse(m) else np.asarray(m, dtype=float) for m in mats]


def _renormalize_rows(m: Any) -> Any:
    sums = np.asarray(m.sum(axis=1)).ravel()
    scale = 1.0 / np.where(sums > 0, sums, 1.0)
    if sp.issparse(m):
        return sp.csr_array(sp.diags_array(scale) @ m)
    return np.asarray(m) * scale[:, None]


def renormalize_rows(
    mats: list[Any], Z: np.ndarray, p0: np.ndarray
) -> tuple[list[Any], np.ndarray, np.ndarray]:
    """Divide each row of T, Z and p0 by its sum (rows of zeros stay zero, and invalid)."""
    sums = Z.sum(axis=-1, keepdims=True)
    Z = Z / np.where(sums > 0, sums, 1.0)
    if p0.ndim == 1 and p0.sum() > 0:
        p0 = p0 / p0.sum()
    return [_renormalize_rows(m) for m in mats], Z, p0


def _choose_storage(mats: list[Any], n_s: int, storage: Storage) -> list[Any]:
    if storage == "auto":
        nnz = sum(m.nnz if sp.issparse(m) else np.count_nonzero(m) for m in mats)
        total = len(mats) * n_s * n_s
        sparse = total > DENSE_LIMIT or (n_s >= SPARSE_MIN_STATES and nnz <= SPARSE_DENSITY * total)
    elif storage in ("dense", "sparse"):
        sparse = storage == "sparse"
    else:
        raise ModelError(f"storage must be 'auto', 'dense' or 'sparse', got {storage!r}")
    if sparse:
        return [sp.csr_array(m) for m in mats]
    if len(mats) * n_s * n_s > 4 * DENSE_LIMIT:
        raise ModelError(f"T with {n_s} states is too large for dense storage")
    return [m.toarray() if sp.issparse(m) else np.asarray(m, dtype=float) for m in mats]
