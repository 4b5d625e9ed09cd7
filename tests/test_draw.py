"""Diagrams of LDBAs (automata/draw.py): DOT structure, rendering, limits, Jupyter, TikZ."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import pytest

from automata import draw
from automata.ldba import LDBA, Edge, LDBAError, check_ldba, new_manager
from automata.syntax import parse
from automata.translator import translate

PAPER = "F G (P(S1) < 0.1) | F G (P(S2) > 0.8)"
SPECIAL = 'G(P("my #1 & {x}_%") >= 0.5 -> F b)'

needs_renderer = pytest.mark.skipif(
    not draw.available_renderers(), reason="no Graphviz renderer (pygraphviz or dot)"
)


@pytest.fixture(scope="module")
def paper() -> LDBA:
    return translate(parse(PAPER))


@pytest.fixture(scope="module")
def special() -> LDBA:
    return translate(parse(SPECIAL), construction="master")


@pytest.fixture
def no_renderer(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(draw, "_pygraphviz_available", lambda: False)
    monkeypatch.setattr(draw, "_system_dot", lambda: None)


def _edge_lines(dot: str, src: str, dst: str) -> list[str]:
    return [ln.strip() for ln in dot.splitlines() if ln.strip().startswith(f"{src} -> {dst}")]


# -- DOT ---------------------------------------------------------------------------------------


def test_dot_paper_example_structure(paper: LDBA) -> None:
    dot = draw.to_dot(paper)
    assert dot == paper.to_dot()
    states = {m.group(1): m.group(2) for m in re.finditer(r"^\s*(\d+) \[(.*)\]$", dot, re.M)}
    assert set(states) == {"0", "1", "2"}
    assert "doublecircle" not in states["0"]
    assert "shape=doublecircle" in states["1"] and "shape=doublecircle" in states["2"]
    # initial arrow: an invisible point node pointing at the initial state
    assert re.search(r"^\s*init \[.*shape=point.*style=invis", dot, re.M)
    assert "\tinit -> 0\n" in dot
    # epsilon-edges dashed and numbered in epsilon_edges order
    assert paper.epsilon_edges == [(0, 1), (0, 2)]
    for k, (q, t) in enumerate(paper.epsilon_edges, start=1):
        (line,) = [ln for ln in _edge_lines(dot, str(q), str(t)) if "style=dashed" in ln]
        assert f'label="ε{k}"' in line
    # both components as labelled clusters
    assert 'subgraph cluster_initial {' in dot and 'label="initial component"' in dot
    assert 'subgraph cluster_accepting {' in dot and 'label="accepting component"' in dot
    init_block = dot.split("subgraph cluster_initial {")[1].split("}")[0]
    assert re.search(r"^\s*0 \[", init_block, re.M) and not re.search(r"^\s*1 \[", init_block)
    # self-loops labelled with the relations, as quoted plain strings (not HTML-like labels)
    assert 'label="P(S1) < 0.1"' in _edge_lines(dot, "1", "1")[0]
    assert 'label="P(S2) > 0.8"' in _edge_lines(dot, "2", "2")[0]
    assert "label=true" in _edge_lines(dot, "0", "0")[0]
    # the title is an HTML-like label, escaped
    assert "<b>F G (P(S1) &lt; 0.1) | F G (P(S2) &gt; 0.8)</b>" in dot
    # state descriptions as tooltips
    assert 'tooltip="state 1: G(P(S1) < 0.1) ;"' in states["1"]


def test_dot_deterministic_has_no_initial_cluster() -> None:
    dot = draw.to_dot(translate(parse("G F a")))
    assert "cluster_initial" not in dot and "initial component" not in dot
    assert "cluster_accepting" in dot
    assert "style=dashed\n" not in dot.split("}", 1)[1]  # no epsilon-edges


def _parallel_ldba() -> LDBA:
    """Two states; state 0 has two letter edges to 1 (guards a and !a & b) and one to itself."""
    aps = translate(parse("G(a -> F b)")).aps
    bdd = new_manager(2)
    a, b = bdd.var("a0"), bdd.var("a1")
    ldba = LDBA(
        aps=aps,
        initial=0,
        edges=((Edge(a, 1), Edge(~a & b, 1), Edge(~a & ~b, 0)), (Edge(bdd.true, 1),)),
        epsilon=((), ()),
        accepting=frozenset({1}),
        initial_component=frozenset(),
        bdd=bdd,
        name="hand-made",
    )
    check_ldba(ldba)
    return ldba


def test_dot_merges_parallel_edges() -> None:
    dot = draw.to_dot(_parallel_ldba())
    (line,) = _edge_lines(dot, "0", "1")
    assert 'label="a | b"' in line
    assert 'label="!a & !b"' in _edge_lines(dot, "0", "0")[0]


def test_dot_escapes_quotes_and_html(special: LDBA) -> None:
    dot = draw.to_dot(special)
    assert r'label="!(P(\"my #1 & {x}_%\") >= 0.5) | b"' in dot
    assert "P(&quot;my #1 &amp; {x}_%&quot;) &gt;= 0.5 -&gt; F b" in dot  # HTML title
    pygraphviz = pytest.importorskip("pygraphviz")
    graph = pygraphviz.AGraph(string=dot)
    assert graph.get_edge("0", "0").attr["label"] == '!(P("my #1 & {x}_%") >= 0.5) | b'


def test_dot_long_labels_use_indices_with_legend(special: LDBA) -> None:
    dot = draw.to_dot(special, max_label=20)
    assert 'label="!p0 | p1"' in _edge_lines(dot, "0", "0")[0]
    assert "p0</font></td>" in dot and "= P(&quot;my #1 &amp; {x}_%&quot;) &gt;= 0.5" in dot
    # the tooltip keeps the whole guard
    assert r'tooltip="0 → 0: !(P(\"my #1' in _edge_lines(dot, "0", "0")[0]
    assert draw.to_dot(special, ap_names=False).count("p1</font>") == 1
    # a label longer than max_label even with indices is broken at "|" and cut
    tiny = draw.to_dot(special, max_label=5)
    assert r'label="!p0\n| p1"' in _edge_lines(tiny, "0", "0")[0]
    assert 'label="p0 &…"' in _edge_lines(tiny, "0", "1")[0]


# -- rendering ---------------------------------------------------------------------------------

MAGIC = {"svg": b"<svg", "png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF"}


@needs_renderer
@pytest.mark.parametrize("fmt", ["svg", "png", "pdf"])
def test_render_formats(paper: LDBA, tmp_path: Path, fmt: str) -> None:
    path = tmp_path / f"paper.{fmt}"
    paper.render(str(path))
    data = path.read_bytes()
    head = data[:400] if fmt == "svg" else data[: len(MAGIC[fmt])]
    assert MAGIC[fmt] in head
    if fmt == "svg":
        text = data.decode()
        assert "P(S1) &lt; 0.1" in text and "ε2" in text
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files left


def test_render_text_formats_and_suffixes(paper: LDBA, tmp_path: Path, no_renderer: None) -> None:
    draw.render(paper, tmp_path / "a.dot")
    assert (tmp_path / "a.dot").read_text() == paper.to_dot()
    draw.render(paper, tmp_path / "a.tex", max_states=1)  # text formats have no state limit
    assert (tmp_path / "a.tex").read_text() == paper.to_tikz()
    draw.render(paper, tmp_path / "a.txt", format="gv")
    assert (tmp_path / "a.txt").read_text().startswith("digraph")
    with pytest.raises(LDBAError, match="cannot tell the diagram format"):
        draw.render(paper, tmp_path / "a.jpeg")
    with pytest.raises(LDBAError, match="cannot tell the diagram format"):
        draw.render(paper, tmp_path / "noext")


def test_max_states(paper: LDBA, tmp_path: Path) -> None:
    path = tmp_path / "big.svg"
    path.write_text("old")
    with pytest.raises(LDBAError, match=r"3 states, more than max_states=2.*--format dot"):
        draw.render(paper, path, max_states=2)
    assert path.read_text() == "old"  # the existing file is untouched
    with pytest.raises(LDBAError, match="max_states"):
        draw.render_bytes(paper, "png", max_states=2)
    assert draw.render_bytes(paper, "dot", max_states=2).startswith(b"digraph")


def test_timeout(paper: LDBA, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The child process cannot even start Python in a millisecond: the timeout always fires,
    # whether or not pygraphviz is installed.
    monkeypatch.setattr(draw, "_pygraphviz_available", lambda: True)
    path = tmp_path / "slow.svg"
    with pytest.raises(LDBAError, match=r"longer than 0\.001 s.*--format dot"):
        draw.render(paper, path, timeout=0.001)
    assert not path.exists()
    with pytest.raises(LDBAError, match="timeout must be positive"):
        draw.render_bytes(paper, "svg", timeout=0)


def test_no_renderer(paper: LDBA, tmp_path: Path, no_renderer: None) -> None:
    assert draw.available_renderers() == []
    with pytest.raises(LDBAError, match=r"no Graphviz renderer.*pip install pygraphviz"):
        draw.render(paper, tmp_path / "x.png")
    assert draw.svg_or_none(paper) is None
    assert paper._repr_svg_() is None
    assert paper._repr_mimebundle_() == {"text/plain": repr(paper)}


@needs_renderer
def test_jupyter_display(paper: LDBA) -> None:
    svg = paper._repr_svg_()
    assert svg is not None and svg.startswith("<svg") and svg.rstrip().endswith("</svg>")
    bundle = paper._repr_mimebundle_()
    assert bundle["text/plain"].startswith("<LDBA: 3 states")
    assert bundle["image/svg+xml"].startswith("<svg")


@pytest.mark.skipif(os.name != "posix", reason="uses a shell-less script as a fake dot")
def test_system_dot_fallback(
    paper: LDBA, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without pygraphviz, a ``dot`` on PATH is used through graphviz.Source.pipe. The test's
    ``dot`` stands in for Graphviz's (pygraphviz does the work), on this test's PATH only."""
    pytest.importorskip("pygraphviz")
    fake = tmp_path / "bin" / "dot"
    fake.parent.mkdir()
    fake.write_text(
        f"#!{sys.executable}\n"
        "import sys, pygraphviz\n"
        "fmt = [a[2:] for a in sys.argv if a.startswith('-T')][0]\n"
        "src = sys.stdin.buffer.read().decode()\n"
        "sys.stdout.buffer.write(pygraphviz.AGraph(string=src).draw(format=fmt, prog='dot'))\n"
    )
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}{os.pathsep}{os.environ.get('PATH', '')}")
    monkeypatch.setattr(draw, "_pygraphviz_available", lambda: False)
    assert draw.available_renderers() == ["dot"]
    assert draw.render_bytes(paper, "pdf").startswith(b"%PDF")
    # a failing renderer gives a clear error naming it
    fake.write_text("#!/bin/sh\necho 'Error: boom' >&2\nexit 1\n")
    with pytest.raises(LDBAError, match=r"cannot render SVG: dot: .*Install the Python package"):
        draw.render_bytes(paper, "svg")


