"""The product belief MDP of a POMDP and an LDBA (the paper's Definition "product").

A product state is a pair ``(b, q)`` of a belief and an LDBA state. Its actions are the model's
actions ``0 .. A-1`` and one epsilon-action per epsilon-edge of the LDBA, numbered ``A + k``
for ``ldba.epsilon_edges[k]`` (so ``A + k`` is the diagram's epsilon_{k+1}).

* Under a model action ``a`` and observation ``o``, ``(b, q)`` moves to ``(b', delta(q, L(b)))``
  where ``b'`` is the Bayes update of ``b`` and ``L(b)`` is the label of the belief being *left*
  (``docs/corrections.md``, section 2). The automaton part is therefore the same for every
  observation; only the belief part branches, with probability ``P(o | b, a)``.
* An epsilon-action ``A + k`` is enabled only in the source state of its epsilon-edge; it moves
  ``q`` along that edge and leaves ``b`` as it is.
* The accepting product states ``B x`` are those whose ``q`` is accepting.

The LDBA's implicit rejecting sink (no edge for the letter) is the automaton state ``-1``
(:data:`SINK`); a product state with ``q = -1`` can never be accepting.

Everything here is a pure function of the model, the automaton and the labeler; nothing is
learned or cached across calls, so the verifier and the learner can share it.
"""

from __future__ import annotations

import dataclasses
from functools import cached_property
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from toolkit.belief import bayes_actions, sparse_successors
from toolkit.errors import ModelError, ProductError
from toolkit.model import POMDP

if TYPE_CHECKING:
    from automata.labels import Labeler
    from automata.ldba import LDBA

#: The automaton state standing for the LDBA's implicit rejecting sink.
SINK = -1


class EpsilonMove(NamedTuple):
    """A policy's choice to take the epsilon-edge from the current LDBA state to ``target``."""

    target: int


class ProductSuccessors(NamedTuple):
    """The successors of one product state under one action.

    ``probabilities[k]`` is the probability of the ``k``-th successor, whose belief is
    ``beliefs[k]`` and automaton state ``states[k]``; ``observations[k]`` is the observation
    that led there (``-1`` for an epsilon-action). Only successors of positive probability are
    listed; the probabilities sum to 1.
    """

    probabilities: np.ndarray
    beliefs: np.ndarray
    states: np.ndarray
    observations: np.ndarray


