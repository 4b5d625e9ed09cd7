"""PRISM models and Storm's DRN files, read through stormpy (Storm's Python bindings).

Storm builds the state space (``stormpy.build_model`` with state valuations, choice labels,
observation valuations, all labels and all reward structures); this module maps the built
model onto a :class:`toolkit.model.POMDP` (``docs/models.md``, "PRISM and DRN models"):

* **states** are Storm's states, in Storm's order, named by their valuation (``s=3,o=2``;
  booleans as ``b`` or ``!b``), or by their index when the model has no valuations (DRN);
* **actions** are Storm's choice labels (the union over the states, in order of appearance;
  an unlabelled choice is the action ``__NOLABEL__``, as in Storm's DRN output). A state that
  lacks an action plays its **first choice** (Storm's choice 0 of that state) for it, with
  that choice's reward, so that every policy of the POMDP is a policy of Storm's model. When
  some state has two choices with the same labels, or the model has no choice labels, the
  actions are the choice indices ``0``, ``1``, ... instead;
* **observations** are Storm's observation classes, deterministic in the state:
  ``Z[a, s', o] = 1`` iff ``obs(s') = o``. An MDP is read as fully observable (one
  observation per state) and a DTMC as an MDP with the one action ``step``;
* **rewards** come from one reward structure (``reward=NAME``; the only one when there is one
  and none is named): ``R[a, s]`` is the state reward of ``s`` plus the state-action reward of
  the choice ``a`` plays in ``s`` (Storm's sparse models have no transition rewards);
* **regions** are Storm's labels (PRISM's ``label "goal" = ...``), except ``init`` (the
  initial belief holds it) and an empty ``deadlock``; ``P(goal) > 0.9`` names a label;
* **p0** is uniform over Storm's initial states; the **discount** is ``discount=`` (default
  :data:`DEFAULT_DISCOUNT`), since PRISM and DRN files have none.

What cannot be mapped is refused with one line naming the file: a syntax error (with Storm's
line and column), an undefined constant (named, with its type), a parametric model, a
continuous-time model, and, without stormpy, how to install it. Storm's own log lines are
kept off the terminal; its warnings become :attr:`StormModel.notes`.

Examples
--------
>>> from stormpy.examples.files import prism_pomdp_maze  # maze_2.prism
>>> m = read_prism(prism_pomdp_maze)
>>> m.n_states, m.n_observations, sorted(m.regions)
(15, 8, ['bad', 'goal'])
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import re
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import scipy.sparse as sp

from toolkit.errors import IltlError, ModelError, ParseError, StormError
from toolkit.model import POMDP, Storage

__all__ = [
    "DEFAULT_DISCOUNT",
    "DRN_SUFFIXES",
    "NOLABEL",
    "PRISM_SUFFIXES",
    "StormModel",
    "from_storm",
    "is_storm_file",
    "load_drn",
    "load_prism",
    "parse_constants",
    "read_drn",
    "read_prism",
]

#: File suffixes read as PRISM programs (POMDPs, MDPs, DTMCs) and as Storm's DRN format.
PRISM_SUFFIXES = (".prism", ".pm", ".nm")
DRN_SUFFIXES = (".drn",)

#: The discount of models read from PRISM and DRN files, which have none (``--discount``).
DEFAULT_DISCOUNT = 0.95

#: The action name of choices without a label (Storm writes the same in its DRN files).
NOLABEL = "__NOLABEL__"

#: The action of a DTMC (one choice per state).
DTMC_ACTION = "step"

#: How to get stormpy, in every "stormpy is missing" message.
INSTALL_HINT = "pip install stormpy (Linux wheels; it is in iltl's test extras)"

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_POSITION = re.compile(r"Parsing error at (\d+):(\d+):\s*(.*?)(?:,\s*here:.*)?$")
_EXCEPTION_PREFIX = re.compile(r"^(?:\w+Exception|std::exception):\s*")
_LOG_PREFIX = re.compile(r"^(ERROR|WARN|WARNING|FATAL|INFO)\s*(\([^)]*\))?:\s*")


@dataclasses.dataclass(frozen=True)
class StormModel:
    """A model read through stormpy, with Storm's counts and what the reading chose.

    Attributes
    ----------
    pomdp : POMDP
        The model as iltl uses it.
    file : str
        The file read.
    storm_type : str
        Storm's model type: ``"POMDP"``, ``"MDP"`` or ``"DTMC"``.
    storm_states, storm_choices, storm_observations : int
        Storm's counts (``storm_observations``: Storm's observation classes of a POMDP, the
        states of a fully observable model).
    reward : str or None
        The reward structure read (``""`` is PRISM's unnamed one), or None: all rewards 0.
    reward_models : tuple of str
        All reward structures of the model.
    actions_by : str
        ``"label"`` (actions are choice labels) or ``"index"`` (choice indices).
    constants : Mapping[str, str]
        The constants defined for the build (``--const``).
    notes : tuple of str
        What the reading decided that the user should know, and Storm's warnings.
    """

    pomdp: POMDP
    file: str
    storm_type: str
    storm_states: int
    storm_choices: int
    storm_observations: int
    reward: str | None
    reward_models: tuple[str, ...]
    actions_by: str
    constants: Mapping[str, str] = dataclasses.field(
        default_factory=lambda: MappingProxyType({}))
    notes: tuple[str, ...] = ()

    def summary(self) -> dict[str, Any]:
        """The facts ``iltl info`` shows beside the POMDP's own summary: the format, Storm's
        counts, the reward structure read (``reward_model``, None for none) and a sentence
        about it (``rewards``), how actions were named, the constants and the notes."""
        return {
            "format": "drn" if self.file.lower().endswith(DRN_SUFFIXES) else "prism",
            "storm": {"type": self.storm_type, "states": self.storm_states,
                      "choices": self.storm_choices, "observations": self.storm_observations},
            "reward_model": self.reward,
            "reward_models": list(self.reward_models),
            "rewards": self.rewards_text(),
            "actions_by": self.actions_by,
            "constants": dict(self.constants),
            "notes": list(self.notes),
        }

    def rewards_text(self) -> str:
        """Where the rewards come from, in words.

        Examples
        --------
        >>> import numpy as np
        >>> m = POMDP.create(1, 1, 1, np.ones((1, 1, 1)), np.ones((1, 1)), np.zeros(1), 0.9)
        >>> StormModel(m, "m.prism", "POMDP", 1, 1, 1, "", ("",), "label").rewards_text()
        "reward structure '' (PRISM's unnamed one), the model's only one"
        """
        known = ", ".join(_show(r) for r in self.reward_models)
        if self.reward is None:
            if not self.reward_models:
                return "none: the model has no reward structure (all rewards 0)"
            return f"none read (all rewards 0): pick one of {known} with --reward NAME"
        only = ", the model's only one" if len(self.reward_models) == 1 else ""
        return f"reward structure {_show(self.reward)}{only}"


def _show(name: str) -> str:
    return repr(name) if name else "'' (PRISM's unnamed one)"


def is_storm_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is read through stormpy (by its suffix: PRISM or DRN).

    Examples
    --------
    >>> is_storm_file("maze.prism"), is_storm_file("m.drn"), is_storm_file("tiger.pomdp")
    (True, True, False)
    """
    return Path(path).suffix.lower() in PRISM_SUFFIXES + DRN_SUFFIXES


# -- reading -------------------------------------------------------------------------------------


def read_prism(
    path: str | os.PathLike[str],
    constants: Mapping[str, str] | None = None,
    reward: str | None = None,
    *,
    discount: float = DEFAULT_DISCOUNT,
    renormalize: bool = False,
    storage: Storage = "auto",
) -> POMDP:
    """Read a PRISM POMDP (or MDP, DTMC) into a validated :class:`POMDP` (module docstring).

    Parameters
    ----------
    path : path-like
        A PRISM file (``.prism``, ``.pm``, ``.nm``).
    constants : Mapping[str, str], optional
        Values of the file's undefined constants, as PRISM text (``{"N": "3", "p": "0.5"}``).
    reward : str, optional
        The reward structure to read (default: the only one, if there is exactly one).
    discount : float
        The model's discount (default :data:`DEFAULT_DISCOUNT`).
    renormalize, storage
        As for :func:`toolkit.cassandra.read_pomdp`.

    Raises
    ------
    ParseError
        The file does not parse (``FILE:LINE:COLUMN: reason``) or cannot be read.
    ModelError
        An undefined constant, a parametric or continuous-time model, an unknown reward
        structure or constant, or a model that is not valid.
    StormError
        stormpy is not installed.

    Examples
    --------
    >>> from stormpy.examples.files import prism_pomdp_maze  # maze_2.prism
    >>> m = read_prism(prism_pomdp_maze, discount=0.9)
    >>> m.actions, m.discount
    (('__NOLABEL__', 'east', 'west', 'north', 'south', 'done'), 0.9)
    """
    return load_prism(path, constants, reward, discount=discount, renormalize=renormalize,
                      storage=storage).pomdp


def read_drn(
    path: str | os.PathLike[str],
    reward: str | None = None,
    *,
    discount: float = DEFAULT_DISCOUNT,
    renormalize: bool = False,
    storage: Storage = "auto",
) -> POMDP:
    """Read a model in Storm's explicit DRN format; see :func:`read_prism`.

    Examples
    --------
    >>> from stormpy.examples.files import drn_pomdp_maze  # maze.drn
    >>> m = read_drn(drn_pomdp_maze)
    >>> m.n_states, m.n_observations, dict(m.regions)
    (15, 8, {'goal': (14,)})
    """
    return load_drn(path, reward, discount=discount, renormalize=renormalize,
                    storage=storage).pomdp


def load_prism(
    path: str | os.PathLike[str],
    constants: Mapping[str, str] | None = None,
    reward: str | None = None,
    *,
    discount: float = DEFAULT_DISCOUNT,
    renormalize: bool = False,
    storage: Storage = "auto",
) -> StormModel:
    """:func:`read_prism`, returning the :class:`StormModel` (Storm's counts, the reward
    structure chosen, notes) around the POMDP."""
    stormpy = _stormpy(path)
    file = _readable(path)
    defined = dict(constants or {})
    program, failure, log = _run_storm(
        lambda: stormpy.parse_prism_program(file, prism_compatibility=True))
    if failure is not None:
        raise _storm_failure(failure, log, file, parsing=True) from None
    program = _instantiate(stormpy, program, defined, file)
    _check_defined(program, file)
    options = stormpy.BuilderOptions(build_full=True)
    options.set_build_observation_valuations()
    built, failure, more = _run_storm(lambda: stormpy.build_model(program, options=options))
    if failure is not None:
        raise _storm_failure(failure, more, file, parsing=False) from None
    return from_storm(built, file=file, reward=reward, discount=discount,
                      renormalize=renormalize, storage=storage, constants=defined,
                      notes=_warnings([*log, *more]))


def load_drn(
    path: str | os.PathLike[str],
    reward: str | None = None,
    *,
    discount: float = DEFAULT_DISCOUNT,
    renormalize: bool = False,
    storage: Storage = "auto",
) -> StormModel:
    """:func:`read_drn`, returning the :class:`StormModel` around the POMDP."""
    stormpy = _stormpy(path)
    file = _readable(path)
    _check_drn_text(file)
    parameters = _drn_parameters(file)
    if parameters:
        raise ModelError(f"{file}: a parametric model (parameters {', '.join(parameters)}); "
                         "iltl reads models with numbers only: instantiate the parameters "
                         "first")
    options = stormpy.io.DirectEncodingParserOptions()
    options.build_choice_labeling = True
    built, failure, log = _run_storm(lambda: stormpy.build_model_from_drn(file,
                                                                          options=options))
    if failure is not None:
        raise _storm_failure(failure, log, file, parsing=True) from None
    try:
        with _storm_output():  # Storm logs its refusals (an invalid label) as it maps
            return from_storm(built, file=file, reward=reward, discount=discount,
                              renormalize=renormalize, storage=storage, notes=_warnings(log))
    except IltlError:
        raise  # iltl's own one-line errors (an unknown reward structure) stand as they are
    except (IndexError, RuntimeError, ValueError, UnicodeDecodeError) as e:
        # Storm's DRN parser accepts some malformed files (a choice index past the matrix,
        # an "init" label it then refuses to look up): what it built cannot be mapped.
        reason = " ".join(str(e).split()) or type(e).__name__
        raise ModelError(f"{file}: Storm built a model from this DRN file that iltl cannot "
                         f"map ({reason})") from None


#: An observation class in a DRN state line: a small non-negative integer (Storm allocates
#: memory by the largest one).
_DRN_STATE = re.compile(r"state\s+\S+\s*(\{([^}]*)\})?")
_MAX_OBSERVATION = 2**20


def _check_drn_text(file: str) -> None:
    """What Storm's DRN parser does not check: UTF-8 text (labels become Python strings)
    and observation classes that are small non-negative integers (``{-1}`` or ``{1e400}``
    made Storm allocate gigabytes and fail)."""
    from toolkit.fileio import read_utf8

    for k, line in enumerate(read_utf8(file, "DRN").splitlines(), start=1):
        m = _DRN_STATE.match(line)
        if m is None or m.group(2) is None:
            continue
        value = m.group(2).strip()
        if not (value.isascii() and value.isdigit() and int(value) < _MAX_OBSERVATION):
            raise ParseError(f"observation class {{{value}}}: expected an integer in 0.."
                             f"{_MAX_OBSERVATION - 1}", file=file, line=k,
                             column=m.start(2) + 1)


def _stormpy(path: str | os.PathLike[str]) -> Any:
    """The stormpy module, or a one-line :class:`StormError` saying how to get it."""
    kind = "DRN" if str(path).lower().endswith(DRN_SUFFIXES) else "PRISM"
    try:
        import stormpy
        import stormpy.io
    except ImportError:
        raise StormError(f"{path}: reading {kind} files needs stormpy: {INSTALL_HINT}"
                         ) from None
    if not hasattr(stormpy, "instantiate_constants"):
        version = getattr(stormpy, "__version__", "older")
        raise StormError(f"{path}: reading {kind} files needs stormpy 2.0 or later (found "
                         f"{version}): pip install --upgrade stormpy")
    return stormpy


def _readable(path: str | os.PathLike[str]) -> str:
    """``path`` as a string, after checking here that it can be read (Storm's own message
    for a missing file names no file and goes to the log)."""
    p = Path(path)
    try:
        with p.open("rb"):
            pass
    except OSError as e:
        raise ParseError(f"cannot read: {e.strerror}", file=str(p)) from None
    return str(p)


def _drn_parameters(file: str) -> list[str]:
    """The parameters a DRN file declares (its ``@parameters`` line), before ``@model``."""
    params: list[str] = []
    with open(file, encoding="utf-8", errors="replace") as fh:
        lines = iter(fh)
        for line in lines:
            text = line.strip()
            if text == "@model":
                break
            if text == "@parameters":
                params = next(lines, "").split()
                break
    return [p for p in params if not p.startswith("@")]


# -- constants -----------------------------------------------------------------------------------


def parse_constants(specs: Sequence[str]) -> dict[str, str]:
    """``--const`` options (``NAME=VALUE``, also comma-separated as in Storm's
    ``--constants``) as a mapping; a malformed one is a one-line :class:`ModelError`.

    The values stay text: Storm parses them (they are never evaluated here).

    Examples
    --------
    >>> parse_constants(["N=3,p=0.5", "slip=1/10"])
    {'N': '3', 'p': '0.5', 'slip': '1/10'}
    """
    out: dict[str, str] = {}
    for spec in specs:
        for item in spec.split(","):
            name, eq, value = item.partition("=")
            name, value = name.strip(), value.strip()
            if not eq or not _IDENTIFIER.fullmatch(name) or not value or "=" in value:
                raise ModelError(f"--const {spec!r}: expected NAME=VALUE (e.g. N=3, or "
                                 "N=3,p=0.5)")
            if name in out:
                raise ModelError(f"--const {name}: given twice ({out[name]} and {value})")
            out[name] = value
    return out


def _instantiate(stormpy: Any, program: Any, constants: Mapping[str, str], file: str) -> Any:
    """``program`` with ``constants`` defined (by Storm, from their text)."""
    if not constants:
        return program
    declared = {c.name: c for c in program.constants}
    for name, value in constants.items():
        if not _IDENTIFIER.fullmatch(name) or not str(value).strip() or any(
                ch in str(value) for ch in ",="):
            raise ModelError(f"{file}: constant {name}={value}: expected a name and a value")
        if name not in declared:
            known = ", ".join(sorted(declared)) or "none"
            raise ModelError(f"{file}: --const {name}: the model has no constant {name!r} "
                             f"(its constants: {known})")
        if declared[name].defined:
            raise ModelError(f"{file}: --const {name}: constant {name!r} is defined in the "
                             f"file ({name} = {declared[name].definition}); only undefined "
                             "constants can be given")
    text = ",".join(f"{k}={str(v).strip()}" for k, v in constants.items())
    result, failure, log = _run_storm(lambda: stormpy.instantiate_constants(program, text))
    if failure is not None:
        raise ModelError(f"{file}: --const {text}: {_storm_reason(failure, log)}") from None
    return result[0]


def _check_defined(program: Any, file: str) -> None:
    """Refuse a program with undefined constants: a parametric model when they appear only
    in probabilities and rewards (Storm: graph preserving), else missing constants."""
    if not program.has_undefined_constants:
        return
    undefined = [c for c in program.constants if not c.defined]
    shown = ", ".join(f"{c.name} ({c.type})" for c in undefined)
    hint = ",".join(f"{c.name}=VALUE" for c in undefined)
    what = f"the constant {shown} is" if len(undefined) == 1 else f"the constants {shown} are"
    if program.undefined_constants_are_graph_preserving:
        raise ModelError(f"{file}: a parametric model: {what} undefined and appear"
                         f"{'s' if len(undefined) == 1 else ''} in probabilities or rewards "
                         f"only; iltl reads models with numbers: give a value with --const "
                         f"{hint}")
    raise ModelError(f"{file}: {what} undefined: give a value with --const {hint}")


# -- Storm's output and failures -----------------------------------------------------------------


def _run_storm(call: Callable[[], Any]) -> tuple[Any, BaseException | None, list[str]]:
    """Call Storm with its log kept off the terminal: ``(result, the exception it raised or
    None, its log lines)``."""
    result: Any = None
    failure: BaseException | None = None
    with _storm_output() as log:
        try:
            result = call()
        except Exception as e:  # noqa: BLE001 - Storm raises RuntimeError, pybind11 others
            failure = e
    return result, failure, log


@contextlib.contextmanager
def _storm_output() -> Iterator[list[str]]:
    """Run Storm with its log (the C++ library writes it to file descriptors 1 and 2) kept
    off the terminal; the lines are appended to the yielded list when the block ends."""
    lines: list[str] = []
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(AttributeError, ValueError, OSError):
            stream.flush()
    try:
        saved = (os.dup(1), os.dup(2))
    except OSError:  # pragma: no cover - no standard descriptors to redirect
        yield lines
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 1)
        os.dup2(tmp.fileno(), 2)
        try:
            yield lines
        finally:
            _flush_c_streams()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            tmp.seek(0)
            lines.extend(tmp.read().decode("utf-8", errors="replace").splitlines())


