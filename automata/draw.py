"""Diagrams of LDBAs: Graphviz DOT, rendered SVG/PNG/PDF, and TikZ for papers.

* :func:`to_dot` -- DOT text (made with the :mod:`graphviz` package): accepting states
  double-circled, an initial arrow, dashed epsilon-edges labelled ``ε1, ε2, ...`` in
  :attr:`LDBA.epsilon_edges <automata.ldba.LDBA.epsilon_edges>` order, the initial and the
  accepting component drawn as clusters, parallel letter edges merged into one edge whose guard
  is the disjunction, guards as short Boolean formulas over the atomic propositions.
* :func:`render` / :func:`render_bytes` -- SVG, PNG or PDF. The layout runs in a child Python
  process that is killed after ``timeout`` seconds. The renderer is the Graphviz library that
  the ``pygraphviz`` wheels bundle (so diagrams work after ``pip install iltl`` alone); a system
  ``dot`` executable (through ``graphviz.Source.pipe``) is the fallback where pygraphviz is
  missing or fails.
* :func:`svg_or_none` -- SVG text for Jupyter (``LDBA._repr_svg_``), or None; never raises.
* :func:`to_tikz` -- a ``tikzpicture`` using TikZ's ``automata`` library, placed on a simple
  layered grid so that it compiles without manual placement.
"""

from __future__ import annotations

import html
import importlib.util
import os
import re
import shutil
import signal
import subprocess
import sys
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import graphviz

from automata.ldba import LDBA, LDBAError
from automata.syntax import to_latex, to_text
from toolkit.errors import IltlError
from toolkit.fileio import atomic_write_bytes

__all__ = [
    "FORMATS",
    "available_renderers",
    "render",
    "render_bytes",
    "svg_or_none",
    "to_dot",
    "to_tikz",
]

#: Output formats of :func:`render`, by name or file suffix (aliases map to the canonical name).
FORMATS: dict[str, str] = {
    "svg": "svg",
    "png": "png",
    "pdf": "pdf",
    "dot": "dot",
    "gv": "dot",
    "tex": "tex",
    "tikz": "tex",
}

_FONT = "Helvetica,Arial,sans-serif"
_PNG_DPI = 144

_HOW_TO_RENDER = (
    "Install the Python package pygraphviz (`pip install pygraphviz`; its wheels bundle "
    "Graphviz) or a Graphviz `dot` executable (https://graphviz.org/download/), or write DOT "
    "text instead (`--format dot`, LDBA.to_dot()) and lay it out elsewhere"
)


# -- guards as formulas ---------------------------------------------------------------------------

_PLACEHOLDER = re.compile(r"\x00(\d+)\x00")
_TOKEN = re.compile(r"\x00\d+\x00|[&|!()]")


def _is_simple(name: str) -> bool:
    """Whether an AP text reads as one token (no spaces or operators: no parentheses needed)."""
    return not any(ch.isspace() or ch in "<>=&|!~" for ch in name)


def _guard_tokens(ldba: LDBA, guard: Any) -> list[str]:
    """The guard as tokens: ``"\\x00i\\x00"`` for AP ``i``, ``&``, ``|``, ``!``, ``(``, ``)``,
    or the single token ``"true"`` / ``"false"``.

    The text comes from :meth:`LDBA.guard_text` with placeholder names, so that AP texts that
    themselves contain operators or spaces (``P(S1) < 0.1``) cannot be confused with the
    structure of the guard.
    """
    raw = ldba.guard_text(guard, [f"\x00{i}\x00" for i in range(ldba.n_aps)])
    tokens = _TOKEN.findall(raw)
    if not any(_PLACEHOLDER.fullmatch(t) for t in tokens):  # a constant: "t" or "f"
        return ["false"] if guard == ldba.bdd.false else ["true"]
    return tokens


def _disjuncts(tokens: list[str]) -> list[list[str]]:
    """Split a token list at its top-level ``|``."""
    out: list[list[str]] = [[]]
    depth = 0
    for tok in tokens:
        if tok == "(":
            depth += 1
        elif tok == ")":
            depth -= 1
        if tok == "|" and depth == 0:
            out.append([])
        else:
            out[-1].append(tok)
    return out