# -- TikZ --------------------------------------------------------------------------------------


def _code(tex: str) -> str:
    """TeX without comments (an unescaped % to the end of the line)."""
    return "\n".join(re.sub(r"(?<!\\)%.*", "", ln) for ln in tex.splitlines())


def _balanced(tex: str) -> bool:
    depth = 0
    for tok in re.findall(r"\\.|[{}]", tex):
        if tok == "{":
            depth += 1
        elif tok == "}":
            depth -= 1
            if depth < 0:
                return False
    return depth == 0


def test_tikz_paper_example(paper: LDBA) -> None:
    tex = draw.to_tikz(paper)
    assert tex == paper.to_tikz()
    code = _code(tex)
    assert _balanced(code)
    assert r"\begin{tikzpicture}[shorten >=1pt,node distance=2.5cm,on grid,auto]" in code
    assert code.count(r"\begin{tikzpicture}") == code.count(r"\end{tikzpicture}") == 1
    assert r"\node[state, initial] (q0) at (0,0) {$q_{0}$};" in code
    assert r"\node[state, accepting] (q1)" in code and r"\node[state, accepting] (q2)" in code
    assert r"(q0) edge[dashed] node {$\varepsilon_{1}$} (q1)" in code
    assert r"(q0) edge[dashed] node {$\varepsilon_{2}$} (q2)" in code
    assert r"(q1) edge[loop below] node {$P(\text{S1}) < 0.1$} (q1)" in code
    assert r"\node[state, accepting] (q2) at (5,-2.5)" in code
    assert code.rstrip().endswith(r"\end{tikzpicture}")
    # positions: distinct for every state
    pos = re.findall(r"at \(([-\d.]+),([-\d.]+)\)", code)
    assert len(set(pos)) == paper.n_states == 3