def _flush_c_streams() -> None:
    """Flush the C library's buffered streams (Storm's log goes through them)."""
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # pragma: no cover - no C library to flush
        pass


def _log_messages(log: Sequence[str], level: tuple[str, ...]) -> list[str]:
    """The messages of Storm's log lines of the given levels, without their prefixes."""
    out = []
    for line in log:
        m = _LOG_PREFIX.match(line)
        if m and m.group(1) in level:
            out.append(line[m.end():].strip())
    return out


def _warnings(log: Sequence[str]) -> tuple[str, ...]:
    return tuple(f"Storm: {w}" for w in _log_messages(log, ("WARN", "WARNING")))


def _storm_reason(e: BaseException, log: Sequence[str]) -> str:
    """One line saying why Storm failed: its exception's message, or, when that says nothing
    (``std::exception``, undecodable text), the last error of its log."""
    try:
        text = "" if isinstance(e, UnicodeError) else str(getattr(e, "message", None) or e)
    except Exception:  # noqa: BLE001 - a message that cannot be shown
        text = ""
    first = _EXCEPTION_PREFIX.sub("", (text.strip().split("\n") or [""])[0].strip())
    if first in ("", "std::exception"):
        errors = _log_messages(log, ("ERROR", "FATAL"))
        first = errors[-1] if errors else f"Storm failed ({type(e).__name__})"
    return " ".join(first.split())


