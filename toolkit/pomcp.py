"""An online Monte Carlo tree search planner (POMCP-style) on the product belief MDP.

This is the published baseline for the constrained learner: Monte Carlo tree search (UCT,
Kocsis & Szepesvári 2006) on the product of the belief MDP and the LDBA, in the manner of
POMCP (Silver & Veness, "Monte-Carlo planning in large POMDPs", NIPS 2010), with a reward of 1
for each step the LDBA spends in an accepting state. Because an iLTL label is a function of the
belief, the tree holds the *exact* belief at each history node, ``(b, q)``, not a particle set:

* a history node is a product state ``(b, q)``; its actions are the product's enabled actions
  at ``q`` (:meth:`toolkit.product.Product.enabled_actions`: the model's actions and the
  epsilon-moves, the LDBA's jumps);
* under model action ``a`` the successors are the Bayes updates for every observation of
  positive probability (the kernel :func:`toolkit.belief.sparse_successors`, computed once per
  node and action and cached), with ``q' = delta(q, L(b))``, the label of the belief being
  left; the observation of a simulation is drawn from ``P(o | b, a)`` exactly. An epsilon-move
  keeps ``b``, moves ``q`` along its edge, earns nothing and takes no time step;
* a model step taken from an accepting ``q`` earns 1, discounted by ``discount`` per model
  step (the planner's own discount, not the model's). A universal state (every word accepted
  from there, :attr:`automata.ldba.LDBA.universal_states`) ends a simulation with the value
  ``1 / (1 - discount)`` of an accepting step forever; a dead state (no accepting cycle
  reachable, :meth:`~automata.ldba.LDBA.dead_states`, and the rejecting sink
  :data:`toolkit.product.SINK`) ends it with 0;
* actions are chosen by UCB1 on the normalised value ``(1 - discount) * Q`` (in ``[0, 1]``)
  with constant ``exploration``; untried actions first, in product-action order;
* beyond the tree a rollout estimates the value: a hidden state is drawn from the leaf's
  belief, the model is simulated with it, and the belief follows the observations by the
  kernel's one-observation update :func:`toolkit.belief.update_rows` (for the labels, which
  step the LDBA). The default rollout policy is uniform over the enabled actions;
* after a decision, the subtree of the action taken and the observation that followed is kept
  as the next root when the next product state matches it.

The decision at the root is the action of the highest mean return among those tried (ties: more
visits, then the lower product action). The planner gives no bound of any kind: how often it
satisfies the formula is a Monte Carlo estimate (:func:`verification.verify_montecarlo`).

Use it as a policy anywhere (``toolkit.policy.as_controller``, the closed-loop runner, Monte
Carlo): :meth:`POMCP.act` plans from ``(b, q)`` and returns a model action or an
:class:`~toolkit.product.EpsilonMove`; :meth:`POMCP.controller` (which ``as_controller``
uses) keeps each run's subtree in the run's memory, so runs simulated side by side never share
a tree. All randomness comes from the generator passed in.
"""

from __future__ import annotations

import dataclasses
import math
import time
from bisect import bisect_right
from collections.abc import Callable, Hashable
from typing import Any

import numpy as np

from toolkit.belief import bayes_actions, sparse_successors, update_rows
from toolkit.checks import check_int, check_rng
from toolkit.errors import ModelError, PolicyError
from toolkit.policy import Controller
from toolkit.product import SINK, EpsilonMove, Product
from toolkit.simulate import RowSampler

__all__ = ["POMCP", "SearchStats"]

#: Beliefs within this distance (max norm) of a kept node's belief reuse its subtree.
REUSE_TOLERANCE = 1e-9
#: Rollout steps simulated before their labels are computed in one batch.
_CHUNK = 8
#: Uniform numbers drawn from the generator at a time.
_BUFFER = 4096


