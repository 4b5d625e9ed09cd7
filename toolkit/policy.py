"""Policies on the product belief MDP, and the controller interface the verifier and simulator use.

A policy is anything that picks a product action from a product state, possibly with memory:

* an object with ``act(b, q)`` returning a model action (index or name), an
  :class:`~toolkit.product.EpsilonMove` or a product action index (``A + k`` for
  ``ldba.epsilon_edges[k]``); if it also has ``controller(product)`` returning a
  :class:`Controller` (the learner's policies do: their executed policy has a progress
  counter), that controller is used;
* a plain function of the belief ``b -> action`` (:class:`BeliefPolicy`); it knows nothing of the
  LDBA, so its epsilon-moves are resolved by a rule (below);
* a finite-state controller over observations (:class:`FiniteStateController`);
* alpha vectors, e.g. a SARSOP ``.policy`` file (:class:`AlphaVectorPolicy`,
  :func:`read_sarsop_policy`): the action of the best vector at ``b``.

:func:`as_controller` turns any of these into a :class:`Controller`, the one interface that
:mod:`verification` and the simulator use: ``memory0``, ``act(b, q, m)`` and
``next_memory(m, action, observation)``.

Epsilon rules for policies that do not choose epsilon-moves themselves:

``"optimal"`` (default)
    The epsilon-moves are left to the verifier, which resolves them to maximise the probability
    of the Büchi condition. For the LDBAs of :func:`automata.translate` (built, as SEJK16's, to
    be usable for MDPs) this is the probability that the policy's belief sequence satisfies the
    formula, so it is the number users usually mean. Monte Carlo follows every run of the LDBA
    on the word at once; exact analysis maximises over the epsilon choices. That maximum is
    the satisfaction probability only for automata that are *good for MDPs* (no jump has to
    guess the future): :func:`as_controller` refuses this rule, with a one-line
    :class:`PolicyError`, for an LDBA with epsilon-edges that is not marked so
    (:attr:`automata.ldba.LDBA.good_for_mdps`; :func:`automata.hoa.from_hoa` marks imported
    ones only when told ``assume_good_for_mdps=True``). The same holds for a controller that
    leaves its jumps to the verifier (``epsilon_by_verifier``, e.g. a learned policy's default
    controller).
``"never"``
    No epsilon-move is ever taken (only the initial component is used).
``"first"``
    Take an epsilon-move as soon as one is enabled, the first in ``epsilon_edges`` order.
a function ``rule(b, q) -> EpsilonMove | None``
    The user's rule, asked at every step before the policy's action.
"""

from __future__ import annotations

import dataclasses
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable, Hashable, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from toolkit.errors import ModelError, ParseError, PolicyError
from toolkit.model import POMDP
from toolkit.product import EpsilonMove, Product, ProductError

EpsilonRule = str | Callable[[np.ndarray, int], "EpsilonMove | None"]


@runtime_checkable
class ProductPolicy(Protocol):
    """Anything with ``act(b, q)``: a policy on the product belief MDP."""

    def act(self, belief: np.ndarray, q: int) -> Any: ...


@dataclasses.dataclass(frozen=True, eq=False)
class BeliefPolicy:
    """A plain function of the belief, ``fn(b) -> model action`` (index or name).

    ``batch`` is an optional vectorised form ``batch(B) -> actions`` over an ``(N, S)`` array.
    """

    fn: Callable[[np.ndarray], Any]
    batch: Callable[[np.ndarray], np.ndarray] | None = None
    name: str = "belief policy"