def _join_tokens(
    tokens: list[str],
    names: Sequence[str],
    *,
    and_: str,
    or_: str,
    not_: str,
    true: str,
    false: str,
    simple: Sequence[bool] | None = None,
) -> str:
    """Rebuild a formula from tokens with the given operator spellings and AP names.

    An AP whose name is not ``simple`` (default: judged from ``names``) is parenthesized
    unless it is the whole guard.
    """
    if tokens == ["true"]:
        return true
    if tokens == ["false"]:
        return false
    single = len(tokens) == 1
    out: list[str] = []
    for tok in tokens:
        m = _PLACEHOLDER.fullmatch(tok)
        if m:
            i = int(m.group(1))
            plain = simple[i] if simple is not None else _is_simple(names[i])
            out.append(names[i] if single or plain else f"({names[i]})")
        elif tok == "&":
            out.append(and_)
        elif tok == "|":
            out.append(or_)
        elif tok == "!":
            out.append(not_)
        else:
            out.append(tok)
    return "".join(out)


def _plain(tokens: list[str], names: Sequence[str]) -> str:
    return _join_tokens(
        tokens, names, and_=" & ", or_=" | ", not_="!", true="true", false="false"
    )


def _wrap_disjuncts(tokens: list[str], names: Sequence[str], max_label: int) -> list[str]:
    """Label lines of at most ``max_label`` characters: disjuncts packed greedily, a line
    that is still too long cut with an ellipsis."""
    parts = [_plain(d, names) for d in _disjuncts(tokens)]
    lines: list[str] = []
    for part in parts:
        if lines and len(lines[-1]) + 3 + len(part) <= max_label:
            lines[-1] += " | " + part
        else:
            lines.append(part if not lines else "| " + part)
    return [ln if len(ln) <= max_label else ln[: max(max_label - 1, 1)] + "…" for ln in lines]


def _ap_texts(ldba: LDBA) -> list[str]:
    return [to_text(ap) for ap in ldba.aps]


# -- DOT --------------------------------------------------------------------------------------


def _merged_edges(ldba: LDBA, q: int) -> list[tuple[int, Any]]:
    """Letter edges of ``q``, one per target (guard: the OR of the parallel guards), in order
    of first appearance; false guards dropped."""
    merged: dict[int, Any] = {}
    for e in ldba.edges[q]:
        merged[e.target] = merged[e.target] | e.guard if e.target in merged else e.guard
    return [(t, g) for t, g in merged.items() if g != ldba.bdd.false]


def _dot_text(lines: Sequence[str]) -> graphviz.quoting.NoHtml:
    """A plain (not HTML-like) DOT label or tooltip: backslashes escaped, lines centred."""
    return graphviz.nohtml("\\n".join(graphviz.escape(ln) for ln in lines))


def _html(text: str) -> str:
    """Text for a Graphviz HTML-like label."""
    return html.escape(text, quote=False).replace('"', "&quot;")


