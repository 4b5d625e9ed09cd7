"""Letters that no belief can produce: pruning LDBA edges over the probability simplex.

With concrete relations some combinations of truth values are impossible: no belief has
``P(S) < 0.1`` and ``P(S) > 0.8`` at once. :func:`restrict_to_simplex` removes, from every
guard, the cubes (conjunctions of relation literals) that no belief ``b`` in the simplex of
``model`` satisfies, drops edges whose guard becomes false, and removes the states that can then
no longer reach an accepting cycle (the translator's reductions,
:func:`automata.reductions.reduce_ldba`). The accepted *label sequences of beliefs* are unchanged.
The check is per cube of the guard's BDD (a conjunction over the propositions that the guard
mentions): a cube that is possible stays whole, even if some of its letters are impossible
through propositions it does not mention.

Exactness: a cube whose relations are all linear in ``b`` (sums ``P(S)``, entries ``b[s]``,
constants) is decided by a linear program, exactly up to its tolerance (HiGHS through
:func:`scipy.optimize.linprog`):
maximise the slack ``t`` of the strict inequalities subject to the non-strict ones and
``b >= 0, sum(b) = 1``; the cube is impossible when the LP is infeasible or the best slack is
below ``-tol``. A cube with a nonlinear relation (products, ``exp``, ``entropy(b)``, ...) or a
slack within ``tol`` of zero is kept: the reduction never removes a possible letter, it may
keep an impossible one. Abstract propositions (not relations) are never constrained.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from automata.ldba import LDBA, Edge, guard_cubes

if TYPE_CHECKING:
    from toolkit.model import POMDP

__all__ = ["restrict_to_simplex", "SimplexReport"]


@dataclass(frozen=True)
class SimplexReport:
    """What :func:`restrict_to_simplex` did."""

    cubes_checked: int
    cubes_removed: int
    edges_removed: int
    nonlinear_aps: tuple[int, ...]
    states_before: int
    states_after: int


def _linear_forms(ldba: LDBA, model: POMDP) -> list[tuple[np.ndarray, float, str] | None]:
    """For each AP: ``(a, c, op)`` meaning ``a . b + c  op  0``, or None when not linear."""
    import sympy

    from automata.formula import Rel
    from automata.propositions import bind_expression

    out: list[tuple[np.ndarray, float, str] | None] = []
    for ap in ldba.aps:
        if not isinstance(ap, Rel):
            out.append(None)
            continue
        bound = bind_expression([ap.lhs - ap.rhs], model)
        expr = bound.expr[0]
        if any(f.kind != "sum" for f in bound.features):
            out.append(None)
            continue
        try:
            poly = sympy.Poly(expr, *bound.symbols) if bound.symbols else None
        except sympy.PolynomialError:
            out.append(None)
            continue
        if poly is not None and poly.total_degree() > 1:
            out.append(None)
            continue
        a = np.zeros(model.n_states)
        const = float(expr.subs({s: 0 for s in bound.symbols}))
        for sym, feat in zip(bound.symbols, bound.features, strict=True):
            coef = float(sympy.diff(expr, sym))
            a[list(feat.states)] += coef
        out.append((a, const, ap.op))
    return out


def _cube_possible(
    cube: tuple[int, int], forms: list[tuple[np.ndarray, float, str] | None], n: int, tol: float
) -> bool:
    from scipy.optimize import linprog

    mask, value = cube
    strict_rows: list[tuple[np.ndarray, float]] = []
    loose_rows: list[tuple[np.ndarray, float]] = []
    for i, form in enumerate(forms):
        if not (mask >> i & 1) or form is None:
            continue
        a, c, op = form
        positive = bool(value >> i & 1)
        # g = a.b + c; the literal says g op 0 (positive) or its complement (negative).
        sign = 1.0 if op in (">", ">=") else -1.0
        strict = op in (">", "<")
        if not positive:
            sign, strict = -sign, not strict
        (strict_rows if strict else loose_rows).append((sign * a, sign * c))
    if not strict_rows and not loose_rows:
        return True
    # Variables: b (n) and slack t; maximise t: minimise -t.
    A_ub, b_ub = [], []
    for a, c in strict_rows:  # a.b + c >= t  <=>  -a.b + t <= c
        A_ub.append(np.concatenate([-a, [1.0]]))
        b_ub.append(c)
    for a, c in loose_rows:  # a.b + c >= 0
        A_ub.append(np.concatenate([-a, [0.0]]))
        b_ub.append(c)
    cost = np.zeros(n + 1)
    cost[-1] = -1.0 if strict_rows else 0.0
    res = linprog(
        cost, A_ub=np.array(A_ub), b_ub=np.array(b_ub),
        A_eq=np.concatenate([np.ones(n), [0.0]])[None, :], b_eq=[1.0],
        bounds=[(0, None)] * n + [(-1.0, 1.0)], method="highs",
    )
    if res.status == 2:  # infeasible
        return False
    if res.status != 0 or not strict_rows:
        return True  # feasible, or undecided: keep the letter
    # Strict literals need a positive slack; a slack within tol of zero is undecided: keep.
    return bool(-res.fun > -tol)


def restrict_to_simplex(
    ldba: LDBA, model: POMDP, *, tol: float = 1e-9
) -> tuple[LDBA, SimplexReport]:
    """``ldba`` without the letters no belief of ``model`` can produce (see module doc)."""
    from automata.reductions import reduce_ldba

    forms = _linear_forms(ldba, model)
    n = model.n_states
    bdd = ldba.bdd
    cache: dict[tuple[int, int], bool] = {}
    checked = removed = edges_removed = 0
    new_edges: list[tuple[Edge, ...]] = []
    for es in ldba.edges:
        kept: list[Edge] = []
        for e in es:
            guard = e.guard
            for cube in guard_cubes(bdd, e.guard, ldba.n_aps):
                if cube not in cache:
                    checked += 1
                    cache[cube] = _cube_possible(cube, forms, n, tol)
                if not cache[cube]:
                    removed += 1
                    mask, value = cube
                    lits = bdd.true
                    for i in range(ldba.n_aps):
                        if mask >> i & 1:
                            v = bdd.var(f"a{i}")
                            lits &= v if value >> i & 1 else ~v
                    guard &= ~lits
            if guard == bdd.false:
                edges_removed += 1
            else:
                kept.append(Edge(guard, e.target))
        new_edges.append(tuple(kept))
    pruned = LDBA(ldba.aps, ldba.initial, tuple(new_edges), ldba.epsilon, ldba.accepting,
                  ldba.initial_component, bdd, ldba.state_names, ldba.name,
                  good_for_mdps=ldba.good_for_mdps)
    result = reduce_ldba(pruned)
    report = SimplexReport(
        cubes_checked=checked,
        cubes_removed=removed,
        edges_removed=edges_removed,
        nonlinear_aps=tuple(i for i, f in enumerate(forms) if f is None),
        states_before=ldba.n_states,
        states_after=result.n_states,
    )
    return result, report