def test_tikz_escapes_special_characters(special: LDBA) -> None:
    tex = draw.to_tikz(special)
    code = _code(tex)
    assert _balanced(code)
    for ch in "#%&":
        assert not re.search(rf"(?<!\\){re.escape(ch)}", code), ch
    assert not re.search(r"(?<!\\)_(?!\{\d+\})", code)  # only the subscripts of q_{i}
    assert r"P(\text{my \#1 \& \{x\}\_\%}) \ge 0.5" in code
    assert r"\neg (P(\text{my" in code and r"\lor \text{b}$" in code and r"\land" in code
    # opposite edges bend apart instead of overlapping
    assert "(q0) edge[bend left=15]" in code and "(q1) edge[bend left=15]" in code


def test_tikz_merges_parallel_edges() -> None:
    code = _code(draw.to_tikz(_parallel_ldba()))
    assert _balanced(code)
    assert code.count("(q0) edge") == 2
    assert r"node {$\text{a} \lor \text{b}$} (q1)" in code
    assert r"(q1) edge[loop above] node {$\top$} (q1)" in code  # one row: loops above


def test_tikz_layout_and_legend(special: LDBA) -> None:
    code = _code(draw.to_tikz(special, max_label=20))
    assert _balanced(code)
    # one row per component; the accepting row starts at its shallowest state's depth
    assert r"(q0) at (0,0)" in code and r"(q1) at (2.5,0)" in code
    assert r"(q2) at (2.5,-2.5)" in code and r"(q4) at (7.5,-2.5)" in code
    assert "(q0) edge[loop above]" in code and "(q2) edge[loop below]" in code
    # indices instead of the long AP text, and a legend below the picture
    assert r"node {$\neg p_{0} \lor p_{1}$} (q0)" in code
    assert r"$p_{0}$: $P(\text{my \#1 \& \{x\}\_\%}) \ge 0.5$" in code
    assert "\\node[anchor=north west, align=left] at (-0.5,-4.7)" in code
    assert r"$p_{1}$: $\text{b}$" in draw.to_tikz(special, ap_names=False)
    assert "p_{0}" not in draw.to_tikz(special)


def test_tikz_bends_edges_that_skip_states() -> None:
    aps = translate(parse("G(a -> F b)")).aps
    bdd = new_manager(2)
    a = bdd.var("a0")
    chain = LDBA(
        aps=aps,
        initial=0,
        edges=((Edge(a, 1), Edge(~a, 2)), (Edge(bdd.true, 2),), (Edge(bdd.true, 0),)),
        epsilon=((), (), ()),
        accepting=frozenset({2}),
        initial_component=frozenset(),
        bdd=bdd,
    )
    check_ldba(chain)
    code = _code(draw.to_tikz(chain))
    assert r"(q0) edge node {$\text{a}$} (q1)" in code  # neighbours: straight
    assert r"(q0) edge[bend left=35] node {$\neg \text{a}$} (q2)" in code
    assert "(q2) edge[bend left=35] node {$\\top$} (q0)" in code


def test_tex_fallback_escapes() -> None:
    tex = draw._tex_math(r"a\b^c~d_e#%&${x} <= y >= z")
    assert _balanced(tex)
    assert tex == (
        r"\mathrm{a\backslash b\hat{\ }c\sim d\_e\#\%\&\$\{x\} \leq y \geq z}"
    )