@dataclasses.dataclass(frozen=True, eq=False)
class AlphaVectorPolicy:
    """The greedy policy of a set of alpha vectors: at ``b``, the action of ``argmax alpha . b``.

    ``alphas`` is ``(K, S)``, ``actions`` is ``(K,)`` (model action indices). Ties go to the
    first vector. ``value(b)`` is ``max alpha . b``.
    """

    alphas: np.ndarray
    actions: np.ndarray

    def __post_init__(self) -> None:
        al = np.asarray(self.alphas, dtype=float)
        ac = np.asarray(self.actions, dtype=np.int64)
        if al.ndim != 2 or ac.shape != (al.shape[0],) or al.shape[0] == 0:
            raise PolicyError(
                f"alpha vectors must be a non-empty (K, S) array with K actions, got "
                f"{al.shape} and {ac.shape}"
            )
        object.__setattr__(self, "alphas", al)
        object.__setattr__(self, "actions", ac)

    def value(self, b: np.ndarray) -> Any:
        v = np.asarray(b, dtype=float) @ self.alphas.T
        return v.max(axis=-1)

    def act_batch(self, B: np.ndarray) -> np.ndarray:
        return self.actions[np.argmax(np.atleast_2d(B) @ self.alphas.T, axis=1)]

    def __call__(self, b: np.ndarray) -> int:
        return int(self.actions[int(np.argmax(self.alphas @ np.asarray(b, dtype=float)))])

    def check(self, model: POMDP) -> None:
        if self.alphas.shape[1] != model.n_states:
            raise PolicyError(
                f"the alpha vectors have {self.alphas.shape[1]} entries but the model has "
                f"{model.n_states} states: a policy for another model?"
            )
        bad = (self.actions < 0) | (self.actions >= model.n_actions)
        if bad.any():
            raise PolicyError(
                f"alpha vector {int(np.flatnonzero(bad)[0])} has action "
                f"{int(self.actions[bad][0])}, but the model has {model.n_actions} actions"
            )


@dataclasses.dataclass(frozen=True, eq=False)
class FiniteStateController:
    """A finite-state controller over observations (a policy graph).

    Node ``n`` plays ``actions[n]`` (a model action index); after observation ``o`` the
    controller moves to ``transitions[n][o]``. It starts in node ``initial``. The belief and
    the LDBA state are not read; epsilon-moves follow the epsilon rule.
    """

    actions: tuple[int, ...]
    transitions: tuple[tuple[int, ...], ...]
    initial: int = 0

    def check(self, model: POMDP) -> None:
        n = len(self.actions)
        if n == 0 or len(self.transitions) != n or not 0 <= self.initial < n:
            raise PolicyError(
                "a finite-state controller needs one action and one transition row per node "
                "and an initial node among them"
            )
        for i, (a, row) in enumerate(zip(self.actions, self.transitions, strict=True)):
            if not 0 <= a < model.n_actions:
                raise PolicyError(f"controller node {i} plays action {a}, but the model has "
                                  f"{model.n_actions} actions")
            if len(row) != model.n_observations or any(not 0 <= t < n for t in row):
                raise PolicyError(
                    f"controller node {i} needs a successor node in 0..{n - 1} for each of the "
                    f"model's {model.n_observations} observations"
                )


