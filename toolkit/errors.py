"""Exception types shared by the three packages.

Every error that bad user input can cause derives from :class:`IltlError`; the
``iltl`` command prints such an error as one line and exits with status 2.
"""

from __future__ import annotations


class IltlError(Exception):
    """Base class of all errors caused by user input (files, names, formulas)."""


class ModelError(IltlError, ValueError):
    """A POMDP is ill-formed: wrong shape, not a distribution, unknown or duplicate name."""


class ParseError(IltlError, ValueError):
    """A file or a formula does not parse.

    ``str(error)`` is ``"FILE:LINE:COLUMN: MESSAGE"`` (parts that are unknown are left out),
    the format compilers and linters use, so editors can jump to the position.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        line: int | None = None,
        column: int | None = None,
    ) -> None:
        self.message = message
        self.file = file
        self.line = line
        self.column = column
        super().__init__(self._format())

    def _format(self) -> str:
        where = [str(p) for p in (self.file, self.line, self.column) if p is not None]
        return ":".join(where) + ": " + self.message if where else self.message


class OutputError(IltlError, OSError):
    """An output file cannot be written (missing folder, no permission, disk full)."""


class ZeroProbabilityObservation(IltlError, ValueError):
    """An observation that has probability zero under the current belief and action."""

    def __init__(self, action: str, observation: str) -> None:
        self.action = action
        self.observation = observation
        super().__init__(
            f"observation {observation!r} has probability 0 after action {action!r} "
            "from this belief; the Bayes update is undefined"
        )
