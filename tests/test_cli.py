"""The iltl command: start-up time, exit codes, one-line errors, atomic outputs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import MODELS
from toolkit.cli import main

REPO = Path(__file__).resolve().parents[1]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "toolkit.cli", *args], capture_output=True, text=True, cwd=REPO,
        timeout=120,
    )


def _assert_one_line_error(args: list[str], needle: str) -> None:
    """``iltl ARGS`` exits with status 2 and one line ``iltl: error: ...`` naming ``needle``."""
    res = _run(*args)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("iltl: error: ") and needle in lines[0]


def test_help_imports_nothing_heavy():
    # what makes --help fast: no numerical package is imported (its time is not asserted here)
    code = (
        "import sys; from toolkit.cli import build_parser; build_parser().format_help(); "
        "print(sorted(m for m in ('numpy', 'scipy', 'sympy', 'cvxpy', 'networkx') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr
    res = _run("--help")
    assert res.returncode == 0 and "demo" in res.stdout


def test_demo_runs(capsys):
    assert main(["demo", "--seed", "1", "--budget", "2", "--runs", "200"]) == 0
    out = capsys.readouterr().out
    assert "identical" in out and "the paper's figure" in out
    assert "learned" in out and "go-to-goal" in out


def test_info_and_simulate_json(tmp_path, capsys):
    assert main(["domain", "tiger", "-o", str(tmp_path / "t.pomdp")]) == 0
    capsys.readouterr()
    assert main(["info", str(tmp_path / "t.pomdp"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["states"] == 2 and info["actions"] == 3 and info["storage"] == "dense"
    args = ["simulate", str(tmp_path / "t.pomdp"), "--steps", "5", "--runs", "3", "--json"]
    assert main([*args, "--seed", "4"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert main([*args, "--seed", "4"]) == 0
    assert json.loads(capsys.readouterr().out) == first
    assert main(["simulate", "tiger", "--action", "listen", "--steps", "3"]) == 0
    assert "listen" in capsys.readouterr().out


def test_builtin_domain_specs(capsys):
    assert main(["info", "rocksample:4,4", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["states"] == 257


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["info", "no-such-model"], "no such file, and not a built-in domain"),
        (["info", "rocksample:a,b"], "must be integers"),
        (["simulate", "tiger", "--action", "jump"], "unknown action 'jump'"),
        (["simulate", "tiger", "--steps", "-1"], "--steps"),
        (["frobnicate"], "invalid choice"),
        (["info"], "required"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, needle):
    _assert_one_line_error(args, needle)


def test_malformed_file_error_names_file_line_column(tmp_path):
    bad = tmp_path / "bad.pomdp"
    bad.write_text("discount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nT: 0 : 0 : 5 1.0\n")
    res = _run("info", str(bad))
    assert res.returncode == 2
    assert res.stderr.strip() == (
        f"iltl: error: {bad}:5:12: expected a state name or index (one of 0, 1), found '5'"
    )


def test_not_a_distribution_names_the_row(tmp_path):
    path = MODELS / "cassandra_paynt" / "aloha.10.pomdp"
    if not path.exists():
        pytest.skip("shared models are not available")
    res = _run("info", str(path))
    assert res.returncode == 2 and "T[0, 0, :]" in res.stderr and "--renormalize" in res.stderr
    assert _run("info", str(path), "--renormalize").returncode == 0


def test_domain_output_is_written_whole(tmp_path):
    out = tmp_path / "tag.pomdp"
    assert main(["domain", "tag", "-o", str(out)]) == 0
    assert out.read_text().startswith("# tag written by iltl")
    assert [p.name for p in tmp_path.iterdir()] == ["tag.pomdp"]
    res = _run("domain", "tiger", "-o", str(tmp_path / "missing-dir" / "x.pomdp"))
    assert res.returncode == 2 and "missing-dir" in res.stderr


# -- translate and render -----------------------------------------------------------------------

PAPER = "F G (P(S1) < 0.1) | F G (P(S2) > 0.8)"


def test_translate_prints_hoa_by_default(capsys):
    assert main(["translate", PAPER]) == 0
    out = capsys.readouterr().out
    assert out.startswith("HOA: v1") and 'AP: 2 "P(S1) < 0.1" "P(S2) > 0.8"' in out


@pytest.mark.parametrize("fmt", ["dot", "json", "text", "tikz", "svg"])
def test_translate_formats(fmt, capsys):
    assert main(["translate", "G(a -> F b)", "--format", fmt]) == 0
    out = capsys.readouterr().out
    if fmt == "json":
        data = json.loads(out)
        assert data["aps"] == ["a", "b"] and data["states"] >= 1
    else:
        assert {"dot": "digraph", "text": "LDBA for", "tikz": "tikzpicture",
                "svg": "<svg"}[fmt] in out


def test_translate_and_render_files(tmp_path, capsys):
    hoa = tmp_path / "paper.hoa"
    assert main(["translate", PAPER, "-o", str(hoa)]) == 0
    png = tmp_path / "paper.png"
    assert main(["render", str(hoa), "-o", str(png)]) == 0
    assert png.read_bytes().startswith(b"\x89PNG")
    pdf = tmp_path / "f.pdf"
    assert main(["render", "G(safe -> F goal)", "--ap", "safe=P(h) < 0.1",
                 "--ap", "goal=P(g) > 0.9", "-o", str(pdf)]) == 0
    assert pdf.read_bytes().startswith(b"%PDF")


def test_translate_ap_definitions_and_simplex(capsys):
    args = ["translate", "G F hi & G (lo | safe)", "--ap", "hi=P(goal) > 0.8",
            "--ap", "lo=P(goal) < 0.1", "--ap", "safe=P(hazard) < 0.5", "--format", "json"]
    assert main(args) == 0
    plain = json.loads(capsys.readouterr().out)
    assert main([*args, "--model", "gridworld", "--simplex"]) == 0
    captured = capsys.readouterr()
    pruned = json.loads(captured.out)
    assert "simplex: removed" in captured.err
    cubes = lambda d: sum(len(e["cubes"]) for e in d["edges"])  # noqa: E731
    assert cubes(pruned) < cubes(plain)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["translate", "G (a U"], "formula:1:7: unexpected end of formula"),
        (["translate", "__import__('os').system('true')"], "formula:1:"),
        (["translate", "G a", "--ap", "b=P(x) < 1"], "no proposition 'b'"),
        (["translate", "G a", "--ap", "a=P(x) <"], "--ap a:1:"),
        (["translate", "G a", "--ap", "nonsense"], "expected NAME=RELATION"),
        (["translate", "G a", "--simplex"], "needs --model"),
        (["translate", "G a", "--format", "png"], "binary"),
        (["translate", "G (P(nowhere) < 0.1)", "--model", "tiger", "--simplex"],
         "unknown state or region 'nowhere'"),
        (["translate", " & ".join(f"(F G p{i} | G F q{i})" for i in range(4)),
          "--state-limit", "5"], "state limit of 5"),
    ],
)
def test_translate_bad_input(args, needle):
    _assert_one_line_error(args, needle)


def test_render_bad_hoa_file(tmp_path):
    bad = tmp_path / "bad.hoa"
    bad.write_text("HOA: v1\nStates: 1\nAcceptance: 2 Inf(0)&Fin(1)\n--BODY--\n--END--\n")
    res = _run("render", str(bad), "-o", str(tmp_path / "x.svg"))
    assert res.returncode == 2 and str(bad) in res.stderr
    assert not (tmp_path / "x.svg").exists()


# -- run -----------------------------------------------------------------------------------------

TIGER_F = 'F G (P("tiger-left") < 0.95) | F G (P("tiger-right") < 0.95)'


def test_run_reads_the_formula_saved_with_a_learned_policy(tmp_path, capsys):
    import numpy as np

    from automata.translator import translate
    from toolkit.cli import load_model
    from toolkit.learner import learn
    from toolkit.product import product

    prod = product(load_model("tiger"), translate(TIGER_F))
    res = learn(prod, max_seconds=30, max_iterations=2, rng=np.random.default_rng(0))
    saved, _ = res.policy.save(tmp_path / "p.json")
    assert main(["run", "tiger", "--policy", str(saved), "--steps", "4", "--json"]) == 0
    run = json.loads(capsys.readouterr().out)
    assert run["formula"] == str(prod.ldba.name)
    assert sum(row["observation"] is not None for row in run["steps"]) == 4


class _JumpAtOnce:
    """A stand-in for a learned policy: its controller(product, epsilon="policy") plays the
    first epsilon-move, then listens."""

    def __init__(self, prod, log):
        self.prod, self.log = prod, log

    def act(self, b, q):
        return 0

    def controller(self, product, *, epsilon="verifier"):
        from toolkit.policy import Controller

        self.log.append(epsilon)
        eps = product.epsilon_actions_at

        def act(b, q, m):
            return eps(q)[0] if eps(q) else 0

        return Controller(product, None, act, None, epsilon == "verifier")


def test_run_shows_the_epsilon_moves_the_controller_takes(capsys, monkeypatch):
    import toolkit.cli as cli

    log: list[str] = []
    monkeypatch.setattr(cli, "load_policy", lambda spec, prod: _JumpAtOnce(prod, log))
    assert main(["run", "tiger", "--policy", "x", "--formula", TIGER_F, "--steps", "3",
                 "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["steps"]
    assert log == ["policy"]  # the controller with its own jumps, not the verifier's
    assert [r["action"] for r in rows] == ["eps1", "listen", "listen", "listen"]
    assert [r["t"] for r in rows] == [0, 0, 1, 2]
    jump = rows[0]
    assert jump["observation"] is None and jump["ldba_state"] > 0 and jump["accepting"]
    assert main(["run", "tiger", "--policy", "x", "--formula", TIGER_F, "--steps", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[:2] == ["0", "eps1"] and "*" in lines[1]
    assert len(lines) == 1 + 3 + 1  # header, the jump and two steps, the summary


def test_run_jumps_by_the_first_rule_for_other_policies(capsys):
    assert main(["run", "tiger", "--policy", "action:listen", "--formula", TIGER_F,
                 "--steps", "2", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["steps"]
    assert [r["action"] for r in rows] == ["eps1", "listen", "listen"]
    assert rows[0]["accepting"] and rows[0]["observation"] is None


def test_verify_tolerance_help_says_relative():
    res = _run("verify", "--help")
    assert res.returncode == 0
    assert "relative tolerance on the same support" in " ".join(res.stdout.split())


def test_a_closed_pipe_is_no_traceback():
    # iltl simulate ... | head -1: the reader leaves before iltl has written everything
    # (2.6 MB, more than a pipe holds).
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "toolkit.cli", "simulate", "tiger",
                             "--steps", "40000", "--seed", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    assert proc.stdout.readline().split()[:2] == [b"t", b"action"]
    proc.stdout.close()  # the reader goes away
    err = proc.stderr.read()
    proc.wait(timeout=300)
    assert b"Traceback" not in err, err.decode()[-2000:]
    assert proc.returncode == 141