@dataclasses.dataclass(frozen=True, eq=False)
class Controller:
    """The uniform interface to a policy on one product.

    ``act(b, q, m)`` returns a product action index; ``next_memory(m, a, o)`` the next memory
    after product action ``a`` and observation ``o`` (``o = -1`` after an epsilon-action).
    When ``epsilon_by_verifier`` is true, ``act`` returns model actions only and the
    verifier treats the epsilon-moves as its own choice (the ``"optimal"`` rule).
    ``act_batch(B, Q)``, when present, does the same for many runs at once (memoryless
    policies); ``act_batch_memory(B, Q, memories)`` for policies with memory.
    """

    product: Product
    memory0: Hashable
    _act: Callable[[np.ndarray, int, Hashable], Any]
    _next: Callable[[Hashable, int, int], Hashable] | None = None
    epsilon_by_verifier: bool = False
    _batch: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    description: str = ""
    _batch_memory: Callable[[np.ndarray, np.ndarray, list[Hashable]], Any] | None = None

    def act(self, b: np.ndarray, q: int, memory: Hashable = None) -> int:
        return self.product.resolve(self._act(b, q, memory), q)

    def next_memory(self, memory: Hashable, action: int, observation: int) -> Hashable:
        return memory if self._next is None else self._next(memory, action, observation)

    @property
    def has_memory(self) -> bool:
        return self._next is not None

    @property
    def vectorised(self) -> bool:
        """Whether :meth:`act_batch` is available (memoryless policies with a batch form)."""
        return self._batch is not None and self._next is None

    def act_batch_memory(self, B: np.ndarray, Q: np.ndarray,
                         memories: list[Hashable]) -> np.ndarray:
        """Product actions for many ``(b, q, memory)`` at once: the controller's batch form
        where it has one (a learned policy's lookahead is batched), else one by one."""
        if self._batch_memory is None:
            return np.array([self.act(b, int(q), m) for b, q, m in zip(B, Q, memories,
                                                                       strict=True)],
                            dtype=np.int64)
        acts = self._batch_memory(np.atleast_2d(B), np.asarray(Q), memories)
        return np.array([self.product.resolve(a, int(q)) for a, q in zip(acts, Q, strict=True)],
                        dtype=np.int64)

    def act_batch(self, B: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Model actions for many product states at once (memoryless vectorised policies)."""
        if self._batch is None:
            return np.array([self.act(b, int(q)) for b, q in zip(B, Q, strict=True)])
        return np.asarray(self._batch(np.atleast_2d(B), np.asarray(Q)), dtype=np.int64)


_NOT_GFM = (
    "this LDBA has epsilon-edges and is not marked good for MDPs (from_hoa marks imported ones "
    "only with assume_good_for_mdps=True), so maximising over its jumps may understate the "
    "satisfaction probability"
)


def _refuse_optimal(product: Product, what: str) -> None:
    """Raise a one-line :class:`PolicyError` when the verifier may not resolve ``product``'s
    epsilon-jumps by maximising (its LDBA is not known to be good for MDPs)."""
    if not product.ldba.trusted_for_optimal:
        raise PolicyError(f"{what}: {_NOT_GFM}; pass another rule (epsilon='never', 'first' or "
                          "a function; --epsilon on the command line)")


def _refuse_verifier_jumps(product: Product, what: str) -> None:
    """The same refusal for a controller that leaves its epsilon-moves to the verifier."""
    if not product.ldba.trusted_for_optimal:
        raise PolicyError(f"{what} leaves its epsilon-moves to the verifier, but {_NOT_GFM}; "
                          "give a controller that plays its own (for a learned policy: "
                          "policy.controller(product, epsilon='policy'))")


def _epsilon_wrap(
    product: Product, rule: EpsilonRule, inner: Callable[[np.ndarray, int, Hashable], Any]
) -> tuple[Callable[[np.ndarray, int, Hashable], Any], bool]:
    if rule == "optimal":
        _refuse_optimal(product, "epsilon rule 'optimal' refused")
        return inner, True
    if rule == "never":
        return inner, False
    if rule == "first":
        def act_first(b: np.ndarray, q: int, m: Hashable) -> Any:
            eps = product.epsilon_actions_at(q)
            return eps[0] if eps else inner(b, q, m)
        return act_first, False
    if callable(rule):
        def act_user(b: np.ndarray, q: int, m: Hashable) -> Any:
            move = rule(b, q)
            return move if move is not None else inner(b, q, m)
        return act_user, False
    raise PolicyError(
        f"unknown epsilon rule {rule!r}: use 'optimal', 'never', 'first' or a function"
    )


def _model_actions_only(product: Product, rule: EpsilonRule) -> bool:
    """Whether under ``rule`` a belief policy's controller only ever plays model actions,
    so that its batch form can choose for many runs at once."""
    return rule in ("optimal", "never") or not product.epsilon_actions


def as_controller(policy: Any, product: Product, *, epsilon: EpsilonRule = "optimal") -> Controller:
    """Wrap ``policy`` (any kind this module lists) as a :class:`Controller` on ``product``.

    ``epsilon`` is the rule for policies that do not pick epsilon-moves themselves; it is
    ignored for objects with ``act(b, q)``, which choose their own. Policies that do not fit
    the model (alpha vectors of the wrong length, actions out of range) raise
    :class:`PolicyError`, and so does the ``"optimal"`` rule (or a controller that leaves its
    jumps to the verifier) on an LDBA that is not known to be good for MDPs.
    """
    model = product.model
    if isinstance(policy, Controller):
        if policy.product is not product:
            raise PolicyError("this controller was built for another product")
        if policy.epsilon_by_verifier:
            _refuse_verifier_jumps(product, "this controller")
        return policy
    if isinstance(policy, AlphaVectorPolicy):
        policy.check(model)
        pol = policy
        act, by_verifier = _epsilon_wrap(product, epsilon, lambda b, q, m: pol(b))
        batch = (lambda B, Q: pol.act_batch(B)) if _model_actions_only(product, epsilon) else None
        return Controller(product, None, act, None, by_verifier, batch,
                          f"alpha vectors ({policy.alphas.shape[0]})")
    if isinstance(policy, FiniteStateController):
        policy.check(model)
        fsc = policy
        act, by_verifier = _epsilon_wrap(product, epsilon, lambda b, q, m: fsc.actions[int(m)])  # type: ignore[call-overload]

        def nxt(m: Hashable, a: int, o: int) -> Hashable:
            return m if o < 0 else fsc.transitions[int(m)][o]  # type: ignore[call-overload]

        return Controller(product, policy.initial, act, nxt, by_verifier, None,
                          f"finite-state controller ({len(policy.actions)} nodes)")
    if isinstance(policy, BeliefPolicy) or (callable(policy) and not hasattr(policy, "act")):
        fn = policy.fn if isinstance(policy, BeliefPolicy) else policy
        bfn = policy.batch if isinstance(policy, BeliefPolicy) else None
        act, by_verifier = _epsilon_wrap(product, epsilon, lambda b, q, m: fn(b))
        batch = None
        if bfn is not None and _model_actions_only(product, epsilon):
            bf = bfn
            batch = lambda B, Q: bf(B)  # noqa: E731
        return Controller(product, None, act, None, by_verifier, batch, "belief policy")
    make = getattr(policy, "controller", None)
    if callable(make):
        # A policy with memory of its own (the learner's progress counter) knows best how to
        # run; its memoryless act(b, q) alone would not be the executed policy.
        ctrl = make(product)
        if not isinstance(ctrl, Controller) or ctrl.product is not product:
            raise PolicyError(f"{type(policy).__name__}.controller(product) must return a "
                              "Controller for that product")
        if ctrl.epsilon_by_verifier:
            _refuse_verifier_jumps(product, f"{type(policy).__name__}.controller(product)")
        return ctrl
    if hasattr(policy, "act"):
        check = getattr(policy, "check", None)
        if callable(check):
            check(product)
        p = policy
        batch = getattr(policy, "act_batch", None)
        return Controller(product, None, lambda b, q, m: p.act(b, q), None, False,
                          batch if callable(batch) else None, type(policy).__name__)
    raise PolicyError(
        f"cannot use {type(policy).__name__} as a policy: give an object with act(b, q), a "
        "function of the belief, a FiniteStateController or alpha vectors"
    )


# -- SARSOP .policy files (APPL's alpha-vector XML) ---------------------------------------------


def read_sarsop_policy(path: str | Path, model: POMDP | None = None) -> AlphaVectorPolicy:
    """Read a SARSOP (APPL) ``.policy`` file of alpha vectors.

    With ``model``, the vectors are checked against it (length, action range). Malformed
    files raise :class:`~toolkit.errors.ParseError` naming the file and line.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="latin-1")
    except OSError as e:
        raise ModelError(f"{p}: cannot read: {e.strerror}") from e
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        line, col = e.position
        raise ParseError(f"not a SARSOP policy (XML: {e})", file=str(p), line=line,
                         column=col + 1) from e
    av = root.find("AlphaVector") if root.tag != "AlphaVector" else root
    if av is None:
        raise ParseError("no <AlphaVector> element: not a SARSOP policy file", file=str(p),
                         line=1, column=1)
    alphas: list[list[float]] = []
    actions: list[int] = []
    for i, vec in enumerate(av.findall("Vector")):
        try:
            action = int(vec.get("action", ""))
            if not -2**31 <= action < 2**31:
                raise ValueError(f"action {_short_number(action)} out of range")
            actions.append(action)
            alphas.append([float(x) for x in (vec.text or "").split()])
        except ValueError as e:
            raise ParseError(f"vector {i}: bad action or number ({e})", file=str(p),
                             line=_vector_line(text, i), column=1) from e
    if not alphas:
        raise ParseError("the policy has no <Vector> elements", file=str(p), line=1, column=1)
    n = len(alphas[0])
    for i, a in enumerate(alphas):
        if len(a) != n:
            raise ParseError(f"vector {i} has {len(a)} entries, the first has {n}",
                             file=str(p), line=_vector_line(text, i), column=1)
    declared = av.get("vectorLength")
    if declared is not None and re.fullmatch(r"[0-9]{1,18}", declared.strip()) \
            and int(declared) != n:
        raise ParseError(f"vectorLength says {declared} but vectors have {n}", file=str(p),
                         line=1, column=1)
    pol = AlphaVectorPolicy(np.array(alphas), np.array(actions))
    if model is not None:
        try:
            pol.check(model)
        except PolicyError as e:
            raise PolicyError(f"{p}: {e}") from None
    return pol


