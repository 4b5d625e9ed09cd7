"""Every exception type of the three packages, in one module with one base.

Every error that bad user input can cause derives from :class:`IltlError`; the ``iltl``
command prints such an error as one line and exits with status 2. The modules that raise an
error also export it under its old name (``automata.ldba.LDBAError``,
``verification.exact.VerificationError``, ...), so ``except`` clauses may name either.

Examples
--------
>>> from automata import parse
>>> try:
...     parse("F (P(goal) > ")
... except IltlError as e:
...     print(type(e).__name__, e.line, e.column)
FormulaSyntaxError 1 14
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


class ProductError(IltlError, ValueError):
    """A product built from mismatched parts, or an action not enabled where it is used."""


class MDPError(IltlError, ValueError):
    """A finite chain or MDP that is ill-formed (shapes, distributions, empty choice sets)."""


class PolicyError(IltlError, ValueError):
    """A policy that does not fit the model or product it is used with."""


class FormulaError(IltlError, ValueError):
    """A formula or an atomic proposition is ill-formed (wrong bounds, unsupported function,
    symbol that is no belief quantity, number too large, unbound proposition, ...)."""


class LDBAError(FormulaError):
    """An automaton that is not a valid LDBA, or an operation it does not support."""


class TranslationLimitError(LDBAError):
    """The automaton would exceed the configured state limit."""


class TranslationBudgetError(TranslationLimitError):
    """A translation ran past its time or memory budget (``max_seconds``, ``max_memory_mb``)."""



class MonteCarloError(IltlError, ValueError):
    """A Monte Carlo setting out of range (confidence, precision, budget, horizon, ...)."""


class StormError(IltlError, RuntimeError):
    """stormpy is missing, or Storm rejected a model."""


class VerificationError(IltlError, ValueError):
    """Bad verification settings (budgets, tolerance) or a graph that cannot be analysed."""

# -- formula syntax errors: a caret under the offending position --------------------------------


def _excerpt(text: str, pos: int, width: int = 72) -> tuple[int, int, str]:
    pos = max(0, min(pos, len(text)))
    line_start = text.rfind("\n", 0, pos) + 1
    line_end = text.find("\n", pos)
    if line_end < 0:
        line_end = len(text)
    line_no = text.count("\n", 0, pos) + 1
    col = pos - line_start
    lo = max(line_start, pos - width // 2)
    hi = min(line_end, lo + width)
    lo = max(line_start, min(lo, hi - width))
    shown = text[lo:hi].replace("\t", " ").replace("\r", " ")
    prefix = "..." if lo > line_start else ""
    suffix = "..." if hi < line_end else ""
    caret = " " * (len(prefix) + pos - lo) + "^"
    return line_no, col + 1, f"    {prefix}{shown}{suffix}\n    {caret}"


class FormulaSyntaxError(ParseError):
    """A formula does not parse. ``str()`` is ``"LINE:COLUMN: REASON"`` and then the formula
    with a caret under the offending position; ``reason`` is the first line alone."""

    def __init__(self, reason: str, text: str, position: int) -> None:
        line, column, shown = _excerpt(text, position)
        self.reason = reason
        self.text = text
        self.position = position
        super().__init__(f"{reason}\n{shown}", line=line, column=column)
