"""Issue 14: PRISM POMDPs and Storm's DRN files, read through stormpy (``toolkit.prism``).

Storm builds every model here a second time, independently of the reader (its own options,
its matrix read entry by entry), and the POMDP must agree with it: Storm's state and
observation counts, every row of T for every state and choice, the observation classes,
the reward structure, the labels. Then the errors (one line, naming the file), the command
line, a DRN round trip, random PRISM programs, and the acceptance check on ``maze_2``:
the verified satisfaction of iltl's learned policy against Storm's belief-exploration bounds.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

stormpy = pytest.importorskip("stormpy")
storm_pomdp = pytest.importorskip("stormpy.pomdp")

from automata import parse  # noqa: E402
from automata.translator import translate  # noqa: E402
from toolkit.cli import load_model, main  # noqa: E402
from toolkit.errors import ModelError, ParseError, StormError  # noqa: E402
from toolkit.model import POMDP  # noqa: E402
from toolkit.prism import (  # noqa: E402
    NOLABEL,
    from_storm,
    load_prism,
    parse_constants,
    read_drn,
    read_prism,
)
from toolkit.product import product  # noqa: E402
from verification.refine import learn_verified  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = Path(stormpy.__file__).parent / "examples" / "files" / "pomdp"
MAZE = EXAMPLES / "maze_2.prism"
GRID = EXAMPLES / "3x3grid.prism"

#: (file, Storm's states, Storm's observations), the literal counts of the shipped examples.
COUNTS = [("maze_2.prism", 15, 8), ("3x3grid.prism", 10, 3), ("maze-concise.prism", 15, 8),
          ("maze.drn", 15, 8)]

#: A POMDP with two undefined constants, two reward structures (state and action rewards)
#: and a label.
UNDEFINED = """\
pomdp
const int N;
const double p;
observables o endobservables
module m
  x : [0..N];
  o : [0..1];
  [a] x<N -> p:(x'=x+1) + (1-p):(x'=x);
  [a] x=N -> (o'=1);
  [b] true -> true;
endmodule
label "top" = x=N;
rewards "cost"
  [a] true : 2;
  x=1 : 0.5;
endrewards
rewards "other"
  true : 1;
endrewards
"""


def storm_build(path: Path, constants: str = "") -> Any:
    """The model as Storm builds it, without :mod:`toolkit.prism`."""
    if path.suffix == ".drn":
        options = stormpy.io.DirectEncodingParserOptions()
        options.build_choice_labeling = True
        return stormpy.build_model_from_drn(str(path), options=options)
    program = stormpy.parse_prism_program(str(path))
    if constants:
        program, _ = stormpy.instantiate_constants(program, constants)
    return stormpy.build_model(program, options=stormpy.BuilderOptions(build_full=True))


def storm_choices(built: Any, s: int) -> list[tuple[str, dict[int, float], int]]:
    """State ``s``'s choices as Storm has them: (label name, row read entry by entry, the
    choice's index)."""
    tm = built.transition_matrix
    if built.model_type.name == "DTMC":
        return [("step", {e.column: e.value for e in tm.get_row(s)}, s)]
    out = []
    for c in range(tm.get_row_group_start(s), tm.get_row_group_end(s)):
        labels = sorted(built.choice_labeling.get_labels_of_choice(c))
        out.append(("+".join(labels) or NOLABEL, {e.column: e.value for e in tm.get_row(c)}, c))
    return out


def assert_matches_storm(m: POMDP, built: Any, reward: str | None = None) -> None:
    """Brute force: every state and action of ``m`` against Storm's choice (the one with the
    action's label, else the state's first choice): the T row, the observation, R."""
    n = built.nr_states
    assert m.n_states == n
    T = m.T_dense()
    rm = built.reward_models[reward] if reward is not None else None
    pomdp = built.model_type.name == "POMDP"
    for s in range(n):
        choices = storm_choices(built, s)
        by_name = {name: (row, c) for name, row, c in choices}
        assert len(by_name) == len(choices)
        for a, action in enumerate(m.actions):
            row, c = by_name.get(action, (choices[0][1], choices[0][2]))
            want = np.zeros(n)
            for col, value in row.items():
                want[col] += value
            assert np.array_equal(T[a, s], want), (s, action)
            want_obs = built.get_observation(s) if pomdp else s
            assert m.Z[a, s, want_obs] == 1.0 and m.Z[a, s].sum() == 1.0
            if rm is not None:
                r = (rm.get_state_reward(s) if rm.has_state_rewards else 0.0) + (
                    rm.get_state_action_reward(c) if rm.has_state_action_rewards else 0.0)
                assert m.R[a, s] == pytest.approx(r, abs=0, rel=1e-15), (s, action)
        assert set(by_name) <= set(m.actions)
    initial = list(built.initial_states)
    assert np.flatnonzero(m.p0).tolist() == sorted(initial)


# -- the shipped examples ------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "states", "observations"), COUNTS)
def test_examples_load_with_storms_counts(name, states, observations):
    path = EXAMPLES / name
    m = read_drn(path) if name.endswith(".drn") else read_prism(path)
    built = storm_build(path)
    assert (m.n_states, m.n_observations) == (built.nr_states, built.nr_observations)
    assert (m.n_states, m.n_observations) == (states, observations)
    assert_matches_storm(m, built)


def test_maze_actions_observations_and_regions():
    m = read_prism(MAZE)
    built = storm_build(MAZE)
    assert m.actions == (NOLABEL, "east", "west", "north", "south", "done")
    assert m.observations[built.get_observation(0)] == "o=0" and m.states[0] == "s=-1,o=0"
    # labels become regions, without init (p0 holds it) and the empty deadlock label
    assert dict(m.regions) == {
        label: tuple(int(s) for s in built.labeling.get_states(label))
        for label in ("bad", "goal")}
    assert m.regions["goal"] == (14,) and m.states[14] == "s=13,o=7"
    assert m.p0[0] == 1.0 and m.discount == 0.95
    # a PRISM label is what P(...) names
    prod = product(m, translate(parse("!(P(bad) > 0.5) U (P(goal) > 0.5)")))
    assert prod.model is m


def test_reward_structure_equals_storms():
    m = read_prism(GRID)
    built = storm_build(GRID)
    assert_matches_storm(m, built, reward="")
    # the unnamed structure counts 1 per move; init and done cost nothing
    moves = [m.action_index(a) for a in ("east", "west", "north", "south")]
    inside = [s for s in range(m.n_states) if m.states[s].endswith("o=1")]
    assert np.all(m.R[np.ix_(moves, inside)] == 1.0)
    assert m.R[m.action_index("done"), m.regions["goal"][0]] == 0.0
    assert m.R[m.action_index("east"), 0] == 0.0  # the initial state's only choice is [] (0)


def test_named_reward_structures(tmp_path):
    path = tmp_path / "undefined.prism"
    path.write_text(UNDEFINED, encoding="utf-8")
    built = storm_build(path, "N=3,p=1/4")
    read = load_prism(path, {"N": "3", "p": "1/4"}, reward="cost")
    assert read.reward == "cost" and read.reward_models == ("cost", "other")
    assert_matches_storm(read.pomdp, built, reward="cost")
    R = read.pomdp.R
    x1 = [s for s, name in enumerate(read.pomdp.states) if name.startswith("x=1,")]
    assert R[0, x1[0]] == 2.5 and R[1, x1[0]] == 0.5  # [a] 2 + state 0.5; [b] state only
    other = read_prism(path, {"N": "3", "p": "1/4"}, reward="other")
    assert np.all(other.R == 1.0)
    # two structures and none named: no rewards, and the reason is told
    none = load_prism(path, {"N": "3", "p": "1/4"})
    assert none.reward is None and np.all(none.pomdp.R == 0.0)
    assert "--reward" in none.rewards_text() and "'cost'" in none.rewards_text()
    with pytest.raises(ModelError, match=r"--reward nope: no such reward structure .*'cost', "
                                         r"'other'"):
        read_prism(path, {"N": "3", "p": "1/4"}, reward="nope")


# -- errors: one line, naming the file -----------------------------------------------------------


def _one_line(e: BaseException) -> str:
    text = str(e)
    assert "\n" not in text, text
    return text


def test_missing_constant_is_named(tmp_path):
    path = tmp_path / "undefined.prism"
    path.write_text(UNDEFINED, encoding="utf-8")
    with pytest.raises(ModelError) as err:
        read_prism(path)
    text = _one_line(err.value)
    assert text.startswith(f"{path}: ") and "N (int)" in text and "p (rational)" in text
    assert "--const N=VALUE,p=VALUE" in text
    # N given, p missing: p appears in probabilities only -> a parametric model
    with pytest.raises(ModelError, match=r"parametric model: the constant p \(rational\)"):
        read_prism(path, {"N": "3"})
    with pytest.raises(ModelError, match=r"the model has no constant 'Q' \(its constants: N, p"):
        read_prism(path, {"N": "3", "p": "0.5", "Q": "1"})
    with pytest.raises(ModelError, match="Illegal value for integer constant: 0.5"):
        read_prism(path, {"N": "0.5", "p": "0.5"})
    assert read_prism(path, {"N": "2", "p": "0.5"}).n_states == 4


def test_parametric_model_is_refused():
    with pytest.raises(ModelError) as err:
        read_prism(EXAMPLES / "maze_2_par.prism")
    text = _one_line(err.value)
    assert "maze_2_par.prism: a parametric model" in text and "--const i=VALUE" in text


def test_parametric_drn_is_refused(tmp_path):
    program = stormpy.parse_prism_program(str(EXAMPLES / "maze_2_par.prism"))
    built = stormpy.build_model[stormpy.RationalFunction](
        program, options=stormpy.BuilderOptions(build_full=True))
    path = tmp_path / "par.drn"
    stormpy.io.export_to_drn(built, str(path))
    with pytest.raises(ModelError, match=r"par\.drn: a parametric model \(parameters i\)"):
        read_drn(path)


def test_syntax_errors_name_file_line_and_column(tmp_path):
    path = tmp_path / "bad.prism"
    path.write_text("pomdp\nobservables o endobservables\nmodule m\n  o : [0..1];\n"
                    "  [a] o=0 -> (o'=1)\n  [b] o=1 -> (o'=0);\nendmodule\n")
    with pytest.raises(ParseError) as err:
        read_prism(path)
    assert (err.value.file, err.value.line, err.value.column) == (str(path), 6, 4)
    assert _one_line(err.value) == f"{path}:6:4: expecting <numerical expression>"
    # Storm's exception says less than its log: the log's reason is added
    path.write_text("pomdp\nmodule m\n  o : [0..1];\n  o : [0..1];\n  [a] o=0 -> (o'=1);\n"
                    "endmodule\n")
    with pytest.raises(ParseError, match=r"Duplicate identifier 'o'"):
        read_prism(path)
    path.write_text("pomdp\nmodule m\n  o : [0..1];\n  [a] o=0 -> (z'=1);\nendmodule\n")
    with pytest.raises(ParseError, match=rf"^{path}: Unknown variable 'z'"):
        read_prism(path)
    with pytest.raises(ParseError, match="cannot read: No such file"):
        read_prism(tmp_path / "missing.prism")


def test_storm_log_stays_off_the_terminal(tmp_path, capfd):
    path = tmp_path / "bad.prism"
    path.write_text("pomdp\nmodule m\n  o : [0..1];\n  [a] o=0 -> (z'=1);\nendmodule\n")
    with pytest.raises(ParseError):
        read_prism(path)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_continuous_time_models_are_refused(tmp_path):
    path = tmp_path / "chain.prism"
    path.write_text("ctmc\nmodule m\n  o : [0..1];\n  [] o=0 -> 2.5:(o'=1);\n"
                    "  [] o=1 -> 3.5:(o'=0);\nendmodule\n")
    with pytest.raises(ModelError, match=r"chain\.prism: a CTMC; iltl reads discrete-time"):
        read_prism(path)


def test_without_stormpy_one_line_says_how_to_get_it(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "stormpy", None)
    with pytest.raises(StormError) as err:
        read_prism(MAZE)
    assert "needs stormpy: pip install stormpy" in _one_line(err.value)
    assert main(["info", str(MAZE)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "pip install stormpy" in lines[0]


def test_docstring_examples():
    import doctest

    import toolkit.prism

    result = doctest.testmod(toolkit.prism)
    assert result.failed == 0 and result.attempted >= 8


def test_parse_constants():
    assert parse_constants(["N=3,p=0.5", "slip=1/10"]) == {"N": "3", "p": "0.5", "slip": "1/10"}
    for bad in (["N"], ["N=3,"], ["=3"], ["N==3"], ["3N=2"], ["N=3", "N=4"]):
        with pytest.raises(ModelError, match="--const"):
            parse_constants(bad)


# -- fully observable models, choice indices ------------------------------------------------------


def test_mdp_and_dtmc_are_fully_observable(tmp_path):
    mdp = tmp_path / "walk.nm"
    mdp.write_text("mdp\nmodule m\n  x : [0..2];\n  [a] x<2 -> 0.5:(x'=x+1) + 0.5:(x'=x);\n"
                   "  [b] x>0 -> (x'=x-1);\n  [] x=2 -> true;\nendmodule\nlabel \"top\" = x=2;\n")
    m = read_prism(mdp)
    built = storm_build(mdp)
    assert m.actions == ("a", "b", NOLABEL) and m.observations == m.states
    assert np.array_equal(m.Z[0], np.eye(3)) and m.regions["top"] == (2,)
    assert_matches_storm(m, built)
    chain = tmp_path / "walk.pm"
    chain.write_text("dtmc\nmodule m\n  x : [0..2];\n  [] x<2 -> 0.5:(x'=x+1) + 0.5:(x'=x);\n"
                     "  [] x=2 -> true;\nendmodule\n")
    d = read_prism(chain)
    assert d.actions == ("step",) and d.n_observations == 3
    assert_matches_storm(d, storm_build(chain))


def test_two_choices_with_one_label_become_choice_indices(tmp_path):
    path = tmp_path / "twice.nm"
    path.write_text("mdp\nmodule m\n  x : [0..2];\n  [a] x=0 -> (x'=1);\n  [a] x=0 -> (x'=2);\n"
                    "  [b] x>0 -> (x'=0);\nendmodule\n")
    read = load_prism(path)
    assert read.actions_by == "index" and read.pomdp.actions == ("0", "1")
    assert any("same label" in note for note in read.notes)
    T = read.pomdp.T_dense()
    assert T[0, 0, 1] + T[1, 0, 1] == 1.0 and T[0, 0, 2] + T[1, 0, 2] == 1.0
    assert T[1, 1, 0] == 1.0  # state x=1 has one choice: action 1 plays it


# -- DRN -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["maze_2.prism", "3x3grid.prism"])
def test_drn_round_trip(tmp_path, name):
    path = EXAMPLES / name
    built = storm_build(path)
    out = tmp_path / "model.drn"
    options = stormpy.io.DirectEncodingExporterOptions()
    options.output_precision = 17
    stormpy.io.export_to_drn(built, str(out), options=options)
    a, b = read_prism(path), read_drn(out)
    assert a.actions == b.actions and dict(a.regions) == dict(b.regions)
    assert b.states == tuple(str(s) for s in range(a.n_states))  # DRN has no valuations
    assert np.array_equal(a.T_dense(), b.T_dense())
    assert np.array_equal(a.Z, b.Z) and np.array_equal(a.R, b.R)
    assert np.array_equal(a.p0, b.p0)
    assert_matches_storm(b, storm_build(out), reward="")


def test_from_storm_takes_a_built_model():
    built = storm_build(MAZE)
    read = from_storm(built, file="maze", discount=0.9)
    assert read.pomdp.discount == 0.9 and read.storm_choices == built.nr_choices


# -- random PRISM programs against Storm --------------------------------------------------------


@st.composite
def prism_pomdps(draw: st.DrawFn) -> str:
    """A random PRISM POMDP: positions x, an observation o that is a function of x, commands
    for some (position, action) pairs (the others missing, some positions without any: Storm
    then adds an unlabelled self-loop), rational probabilities, a label and a reward."""
    n = draw(st.integers(2, 5))
    obs = draw(st.lists(st.integers(0, 2), min_size=n, max_size=n))
    actions = draw(st.sampled_from([["a"], ["a", "b"], ["a", "b", "c"]]))
    x0 = draw(st.integers(0, n - 1))
    lines = ["pomdp", "observables o endobservables", "module m",
             f"  x : [0..{n - 1}] init {x0};", f"  o : [0..2] init {obs[x0]};"]
    rewards = []
    for x in range(n):
        for a in [*actions, ""]:
            if not draw(st.booleans()) or (a == "" and x % 2):
                continue
            k = draw(st.integers(1, 3))
            targets = draw(st.lists(st.integers(0, n - 1), min_size=k, max_size=k))
            weights = draw(st.lists(st.integers(1, 5), min_size=k, max_size=k))
            total = sum(weights)
            branches = " + ".join(f"{w}/{total}:(x'={t})&(o'={obs[t]})"
                                  for w, t in zip(weights, targets, strict=True))
            lines.append(f"  [{a}] x={x} -> {branches};")
            if a and draw(st.booleans()):
                rewards.append(f"  [{a}] x={x} : {draw(st.integers(1, 9))};")
    lines.append("endmodule")
    members = draw(st.sets(st.integers(0, n - 1)))
    lines.append('label "L" = ' + (" | ".join(f"x={x}" for x in sorted(members)) or "false")
                 + ";")
    rewards.append(f"  x={draw(st.integers(0, n - 1))} : {draw(st.integers(1, 9))}/2;")
    lines += ['rewards "r"', *rewards, "endrewards"]
    return "\n".join(lines) + "\n"


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(text=prism_pomdps())
def test_random_prism_programs_match_storms_matrix(tmp_path, text):
    path = tmp_path / "random.prism"
    path.write_text(text, encoding="utf-8")
    m = read_prism(path, reward="r")
    built = storm_build(path)
    assert m.n_observations == built.nr_observations
    assert_matches_storm(m, built, reward="r")
    labelled = tuple(int(s) for s in built.labeling.get_states("L"))
    assert m.regions.get("L", ()) == labelled


# -- the command line ------------------------------------------------------------------------------


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "toolkit.cli", *args], capture_output=True,
                          text=True, cwd=REPO, timeout=300)


def _assert_one_line_error(args: list[str], needle: str) -> None:
    res = _run(*args)
    assert res.returncode == 2, res.stderr
    assert res.stdout == "", res.stdout  # nothing of Storm's log either
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("iltl: error: ") and needle in lines[0], lines


def test_cli_info_with_constants(tmp_path, capsys):
    path = tmp_path / "undefined.prism"
    path.write_text(UNDEFINED, encoding="utf-8")
    assert main(["info", str(path), "--const", "N=3", "--const", "p=1/4", "--reward", "cost",
                 "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["states"] == 5 and info["storm"]["states"] == 5
    assert info["constants"] == {"N": "3", "p": "1/4"} and info["reward_model"] == "cost"
    assert info["regions"]["top"] and info["format"] == "prism"
    assert main(["info", str(path), "--const", "N=3,p=1/4", "--discount", "0.9"]) == 0
    out = capsys.readouterr().out
    assert "N=3, p=1/4" in out and "0.9" in out and "pick one of 'cost', 'other'" in out


def test_cli_info_maze(capsys):
    assert main(["info", str(MAZE), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["states"], info["observations"]) == (15, 8)
    assert info["storm"] == {"type": "POMDP", "states": 15, "choices": 54, "observations": 8}
    assert set(info["regions"]) == {"bad", "goal"} and info["reward_model"] == ""
    assert "the model's only one" in info["rewards"]


def test_load_model_dispatches_by_suffix(tmp_path):
    path = tmp_path / "undefined.pm"
    path.write_text(UNDEFINED, encoding="utf-8")
    assert load_model(str(path), constants={"N": "2", "p": "0.5"}).n_states == 4
    assert load_model(str(path), constants=["N=2,p=0.5"], discount=0.5).discount == 0.5
    assert load_model(str(EXAMPLES / "maze.drn")).n_observations == 8
    assert load_model("tiger", discount=0.5).discount == 0.5


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["info", "{undefined}"], "the constants N (int), p (rational) are undefined"),
        (["info", "{undefined}", "--const", "N"], "--const 'N': expected NAME=VALUE"),
        (["info", "{undefined}", "--const", "N=3,p=0.5", "--reward", "nope"],
         "no such reward structure (the model has: 'cost', 'other')"),
        (["info", "{undefined}", "--const", "N=x,p=0.5"], "--const N=x,p=0.5:"),
        (["info", str(EXAMPLES / "maze_2_par.prism")], "maze_2_par.prism: a parametric model"),
        (["info", "{bad}"], "bad.prism:2:1: "),
        (["info", "tiger", "--const", "N=1"], "--const is for PRISM models"),
        (["info", "tiger", "--reward", "r"], "--reward is for PRISM and DRN models"),
        (["info", str(MAZE), "--discount", "0"], "--discount must lie in (0, 1]"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, args, needle):
    undefined = tmp_path / "undefined.prism"
    undefined.write_text(UNDEFINED, encoding="utf-8")
    bad = tmp_path / "bad.prism"
    bad.write_text("pomdp\nfoo\n")
    files = {"undefined": str(undefined), "bad": str(bad)}
    _assert_one_line_error([a.format(**files) for a in args], needle)


def test_cli_verify_a_prism_model(capsys):
    formula = "!(P(bad) > 0.5) U (P(goal) > 0.5)"
    assert main(["verify", str(MAZE), "--policy", "action:south", "--formula", formula,
                 "--method", "exact", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    # always south (the first step plays the initial state's only choice, the placement):
    # the starts s2, s6 and s9 of the 13 go down the middle column into the goal s13; s0,
    # s5, s8, s4, s7, s10 and the bad corners end in a bad corner, s1 and s3 stay put
    assert res["lower"] == pytest.approx(3 / 13, abs=1e-12)
    assert res["upper"] == pytest.approx(3 / 13, abs=1e-12)


# -- acceptance: iltl's verified satisfaction within Storm's belief-exploration bounds ----------


def labels_are_observable(built: Any, labels: tuple[str, ...]) -> bool:
    obs = np.asarray(list(built.observations))
    for label in labels:
        marked = np.zeros(obs.size, dtype=bool)
        marked[[int(s) for s in built.labeling.get_states(label)]] = True
        if any(len(set(marked[obs == o].tolist())) > 1 for o in np.unique(obs)):
            return False
    return True


def test_learned_policy_within_storms_bounds_on_maze():
    built = storm_build(MAZE)
    assert labels_are_observable(built, ("bad", "goal"))
    prop = stormpy.parse_properties('Pmax=? [!"bad" U "goal"]')[0]
    lo = storm_pomdp.verify_with_belief_unfolding(built, prop).value
    hi = storm_pomdp.verify_with_belief_discretization(built, prop, 4).value
    assert 0.0 < lo <= hi + 1e-12 < 1.0  # starts in the bad corners (2 of 13) always fail
    m = read_prism(MAZE)
    P = product(m, translate(parse("!(P(bad) > 0.5) U (P(goal) > 0.5)")))
    res = learn_verified(P, rng=np.random.default_rng(0), max_seconds=15)
    assert res.lower <= res.upper
    assert res.upper <= hi + 1e-9, "a verified bound above Storm's sound upper bound"
    assert res.lower >= lo - 0.02


def _maze_drn() -> str:
    from stormpy.examples import files

    return Path(files.drn_pomdp_maze).read_text()


@pytest.mark.parametrize("mutate, needle", [
    (lambda t: t.replace("state 1 {1}", "state 1 {-1}", 1), "observation class {-1}"),
    (lambda t: t.replace("state 1 {1}", "state 1 {1e400}", 1), "observation class {1e400}"),
    (lambda t: t.replace("action east", "action e\udcffst", 1), "not UTF-8"),
    (lambda t: t.replace("state 0 {6} init", "state 0 {6} i north nit", 1), "cannot map"),
    (lambda t: t.replace("state 2 {", "state 99 {", 1), ""),
])
def test_malformed_drn_files_are_one_line(tmp_path, mutate, needle):
    # Found by benchmarks/fuzz_readers.py: Storm's parser built gigabytes for {-1}, and
    # non-UTF-8 names or a doubled label escaped as UnicodeDecodeError or RuntimeError.
    from toolkit.errors import IltlError

    f = tmp_path / "m.drn"
    f.write_bytes(mutate(_maze_drn()).encode("utf-8", "surrogateescape"))
    with pytest.raises(IltlError) as e:
        read_drn(f)
    assert "\n" not in str(e.value) and str(f) in str(e.value) and needle in str(e.value)


def test_an_unknown_reward_structure_of_a_drn_file_is_named_as_such():
    # The guard around what Storm builds from a DRN file must not rewrap iltl's own errors.
    from stormpy.examples import files

    from toolkit.errors import ModelError

    with pytest.raises(ModelError) as e:
        read_drn(files.drn_pomdp_maze, reward="nope")
    assert "--reward nope: no such reward structure" in str(e.value)
    assert "cannot map" not in str(e.value)
