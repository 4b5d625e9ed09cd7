"""iltl's verification: Büchi satisfaction of policies by Monte Carlo and by exact analysis.

- :func:`verify_exact` (``verification.exact``) explores the product belief graph a policy
  reaches by exact Bayes updates and solves it, with sound bounds for the unexplored frontier;
- :func:`verify_montecarlo` and :func:`sprt` (``verification.montecarlo``) simulate the true
  POMDP, with confidence intervals and a sequential test;
- ``verification.mdp``: bottom SCCs, maximal end components, reachability and Büchi values of
  finite chains and MDPs; ``verification.graph``: DOT, GraphML and pictures of explored
  graphs; ``verification.storm``: export to Storm's DRN format and Storm as an oracle;
  ``verification.export``: the Markov chains a policy induces (DRN, for Storm) and
  finite-state controllers as JSON.

All return or use :class:`~verification.result.VerificationResult`. Names are imported lazily.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "VerificationResult": "verification.result",
    "verify_exact": "verification.exact",
    "explore": "verification.exact",
    "explore_all_actions": "verification.exact",
    "BeliefGraph": "verification.exact",
    "verify_montecarlo": "verification.montecarlo",
    "sprt": "verification.montecarlo",
    "FiniteMDP": "verification.mdp",
    "max_buchi": "verification.mdp",
    "chain_buchi_probability": "verification.mdp",
    "induced_chain": "verification.export",
    "state_chain": "verification.export",
    "write_chains": "verification.export",
    "fsc_to_json": "verification.export",
    "write_fsc_json": "verification.export",
    "storm_check_drn": "verification.storm",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'verification' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
