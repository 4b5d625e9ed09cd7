"""A griffe extension for the API reference: the docstrings' reStructuredText, as Markdown.

The docstrings cross-reference with Sphinx roles (``:func:`update```, ``:class:`~x.Y```),
which Markdown would show as literal text: each becomes a code span of its target (``~``
keeps the last component, as in Sphinx). A paragraph that ends in ``::`` introduces an
indented literal block, which Markdown shows as code already: the ``::`` becomes ``:`` (or
goes, after a space), as in Sphinx. Both happen before mkdocstrings parses the docstring.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_LITERAL = re.compile(r"( ?)::$", re.M)
_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|exc|obj|const|ref|term):`([^`]+)`")


def _target(m: re.Match[str]) -> str:
    text = m.group(1).strip()
    if text.startswith("~"):
        text = text[1:].rsplit(".", 1)[-1]
    return f"`{text.lstrip('.')}`"


class SphinxRoles(griffe.Extension):
    """Rewrite roles and literal-block markers in every docstring (module docstring)."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            text = _ROLE.sub(_target, obj.docstring.value)
            obj.docstring.value = _LITERAL.sub(lambda m: "" if m.group(1) else ":", text)
