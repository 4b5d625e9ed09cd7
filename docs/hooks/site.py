"""MkDocs hooks of the documentation site (``hooks:`` in mkdocs.yml).

- The ``Notebooks`` section of the navigation lists the executed notebooks found in
  ``docs/notebooks/`` (written by ``notebooks/build.py``); the build fails without any.
- The site must render offline: notebook pages lose nbconvert's MathJax and Mermaid loaders
  (CDN URLs), LaTeX outputs (a formula's ``_repr_latex_``) are shown as their LaTeX source in
  a code block instead of being typeset, and any page that still loads a script, style sheet
  or font from the network fails the build.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from mkdocs.exceptions import PluginError

NOTEBOOKS = "Notebooks"

# nbconvert's loaders: <script src="https://.../mathjax/..."> </script> and the Mermaid module.
_MATHJAX = re.compile(r'<script[^>]*\ssrc="https?://[^"]*mathjax[^"]*"[^>]*>\s*</script>', re.I)
_MERMAID = re.compile(r'<script type="module">(?:(?!</script>).)*?mermaid(?:(?!</script>).)*'
                      r'</script>', re.S)
# A text/latex output as nbconvert writes it: the LaTeX source, to be typeset by MathJax.
_LATEX = re.compile(r'(<div class="jp-RenderedLatex[^"]*"[^>]*>)\s*(.*?)\s*(</div>)', re.S)
# What would fetch from the network when the page is shown.
_REMOTE = [
    re.compile(r'<script[^>]*\ssrc=["\']?(?:https?:)?//', re.I),
    re.compile(r'<link[^>]*\shref=["\']?(?:https?:)?//', re.I),
    re.compile(r'@import\s+(?:url\()?["\']?(?:https?:)?//', re.I),
    re.compile(r'import\(\s*["\'](?:https?:)?//', re.I),
    re.compile(r'\ssrc=["\']?(?:https?:)?//[^"\'>]*\.(?:js|mjs|css|woff2?)\b', re.I),
]


def on_config(config: Any) -> Any:
    folder = Path(config["docs_dir"]) / "notebooks"
    found = sorted(folder.glob("*.ipynb"))
    if not found:
        raise PluginError(f"no executed notebooks in {folder}: run "
                          "`.venv/bin/python notebooks/build.py docs/notebooks` (make docs does)")
    for item in config["nav"] or []:
        if isinstance(item, dict) and NOTEBOOKS in item:
            item[NOTEBOOKS] = [f"notebooks/{p.name}" for p in found]
            break
    else:
        raise PluginError(f"mkdocs.yml: the nav has no {NOTEBOOKS!r} section")
    return config


def on_post_page(output: str, page: Any, config: Any) -> str:
    if page.file.src_uri.endswith(".ipynb"):
        output = _MERMAID.sub("", _MATHJAX.sub("", output))
        output = _LATEX.sub(r"\1<pre><code>\2</code></pre>\3", output)
    for pattern in _REMOTE:
        m = pattern.search(output)
        if m:
            start = max(0, m.start() - 40)
            raise PluginError(f"{page.file.src_uri} loads from the network: "
                              f"{output[start:m.end() + 80]!r}")
    return output
