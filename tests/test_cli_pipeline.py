"""``iltl solve``, ``iltl run`` and ``iltl verify`` end to end, and their one-line errors."""

from __future__ import annotations

import json

import pytest

from toolkit.cli import main

LISTEN_F = 'F (P("tiger-left") > 0.9)'
# Under "always listen" the belief walks on a line; reaching P(left) > 0.9 from the start
# (two roars more on one side than the other) happens w.p. 0.5 + 0.5 (0.15/0.85)^2.
LISTEN_F_VALUE = 0.5 + 0.5 * (0.15 / 0.85) ** 2


def _json_lines(text):
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]


def test_verify_json_fields_and_value(capsys):
    args = ["verify", "tiger", "--policy", "action:listen", "--formula", LISTEN_F,
            "--runs", "400", "--json", "--max-nodes", "2000", "--seed", "3"]
    assert main(args) == 0
    exact, mc = _json_lines(capsys.readouterr().out)
    for res in (exact, mc):
        assert {"method", "value", "lower", "upper", "confidence", "seconds"} <= set(res)
    assert exact["method"] == "exact" and "nodes" in exact
    assert exact["lower"] == pytest.approx(LISTEN_F_VALUE, abs=1e-12)
    assert exact["upper"] == pytest.approx(LISTEN_F_VALUE, abs=1e-12)
    assert mc["method"] == "montecarlo" and mc["runs"] == 400 and mc["confidence"] == 0.99
    assert mc["lower"] <= mc["value"] <= mc["upper"]


