"""Finite-MDP algorithms, as the verifier uses them: re-exported from :mod:`toolkit.finite_mdp`.

They serve the learner (``Q_p`` on its sampled graph) and the verifier (explored belief graphs)
alike, so they live below both packages; this module keeps the verifier's name for them.
"""

from __future__ import annotations

from toolkit import finite_mdp as _impl
from toolkit.finite_mdp import *  # noqa: F403  (the same public names)

__all__ = list(_impl.__all__)
