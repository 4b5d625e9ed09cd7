"""iLTL (LTL over beliefs of a POMDP): formulas, text syntax, labels and reference semantics.

The public API is re-exported here and loaded lazily, so that ``import automata`` is cheap (sympy
and lark are imported on first use of a name that needs them):

* formulas (:mod:`automata.formula`): node classes, :data:`TRUE`, :data:`FALSE`, constructors
  ``X F G U R W M implies iff xor conj disj prop rel``, operators ``& | ^ ~``, :func:`atoms`;
* belief expressions (:mod:`automata.propositions`): :func:`belief` (``b[s]``), :func:`P`
  (``P(S)``), :func:`entropy` (``entropy(b)``);
* text (:mod:`automata.syntax`): :func:`parse`, :func:`to_text`, :func:`to_latex`;
* labels (:mod:`automata.labels`): :func:`labeler` and :class:`Labeler` (the paper's ``L(b)``);
* semantics (:mod:`automata.semantics`): :func:`evaluate` on lasso words;
* transformations (:mod:`automata.transform`): :func:`nnf`, :func:`unroll`, :func:`simplify`,
  :func:`substitute`;
* automata: :func:`translate` (iLTL to :class:`LDBA`, :mod:`automata.translator`),
  :func:`check_ldba`, :func:`to_hoa` / :func:`from_hoa` (:mod:`automata.hoa`),
  :func:`to_dot` / :func:`to_tikz` / :func:`render` (:mod:`automata.draw`) and
  :func:`restrict_to_simplex` (:mod:`automata.simplex`); the automaton analyses (dead and
  universal states, strongly connected components, step tables) are methods of
  :class:`automata.ldba.LDBA`, the language-preserving reductions are
  :mod:`automata.reductions`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_EXPORTS: dict[str, str] = {
    # formula
    "Formula": "formula",
    "Const": "formula",
    "Prop": "formula",
    "Rel": "formula",
    "Not": "formula",
    "And": "formula",
    "Or": "formula",
    "Xor": "formula",
    "Implies": "formula",
    "Equiv": "formula",
    "Next": "formula",
    "Finally": "formula",
    "Globally": "formula",
    "Until": "formula",
    "Release": "formula",
    "WeakUntil": "formula",
    "StrongRelease": "formula",
    "TRUE": "formula",
    "FALSE": "formula",
    "as_formula": "formula",
    "prop": "formula",
    "rel": "formula",
    "X": "formula",
    "F": "formula",
    "G": "formula",
    "U": "formula",
    "R": "formula",
    "W": "formula",
    "M": "formula",
    "implies": "formula",
    "iff": "formula",
    "xor": "formula",
    "conj": "formula",
    "disj": "formula",
    "atoms": "formula",
    "fold": "formula",
    "iter_nodes": "formula",
    "size": "formula",
    # propositions
    "FormulaError": "propositions",
    "belief": "propositions",
    "P": "propositions",
    "entropy": "propositions",
    # syntax
    "parse": "syntax",
    "parse_expression": "syntax",
    "to_text": "syntax",
    "to_latex": "syntax",
    "FormulaSyntaxError": "syntax",
    # labels
    "Labeler": "labels",
    "labeler": "labels",
    "pack_labels": "labels",
    # semantics
    "evaluate": "semantics",
    "evaluate_positions": "semantics",
    # transform
    "nnf": "transform",
    "unroll": "transform",
    "simplify": "transform",
    "substitute": "transform",
    # automata
    "LDBA": "ldba",
    "LDBAError": "ldba",
    "check_ldba": "ldba",
    "translate": "translator",
    "TranslationLimitError": "translator",
    "to_hoa": "hoa",
    "from_hoa": "hoa",
    "to_dot": "draw",
    "to_tikz": "draw",
    "render": "draw",
    "restrict_to_simplex": "simplex",
}

__all__ = [
    "LDBA",
    "LDBAError",
    "TranslationLimitError",
    "check_ldba",
    "from_hoa",
    "render",
    "restrict_to_simplex",
    "to_dot",
    "to_hoa",
    "to_tikz",
    "translate",
    "And",
    "Const",
    "Equiv",
    "F",
    "FALSE",
    "Finally",
    "Formula",
    "FormulaError",
    "FormulaSyntaxError",
    "G",
    "Globally",
    "Implies",
    "Labeler",
    "M",
    "Next",
    "Not",
    "Or",
    "P",
    "Prop",
    "R",
    "Rel",
    "Release",
    "StrongRelease",
    "TRUE",
    "U",
    "Until",
    "W",
    "WeakUntil",
    "X",
    "Xor",
    "as_formula",
    "atoms",
    "belief",
    "conj",
    "disj",
    "entropy",
    "evaluate",
    "evaluate_positions",
    "fold",
    "iff",
    "implies",
    "iter_nodes",
    "labeler",
    "nnf",
    "pack_labels",
    "parse",
    "parse_expression",
    "prop",
    "rel",
    "simplify",
    "size",
    "substitute",
    "to_latex",
    "to_text",
    "unroll",
    "xor",
]

if TYPE_CHECKING:
    from automata.formula import (
        FALSE,
        TRUE,
        And,
        Const,
        Equiv,
        F,
        Finally,
        Formula,
        G,
        Globally,
        Implies,
        M,
        Next,
        Not,
        Or,
        Prop,
        R,
        Rel,
        Release,
        StrongRelease,
        U,
        Until,
        W,
        WeakUntil,
        X,
        Xor,
        as_formula,
        atoms,
        conj,
        disj,
        fold,
        iff,
        implies,
        iter_nodes,
        prop,
        rel,
        size,
        xor,
    )
    from automata.labels import Labeler, labeler, pack_labels
    from automata.propositions import FormulaError, P, belief, entropy
    from automata.semantics import evaluate, evaluate_positions
    from automata.syntax import FormulaSyntaxError, parse, parse_expression, to_latex, to_text
    from automata.transform import nnf, simplify, substitute, unroll


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'automata' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"automata.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