@dataclasses.dataclass(frozen=True, eq=False)
class Product:
    """The product belief MDP ``M x A`` of ``model`` and ``ldba``.

    Build with :func:`product`. ``labeler`` computes ``L(b)`` with its bit ``i`` equal to the
    truth of ``ldba.aps[i]``, which is the letter numbering the LDBA's guards use.
    """

    model: POMDP
    ldba: LDBA
    labeler: Labeler

    # -- actions -------------------------------------------------------------------------------

    @property
    def n_model_actions(self) -> int:
        return self.model.n_actions

    @cached_property
    def epsilon_actions(self) -> tuple[tuple[int, int], ...]:
        """``epsilon_actions[k] = (q, t)``: product action ``A + k`` follows edge ``q -> t``."""
        return tuple(self.ldba.epsilon_edges)

    @property
    def n_actions(self) -> int:
        """Model actions plus epsilon-actions."""
        return self.model.n_actions + len(self.epsilon_actions)

    @cached_property
    def _epsilon_by_state(self) -> dict[int, tuple[int, ...]]:
        out: dict[int, list[int]] = {}
        for k, (q, _) in enumerate(self.epsilon_actions):
            out.setdefault(q, []).append(self.model.n_actions + k)
        return {q: tuple(v) for q, v in out.items()}

    def epsilon_actions_at(self, q: int) -> tuple[int, ...]:
        """The product actions of the epsilon-edges leaving ``q`` (empty for most states)."""
        return self._epsilon_by_state.get(int(q), ())

    def enabled_actions(self, q: int) -> tuple[int, ...]:
        """Every product action enabled in a product state with automaton state ``q``."""
        return (*range(self.model.n_actions), *self.epsilon_actions_at(q))

    def is_epsilon(self, action: int) -> bool:
        return int(action) >= self.model.n_actions

    def action_name(self, action: int) -> str:
        """The model's action name, or ``eps{k+1}`` for epsilon-action ``A + k``."""
        a = int(action)
        if 0 <= a < self.model.n_actions:
            return self.model.actions[a]
        k = a - self.model.n_actions
        if 0 <= k < len(self.epsilon_actions):
            return f"eps{k + 1}"
        raise ProductError(f"action {a} out of range 0..{self.n_actions - 1}")

    def resolve(self, choice: Any, q: int) -> int:
        """The product action for a policy's ``choice`` at automaton state ``q``.

        ``choice`` is a model action (index or name), an :class:`EpsilonMove`, or a product
        action index ``>= A``. Raises :class:`ProductError` when the epsilon-move is not
        enabled at ``q``.
        """
        A = self.model.n_actions
        if isinstance(choice, EpsilonMove):
            for act in self.epsilon_actions_at(q):
                if self.epsilon_actions[act - A][1] == int(choice.target):
                    return act
            raise ProductError(
                f"the policy chose an epsilon-move from LDBA state {q} to {choice.target}, "
                "but there is no such epsilon-edge"
            )
        if isinstance(choice, str):
            return self.model.action_index(choice)
        a = int(choice)
        if 0 <= a < A:
            return a
        if a in self.epsilon_actions_at(q):
            return a
        raise ProductError(
            f"action {a} is neither a model action (0..{A - 1}) nor an epsilon-action "
            f"enabled at LDBA state {q}"
        )

    # -- states --------------------------------------------------------------------------------

    @property
    def initial_belief(self) -> np.ndarray:
        return self.model.p0

    @property
    def initial_state(self) -> int:
        """The LDBA's initial state ``q0``; the initial product state is ``(p0, q0)``."""
        return self.ldba.initial

    @cached_property
    def _accepting_mask(self) -> np.ndarray:
        m = np.zeros(self.ldba.n_states + 1, dtype=bool)  # last entry: the sink, index -1
        m[sorted(self.ldba.accepting)] = True
        return m

    def is_accepting(self, q: Any) -> Any:
        """Whether automaton state(s) ``q`` are accepting (``B x``); the sink never is."""
        out = self._accepting_mask[np.asarray(q, dtype=np.int64)]
        return bool(out) if np.ndim(out) == 0 else out

    # -- the automaton step --------------------------------------------------------------------

    def letters(self, beliefs: np.ndarray, support: np.ndarray | None = None) -> np.ndarray:
        """``L(b)`` packed as integer letters (bit ``i`` = ``ldba.aps[i]``) for a batch.

        ``support``, a boolean mask of the beliefs' shape, decides the support propositions
        (``b[s] > 0``, ``P(S) >= 1``, ...) instead of the values (:mod:`automata.labels`)."""
        B = np.atleast_2d(beliefs)
        mask = None if support is None else np.atleast_2d(support)
        return self.labeler.codes(B, mask).astype(np.int64)

    def automaton_step(self, q: Any, beliefs: np.ndarray,
                       support: np.ndarray | None = None) -> np.ndarray:
        """``delta(q, L(b))`` for a batch: ``q`` is one state or one per belief; -1 is the sink.
        ``support`` as in :meth:`letters`."""
        B = np.atleast_2d(np.asarray(beliefs, dtype=float))
        Q = np.broadcast_to(np.asarray(q, dtype=np.int64), (B.shape[0],))
        return self.ldba.step_batch(Q, self.letters(B, support))

    # -- successors ----------------------------------------------------------------------------

    def successors(self, b: np.ndarray, q: int, action: int) -> ProductSuccessors:
        """All successors of ``(b, q)`` under product action ``action``, sparse in observations.

        The Bayes updates are :func:`toolkit.belief.sparse_successors` on a batch of one
        (eq. "belief update"): only the states in the support of the predicted belief are
        touched, so this is fast on large sparse models (Tag, RockSample). Beliefs are exact
        Bayes updates in floating point, subnormal values kept (a dense belief's support is
        its nonzero entries, so a flushed value would change a label such as ``b[s] > 0``);
        nothing is merged here. An observation whose probability underflows to 0 is left
        out.
        """
        model = self.model
        a = int(action)
        q = int(q)
        b = np.asarray(b, dtype=float)
        if b.shape != (model.n_states,):
            raise ModelError(f"a belief must have shape ({model.n_states},), got {b.shape}")
        if a >= model.n_actions:
            act = self.resolve(a, q)
            target = self.epsilon_actions[act - model.n_actions][1]
            return ProductSuccessors(
                np.ones(1), b[None, :].copy(), np.array([target], dtype=np.int64),
                np.array([-1], dtype=np.int64),
            )
        if a < 0:
            raise ProductError(f"action {a} out of range 0..{self.n_actions - 1}")
        q_next = int(self.automaton_step(q, b[None, :])[0]) if q != SINK else SINK
        u = sparse_successors(b[None, :], bayes_actions(model)[a], flush=False)
        n = u.observations.size
        beliefs = np.zeros((n, model.n_states))
        beliefs[np.repeat(np.arange(n), np.diff(u.ptr)), u.cols] = u.vals
        return ProductSuccessors(
            u.normalised(), beliefs, np.full(n, q_next, dtype=np.int64), u.observations
        )


def product(model: POMDP, ldba: LDBA, *, margin: float = 0.0) -> Product:
    """The product belief MDP of ``model`` and ``ldba`` (paper, Definition "product").

    The LDBA's atomic propositions are bound to ``model`` (unknown state or region names raise
    :class:`~toolkit.errors.ModelError` naming them). ``margin`` is passed to the labeler.

    Examples
    --------
    >>> from automata import translate
    >>> from toolkit.domains import tiger
    >>> P = product(tiger(), translate("F G (P(tiger-left) > 0.9)"))
    >>> P.ldba
    <LDBA: 2 states (1 initial-component), 1 epsilon-edges, 1 accepting, 1 APs, limit-deterministic>
    >>> [P.action_name(a) for a in range(P.n_actions)]   # the model's, then the epsilon-jump
    ['listen', 'open-left', 'open-right', 'eps1']
    """
    from automata.labels import labeler

    if not isinstance(model, POMDP):
        raise ProductError(f"expected a POMDP, got {type(model).__name__}")
    lab = labeler(list(ldba.aps), model, margin=margin)
    return Product(model, ldba, lab)