def _storm_failure(e: BaseException, log: Sequence[str], file: str, *,
                   parsing: bool) -> IltlError:
    """A one-line error for Storm's failure on ``file``: a :class:`ParseError` with Storm's
    line and column when it gives them, and the more specific reason its log may hold
    (``Duplicate identifier 'o'`` behind ``expecting "endmodule"``)."""
    errors = [_without_file(x, file) for x in _log_messages(log, ("ERROR", "FATAL"))]
    reason = _without_file(_storm_reason(e, log), file)
    m = _POSITION.match(reason) or next((x for x in map(_POSITION.match, errors) if x), None)
    if m is not None:
        detail = next((x for x in errors if not _POSITION.match(x) and x not in reason), None)
        text = m.group(3).strip() + (f" ({detail})" if detail else "")
        return ParseError(" ".join(text.split()), file=file, line=int(m.group(1)),
                          column=int(m.group(2)))
    if parsing:
        return ParseError(reason, file=file)
    return ModelError(f"{file}: Storm cannot build the model: {reason}")


def _without_file(message: str, file: str) -> str:
    """Storm's ``Parsing error in FILE: reason`` as ``reason`` (the error names the file)."""
    return re.sub(r"^Parsing error in " + re.escape(file) + r":\s*", "", message)


# -- from Storm's model to a POMDP ---------------------------------------------------------------


