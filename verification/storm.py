"""Storm as an oracle: export finite chains and MDPs to Storm's DRN format and check them.

:func:`to_drn` writes a :class:`~verification.mdp.FiniteMDP` (or an explored
:class:`~verification.exact.BeliefGraph`) in Storm's explicit *DRN* format: a ``DTMC`` when
every state has one choice, an ``MDP`` otherwise, with the label ``"acc"`` on accepting states
and ``"init"`` on the initial one. Probabilities are written with ``repr(float)``, the shortest
decimal that reads back as the same double, so Storm sees the numbers this package solved.

:func:`storm_buchi` runs Storm (through ``stormpy``, an optional dependency used by the tests)
on ``P=? [ G F "acc" ]`` (``Pmax=?`` for an MDP) and returns the value of every state. By
default the model is built with exact rational numbers and checked in Storm's exact
environment; ``exact=False`` uses Storm's sound floating-point environment with precision
``1e-12``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from toolkit.errors import StormError
from toolkit.fileio import atomic_write_text
from verification.mdp import FiniteMDP

__all__ = ["StormError", "storm_available", "storm_buchi", "to_drn", "write_drn"]

#: Precision of Storm's sound environment when exact arithmetic is not used.
SOUND_PRECISION = "1/1000000000000"


def _as_mdp(model: Any, frontier: str) -> FiniteMDP:
    if isinstance(model, FiniteMDP):
        return model
    to_mdp = getattr(model, "to_finite_mdp", None)
    if callable(to_mdp):
        out = to_mdp(frontier)
        if isinstance(out, FiniteMDP):
            return out
    raise StormError(f"expected a FiniteMDP or a BeliefGraph, got {type(model).__name__}")


def to_drn(model: Any, *, initial: int = 0, frontier: str = "reject") -> str:
    """The DRN text of ``model`` (a FiniteMDP, or a BeliefGraph with its frontier counted as
    ``frontier``: ``"reject"`` or ``"accept"``); state ``initial`` is labelled ``init``
    (``initial=-1``: every state)."""
    mdp = _as_mdp(model, frontier)
    n = mdp.n_states
    if not -1 <= int(initial) < n:
        raise StormError(f"initial state {initial} is not one of the {n} states")
    chain = mdp.n_choices == n
    T = mdp.transitions
    out = [
        "// written by iltl (verification.storm)",
        f"@type: {'DTMC' if chain else 'MDP'}",
        "@parameters",
        "",
        "@reward_models",
        "",
        "@nr_states",
        str(n),
        "@nr_choices",
        str(mdp.n_choices),
        "@model",
    ]
    rs = mdp.row_start
    for s in range(n):
        labels = ["init"] if int(initial) in (s, -1) else []
        if mdp.accepting[s]:
            labels.append("acc")
        out.append(f"state {s}" + "".join(f" {lab}" for lab in labels))
        for j, c in enumerate(range(int(rs[s]), int(rs[s + 1]))):
            out.append(f"\taction {j}")
            lo, hi = T.indptr[c], T.indptr[c + 1]
            for t, p in zip(T.indices[lo:hi].tolist(), T.data[lo:hi].tolist(), strict=True):
                out.append(f"\t\t{t} : {p!r}")
    out.append("")
    return "\n".join(out)


def write_drn(model: Any, path: str | os.PathLike[str], *, initial: int = 0,
              frontier: str = "reject") -> None:
    """Write :func:`to_drn` of ``model`` to ``path``, atomically."""
    atomic_write_text(Path(path), to_drn(model, initial=initial, frontier=frontier))


def storm_available() -> bool:
    """Whether ``stormpy`` can be imported."""
    try:
        import stormpy  # noqa: F401
    except ImportError:
        return False
    return True


def storm_buchi(model: Any, *, exact: bool = True, frontier: str = "reject") -> np.ndarray:
    """Storm's ``P=? [ G F "acc" ]`` (``Pmax=?`` for an MDP) for every state of ``model``.

    Raises :class:`StormError` when stormpy is not installed.
    """
    try:
        import stormpy
    except ImportError:
        raise StormError("stormpy is not installed (pip install stormpy; Linux wheels only)"
                         ) from None
    mdp = _as_mdp(model, frontier)
    chain = mdp.n_choices == mdp.n_states
    with tempfile.TemporaryDirectory(prefix="iltl-storm-") as tmp:
        path = Path(tmp) / "model.drn"
        # Every state initial (the values of all states are wanted), plus an unreachable
        # accepting absorbing state: Storm 1.x/2.0's LTL checker fails ("Invalid item count of
        # state labeling") on MDPs without an accepting end component; the extra state gives
        # one without changing any other state's value.
        path.write_text(to_drn(_with_sentinel(mdp), initial=-1), encoding="utf-8")
        if exact:
            built = stormpy.build_model_from_drn[stormpy.Rational](str(path))
            env = stormpy.environments.exact()
        else:
            built = stormpy.build_model_from_drn(str(path))
            env = stormpy.environments.sound()
            solver = env.solver()
            solver.native().precision = stormpy.Rational(SOUND_PRECISION)
            solver.min_max().precision = stormpy.Rational(SOUND_PRECISION)
    if built.nr_states != mdp.n_states + 1:  # pragma: no cover - Storm keeps explicit states
        raise StormError(f"Storm built {built.nr_states} states from {mdp.n_states + 1}")
    formula = 'P=? [ G F "acc" ]' if chain else 'Pmax=? [ G F "acc" ]'
    props = stormpy.parse_properties(formula)
    try:
        result = stormpy.model_checking(built, props[0], environment=env)
    except RuntimeError as e:  # pragma: no cover - Storm's own failures
        raise StormError(f"Storm failed on the model: {e}") from None
    values = np.array([float(v) for v in result.get_value_vector()], dtype=float)
    return values[: mdp.n_states]


def _with_sentinel(mdp: FiniteMDP) -> FiniteMDP:
    """``mdp`` plus one unreachable accepting state with a self-loop (the last state)."""
    n = mdp.n_states
    T = sp.csr_array(sp.vstack([sp.hstack([mdp.transitions, sp.csr_array((mdp.n_choices, 1))]),
                                sp.csr_array(([1.0], ([0], [n])), shape=(1, n + 1))]))
    return FiniteMDP(T, np.append(mdp.row_start, mdp.n_choices + 1),
                     np.append(mdp.accepting, True))
