"""The paper's literal rules, stated in test code, so that tests can show that they fail.

Taken literally, the paper (Algorithm 1 and its section on ``A_safe``) says:

* ``Q_p`` with "``V_p = 1`` on accepting product states", which amounts to the maximal
  probability of reaching ``B x`` once (not of visiting it infinitely often);
* ``A_safe = {a : Q_p = 1}``, with no progress mechanism (no attractor, no loss budget).

The toolkit runs the corrected rules (``docs/corrections.md``, sections 3 and 6); these are
built on its extension points: :class:`toolkit.learner.Rules` for the learner and the hooks
:meth:`toolkit.learned.LearnedPolicy.admits` / :attr:`~toolkit.learned.LearnedPolicy.makes_progress`
for the executed policy. :func:`learn_literal` is ``learn`` with these rules.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from toolkit.finite_mdp import max_reachability
from toolkit.learned import LearnedPolicy
from toolkit.learner import LearnResult, Rules, learn
from toolkit.product import Product

#: ``Q_p`` values at least this are "= 1".
ONE = 1.0 - 1e-12


class LiteralPolicy(LearnedPolicy):
    """The executed policy under the literal rules: ``A_safe = {Q_p = 1}``, no progress."""

    def admits(self, qp: np.ndarray, q: int, budget: int = 0,
               costs: np.ndarray | None = None) -> np.ndarray:
        return np.asarray(qp >= ONE)

    @property
    def makes_progress(self) -> bool:
        return False


class LiteralRules(Rules):
    """The learner under the literal rules: ``V_p = 1`` on accepting states (reachability),
    ``A_safe = {Q_p = 1}``, no ties toward the attractor, a :class:`LiteralPolicy`."""

    name = "literal"
    progress = False
    delegate_unconstrained = False
    policy_class = LiteralPolicy

    def satisfaction(self, mdp: Any) -> tuple[np.ndarray, np.ndarray]:
        return max_reachability(mdp, mdp.accepting)

    def safe(self, table: np.ndarray, known: np.ndarray, tau: float) -> np.ndarray:
        return np.asarray(np.nan_to_num(table, nan=-1.0) >= ONE)


def learn_literal(product: Product, **options: Any) -> LearnResult:
    """:func:`toolkit.learner.learn` with the paper's literal rules."""
    return learn(product, rules=LiteralRules(), **options)
