"""The README's examples run as written: every ``iltl`` command line of its ``sh`` blocks and
every ``python`` block, in document order, in one empty folder (later examples read the files
that earlier ones write)."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"

_FENCE = re.compile(r"^```(\w*)[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


def readme_examples(text: str) -> list[tuple[str, list[str] | str]]:
    """``("iltl", argv)`` for each ``iltl`` line of an ``sh`` block (its ``# ...`` comment
    dropped) and ``("python", code)`` for each ``python`` block, in document order."""
    out: list[tuple[str, list[str] | str]] = []
    for m in _FENCE.finditer(text):
        lang, body = m.group(1), m.group(2)
        if lang == "sh":
            for line in body.splitlines():
                argv = shlex.split(line, comments=True)
                if argv and argv[0] == "iltl":
                    out.append(("iltl", argv[1:]))
        elif lang == "python":
            out.append(("python", body))
    return out


def test_extraction_sees_the_examples():
    examples = readme_examples(README.read_text(encoding="utf-8"))
    commands = [argv[0] for kind, argv in examples if kind == "iltl"]
    assert {"demo", "domain", "info", "translate", "render", "solve", "run", "verify"} <= set(
        commands)
    assert sum(kind == "python" for kind, _ in examples) >= 1
    # the quoting survives: the formula is one argument, the trailing comment is gone
    solve = next(argv for kind, argv in examples if kind == "iltl" and argv[0] == "solve")
    assert "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)" in solve and "#" not in solve


def test_extraction_of_a_sample():
    text = ("x\n```sh\nmake demo   # not iltl\niltl info 'a b.pomdp'  # comment\n\n```\n"
            "```python\nprint(1)\n```\n```sh\niltl run m --steps 2\n```\n")
    assert readme_examples(text) == [("iltl", ["info", "a b.pomdp"]), ("python", "print(1)\n"),
                                     ("iltl", ["run", "m", "--steps", "2"])]


def test_readme_examples_run_in_order(tmp_path):
    examples = readme_examples(README.read_text(encoding="utf-8"))
    assert examples
    # the checkout's packages, also where iltl is not installed into the interpreter
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])])}
    for kind, item in examples:
        if kind == "iltl":
            assert isinstance(item, list)
            cmd = [sys.executable, "-m", "toolkit.cli", *item]
            shown = "iltl " + shlex.join(item)
        else:
            assert isinstance(item, str)
            cmd = [sys.executable, "-c", item]
            shown = "the python block:\n" + item
        res = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                             timeout=600)
        assert res.returncode == 0, (
            f"README example failed (exit {res.returncode}): {shown}\n"
            f"stdout:\n{res.stdout[-2000:]}\nstderr:\n{res.stderr[-2000:]}")
    # the files the examples promise (and later ones read) were written
    for name in ("tiger.pomdp", "rs78.pomdp", "a.hoa", "a.pdf", "p.json", "p.npz"):
        assert (tmp_path / name).stat().st_size > 0, name