def from_storm(
    model: Any,
    *,
    file: str = "<storm>",
    reward: str | None = None,
    discount: float = DEFAULT_DISCOUNT,
    renormalize: bool = False,
    storage: Storage = "auto",
    constants: Mapping[str, str] | None = None,
    notes: Sequence[str] = (),
) -> StormModel:
    """Map a sparse model built by stormpy (a POMDP, MDP or DTMC with float values) onto a
    :class:`POMDP`, as the module docstring says; ``file`` names it in errors."""
    kind = _model_kind(model, file)
    n = int(model.nr_states)
    starts = (np.arange(n + 1, dtype=np.int64) if kind == "DTMC" else
              np.asarray(list(model.nondeterministic_choice_indices), dtype=np.int64))
    actions, choice_of, by, more = _actions(model, kind, starts)
    notes = (*notes, *more)
    choices = _choice_matrix(model.transition_matrix, int(model.nr_choices), n)
    T = [sp.csr_array(choices[choice_of[a]]) for a in range(len(actions))]
    observations, obs = _observations(model, kind, n)
    Z = np.zeros((n, len(observations)))
    Z[np.arange(n), obs] = 1.0
    name, state_rewards, choice_rewards = _rewards(model, reward, file)
    R = choice_rewards[choice_of] + state_rewards[None, :]
    initial = list(model.initial_states)
    if not initial:
        raise ModelError(f"{file}: the model has no initial state")
    p0 = np.zeros(n)
    p0[initial] = 1.0 / len(initial)
    if len(initial) > 1:
        notes = (*notes, f"{len(initial)} initial states: the initial belief is uniform "
                          "over them")
    try:
        pomdp = POMDP.create(_state_names(model, n), actions, observations, T, Z, R,
                             discount, p0, regions=_regions(model), name=Path(file).stem,
                             renormalize=renormalize, storage=storage)
    except ModelError as e:
        raise ModelError(f"{file}: {e}") from None
    return StormModel(pomdp, file, kind, n, int(model.nr_choices),
                      int(model.nr_observations) if kind == "POMDP" else n, name,
                      tuple(sorted(model.reward_models)), by,
                      MappingProxyType(dict(constants or {})), tuple(notes))


