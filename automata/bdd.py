"""BDD managers for automata guards and the translator's state formulas.

Two backends of the ``dd`` package behind one small interface:

* ``"cudd"`` -- ``dd.cudd``, the Cython wrapper of CUDD that ships in dd's wheels: the
  default wherever it imports;
* ``"python"`` -- ``dd.autoref``, dd's pure-Python BDD: the fallback.

Both give the same automata (a test compares them on the benchmark formulas): the
translator only uses what the two have in common, through :func:`top` and :func:`shape`
where it walks a BDD's nodes. The environment variable ``ILTL_BDD`` (``cudd`` or
``python``) overrides the default, e.g. to compare the two.

Examples
--------
>>> bdd = new_manager(2, backend="python")
>>> u = bdd.var("a0") & ~bdd.var("a1")
>>> level, low, high = top(u)
>>> level, low == bdd.false, high == ~bdd.var("a1")
(0, True, True)
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable
from typing import Any

from toolkit.errors import LDBAError

__all__ = [
    "BACKENDS", "default_backend", "new_manager", "top", "shape", "support", "nodes", "factors",
]

#: The backends :func:`new_manager` knows, in order of preference.
BACKENDS = ("cudd", "python")

_QUIET: list[type] = []


def _cudd_available() -> bool:
    try:
        import dd.cudd  # noqa: F401
    except ImportError:
        return False
    return True


def default_backend() -> str:
    """``ILTL_BDD`` if set, else ``"cudd"`` where ``dd.cudd`` imports, else ``"python"``."""
    chosen = os.environ.get("ILTL_BDD", "").strip().lower()
    if chosen:
        if chosen not in BACKENDS:
            raise LDBAError(f"ILTL_BDD={chosen!r}: expected one of {', '.join(BACKENDS)}")
        return chosen
    return "cudd" if _cudd_available() else "python"


def _quiet_class() -> type:
    import dd.bdd

    class _QuietBDD(dd.bdd.BDD):
        # dd asserts at deletion that no node is still referenced; caches and the garbage
        # collector's order make that assertion fire spuriously at interpreter exit, where dd's
        # own ``inspect.stack()`` can also fail (KeyError '__main__'): nothing to report then.
        def __del__(self) -> None:
            try:
                super().__del__()
            except Exception:  # noqa: BLE001
                pass

    return _QuietBDD


def new_manager(n_aps: int, backend: str | None = None) -> Any:
    """A BDD manager with the letter variables ``a0 .. a{n-1}`` declared first (on top) and
    dynamic reordering off (the translator reads successors below the letter levels)."""
    backend = backend or default_backend()
    if backend == "cudd":
        if not _cudd_available():
            raise LDBAError("the BDD backend 'cudd' needs dd.cudd, which does not import here "
                            "(dd's wheels ship it; a source build needs CUDD)")
        import dd.cudd

        # dd's defaults (a 2^18-entry cache sized for 1 GB) cost about 8 ms and 8 MB per
        # manager; translations make one or two managers each and mostly need far less.
        # CUDD grows the cache and the unique table as needed (this is not a hard limit).
        bdd = dd.cudd.BDD(memory_estimate=_CUDD_MEMORY, initial_cache_size=_CUDD_CACHE)
    elif backend == "python":
        import dd.autoref

        bdd = dd.autoref.BDD()
        if not _QUIET:
            _QUIET.append(_quiet_class())
        bdd._bdd.__class__ = _QUIET[0]
    else:
        raise LDBAError(f"unknown BDD backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    bdd.configure(reordering=False)
    if n_aps:
        bdd.declare(*(f"a{i}" for i in range(n_aps)))
    return bdd


def top(u: Any) -> tuple[int, Any, Any]:
    """``(level, low, high)`` of a non-constant BDD ``u``: the level of its top variable and
    the cofactors of ``u`` by that variable (false, true). Both backends store complemented
    edges and give the children of the regular node: the complement is applied here."""
    level, low, high = u.bdd.succ(u)
    if u.negated:
        return level, ~low, ~high
    return level, low, high


def shape(bdd: Any, u: Any) -> tuple[set[str], int]:
    """``(support, number of nodes)`` of BDD ``u``: linear in the size of ``u``
    (``dd.cudd``'s ``support`` loops over every declared variable, which is quadratic for
    formulas with thousands of subformulas)."""
    if len(bdd.vars) <= _FEW_VARS:
        return set(bdd.support(u)), int(u.dag_size)
    seen = nodes(bdd, u)
    names = {x.var for x in seen if x != bdd.true and x != bdd.false}
    # dd counts nodes, and a node and its complement are one node (complemented edges)
    size = len({~x if x.negated else x for x in seen})
    return names, size


def nodes(bdd: Any, u: Any, stop: Callable[[Any], bool] | None = None) -> list[Any]:
    """The distinct sub-BDDs of ``u`` (``u`` itself and its cofactors down to the
    constants), depth first, the high cofactor first; below a node for which ``stop`` holds,
    the walk does not go on."""
    true, false = bdd.true, bdd.false
    order: list[Any] = []
    seen: set[Any] = set()
    stack = [u]
    while stack:
        x = stack.pop()
        if x in seen:
            continue
        seen.add(x)
        order.append(x)
        if x == true or x == false or (stop is not None and stop(x)):
            continue
        _, lo, hi = top(x)
        stack.append(lo)
        stack.append(hi)
    return order


def support(bdd: Any, u: Any) -> set[str]:
    """The variables BDD ``u`` depends on: the backend's own where the manager has few
    variables (it loops over all of them), a walk over the nodes of ``u`` otherwise."""
    if len(bdd.vars) <= _FEW_VARS:
        return set(bdd.support(u))
    return shape(bdd, u)[0]



def factors(bdd: Any, u: Any) -> list[Any]:
    """``u`` as a conjunction of factors over disjoint blocks of consecutive levels, the
    finest such (``[u]`` when there is none): the BDD of ``f1(a) & f2(b)`` with ``a`` above
    ``b`` passes every path through one node at the top level of ``b``. Linear in the size
    of ``u``; a factor is ``u`` with the other blocks' variables quantified away.

    Examples
    --------
    >>> bdd = new_manager(0, backend="python")
    >>> bdd.declare("x", "y", "z")
    >>> x, y, z = (bdd.var(v) for v in "xyz")
    >>> [f == g for f, g in zip(factors(bdd, (x | y) & ~z), [x | y, ~z])]
    [True, True]
    >>> len(factors(bdd, (x & y) | z))
    1
    """
    subs = [x for x in nodes(bdd, u) if x != bdd.true and x != bdd.false]
    if not subs:
        return [u]
    levels = sorted({top(x)[0] for x in subs})
    index = {lv: i for i, lv in enumerate(levels)}
    k = len(levels)
    at_level = [0] * k
    into: dict[Any, int] = {}
    crossing = [0] * (k + 1)  # a difference array over the cuts above levels 1 .. k-1
    for x in subs:
        lx, lo, hi = top(x)
        at_level[index[lx]] += 1
        for y in (lo, hi):
            if y == bdd.false:
                continue
            end = k - 1 if y == bdd.true else index[top(y)[0]]
            crossing[index[lx] + 1] += 1
            crossing[end + 1] -= 1
            if y != bdd.true:
                into[y] = into.get(y, 0) + 1
    heads = {index[top(x)[0]]: x for x in subs}
    cuts, running = [0], 0
    for j in range(1, k):
        running += crossing[j]
        # A cut: one node at level j, and every edge across the cut goes into it.
        if at_level[j] == 1 and running == into.get(heads[j], 0):
            cuts.append(j)
    if len(cuts) == 1:
        return [u]
    cuts.append(k)
    blocks = [{bdd.var_at_level(levels[i]) for i in range(a, b)}
              for a, b in itertools.pairwise(cuts)]
    every = set().union(*blocks)
    return [bdd.exist(every - block, u) for block in blocks]


#: CUDD's memory target (bytes) and initial cache entries for a new manager.
_CUDD_MEMORY = 512 * 2**20
_CUDD_CACHE = 2**14

#: Up to this many declared variables, the backend's ``support`` beats a walk in Python.
_FEW_VARS = 256
