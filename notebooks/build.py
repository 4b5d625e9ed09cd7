"""Write the teaching notebooks as executed Jupyter notebooks, outputs and pictures included.

    .venv/bin/python notebooks/build.py OUTDIR [--timeout S] [SOURCE ...]

The sources are the jupytext percent scripts ``notebooks/NN_*.py`` (two digits, then a name;
this file is no source). Each is converted to a notebook (jupytext), executed top to bottom
in a fresh ``python3`` kernel (nbclient; the ipykernel of the Python that runs this script)
whose working directory is a temporary folder, so that no notebook writes into the
repository, and written with its outputs to ``OUTDIR/<name>.ipynb`` atomically (a temporary
file, then a rename). Pictures are embedded in the outputs (matplotlib's inline backend: PNG;
automaton diagrams: SVG), so the files are self-contained; the documentation site renders
them as they are (``mkdocs-jupyter`` with ``execute: false``).

The kernel runs with the matplotlib backend forced to inline (whatever ``MPLBACKEND`` says
outside), one BLAS thread (the notebooks' small matrices only lose time to threads, and the
figures then do not depend on the thread count) and ``PYTHONHASHSEED=0``; the checkout comes
first on ``PYTHONPATH``. The notebooks take their randomness from seeded numpy Generators and
their budgets in iterations and nodes, not seconds, so their figures are the same on every
run.

``--timeout`` is nbclient's: the seconds one cell may run (default 600). On the first
failure the script prints one line naming the notebook, the cell and the error, and exits
with status 1 (2 for bad arguments); the notebooks after it are not built and nothing is
written for the one that failed. ``tests/test_notebooks.py`` builds every notebook through
:func:`build`, the same code path.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: The notebook sources: two digits, an underscore, a name.
PATTERN = "[0-9][0-9]_*.py"
KERNEL = "python3"
KERNELSPEC = {"name": KERNEL, "display_name": "Python 3", "language": "python"}
#: The kernel's environment on top of this process's (see the module docstring).
KERNEL_ENV = {
    "MPLBACKEND": "module://matplotlib_inline.backend_inline",
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "PYTHONHASHSEED": "0",
}
DEFAULT_TIMEOUT = 600.0

_ANSI = re.compile(r"\x1b\[[0-9;]*m")


class NotebookError(Exception):
    """A notebook failed to convert or execute; the message is one line that names the
    source, the cell (1-based, markdown cells counted, with its line in the source) and the
    error."""


def sources(directory: Path = HERE) -> list[Path]:
    """The notebook sources in ``directory`` (default: this folder), in name order."""
    return sorted(p for p in Path(directory).glob(PATTERN) if p.is_file())


def _display(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def cell_lines(path: Path) -> list[int]:
    """The source line (1-based) of each ``# %%`` cell marker of a percent script."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    return [i + 1 for i, line in enumerate(lines) if line.startswith("# %%")]


def to_notebook(path: Path) -> Any:
    """The notebook of a jupytext percent script, without outputs, for the ``python3``
    kernel (jupytext's pairing metadata left out: the result is not a paired file)."""
    import jupytext

    try:
        nb = jupytext.read(Path(path), fmt="py:percent")
    except Exception as e:  # jupytext raises many kinds; the one line is what matters
        raise NotebookError(f"{_display(Path(path))}: cannot read it as a jupytext percent "
                            f"script: {type(e).__name__}: {_first_line(str(e))}") from e
    nb.metadata.pop("jupytext", None)
    nb.metadata["kernelspec"] = dict(KERNELSPEC)
    return nb


def kernel_env() -> dict[str, str]:
    """The environment the kernel starts with."""
    env = dict(os.environ, **KERNEL_ENV)
    path = env.get("PYTHONPATH")
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + path if path else "")
    return env


def _first_line(text: str) -> str:
    for line in _ANSI.sub("", text).splitlines():
        if line.strip():
            return line.strip()
    return ""