def _model_kind(model: Any, file: str) -> str:
    """Storm's model type, refusing what iltl cannot read: parametric, exact or interval
    values, continuous time."""
    kind = str(getattr(model.model_type, "name", model.model_type)).upper()
    if getattr(model, "has_parameters", False) or getattr(model, "supports_parameters", False):
        raise ModelError(f"{file}: a parametric model; iltl reads models with numbers only")
    if getattr(model, "supports_uncertainty", False) or getattr(model, "is_exact", False):
        raise ModelError(f"{file}: a model with exact or interval values; iltl reads "
                         "floating-point models only")
    if kind not in ("POMDP", "MDP", "DTMC"):
        raise ModelError(f"{file}: a {kind}; iltl reads discrete-time models only (POMDP, "
                         "MDP, DTMC)")
    return kind


def _actions(model: Any, kind: str,
             starts: np.ndarray) -> tuple[list[str], np.ndarray, str, list[str]]:
    """Action names, the ``(A, S)`` choice each action plays in each state, how the actions
    were named (``label`` or ``index``) and notes."""
    n = starts.size - 1
    counts = np.diff(starts)
    if kind == "DTMC":
        return [DTMC_ACTION], starts[None, :-1].copy(), "index", []
    names = _choice_names(model, starts)
    notes: list[str] = []
    if names is None:
        notes.append("actions are choice indices: the model has no choice labels")
    else:
        clash = next((s for s in range(n) if len(set(names[s])) < len(names[s])), None)
        if clash is not None:
            notes.append(f"actions are choice indices: state {clash} has two choices with "
                         f"the same label ({', '.join(names[clash])})")
            names = None
    if names is None:
        width = int(counts.max()) if n else 0
        names = [[str(k) for k in range(c)] for c in counts.tolist()]
        actions = [str(k) for k in range(width)]
        by = "index"
    else:
        order: dict[str, None] = {}
        for row in names:
            order.update(dict.fromkeys(row))
        actions = list(order)
        by = "label"
    index = {a: k for k, a in enumerate(actions)}
    choice_of = np.repeat(starts[None, :-1], len(actions), axis=0)  # each state's first choice
    missing = 0
    for s, row in enumerate(names):
        for k, a in enumerate(row):
            choice_of[index[a], s] = starts[s] + k
        missing += len(actions) - len(row)
    if missing:
        notes.append(f"{missing} of {n * len(actions)} (state, action) pairs are not in "
                     "Storm's model: the state plays its first choice for them")
    return actions, choice_of, by, notes


