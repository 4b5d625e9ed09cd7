"""Finite-MDP algorithms, as the verifier uses them: re-exported from :mod:`toolkit.finite_mdp`.

They serve the learner (``Q_p`` on its sampled graph) and the verifier (explored belief graphs)
alike, so they live below both packages; this module keeps the verifier's name for them.
"""

from __future__ import annotations

from toolkit.finite_mdp import (
    FiniteMDP,
    MDPError,
    bottom_sccs,
    chain_buchi_probability,
    max_buchi,
    max_reachability,
    maximal_end_components,
    reach_probability,
)

__all__ = [
    "FiniteMDP",
    "MDPError",
    "bottom_sccs",
    "chain_buchi_probability",
    "max_buchi",
    "max_reachability",
    "maximal_end_components",
    "reach_probability",
]
