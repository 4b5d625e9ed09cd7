"""Scalable LTL formula families: the patterns of Spot's ``genltl``, as iLTL formula text.

Each family maps a size ``n >= 1`` to the text of one formula over the abstract propositions
``p0, p1, ...``, numbered in order of first appearance (left to right), so that
``automata.atoms(automata.parse(family(name, n)))`` is ``p0, p1, ..., p(k-1)``. The text uses
only ``! & | -> <-> X F G U R W M`` and parentheses, which both :func:`automata.parse` and Spot
read. Where a paper or ``genltl`` names its propositions otherwise (``a1 .. an``, ``q``, ``z``,
...), the docstring of the family says which ``p`` each one is; the definitions are those of
``genltl --help`` (Spot 2.13) and of the papers it cites, written here anew:

[GH06]   J. Geldenhuys, H. Hansen: Larger automata and less work for LTL model checking.
         Spin'06, LNCS 3925.
[CCJ09]  J. Cichoń, A. Czubak, A. Jasiński: Minimal Büchi automata for certain classes of LTL
         formulas. DepCoS'09.
[GO01]   P. Gastin, D. Oddoux: Fast LTL to Büchi automata translation. CAV'01, LNCS 2102.
[KV05]   O. Kupferman, M. Y. Vardi: From linear time to branching time. ACM TOCL 6(2), 2005.
[KR10]   O. Kupferman, A. Rosenberg: The blow-up in translating LTL to deterministic automata.
         MoChArt'10, LNAI 6572.
[MS17]   D. Müller, S. Sickert: LTL to deterministic Emerson-Lei automata. GandALF'17,
         EPTCS 256.
[PPS06]  N. Piterman, A. Pnueli, Y. Sa'ar: Synthesis of reactive(1) designs. VMCAI'06,
         LNCS 3855.
[RV07]   K. Y. Rozier, M. Y. Vardi: LTL satisfiability checking. Spin'07, LNCS 4595.
[SEJK16] S. Sickert, J. Esparza, S. Jaax, J. Křetínský: Limit-deterministic Büchi automata for
         linear temporal logic. CAV'16, LNCS 9780.
[TV10]   D. Tabakov, M. Y. Vardi: Optimized temporal monitors for SystemC. RV'10, LNCS 6418.
[genltl] A. Duret-Lutz et al.: Spot's ``genltl`` (families it defines without citing a paper).

The fixed pattern lists of ``genltl`` (``dac-``, ``eh-``, ``sejk-``, ``hkrss-``, ``p-``,
``sb-``, ``lily-patterns``) are collections, not families of a size ``n``, and are left out,
as is ``kr-nlogn`` (its binary encoding of the counter is not spelt out in the paper's
notation). ``sejk-f`` and ``ms-example`` have two sizes in ``genltl``; the families here take
both equal to ``n`` (what ``genltl --sejk-f=n`` prints), and :func:`sejk_f` and
:func:`ms_example` take both.

The functions are pure: the same ``n`` always gives the same text.

Examples
--------
>>> family("and-gf", 3)
'G F p0 & G F p1 & G F p2'
>>> from automata import atoms, parse
>>> [str(a) for a in atoms(parse(family("gh-r", 2)))]
['p0', 'p1', 'p2']
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping
from types import MappingProxyType

from toolkit.errors import FormulaError

__all__ = [
    "FAMILIES",
    "family",
    "sejk_f",
    "ms_example",
    "and_f",
    "or_g",
    "and_fg",
    "or_fg",
    "and_gf",
    "or_gf",
    "gh_q",
    "gh_r",
    "u_left",
    "u_right",
    "r_left",
    "r_right",
    "gf_implies",
    "gf_equiv",
    "gf_implies_xn",
    "gf_equiv_xn",
    "go_theta",
    "ccj_alpha",
    "ccj_beta",
    "ccj_beta_prime",
    "ms_phi_h",
    "ms_phi_r",
    "ms_phi_s",
    "fxg_or",
    "gxf_and",
    "tv_f1",
    "tv_f2",
    "tv_g1",
    "tv_g2",
    "tv_uu",
    "sejk_j",
    "sejk_k",
    "kv_psi",
    "kr_n",
    "rv_counter",
    "rv_counter_carry",
    "rv_counter_linear",
    "rv_counter_carry_linear",
    "pps_arbiter_standard",
    "pps_arbiter_strict",
]

# -- text building: operands are parenthesised unless they are an atom, a parenthesised
# -- formula, or unary operators applied to one ---------------------------------------------

_PREFIX = re.compile(r"(?:[!XFG] ?)*")
_ATOM = re.compile(r"p\d+|true|false")


def _group(s: str) -> bool:
    """Whether ``s`` is one parenthesised formula ``( ... )``."""
    if not s.startswith("("):
        return False
    depth = 0
    for k, ch in enumerate(s):
        depth += {"(": 1, ")": -1}.get(ch, 0)
        if depth == 0:
            return k == len(s) - 1
    return False


def _wrap(s: str) -> str:
    m = _PREFIX.match(s)
    rest = s[m.end():] if m else s
    return s if _ATOM.fullmatch(rest) or _group(rest) else f"({s})"


def _p(i: int) -> str:
    return f"p{i}"


def _un(op: str, s: str) -> str:
    return f"{op}{_wrap(s)}" if op == "!" else f"{op} {_wrap(s)}"


def _not(s: str) -> str:
    return _un("!", s)


def _x(k: int, s: str) -> str:
    """``X^k s`` (``s`` itself for ``k = 0``)."""
    return s if k == 0 else "X " * k + _wrap(s)


def _bin(a: str, op: str, b: str) -> str:
    return f"{_wrap(a)} {op} {_wrap(b)}"


def _nary(op: str, parts: Iterable[str]) -> str:
    ps = list(parts)
    return ps[0] if len(ps) == 1 else f" {op} ".join(_wrap(p) for p in ps)


def _and(parts: Iterable[str]) -> str:
    return _nary("&", parts)


def _or(parts: Iterable[str]) -> str:
    return _nary("|", parts)


def _left(op: str, n: int) -> str:
    f = _p(0)
    for i in range(1, n):
        f = _bin(f, op, _p(i))
    return f


def _right(op: str, n: int) -> str:
    f = _p(n - 1)
    for i in range(n - 2, -1, -1):
        f = _bin(_p(i), op, f)
    return f


def _gf(i: int) -> str:
    return f"G F {_p(i)}"


def _fg(i: int) -> str:
    return f"F G {_p(i)}"


# -- the families ----------------------------------------------------------------------------


def and_f(n: int) -> str:
    """``F p0 & F p1 & ... & F p(n-1)``: every proposition eventually [GH06] (``gh-e``).

    Examples
    --------
    >>> and_f(3)
    'F p0 & F p1 & F p2'
    """
    return _and(f"F {_p(i)}" for i in range(n))


def or_g(n: int) -> str:
    """``G p0 | G p1 | ... | G p(n-1)``: one proposition always [GH06] (``gh-s``).

    Examples
    --------
    >>> or_g(3)
    'G p0 | G p1 | G p2'
    """
    return _or(f"G {_p(i)}" for i in range(n))


def and_fg(n: int) -> str:
    """``F G p0 & ... & F G p(n-1)``: all propositions eventually forever [genltl].

    Examples
    --------
    >>> and_fg(2)
    'F G p0 & F G p1'
    """
    return _and(_fg(i) for i in range(n))


def or_fg(n: int) -> str:
    """``F G p0 | ... | F G p(n-1)``: some proposition eventually forever [CCJ09] (``ccj-xi``).

    Examples
    --------
    >>> or_fg(2)
    'F G p0 | F G p1'
    """
    return _or(_fg(i) for i in range(n))


def and_gf(n: int) -> str:
    """``G F p0 & ... & G F p(n-1)``: generalised Büchi fairness, every proposition infinitely
    often [GH06] (``gh-c2``), [CCJ09] (``ccj-phi``).

    Examples
    --------
    >>> and_gf(2)
    'G F p0 & G F p1'
    """
    return _and(_gf(i) for i in range(n))


def or_gf(n: int) -> str:
    """``G F p0 | ... | G F p(n-1)``: some proposition infinitely often [GH06] (``gh-c1``).

    Examples
    --------
    >>> or_gf(2)
    'G F p0 | G F p1'
    """
    return _or(_gf(i) for i in range(n))


def gh_q(n: int) -> str:
    """``(F p0 | G p1) & (F p1 | G p2) & ... & (F p(n-1) | G pn)`` [GH06].

    Examples
    --------
    >>> gh_q(2)
    '(F p0 | G p1) & (F p1 | G p2)'
    """
    return _and(f"F {_p(i)} | G {_p(i + 1)}" for i in range(n))


def gh_r(n: int) -> str:
    """``(G F p0 | F G p1) & (G F p1 | F G p2) & ... & (G F p(n-1) | F G pn)`` [GH06].

    Examples
    --------
    >>> gh_r(2)
    '(G F p0 | F G p1) & (G F p1 | F G p2)'
    """
    return _and(f"{_gf(i)} | {_fg(i + 1)}" for i in range(n))


def u_left(n: int) -> str:
    """``((p0 U p1) U p2) ... U p(n-1)`` (``p0`` for ``n = 1``) [GH06] (``gh-u``).

    Examples
    --------
    >>> u_left(3)
    '(p0 U p1) U p2'
    """
    return _left("U", n)


def u_right(n: int) -> str:
    """``p0 U (p1 U (... U p(n-1)))`` (``p0`` for ``n = 1``) [GH06] (``gh-u2``), [GO01]
    (``go-phi``).

    Examples
    --------
    >>> u_right(3)
    'p0 U (p1 U p2)'
    """
    return _right("U", n)


def r_left(n: int) -> str:
    """``((p0 R p1) R p2) ... R p(n-1)`` (``p0`` for ``n = 1``) [genltl].

    Examples
    --------
    >>> r_left(3)
    '(p0 R p1) R p2'
    """
    return _left("R", n)


def r_right(n: int) -> str:
    """``p0 R (p1 R (... R p(n-1)))`` (``p0`` for ``n = 1``) [genltl].

    Examples
    --------
    >>> r_right(3)
    'p0 R (p1 R p2)'
    """
    return _right("R", n)


def gf_implies(n: int) -> str:
    """``(G F p0 & ... & G F p(n-1)) -> G F pn`` [genltl] (genltl's ``a1 .. an``, ``z`` are
    ``p0 .. p(n-1)``, ``pn``).

    Examples
    --------
    >>> gf_implies(2)
    '(G F p0 & G F p1) -> G F p2'
    """
    return _bin(and_gf(n), "->", _gf(n))


def gf_equiv(n: int) -> str:
    """``(G F p0 & ... & G F p(n-1)) <-> G F pn`` [genltl] (names as in :func:`gf_implies`).

    Examples
    --------
    >>> gf_equiv(2)
    '(G F p0 & G F p1) <-> G F p2'
    """
    return _bin(and_gf(n), "<->", _gf(n))


def gf_implies_xn(n: int) -> str:
    """``G F (p0 -> X^n p0)`` [genltl].

    Examples
    --------
    >>> gf_implies_xn(2)
    'G F (p0 -> X X p0)'
    """
    return f"G F ({_bin(_p(0), '->', _x(n, _p(0)))})"


def gf_equiv_xn(n: int) -> str:
    """``G F (p0 <-> X^n p0)`` [genltl].

    Examples
    --------
    >>> gf_equiv_xn(2)
    'G F (p0 <-> X X p0)'
    """
    return f"G F ({_bin(_p(0), '<->', _x(n, _p(0)))})"


def go_theta(n: int) -> str:
    """``!((G F p0 & ... & G F p(n-1)) -> G (pn -> F p(n+1)))`` [GO01] (the paper's ``q``,
    ``r`` are ``pn``, ``p(n+1)``).

    Examples
    --------
    >>> go_theta(2)
    '!((G F p0 & G F p1) -> G (p2 -> F p3))'
    """
    return _not(_bin(and_gf(n), "->", f"G ({_bin(_p(n), '->', f'F {_p(n + 1)}')})"))


def _f_chain(first: int, n: int) -> str:
    f = f"F {_p(first + n - 1)}"
    for i in range(first + n - 2, first - 1, -1):
        f = f"F ({_p(i)} & {f})"
    return f


def ccj_alpha(n: int) -> str:
    """``F (p0 & F (p1 & ... F p(n-1))) & F (pn & F (... F p(2n-1)))`` [CCJ09] (the paper's
    ``p1 .. pn``, ``q1 .. qn`` are ``p0 .. p(n-1)``, ``pn .. p(2n-1)``).

    Examples
    --------
    >>> ccj_alpha(2)
    'F (p0 & F p1) & F (p2 & F p3)'
    """
    return _and([_f_chain(0, n), _f_chain(n, n)])


def _x_chain(p: str, n: int) -> str:
    f = p
    for _ in range(n - 1):
        f = f"{p} & X {_wrap(f)}"
    return f"F {_wrap(f)}"


def ccj_beta(n: int) -> str:
    """``F (p0 & X (p0 & X (... & X p0))) & F (p1 & X (p1 & ...))``, ``n`` copies of each
    [CCJ09] (the paper's ``p``, ``q`` are ``p0``, ``p1``).

    Examples
    --------
    >>> ccj_beta(2)
    'F (p0 & X p0) & F (p1 & X p1)'
    """
    return _and([_x_chain(_p(0), n), _x_chain(_p(1), n)])


def ccj_beta_prime(n: int) -> str:
    """``F (p0 & X p0 & X X p0 & ... & X^(n-1) p0) & F (p1 & ... & X^(n-1) p1)`` [CCJ09]
    (names as in :func:`ccj_beta`).

    Examples
    --------
    >>> ccj_beta_prime(3)
    'F (p0 & X p0 & X X p0) & F (p1 & X p1 & X X p1)'
    """
    return _and(f"F {_wrap(_and(_x(k, _p(j)) for k in range(n)))}" for j in range(2))


def ms_phi_h(n: int) -> str:
    """``F G (p0 | p1) | F G (!p0 | X p1) | F G (p0 | X X p1) | ...``, ``n + 1`` disjuncts
    ``F G (l_k | X^k p1)`` with ``l_k = p0`` for even ``k`` and ``!p0`` for odd ``k`` [MS17]
    (the paper's ``a``, ``b`` are ``p0``, ``p1``).

    Examples
    --------
    >>> ms_phi_h(2)
    'F G (p0 | p1) | F G (!p0 | X p1) | F G (p0 | X X p1)'
    """
    lits = (_p(0), _not(_p(0)))
    return _or(f"F G ({lits[k % 2]} | {_x(k, _p(1))})" for k in range(n + 1))


def _ms_text(n: int, strong: bool) -> str:
    def level(k: int, s: bool) -> str:
        a, b = _fg(2 * (n - k)), _gf(2 * (n - k) + 1)
        if k == 0:
            return _or([a, b]) if s else _and([a, b])
        if s:
            return _and([_or([a, b]), level(k - 1, False)])
        return _or([_and([a, b]), level(k - 1, True)])

    return level(n, strong)


def ms_phi_r(n: int) -> str:
    """``(F G a_n & G F b_n) | ((F G a_(n-1) | G F b_(n-1)) & ((F G a_(n-2) & G F b_(n-2)) | ...
    (F G a_0 op G F b_0)))`` [MS17]: ``r(0) = F G a0 & G F b0``, ``s(0) = F G a0 | G F b0``,
    ``r(k) = (F G a_k & G F b_k) | s(k-1)``, ``s(k) = (F G a_k | G F b_k) & r(k-1)``; this is
    ``r(n)``, with ``a_k = p(2(n-k))``, ``b_k = p(2(n-k)+1)``.

    Examples
    --------
    >>> ms_phi_r(1)
    '(F G p0 & G F p1) | (F G p2 | G F p3)'
    """
    return _ms_text(n, False)


def ms_phi_s(n: int) -> str:
    """``s(n)`` of :func:`ms_phi_r`'s recursion [MS17].

    Examples
    --------
    >>> ms_phi_s(1)
    '(F G p0 | G F p1) & (F G p2 & G F p3)'
    """
    return _ms_text(n, True)


def fxg_or(n: int) -> str:
    """``F (p0 | X G (p1 | X G (p2 | ... X G pn)))`` [genltl].

    Examples
    --------
    >>> fxg_or(2)
    'F (p0 | X G (p1 | X G p2))'
    """
    f = _p(n)
    for i in range(n - 1, -1, -1):
        f = f"{_p(i)} | X G {_wrap(f)}"
    return f"F ({f})"


def gxf_and(n: int) -> str:
    """``G (p0 & X F (p1 & X F (p2 & ... X F pn)))`` [genltl].

    Examples
    --------
    >>> gxf_and(2)
    'G (p0 & X F (p1 & X F p2))'
    """
    f = _p(n)
    for i in range(n - 1, -1, -1):
        f = f"{_p(i)} & X F {_wrap(f)}"
    return f"G ({f})"


def _tv(n: int, op: str, nested: bool) -> str:
    q = _p(1)
    if nested:
        body = q
        for _ in range(n - 1):
            body = f"{q} {op} X {_wrap(body)}"
    else:
        body = _nary(op, (_x(k, q) for k in range(n)))
    return f"G ({_bin(_p(0), '->', body)})"


def tv_f1(n: int) -> str:
    """``G (p0 -> (p1 | X p1 | ... | X^(n-1) p1))`` [TV10] (the paper's ``p``, ``q`` are
    ``p0``, ``p1``).

    Examples
    --------
    >>> tv_f1(2)
    'G (p0 -> (p1 | X p1))'
    """
    return _tv(n, "|", nested=False)


def tv_f2(n: int) -> str:
    """``G (p0 -> (p1 | X (p1 | X (... | X p1))))``, ``n`` copies of ``p1`` [TV10].

    Examples
    --------
    >>> tv_f2(3)
    'G (p0 -> (p1 | X (p1 | X p1)))'
    """
    return _tv(n, "|", nested=True)


def tv_g1(n: int) -> str:
    """``G (p0 -> (p1 & X p1 & ... & X^(n-1) p1))`` [TV10].

    Examples
    --------
    >>> tv_g1(2)
    'G (p0 -> (p1 & X p1))'
    """
    return _tv(n, "&", nested=False)


def tv_g2(n: int) -> str:
    """``G (p0 -> (p1 & X (p1 & X (... & X p1))))``, ``n`` copies of ``p1`` [TV10].

    Examples
    --------
    >>> tv_g2(3)
    'G (p0 -> (p1 & X (p1 & X p1)))'
    """
    return _tv(n, "&", nested=True)


def tv_uu(n: int) -> str:
    """``G (p0 -> (p0 U (p1 & (p1 U (p2 & ... (p(n-1) U pn))))))`` [TV10].

    Examples
    --------
    >>> tv_uu(2)
    'G (p0 -> (p0 U (p1 & (p1 U p2))))'
    """
    f = _bin(_p(n - 1), "U", _p(n))
    for i in range(n - 2, -1, -1):
        f = _bin(_p(i), "U", f"{_p(i + 1)} & {_wrap(f)}")
    return f"G ({_bin(_p(0), '->', f)})"


def sejk_j(n: int) -> str:
    """``(G F p0 & ... & G F p(n-1)) -> (G F pn & ... & G F p(2n-1))`` [SEJK16] (the paper's
    ``a1 .. an``, ``b1 .. bn`` are ``p0 .. p(n-1)``, ``pn .. p(2n-1)``).

    Examples
    --------
    >>> sejk_j(2)
    '(G F p0 & G F p1) -> (G F p2 & G F p3)'
    """
    return _bin(and_gf(n), "->", _and(_gf(n + i) for i in range(n)))


def sejk_k(n: int) -> str:
    """``(G F p0 | F G p1) & (G F p2 | F G p3) & ... & (G F p(2n-2) | F G p(2n-1))`` [SEJK16]
    (the paper's ``a_i``, ``b_i`` are ``p(2i-2)``, ``p(2i-1)``).

    Examples
    --------
    >>> sejk_k(2)
    '(G F p0 | F G p1) & (G F p2 | F G p3)'
    """
    return _and(f"{_gf(2 * i)} | {_fg(2 * i + 1)}" for i in range(n))


def sejk_f(i: int, j: int) -> str:
    """The formula ``f(i, j)`` of [SEJK16]: ``f(0, j) = G F a0 U X^j b`` and
    ``f(i, j) = G F a_i U G f(i-1, j)``, with ``a_i, a_(i-1), .., a_0, b`` named
    ``p0, p1, .., pi, p(i+1)``; ``i, j >= 0``.

    Examples
    --------
    >>> sejk_f(1, 2)
    '(G F p0) U G ((G F p1) U X X p2)'
    """
    if i < 0 or j < 0:
        raise FormulaError(f"sejk-f needs i >= 0 and j >= 0, got i={i}, j={j}")
    f = f"(G F {_p(i)}) U {_x(j, _p(i + 1))}"
    for k in range(i - 1, -1, -1):
        f = f"(G F {_p(k)}) U G ({f})"
    return f


def _sejk_f_diag(n: int) -> str:
    """``f(n, n)`` of :func:`sejk_f` [SEJK16] (what ``genltl --sejk-f=n`` prints).

    Examples
    --------
    >>> _sejk_f_diag(1)
    '(G F p0) U G ((G F p1) U X p2)'
    """
    return sejk_f(n, n)


def ms_example(i: int, j: int) -> str:
    """``G F (a1 & X (a2 & ... X a_i)) & F (b1 & F (b2 & ... F b_j))`` [MS17], with
    ``a1 .. a_i``, ``b1 .. b_j`` named ``p0 .. p(i-1)``, ``pi .. p(i+j-1)``; ``i, j >= 1``.

    Examples
    --------
    >>> ms_example(2, 2)
    'G F (p0 & X p1) & F (p2 & F p3)'
    """
    if i < 1 or j < 1:
        raise FormulaError(f"ms-example needs i >= 1 and j >= 1, got i={i}, j={j}")
    a = _p(i - 1)
    for k in range(i - 2, -1, -1):
        a = f"{_p(k)} & X {_wrap(a)}"
    return _and([f"G F {_wrap(a)}", _f_chain(i, j)])


def _ms_example_diag(n: int) -> str:
    """``ms_example(n, n)`` [MS17] (what ``genltl --ms-example=n`` prints).

    Examples
    --------
    >>> _ms_example_diag(1)
    'G F p0 & F p1'
    """
    return ms_example(n, n)


def _exclusive(props: list[str]) -> str:
    """At most one of ``props`` at each step: the conjunction of ``!(x & y)`` over pairs."""
    return _and(_not(f"{x} & {y}") for k, x in enumerate(props) for y in props[k + 1:])


def kv_psi(n: int) -> str:
    """The quadratic formula of [KV05] whose deterministic Büchi automata are doubly exponential
    (``genltl --kv-psi``, alias ``kr-n2``), with ``a, b, c, d`` named ``p0 .. p3``: ``a, b, c, d``
    mutually exclusive, ``!d U (d & X ((a | b) & X ((a | b) & ... X G c)))`` (``n`` blocks
    ``a | b``), and ``F (c & AND_k ((X^k a & G (d -> X^k a)) | (X^k b & G (d -> X^k b))) &
    X^(n+1) c)`` over ``k = 1 .. n``.

    Examples
    --------
    >>> kv_psi(1)  # doctest: +NORMALIZE_WHITESPACE
    'G (!(p0 & p1) & !(p0 & p2) & !(p0 & p3) & !(p1 & p2) & !(p1 & p3) & !(p2 & p3))
     & (!p3 U (p3 & X ((p0 | p1) & X G p2)))
     & F (p2 & ((X p0 & G (p3 -> X p0)) | (X p1 & G (p3 -> X p1))) & X X p2)'
    """
    a, b, c, d = (_p(i) for i in range(4))
    blocks = f"G {c}"
    for _ in range(n):
        blocks = f"({a} | {b}) & X {_wrap(blocks)}"
    prefix = f"{_not(d)} U ({d} & X ({blocks}))"

    def choice(x: str, k: int) -> str:
        return f"{_x(k, x)} & G ({d} -> {_x(k, x)})"

    ends = _and([c, *(_or([choice(a, k), choice(b, k)]) for k in range(1, n + 1)),
                 _x(n + 1, c)])
    return _and([f"G ({_exclusive([a, b, c, d])})", prefix, f"F ({ends})"])


def kr_n(n: int) -> str:
    """The linear formula of [KR10] whose deterministic Büchi automata are doubly exponential
    (``genltl --kr-n``), with ``c, d`` named ``p0, p1`` and ``a_i, b_i`` named ``p(2i)``,
    ``p(2i+1)`` (``i = 1 .. n``)::

        c & G (c -> !d) & X (a1 | b1 | d) & G ((c | d) -> !(a1 | b1 | ... | an | bn))
          & G (AND_i (a_i -> !b_i)) & G (AND_(i<n) ((a_i | b_i) -> X (a_(i+1) | b_(i+1))))
          & G ((an | bn) -> X (c & X (a1 | b1 | d | G c)))
          & (!d U (d & X ((a1 | b1) & X^n G c)))
          & F (c & X (!c & (OR_i ((a_i & F (d & F a_i)) | (b_i & F (d & F b_i)))) U c))

    Examples
    --------
    >>> kr_n(1)  # doctest: +NORMALIZE_WHITESPACE
    'p0 & G (p0 -> !p1) & X (p2 | p3 | p1) & G ((p0 | p1) -> !(p2 | p3)) & G (p2 -> !p3)
     & G ((p2 | p3) -> X (p0 & X (p2 | p3 | p1 | G p0))) & (!p1 U (p1 & X ((p2 | p3) & X G p0)))
     & F (p0 & X (!p0 & (((p2 & F (p1 & F p2)) | (p3 & F (p1 & F p3))) U p0)))'
    """
    c, d = _p(0), _p(1)
    a = [_p(2 * i) for i in range(1, n + 1)]
    b = [_p(2 * i + 1) for i in range(1, n + 1)]
    ab = [f"{x} | {y}" for x, y in zip(a, b, strict=True)]
    parts = [
        c,
        f"G ({c} -> {_not(d)})",
        f"X ({ab[0]} | {d})",
        f"G (({c} | {d}) -> !({' | '.join(ab)}))",
        f"G {_wrap(_and(f'{x} -> {_not(y)}' for x, y in zip(a, b, strict=True)))}",
    ]
    if n > 1:
        parts.append(f"G {_wrap(_and(f'({ab[i]}) -> X ({ab[i + 1]})' for i in range(n - 1)))}")
    parts.append(f"G (({ab[-1]}) -> X ({c} & X ({ab[0]} | {d} | G {c})))")
    parts.append(f"{_not(d)} U ({d} & X (({ab[0]}) & {_x(n, f'G {c}')}))")
    recall = _or(f"{x} & F ({d} & F {x})" for y in zip(a, b, strict=True) for x in y)
    parts.append(f"F ({c} & X ({_not(c)} & ({_wrap(recall)} U {c})))")
    return _and(parts)


def _counter_start(n: int, linear: bool) -> list[str]:
    """``!b & m``, the marker ``m`` every ``n`` steps, and the first ``n`` bits ``0``."""
    b, m = _p(0), _p(1)
    if linear:
        every = m
        for _ in range(n - 1):
            every = f"{_not(m)} & X {_wrap(every)}"
        every = f"G ({m} -> X {_wrap(every)})"
        zeros = _not(b)
        for _ in range(n - 2):
            zeros = f"{_not(b)} & X {_wrap(zeros)}"
        first = [f"X {_wrap(zeros)}"] if n > 1 else []
    else:
        every = f"G ({m} -> {_wrap(_and([*(_x(k, _not(m)) for k in range(1, n)), _x(n, m)]))})"
        first = [_x(k, _not(b)) for k in range(1, n)]
    return [_not(b), m, every, *first]


def _rv_counter(n: int, linear: bool) -> str:
    b, m = _p(0), _p(1)
    nb, nm = _not(b), _not(m)
    parts = _counter_start(n, linear)
    # below the least significant 1 (the bits b & !m) the counter flips to 0, then copies
    copy = f"({nm} & ({b} <-> {_x(n, b)})) U {m}"
    if linear:
        then_one = f"X ({_x(n - 1, b)} & ({copy}))"
        parts.append(f"G (({nb} & {m}) -> {then_one})")
        parts.append(f"G (({b} & {m}) -> X ({_x(n - 1, nb)} & (({b} & {nm} & {_x(n, nb)}) U "
                     f"({m} | ({nb} & {nm} & {then_one})))))")
    else:
        parts.append(f"G (({nb} & {m}) -> ({_x(n, b)} & X ({copy})))")
        parts.append(f"G (({b} & {m}) -> ({_x(n, nb)} & X (({b} & {nm} & {_x(n, nb)}) U "
                     f"({m} | ({nb} & {nm} & {_x(n, b)} & X ({copy}))))))")
    return _and(parts)


def _rv_counter_carry(n: int, linear: bool) -> str:
    b, m, c = _p(0), _p(1), _p(2)
    nb, nm, nc = _not(b), _not(m), _not(c)
    parts = _counter_start(n, linear)
    parts.append(f"G (({nb} & {m}) -> ({nc} & {_x(n, b)}))")
    parts.append(f"G (({b} & {m}) -> ({c} & {_x(n, nb)}))")
    if linear:
        parts.append(f"G (({nc} & X {nm}) -> X ({nc} & ({b} <-> {_x(n, b)})))")
        parts.append(f"G ({c} -> X (({nb} -> ({nc} & {_x(n, b)})) & "
                     f"({b} -> ({c} & {_x(n, nb)}))))")
    else:
        parts.append(f"G (({nc} & X {nm}) -> (X {nc} & (X {b} <-> {_x(n + 1, b)})))")
        parts.append(f"G ({c} -> ((X {nb} -> (X {nc} & {_x(n + 1, b)})) & "
                     f"(X {b} -> (X {c} & {_x(n + 1, nb)}))))")
    return _and(parts)


def rv_counter(n: int) -> str:
    """An ``n``-bit binary counter [RV07] (``genltl --rv-counter``): the bit ``b`` (``p0``)
    holds the counter, least significant bit first, in blocks of ``n`` steps that start where
    the marker ``m`` (``p1``) holds; the first block is ``0``, and each block is the previous
    one plus one: bits below the lowest ``0`` flip to ``0``, that ``0`` flips to ``1``, the
    bits above it are copied (``b <-> X^n b``).

    Examples
    --------
    >>> rv_counter(1)  # doctest: +NORMALIZE_WHITESPACE
    '!p0 & p1 & G (p1 -> X p1) & G ((!p0 & p1) -> (X p0 & X ((!p1 & (p0 <-> X p0)) U p1)))
     & G ((p0 & p1) -> (X !p0 & X ((p0 & !p1 & X !p0) U (p1 | (!p0 & !p1 & X p0
     & X ((!p1 & (p0 <-> X p0)) U p1))))))'
    """
    return _rv_counter(n, linear=False)


def rv_counter_linear(n: int) -> str:
    """:func:`rv_counter` written with nested ``X`` (``genltl --rv-counter-linear``) [RV07].

    Examples
    --------
    >>> rv_counter_linear(2)[:40]
    '!p0 & p1 & G (p1 -> X (!p1 & X p1)) & X '
    """
    return _rv_counter(n, linear=True)


def rv_counter_carry(n: int) -> str:
    """:func:`rv_counter` with an explicit carry bit ``c`` (``p2``) [RV07]
    (``genltl --rv-counter-carry``).

    Examples
    --------
    >>> rv_counter_carry(1)  # doctest: +NORMALIZE_WHITESPACE
    '!p0 & p1 & G (p1 -> X p1) & G ((!p0 & p1) -> (!p2 & X p0)) & G ((p0 & p1) -> (p2 & X !p0))
     & G ((!p2 & X !p1) -> (X !p2 & (X p0 <-> X X p0)))
     & G (p2 -> ((X !p0 -> (X !p2 & X X p0)) & (X p0 -> (X p2 & X X !p0))))'
    """
    return _rv_counter_carry(n, linear=False)


def rv_counter_carry_linear(n: int) -> str:
    """:func:`rv_counter_carry` written with nested ``X`` [RV07]
    (``genltl --rv-counter-carry-linear``).

    Examples
    --------
    >>> rv_counter_carry_linear(1)  # doctest: +NORMALIZE_WHITESPACE
    '!p0 & p1 & G (p1 -> X p1) & G ((!p0 & p1) -> (!p2 & X p0)) & G ((p0 & p1) -> (p2 & X !p0))
     & G ((!p2 & X !p1) -> X (!p2 & (p0 <-> X p0)))
     & G (p2 -> X ((!p0 -> (!p2 & X p0)) & (p0 -> (p2 & X !p0))))'
    """
    return _rv_counter_carry(n, linear=True)


def _arbiter(n: int) -> tuple[str, str, str, str, str]:
    """The parts of the [PPS06] arbiter over requests ``i_k = p(k-1)``, grants
    ``o_k = p(n+k-1)``: initial condition, environment fairness and safety, system fairness
    and safety."""
    req = [_p(k) for k in range(n)]
    grant = [_p(n + k) for k in range(n)]
    init = f"{_wrap(_and(_not(r) for r in req))} -> "
    env_fair = _and(f"G F !({r} & {g})" for r, g in zip(req, grant, strict=True))
    env_safe = _and(f"!({r} <-> {g}) -> ({r} <-> X {r})" for r, g in zip(req, grant, strict=True))
    sys_fair = _and(f"G F ({r} <-> {g})" for r, g in zip(req, grant, strict=True))
    mutex = [_not(f"{x} & {y}") for k, x in enumerate(grant) for y in grant[k + 1:]]
    sys_safe = _and([*mutex, *(f"({r} <-> {g}) -> ({g} <-> X {g})"
                               for r, g in zip(req, grant, strict=True))])
    return init, env_fair, env_safe, sys_fair, sys_safe


def pps_arbiter_standard(n: int) -> str:
    """The arbiter of [PPS06] for ``n`` clients with requests ``p0 .. p(n-1)`` and grants
    ``pn .. p(2n-1)``, standard semantics (``genltl --pps-arbiter-standard``): no request and
    no grant at first, and the environment's assumptions (each request is kept until granted,
    each client infinitely often not both requesting and granted) imply the guarantees (grants
    mutually exclusive and kept while they answer the request, each request infinitely often
    answered).

    Examples
    --------
    >>> pps_arbiter_standard(1)  # doctest: +NORMALIZE_WHITESPACE
    '!p0 -> (!p1 & ((G F !(p0 & p1) & G (!(p0 <-> p1) -> (p0 <-> X p0)))
     -> (G F (p0 <-> p1) & G ((p0 <-> p1) -> (p1 <-> X p1)))))'
    """
    init, env_fair, env_safe, sys_fair, sys_safe = _arbiter(n)
    grants0 = _and(_not(_p(n + k)) for k in range(n))
    env = _and([env_fair, f"G {_wrap(env_safe)}"])
    sys = _and([sys_fair, f"G {_wrap(sys_safe)}"])
    return f"{init}({grants0} & ({_bin(env, '->', sys)}))"


def pps_arbiter_strict(n: int) -> str:
    """The arbiter of :func:`pps_arbiter_standard`, strict semantics [PPS06]
    (``genltl --pps-arbiter-strict``): the system's safety holds at least as long as the
    environment's (``sys_safe W !env_safe``), and the fairness guarantees are required only
    where the environment is fair and safe forever.

    Examples
    --------
    >>> pps_arbiter_strict(1)  # doctest: +NORMALIZE_WHITESPACE
    '!p0 -> (!p1 & (((p0 <-> p1) -> (p1 <-> X p1)) W !(!(p0 <-> p1) -> (p0 <-> X p0)))
     & ((G F !(p0 & p1) & G (!(p0 <-> p1) -> (p0 <-> X p0))) -> G F (p0 <-> p1)))'
    """
    init, env_fair, env_safe, sys_fair, sys_safe = _arbiter(n)
    grants0 = _and(_not(_p(n + k)) for k in range(n))
    weak = f"{_wrap(sys_safe)} W {_not(env_safe)}"
    env = _and([env_fair, f"G {_wrap(env_safe)}"])
    return f"{init}({_and([grants0, weak, _bin(env, '->', sys_fair)])})"


_TABLE: dict[str, Callable[[int], str]] = {
    "and-f": and_f,
    "or-g": or_g,
    "and-fg": and_fg,
    "or-fg": or_fg,
    "and-gf": and_gf,
    "or-gf": or_gf,
    "gh-q": gh_q,
    "gh-r": gh_r,
    "u-left": u_left,
    "u-right": u_right,
    "r-left": r_left,
    "r-right": r_right,
    "gf-implies": gf_implies,
    "gf-equiv": gf_equiv,
    "gf-implies-xn": gf_implies_xn,
    "gf-equiv-xn": gf_equiv_xn,
    "go-theta": go_theta,
    "ccj-alpha": ccj_alpha,
    "ccj-beta": ccj_beta,
    "ccj-beta-prime": ccj_beta_prime,
    "ms-phi-h": ms_phi_h,
    "ms-phi-r": ms_phi_r,
    "ms-phi-s": ms_phi_s,
    "ms-example": _ms_example_diag,
    "fxg-or": fxg_or,
    "gxf-and": gxf_and,
    "tv-f1": tv_f1,
    "tv-f2": tv_f2,
    "tv-g1": tv_g1,
    "tv-g2": tv_g2,
    "tv-uu": tv_uu,
    "sejk-f": _sejk_f_diag,
    "sejk-j": sejk_j,
    "sejk-k": sejk_k,
    "kv-psi": kv_psi,
    "kr-n": kr_n,
    "rv-counter": rv_counter,
    "rv-counter-carry": rv_counter_carry,
    "rv-counter-linear": rv_counter_linear,
    "rv-counter-carry-linear": rv_counter_carry_linear,
    "pps-arbiter-standard": pps_arbiter_standard,
    "pps-arbiter-strict": pps_arbiter_strict,
}

#: Family name (as in ``genltl``, without the leading ``--``) to its generator, which maps
#: ``n >= 1`` to formula text. Read-only.
FAMILIES: Mapping[str, Callable[[int], str]] = MappingProxyType(_TABLE)


def family(name: str, n: int) -> str:
    """The formula of family ``name`` for size ``n`` (``n >= 1``), as iLTL text.

    Raises :class:`toolkit.errors.FormulaError` (an ``IltlError`` and a ``ValueError``) for an
    unknown family or a size below 1.

    Examples
    --------
    >>> family("u-left", 3)
    '(p0 U p1) U p2'
    >>> family("gh-q", 0)
    Traceback (most recent call last):
    ...
    toolkit.errors.FormulaError: family 'gh-q' needs n >= 1, got 0
    """
    gen = _TABLE.get(name)
    if gen is None:
        raise FormulaError(f"unknown formula family {name!r}; known: {', '.join(sorted(_TABLE))}")
    if isinstance(n, bool) or not isinstance(n, int):
        raise FormulaError(f"family {name!r} needs an integer n, got {n!r}")
    if n < 1:
        raise FormulaError(f"family {name!r} needs n >= 1, got {n}")
    return gen(n)