@dataclasses.dataclass(frozen=True)
class SearchStats:
    """What one decision cost and found.

    ``simulations`` run from the root, in ``seconds``; ``tree_nodes`` history nodes in the tree
    after the search (``new_nodes`` of them made by this search; the rest kept from the
    previous decision when ``reused``); ``max_depth`` the deepest tree node a simulation
    reached (model steps from the root). ``action_values`` lists, for each enabled product
    action at the root, ``(action, visits, mean discounted return)``; ``action`` is the
    product action chosen.
    """

    simulations: int
    seconds: float
    tree_nodes: int
    new_nodes: int
    reused: bool
    max_depth: int
    action: int
    action_values: tuple[tuple[int, int, float], ...]

    def value(self, action: int) -> float:
        """The mean discounted return of product ``action`` at the root (NaN if untried)."""
        for a, n, v in self.action_values:
            if a == action and n > 0:
                return v
        return math.nan


class _Node:
    """A history node ``(b, q)``: its visits and one :class:`_Edge` per enabled action."""

    __slots__ = ("belief", "q", "visits", "edges", "letter")

    def __init__(self, belief: np.ndarray, q: int, letter: int | None = None) -> None:
        self.belief = belief
        self.q = q
        self.visits = 0
        self.edges: list[_Edge] | None = None
        self.letter = letter


class _Edge:
    """An action node: its statistics and, once tried, its cached successors.

    ``cum`` are the cumulative successor probabilities, ``beliefs[k]`` the belief of successor
    ``k`` (observation ``observations[k]``; -1 after an epsilon-move), ``children[k]`` its node
    once made. When ``q_next`` is a dead or universal state the successors are not computed:
    one child stands for all (``beliefs`` is None)."""

    __slots__ = ("action", "visits", "value", "q_next", "cum", "beliefs", "observations",
                 "children")

    def __init__(self, action: int) -> None:
        self.action = action
        self.visits = 0
        self.value = 0.0
        self.q_next = SINK
        self.cum: list[float] | None = None
        self.beliefs: np.ndarray | None = None
        self.observations: list[int] = []
        self.children: list[_Node | None] = []


class _Slot:
    """A run's memory in :meth:`POMCP.controller`: the node to start the next search from,
    then the edge the decision took (set by the decision)."""

    __slots__ = ("node", "edge")

    def __init__(self, node: _Node | None) -> None:
        self.node = node
        self.edge: _Edge | None = None


def _positive_int(name: str, value: Any, minimum: int) -> int:
    return check_int(name, value, minimum, PolicyError)


