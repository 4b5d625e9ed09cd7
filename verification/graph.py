"""Export and draw an explored belief graph (:class:`~verification.exact.BeliefGraph`).

* :func:`to_dot` -- Graphviz DOT text (made with the :mod:`graphviz` package). Nodes in an
  accepting bottom SCC (a chain) or accepting maximal end component (an MDP) are filled green,
  frontier nodes are dashed, nodes with an accepting automaton state have a double border,
  the rejecting node (``q = -1``) is grey; the initial node has an arrow. Node labels show
  the node number, the automaton state and the most likely states of the belief; edge labels
  the action, the observation and the probability.
* :func:`to_graphml` -- GraphML through :mod:`networkx` (every attribute of
  :meth:`BeliefGraph.to_networkx`, plus ``accepting_component``), written atomically.
* :func:`render` -- SVG, PNG or PDF of a small graph, laid out by the same Graphviz renderers
  as LDBA diagrams (:mod:`automata.draw`: pygraphviz's bundled Graphviz, or a ``dot``
  executable), in a child process with a timeout. Larger graphs raise an error that suggests
  DOT or GraphML instead.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import graphviz
import numpy as np

from toolkit.fileio import atomic_write_bytes, atomic_write_text
from toolkit.product import SINK
from verification.exact import ACCEPT, BeliefGraph, VerificationError

__all__ = ["render", "render_bytes", "to_dot", "to_graphml"]

_FONT = "Helvetica,Arial,sans-serif"
_FORMATS = {"svg": "svg", "png": "png", "pdf": "pdf", "dot": "dot", "gv": "dot"}


def _check(graph: Any) -> BeliefGraph:
    if not isinstance(graph, BeliefGraph):
        raise VerificationError(f"expected a BeliefGraph (verification.exact.explore), got "
                                f"{type(graph).__name__}")
    return graph


def _belief_text(graph: BeliefGraph, i: int, top: int) -> str:
    """The ``top`` most likely states of node ``i``'s belief, ``name: p`` per line."""
    lo, hi = graph.beliefs.indptr[i], graph.beliefs.indptr[i + 1]
    idx = graph.beliefs.indices[lo:hi]
    val = graph.beliefs.data[lo:hi]
    order = np.argsort(-val, kind="stable")[:top]
    names = graph.product.model.states
    lines = [f"{names[int(idx[k])]}: {val[k]:.3g}" for k in order]
    if idx.size > top:
        lines.append(f"(+{idx.size - top} states)")
    return "\n".join(lines)


def to_dot(graph: BeliefGraph, *, top_states: int = 3, edge_labels: bool = True) -> str:
    """DOT text of ``graph`` (styling in the module docstring).

    ``top_states`` belief entries are shown per node; ``edge_labels=False`` leaves the edges
    unlabelled (useful for larger graphs).
    """
    g = _check(graph)
    highlight = g.accepting_components("reject")
    model = g.product.model
    dot = graphviz.Digraph("belief_graph")
    dot.attr("graph", rankdir="LR", fontname=_FONT)
    dot.attr("node", shape="box", style="rounded", fontname=_FONT, fontsize="10")
    dot.attr("edge", fontname=_FONT, fontsize="9")
    dot.node("init", label="", shape="point", width="0.05")
    for i in range(g.n_nodes):
        q = int(g.automaton_states[i])
        styles = ["rounded"]
        attrs: dict[str, str] = {}
        if q == SINK:
            label = f"{i}: rejecting (no accepting run)"
            styles.append("filled")
            attrs["fillcolor"] = "#dddddd"
        elif q == ACCEPT:
            label = f"{i}: accepting (every run)"
        else:
            mem = g.memories[i]
            head = f"{i}: q={q}" + ("" if mem is None else f", m={_memory_label(mem)}")
            label = head + "\n" + _belief_text(g, i, top_states)
        if highlight[i]:
            styles.append("filled")
            attrs["fillcolor"] = "#c8f0c8"
        if g.frontier[i]:
            styles.append("dashed")
            label += "\n(frontier)"
        if g.accepting[i]:
            attrs["peripheries"] = "2"
        dot.node(str(i), label=label, style=",".join(styles), **attrs)
    dot.edge("init", "0")
    for k in range(g.n_edges):
        attrs = {}
        if edge_labels:
            o = int(g.observation[k])
            act = g.product.action_name(int(g.action[k]))
            text = act if o < 0 else f"{act} / {model.observations[o]}"
            attrs["label"] = f"{text}\n{float(g.prob[k]):.3g}"
        if g.product.is_epsilon(int(g.action[k])):
            attrs["style"] = "dashed"
        dot.edge(str(int(g.src[k])), str(int(g.dst[k])), **attrs)
    return dot.source