def _shorten(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[: max(limit - 1, 1)] + "…"


def to_dot(ldba: LDBA, *, ap_names: bool = True, max_label: int = 60) -> str:
    """Graphviz DOT text of ``ldba``.

    Guards are Boolean formulas (``&``, ``|``, ``!``, ``true``) over the AP texts (``P(S1) <
    0.1``). When ``ap_names`` is false, or when some guard label would be longer than
    ``max_label`` characters, the diagram names the APs ``p0, p1, ...`` instead and the title
    carries a legend; a label that is still too long is broken at its disjunctions and, if
    need be, cut (its tooltip keeps the whole guard). States are labelled by their index; the
    tooltip shows the state's description (a formula, from the translator).
    """
    if max_label < 1:
        raise LDBAError(f"max_label must be positive, got {max_label}")
    full_names = _ap_texts(ldba)
    short_names = [f"p{i}" for i in range(ldba.n_aps)]
    edges = [
        [(t, _guard_tokens(ldba, g)) for t, g in _merged_edges(ldba, q)]
        for q in range(ldba.n_states)
    ]
    names = full_names
    if not ap_names or any(
        len(_plain(tok, full_names)) > max_label for es in edges for _, tok in es
    ):
        names = short_names
    legend = names is short_names and ldba.n_aps > 0

    g = graphviz.Digraph(
        "ldba",
        graph_attr={"rankdir": "LR", "fontname": _FONT, "labelloc": "t", "nodesep": "0.4"},
        node_attr={"shape": "circle", "fontname": _FONT, "fontsize": "12"},
        edge_attr={"fontname": _FONT, "fontsize": "11", "arrowsize": "0.7"},
    )
    _dot_title(g, ldba, full_names if legend else [], max_label)
    _dot_states(g, ldba)
    for q, es in enumerate(edges):
        for t, tok in es:
            whole = _plain(tok, names)
            lines = [whole] if len(whole) <= max_label else _wrap_disjuncts(tok, names, max_label)
            tip = f"{q} → {t}: {_plain(tok, full_names)}"
            g.edge(str(q), str(t), label=_dot_text(lines), tooltip=_dot_text([tip]))
    for k, (q, t) in enumerate(ldba.epsilon_edges, start=1):
        g.edge(
            str(q), str(t), label=f"ε{k}", style="dashed",
            tooltip=_dot_text([f"epsilon-jump ε{k}: {q} → {t}"]),
        )
    return g.source


def _dot_title(g: graphviz.Digraph, ldba: LDBA, legend: Sequence[str], max_label: int) -> None:
    """The diagram's title: the automaton's name, then ``p{i} = legend[i]`` rows."""
    title_rows: list[str] = []
    if ldba.name:
        title_rows.append(
            f'<tr><td colspan="2"><b>{_html(_shorten(ldba.name, 2 * max(max_label, 40)))}'
            "</b></td></tr>"
        )
    for i, text in enumerate(legend):
        title_rows.append(
            f'<tr><td align="right"><font point-size="11">p{i}</font></td>'
            f'<td align="left"><font point-size="11">= '
            f"{_html(_shorten(text, 2 * max(max_label, 40)))}</font></td></tr>"
        )
    if title_rows:
        g.attr(
            label='<<table border="0" cellborder="0" cellspacing="1">'
            + "".join(title_rows)
            + "</table>>"
        )


def _dot_states(g: graphviz.Digraph, ldba: LDBA) -> None:
    """The states, in one cluster per component, and the arrow into the initial state."""
    g.node("init", label="", shape="point", style="invis", width="0", height="0")
    components = (
        ("cluster_initial", "initial component", sorted(ldba.initial_component)),
        ("cluster_accepting", "accepting component", sorted(ldba.accepting_component)),
    )
    for cluster, label, states in components:
        if not states:
            continue
        with g.subgraph(name=cluster) as sub:
            sub.attr(
                label=label, style="rounded,dashed", color="gray55", fontcolor="gray35",
                fontsize="11",
            )
            for q in states:
                attrs = {"shape": "doublecircle"} if q in ldba.accepting else {}
                desc = ldba.state_names[q] if ldba.state_names else ""
                tip = f"state {q}" + (f": {desc}" if desc else "")
                sub.node(str(q), label=str(q), tooltip=_dot_text([tip]), **attrs)
    g.edge("init", str(ldba.initial))


# -- rendering --------------------------------------------------------------------------------

# The child process: DOT on stdin, the rendered bytes on stdout. ``-P`` (no current directory
# on sys.path) so that a stray ``graphviz.py`` in the working directory cannot shadow a package.
_CHILD = """\
import sys
backend, fmt = sys.argv[1], sys.argv[2]
src = sys.stdin.buffer.read().decode("utf-8")
if backend == "pygraphviz":
    import pygraphviz
    data = pygraphviz.AGraph(string=src).draw(format=fmt, prog="dot")
else:
    import graphviz
    data = graphviz.Source(src).pipe(format=fmt, engine="dot")
sys.stdout.buffer.write(data)
"""


def _pygraphviz_available() -> bool:
    try:
        return importlib.util.find_spec("pygraphviz") is not None
    except (ImportError, ValueError):
        return False


def _system_dot() -> str | None:
    return shutil.which("dot")


def available_renderers() -> list[str]:
    """The renderers :func:`render` would try, in order: ``"pygraphviz"`` (the Graphviz library
    bundled with the pygraphviz wheels) and/or ``"dot"`` (a Graphviz executable on PATH)."""
    out = []
    if _pygraphviz_available():
        out.append("pygraphviz")
    if _system_dot() is not None:
        out.append("dot")
    return out


class RendererFailed(Exception):
    """The renderer child process failed (it could not start, or Graphviz reported an error)."""


def _kill(proc: subprocess.Popen[bytes]) -> None:
    """Kill the child and everything it started (a ``dot`` it spawned included)."""
    try:
        if os.name == "posix":
            os.killpg(proc.pid, signal.SIGKILL)
        else:
            proc.kill()
    except (ProcessLookupError, PermissionError):
        pass


def run_renderer(backend: str, dot: str, fmt: str, timeout: float) -> bytes:
    """Lay out and render ``dot`` in a child process; raise TimeoutError after ``timeout``."""
    if not sys.executable:
        raise RendererFailed("no Python executable to run the renderer in (sys.executable)")
    try:
        proc = subprocess.Popen(
            [sys.executable, "-P", "-c", _CHILD, backend, fmt],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            start_new_session=os.name == "posix",
        )
    except OSError as e:
        raise RendererFailed(f"cannot start the renderer: {e}") from None
    try:
        out, err = proc.communicate(dot.encode("utf-8"), timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill(proc)
        proc.communicate()
        raise TimeoutError from None
    except BaseException:
        _kill(proc)
        proc.wait()
        raise
    if proc.returncode != 0 or not out:
        lines = [
            ln for ln in err.decode("utf-8", "replace").splitlines()
            if ln.strip() and "Fontconfig" not in ln
        ]
        raise RendererFailed(lines[-1] if lines else f"exit status {proc.returncode}")
    return out


def _format_of(path: str | os.PathLike[str], format: str | None) -> str:
    name = format if format is not None else Path(path).suffix.lstrip(".")
    fmt = FORMATS.get(name.lower())
    if fmt is None:
        known = ", ".join(sorted(FORMATS))
        what = f"format {format!r}" if format is not None else f"file suffix of {str(path)!r}"
        raise LDBAError(f"cannot tell the diagram format from the {what}; use one of {known}")
    return fmt


def render_bytes(
    ldba: LDBA,
    format: str = "svg",
    *,
    timeout: float = 10.0,
    max_states: int = 200,
    ap_names: bool = True,
    max_label: int = 60,
) -> bytes:
    """The diagram of ``ldba`` as bytes in ``format`` (``svg``, ``png``, ``pdf``, or the text
    formats ``dot`` and ``tex``).

    Raises :class:`~automata.ldba.LDBAError` when the automaton has more than ``max_states``
    states, when the layout takes longer than ``timeout`` seconds, or when no renderer works.
    """
    fmt = FORMATS.get(format.lower())
    if fmt is None:
        raise LDBAError(f"unknown diagram format {format!r}; use one of {', '.join(FORMATS)}")
    if fmt == "dot":
        return to_dot(ldba, ap_names=ap_names, max_label=max_label).encode("utf-8")
    if fmt == "tex":
        return to_tikz(ldba, ap_names=ap_names, max_label=max_label).encode("utf-8")
    if ldba.n_states > max_states:
        raise LDBAError(
            f"the automaton has {ldba.n_states} states, more than max_states={max_states}: "
            "too large to lay out as a readable diagram. Write DOT text instead "
            "(`--format dot`, LDBA.to_dot()) or raise max_states"
        )
    dot = to_dot(ldba, ap_names=ap_names, max_label=max_label)
    return render_source(dot, fmt, timeout=timeout,
                         what=f"the {ldba.n_states}-state automaton")


def render_source(dot: str, format: str = "svg", *, timeout: float = 10.0,
                  what: str = "the graph", error: type[IltlError] = LDBAError) -> bytes:
    """Lay out and render Graphviz ``dot`` text as ``svg``, ``png`` or ``pdf`` bytes, trying
    :func:`available_renderers` in turn, each in a child process stopped after ``timeout``.

    The one rendering path of the project: LDBA diagrams, belief graphs
    (:mod:`verification.graph`) and ``iltl render FILE.gv`` all use it. Failures raise
    ``error`` with one line that names ``what`` was being drawn.

    Examples
    --------
    >>> svg = render_source("digraph { a -> b }")
    >>> svg.lstrip().startswith((b"<?xml", b"<svg")), b"</svg>" in svg
    (True, True)
    """
    fmt = FORMATS.get(str(format).lower())
    if fmt not in ("svg", "png", "pdf"):
        raise error(f"cannot lay out {what} as {format!r}; use svg, png or pdf")
    if not timeout > 0:
        raise error(f"timeout must be positive, got {timeout}")
    renderers = available_renderers()
    if not renderers:
        raise error(
            f"cannot render {fmt.upper()}: no Graphviz renderer is available. {_HOW_TO_RENDER}"
        )
    if fmt == "png":
        # 1.5x Graphviz's default 96 dpi: sharp enough for documents and slides.
        dot = (dot.replace("\tgraph [", f"\tgraph [dpi={_PNG_DPI} ", 1) if "\tgraph [" in dot
               else re.sub(r"\{", f"{{ graph [dpi={_PNG_DPI}]; ", dot, count=1))
    failures = []
    for backend in renderers:
        try:
            return run_renderer(backend, dot, fmt, timeout)
        except TimeoutError:
            raise error(
                f"rendering {what} as {fmt.upper()} took longer than {timeout:g} s and was "
                "stopped; write DOT text instead (`--format dot`, to_dot()) or allow a larger "
                "timeout"
            ) from None
        except RendererFailed as e:
            failures.append(f"{backend}: {e}")
    raise error(f"cannot render {fmt.upper()}: {'; '.join(failures)}. {_HOW_TO_RENDER}")


def render(
    ldba: LDBA,
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    timeout: float = 10.0,
    max_states: int = 200,
    ap_names: bool = True,
    max_label: int = 60,
) -> None:
    """Write the diagram of ``ldba`` to ``path``, atomically (a reader never sees half a file).

    ``format`` defaults to the file suffix: ``.svg``, ``.png``, ``.pdf`` (laid out by
    Graphviz, see :func:`render_bytes` for the limits), ``.dot``/``.gv`` (DOT text) or
    ``.tex``/``.tikz`` (:func:`to_tikz`).
    """
    fmt = _format_of(path, format)
    data = render_bytes(
        ldba, fmt, timeout=timeout, max_states=max_states, ap_names=ap_names,
        max_label=max_label,
    )
    atomic_write_bytes(path, data)


def svg_or_none(ldba: LDBA) -> str | None:
    """SVG text of the diagram for Jupyter (from ``<svg``, without the XML prolog), or None
    when it cannot be rendered (no renderer, too large, too slow). Never raises."""
    try:
        text = render_bytes(ldba, "svg").decode("utf-8")
    except Exception:
        return None
    start = text.find("<svg")
    return text[start:] if start >= 0 else None


# -- TikZ -------------------------------------------------------------------------------------

_TEX_SPECIAL = re.compile(r"<=|>=|[\\{}_#%&$^~]")
_TEX_MAP = {
    "<=": r"\leq",
    ">=": r"\geq",
    "\\": r"\backslash ",
    "{": r"\{",
    "}": r"\}",
    "_": r"\_",
    "#": r"\#",
    "%": r"\%",
    "&": r"\&",
    "$": r"\$",
    "^": r"\hat{\ }",
    "~": r"\sim ",
}


def _tex_math(name: str) -> str:
    """An AP text for math mode: upright, LaTeX's special characters escaped (the fallback
    where :func:`automata.to_latex` cannot print an AP)."""
    body = _TEX_SPECIAL.sub(lambda m: _TEX_MAP[m.group(0)], name)
    return r"\mathrm{" + body + "}"


def _tex_comment(text: str) -> str:
    """Text that is safe inside a ``%`` comment (no line breaks, no ``^^`` notation)."""
    return "".join(ch if ch.isprintable() else " " for ch in text).replace("^^", "^ ^")


def _tex_ap(ap: Any) -> str:
    """An AP in math mode: the project's LaTeX form of formulas (``P(\\text{S1}) < 0.1``)."""
    try:
        return to_latex(ap)
    except Exception:
        return _tex_math(to_text(ap))


def _tex_guard(ldba: LDBA, guard: Any, names: Sequence[str], simple: Sequence[bool]) -> str:
    return _join_tokens(
        _guard_tokens(ldba, guard),
        names,
        and_=r" \land ",
        or_=r" \lor ",
        not_=r"\neg ",
        true=r"\top",
        false=r"\bot",
        simple=simple,
    )


def _layers(ldba: LDBA) -> list[int]:
    """BFS depth of every state from the initial state over letter and epsilon edges
    (unreachable states one layer beyond the deepest)."""
    depth = [-1] * ldba.n_states
    depth[ldba.initial] = 0
    todo = deque([ldba.initial])
    while todo:
        q = todo.popleft()
        for t in [e.target for e in ldba.edges[q]] + list(ldba.epsilon[q]):
            if depth[t] < 0:
                depth[t] = depth[q] + 1
                todo.append(t)
    deepest = max(depth, default=0)
    return [d if d >= 0 else deepest + 1 for d in depth]


def _tikz_layout(ldba: LDBA) -> tuple[dict[int, tuple[int, int]], int]:
    """Grid cells ``(column, row)`` of the states and the number of rows.

    Each component is one row (initial component on top); within a row the states are in
    order of BFS depth from the initial state (ties by index), and the accepting row starts at
    the column of its shallowest state so that epsilon-jumps point down and to the right.
    """
    depth = _layers(ldba)
    rows = [
        sorted(c, key=lambda q: (depth[q], q))
        for c in (ldba.initial_component, ldba.accepting_component)
        if c
    ]
    cell: dict[int, tuple[int, int]] = {}
    for r, states in enumerate(rows):
        first = 0 if r == 0 else depth[states[0]]
        for i, q in enumerate(states):
            cell[q] = (first + i, r)
    return cell, len(rows)


def to_tikz(ldba: LDBA, *, ap_names: bool = True, max_label: int = 60) -> str:
    """A ``tikzpicture`` of ``ldba`` for papers (TikZ libraries ``automata`` and
    ``positioning``).

    States sit on a grid, one row per component (initial component on top, accepting
    component below), in order of BFS depth from the initial state; edges between states
    of a row that are not neighbours bend around the states between them. Guards are in
    math mode (``\\land``, ``\\lor``, ``\\neg``, ``\\top``) with the AP texts upright and
    LaTeX's special characters escaped; when ``ap_names`` is false or a guard would be longer
    than ``max_label`` characters, the APs are named ``p_0, p_1, ...`` and a legend sits
    below the picture. Epsilon-edges are dashed and labelled ``$\\varepsilon_1$``,
    ``$\\varepsilon_2$``, ... in :attr:`LDBA.epsilon_edges` order.
    """
    full_names = _ap_texts(ldba)
    edges = [_merged_edges(ldba, q) for q in range(ldba.n_states)]
    legend = not ap_names or any(
        len(_plain(_guard_tokens(ldba, g), full_names)) > max_label for es in edges for _, g in es
    )
    if legend:
        names = [f"p_{{{i}}}" for i in range(ldba.n_aps)]
    else:
        names = [_tex_ap(ap) for ap in ldba.aps]
    simple = [_is_simple(n) for n in (names if legend else full_names)]

    cell, n_rows = _tikz_layout(ldba)
    dx, dy = 2.5, 2.5
    lines = [
        "% Needs \\usepackage{amsmath,tikz} and \\usetikzlibrary{automata,positioning}.",
    ]
    if ldba.name:
        lines.append(f"% LDBA of {_tex_comment(ldba.name)}")
    lines.append(r"\begin{tikzpicture}[shorten >=1pt,node distance=2.5cm,on grid,auto]")
    for q in range(ldba.n_states):
        styles = ["state"]
        if q == ldba.initial:
            styles.append("initial")
        if q in ldba.accepting:
            styles.append("accepting")
        col, row = cell[q]
        desc = f"  % {_tex_comment(ldba.state_names[q])}" if ldba.state_names else ""
        lines.append(
            f"  \\node[{', '.join(styles)}] (q{q}) at ({col * dx:g},{-row * dy:g}) "
            f"{{$q_{{{q}}}$}};{desc}"
        )
    pairs = {(q, t) for q in range(ldba.n_states) for t, _ in edges[q]}

    def bend(q: int, t: int) -> str:
        (cq, rq), (ct, rt) = cell[q], cell[t]
        if rq == rt and abs(cq - ct) > 1:
            return f"bend left={min(15 + 10 * abs(cq - ct), 60)}"
        return "bend left=15" if (t, q) in pairs else ""

    lines.append(r"  \path[->]")
    for q in range(ldba.n_states):
        for t, guard in edges[q]:
            if t == q:
                opt = "loop above" if cell[q][1] == 0 else "loop below"
            else:
                opt = bend(q, t)
            opts = f"[{opt}]" if opt else ""
            label = _tex_guard(ldba, guard, names, simple)
            lines.append(f"    (q{q}) edge{opts} node {{${label}$}} (q{t})")
    for k, (q, t) in enumerate(ldba.epsilon_edges, start=1):
        opt = ", ".join(filter(None, ["dashed", bend(q, t)]))
        lines.append(f"    (q{q}) edge[{opt}] node {{$\\varepsilon_{{{k}}}$}} (q{t})")
    lines.append("  ;")
    if legend and ldba.n_aps:
        rows = r" \\ ".join(
            f"${names[i]}$: ${_tex_ap(ap)}$" for i, ap in enumerate(ldba.aps)
        )
        lines.append(
            f"  \\node[anchor=north west, align=left] at (-0.5,{-(n_rows - 1) * dy - 2.2:g}) "
            f"{{{rows}}};"
        )
    lines.append(r"\end{tikzpicture}")
    return "\n".join(lines) + "\n"