def _short_number(n: int) -> str:
    s = str(n)
    return s if len(s) <= 20 else f"{s[:10]}...({len(s)} digits)"


def _vector_line(text: str, index: int) -> int:
    pos = -1
    for _ in range(index + 1):
        pos = text.find("<Vector", pos + 1)
        if pos < 0:
            return 1
    return text.count("\n", 0, pos) + 1


def format_sarsop_policy(policy: AlphaVectorPolicy, model_name: str = "") -> str:
    """The text of a SARSOP ``.policy`` file for ``policy`` (floats written exactly)."""
    K, S = policy.alphas.shape
    lines = [
        '<?xml version="1.0" encoding="ISO-8859-1"?>',
        f'<Policy version="0.1" type="value" model="{_xml_attr(model_name)}">',
        f'<AlphaVector vectorLength="{S}" numObsValue="1" numVectors="{K}">',
    ]
    for a, row in zip(policy.actions, policy.alphas, strict=True):
        vals = " ".join(repr(float(x)) for x in row)
        lines.append(f'<Vector action="{int(a)}" obsValue="0">{vals} </Vector>')
    lines += ["</AlphaVector> </Policy>", ""]
    return "\n".join(lines)


def write_sarsop_policy(policy: AlphaVectorPolicy, path: str | Path, model_name: str = "") -> None:
    """Write ``policy`` as a SARSOP ``.policy`` file, atomically."""
    from toolkit.fileio import atomic_write_text

    atomic_write_text(Path(path), format_sarsop_policy(policy, model_name))


def _xml_attr(s: str) -> str:
    return (s.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")
            .replace(">", "&gt;"))


def alpha_policy(alphas: Sequence[Sequence[float]], actions: Sequence[int]) -> AlphaVectorPolicy:
    """Shorthand for :class:`AlphaVectorPolicy` from lists."""
    return AlphaVectorPolicy(np.asarray(alphas, dtype=float), np.asarray(actions))


__all__ = [
    "AlphaVectorPolicy",
    "BeliefPolicy",
    "Controller",
    "EpsilonMove",
    "FiniteStateController",
    "PolicyError",
    "ProductError",
    "ProductPolicy",
    "alpha_policy",
    "as_controller",
    "format_sarsop_policy",
    "read_sarsop_policy",
    "write_sarsop_policy",
]
