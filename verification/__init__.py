"""iltl's verification: Büchi satisfaction of policies by Monte Carlo and by exact analysis.

``verification.exact`` explores the product belief graph a policy reaches and solves it;
``verification.montecarlo`` simulates the true POMDP; both return a
:class:`~verification.result.VerificationResult`. ``verification.mdp`` holds the graph
algorithms on finite MDPs and chains (bottom SCCs, maximal end components, reachability).
"""

from __future__ import annotations

from verification.result import VerificationResult

__all__ = ["VerificationResult"]
