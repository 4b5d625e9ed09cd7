"""Hypothesis strategies and independent helpers for the automata tests.

* formulas built through the Python API (plain LTL, bounded operators, relations over beliefs);
* a *noisy* printer that writes a formula with random spelling (``&&``, ``/\\``, ``~``, ``=>``,
  ``[<=T]``), spacing and redundant parentheses, to test the parser independently of
  :func:`automata.syntax.to_text`;
* a brute-force evaluator on lasso words, by absolute time and a simple recursive definition,
  sharing nothing with :mod:`automata.semantics`;
* a tiny POMDP with awkward state names.
"""

from __future__ import annotations

import functools
from fractions import Fraction

import numpy as np
import sympy
from hypothesis import strategies as st

from automata import formula as fm
from automata.propositions import FormulaError, P, belief, entropy, to_expr
from toolkit.model import POMDP

STATES = ("tiger-left", "0", "s1", "s2")
REGIONS = {"hazard": ("tiger-left", "0"), "goal": ("s2",)}


def tiny_model() -> POMDP:
    """Four states with a dash and a digit name; regions hazard and goal."""
    n = len(STATES)
    # one action that keeps every state, one observation, no reward
    return POMDP.create(STATES, ["stay"], ["o"], T=np.eye(n)[None, :, :], Z=np.ones((n, 1)),
                        R=np.zeros(n), discount=0.95, regions=REGIONS)


# -- expressions ------------------------------------------------------------------------------

_LEAVES = [
    belief("s1"),
    belief("tiger-left"),
    belief("0"),
    belief("s2"),
    P("hazard"),
    P("goal"),
    P("s1", "goal"),
    entropy(),
]

numbers = st.one_of(
    st.integers(-20, 20).map(sympy.Integer),
    st.integers(-999, 999).map(lambda n: sympy.Rational(n, 100)),
    st.fractions(min_value=-5, max_value=5, max_denominator=12).map(
        lambda f: sympy.Rational(f.numerator, f.denominator)
    ),
)


def _checked(e: sympy.Expr) -> sympy.Expr | None:
    try:
        return to_expr(e)
    except (FormulaError, TypeError, ValueError, ZeroDivisionError):
        return None


def _combine(children: st.SearchStrategy[sympy.Expr]) -> st.SearchStrategy[sympy.Expr]:
    two = st.tuples(children, children)
    return st.one_of(
        two.map(lambda t: t[0] + t[1]),
        two.map(lambda t: t[0] - t[1]),
        two.map(lambda t: t[0] * t[1]),
        two.map(lambda t: t[0] / (t[1] + 2) if t[1].is_nonnegative else t[0] / 3),
        st.tuples(children, st.sampled_from([2, 3, sympy.Rational(1, 2), sympy.Rational(3, 2)]))
        .map(lambda t: t[0] ** t[1] if t[0].is_nonnegative else t[0] ** 2),
        children.map(lambda e: sympy.exp(-e)),
        children.map(lambda e: sympy.log(e + 1) if e.is_nonnegative else sympy.log(2 + e**2)),
        two.map(lambda t: sympy.Min(*t)),
        two.map(lambda t: sympy.Max(*t)),
        children.map(sympy.Abs),
        children.map(lambda e: -e),
    )


expressions = (
    st.recursive(st.one_of(st.sampled_from(_LEAVES), numbers), _combine, max_leaves=6)
    .map(_checked)
    .filter(lambda e: e is not None)
)

relations = st.builds(
    lambda lhs, op, rhs: _rel(lhs, op, rhs),
    expressions,
    st.sampled_from(["<", "<=", ">", ">="]),
    st.one_of(numbers, expressions),
).filter(lambda r: r is not None)


def _rel(lhs: sympy.Expr, op: str, rhs: sympy.Expr) -> fm.Formula | None:
    try:
        return fm.Rel(lhs, op, rhs)  # type: ignore[arg-type]
    except FormulaError:
        return None


# -- formulas ---------------------------------------------------------------------------------

prop_names = st.sampled_from(["p", "q", "r", "a1", "b", "P", "exp", "tiger-left", "x y", 'q"t',
                              "true", "xor", "F", "Fa", "\\"])