def _choice_names(model: Any, starts: np.ndarray) -> list[list[str]] | None:
    """Each state's choices named by their labels (``a+b`` for several, :data:`NOLABEL`
    for none), or None when the model has no choice labels."""
    if not model.has_choice_labeling():
        return None
    labeling = model.choice_labeling
    names = []
    for s in range(starts.size - 1):
        row = []
        for c in range(int(starts[s]), int(starts[s + 1])):
            labels = sorted(labeling.get_labels_of_choice(c))
            row.append("+".join(labels) if labels else NOLABEL)
        names.append(row)
    return names


def _choice_matrix(matrix: Any, n_choices: int, n_states: int) -> sp.csr_array:
    """Storm's transition matrix (one row per choice) as a scipy csr array."""
    indptr = np.zeros(n_choices + 1, dtype=np.int64)
    cols: list[int] = []
    vals: list[float] = []
    for c in range(n_choices):
        for entry in matrix.get_row(c):
            cols.append(int(entry.column))
            vals.append(float(entry.value))
        indptr[c + 1] = len(cols)
    return sp.csr_array((np.asarray(vals, dtype=float), np.asarray(cols, dtype=np.int64),
                         indptr), shape=(n_choices, n_states))


def _observations(model: Any, kind: str, n: int) -> tuple[list[str], np.ndarray]:
    """Observation names and each state's observation: Storm's classes for a POMDP, one per
    state (named like the state) for a fully observable model."""
    if kind != "POMDP":
        return _state_names(model, n), np.arange(n)
    obs = np.asarray(list(model.observations), dtype=np.int64)
    count = int(model.nr_observations)
    names = _observation_names(model, obs, count)
    return names, obs


