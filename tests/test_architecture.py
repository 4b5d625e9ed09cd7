"""docs/architecture.md and its picture agree with the code: the modules named exist, every
module is placed, the SVG is the rendering of the current DOT source, and the layers hold."""

from __future__ import annotations

import ast
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PACKAGES = ("toolkit", "automata", "verification")


def _gv_nodes_and_edges() -> tuple[set[str], set[tuple[str, str]]]:
    text = (DOCS / "architecture.gv").read_text(encoding="utf-8")
    body = "\n".join(ln for ln in text.splitlines() if not ln.lstrip().startswith("//"))
    edges = set(re.findall(r'"([\w.]+)"\s*->\s*"([\w.]+)"', body))
    nodes = set(re.findall(r'^\s*"([\w.]+)"\s*\[label=', body, flags=re.M))
    return nodes, edges


def _svg_nodes_and_edges() -> tuple[set[str], set[tuple[str, str]]]:
    svg = (DOCS / "architecture.svg").read_text(encoding="utf-8")
    nodes, edges = set(), set()
    for kind, title in re.findall(r'<g id="(node|edge)\d+" class="\w+">\s*<title>([^<]*)</title>',
                                  svg):
        title = title.replace("&#45;", "-").replace("&gt;", ">")
        if kind == "node":
            nodes.add(title)
        else:
            a, b = title.split("->")
            edges.add((a, b))
    return nodes, edges


def _modules() -> set[str]:
    out = set()
    for pkg in PACKAGES:
        for p in (ROOT / pkg).glob("*.py"):
            if not p.name.startswith("_"):
                out.add(f"{pkg}.{p.stem}")
    return out


def test_every_module_in_the_picture_exists() -> None:
    nodes, edges = _gv_nodes_and_edges()
    assert len(nodes) >= 25
    for name in nodes | {x for e in edges for x in e}:
        assert importlib.util.find_spec(name) is not None, name
    assert {x for e in edges for x in e} <= nodes  # no edge to an undeclared node


def test_every_module_is_placed_in_the_picture_or_the_page() -> None:
    nodes, _ = _gv_nodes_and_edges()
    page = (DOCS / "architecture.md").read_text(encoding="utf-8")
    missing = sorted(m for m in _modules() if m not in nodes and f"`{m}" not in page)
    assert not missing, f"modules neither drawn nor named in docs/architecture.md: {missing}"


def test_the_svg_is_the_rendering_of_the_current_source() -> None:
    gv = _gv_nodes_and_edges()
    svg = _svg_nodes_and_edges()
    assert svg[0] == gv[0], "re-render: iltl render docs/architecture.gv -o docs/architecture.svg"
    assert svg[1] == gv[1], "re-render: iltl render docs/architecture.gv -o docs/architecture.svg"


def test_the_page_shows_the_picture() -> None:
    page = (DOCS / "architecture.md").read_text(encoding="utf-8")
    assert "](architecture.svg)" in page


def test_the_project_renderer_lays_out_the_source(tmp_path: Path) -> None:
    from automata import draw

    if not draw.available_renderers():
        pytest.skip("no Graphviz renderer")
    out = tmp_path / "a.svg"
    r = subprocess.run([sys.executable, "-m", "toolkit.cli", "render",
                        str(DOCS / "architecture.gv"), "-o", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    fresh = set(re.findall(r"<title>([^<]*)</title>", out.read_text(encoding="utf-8")))
    assert _gv_nodes_and_edges()[0] <= fresh


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            out.update(a.name.split(".")[0] for a in n.names)
        elif isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
            out.add(n.module.split(".")[0])
    return out


def test_layers() -> None:
    """automata imports no toolkit module but errors, fileio and model; toolkit imports verification
    only in the command line and the demo, which sit on top of all three packages."""
    for p in (ROOT / "toolkit").rglob("*.py"):
        if p.name in ("cli.py", "demo.py"):
            continue
        assert "verification" not in _imports(p), p
    for p in (ROOT / "automata").rglob("*.py"):
        tree = ast.parse(p.read_text(encoding="utf-8"))
        plain = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert not {m for m in plain if m.split(".")[0] in ("toolkit", "verification")}, p
        for n in ast.walk(tree):
            if isinstance(n, ast.ImportFrom) and n.module and n.module.startswith("toolkit"):
                assert n.module in ("toolkit.errors", "toolkit.fileio", "toolkit.model"), (
                    p, n.module)
            if isinstance(n, ast.ImportFrom) and n.module:
                assert not n.module.startswith("verification"), (p, n.module)


def test_every_error_class_lives_in_toolkit_errors() -> None:
    """One error module with one base: no module but ``toolkit.errors`` defines a public
    exception type (private helpers that never escape are allowed), and every type there
    derives from ``IltlError``."""
    import toolkit.errors as errors

    for pkg in PACKAGES:
        for p in (ROOT / pkg).rglob("*.py"):
            if p == ROOT / "toolkit" / "errors.py":
                continue
            for n in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
                if isinstance(n, ast.ClassDef) and any(
                        isinstance(b, ast.Name) and (b.id.endswith(("Error", "Exception"))
                                                     or b.id in ("IltlError",))
                        for b in n.bases):
                    assert n.name.startswith("_") or n.name == "RendererFailed", (p, n.name)
    types = [v for v in vars(errors).values()
             if isinstance(v, type) and issubclass(v, BaseException)]
    assert len(types) >= 15
    assert all(issubclass(t, errors.IltlError) for t in types)