bounds = st.one_of(
    st.integers(0, 4),
    st.tuples(st.integers(0, 3), st.integers(0, 3)).map(lambda t: (t[0], t[0] + t[1])),
    st.integers(0, 3).map(lambda lo: (lo, None)),
)


def formulas(
    atoms: st.SearchStrategy[fm.Formula] | None = None, max_leaves: int = 8
) -> st.SearchStrategy[fm.Formula]:
    """Formulas over ``atoms`` (default: abstract propositions, constants and relations)."""
    if atoms is None:
        atoms = st.one_of(
            prop_names.map(fm.Prop), st.sampled_from([fm.TRUE, fm.FALSE]), relations
        )

    def extend(ch: st.SearchStrategy[fm.Formula]) -> st.SearchStrategy[fm.Formula]:
        two = st.tuples(ch, ch)
        return st.one_of(
            ch.map(fm.Not),
            ch.map(fm.Next),
            st.tuples(ch, bounds | st.none()).map(lambda t: fm.F(t[0], t[1])),
            st.tuples(ch, bounds | st.none()).map(lambda t: fm.G(t[0], t[1])),
            st.tuples(ch, ch, bounds | st.none()).map(lambda t: fm.U(t[0], t[1], t[2])),
            st.tuples(ch, ch, bounds | st.none()).map(lambda t: fm.R(t[0], t[1], t[2])),
            two.map(lambda t: fm.W(*t)),
            two.map(lambda t: fm.M(*t)),
            two.map(lambda t: t[0] & t[1]),
            two.map(lambda t: t[0] | t[1]),
            two.map(lambda t: fm.xor(*t)),
            two.map(lambda t: fm.implies(*t)),
            two.map(lambda t: fm.iff(*t)),
        )

    return st.recursive(atoms, extend, max_leaves=max_leaves)


def ltl_formulas(names: tuple[str, ...] = ("p", "q", "r"), max_leaves: int = 7):
    """Formulas over abstract propositions only (for semantic tests on letters)."""
    atoms = st.one_of(st.sampled_from(names).map(fm.Prop), st.sampled_from([fm.TRUE, fm.FALSE]))
    return formulas(atoms, max_leaves)


def lasso_words(names: tuple[str, ...] = ("p", "q", "r"), max_prefix: int = 3, max_loop: int = 3):
    """(prefix, loop) of letters: sets of proposition names."""
    letter = st.frozensets(st.sampled_from(names))
    return st.tuples(
        st.lists(letter, max_size=max_prefix), st.lists(letter, min_size=1, max_size=max_loop)
    )


# -- noisy printing ---------------------------------------------------------------------------


def noisy_text(f: fm.Formula, draw: st.DrawFn) -> str:
    """Text of ``f`` fully parenthesised, with random alternative spellings and spacing."""
    from automata.syntax import to_text

    def sp() -> str:
        return draw(st.sampled_from(["", " ", "  ", "\n", "\t"]))

    def bound(lo: int, hi: int | None) -> str:
        if lo == 0 and hi is None:
            return ""
        if hi is None:
            return draw(st.sampled_from([f"[{lo}:]", f"[{lo}:$]", f"[ {lo} : $ ]"]))
        if lo == 0:
            return draw(st.sampled_from([f"[0:{hi}]", f"[<={hi}]", f"[ <= {hi} ]"]))
        return f"[{lo}:{hi}]"

    def go(g: fm.Formula) -> str:
        if g.is_atom or isinstance(g, fm.Const):
            t = to_text(g)
            if isinstance(g, fm.Const):
                t = draw(st.sampled_from([t, "1" if g.value else "0"]))
            return "(" + sp() + t + sp() + ")"
        if isinstance(g, fm.Not):
            return "(" + draw(st.sampled_from(["!", "~"])) + sp() + go(g.arg) + ")"
        if isinstance(g, fm.Next):
            return "(X" + sp() + go(g.arg) + ")"
        if isinstance(g, fm.Finally | fm.Globally):
            op = "F" if isinstance(g, fm.Finally) else "G"
            return "(" + op + bound(g.lo, g.hi) + sp() + go(g.arg) + ")"
        if isinstance(g, fm.And | fm.Or):
            ops = ["&", "&&", "/\\"] if isinstance(g, fm.And) else ["|", "||", "\\/"]
            parts = [go(a) for a in g.args]
            text = parts[0]
            for p in parts[1:]:
                text += sp() + draw(st.sampled_from(ops)) + sp() + p
            return "(" + text + ")"
        ops = {
            fm.Xor: ["xor"],
            fm.Implies: ["->", "=>"],
            fm.Equiv: ["<->", "<=>"],
            fm.WeakUntil: ["W"],
            fm.StrongRelease: ["M"],
            fm.Until: ["U"],
            fm.Release: ["R"],
        }[type(g)]
        op = draw(st.sampled_from(ops))
        if isinstance(g, fm.Until | fm.Release):
            op += bound(g.lo, g.hi)
        left, right = g.children
        return "(" + go(left) + " " + op + " " + go(right) + ")"

    return go(f)


