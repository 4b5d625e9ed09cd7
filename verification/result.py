"""The result of a verification run, shared by the exact and the Monte Carlo methods."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any


@dataclasses.dataclass(frozen=True)
class VerificationResult:
    """What a verifier found about ``P(the Büchi condition holds)`` under a policy.

    ``value`` is the method's estimate; ``lower`` and ``upper`` are sound bounds for
    ``method == "exact"`` (the unexplored frontier counted as rejecting, then as accepting) and
    the confidence interval at level ``confidence`` for ``method == "montecarlo"``
    (``confidence`` is 1.0 for exact bounds). ``runs`` (Monte Carlo) or ``nodes`` (exact)
    says how much work was done, ``seconds`` how long it took. ``parameters`` holds the
    settings that produced the result (tolerance, budgets, horizon, seed, ...), ``details``
    method-specific counts (BSCCs, runs decided exactly, ...), and ``notes`` human-readable
    caveats (a budget was hit, runs were judged by the horizon rule, ...).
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

    @property
    def width(self) -> float:
        return self.upper - self.lower

    @property
    def converged(self) -> bool:
        """Exact: lower == upper (no frontier mass). Monte Carlo: always False by nature."""
        return self.method == "exact" and self.upper - self.lower <= 0.0

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: ``method``, ``value``, ``lower``, ``upper``, ``confidence``,
        ``runs`` or ``nodes``, ``seconds``, then ``parameters``, ``details`` and ``notes``."""
        out: dict[str, Any] = {
            "method": self.method,
            "value": _num(self.value),
            "lower": _num(self.lower),
            "upper": _num(self.upper),
            "confidence": self.confidence,
        }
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

    def __str__(self) -> str:
        if self.method == "exact":
            head = (f"exact: P = {self.value:.10g}  sound bounds [{self.lower:.10g}, "
                    f"{self.upper:.10g}]")
            work = f"{self.nodes} nodes"
        else:
            head = (f"{self.method}: P ~ {self.value:.6g}  {100 * self.confidence:g}% interval "
                    f"[{self.lower:.6g}, {self.upper:.6g}]")
            work = f"{self.runs} runs"
        lines = [f"{head}  ({work}, {self.seconds:.3g} s)"]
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
