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

:func:`drn_text` is the DRN writer with any labels, ``//`` comments and action names (the
exports of :mod:`verification.export` use it); :func:`storm_check_drn` loads a DRN file as it
is and checks a property at its initial state, exactly by default, as a user of those exports
would.
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp

from toolkit.errors import StormError
from toolkit.fileio import atomic_write_text
from verification.mdp import FiniteMDP

__all__ = ["StormError", "StormValue", "drn_text", "storm_available", "storm_buchi",
           "storm_check_drn", "to_drn", "write_drn"]

#: What a DRN label may be: no blanks, no quotes (Storm reads labels separated by blanks).
_LABEL = re.compile(r'[^\s"]+')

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
    labels: list[list[str]] = [["init"] if int(initial) in (s, -1) else [] for s in range(n)]
    for s in np.flatnonzero(mdp.accepting).tolist():
        labels[s].append("acc")
    return drn_text(mdp, labels, comments=["written by iltl (verification.storm)"])


def drn_text(mdp: FiniteMDP, labels: Sequence[Sequence[str]], *,
             comments: Sequence[str] = (),
             action_names: Sequence[str] | None = None) -> str:
    """Storm's explicit DRN text of ``mdp``: a ``DTMC`` when every state has one choice, else
    an ``MDP``.

    ``labels[s]`` are the labels of state ``s`` (names without blanks or quotes, such as
    ``init``, ``acc``, ``q3``); ``comments`` become ``//`` lines at the top of the file (Storm
    skips them); ``action_names[c]`` names choice ``c`` (default: its number within its
    state; Storm reads names only with ``build_choice_labeling``). Probabilities are written
    with ``repr(float)``, which reads back as the same double.

    Examples
    --------
    >>> import numpy as np
    >>> text = drn_text(FiniteMDP.from_chain(np.eye(1), [True]), [["init", "acc"]],
    ...                 comments=["one accepting state"])
    >>> text.splitlines()[:2]
    ['// one accepting state', '@type: DTMC']
    >>> text.splitlines()[-3:]
    ['state 0 init acc', '\\taction 0', '\\t\\t0 : 1.0']
    """
    n = mdp.n_states
    if len(labels) != n or (action_names is not None and len(action_names) != mdp.n_choices):
        raise StormError(f"need labels for each of the {n} states and names for each of the "
                         f"{mdp.n_choices} choices")
    bad = {lab for row in labels for lab in row if not _LABEL.fullmatch(lab)}
    if bad:
        raise StormError(f"DRN labels must be non-empty and without blanks or quotes: "
                         f"{sorted(bad)[:3]}")
    chain = mdp.n_choices == n
    T = mdp.transitions
    out = [f"// {' '.join(str(c).split())}" for c in comments]
    out += [f"@type: {'DTMC' if chain else 'MDP'}", "@parameters", "", "@reward_models", "",
            "@nr_states", str(n), "@nr_choices", str(mdp.n_choices), "@model"]
    rs = mdp.row_start.tolist()
    ptr = T.indptr.tolist()
    cols = T.indices.tolist()
    vals = T.data.tolist()
    for s in range(n):
        out.append(f"state {s}" + "".join(f" {lab}" for lab in labels[s]))
        for j, c in enumerate(range(rs[s], rs[s + 1])):
            out.append(f"\taction {j if action_names is None else action_names[c]}")
            out.extend(f"\t\t{t} : {p!r}" for t, p in zip(cols[ptr[c]:ptr[c + 1]],
                                                         vals[ptr[c]:ptr[c + 1]], strict=True))
    out.append("")
    return "\n".join(out)


def write_drn(model: Any, path: str | os.PathLike[str], *, initial: int = 0,
              frontier: str = "reject") -> None:
    """Write :func:`to_drn` of ``model`` to ``path``, atomically."""
    atomic_write_text(Path(path), to_drn(model, initial=initial, frontier=frontier))