# -- brute-force semantics --------------------------------------------------------------------


def brute_force(phi: fm.Formula, prefix: list, loop: list) -> bool:
    """Evaluate ``phi`` at time 0 of ``prefix loop loop ...`` by absolute time.

    Every subformula's truth is periodic in time ``t >= len(prefix)`` with period
    ``len(loop)``, so quantifiers over the future only need the times before
    ``max(t, len(prefix)) + len(loop)`` (after lowering far lower bounds by whole loops).
    """
    k, p = len(prefix), len(loop)

    def letter(t: int) -> frozenset:
        return frozenset(prefix[t] if t < k else loop[(t - k) % p])

    def canon(t: int) -> int:
        return t if t < k else k + (t - k) % p

    def sat(f: fm.Formula, t: int) -> bool:
        return sat_at(f, canon(t))

    @functools.cache
    def sat_at(f: fm.Formula, t: int) -> bool:
        if isinstance(f, fm.Const):
            return f.value
        if isinstance(f, fm.Prop):
            return f.name in letter(t)
        if isinstance(f, fm.Not):
            return not sat(f.arg, t)
        if isinstance(f, fm.And):
            return all(sat(a, t) for a in f.args)
        if isinstance(f, fm.Or):
            return any(sat(a, t) for a in f.args)
        if isinstance(f, fm.Xor):
            return sat(f.left, t) != sat(f.right, t)
        if isinstance(f, fm.Implies):
            return (not sat(f.left, t)) or sat(f.right, t)
        if isinstance(f, fm.Equiv):
            return sat(f.left, t) == sat(f.right, t)
        if isinstance(f, fm.Next):
            return sat(f.arg, t + 1)
        if isinstance(f, fm.Finally):
            return until(fm.TRUE, f.arg, t, f.lo, f.hi)
        if isinstance(f, fm.Globally):
            return not until(fm.TRUE, fm.Not(f.arg), t, f.lo, f.hi)
        if isinstance(f, fm.Until):
            return until(f.left, f.right, t, f.lo, f.hi)
        if isinstance(f, fm.Release):
            return not until(fm.Not(f.left), fm.Not(f.right), t, f.lo, f.hi)
        if isinstance(f, fm.WeakUntil):
            return until(f.left, f.right, t, 0, None) or not until(
                fm.TRUE, fm.Not(f.left), t, 0, None
            )
        if isinstance(f, fm.StrongRelease):
            return until(f.right, fm.And((f.left, f.right)), t, 0, None)
        raise AssertionError(type(f))

    def until(a: fm.Formula, b: fm.Formula, t: int, lo: int, hi: int | None) -> bool:
        if lo > k + 2 * p:  # lower a far lower bound by whole loops: same positions seen
            shift = ((lo - k - p) // p) * p
            lo -= shift
            hi = None if hi is None else hi - shift
        cap = lo + k + p  # a smallest witness comes before t + cap
        last = t + (cap if hi is None else min(hi, cap))
        for u in range(t, last + 1):
            if u - t >= lo and sat(b, u):
                return True
            if not sat(a, u):
                return False
        return False

    return sat(phi, 0)


def fraction_belief(values: list[Fraction]) -> np.ndarray:
    return np.array([float(v) for v in values])
