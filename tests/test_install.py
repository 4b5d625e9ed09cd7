"""``pip install .`` (not editable) into a clean virtual environment, and ``iltl demo`` from a
folder outside the repository.

The wheel is built from a copy of the tracked sources, so the test writes nothing into the
checkout. The clean environment installs the wheel without dependencies and reads them from
this interpreter's site-packages through a ``.pth`` line: a line adds a folder to
``sys.path`` without processing the ``.pth`` files in it, so the editable install of this
checkout stays invisible there, and the packages must come from the wheel.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("toolkit", "automata", "verification")


def _copy_sources(dest: Path) -> None:
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, dest / name)
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, dest / pkg,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


def _run(cmd: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout, check=False)


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A clean virtual environment with the wheel of this checkout installed."""
    base = tmp_path_factory.mktemp("install")
    src, wheels, env = base / "src", base / "wheels", base / "venv"
    src.mkdir()
    _copy_sources(src)
    built = _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                  "--no-build-isolation", "-w", str(wheels), str(src)], cwd=base)
    assert built.returncode == 0, built.stderr[-2000:]
    (wheel,) = wheels.glob("iltl-*.whl")
    venv.EnvBuilder(with_pip=True).create(env)
    python = env / "bin" / "python"
    purelib = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()"
                         "['purelib'])"], cwd=base).stdout.strip())
    here = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (purelib / "_iltl_test_deps.pth").write_text("\n".join(sorted(here)) + "\n")
    inst = _run([str(python), "-m", "pip", "install", "--quiet", "--no-deps", str(wheel)],
                cwd=base)
    assert inst.returncode == 0, inst.stderr[-2000:]
    return env


def test_the_wheel_holds_the_packages(installed: Path, tmp_path: Path):
    python = installed / "bin" / "python"
    out = _run([str(python), "-c", "import toolkit, automata, verification\n"
                "for m in (toolkit, automata, verification): print(m.__file__)"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    files = out.stdout.split()
    assert len(files) == 3
    for f in files:  # from the clean environment, not from this checkout
        assert Path(f).resolve().is_relative_to(installed.resolve()), f
        assert not Path(f).resolve().is_relative_to(ROOT), f


def test_iltl_demo_runs_from_any_folder(installed: Path, tmp_path: Path):
    out = _run([str(installed / "bin" / "iltl"), "demo", "--seed", "0", "--budget", "2",
                "--runs", "100"], cwd=tmp_path)
    assert out.returncode == 0, (out.stdout + out.stderr)[-3000:]
    assert "4. verify" in out.stdout and "done in" in out.stdout
    assert list(tmp_path.iterdir()) == []  # without -o, the demo leaves nothing behind