def execute(nb: Any, *, timeout: float = DEFAULT_TIMEOUT, source: Path | None = None) -> Any:
    """Execute ``nb`` in place (a fresh kernel, a temporary working directory) and return it.

    Raises :class:`NotebookError` with one line naming ``source``, the cell and the error.
    """
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError
    from traitlets.config import Config

    current: dict[str, int | None] = {"index": None}

    def started(cell: Any = None, cell_index: int | None = None, **_: Any) -> None:
        current["index"] = cell_index

    with tempfile.TemporaryDirectory(prefix="iltl-notebook-") as cwd:
        config = Config()
        if os.name == "posix":  # local sockets in the kernel's working directory, not TCP
            config.KernelManager.transport = "ipc"
            config.KernelManager.ip = os.path.join(cwd, ".kernel")
        client = NotebookClient(nb, timeout=timeout, kernel_name=KERNEL, allow_errors=False,
                                record_timing=False, resources={"metadata": {"path": cwd}},
                                on_cell_start=started, config=config)
        try:
            client.execute(env=kernel_env())
        except Exception as e:
            if isinstance(e, CellExecutionError):
                what = f"{e.ename}: {_first_line(e.evalue)}".rstrip(": ")
            else:
                what = f"{type(e).__name__}: {_first_line(str(e))}".rstrip(": ")
            raise NotebookError(f"{_where(source, current['index'])}: {what}") from e
    return nb


def _where(source: Path | None, index: int | None) -> str:
    name = "notebook" if source is None else _display(source)
    if index is None:
        return f"{name} (before the first cell)"
    place = f"{name}, cell {index + 1}"
    if source is not None:
        lines = cell_lines(source)
        if index < len(lines):
            place += f" (line {lines[index]})"
    return place


def write(nb: Any, path: Path) -> None:
    """Write ``nb`` to ``path`` atomically (the project's writer: a temporary file in the same
    folder, then :func:`os.replace`)."""
    import nbformat

    if str(ROOT) not in sys.path:  # run as a script from anywhere: the checkout's packages
        sys.path.insert(0, str(ROOT))
    from toolkit.errors import OutputError
    from toolkit.fileio import atomic_write_text

    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, nbformat.writes(nb))
    except (OSError, OutputError) as e:
        raise NotebookError(f"{path}: cannot write: {_first_line(str(e))}") from e


def coalesce_streams(outputs: list[Any]) -> list[Any]:
    """``outputs`` with each run of consecutive stdout (or stderr) outputs merged into one:
    how the kernel's stream batches split a cell's printing depends on timing."""
    merged: list[Any] = []
    for out in outputs:
        last = merged[-1] if merged else None
        if (out.get("output_type") == "stream" and last is not None
                and last.get("output_type") == "stream" and last.get("name") == out.get("name")):
            last["text"] += out["text"]
        else:
            merged.append(out)
    return merged


def build(source: Path, outdir: Path, *, timeout: float = DEFAULT_TIMEOUT) -> Any:
    """Convert, execute and write one notebook: ``outdir/<source stem>.ipynb``. Returns the
    executed notebook; raises :class:`NotebookError` (nothing written) on a failure."""
    import nbformat

    source = Path(source)
    nb = execute(to_notebook(source), timeout=timeout, source=source)
    for i, cell in enumerate(nb.cells):  # ids that do not change from build to build
        cell["id"] = f"cell-{i + 1}"
        if cell.cell_type == "code":
            cell.outputs = coalesce_streams(cell.outputs)
    try:
        nbformat.validate(nb)
    except nbformat.ValidationError as e:
        raise NotebookError(f"{_display(source)}: the executed notebook is not valid nbformat "
                            f"{nb.nbformat}.{nb.nbformat_minor}: {_first_line(str(e))}") from e
    write(nb, Path(outdir) / f"{source.stem}.ipynb")
    return nb


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="notebooks/build.py",
        description="Write the teaching notebooks, executed, as OUTDIR/<name>.ipynb.")
    parser.add_argument("outdir", type=Path, help="where the .ipynb files go (created)")
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT,
                        help="seconds one cell may run (default %(default)g)")
    parser.add_argument("sources", nargs="*", type=Path,
                        help=f"percent scripts to build (default: every notebooks/{PATTERN})")
    args = parser.parse_intermixed_args(argv)
    if not args.timeout > 0:
        parser.error(f"--timeout {args.timeout:g}: must be positive")
    todo = args.sources or sources()
    if not todo:
        parser.error(f"no notebook sources ({HERE / PATTERN})")
    for src in todo:
        if not src.is_file():
            parser.error(f"{src}: no such file")
    for src in todo:
        t0 = time.perf_counter()
        try:
            build(src, args.outdir, timeout=args.timeout)
        except NotebookError as e:
            print(f"notebooks/build.py: {e}", file=sys.stderr)
            return 1
        print(f"{_display(src)} -> {args.outdir / (src.stem + '.ipynb')} "
              f"({time.perf_counter() - t0:.1f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
