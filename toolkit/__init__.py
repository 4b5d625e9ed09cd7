"""iltl's toolkit: POMDP models, beliefs, simulation, the product belief MDP and the learner.

The public names are imported lazily (PEP 562), so that ``import toolkit`` and ``iltl --help``
stay fast; ``from toolkit import POMDP`` works as usual.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "POMDP": "toolkit.model",
    "read_pomdp": "toolkit.cassandra",
    "parse_pomdp": "toolkit.cassandra",
    "write_pomdp": "toolkit.cassandra",
    "format_pomdp": "toolkit.cassandra",
    "Simulator": "toolkit.simulate",
    "POMDPEnv": "toolkit.simulate",
    "rollout": "toolkit.simulate",
    "HistoryRecorder": "toolkit.simulate",
    "IltlError": "toolkit.errors",
    "ModelError": "toolkit.errors",
    "ParseError": "toolkit.errors",
    "ZeroProbabilityObservation": "toolkit.errors",
    "Product": "toolkit.product",
    "EpsilonMove": "toolkit.product",
    "as_controller": "toolkit.policy",
    "BeliefPolicy": "toolkit.policy",
    "AlphaVectorPolicy": "toolkit.policy",
    "FiniteStateController": "toolkit.policy",
    "read_sarsop_policy": "toolkit.policy",
    "write_sarsop_policy": "toolkit.policy",
    "learn": "toolkit.learner",
    "load_policy": "toolkit.learned",
    "discounted_return": "toolkit.evaluate",
}

__all__ = sorted([*_EXPORTS, "belief", "__version__"])


def __getattr__(name: str) -> Any:
    if name == "belief":
        return importlib.import_module("toolkit.belief")
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'toolkit' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