def to_graphml(graph: BeliefGraph, path: str | os.PathLike[str]) -> None:
    """Write ``graph`` as GraphML (through networkx) to ``path``, atomically."""
    import networkx as nx

    g = _check(graph)
    G = g.to_networkx()
    highlight = g.accepting_components("reject")
    for i in range(g.n_nodes):
        G.nodes[i]["accepting_component"] = bool(highlight[i])
    text = "\n".join(nx.generate_graphml(G, prettyprint=True)) + "\n"
    atomic_write_text(Path(path), text)


def render_bytes(graph: BeliefGraph, format: str = "svg", *, max_nodes: int = 200,
                 timeout: float = 10.0, top_states: int = 3) -> bytes:
    """The diagram of ``graph`` as bytes: ``svg``, ``png`` or ``pdf`` (laid out by Graphviz),
    or ``dot`` (the text of :func:`to_dot`).

    Raises :class:`~verification.exact.VerificationError` when the graph has more than
    ``max_nodes`` nodes, when the layout takes longer than ``timeout`` seconds, or when no
    renderer works.
    """
    from automata import draw

    g = _check(graph)
    fmt = _FORMATS.get(str(format).lower())
    if fmt is None:
        raise VerificationError(f"unknown diagram format {format!r}; use one of "
                                f"{', '.join(sorted(_FORMATS))}")
    if fmt == "dot":
        return to_dot(g, top_states=top_states).encode("utf-8")
    if g.n_nodes > max_nodes:
        raise VerificationError(
            f"the belief graph has {g.n_nodes} nodes, more than max_nodes={max_nodes}: too "
            "large to lay out as a readable diagram. Write DOT (verification.graph.to_dot) or "
            "GraphML (to_graphml) instead and open it in a graph viewer, or raise max_nodes")
    return draw.render_source(to_dot(g, top_states=top_states), fmt, timeout=timeout,
                              what=f"the {g.n_nodes}-node belief graph",
                              error=VerificationError)


def render(graph: BeliefGraph, path: str | os.PathLike[str], *, format: str | None = None,
           max_nodes: int = 200, timeout: float = 10.0, top_states: int = 3) -> None:
    """Write the diagram of ``graph`` to ``path`` atomically; ``format`` defaults to the file
    suffix (``.svg``, ``.png``, ``.pdf``, ``.dot``/``.gv``)."""
    name = format if format is not None else Path(path).suffix.lstrip(".")
    if name.lower() not in _FORMATS:
        raise VerificationError(f"cannot tell the diagram format from {str(path)!r}; use one of "
                                f"{', '.join(sorted(_FORMATS))}")
    data = render_bytes(graph, name, max_nodes=max_nodes, timeout=timeout,
                        top_states=top_states)
    atomic_write_bytes(path, data)


def _memory_label(mem: object) -> str:
    # controllers may keep bulky memory (the learner's holds a tracked belief): show it short
    import zlib

    text = repr(mem)
    return text if len(text) <= 24 else f"#{zlib.crc32(text.encode()):08x}"
