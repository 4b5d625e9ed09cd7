"""LP dominance pruning checked against an independent LP model written in cvxpy.

cvxpy formulates the witness LP itself and solves it with Clarabel (an interior-point conic
solver), not HiGHS's simplex that :func:`toolkit.alphavectors.prune_lp` calls through scipy:
agreement is evidence about the pruning logic, not about one solver.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toolkit.alphavectors import prune_lp

cp = pytest.importorskip("cvxpy")


def _witness_margin(alphas: np.ndarray, i: int, A_ub=None, b_ub=None) -> float:
    """max d such that some belief (in the region) prefers vector i to all others by d."""
    K, S = alphas.shape
    b = cp.Variable(S)
    d = cp.Variable()
    others = np.delete(alphas, i, axis=0)
    cons = [b >= 0, cp.sum(b) == 1]
    if len(others):
        cons.append((others - alphas[i]) @ b + d <= 0)
    if A_ub is not None:
        cons.append(A_ub @ b <= b_ub)
    prob = cp.Problem(cp.Maximize(cp.minimum(d, 10.0)), cons)
    prob.solve(solver=cp.CLARABEL)
    return -np.inf if prob.status == "infeasible" else float(d.value)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 8), s=st.integers(2, 5),
       region=st.booleans())
def test_prune_lp_keeps_exactly_the_vectors_with_a_witness(seed, k, s, region):
    rng = np.random.default_rng(seed)
    alphas = rng.normal(size=(k, s))
    A_ub = b_ub = None
    if region:  # a label region such as P(s0) <= 0.6
        A_ub, b_ub = np.eye(1, s), np.array([0.6])
    kept = set(prune_lp(alphas, A_ub=A_ub, b_ub=b_ub, tol=1e-7).tolist())
    margins = [_witness_margin(alphas, i, A_ub, b_ub) for i in range(k)]
    for i, m in enumerate(margins):
        if m > 1e-5:
            assert i in kept, f"vector {i} wins somewhere by {m} but was pruned"
        elif m < -1e-5:
            assert i not in kept, f"vector {i} is dominated by {-m} but was kept"
