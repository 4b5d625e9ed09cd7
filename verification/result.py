"""The result of a verification run, shared by the exact and the Monte Carlo methods."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any


@dataclasses.dataclass(frozen=True)
class VerificationResult:
    """What a verifier found about ``P(satisfy)``, the probability that the Büchi condition of
    the product holds under a policy (the belief sequence satisfies the formula).

    ``lower`` and ``upper`` are always sound bounds on ``P(satisfy)``:

    * ``method == "exact"``: bounds that hold with certainty (``confidence`` 1.0), from the
      explored belief graph with its unexplored frontier counted as rejecting, then as
      accepting;
    * ``method == "montecarlo"``: a confidence interval at level ``confidence``
      (Clopper--Pearson on each side) that rests on no horizon assumption: runs decided exactly
      (an accepting or rejecting sink of the automaton, or an absorbing belief) count as
      decided, every other run counts as rejecting for ``lower`` and as accepting for
      ``upper``.

    ``value`` is kept for compatibility and is no bound: for exact verification it is a value
    within the bounds (the lower one; both are equal once nothing is left unexplored); for
    Monte Carlo it is ``estimate``. ``estimate`` (Monte Carlo only, else None) is the share of
    runs accepted, those not decided exactly judged by the heuristic that ``estimate_kind``
    names ("horizon rule (accepting in the last K of H steps)"), and ``estimate_interval`` a
    ``confidence`` interval for the probability of *that judgement*, not for ``P(satisfy)``.
    ``value_kind`` and ``bounds_kind`` say in words what ``value`` and ``lower``/``upper`` are.

    ``runs`` (Monte Carlo) or ``nodes`` (exact) says how much work was done, ``seconds`` how
    long it took. ``parameters`` holds the settings that produced the result (tolerance,
    budgets, horizon, seed, ...), ``details`` method-specific counts (BSCCs, runs decided
    exactly, ...), and ``notes`` human-readable caveats (a budget was hit, runs were judged by
    the horizon rule, ...).
    """

    method: str
    value: float
    lower: float
    upper: float
    confidence: float
    seconds: float
    runs: int | None = None
    nodes: int | None = None
    parameters: dict[str, Any] = dataclasses.field(default_factory=dict)
    details: dict[str, Any] = dataclasses.field(default_factory=dict)
    notes: tuple[str, ...] = ()
    estimate: float | None = None
    estimate_kind: str | None = None
    estimate_interval: tuple[float, float] | None = None

    @property
    def width(self) -> float:
        return self.upper - self.lower

    @property
    def converged(self) -> bool:
        """Exact: lower == upper (no frontier mass). Monte Carlo: always False by nature."""
        return self.method == "exact" and self.upper - self.lower <= 0.0

    @property
    def undecided(self) -> int | None:
        """Monte Carlo: how many runs were not decided exactly (counted both ways)."""
        if self.method != "montecarlo" or self.runs is None:
            return None
        d = self.details
        if "accepted_exactly" not in d or "rejected_exactly" not in d:
            return None
        return int(self.runs - d["accepted_exactly"] - d["rejected_exactly"])

    @property
    def bounds_kind(self) -> str:
        """What ``lower`` and ``upper`` are, in words."""
        if self.method == "exact":
            return ("sound bounds on P(satisfy) (the unexplored belief graph counted as "
                    "failing, then as satisfying)")
        if self.method == "montecarlo":
            return (f"sound {100 * self.confidence:g}% confidence interval for P(satisfy) "
                    "(Clopper-Pearson; runs not decided exactly counted as failing for the "
                    "lower end, as satisfying for the upper end)")
        return "bounds on P(satisfy)"

    @property
    def value_kind(self) -> str:
        """What ``value`` is, in words: an estimate (named) or a value within the bounds."""
        if self.estimate is not None and (self.value == self.estimate or (
                math.isnan(self.value) and math.isnan(self.estimate))):
            return f"estimate: {self.estimate_kind or 'the method estimate'}; not a bound"
        if self.method == "exact":
            return ("the lower sound bound" + ("" if self.converged else
                                               " (the exploration did not finish)"))
        return "a value within the bounds"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: ``method``, ``value`` (and ``value_kind``), ``lower``, ``upper``
        (and ``bounds_kind``), ``confidence``, for Monte Carlo ``estimate``, ``estimate_kind``
        and ``estimate_interval``, ``runs`` or ``nodes``, ``seconds``, then ``parameters``,
        ``details`` and ``notes``."""
        out: dict[str, Any] = {
            "method": self.method,
            "value": _num(self.value),
            "value_kind": self.value_kind,
            "lower": _num(self.lower),
            "upper": _num(self.upper),
            "bounds_kind": self.bounds_kind,
            "confidence": self.confidence,
        }
        if self.estimate is not None:
            out["estimate"] = _num(self.estimate)
            out["estimate_kind"] = self.estimate_kind
            out["estimate_interval"] = (None if self.estimate_interval is None else
                                        [_num(x) for x in self.estimate_interval])
        if self.runs is not None:
            out["runs"] = self.runs
        if self.nodes is not None:
            out["nodes"] = self.nodes
        out["seconds"] = round(self.seconds, 6)
        out["parameters"] = _jsonable(self.parameters)
        out["details"] = _jsonable(self.details)
        out["notes"] = list(self.notes)
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=False)

    def headline(self) -> str:
        """The first line of :meth:`__str__`: the bounds, named, and the estimate, named."""
        if self.method == "exact":
            if self.converged:
                head = f"exact: P(satisfy) = {self.lower:.10g}  (sound bounds, complete)"
            else:
                head = (f"exact: P(satisfy) in [{self.lower:.10g}, {self.upper:.10g}]  (sound "
                        "bounds; the unexplored part counted as failing, then as satisfying)")
            return f"{head}  ({self.nodes} nodes, {self.seconds:.3g} s)"
        conf = f"{100 * self.confidence:g}% confidence"
        head = f"{self.method}: P(satisfy) in [{self.lower:.6g}, {self.upper:.6g}] ({conf}, sound: "
        und = self.undecided
        if und == 0:
            head += "every run decided exactly)"
            if self.estimate is not None:
                head += f"; estimate {self.estimate:.6g} = accepted / runs"
        else:
            head += ("undecided runs counted both ways)" if und is None else
                     f"{und} undecided runs counted both ways)")
            if self.estimate is not None:
                head += f"; horizon-rule estimate {self.estimate:.6g} (heuristic)"
        return f"{head}  ({self.runs} runs, {self.seconds:.3g} s)"

    def __str__(self) -> str:
        lines = [self.headline()]
        if self.method != "exact" and self.estimate is not None and self.undecided != 0:
            line = f"  estimate: {self.estimate_kind}"
            if self.estimate_interval is not None:
                lo, hi = self.estimate_interval
                line += (f"; {100 * self.confidence:g}% interval [{lo:.6g}, {hi:.6g}] for that "
                         "judgement, not for P(satisfy)")
            lines.append(line)
        if self.parameters:
            lines.append("  parameters: " + ", ".join(
                f"{k}={v}" for k, v in self.parameters.items()))
        if self.details:
            lines.append("  details: " + ", ".join(f"{k}={v}" for k, v in self.details.items()))
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)


def _num(x: float) -> float | None:
    return None if x is None or (isinstance(x, float) and math.isnan(x)) else float(x)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (bool, int, str)) or x is None:
        return x
    if isinstance(x, float):
        return x if math.isfinite(x) else str(x)
    try:
        import numpy as np

        if isinstance(x, np.generic):
            return _jsonable(x.item())
        if isinstance(x, np.ndarray):
            return _jsonable(x.tolist())
    except ImportError:  # pragma: no cover
        pass
    return str(x)
