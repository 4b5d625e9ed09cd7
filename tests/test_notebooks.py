"""The teaching notebooks (``notebooks/NN_*.py``, jupytext percent scripts) execute as Jupyter
notebooks through ``notebooks/build.py`` -- the code path that writes them for the
documentation site -- and come out with their pictures and sane figures."""

from __future__ import annotations

import importlib.util
import os
import re
import sys
from pathlib import Path
from typing import Any

import nbformat
import pytest

REPO = Path(__file__).resolve().parents[1]
BUILD = REPO / "notebooks" / "build.py"


def _load_build() -> Any:
    spec = importlib.util.spec_from_file_location("iltl_notebooks_build", BUILD)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses and the like look themselves up there
    spec.loader.exec_module(module)
    return module


build = _load_build()
SOURCES = build.sources()

PNG, SVG = "image/png", "image/svg+xml"
#: notebook -> {cell tag: the picture that cell must show}
PICTURES: dict[str, dict[str, str]] = {
    "01_models_and_beliefs": {},  # checked below: some picture, no tagged one required
    "02_iltl_and_automata": {"ldba": SVG},
    "03_verification": {"belief-graph": PNG, "belief-graph-svg": SVG,
                        "montecarlo-intervals": PNG, "bounds-vs-budget": PNG},
    "04_learning": {"alpha-vectors": PNG, "learning-curve": PNG},
    "05_case_study_localise_then_act": {"ldba": SVG, "belief-trajectories": PNG,
                                        "belief-maps": PNG, "tradeoff": PNG},
}
#: notebooks whose printed figures include sound bounds on P(satisfy)
WITH_BOUNDS = {"03_verification", "04_learning", "05_case_study_localise_then_act"}

NUMBER = r"(-?\d+(?:\.\d+)?(?:e[-+]?\d+)?)"
SOUND = re.compile(r"sound bounds on P\(satisfy\)\s*\[" + NUMBER + r", " + NUMBER + r"\]")
ESTIMATE = re.compile(r"estimate " + NUMBER + r", 99% interval \[" + NUMBER + r", " + NUMBER
                      + r"\]")


def test_the_sources_are_the_five_stages() -> None:
    assert [p.stem for p in SOURCES] == list(PICTURES)
    assert BUILD not in SOURCES


def _text(nb: Any) -> str:
    out = []
    for cell in nb.cells:
        for o in cell.get("outputs", []):
            if o.output_type == "stream" and o.name == "stdout":
                out.append(o.text)
            elif o.output_type in ("execute_result", "display_data"):
                out.append(o.data.get("text/plain", ""))
    return "".join(out)


def _mimes(cell: Any) -> set[str]:
    return {m for o in cell.get("outputs", []) for m in o.get("data", {})}


@pytest.mark.parametrize("source", SOURCES, ids=lambda p: p.stem)
def test_notebook_builds_with_its_pictures(source: Path, tmp_path: Path) -> None:
    before = sorted(p.name for p in (REPO / "notebooks").iterdir())
    build.build(source, tmp_path, timeout=300)
    written = tmp_path / f"{source.stem}.ipynb"
    nb = nbformat.read(written, as_version=4)
    nbformat.validate(nb)
    assert not list(tmp_path.glob(".*.tmp")), "a temporary file was left behind"
    assert sorted(p.name for p in (REPO / "notebooks").iterdir()) == before, \
        "the notebook wrote into the repository"

    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, "a notebook without code"
    assert all(c.execution_count is not None for c in code), "a code cell did not run"
    errors = [o for c in code for o in c.outputs if o.output_type == "error"]
    assert not errors, errors
    assert nb.metadata["kernelspec"]["name"] == "python3"
    assert "jupytext" not in nb.metadata  # a plain notebook, not a paired file

    images = [c for c in code if _mimes(c) & {PNG, SVG}]
    assert images, "no picture at all"
    for tag, mime in PICTURES[source.stem].items():
        tagged = [c for c in code if tag in c.metadata.get("tags", [])]
        assert len(tagged) == 1, f"expected one cell tagged {tag!r}, found {len(tagged)}"
        assert mime in _mimes(tagged[0]), f"the cell tagged {tag!r} shows no {mime}"

    text = _text(nb)
    bounds = [(float(lo), float(hi)) for lo, hi in SOUND.findall(text)]
    if source.stem in WITH_BOUNDS:
        assert bounds, "no sound bounds printed"
    for lo, hi in bounds:
        assert 0.0 <= lo <= hi <= 1.0, (lo, hi)
    for est, lo, hi in ESTIMATE.findall(text):
        assert float(lo) <= float(est) <= float(hi)
    assert "nan" not in re.findall(r"[a-z]+", text.lower())


def test_a_failing_cell_is_named_in_one_line(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    source = tmp_path / "99_broken.py"
    source.write_text("# %% [markdown]\n# A notebook that fails.\n\n# %%\nx = 1\n\n"
                      "# %%\nx / 0\n", encoding="utf-8")
    out = tmp_path / "out"
    assert build.main([str(out), "--timeout", "60", str(source)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "99_broken.py, cell 3 (line 7)" in err[0]
    assert "ZeroDivisionError" in err[0]
    assert not (out / "99_broken.ipynb").exists()


def test_bad_arguments_exit_2(tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as e:
        build.main([str(tmp_path), "--timeout", "0"])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        build.main([str(tmp_path), str(tmp_path / "missing.py")])
    assert e.value.code == 2


def test_the_kernel_draws_inline_whatever_the_environment_says(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("PYTHONPATH", "/elsewhere")
    env = build.kernel_env()
    assert env["MPLBACKEND"] == "module://matplotlib_inline.backend_inline"
    assert env["PYTHONPATH"].split(os.pathsep) == [str(REPO), "/elsewhere"]
    assert env["OPENBLAS_NUM_THREADS"] == "1"
