"""Symbolic translation of iLTL formulas to LDBAs (the paper's lemma "ldba").

The construction is the LDBA of Esparza, Křetínský and Sickert's Master Theorem ("A unified
translation of LTL to omega-automata", JACM 2020), which refines the construction of Sickert,
Esparza, Jaax and Křetínský (CAV 2016) behind Owl's ``ltl2ldba``:

* **initial component** -- states are formulas up to propositional equivalence (BDDs over the
  formula's temporal subformulas), advanced by the "after" function ``af``;
* **epsilon-jumps** -- from a state ``psi`` a jump guesses the set ``X`` of mu-subformulas
  (``F``, ``U``, ``M``) that hold infinitely often and the set ``Y`` of nu-subformulas (``G``,
  ``R``, ``W``) that hold almost always;
* **accepting component** -- checks the guess deterministically: the safety formula
  ``psi[X]_nu & G(chi[X]_nu) for chi in Y`` must never become false, and each co-safety
  formula ``chi[Y]_mu`` (``chi`` in ``X``) must hold infinitely often, tracked round-robin; a
  state is accepting when its current tracker has just been satisfied (state-based Büchi).

Letters are never enumerated: ``af`` is computed symbolically as a BDD over letter variables
and next-state variables, and the successors of a state are the cofactors of that BDD over the
letter variables (one per distinct successor). Reductions that preserve the language: syntactic
safety and co-safety states go straight to the accepting component (no jump), state formulas
drop atoms made redundant by known implications, jumps are computed per disjunct (a set of
temporal atoms with its whole letter condition), GF obligations implied by a target's safety
part are dropped, jumps whose target language is included in another jump's are dropped,
states that cannot reach an accepting cycle are removed, accepting marks that every cycle
through them can do without are removed, bisimilar states are merged, and a universal
self-loop whose only jump leads to a prefix-independent target is replaced by that target
(these last four on the finished graph: :mod:`automata.reductions`). None of them adds
nondeterminism or changes when a jump may be taken.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from automata.bdd import factors, new_manager, nodes, shape, support, top
from automata.ldba import LDBA, _is_cyclic, reachable, strongly_connected_components
from automata.reductions import Graph, ldba_of, reduce_graph
from toolkit.errors import LDBAError, TranslationBudgetError, TranslationLimitError

__all__ = ["translate", "TranslationLimitError", "TranslationBudgetError", "DEFAULT_STATE_LIMIT"]

#: Default bound on explored automaton states (initial and accepting components together).
DEFAULT_STATE_LIMIT = 20_000

#: Jumps are computed per disjunct of a state up to this many disjuncts (cubes); beyond,
#: for the whole state, where the guesses' depth-first cuts do little (64 made ``gh-r`` at
#: n = 8 3,352 states and ``sejk-j`` at n = 16 run out of guesses; 1,024: 257 and 34).
CUBE_LIMIT = 1024

#: States that are a disjunction or conjunction of at least this many literals of their
#: top variables get their successors part by part (:meth:`_Symbolic._chain_successors`).
CHAIN_PARTS = 16

#: A state whose successors may exceed this many times the state limit is refused.
SUCCESSOR_CAP_FACTOR = 64

#: Bound on the nodes of the jump-guess searches of one state (their depth-first searches
#: cut what cannot hold, so this binds only where guessing is really exponential).
MAX_JUMP_GUESSES = 200_000

#: The same bound for the second construction of ``construction="auto"``, which only matters
#: where it can win: a guess search that the first construction got through cheaply must not
#: make the second one grind (gh-r(11): 3 s, then 40 s in the breakpoint construction).
SECOND_GUESSES = 50_000

#: Guesses spent on a new state to see whether a jump target can stand in for it
#: (:meth:`_Builder._place`); past them the state stays in the initial component, and its
#: jumps are searched with the full budget only if it lies on a cycle.
PLACE_GUESSES = 5_000


# -- budgets ----------


def _rss_bytes() -> int:
    """The resident memory of this process (Linux ``/proc``; elsewhere the peak so far)."""
    try:
        with open("/proc/self/statm", "rb") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        import resource

        return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


class _Budget:
    """Time and memory budgets of one translation, checked at every new state, successor
    computation and jump guess. Memory is the growth of the resident memory since the
    translation began, read at most every 10 ms (a read costs a few microseconds)."""

    def __init__(self, max_seconds: float | None, max_memory_mb: float | None) -> None:
        self.max_seconds, self.max_memory_mb = max_seconds, max_memory_mb
        now = time.monotonic()
        self.deadline = None if max_seconds is None else now + max_seconds
        self.base = _rss_bytes() if max_memory_mb is not None else 0
        self.next_read = now

    def check(self) -> None:
        now = time.monotonic()
        if self.deadline is not None and now > self.deadline:
            raise TranslationBudgetError(
                f"the translation ran past its time limit of {self.max_seconds:g} s; raise "
                "max_seconds (--time-limit) or simplify the formula")
        if self.max_memory_mb is not None and now >= self.next_read:
            self.next_read = now + 0.01
            grown = (_rss_bytes() - self.base) / 2**20
            if grown > self.max_memory_mb:
                raise TranslationBudgetError(
                    f"the translation ran past its memory limit of {self.max_memory_mb:g} MB "
                    f"({grown:.0f} MB more than when it began); raise max_memory_mb "
                    "(--memory-limit) or simplify the formula")


_NO_BUDGET = _Budget(None, None)


# -- an internal, hash-consed LTL in negation normal form ----------

TT, FF = 0, 1
_MU = frozenset({"F", "U", "M"})
_NU = frozenset({"G", "R", "W"})
_TEMPORAL = _MU | _NU | {"X"}


#: A rewriting rule of :meth:`_Core._rewrite`: ``rule(i, node, rewrite)``, None to rebuild.
_Rule = Callable[[int, tuple[Any, ...], Callable[[int], int]], int | None]


class _Core:
    """Formulas in NNF as integers; ``node[i]`` is ``(kind, *args)``. Smart constructors
    simplify as they build, so equal formulas are usually the same integer."""

    def __init__(self) -> None:
        self.nodes: list[tuple[Any, ...]] = [("tt",), ("ff",)]
        self.ids: dict[tuple[Any, ...], int] = {("tt",): TT, ("ff",): FF}
        self._implies: dict[tuple[int, int], bool] = {}
        self._leaves: dict[int, frozenset[int]] = {}

    def _mk(self, key: tuple[Any, ...]) -> int:
        i = self.ids.get(key)
        if i is None:
            i = len(self.nodes)
            self.nodes.append(key)
            self.ids[key] = i
        return i

    def kind(self, i: int) -> str:
        return str(self.nodes[i][0])

    def lit(self, ap: int, positive: bool) -> int:
        return self._mk(("lit", ap, positive))

    def neg_lit(self, i: int) -> int | None:
        n = self.nodes[i]
        return self._mk(("lit", n[1], not n[2])) if n[0] == "lit" else None

    def conj(self, args: Iterable[int]) -> int:
        return self._junction(args, "and", TT, FF)

    def disj(self, args: Iterable[int]) -> int:
        return self._junction(args, "or", FF, TT)

    def _junction(self, args: Iterable[int], kind: str, unit: int, zero: int) -> int:
        """``and`` (unit TT, zero FF) or ``or`` (unit FF, zero TT) of ``args``: flattened,
        without units, ``zero`` when it holds ``zero`` or a complementary pair of literals."""
        flat: set[int] = set()
        for a in args:
            if a == zero:
                return zero
            if a == unit:
                continue
            if self.nodes[a][0] == kind:
                flat |= self.nodes[a][1]
            else:
                flat.add(a)
        for a in flat:
            na = self.neg_lit(a)
            if na is not None and na in flat:
                return zero
        flat = self._merge_recurrences(flat, kind)
        if not flat:
            return unit
        if len(flat) == 1:
            return next(iter(flat))
        return self._mk((kind, frozenset(flat)))

    def _merge_recurrences(self, flat: set[int], kind: str) -> set[int]:
        """``G F a | G F b`` as ``G F (a | b)``, and ``F G a & F G b`` as ``F G (a & b)``
        (equivalent on every word): one recurrence to track instead of one per operand,
        which keeps ``G F p0 | ... | G F pn`` at 2 states instead of 2n + 1."""
        outer, inner = ("G", "F") if kind == "or" else ("F", "G")
        merged = [a for a in flat if self.nodes[a][0] == outer
                  and self.kind(self.nodes[a][1]) == inner]
        if len(merged) < 2:
            return flat
        body = [self.nodes[self.nodes[a][1]][1] for a in merged]
        joined = self.disj(body) if kind == "or" else self.conj(body)
        wrapped = (self.G(self.F(joined)) if kind == "or" else self.F(self.G(joined)))
        return (flat - set(merged)) | {wrapped}

    def X(self, a: int) -> int:
        return a if a in (TT, FF) else self._mk(("X", a))

    def F(self, a: int) -> int:
        return self._eventually("F", "G", a)

    def G(self, a: int) -> int:
        return self._eventually("G", "F", a)

    def _eventually(self, kind: str, dual: str, a: int) -> int:
        """``F a`` (``dual`` G) or ``G a`` (``dual`` F): ``F F a = F a``, ``F G F a = G F a``,
        and dually."""
        if a in (TT, FF) or self.kind(a) == kind:
            return a
        if self.kind(a) == dual and self.kind(self.nodes[a][1]) == kind:
            return a
        return self._mk((kind, a))

    def U(self, a: int, b: int) -> int:
        return self._until("U", a, b, FF, self.F)

    def R(self, a: int, b: int) -> int:
        return self._until("R", a, b, TT, self.G)

    def _until(self, kind: str, a: int, b: int, unit: int, tail: Callable[[int], int]) -> int:
        """``a U b`` (``unit`` FF: ``ff U b = b``, ``tt U b = F b``) or ``a R b`` (``unit``
        TT: ``tt R b = b``, ``ff R b = G b``); ``a U a = a``."""
        if b in (TT, FF) or a == unit:
            return b
        if a == (FF if unit == TT else TT):
            return tail(b)
        if a == b:
            return a
        return self._mk((kind, a, b))

    def W(self, a: int, b: int) -> int:
        return self._weak("W", a, b, TT, self.G)

    def M(self, a: int, b: int) -> int:
        return self._weak("M", a, b, FF, self.F)

    def _weak(self, kind: str, a: int, b: int, zero: int, tail: Callable[[int], int]) -> int:
        """``a W b`` (``zero`` TT: ``a W tt = tt W b = tt``, ``a W ff = G a``) or ``a M b``
        (``zero`` FF: ``a M ff = ff M b = ff``, ``a M tt = F a``); the other constant on the
        left and ``a W a`` give ``b``."""
        if b == zero or a == zero:
            return zero
        if b == (FF if zero == TT else TT):
            return tail(a)
        if a == (FF if zero == TT else TT):
            return b
        if a == b:
            return a
        return self._mk((kind, a, b))

    def make(self, kind: str, args: Sequence[int]) -> int:
        if kind in ("X", "F", "G"):
            return int(getattr(self, kind)(args[0]))
        return int(getattr(self, kind)(args[0], args[1]))

    def neg(self, i: int) -> int:
        """The NNF negation of formula ``i``."""
        n = self.nodes[i]
        k = n[0]
        if k == "tt":
            return FF
        if k == "ff":
            return TT
        if k == "lit":
            return self.lit(n[1], not n[2])
        if k == "and":
            return self.disj(self.neg(a) for a in n[1])
        if k == "or":
            return self.conj(self.neg(a) for a in n[1])
        if k == "X":
            return self.X(self.neg(n[1]))
        if k == "F":
            return self.G(self.neg(n[1]))
        if k == "G":
            return self.F(self.neg(n[1]))
        dual = {"U": "R", "R": "U", "W": "M", "M": "W"}[k]
        return self.make(dual, [self.neg(n[1]), self.neg(n[2])])

    def leaves(self, i: int) -> frozenset[int]:
        """The literals and constants that occur in formula ``i`` (memoised)."""
        r = self._leaves.get(i)
        if r is not None:
            return r
        # Iterative post-order: chains of thousands of operators are ordinary input.
        stack = [i]
        while stack:
            x = stack[-1]
            if x in self._leaves:
                stack.pop()
                continue
            kids = self.children(x)
            todo = [k for k in kids if k not in self._leaves]
            if todo:
                stack.extend(todo)
                continue
            stack.pop()
            if not kids:
                self._leaves[x] = frozenset((x,))
            elif len(kids) == 1:
                self._leaves[x] = self._leaves[kids[0]]
            else:
                self._leaves[x] = frozenset().union(*(self._leaves[k] for k in kids))
        return self._leaves[i]

    def implied_pairs(self, atoms: Iterable[int]) -> list[tuple[int, int]]:
        """The pairs ``(i, j)`` of distinct ``atoms`` with :meth:`implies` ``(i, j)``.

        Every rule of :meth:`implies` recurses into subformulas and succeeds only at
        ``i' == j'``, ``i' == ff`` or ``j' == tt`` for subformulas ``i'`` of ``i`` and ``j'``
        of ``j``: formulas that share no literal and hold no constant never imply each other.
        So only pairs sharing a leaf are tried (an index from leaf to atoms), which keeps
        ``F p0 | ... | F p9999`` linear instead of 10^8 checks.
        """
        atoms = list(dict.fromkeys(atoms))
        by_leaf: dict[int, list[int]] = {}
        wild: list[int] = []  # atoms holding a constant: compared with every atom
        for a in atoms:
            lv = self.leaves(a)
            if TT in lv or FF in lv:
                wild.append(a)
            for leaf in lv:
                by_leaf.setdefault(leaf, []).append(a)
        pos = {a: k for k, a in enumerate(atoms)}
        out: list[tuple[int, int]] = []
        for i in atoms:
            lv = self.leaves(i)
            if TT in lv or FF in lv:
                cand: Iterable[int] = atoms
            else:  # in the order of ``atoms``: callers apply the pairs in this order
                cand = sorted(set(itertools.chain(wild, *(by_leaf[x] for x in lv))),
                              key=pos.__getitem__)
            out.extend((i, j) for j in cand if j != i and self.implies(i, j))
        return out

    def implies(self, i: int, j: int) -> bool:
        """A sound, incomplete syntactic check that formula ``i`` implies formula ``j``."""
        key = (i, j)
        memo = self._implies
        if key in memo:
            return memo[key]
        memo[key] = False  # guards against cycles while computing
        r = self._implies_rules(i, j)
        memo[key] = r
        return r

    def _implies_rules(self, i: int, j: int) -> bool:
        if i == j or i == FF or j == TT:
            return True
        a, b = self.nodes[i], self.nodes[j]
        ka, kb = a[0], b[0]
        if ka == "or":
            return all(self.implies(x, j) for x in a[1])
        if kb == "and":
            return all(self.implies(i, y) for y in b[1])
        if ka == "and" and any(self.implies(x, j) for x in a[1]):
            return True
        if kb == "or" and any(self.implies(i, y) for y in b[1]):
            return True
        if kb == "F" and self.implies(i, b[1]):
            return True
        if kb == "F" and ka == "X" and self.implies(a[1], j):
            return True  # X a holds now only if a holds next, which F b covers
        if ka == "G" and self.implies(a[1], j):
            return True
        if ka == kb == "G":
            # G x holds at every later position too, so G x => y already gives G x => G y.
            return self.implies(a[1], b[1]) or self.implies(i, b[1])
        if ka == kb == "F":
            return self.implies(a[1], j)  # x => F y gives F x => F y
        if ka == kb == "X":
            return self.implies(a[1], b[1])
        if ka == kb and ka in ("U", "R", "W", "M"):
            return self.implies(a[1], b[1]) and self.implies(a[2], b[2])
        if (ka, kb) in (("U", "W"), ("M", "R")):
            return self.implies(a[1], b[1]) and self.implies(a[2], b[2])
        if ka in ("U", "W") and self.implies(a[1], j) and self.implies(a[2], j):
            return True  # a U b holds now only if a or b does
        if ka in ("R", "M") and self.implies(a[2], j):
            return True  # a R b needs b now
        if ka == "U" and kb == "F" and self.implies(a[2], j):
            return True
        if ka == "M" and kb == "F" and self.implies(a[1], b[1]):
            return True
        if ka == "G" and kb in ("R", "W"):
            # G x => G z => y R z, and G x => G y => y W z, when G x => z (resp. y).
            k = b[2] if kb == "R" else b[1]
            return self.implies(a[1], k) or self.implies(i, k)
        return False

    def children(self, i: int) -> tuple[int, ...]:
        """The operands of formula ``i`` (none for constants and literals, whose fields are a
        proposition and a sign, not formulas)."""
        n = self.nodes[i]
        if n[0] in ("and", "or"):
            return tuple(n[1])
        return tuple(n[1:]) if n[0] in _TEMPORAL else ()

    def subformulas(self, roots: Iterable[int]) -> set[int]:
        seen: set[int] = set()
        todo = list(roots)
        while todo:
            i = todo.pop()
            if i in seen:
                continue
            seen.add(i)
            todo.extend(self.children(i))
        return seen

    def _rewrite(self, i: int, memo: dict[int, int], rule: _Rule) -> int:
        """``i`` rewritten bottom-up, memoised in ``memo``: constants and literals stay,
        ``and``/``or`` and the temporal operators are rebuilt from their rewritten children,
        except where ``rule(i, node, rewrite)`` gives the result itself (not None)."""

        def rewrite(i: int) -> int:
            if i in memo:
                return memo[i]
            n = self.nodes[i]
            k = n[0]
            if k in ("tt", "ff", "lit"):
                r = i
            elif k in ("and", "or"):
                parts = [rewrite(a) for a in n[1]]
                r = self.conj(parts) if k == "and" else self.disj(parts)
            else:
                out = rule(i, n, rewrite)
                r = self.make(k, [rewrite(a) for a in n[1:]]) if out is None else out
            memo[i] = r
            return r

        return rewrite(i)

    def gsub(self, i: int, gs: frozenset[int], memo: dict[int, int]) -> int:
        """``i`` with each G-formula replaced by true (if in ``gs``) or false, after writing
        ``a W b`` as ``(a U b) | G a`` and ``a R b`` as ``(a M b) | G b``: a co-safety formula."""

        def rule(i: int, n: tuple[Any, ...], rec: Callable[[int], int]) -> int | None:
            k = n[0]
            if k == "G":
                return TT if i in gs else FF
            if k in ("W", "R"):
                a, b = rec(n[1]), rec(n[2])
                g = self.G(n[1] if k == "W" else n[2])
                always = g if g in (TT, FF) else (TT if g in gs else FF)
                return self.disj([self.U(a, b) if k == "W" else self.M(a, b), always])
            return None

        return self._rewrite(i, memo, rule)

    def g_candidates(self, roots: Iterable[int]) -> list[int]:
        """The G-formulas a breakpoint jump may guess: G's, and ``G a`` of ``a W b`` and
        ``G b`` of ``a R b``."""
        out: set[int] = set()
        for i in self.subformulas(roots):
            n = self.nodes[i]
            if n[0] == "G":
                out.add(i)
            elif n[0] in ("W", "R"):
                g = self.G(n[1] if n[0] == "W" else n[2])
                if g not in (TT, FF):
                    out.add(g)
        return sorted(out)

    # [X]_nu and [Y]_mu of the Master Theorem, memoised per set.
    def nu(self, i: int, xs: frozenset[int], memo: dict[int, int]) -> int:
        """``i[X]_nu``: ``F a`` is true if in ``xs``, ``a U b`` is ``a[X]_nu W b[X]_nu`` and
        ``a M b`` is ``a[X]_nu R b[X]_nu`` if in ``xs``; all three are false otherwise."""
        return self._rewrite(i, memo, self._guess_rule(
            xs, {"F": TT, "U": self.W, "M": self.R}, {"F": FF, "U": FF, "M": FF}))

    def mu(self, i: int, ys: frozenset[int], memo: dict[int, int]) -> int:
        """``i[Y]_mu``: ``G a``, ``a W b`` and ``a R b`` are true if in ``ys``; otherwise
        ``G a`` is false, ``a W b`` is ``a[Y]_mu U b[Y]_mu`` and ``a R b`` is
        ``a[Y]_mu M b[Y]_mu``."""
        return self._rewrite(i, memo, self._guess_rule(
            ys, {"G": TT, "W": TT, "R": TT}, {"G": FF, "W": self.U, "R": self.M}))

    @staticmethod
    def _guess_rule(guessed: frozenset[int], inside: dict[str, Any],
                    outside: dict[str, Any]) -> _Rule:
        """The rule of :meth:`nu` and :meth:`mu`: a formula of a kind in the tables becomes
        ``inside[kind]`` when it is in ``guessed`` and ``outside[kind]`` otherwise, a constant
        or a binary constructor applied to the rewritten operands."""

        def rule(i: int, n: tuple[Any, ...], rec: Callable[[int], int]) -> int | None:
            if n[0] not in inside:
                return None
            out = (inside if i in guessed else outside)[n[0]]
            return out if isinstance(out, int) else int(out(rec(n[1]), rec(n[2])))

        return rule


# -- from automata.formula to the core ----------


def _to_core(phi: Any, core: _Core, aps: list[Any], ap_ids: dict[Any, int]) -> int:
    from automata import formula as fm

    memo: dict[tuple[int, bool], int] = {}

    def ap(f: Any) -> int:
        i = ap_ids.get(f)
        if i is None:
            i = ap_ids[f] = len(aps)
            aps.append(f)
        return i

    def go(f: Any, pos: bool) -> int:
        key = (id(f), pos)
        if key in memo:
            return memo[key]
        r = _convert(f, pos)
        memo[key] = r
        return r

    def _convert(f: Any, pos: bool) -> int:
        if isinstance(f, fm.Const):
            return TT if f.value == pos else FF
        if f.is_atom:
            return core.lit(ap(f), pos)
        if isinstance(f, fm.Not):
            return go(f.arg, not pos)
        if isinstance(f, fm.And | fm.Or):
            parts = [go(a, pos) for a in f.args]
            return core.conj(parts) if isinstance(f, fm.And) == pos else core.disj(parts)
        if isinstance(f, fm.Implies):
            if pos:
                return core.disj([go(f.left, False), go(f.right, True)])
            return core.conj([go(f.left, True), go(f.right, False)])
        if isinstance(f, fm.Equiv | fm.Xor):
            same = isinstance(f, fm.Equiv) == pos
            a, na = go(f.left, True), go(f.left, False)
            b, nb = go(f.right, True), go(f.right, False)
            if same:
                return core.disj([core.conj([a, b]), core.conj([na, nb])])
            return core.disj([core.conj([a, nb]), core.conj([na, b])])
        if isinstance(f, fm.Next):
            return core.X(go(f.arg, pos))
        if getattr(f, "is_bounded", False):
            raise LDBAError(f"bounded operator left after unrolling: {f}")
        if isinstance(f, fm.Finally):
            return core.F(go(f.arg, True)) if pos else core.G(go(f.arg, False))
        if isinstance(f, fm.Globally):
            return core.G(go(f.arg, True)) if pos else core.F(go(f.arg, False))
        pair = (go(f.left, pos), go(f.right, pos))
        if isinstance(f, fm.Until):
            return core.U(*pair) if pos else core.R(*pair)
        if isinstance(f, fm.Release):
            return core.R(*pair) if pos else core.U(*pair)
        if isinstance(f, fm.WeakUntil):
            return core.W(*pair) if pos else core.M(*pair)
        if isinstance(f, fm.StrongRelease):
            return core.M(*pair) if pos else core.W(*pair)
        raise LDBAError(f"cannot translate {type(f).__name__}")

    return go(phi, True)


# -- the symbolic "after" function ----------


def _level(u: Any) -> int:
    """The level of the top variable of ``u``; constants are below every variable."""
    return sys.maxsize if u == u.bdd.true or u == u.bdd.false else int(u.level)


class _Symbolic:
    """BDD encodings: letter variables ``a{i}`` on top, then next-state variables: ``p{i}`` for
    a proposition read at the next step and ``t{j}`` for temporal subformula ``j``."""

    def __init__(self, core: _Core, n_aps: int, backend: str | None = None) -> None:
        self.core = core
        self.n_aps = n_aps
        self.bdd = new_manager(n_aps, backend)
        if n_aps:
            self.bdd.declare(*(f"p{i}" for i in range(n_aps)))
        self.true, self.false = self.bdd.true, self.bdd.false
        self._enc: dict[int, Any] = {}
        self._af: dict[int, Any] = {}
        self._tvar: dict[int, Any] = {}
        self._succ: dict[Any, list[tuple[Any, Any]]] = {}
        self._norm: dict[Any, Any] = {}
        self._pairs: dict[tuple[str, str], tuple[Any, Any]] = {}
        self._implied: dict[tuple[tuple[str, int], ...], list[tuple[str, str]]] = {}
        self._care: dict[tuple[tuple[str, int], ...], tuple[dict[str, Any], dict[str, Any]]] = {}
        self.budget = _NO_BUDGET
        self._resid: dict[int, tuple[int, int, int]] = {}
        self._lsupp: dict[int, set[str]] = {}
        #: refuse states whose :meth:`width_bound` exceeds this (None: no bound)
        self.successor_cap: float | None = None
        self._letters = [self.bdd.var(f"a{i}") for i in range(n_aps)]
        self._letter_map = {f"p{i}": self._letters[i] for i in range(n_aps)}

    def tvar(self, j: int) -> Any:
        v = self._tvar.get(j)
        if v is None:
            self.bdd.declare(f"t{j}")
            v = self._tvar[j] = self.bdd.var(f"t{j}")
        return v

    def _boolean(self, i: int, prefix: str, rec: Any) -> Any:
        """The propositional cases of ``enc`` and ``af``: literals become variable ``prefix``i,
        connectives recurse with ``rec``; None for a temporal formula."""
        n = self.core.nodes[i]
        k = n[0]
        if k in ("tt", "ff"):
            return self.true if k == "tt" else self.false
        if k == "lit":
            v = self.bdd.var(f"{prefix}{n[1]}")
            return v if n[2] else ~v
        if k in ("and", "or"):
            # Deepest operands first: each step then adds a node above the result instead of
            # walking down it (linear, not quadratic, for F p0 | ... | F p9999).
            parts = sorted((rec(a) for a in n[1]), key=_level, reverse=True)
            r = self.true if k == "and" else self.false
            for x in parts:
                r = (r & x) if k == "and" else (r | x)
            return r
        return None

    def enc(self, i: int) -> Any:
        """Formula ``i`` as a state: a BDD over next-state variables."""
        r = self._enc.get(i)
        if r is None:
            r = self._boolean(i, "p", self.enc)
            if r is None:
                r = self.tvar(i)
            self._enc[i] = r
        return r

    def af(self, i: int) -> Any:
        """``af(i, sigma)`` for all letters at once: a BDD over letter and next-state vars."""
        r = self._af.get(i)
        if r is not None:
            return r
        n = self.core.nodes[i]
        k = n[0]
        r = self._boolean(i, "a", self.af)
        if r is not None:
            pass
        elif k == "X":
            r = self.enc(n[1])
        elif k == "F":
            r = self.af(n[1]) | self.tvar(i)
        elif k == "G":
            r = self.af(n[1]) & self.tvar(i)
        elif k in ("U", "W"):
            r = self.af(n[2]) | (self.af(n[1]) & self.tvar(i))
        else:  # R, M
            r = self.af(n[2]) & (self.af(n[1]) | self.tvar(i))
        if k in _TEMPORAL:
            # Modulo known implications (sound: they hold on every word). Without this,
            # af(G F p0 & ... & G F pn) keeps each F pi beside G F pi below the letters:
            # 2^n distinct cofactors, all normalising to the same state.
            r = self.normalize(r)
        self._af[i] = r
        return r

    def temporal_support(self, u: Any) -> list[int]:
        return sorted(int(v[1:]) for v in support(self.bdd, u) if v[0] == "t")

    def successors(self, u: Any) -> list[tuple[Any, Any]]:
        """``[(guard, successor)]`` of state ``u``: distinct successors, disjoint guards."""
        cached = self._succ.get(u)
        if cached is not None:
            return cached
        self.budget.check()
        if self.successor_cap is not None:
            bound = self.width_bound(u)
            if bound > self.successor_cap:
                raise TranslationLimitError(
                    f"a state may have up to {bound:.3g} successors, beyond what the state "
                    f"limit allows ({self.successor_cap}); raise state_limit (--state-limit) "
                    "or simplify the formula")
        parts, kind, rest = self._chain(u)
        if len(parts) >= CHAIN_PARTS:
            out = self._merged(self._chain_successors(parts, kind, rest))
        else:
            f, order = self._letter_successors(u)
            groups: dict[Any, int] = {}
            group_of: dict[Any, int] = {}
            for x in order:
                group_of[x] = groups.setdefault(self.normalize(x), len(groups))
            guards = self._guards(f, group_of)
            out = [(guards[k], s) for s, k in groups.items()]
        self._succ[u] = out
        return out

    def _letter_successors(self, u: Any) -> tuple[Any, list[Any]]:
        """``af(u)`` for all letters (letter variables on top) and its nodes below them."""
        # Only the variables u reads: a substitution of every letter costs the number of
        # propositions per state (quadratic over the parts of a long disjunction).
        sub = {v: self._letter_map[v] if v[0] == "p" else self.af(int(v[1:]))
               for v in support(self.bdd, u)}
        f = self.bdd.let(sub, u) if sub else u
        return f, self._below_letters(f)

    def _raw_successors(self, u: Any) -> list[tuple[Any, Any]]:
        """``[(guard, successor)]`` of ``u`` before normalisation."""
        if u == self.true or u == self.false:
            return [(self.true, u)]
        f, order = self._letter_successors(u)
        guards = self._guards(f, {x: k for k, x in enumerate(order)})
        return [(guards[k], x) for k, x in enumerate(order)]

    def _chain(self, u: Any) -> tuple[list[Any], str, Any]:
        """``u`` as ``l1 | l2 | ... | rest`` or ``l1 & l2 & ... & rest`` for literals ``li``
        of its top variables (the nodes with a constant child, from the top): ``kind`` is
        ``"or"`` or ``"and"``, ``parts`` the literals."""
        parts: list[Any] = []
        kind = ""
        x = u
        while not (x == self.true or x == self.false):
            _, lo, hi = top(x)
            v = self.bdd.var(x.var)
            if hi == self.true and kind != "and":
                lit, x, kind = v, lo, "or"
            elif lo == self.true and kind != "and":
                lit, x, kind = ~v, hi, "or"
            elif lo == self.false and kind != "or":
                lit, x, kind = v, hi, "and"
            elif hi == self.false and kind != "or":
                lit, x, kind = ~v, lo, "and"
            else:
                break
            parts.append(lit)
        return parts, kind, x

    def _chain_successors(self, parts: list[Any], kind: str, rest: Any) -> list[tuple[Any, Any]]:
        """Successors of a long disjunction (conjunction) of literals and a rest, combined
        from the parts' successors: the successor on a letter is the disjunction
        (conjunction) of the parts' successors on it. Composing ``af`` into the whole BDD
        instead walks the letter levels once per part (quadratic: 30 s for
        ``F p0 | ... | F p9999``). Deepest parts first, so guards grow at the top."""
        acc = self._raw_successors(rest)
        for lit in reversed(parts):
            self.budget.check()
            nxt: dict[Any, Any] = {}
            for g2, s2 in self._raw_successors(lit):
                for g1, s1 in acc:
                    g = g1 & g2
                    if g == self.false:
                        continue
                    s = (s1 | s2) if kind == "or" else (s1 & s2)
                    nxt[s] = (nxt[s] | g) if s in nxt else g
            acc = [(g, s) for s, g in nxt.items()]
        return acc

    def _merged(self, raw: list[tuple[Any, Any]]) -> list[tuple[Any, Any]]:
        """Raw successors normalised, with the guards of equal ones joined."""
        out: dict[Any, Any] = {}
        for g, s in raw:
            n = self.normalize(s)
            out[n] = (out[n] | g) if n in out else g
        return [(g, s) for s, g in out.items()]

    def _below_letters(self, f: Any) -> list[Any]:
        """The distinct nodes of ``f`` below the letter variables (which are on top), in
        depth-first order, true first: the successors of a state, one per letter class."""
        true, false, n_aps = self.true, self.false, self.n_aps

        def below(x: Any) -> bool:
            return bool(x == true or x == false or x.level >= n_aps)

        return [x for x in nodes(self.bdd, f, below) if below(x)]

    def width_bound(self, u: Any) -> float:
        """An upper bound on the number of distinct successors of state ``u`` (before
        normalisation), from its BDD alone, without composing it with ``af``: at a node of
        ``t{j}``, the successor is ``ite(r, hi', lo')`` for each residual ``r`` of
        ``af(j)`` on a letter class (``hi'`` for ``r`` true, ``lo'`` for false); at a node of
        ``p{i}``, one of ``hi'`` and ``lo'``. Tight for ``F p0 & ... & F pn`` (2^(n+1)
        successors, the state count of every construction), n + 2 for ``F p0 | ... | F pn``,
        and never above the number of letter classes the successors can tell apart."""
        memo: dict[Any, float] = {}
        stack = [u]
        while stack:  # iterative post-order: BDDs of thousands of levels are ordinary
            x = stack[-1]
            if x in memo:
                stack.pop()
                continue
            if x == self.true or x == self.false:
                memo[x] = 1.0
                stack.pop()
                continue
            _, lo, hi = top(x)
            todo = [y for y in (lo, hi) if y not in memo]
            if todo:
                stack.extend(todo)
                continue
            stack.pop()
            var = x.var
            if var[0] != "t":
                memo[x] = memo[hi] + memo[lo]
                continue
            n_true, n_false, n_other = self._residuals(int(var[1:]))
            memo[x] = n_true * memo[hi] + n_false * memo[lo] + n_other * memo[hi] * memo[lo]
        # The product term counts pairs that no single letter produces: the letter classes
        # (2 to the number of propositions the successors can read) bound it too.
        letters: set[str] = {v for v in support(self.bdd, u) if v[0] == "p"}
        for j in self.temporal_support(u):
            letters |= self._letter_support(j)
        return min(memo[u], 2.0 ** min(len(letters), 1000))

    def _letter_support(self, j: int) -> set[str]:
        r = self._lsupp.get(j)
        if r is None:
            r = self._lsupp[j] = {v for v in support(self.bdd, self.af(j)) if v[0] == "a"}
        return r

    def _residuals(self, j: int) -> tuple[int, int, int]:
        """How many letter classes of ``af(j)`` leave true, false, and anything else."""
        r = self._resid.get(j)
        if r is None:
            below = self._below_letters(self.af(j))
            t = sum(1 for x in below if x == self.true)
            f = sum(1 for x in below if x == self.false)
            r = self._resid[j] = (t, f, len(below) - t - f)
        return r

    def _guards(self, root: Any, group_of: dict[Any, int]) -> dict[int, Any]:
        """Per group ``k`` of the nodes below the letter variables of BDD ``root`` (node
        ``x`` in group ``group_of[x]``): the letters whose path from ``root`` ends in group
        ``k``, as a BDD (``root`` with the group's nodes made true and the others false).
        One pass over the letter nodes, each building only the guards of the groups below it."""
        # Methods, not recursive closures: a closure that calls itself is a reference cycle,
        # and a cycle holding BDD nodes lets the garbage collector free a CUDD manager
        # before its nodes.
        return self._indicator(root, group_of, {})

    def _indicator(self, x: Any, group_of: dict[Any, int],
                   memo: dict[Any, dict[int, Any]]) -> dict[int, Any]:
        r = memo.get(x)
        if r is not None:
            return r
        false = self.false
        if x == self.true or x == false or x.level >= self.n_aps:
            r = {group_of[x]: self.true}
        else:
            level, lo, hi = top(x)
            d_lo = self._indicator(lo, group_of, memo)
            d_hi = self._indicator(hi, group_of, memo)
            v = self._letters[level]
            r = {k: self.bdd.ite(v, d_hi.get(k, false), d_lo.get(k, false))
                 for k in d_lo.keys() | d_hi.keys()}
        memo[x] = r
        return r

    def normalize(self, u: Any) -> Any:
        """A canonical representative of ``u`` modulo known implications between its atoms.

        Where atom ``i`` implies atom ``j``, valuations with ``i`` true and ``j`` false cannot
        happen, so ``i`` may be replaced by ``i & j`` without changing the language:
        ``G a | F G a`` becomes ``F G a``. The result is an equivalent formula that is still
        monotone in its temporal atoms, as the Master Theorem's jumps require.
        """
        r = self._norm.get(u)
        if r is not None:
            return r
        core = self.core
        support, size = self._shape(u)
        atoms: list[tuple[str, int]] = [
            (f"t{j}", j) for j in sorted(int(v[1:]) for v in support if v[0] == "t")]
        atoms += [(v, core.lit(int(v[1:]), True)) for v in sorted(support) if v[0] == "p"]
        f = u
        if len(atoms) > 1:
            bdd = self.bdd
            shapes = {u: (support, size)}

            def shape(g: Any) -> tuple[set[str], int]:
                r = shapes.get(g)
                if r is None:
                    r = shapes[g] = self._shape(g)
                return r

            # Only temporal atoms are replaced: they occur positively, literals may not.
            key = tuple(atoms)
            implied = self._implied.get(key)
            if implied is None:
                name = {i: v for v, i in atoms}
                implied = self._implied[key] = [
                    (name[i], name[j]) for i, j in core.implied_pairs(i for _, i in atoms)
                    if name[i][0] == "t"]
            for vi, vj in implied:
                # Only monotone substitutions: the jumps' [X]_nu and [Y]_mu need every
                # temporal atom to occur positively (negation normal form). Either
                # i := i & j (simplifies i | j to j) or j := j | i (i & j to i); keep the
                # one with the smaller support. A substitution for a variable outside the
                # support of f leaves f as it is.
                if vi not in support and vj not in support:
                    continue
                both, either = self._pair(vi, vj)
                fa = bdd.let({vi: both}, f) if vi in support else f
                if vj[0] == "t":
                    fb = bdd.let({vj: either}, f) if vj in support else f
                    if fb != fa:
                        (sa, na), (sb, nb) = shape(fa), shape(fb)
                        if (len(sb), nb) < (len(sa), na):
                            fa = fb
                if fa != f:
                    f = fa
                    support = shape(f)[0]
            f = self._eliminate(f, atoms, support)
        self._norm[u] = f
        self._norm[f] = f
        return f

    def _pair(self, vi: str, vj: str) -> tuple[Any, Any]:
        """``(vi & vj, vj | vi)`` as BDDs, memoised."""
        r = self._pairs.get((vi, vj))
        if r is None:
            xi, xj = self.bdd.var(vi), self.bdd.var(vj)
            r = self._pairs[(vi, vj)] = (xi & xj, xj | xi)
        return r

    def _shape(self, f: Any) -> tuple[set[str], int]:
        """``(bdd.support(f), f.dag_size)``."""
        return shape(self.bdd, f)

    def _eliminate(self, f: Any, atoms: list[tuple[str, int]], support: set[str]) -> Any:
        """Drop atoms that ``f`` does not need on the valuations the known implications
        allow: with ``C`` the conjunction of ``i -> j`` over the implied pairs that involve
        atom ``v``, ``v`` goes when ``f[v := b] & C == f & C`` (same language, as ``C`` holds
        on every word; a restriction of a monotone function stays monotone).
        ``(FGa | GFb) & (FGc | GFa) & (GFb | Fa)`` loses ``Fa`` this way (``FGa -> Fa``),
        and ``a & G a`` the letter ``a``. ``support``: the variables ``f`` depends on."""
        core, bdd = self.core, self.bdd
        key = tuple(atoms)
        cached = self._care.get(key)
        if cached is None:
            care: dict[str, Any] = {}
            values: dict[str, set[bool]] = {}
            name = {i: v for v, i in atoms}
            for i, j in core.implied_pairs(i for _, i in atoms):
                vi, vj = name[i], name[j]
                c = ~bdd.var(vi) | bdd.var(vj)
                care[vi] = care.get(vi, self.true) & c
                care[vj] = care.get(vj, self.true) & c
                # A stronger atom may go false (G a | F G a), a weaker one true.
                values.setdefault(vi, set()).add(False)
                values.setdefault(vj, set()).add(True)
            cached = self._care[key] = (care, values)
        care, values = cached
        for v, _ in atoms:
            c = care.get(v)
            if c is None or v not in support:  # f[v := b] is f when v is not in the support
                continue
            base = f & c
            for value in sorted(values[v]):
                y = bdd.let({v: value}, f)
                if y != f and (y & c) == base:
                    f = y
                    break
        return f

    def compose_atoms(self, u: Any, fn: Any) -> Any:
        """Replace each temporal atom ``t{j}`` of ``u`` by ``enc(fn(j))``."""
        sub = {f"t{j}": self.enc(fn(j)) for j in self.temporal_support(u)}
        return self.bdd.let(sub, u) if sub else u

    def closure(self, u: Any) -> set[int]:
        return self.core.subformulas(self.temporal_support(u))


# -- the automaton ----------


@dataclass(frozen=True)
class _Acc:
    """An accepting-component state: the safety part, the GF obligations, the index of the
    obligation being waited for and its tracker, and whether a round of all obligations was
    just completed (the accepting states). Without obligations, the tracker is a one-time
    co-safety goal (``true`` once met) and the state is accepting when it is met."""

    safety: Any
    obligations: tuple[int, ...]
    index: int
    tracker: Any
    done: bool


@dataclass(frozen=True)
class _BP:
    """An accepting-component state of a breakpoint jump (SEJK16 style): every step adds the
    co-safety obligation ``step``; ``cur`` are the obligations of the current round, ``nxt``
    those collected since it began. A round ends (accepting) when ``cur`` is met."""

    step: Any
    cur: Any
    nxt: Any
    done: bool


def _conj(sym: _Symbolic, a: Any, b: Any) -> Any:
    """``a & b``, without the BDD call when one side is true (as for a co-safety state's
    safety part)."""
    if a == sym.true:
        return b
    if b == sym.true:
        return a
    return a & b


def _closure_ok(core: _Core, xs: frozenset[int], ys: frozenset[int]) -> bool:
    """Properties that the canonical guess (what really holds infinitely often / almost
    always) always has; guesses without them are never needed."""
    for i in xs:
        n = core.nodes[i]
        if n[0] == "F" and core.kind(n[1]) in _MU and n[1] not in xs:
            return False
        if n[0] == "U" and core.kind(n[2]) in _MU and n[2] not in xs:
            return False
        if n[0] == "M" and any(core.kind(a) in _MU and a not in xs for a in n[1:]):
            return False
    for i in ys:
        n = core.nodes[i]
        if n[0] in ("G", "R"):
            a = n[1] if n[0] == "G" else n[2]  # what holds almost always with G a, a' R a
            if core.kind(a) in _NU and a not in ys:
                return False
            if core.kind(a) in _MU and a not in xs:
                return False
    return True


@dataclass(frozen=True)
class _Links:
    """:meth:`_Builder._canonical_links`: the mu-formulas (``needs_x``, the formula itself
    included) and ``G``-formulas (``needs_y``) that a mu-formula in X brings with it, and the
    mu-formulas a formula in Y implies (``implied_by``)."""

    needs_x: dict[int, frozenset[int]]
    needs_y: dict[int, frozenset[int]]
    implied_by: Callable[[int], frozenset[int]]


class _TrialExhausted(TranslationLimitError):
    """A trial search for jumps (:meth:`_Builder._place`) ran out of its guesses."""


class _Builder:
    def __init__(self, sym: _Symbolic, state_limit: int, mode: str = "master",
                 max_guesses: int | None = None) -> None:
        self.mode = mode
        self.sym = sym
        self.core = sym.core
        self.bdd = sym.bdd
        self.limit = state_limit
        self.ids: dict[Any, int] = {}
        self.keys: list[Any] = []
        self.edges: list[list[tuple[Any, int]]] = []
        self.eps: list[list[int]] = []
        self.initial_component: set[int] = set()
        self.accepting: set[int] = set()
        self.aps_text: list[str] = []
        self._mu_cache: dict[tuple[int, frozenset[int]], int] = {}
        self._jump_cache: dict[Any, list[Any]] = {}
        self._step_ids: dict[_BP, int] = {}
        self._inside: dict[int, frozenset[int]] = {}
        self._guesses = 0
        #: the guesses of one state's searches (:data:`MAX_JUMP_GUESSES` by default)
        self.max_guesses = MAX_JUMP_GUESSES if max_guesses is None else max_guesses
        self._guess_limit = self.max_guesses
        self._links = _Links({}, {}, lambda y: frozenset())
        self._scopes: dict[Any, dict[int, bool]] = {}
        self._keys_of: dict[Any, Any] = {}
        #: whether any jump was computed (only jumps differ between the constructions)
        self.jumped = False

    def _inside_of(self, x: int) -> frozenset[int]:
        r = self._inside.get(x)
        if r is None:
            core = self.core
            r = self._inside[x] = frozenset(
                j for j in core.subformulas([x]) if core.kind(j) in _NU)
        return r

    def _id(self, key: Any, initial: bool) -> tuple[int, bool]:
        i = self.ids.get(key)
        if i is not None:
            return i, False
        self.sym.budget.check()
        if len(self.keys) >= self.limit:
            raise TranslationLimitError(
                f"the automaton exceeds the state limit of {self.limit} states; raise "
                "state_limit (--state-limit) or simplify the formula"
            )
        i = self.ids[key] = len(self.keys)
        self.keys.append(key)
        self.edges.append([])
        self.eps.append([])
        if initial:
            self.initial_component.add(i)
        return i, True

    def _kinds(self, u: Any) -> tuple[bool, bool]:
        sub = self.sym.closure(u)
        has_mu = any(self.core.kind(i) in _MU for i in sub)
        has_nu = any(self.core.kind(i) in _NU for i in sub)
        return has_mu, has_nu

    def _state_key(self, u: Any) -> Any:
        """Where formula-state ``u`` lives: the accepting component for syntactic safety and
        co-safety formulas (no jump needed), the initial component otherwise (memoised:
        every edge into ``u`` asks)."""
        r = self._keys_of.get(u)
        if r is None:
            r = self._keys_of[u] = self._place(u)
        return r

    def _place(self, u: Any) -> Any:
        has_mu, has_nu = self._kinds(u)
        if not has_mu:
            return _Acc(u, (), 0, self.sym.true, True)
        if not has_nu:
            return _Acc(self.sym.true, (), 0, u, u == self.sym.true)
        # A jump target that accepts exactly what u does can stand in for u: no waiting.
        try:
            jumps = self._jumps_of(u, PLACE_GUESSES)
        except _TrialExhausted:
            jumps = []
        for j in jumps:
            if self._language_formula(j) == u:
                return j
        return ("I", u)

    def _jumps_of(self, u: Any, limit: int | None = None) -> list[Any]:
        """The jump targets of ``u`` (memoised); past ``limit`` guesses (below the budget
        :attr:`max_guesses`) a :class:`_TrialExhausted`, and nothing is memoised."""
        self.jumped = True
        r = self._jump_cache.get(u)
        if r is None:
            self._guesses = 0  # the guess budget is per state
            self._guess_limit = (self.max_guesses if limit is None
                                 else min(limit, self.max_guesses))
            try:
                r = self._bp_jumps(u) if self.mode == "breakpoint" else self._jumps(u)
            finally:
                self._guess_limit = self.max_guesses
            self._jump_cache[u] = r
        return r

    def _language_formula(self, key: Any) -> Any:
        """A state formula (BDD) for the language of a fresh jump target."""
        core, sym = self.core, self.sym
        if isinstance(key, _BP):
            return sym.normalize(key.cur & sym.enc(core.G(self._step_ids[key])))
        f = key.safety
        for c in key.obligations:
            f &= sym.enc(core.G(core.F(c)))
        return sym.normalize(f)

    def build(self, root: int) -> int:
        """Explore the automaton of formula ``root``; the id of the initial state (-1: the
        formula is false). Jumps leave only the recurrent states of the initial component
        (:meth:`_add_jumps`), so they are added once the initial component is known."""
        u0 = self.sym.normalize(self.sym.enc(root))
        if u0 == self.sym.false:
            return -1
        start, _ = self._id(self._state_key(u0), initial=True)
        if isinstance(self.keys[start], _Acc | _BP):
            self.initial_component.discard(start)
        queue = deque([start])
        self._explore(queue)
        self._add_jumps(queue)
        self._explore(queue)
        return start

    def _explore(self, queue: deque[int]) -> None:
        """Successors of the states in ``queue`` and of those found, breadth first."""
        while queue:
            q = queue.popleft()
            key = self.keys[q]
            if isinstance(key, _Acc | _BP):
                succ: list[tuple[Any, Any]] = (
                    self._bp_successors(key) if isinstance(key, _BP)
                    else self._acc_successors(key))
                if key.done:
                    self.accepting.add(q)
                pairs = [(guard, self._id(nkey, initial=False)) for guard, nkey in succ]
            else:
                pairs = []
                for guard, v in self.sym.successors(key[1]):
                    if v == self.sym.false:
                        continue
                    nkey = self._state_key(v)
                    pairs.append((guard, self._id(nkey, initial=not isinstance(nkey, _Acc | _BP))))
            for guard, (t, new) in pairs:
                self.edges[q].append((guard, t))
                if new:
                    queue.append(t)

    def _add_jumps(self, queue: deque[int]) -> None:
        """The jumps of the recurrent states of the initial component (on a cycle of it),
        their new targets put in ``queue``. A run stays in the initial component only
        finitely often away from its last strongly connected component, and the Master
        Theorem's guess for a word holds from every late enough position on, so jumps from
        transient states are never needed (the expensive guesses of ``(G F p0) U G (...)``
        are at its transient initial state)."""
        inside = self.initial_component
        succ = {q: [t for _, t in self.edges[q] if t in inside] for q in inside}
        recurrent = {q for comp in strongly_connected_components(succ)
                     if _is_cyclic(comp, succ) for q in comp}
        for q in sorted(recurrent):
            for jkey in self._jumps_of(self.keys[q][1]):
                t, new = self._id(jkey, initial=False)
                if t not in self.eps[q]:
                    self.eps[q].append(t)
                if new:
                    queue.append(t)

    def _bp_successors(self, key: _BP) -> list[tuple[Any, _BP]]:
        sym = self.sym
        out = []
        nxt_succ = sym.successors(sym.normalize(key.nxt & key.step))
        for g1, c1 in sym.successors(key.cur):
            if c1 == sym.false:
                continue
            for g2, n1 in nxt_succ:
                g = _conj(sym, g1, g2)
                if g == sym.false or n1 == sym.false:
                    continue
                if c1 == sym.true:  # the round is over: the collected obligations are next
                    out.append((g, _BP(key.step, n1, sym.true, True)))
                else:
                    out.append((g, _BP(key.step, c1, n1, False)))
        return out

    def _bp_jumps(self, u: Any) -> list[Any]:
        """Breakpoint jumps: guess the set of G-subformulas that hold from now on."""
        core, sym = self.core, self.sym
        cubes = self._cubes(u) or [u]
        found: dict[tuple[Any, Any], _BP] = {}
        for c in cubes:
            for gs, main, memo in self._g_guesses(c, core.g_candidates(sym.temporal_support(c))):
                step_id = core.conj(core.gsub(core.nodes[g][1], gs, memo) for g in gs)
                step = sym.normalize(sym.enc(step_id))
                if step == sym.false:
                    continue
                # Start as if a round just ended: one extra accepting visit changes no
                # Büchi run, and the start merges with the states after a round.
                key = _BP(step, main, sym.true, True)
                self._step_ids.setdefault(key, step_id)
                found.setdefault((step, main), key)
        targets = list(found.values())

        def implies(a: Any, b: Any) -> bool:
            return bool((a & ~b) == sym.false)

        keep = []
        for i, t in enumerate(targets):
            if not any(j != i and implies(t.cur, o.cur) and implies(t.step, o.step)
                       and not (implies(o.cur, t.cur) and implies(o.step, t.step) and j > i)
                       for j, o in enumerate(targets)):
                keep.append(t)
        return keep

    def _g_guesses(
        self, c: Any, gammas: list[int]
    ) -> list[tuple[frozenset[int], Any, dict[int, int]]]:
        """The sets ``gs`` of ``gammas`` whose main part (``c`` with the G-formulas of ``gs``
        true and the others false) is satisfiable, with that part and its ``gsub`` memo, in
        the order of size, then of position (as ``itertools.combinations`` gives them). The
        main part only grows with ``gs`` (negation normal form), so the search is depth
        first and a branch is cut when it is false even with every undecided formula in
        ``gs``: ``G F p0 & ... & G F pn`` takes n + 1 steps, not 2^n."""
        core, sym = self.core, self.sym
        out: list[tuple[tuple[int, ...], frozenset[int], Any, dict[int, int]]] = []
        stack: list[tuple[int, tuple[int, ...]]] = [(0, ())]
        while stack:  # depth first, the branch with gammas[k] in gs first
            k, chosen = stack.pop()
            self._count_guess()
            gs = frozenset(gammas[i] for i in chosen)
            optimistic = gs | frozenset(gammas[k:])
            memo: dict[int, int] = {}
            main = sym.compose_atoms(
                c, lambda j, gs=optimistic, memo=memo: core.gsub(j, gs, memo))
            if main == sym.false:
                continue
            if k == len(gammas):
                out.append((chosen, gs, sym.normalize(main), memo))
                continue
            stack.append((k + 1, chosen))
            stack.append((k + 1, (*chosen, k)))
        out.sort(key=lambda r: (len(r[0]), r[0]))
        return [(gs, main, memo) for _, gs, main, memo in out if main != sym.false]

    def _count_guess(self) -> None:
        """One more node of a jump-guess search; past :attr:`max_guesses` for one state the
        translation stops (the guesses of a state are exponential in the worst case)."""
        self._guesses += 1
        self.sym.budget.check()
        if self._guesses > self._guess_limit < self.max_guesses:
            raise _TrialExhausted
        if self._guesses > self.max_guesses:
            raise TranslationLimitError(
                f"the jump guesses of a state exceed {self.max_guesses} (the formula nests "
                "too many F/U/M/G/R/W subformulas that must be guessed together); simplify "
                "the formula"
            )

    def _acc_successors(self, key: _Acc) -> list[tuple[Any, _Acc]]:
        sym = self.sym
        out = []
        trackers = self._progress(key.obligations, key.index, key.tracker, sym.true, 0)
        for g1, s1 in sym.successors(key.safety):
            if s1 == sym.false:
                continue
            for g2, index, tracker, done in trackers:
                g = _conj(sym, g1, g2)
                if g != sym.false:
                    out.append((g, _Acc(s1, key.obligations, index, tracker, done)))
        return out

    def _fresh(self, c: int) -> Any:
        return self.sym.normalize(self.sym.enc(self.core.F(c)))

    def _progress(
        self, obligations: tuple[int, ...], index: int, tracker: Any, guard: Any, depth: int
    ) -> list[tuple[Any, int, Any, bool]]:
        """Advance the round-robin tracker by one letter: ``[(guard, index, tracker, done)]``.

        When obligation ``i`` is met, obligation ``i + 1`` starts at the same letter (so
        several independent obligations can be met by one letter); meeting the last one
        completes a round: the successor is accepting and waits for obligation 0 again.
        """
        sym = self.sym
        k = len(obligations)
        out: list[tuple[Any, int, Any, bool]] = []
        for g, t in sym.successors(tracker):
            g = _conj(sym, g, guard)
            if g == sym.false or t == sym.false:
                continue
            if t != sym.true:
                out.append((g, index, t, False))
            elif k == 0:
                out.append((g, 0, sym.true, True))
            elif index == k - 1 or depth >= k:
                out.append((g, 0, self._fresh(obligations[0]), True))
            else:
                nxt = self._fresh(obligations[index + 1])
                out.extend(self._progress(obligations, index + 1, nxt, g, depth + 1))
        return out

    def _jumps(self, u: Any, context: Any = None) -> list[_Acc]:
        """Jump targets of state ``u``: the union of the targets of its disjuncts.

        ``u`` is monotone in its temporal atoms, so it is the disjunction of the positive parts
        of its BDD paths, and a word satisfies ``u`` iff it satisfies one of them: guesses for
        each disjunct separately suffice (the Master Theorem applied to the disjunct), and they
        range over far fewer subformulas. A state with too many disjuncts that is a
        conjunction of factors over disjoint atoms (``(G F p0 | F G p1) & ...``: 2^n
        disjuncts) gets the products of its factors' targets instead. ``context``: the state
        that ``u`` is a factor of (see :meth:`_guessable`).
        """
        sym = self.sym
        cubes = self._cubes(u)
        if cubes is not None:
            targets = [t for c in cubes for t in self._cube_jumps(c, context)]
        else:
            parts = factors(self.bdd, u)
            if len(parts) == 1:
                return self._cube_jumps(u, context)
            return self._factor_jumps(parts, u if context is None else context)
        unique: dict[tuple[Any, frozenset[Any]], _Acc] = {}
        for t in targets:
            unique.setdefault((t.safety, frozenset(t.obligations)), t)
        return _undominated(sym, list(unique.values()), self._safety_implies_gf)

    def _factor_jumps(self, parts: list[Any], context: Any) -> list[_Acc]:
        """Jump targets of ``f1 & ... & fk`` for factors over disjoint atoms: the products
        of the factors' targets. Every target of a factor accepts only words of it, and a
        word of the conjunction meets a target of each factor from some point on (the
        Master Theorem's guess for the word, restricted to the factor), so from a common
        point. Dominated products go after each factor, which keeps the products few. The
        guesses of a factor are those of the whole state ``context`` (see :meth:`_guessable`)."""
        sym = self.sym
        acc = [_Acc(sym.true, (), 0, sym.true, True)]
        for part in parts:
            found: dict[tuple[Any, frozenset[Any]], _Acc] = {}
            for t2 in self._jumps(part, context):
                for t1 in acc:
                    self._count_guess()
                    t = self._target(sym.normalize(t1.safety & t2.safety),
                                     set(t1.obligations) | set(t2.obligations))
                    if t is not None:
                        found.setdefault((t.safety, frozenset(t.obligations)), t)
            acc = _undominated(sym, list(found.values()), self._safety_implies_gf)
        return acc

    def _cubes(self, u: Any, limit: int | None = None) -> list[Any] | None:
        """``u`` as a disjunction of ``T & P_T`` (None: too many), for the sets ``T`` of
        temporal atoms on the positive parts of its BDD paths: ``P_T`` is ``u`` with the atoms
        of ``T`` true and the others false, a condition on the current letter only. ``u`` is
        monotone in its temporal atoms, so every valuation satisfying it satisfies the
        disjunct of the positive part of its path. Letter conditions are not split further:
        ``(a | b) & G c`` is one disjunct, not two. Disjuncts implied by a smaller one go."""
        bdd, sym = self.bdd, self.sym
        found = self._cube_sets(u, CUBE_LIMIT if limit is None else limit, {})
        if found is None:
            return None
        parts: dict[frozenset[str], Any] = {}
        for t in sorted(found, key=lambda t: (len(t), sorted(t))):
            sub = {v: v in t for v in support(bdd, u) if v[0] == "t"}
            parts[t] = bdd.let(sub, u) if sub else u
        out = []
        for t, cond in parts.items():
            if any(o < t and (cond & ~c) == sym.false for o, c in parts.items()):
                continue
            cube = cond
            for v in t:
                cube &= bdd.var(v)
            out.append(cube)
        return list(dict.fromkeys(out))

    def _cube_sets(self, f: Any, limit: int,
                   memo: dict[Any, set[frozenset[str]] | None]) -> set[frozenset[str]] | None:
        """The sets of temporal atoms on the positive parts of the paths of ``f`` to true
        (None: more than ``limit``); a method, not a closure (see :meth:`_Symbolic._guards`)."""
        sym = self.sym
        if f == sym.false:
            return set()
        if f == sym.true:
            return {frozenset()}
        if f in memo:
            return memo[f]
        var = f.var
        _, low, high = top(f)  # the cofactors by the top variable
        hi = self._cube_sets(high, limit, memo)
        lo = self._cube_sets(low, limit, memo)
        out: set[frozenset[str]] | None = None
        if hi is not None and lo is not None:
            if var[0] == "t":
                # Temporal variables lie below every letter variable, so this subtree reads
                # temporal atoms only and is monotone in them: a set that contains one of
                # the low cofactor's sets adds no disjunct (its words satisfy that one's).
                out = {t | {var} for t in hi if not any(s <= t for s in lo)}
            else:
                out = set(hi)
            out |= lo
            if len(out) > limit:
                out = None
        memo[f] = out
        return out

    def _cube_jumps(self, u: Any, context: Any = None) -> list[_Acc]:
        sym = self.sym
        mus, inside = self._guessable(u, context)
        targets: dict[tuple[Any, frozenset[Any]], _Acc] = {}
        self._links = self._canonical_links(mus)
        self._guess_x(u, mus, inside, 0, frozenset(), targets)
        return _undominated(sym, list(targets.values()), self._safety_implies_gf)

    def _canonical_links(self, mus: list[int]) -> _Links:
        """What the canonical guess of every word (X: the mu-subformulas that hold infinitely
        often, Y: the nu-subformulas that hold almost always) has, so other guesses are never
        needed: an operand that holds infinitely often with ``x`` (``a`` of ``F a``, ``b``
        of ``a U b``, both of ``a M b``) is in X when it is a guessable mu-formula, and in Y
        when it is a ``G`` (a ``G`` true infinitely often is true from then on); a formula in
        Y puts every guessable mu-formula it implies in X. Closed transitively over X, so
        ``(G F p0) U G ((G F p1) U G (...))`` needs every ``U`` in X: the guesses are over
        the ``F p_i`` alone."""
        core = self.core
        guessable = set(mus)
        needs_x: dict[int, set[int]] = {}
        needs_y: dict[int, set[int]] = {}
        implied: dict[int, frozenset[int]] = {}

        def implied_by(y: int) -> frozenset[int]:
            if y not in implied:
                implied[y] = frozenset(x for x in mus if x != y and core.implies(y, x))
            return implied[y]

        for x in mus:
            n = core.nodes[x]
            often = (n[1],) if n[0] == "F" else (n[2],) if n[0] == "U" else (n[1], n[2])
            needs_x[x] = {a for a in often if a in guessable}
            needs_y[x] = {a for a in often if core.kind(a) == "G"}
            for g in needs_y[x]:
                needs_x[x] |= implied_by(g)
        closed = {x: frozenset(reachable(needs_x, [x])) for x in mus}  # x itself included
        return _Links(closed, {x: frozenset().union(*(needs_y[z] for z in closed[x]))
                               for x in mus}, implied_by)

    def _guessable(self, u: Any, context: Any = None) -> tuple[list[int], dict[int, set[int]]]:
        """mu-subformulas worth guessing, each with the nu-subformulas inside it.

        A co-safety mu-subformula outside the scope of every nu-operator is settled by the
        initial component itself (``af`` turns it to true once it holds), so it need never be
        guessed to hold infinitely often. For a factor ``u`` of a state ``context``, the
        scopes are those of the whole state: in ``F d & G (c | X F d)``, the factor ``F d``
        comes back forever, so it must be guessed although no nu-operator holds it.
        """
        core = self.core
        under_nu = self._scopes_of(u if context is None else context)
        candidates = under_nu if context is None else set(under_nu) & self.sym.closure(u)
        mus: list[int] = []
        inside: dict[int, set[int]] = {}
        for i in sorted(candidates):
            if core.kind(i) not in _MU:
                continue
            nus = {j for j in core.subformulas([i]) if core.kind(j) in _NU}
            if under_nu[i] or nus:
                mus.append(i)
                inside[i] = nus
        return mus, inside

    def _scopes_of(self, u: Any) -> dict[int, bool]:
        """The subformulas of state ``u``, each with whether it lies in the scope of a
        nu-operator (memoised: the factors of a state all ask for the state's)."""
        under_nu = self._scopes.get(u)
        if under_nu is not None:
            return under_nu
        core = self.core
        under_nu = self._scopes[u] = {}
        todo = [(j, False) for j in self.sym.temporal_support(u)]
        while todo:
            i, flag = todo.pop()
            if under_nu.get(i, False) or (i in under_nu and not flag):
                continue
            under_nu[i] = flag or under_nu.get(i, False)
            n = core.nodes[i]
            k = n[0]
            if k in ("G", "X", "F"):
                todo.append((n[1], flag or k == "G"))
            elif k in ("W", "R"):
                # The operand that must keep holding (W's left, R's right) is repeated; the
                # other one releases the operator once and is settled like a top-level one.
                rep, once = (n[1], n[2]) if k == "W" else (n[2], n[1])
                todo.extend([(rep, True), (once, flag)])
            else:  # and, or, U, M; constants and literals have no operands
                todo.extend((a, flag) for a in core.children(i))
        return under_nu

    def _guess_x(
        self, u: Any, mus: list[int], inside: dict[int, set[int]], k: int, xs: frozenset[int],
        targets: dict[tuple[Any, frozenset[Any]], _Acc],
    ) -> None:
        """Depth-first over subsets X of ``mus``. ``psi[X]_nu`` only grows with ``X``, so a
        branch is cut when it is false even with every undecided subformula put in X."""
        core, sym = self.core, self.sym
        self._count_guess()
        optimistic = xs | frozenset(mus[k:])
        memo_nu: dict[int, int] = {}
        base = sym.compose_atoms(u, lambda j: core.nu(j, optimistic, memo_nu))
        if base == sym.false:
            return
        if k < len(mus):
            x, links = mus[k], self._links
            out = frozenset(mus[:k]) - xs  # decided against
            if not links.needs_x[x] & out:
                self._guess_x(u, mus, inside, k + 1, xs | {x}, targets)
            if not any(x in links.needs_x[z] for z in xs):
                self._guess_x(u, mus, inside, k + 1, xs, targets)
            return
        if not _closure_ok(core, xs, frozenset()):
            return
        # Only nu-subformulas inside a guessed mu-subformula matter (through [Y]_mu);
        # leaving others out of Y only weakens the target.
        ys_cand = sorted(set().union(*(inside[x] for x in xs))) if xs else []
        self._guess_y(u, xs, ys_cand, 0, frozenset(), base, memo_nu, targets)

    def _guess_y(
        self, u: Any, xs: frozenset[int], cand: list[int], k: int, ys: frozenset[int],
        safety: Any, memo_nu: dict[int, int], targets: dict[tuple[Any, frozenset[Any]], _Acc],
    ) -> None:
        """Depth-first over subsets Y of ``cand``: adding to Y only strengthens the safety
        part, so a branch whose safety part is already false is cut; leaving a formula out
        of Y only strengthens the obligations ``x[Y]_mu``, so a branch where one of them is
        false even with every undecided formula in Y is cut too (``F G p0 & ... & F G pn``
        needs every ``G pi`` in Y: n + 1 steps, not 2^n)."""
        core, sym = self.core, self.sym
        self._count_guess()
        if not self._obligations_possible(xs, ys | frozenset(cand[k:])):
            return
        if k == len(cand):
            if not _closure_ok(core, xs, ys):
                return
            t = self._jump_target(xs, ys, sym.normalize(safety))
            if t is not None:
                targets.setdefault((t.safety, frozenset(t.obligations)), t)
            return
        y, links = cand[k], self._links
        if not any(y in links.needs_y[x] for x in xs):
            self._guess_y(u, xs, cand, k + 1, ys, safety, memo_nu, targets)
        if not links.implied_by(y) - xs:
            stronger = safety & sym.enc(core.G(core.nu(y, xs, memo_nu)))
            if stronger != sym.false:
                self._guess_y(u, xs, cand, k + 1, ys | {y}, stronger, memo_nu, targets)

    def _mu_of(self, x: int, ys: frozenset[int]) -> int:
        """``x[Y]_mu``, memoised on the part of ``ys`` inside ``x`` (all it depends on)."""
        key = (x, ys & self._inside_of(x))
        c = self._mu_cache.get(key)
        if c is None:
            c = self._mu_cache[key] = self.core.mu(x, key[1], {})
        return c

    def _obligations_possible(self, xs: frozenset[int], ys: frozenset[int]) -> bool:
        return all(self._mu_of(x, ys) != FF for x in xs)

    def _safety_implies_gf(self, safety: Any, c: int) -> bool:
        """Whether the safety part implies ``G F c`` (then the obligation ``c`` adds
        nothing: ``G a ; GF[F a]`` is ``G a``): every minimal cube of it has a temporal atom
        that implies ``G F c``."""
        cubes = self._cubes(safety)
        if not cubes:
            return False
        core, sym = self.core, self.sym
        gfc = core.G(core.F(c))
        return all(any(core.implies(j, gfc) for j in sym.temporal_support(cube))
                   for cube in cubes)

    def _jump_target(self, xs: frozenset[int], ys: frozenset[int], safety: Any) -> _Acc | None:
        obligations = set()
        for x in xs:
            c = self._mu_of(x, ys)
            if c == FF:
                return None
            if c != TT:
                obligations.add(c)
        return self._target(safety, obligations)

    def _target(self, safety: Any, obligations: set[int]) -> _Acc | None:
        """The target ``safety ; G F c`` for every obligation ``c``, with only the strongest
        obligations (``G F d`` implies ``G F c`` when ``d`` implies ``F c``), none that the
        safety part implies (None: the safety part is false)."""
        core, sym = self.core, self.sym
        if safety == sym.false:
            return None

        def stronger(d: int, c: int) -> bool:
            return core.implies(d, core.F(c))

        strongest = tuple(sorted(
            c for c in obligations
            if not any(d != c and stronger(d, c) and not (stronger(c, d) and d > c)
                       for d in obligations)
            and not self._safety_implies_gf(safety, c)
        ))
        if not strongest:
            return _Acc(safety, (), 0, sym.true, True)
        return _Acc(safety, strongest, 0, self._fresh(strongest[0]), True)  # as above


def _undominated(sym: _Symbolic, targets: list[_Acc], safety_gf: Any = None) -> list[_Acc]:
    """Drop jump targets whose language is included in another target's language
    (``safety_gf(safety, c)``: a sound check that a safety part implies ``G F c``)."""
    core = sym.core

    def implies(a: Any, b: Any) -> bool:
        return bool((a & ~b) == sym.false)

    def included(t1: _Acc, t2: _Acc) -> bool:  # L(t1) <= L(t2)
        if not implies(t1.safety, t2.safety):
            return False
        return all(any(core.implies(c1, core.F(c2)) for c1 in t1.obligations)
                   or (safety_gf is not None and safety_gf(t1.safety, c2))
                   for c2 in t2.obligations)

    keep: list[_Acc] = []
    for i, t in enumerate(targets):
        dominated = False
        for j, other in enumerate(targets):
            if i == j or not included(t, other):
                continue
            # Equal languages: keep the first one only.
            if not included(other, t) or j < i:
                dominated = True
                break
        if not dominated:
            keep.append(t)
    return keep


# -- entry point ----------


def translate(
    phi: Any,
    *,
    state_limit: int = DEFAULT_STATE_LIMIT,
    reduce: bool = True,
    construction: str = "auto",
    max_seconds: float | None = None,
    max_memory_mb: float | None = None,
    backend: str | None = None,
) -> LDBA:
    """An LDBA accepting exactly the words (label sequences) that satisfy ``phi``.

    ``phi`` is a formula or formula text; bounded operators are unrolled first
    (``docs/corrections.md``, section 1). The automaton's ``aps`` are the atomic propositions
    of ``phi`` in order of first appearance, and letter bit ``i`` is the truth of ``aps[i]``.
    A :class:`TranslationLimitError` stops translations that would exceed ``state_limit``
    states. ``reduce=False`` skips the language-preserving reductions (for testing).

    The result is marked ``good_for_mdps=True``: the verifier may resolve its epsilon-jumps
    by maximising (the ``"optimal"`` rule of :func:`toolkit.policy.as_controller`).

    ``construction`` picks the accepting component: ``"master"`` (Master-Theorem jumps with
    GF obligations), ``"breakpoint"`` (SEJK16-style jumps guessing the G-subformulas, with a
    breakpoint monitor), or ``"auto"`` (both, keep the smaller automaton; where no state
    needs a jump the two are the same automaton, and only the first is built).

    ``max_seconds`` and ``max_memory_mb`` bound the translation's time and the growth of
    the process's resident memory (None: no bound); past either, it stops with a
    :class:`TranslationBudgetError` (a :class:`TranslationLimitError`). They are checked at
    every new state, successor computation and jump guess, so one BDD operation can run
    over (a state whose successors could exceed 64 times the state limit is refused before
    it is composed). ``backend`` picks the BDD package (:mod:`automata.bdd`: ``"cudd"``
    where it imports, else ``"python"``); both give the same automaton.

    Examples
    --------
    >>> translate("G F a & G F b").n_states
    3

    The paper's formula: the initial state waits, then an epsilon-jump guesses which of
    the two relations holds forever from then on.

    >>> A = translate("F G (P(S1) < 0.1) | F G (P(S2) > 0.8)")
    >>> A
    <LDBA: 3 states (1 initial-component), 2 epsilon-edges, 2 accepting, 2 APs, limit-deterministic>
    >>> A.good_for_mdps
    True
    >>> A.aps
    (parse('P(S1) < 0.1'), parse('P(S2) > 0.8'))
    >>> A.epsilon[A.initial], sorted(A.accepting)
    ((1, 2), [1, 2])
    """
    from automata.formula import Formula

    if isinstance(phi, str):
        from automata.syntax import parse

        phi = parse(phi)
    if not isinstance(phi, Formula):
        raise LDBAError(f"translate expects a formula or formula text, got {type(phi).__name__}")
    if state_limit < 1:
        raise LDBAError(f"state_limit must be positive, got {state_limit}")
    if construction not in ("auto", "master", "breakpoint"):
        raise LDBAError(f"construction must be auto, master or breakpoint, not {construction!r}")
    for name, value in (("max_seconds", max_seconds), ("max_memory_mb", max_memory_mb)):
        if value is not None and not (isinstance(value, int | float) and value > 0):
            raise LDBAError(f"{name} must be a positive number or None, got {value!r}")
    budget = _Budget(max_seconds, max_memory_mb)
    if construction != "auto":
        return _translate_one(phi, state_limit, reduce, construction, budget, backend)[1]()
    return _smaller_construction(phi, state_limit, reduce, budget, backend)


def _smaller_construction(phi: Any, state_limit: int, reduce: bool, budget: _Budget,
                          backend: str | None) -> LDBA:
    """``construction="auto"``: both constructions, the smaller automaton."""
    best: tuple[int, Callable[[], LDBA]] | None = None
    error: TranslationLimitError | None = None
    for mode in ("master", "breakpoint"):
        # The second construction only matters if it can win: bound its exploration.
        limit = state_limit if best is None else min(state_limit, 4 * best[0] + 64)
        guesses = MAX_JUMP_GUESSES if best is None else min(MAX_JUMP_GUESSES, SECOND_GUESSES)
        try:
            n, finish, jumped = _translate_one(phi, limit, reduce, mode, budget, backend,
                                               guesses)
        except TranslationBudgetError:
            raise  # a budget is for the whole translation: no silent fallback on the clock
        except TranslationLimitError as e:
            # Without its traceback: frames that hold BDD nodes would form a cycle with it.
            error = error or e.with_traceback(None)
            continue
        if best is None or n < best[0]:
            best = (n, finish)
        if not jumped:
            # No state needed a jump, and only jumps differ between the constructions: the
            # other one would build exactly the same automaton.
            break
    if best is None:
        assert error is not None
        raise error
    return best[1]()


def _translate_one(
    phi: Any, state_limit: int, reduce: bool, construction: str,
    budget: _Budget = _NO_BUDGET, backend: str | None = None, max_guesses: int | None = None,
) -> tuple[int, Callable[[], LDBA], bool]:
    """One construction: the number of states, a function that finishes the automaton
    (describing its states, which only the automaton kept needs), and whether any jump was
    computed."""
    from automata.formula import atoms
    from automata.transform import unroll

    flat = unroll(phi)
    core = _Core()
    aps: list[Any] = list(atoms(phi))
    ap_ids = {a: i for i, a in enumerate(aps)}
    old_limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old_limit, 20_000))
    try:
        root = _to_core(flat, core, aps, ap_ids)
        sym = _Symbolic(core, len(aps), backend)
        sym.budget = budget
        # A state with more successors than this cannot fit the state limit unless nearly
        # all of them coincide after normalisation: refused before composing (one BDD
        # operation that builds 2^n nodes cannot be interrupted).
        sym.successor_cap = SUCCESSOR_CAP_FACTOR * state_limit
        builder = _Builder(sym, state_limit, construction, max_guesses)
        start = builder.build(root)
    finally:
        sys.setrecursionlimit(old_limit)
    bdd = sym.bdd
    if start < 0:  # the formula is unsatisfiable: no state at all is the smallest automaton
        empty = LDBA.empty(aps, bdd, str(phi), good_for_mdps=True)
        return empty.n_states, lambda: empty, builder.jumped
    from automata.syntax import to_text

    builder.aps_text = [_ap_text(to_text(a)) for a in aps]
    free = {q for q, k in enumerate(builder.keys)
            if isinstance(k, _Acc) and k.safety == sym.true}  # GF-only: prefix independent
    # Names are the builder's state numbers until the reductions are done: only the states
    # that survive them are described (describing a state costs BDD walks).
    g = Graph(builder.edges, builder.eps, builder.accepting, builder.initial_component, start,
              [str(q) for q in range(len(builder.keys))], free)
    if reduce:
        g = reduce_graph(g, bdd)

    def finish() -> LDBA:
        names = [_describe(builder, builder.keys[int(q)]) for q in g.names]
        # both constructions are built to be good for MDPs (as SEJK16's): the mark that lets
        # the verifier resolve the jumps by maximising
        template = LDBA.empty(aps, bdd, str(phi), good_for_mdps=True)
        return ldba_of(dataclasses.replace(g, names=names), template)

    return max(len(g.edges), 1), finish, builder.jumped  # ldba_of's empty automaton: 1


def _ap_text(text: str) -> str:
    return text if text.isidentifier() else f"({text})"


def _describe(builder: _Builder, key: Any) -> str:
    if isinstance(key, _BP):
        mark = " (round done)" if key.done else ""
        return (f"every step: {_state_text(builder, key.step)} ; round: "
                f"{_state_text(builder, key.cur)} ; next: {_state_text(builder, key.nxt)}{mark}")
    text = _state_text(builder, key[1]) if not isinstance(key, _Acc) else None
    if text is not None:
        return text
    assert isinstance(key, _Acc)
    safety = _state_text(builder, key.safety)
    if not key.obligations and key.done:
        return f"{safety} ;"
    if not key.obligations:
        return f"{safety} ; {_state_text(builder, key.tracker)}"
    obl = ", ".join(_core_text(builder.core, c, builder.aps_text) for c in key.obligations)
    trk = _state_text(builder, key.tracker)
    mark = " (round done)" if key.done else ""
    return f"{safety} ; GF[{obl}] #{key.index}: {trk}{mark}"


def _state_text(builder: _Builder, u: Any) -> str:
    bdd, sym = builder.bdd, builder.sym
    if u == sym.true:
        return "tt"
    if u == sym.false:
        return "ff"
    n_vars = len(support(bdd, u))
    if n_vars > 12:
        return f"<{n_vars} subformulas>"
    # The paths to true (cofactors by the top variable are the children).
    texts: dict[int, str] = {}
    terms = []
    stack: list[tuple[Any, list[str]]] = [(u, [])]
    while stack:
        f, lits = stack.pop()
        if f == sym.false:
            continue
        if f == sym.true:
            terms.append(" & ".join(lits) if lits else "tt")
            continue
        level, lo, hi = top(f)
        text = texts.get(level)
        if text is None:
            text = texts[level] = _var_text(builder, bdd.var_at_level(level))
        stack.append((lo, [*lits, f"!{text}"]))
        stack.append((hi, [*lits, text]))
    if len(terms) == 1:
        return terms[0]
    return " | ".join(f"({t})" if "&" in t else t for t in terms)


def _var_text(builder: _Builder, var: str) -> str:
    if var[0] == "p":
        return builder.aps_text[int(var[1:])]
    return _core_text(builder.core, int(var[1:]), builder.aps_text)


def _core_text(core: _Core, i: int, aps_text: Sequence[str]) -> str:
    n = core.nodes[i]
    k = n[0]
    if k == "tt":
        return "tt"
    if k == "ff":
        return "ff"
    if k == "lit":
        return aps_text[n[1]] if n[2] else "!" + aps_text[n[1]]
    if k in ("and", "or"):
        op = " & " if k == "and" else " | "
        return "(" + op.join(sorted(_core_text(core, a, aps_text) for a in n[1])) + ")"
    if k in ("X", "F", "G"):
        return f"{k}{_wrap(core, n[1], aps_text)}"
    return f"({_core_text(core, n[1], aps_text)} {k} {_core_text(core, n[2], aps_text)})"


def _wrap(core: _Core, i: int, aps_text: Sequence[str]) -> str:
    t = _core_text(core, i, aps_text)
    return t if core.kind(i) in ("lit", "and", "or", "X", "F", "G", "tt", "ff") else f"({t})"