def test_solve_run_and_verify_a_learned_policy(tmp_path, capsys):
    pol = tmp_path / "tiger.json"
    sarsop = tmp_path / "tiger.policy"
    assert main(["solve", "tiger", "--budget", "20", "-o", str(pol), "--sarsop", str(sarsop),
                 "--json", "--seed", "1"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["graph_value"] == pytest.approx(19.372, rel=1e-3)
    assert summary["satisfaction"]["lower"] == summary["satisfaction"]["upper"] == 1.0
    reward = summary["reward"]
    assert reward["lower"] <= 19.372 <= reward["upper"] and reward["runs"] == 500
    assert "value" not in summary  # the learner's figure only under its own name
    assert pol.exists() and pol.with_suffix(".npz").exists() and sarsop.exists()
    assert main(["run", "tiger", "--policy", str(pol), "--steps", "6", "--json"]) == 0
    run = json.loads(capsys.readouterr().out)
    assert len(run["steps"]) == 6 and run["formula"] == "true"
    assert main(["verify", "tiger", "--policy", str(sarsop), "--formula", "true",
                 "--method", "exact", "--json"]) == 0
    (exact,) = _json_lines(capsys.readouterr().out)
    assert exact["lower"] == exact["upper"] == 1.0


def test_verify_finite_state_controller_file(tmp_path, capsys):
    fsc = {"kind": "finite-state-controller", "initial": 0, "nodes": [
        {"action": "listen", "next": {"tiger-left": 0, "tiger-right": 0}}]}
    path = tmp_path / "fsc.json"
    path.write_text(json.dumps(fsc))
    assert main(["verify", "tiger", "--policy", str(path), "--formula", LISTEN_F,
                 "--method", "exact", "--json"]) == 0
    (exact,) = _json_lines(capsys.readouterr().out)
    assert exact["value"] == pytest.approx(LISTEN_F_VALUE, abs=1e-12)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["verify", "tiger", "--policy", "action:jump", "--formula", "true"],
         "unknown action 'jump'"),
        (["verify", "tiger", "--policy", "action:listen", "--formula", "G (P(nowhere) > 0.1)"],
         "unknown state or region 'nowhere'"),
        (["verify", "tiger", "--policy", "action:listen", "--formula", "G (P(x) >"],
         "--formula:1:"),
        (["verify", "tiger", "--policy", "action:listen", "--formula", "true",
          "--max-nodes", "-3"], "--max-nodes must be positive"),
        (["verify", "tiger", "--policy", "missing.json", "--formula", "true"],
         "no such file"),
        (["solve", "tiger", "--budget", "-1", "-o", "x.json"], "--budget must be positive"),
        (["solve", "tiger", "--formula", 'G F (P("tiger-left") > 0.9)', "-o", "x.json",
          "--sarsop", "x.policy"], "--sarsop needs the formula true"),
        (["run", "tiger", "--policy", "action:listen", "--steps", "-2"], "--steps must be"),
        (["solve", "tiger", "--formula", "true", "-o", "x.json", "--verify-seconds", "3"],
         "--verify-seconds goes with --no-refine"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("iltl: error: ") and message in err


def test_policy_for_another_model(tmp_path, capsys):
    pol = tmp_path / "t.policy"
    pol.write_text('<Policy><AlphaVector vectorLength="2" numObsValue="1" numVectors="1">'
                   '<Vector action="0" obsValue="0">1 2 </Vector></AlphaVector></Policy>')
    assert main(["verify", "gridworld", "--policy", str(pol), "--formula", "true"]) == 2
    assert "another model" in capsys.readouterr().err
    fsc = tmp_path / "f.json"
    fsc.write_text(json.dumps({"kind": "finite-state-controller",
                               "nodes": [{"action": "listen", "next": {"a": 0}}]}))
    assert main(["verify", "tiger", "--policy", str(fsc), "--formula", "true"]) == 2
    assert "nodes[0].next must map each observation" in capsys.readouterr().err
    bad = tmp_path / "b.json"
    bad.write_text("{not json")
    assert main(["verify", "tiger", "--policy", str(bad), "--formula", "true"]) == 2
    assert f"{bad}:1:2: not JSON" in capsys.readouterr().err


def test_verify_exports_the_explored_graph_once(tmp_path, capsys, monkeypatch):
    import verification.exact as vexact

    calls = []
    real = vexact.explore
    monkeypatch.setattr(vexact, "explore", lambda *a, **k: calls.append(1) or real(*a, **k))
    dot = tmp_path / "g.dot"
    assert main(["verify", "tiger", "--policy", "action:listen", "--formula", LISTEN_F,
                 "--method", "exact", "--no-max", "--graph", str(dot)]) == 0
    assert dot.read_text().startswith("digraph") and len(calls) == 1
    bad = tmp_path / "g.txt"
    assert main(["verify", "tiger", "--policy", "action:listen", "--formula", "true",
                 "--graph", str(bad)]) == 2
    assert "--graph" in capsys.readouterr().err and not bad.exists()


@pytest.mark.parametrize("kind", ["belief", "state"])
def test_verify_exports_a_chain_that_storm_checks(tmp_path, capsys, kind):
    # The user's independent check: Storm on the exported chain gives iltl's value.
    pytest.importorskip("stormpy")
    from verification.storm import storm_check_drn

    fsc = {"kind": "finite-state-controller", "initial": 0, "nodes": [
        {"action": "listen", "next": {"tiger-left": 0, "tiger-right": 0}}]}
    pol = tmp_path / "fsc.json"
    pol.write_text(json.dumps(fsc))
    drn, out = tmp_path / "chain.drn", tmp_path / "fsc-out.json"
    assert main(["verify", "tiger", "--policy", str(pol), "--formula", LISTEN_F, "--method",
                 "exact", "--json", "--storm-chain", str(drn), "--storm-chain-kind", kind,
                 "--fsc-json", str(out)]) == 0
    (exact,) = _json_lines(capsys.readouterr().out)
    checked = storm_check_drn(drn)
    assert abs(float(checked.value) - exact["lower"]) < 1e-9
    assert abs(checked.value - LISTEN_F_VALUE) < 1e-9
    assert json.loads(out.read_text())  # the controller, written back
    assert main(["verify", "tiger", "--policy", str(out), "--formula", LISTEN_F, "--method",
                 "exact", "--json"]) == 0
    (again,) = _json_lines(capsys.readouterr().out)
    assert again["lower"] == exact["lower"]


def test_storm_chain_and_fsc_json_errors(tmp_path, capsys):
    assert main(["verify", "tiger", "--policy", "action:listen", "--formula", "true",
                 "--method", "montecarlo", "--runs", "10", "--storm-chain",
                 str(tmp_path / "c.drn")]) == 2
    assert "--storm-chain" in capsys.readouterr().err
    assert main(["verify", "tiger", "--policy", "action:listen", "--formula", "true",
                 "--fsc-json", str(tmp_path / "f.json")]) == 2
    assert "not a finite-state controller" in capsys.readouterr().err
    assert not (tmp_path / "c.drn").exists() and not (tmp_path / "f.json").exists()