def _observation_names(model: Any, obs: np.ndarray, count: int) -> list[str]:
    """The observations named by their observable variables' values (``o=5``) when they
    are state variables whose values agree with the states' (Storm's valuations of named
    observable expressions are not reliable: every class read the same in stormpy 2.0);
    otherwise Storm's observation indices."""
    fallback = [str(o) for o in range(count)]
    if not (model.has_observation_valuations() and model.has_state_valuations()):
        return fallback
    ov, sv = model.observation_valuations, model.state_valuations
    state_vars = {v.name: v for v in sv.get_all_variables()}
    columns = []
    for var in ov.get_all_variables():
        if var.name not in state_vars:
            return fallback
        values = list(ov.get_values_states(var))
        per_state = list(sv.get_values_states(state_vars[var.name]))
        if any(values[o] != v for o, v in zip(obs.tolist(), per_state, strict=True)):
            return fallback
        columns.append((var, values))
    names = _valuation_names(columns, count)
    return names if names is not None else fallback


def _state_names(model: Any, n: int) -> list[str]:
    """States named by their valuations (``x=1,y=0``), else by their indices."""
    if model.has_state_valuations():
        sv = model.state_valuations
        columns = [(v, list(sv.get_values_states(v))) for v in sv.get_all_variables()]
        names = _valuation_names(columns, n)
        if names is not None:
            return names
    return [str(s) for s in range(n)]


