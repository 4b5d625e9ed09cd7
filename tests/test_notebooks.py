"""Every notebook in notebooks/ (jupytext percent scripts) runs top to bottom."""

from __future__ import annotations

import os
from pathlib import Path

import jupytext
import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.py"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    nb = jupytext.read(path)
    code = [c.source for c in nb.cells if c.cell_type == "code"]
    assert code, "a notebook without code"
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__main__"}
    for i, src in enumerate(code):
        try:
            exec(compile(src, f"{path.name}[cell {i}]", "exec"), namespace)  # noqa: S102
        except Exception as e:  # pragma: no cover - the failure message is the point
            raise AssertionError(f"{path.name}, code cell {i} failed: {e!r}") from e
    assert os.getcwd() == str(tmp_path)