def _real(name: str, value: Any, low: float, high: float, *, open_low: bool = True,
          open_high: bool = True) -> float:
    """``value`` as a float in the interval (``low``, ``high``), ends open or closed."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    ok = (x > low if open_low else x >= low) and (x < high if open_high else x <= high)
    if isinstance(value, bool) or not ok:
        lo, hi = "(" if open_low else "[", ")" if open_high else "]"
        raise PolicyError(f"{name} = {value!r}: must be a number in {lo}{low}, {high}{hi}")
    return x


class POMCP:
    """Monte Carlo tree search on the product belief MDP (module docstring), as a policy.

    ``simulations`` per decision (None: no limit), or until ``seconds`` have passed when given
    (whichever comes first; a time budget makes the decisions depend on the machine's speed).
    ``depth`` is the horizon of a simulation in model steps (tree and rollout together);
    ``rollout_depth`` the most steps of a rollout beyond the tree (0: leaves are worth 0).
    ``exploration`` is the UCB1 constant on the normalised value ``(1 - discount) * Q``;
    ``discount`` the planner's discount of the acceptance reward. ``rollout_policy(b, q)``, if
    given, picks the rollout's actions (a model action, an :class:`EpsilonMove` or a product
    action index); by default they are uniform over the enabled actions. ``reuse`` keeps the
    subtree of the action taken for the next decision. ``rng`` is the only source of
    randomness. Bad parameters raise :class:`~toolkit.errors.PolicyError`.

    ``last_stats`` is the :class:`SearchStats` of the latest decision.
    """

    def __init__(self, product: Product, *, rng: np.random.Generator,
                 simulations: int | None = 2000, seconds: float | None = None,
                 depth: int = 100, rollout_depth: int = 20, exploration: float = 1.0,
                 discount: float = 0.99,
                 rollout_policy: Callable[[np.ndarray, int], Any] | None = None,
                 reuse: bool = True) -> None:
        if not isinstance(product, Product):
            raise PolicyError(f"POMCP plans on a Product (toolkit.product.product(model, "
                              f"ldba)), got {type(product).__name__}")
        self.rng = check_rng(rng, PolicyError)
        if simulations is None and seconds is None:
            raise PolicyError("give simulations or seconds (or both): the search needs a "
                              "budget")
        self.simulations = None if simulations is None else _positive_int(
            "simulations", simulations, 1)
        self.seconds = None if seconds is None else _real("seconds", seconds, 0.0, math.inf)
        self.depth = _positive_int("depth", depth, 1)
        self.rollout_depth = _positive_int("rollout_depth", rollout_depth, 0)
        self.exploration = _real("exploration", exploration, 0.0, math.inf, open_low=False)
        self.discount = _real("discount", discount, 0.0, 1.0)
        if rollout_policy is not None and not callable(rollout_policy):
            raise PolicyError(f"rollout_policy must be a function (b, q) -> action, got "
                              f"{type(rollout_policy).__name__}")
        self.rollout_policy = rollout_policy
        self.reuse = bool(reuse)
        self.product = product
        self.last_stats: SearchStats | None = None
        self._last: _Edge | None = None
        self._uniforms: list[float] = []
        self._new_nodes = self._max_depth = 0  # this search's counts, for last_stats
        self._automaton_tables()
        self._samplers: tuple[list[RowSampler], list[RowSampler]] | None = None

    def _automaton_tables(self) -> None:
        """The LDBA as lookups: accepting flags and terminal values (index -1: the sink),
        the step table, and the epsilon-edges leaving each state."""
        prod, ldba = self.product, self.product.ldba
        n = ldba.n_states
        self._accepting = [bool(prod.is_accepting(q)) for q in range(n)] + [False]
        self._terminal: dict[int, float] = {SINK: 0.0}
        self._terminal.update({q: 0.0 for q in ldba.dead_states()})
        self._terminal.update({q: 1.0 / (1.0 - self.discount) for q in ldba.universal_states})
        table = ldba.step_table()
        self._table = None if table is None else table.tolist()
        A = prod.n_model_actions
        self._jumps = [[(a, prod.epsilon_actions[a - A][1]) for a in prod.epsilon_actions_at(q)]
                       for q in range(n)] + [[]]
        self._enabled = [list(prod.enabled_actions(q)) for q in range(n)] + [
            list(range(A))]

    def __getstate__(self) -> Any:
        raise PolicyError("a POMCP planner cannot be copied or sent to worker processes (its "
                          "runs would share one random stream): run Monte Carlo with "
                          "workers=1")

    def __repr__(self) -> str:
        budget = [f"simulations={self.simulations}"] if self.simulations is not None else []
        budget += [f"seconds={self.seconds}"] if self.seconds is not None else []
        return (f"POMCP({', '.join(budget)}, depth={self.depth}, rollout_depth="
                f"{self.rollout_depth}, exploration={self.exploration}, discount="
                f"{self.discount})")

    # -- the policy interface ----------------------------------------------------------------

    def act(self, b: np.ndarray, q: int) -> int | EpsilonMove:
        """Plan from product state ``(b, q)``: a model action index, or the
        :class:`EpsilonMove` of the jump chosen. Successive calls follow one run (the subtree
        of the last decision is reused when ``(b, q)`` is one of its successors); for many
        runs side by side use :meth:`controller`, as ``as_controller`` does."""
        arr = self._check_state(b, q)
        last, self._last = self._last, None
        candidate = None if last is None else self._match(last, arr, int(q))
        action, self._last = self._decide(arr, int(q), candidate)
        return self._choice(action)

    def controller(self, product: Product) -> Controller:
        """This planner as a :class:`~toolkit.policy.Controller` on ``product`` (its own):
        each run's memory holds its subtree, and the planner plays its own epsilon-moves."""
        if product is not self.product:
            raise PolicyError("this POMCP planner was built for another product")

        def act(b: np.ndarray, q: int, m: Hashable) -> int:
            slot = m if isinstance(m, _Slot) else None
            arr = self._check_state(b, q)
            action, edge = self._decide(arr, int(q), None if slot is None else slot.node)
            if slot is not None:
                slot.edge = edge
            return action

        def nxt(m: Hashable, action: int, observation: int) -> Hashable:
            edge = m.edge if isinstance(m, _Slot) else None
            if edge is None or edge.action != action or edge.beliefs is None:
                return _Slot(None)
            obs = edge.observations
            return _Slot(self._child(edge, obs.index(observation))
                         if observation in obs else None)

        return Controller(product, None, act, nxt, False, None, repr(self))

    def _choice(self, action: int) -> int | EpsilonMove:
        A = self.product.n_model_actions
        if action < A:
            return action
        return EpsilonMove(self.product.epsilon_actions[action - A][1])

    def _decide(self, b: np.ndarray, q: int, candidate: _Node | None
                ) -> tuple[int, _Edge | None]:
        """Search from ``(b, q)`` (from ``candidate`` when it matches) and return the product
        action chosen and its edge (None without reuse)."""
        root, reused = self._root(b, q, candidate if self.reuse else None)
        action = self._search(root, reused)
        if not self.reuse:
            return action, None
        return action, next((e for e in root.edges or () if e.action == action), None)

    def _check_state(self, b: Any, q: Any) -> np.ndarray:
        S = self.product.model.n_states
        arr = np.asarray(b, dtype=float)
        if arr.shape != (S,):
            raise ModelError(f"a belief must have shape ({S},), got {arr.shape}")
        n = self.product.ldba.n_states
        if isinstance(q, bool) or not isinstance(q, int | np.integer) or not -1 <= q < n:
            raise PolicyError(f"LDBA state {q!r} out of range -1..{n - 1}")
        return arr

    # -- the tree ------------------------------------------------------------------------------

    def _letter(self, node: _Node) -> int:
        if node.letter is None:
            node.letter = int(self.product.letters(node.belief[None, :])[0])
        return node.letter

    def _step(self, q: int, letter: int) -> int:
        if q == SINK:
            return SINK
        if self._table is not None:
            return int(self._table[q][letter])
        t = self.product.ldba.step(q, letter)
        return SINK if t is None else int(t)

    def _root(self, b: np.ndarray, q: int, candidate: _Node | None) -> tuple[_Node, bool]:
        """The node to search from: ``candidate`` when its ``(b, q)`` and label agree with the
        given ones, else a fresh node."""
        fresh = _Node(b.copy(), q)
        if candidate is None or candidate.q != q:
            return fresh, False
        if np.abs(candidate.belief - b).max() > REUSE_TOLERANCE:
            return fresh, False
        if self._letter(candidate) != self._letter(fresh):
            return fresh, False
        return candidate, True

    def _match(self, edge: _Edge, b: np.ndarray, q: int) -> _Node | None:
        """The successor of ``edge`` whose belief is ``b`` (within the tolerance) and whose
        LDBA state is ``q``, if the edge's successors were computed."""
        if edge.beliefs is None or edge.q_next != q:
            return None
        gap = np.abs(edge.beliefs - b).max(axis=1)
        k = int(np.argmin(gap))
        return self._child(edge, k) if gap[k] <= REUSE_TOLERANCE else None

    def _child(self, edge: _Edge, k: int) -> _Node:
        child = edge.children[k]
        if child is None:
            assert edge.beliefs is not None
            child = edge.children[k] = _Node(edge.beliefs[k], edge.q_next)
            self._new_nodes += 1
        return child

    def _expand(self, node: _Node, edge: _Edge) -> None:
        """The successors of ``(node, edge.action)``: all observations at once by the Bayes
        kernel (none for a jump, and none computed when ``q'`` decides the run)."""
        A = self.product.n_model_actions
        if edge.action >= A:
            edge.q_next = self.product.epsilon_actions[edge.action - A][1]
            edge.beliefs = node.belief[None, :]
            edge.observations = [-1]
        else:
            edge.q_next = self._step(node.q, self._letter(node))
            if edge.q_next not in self._terminal:
                u = sparse_successors(node.belief[None, :],
                                      bayes_actions(self.product.model)[edge.action],
                                      flush=False)
                n = u.observations.size
                if n == 0:  # every observation underflowed: nothing to follow
                    edge.q_next = SINK
                    edge.children = [_Node(node.belief, SINK)]
                    edge.cum = [1.0]
                    self._new_nodes += 1
                    return
                beliefs = np.zeros((n, node.belief.size))
                beliefs[np.repeat(np.arange(n), np.diff(u.ptr)), u.cols] = u.vals
                edge.beliefs = beliefs
                edge.observations = u.observations.tolist()
                edge.cum = np.cumsum(u.normalised()).tolist()
        if edge.beliefs is None:  # q' is dead or universal: one child stands for all
            edge.children = [_Node(node.belief, edge.q_next)]
            self._new_nodes += 1
        else:
            edge.children = [None] * edge.beliefs.shape[0]
        if edge.cum is None:
            edge.cum = [1.0]

    def _select(self, node: _Node) -> _Edge:
        """UCB1 on the normalised values; untried actions first, in product-action order."""
        if node.edges is None:
            node.edges = [_Edge(a) for a in self._enabled[node.q]]
        scale = 1.0 - self.discount
        c = self.exploration
        log_n = math.log(max(node.visits, 1))
        best, best_score = node.edges[0], -math.inf
        for e in node.edges:
            if e.visits == 0:
                best = e
                break
            score = e.value * scale + c * math.sqrt(log_n / e.visits)
            if score > best_score:
                best, best_score = e, score
        if best.cum is None:
            self._expand(node, best)
        return best

    def _uniform(self) -> float:
        if not self._uniforms:
            self._uniforms = self.rng.random(_BUFFER).tolist()
        return self._uniforms.pop()

    def _sample_child(self, edge: _Edge) -> _Node:
        assert edge.cum is not None
        if len(edge.cum) == 1:
            return self._child(edge, 0)
        k = bisect_right(edge.cum, self._uniform() * edge.cum[-1])
        return self._child(edge, min(k, len(edge.cum) - 1))

    def _search(self, root: _Node, reused: bool) -> int:
        """Run the simulations from ``root``; record :attr:`last_stats`; the action chosen."""
        start = time.perf_counter()
        self._new_nodes = 0 if reused else 1
        self._max_depth = 0
        deadline = math.inf if self.seconds is None else start + self.seconds
        cap = math.inf if self.simulations is None else self.simulations
        n = 0
        while n < cap and (n == 0 or time.perf_counter() < deadline):
            self._simulate(root)
            n += 1
        edges = [e for e in root.edges or () if e.visits > 0]
        if edges:
            best = max(edges, key=lambda e: (e.value, e.visits, -e.action))
            action = best.action
        else:  # the root decides the run (dead or universal): nothing to plan
            action = 0
        self.last_stats = SearchStats(
            simulations=n, seconds=time.perf_counter() - start, tree_nodes=_size(root),
            new_nodes=self._new_nodes, reused=reused, max_depth=self._max_depth, action=action,
            action_values=tuple((e.action, e.visits, e.value) for e in root.edges or ()),
        )
        return action

    def _simulate(self, root: _Node) -> None:
        """One simulation: down the tree by UCB1 to a new node (then a rollout), a decided
        state or the horizon; the discounted return backed up along the path."""
        path: list[tuple[_Node, _Edge, float, float]] = []
        node, steps, level = root, 0, 0
        gamma = self.discount
        while True:
            end = self._terminal.get(node.q)
            if end is not None:
                break
            if steps >= self.depth:
                end = 0.0
                break
            if node.visits == 0 and node is not root:
                end = self._rollout(node, min(self.rollout_depth, self.depth - steps))
                break
            edge = self._select(node)
            if edge.action < self.product.n_model_actions:
                path.append((node, edge, 1.0 if self._accepting[node.q] else 0.0, gamma))
                steps += 1
            else:
                path.append((node, edge, 0.0, 1.0))
            node = self._sample_child(edge)
            level = steps
        self._max_depth = max(self._max_depth, level)
        ret = end
        node.visits += 1
        for parent, edge, reward, g in reversed(path):
            ret = reward + g * ret
            edge.visits += 1
            edge.value += (ret - edge.value) / edge.visits
            parent.visits += 1

    # -- rollouts ------------------------------------------------------------------------------

    def _generative(self) -> tuple[list[RowSampler], list[RowSampler]]:
        """The model's samplers of the rows of ``T[a]`` and ``Z[a]``, built on first use."""
        if self._samplers is None:
            model = self.product.model
            self._samplers = ([RowSampler(model.T[a]) for a in range(model.n_actions)],
                              [RowSampler(model.Z[a]) for a in range(model.n_actions)])
        return self._samplers

    def _sample_state(self, b: np.ndarray) -> int:
        cum = np.cumsum(b)
        return min(int(np.searchsorted(cum, self._uniform() * cum[-1], side="right")),
                   b.size - 1)

    def _walk(self, b: np.ndarray, s: int, actions: list[int], more: bool
              ) -> tuple[list[np.ndarray], np.ndarray | None, int]:
        """Simulate ``actions`` from hidden state ``s`` and belief ``b``: the beliefs left at
        each step (``b`` first), the belief after the last one (only when ``more``; None also
        when an observation had probability 0 in floating point) and the hidden state."""
        T, Z = self._generative()
        kernel = bayes_actions(self.product.model)
        out = []
        cur: np.ndarray | None = b
        for i, a in enumerate(actions):
            if cur is None:
                break
            out.append(cur)
            s = T[a].draw(s, self._uniform())
            if not more and i == len(actions) - 1:
                return out, None, s
            o = Z[a].draw(s, self._uniform())
            upd = update_rows(kernel[a], cur, a, o)
            cur = upd.beliefs if upd.probabilities > 0 else None
        return out, cur, s

    def _jump(self, q: int) -> int:
        """The default rollout policy's epsilon-moves at ``q``: uniform over the enabled
        actions, so a jump along each edge with probability ``1 / (A + k)`` (``k`` edges)."""
        A = self.product.n_model_actions
        for _ in range(len(self._accepting)):
            jumps = self._jumps[q]
            if not jumps:
                return q
            k = int(self._uniform() * (A + len(jumps)))
            if k < A:
                return q
            q = jumps[k - A][1]
        return q

    def _rollout(self, node: _Node, steps: int) -> float:
        """The discounted return of ``steps`` model steps of the rollout policy from
        ``node``, the hidden state drawn from its belief."""
        if steps <= 0:
            return 0.0
        if self.rollout_policy is not None:
            return self._rollout_user(node, steps)
        A = self.product.n_model_actions
        b: np.ndarray | None = node.belief
        q, s = node.q, self._sample_state(node.belief)
        ret, disc, done = 0.0, 1.0, 0
        while done < steps and b is not None:
            # The model actions are uniform whatever q is, so a chunk of steps is simulated
            # first and labelled in one batch; the jumps are drawn as the LDBA goes.
            n = min(_CHUNK, steps - done)
            acts = [min(int(self._uniform() * A), A - 1) for _ in range(n)]
            left, b, s = self._walk(b, s, acts, done + n < steps)
            letters = self.product.letters(np.array(left)).tolist()
            for x in letters:
                q = self._jump(q)
                end = self._terminal.get(q)
                if end is not None:
                    return ret + disc * end
                if self._accepting[q]:
                    ret += disc
                q = self._step(q, int(x))
                disc *= self.discount
            done += len(letters)
        end = self._terminal.get(q)
        return ret + disc * end if end is not None else ret

    def _rollout_user(self, node: _Node, steps: int) -> float:
        """A rollout of the user's ``rollout_policy(b, q)``, one step at a time."""
        assert self.rollout_policy is not None
        A = self.product.n_model_actions
        b: np.ndarray | None = node.belief
        q, s = node.q, self._sample_state(node.belief)
        ret, disc, done, jumps = 0.0, 1.0, 0, 0
        while done < steps and b is not None:
            end = self._terminal.get(q)
            if end is not None:
                return ret + disc * end
            a = self.product.resolve(self.rollout_policy(b, q), q)
            if a >= A:
                q = self.product.epsilon_actions[a - A][1]
                jumps += 1
                if jumps > len(self._accepting):
                    raise PolicyError("the rollout policy keeps choosing epsilon-moves "
                                      "without a model action")
                continue
            jumps = 0
            if self._accepting[q]:
                ret += disc
            q = self._step(q, int(self.product.letters(b[None, :])[0]))
            done += 1
            _, b, s = self._walk(b, s, [a], done < steps)
            disc *= self.discount
        end = self._terminal.get(q)
        return ret + disc * end if end is not None else ret


def _size(root: _Node) -> int:
    """The number of history nodes in the tree under ``root``."""
    n, todo = 0, [root]
    while todo:
        node = todo.pop()
        n += 1
        for e in node.edges or ():
            todo.extend(c for c in e.children if c is not None)
    return n