def _valuation_names(columns: list[tuple[Any, list[Any]]], count: int) -> list[str] | None:
    """``name=value`` joined by commas (booleans as ``b`` or ``!b``), one per entity; None
    when there are no variables or two entities get the same name."""
    if not columns:
        return None
    parts: list[list[str]] = [[] for _ in range(count)]
    for var, values in columns:
        boolean = var.has_boolean_type()
        for i, value in enumerate(values[:count]):
            if boolean:
                parts[i].append(var.name if value else f"!{var.name}")
            else:
                parts[i].append(f"{var.name}={value}")
    names = [",".join(p) for p in parts]
    return names if len(set(names)) == count else None


def _rewards(model: Any, reward: str | None,
             file: str) -> tuple[str | None, np.ndarray, np.ndarray]:
    """The reward structure read (None: none, when there are several or none and ``reward``
    names none), its state rewards and its rewards per choice."""
    known = sorted(model.reward_models)
    n, n_choices = int(model.nr_states), int(model.nr_choices)
    if reward is None:
        if len(known) != 1:
            return None, np.zeros(n), np.zeros(n_choices)  # StormModel.rewards_text says so
        reward = known[0]
    if reward not in model.reward_models:
        shown = ", ".join(_show(r) for r in known) or "none"
        raise ModelError(f"{file}: --reward {reward}: no such reward structure (the model "
                         f"has: {shown})")
    rm = model.reward_models[reward]
    state = (np.asarray(list(rm.state_rewards), dtype=float) if rm.has_state_rewards
             else np.zeros(n))
    per_choice = (np.asarray(list(rm.state_action_rewards), dtype=float)
                  if rm.has_state_action_rewards else np.zeros(n_choices))
    if rm.has_transition_rewards:  # pragma: no cover - Storm's sparse builder refuses them
        raise ModelError(f"{file}: reward structure {_show(reward)} has transition rewards, "
                         "which iltl does not read")
    return reward, state, per_choice


def _regions(model: Any) -> dict[str, list[int]]:
    """Storm's labels as regions, except ``init`` and an empty ``deadlock``."""
    out: dict[str, list[int]] = {}
    labeling = model.labeling
    for label in sorted(labeling.get_labels()):
        states = [int(s) for s in labeling.get_states(label)]
        if label == "init" or (label == "deadlock" and not states):
            continue
        out[label] = states
    return out