def _stormpy() -> Any:
    """The ``stormpy`` module, or a one-line :class:`StormError` saying how to get it."""
    try:
        import stormpy
    except ImportError:
        raise StormError("stormpy is not installed (pip install stormpy; Linux wheels only)"
                         ) from None
    return stormpy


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
    stormpy = _stormpy()
    mdp = _as_mdp(model, frontier)
    chain = mdp.n_choices == mdp.n_states
    with tempfile.TemporaryDirectory(prefix="iltl-storm-") as tmp:
        path = Path(tmp) / "model.drn"
        # Every state initial (the values of all states are wanted), plus an unreachable
        # accepting absorbing state: Storm 1.x/2.0's LTL checker fails ("Invalid item count of
        # state labeling") on MDPs without an accepting end component; the extra state gives
        # one without changing any other state's value.
        path.write_text(to_drn(_with_sentinel(mdp), initial=-1), encoding="utf-8")
        built, env = _build_drn(stormpy, path, exact)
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


class StormValue(NamedTuple):
    """Storm's value of a property at the initial state of a DRN file.

    ``value`` is the float; ``exact`` Storm's exact rational (``"p/q"``) when the model was
    built and checked with exact arithmetic, else None; ``states`` the states Storm built.
    """

    value: float
    exact: str | None
    states: int


def storm_check_drn(path: str | os.PathLike[str], formula: str = 'P=? [ G F "acc" ]', *,
                    exact: bool = True) -> StormValue:
    """Load the DRN file ``path`` with Storm as it is and check ``formula`` at its initial
    state (the file must have exactly one state labelled ``init``).

    This is what a user of the exported chains runs (``storm --explicit-drn FILE --prop
    FORMULA --exact`` on the command line). With ``exact`` (the default) the model is built
    with rational numbers (the decimals of the file read exactly) and checked in Storm's
    exact environment; otherwise in its sound floating-point environment (precision
    ``1e-12``). Raises :class:`StormError` when stormpy is missing or Storm fails.
    """
    stormpy = _stormpy()
    try:
        built, env = _build_drn(stormpy, path, exact)
        initial = list(built.initial_states)
        if len(initial) != 1:
            raise StormError(f"{path}: expected one initial state, Storm found {len(initial)}")
        prop = stormpy.parse_properties(formula)[0]
        result = stormpy.model_checking(built, prop, only_initial_states=True,
                                        environment=env)
        v = result.get_value(initial[0])
    except RuntimeError as e:
        raise StormError(f"Storm failed on {path}: {' '.join(str(e).split())}") from None
    return StormValue(float(v), str(v) if exact else None, int(built.nr_states))


def _sound_environment(stormpy: Any) -> Any:
    """Storm's sound floating-point environment with precision :data:`SOUND_PRECISION`."""
    env = stormpy.environments.sound()
    solver = env.solver()
    solver.native().precision = stormpy.Rational(SOUND_PRECISION)
    solver.min_max().precision = stormpy.Rational(SOUND_PRECISION)
    return env


def _build_drn(stormpy: Any, path: str | os.PathLike[str], exact: bool) -> tuple[Any, Any]:
    """Storm's model of a DRN file and the environment to check it in: exact rationals, or
    Storm's sound floating-point environment."""
    if exact:
        return (stormpy.build_model_from_drn[stormpy.Rational](str(path)),
                stormpy.environments.exact())
    return stormpy.build_model_from_drn(str(path)), _sound_environment(stormpy)


def _with_sentinel(mdp: FiniteMDP) -> FiniteMDP:
    """``mdp`` plus one unreachable accepting state with a self-loop (the last state)."""
    n = mdp.n_states
    T = sp.csr_array(sp.vstack([sp.hstack([mdp.transitions, sp.csr_array((mdp.n_choices, 1))]),
                                sp.csr_array(([1.0], ([0], [n])), shape=(1, n + 1))]))
    return FiniteMDP(T, np.append(mdp.row_start, mdp.n_choices + 1),
                     np.append(mdp.accepting, True))
