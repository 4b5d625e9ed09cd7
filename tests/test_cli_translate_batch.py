"""``iltl translate -F FILE``, ``--stats`` and the translator's budgets on the command line:
files of formulas, one a line, with the same options for each; all-or-nothing automata, or a
table with one row per formula whose failures do not stop the batch."""

from __future__ import annotations

import csv
import io
import json
import os
import re
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from automata.hoa import from_hoa
from automata.translator import translate
from toolkit import cli
from toolkit.cli import STATS_COLUMNS, main

REPO = Path(__file__).resolve().parents[1]

FIVE = [
    "G F a & G F b",
    "F G (P(S1) < 0.1) | F G (P(S2) > 0.8)",
    "G (a -> F b)",
    "a U (b & X c)",
    "(F G p0 | G F q0) & (F G p1 | G F q1)",
]

#: A formula whose translation takes minutes (16384 states): any tiny budget stops it.
SLOW = " & ".join(f"F p{i}" for i in range(14))


def _run(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])])}
    return subprocess.run([sys.executable, "-m", "toolkit.cli", *args], input=stdin,
                          capture_output=True, text=True, cwd=REPO, env=env, timeout=300)


def _one_line_error(stderr: str, *needles: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("iltl: error: "), stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


@cache
def _expected(formula: str) -> dict[str, object]:
    """The stats columns of ``translate(formula)`` (all but file, line and seconds)."""
    a = translate(formula)
    return {
        "formula": formula,
        "states": a.n_states,
        "edges": sum(len(es) for es in a.edges),
        "epsilon": sum(len(ts) for ts in a.epsilon),
        "accepting": len(a.accepting),
        "aps": a.n_aps,
        "deterministic": a.is_deterministic,
        "status": "ok",
    }


def _csv_rows(text: str) -> list[dict[str, object]]:
    """CSV rows with the numbers and booleans converted back (empty cells: None)."""
    reader = csv.DictReader(io.StringIO(text))
    assert tuple(reader.fieldnames or ()) == STATS_COLUMNS
    rows: list[dict[str, object]] = []
    for r in reader:
        row: dict[str, object] = dict(r)
        for c in ("line", "states", "edges", "epsilon", "accepting", "aps"):
            row[c] = int(r[c]) if r[c] else None
        row["deterministic"] = {"true": True, "false": False, "": None}[r["deterministic"]]
        row["seconds"] = float(r["seconds"]) if r["seconds"] else None
        rows.append(row)
    return rows


def _without_timing(row: dict[str, object]) -> dict[str, object]:
    return {k: v for k, v in row.items() if k not in ("file", "line", "seconds")}


@pytest.fixture
def five(tmp_path: Path) -> Path:
    f = tmp_path / "five.ltl"
    f.write_text("\n".join(FIVE) + "\n", encoding="utf-8")
    return f


# -- automata ----------------------------------------------------------------------------------


def test_a_file_of_five_formulas_gives_a_stream_of_five_automata(five, capsys):
    assert main(["translate", "-F", str(five)]) == 0
    out = capsys.readouterr().out
    automata = [c.strip() + "\n--END--" for c in out.split("--END--") if c.strip()]
    assert len(automata) == 5 and out.count("HOA: v1") == 5
    for formula, text in zip(FIVE, automata, strict=True):
        alone = translate(formula)
        assert text == alone.to_hoa()
        assert f"States: {alone.n_states}\n" in text
        assert from_hoa(text).n_aps == alone.n_aps  # each reads back


def test_json_is_a_list_and_text_is_separated_by_blank_lines(five, capsys):
    assert main(["translate", "-F", str(five), "--format", "json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["states"] for d in data] == [_expected(f)["states"] for f in FIVE]
    assert main(["translate", "-F", str(five), "--format", "text"]) == 0
    blocks = capsys.readouterr().out.split("\n\n")
    assert len(blocks) == 5 and all(b.startswith("LDBA for") for b in blocks)


def test_automata_go_to_the_output_file_whole(five, tmp_path, capsys):
    out = tmp_path / "all.hoa"
    assert main(["translate", "-F", str(five), "-o", str(out)]) == 0
    assert capsys.readouterr().out == ""
    assert out.read_text().count("--END--") == 5


def test_repeated_files_are_read_in_order(five, tmp_path, capsys):
    other = tmp_path / "other.ltl"
    other.write_text("F a\n", encoding="utf-8")
    assert main(["translate", "-F", str(other), "-F", str(five), "--stats=json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(Path(r["file"]).name, r["line"]) for r in rows] == [
        ("other.ltl", 1), *(("five.ltl", i) for i in range(1, 6))]


# -- --stats -----------------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["csv", "json"])
def test_stats_rows_match_translate(fmt, five, capsys):
    assert main(["translate", "-F", str(five), f"--stats={fmt}"]) == 0
    out = capsys.readouterr().out
    rows = json.loads(out) if fmt == "json" else _csv_rows(out)
    assert [r["line"] for r in rows] == [1, 2, 3, 4, 5]
    assert all(r["file"] == str(five) for r in rows)
    assert [_without_timing(r) for r in rows] == [_expected(f) for f in FIVE]
    assert all(isinstance(r["seconds"], float) and r["seconds"] >= 0 for r in rows)
    if fmt == "json":
        assert list(rows[0]) == list(STATS_COLUMNS)


def test_bare_stats_is_csv_and_goes_to_the_output_file(five, tmp_path, capsys):
    table = tmp_path / "t.csv"
    assert main(["translate", "-F", str(five), "--stats", "-o", str(table)]) == 0
    assert capsys.readouterr().out == ""
    assert len(_csv_rows(table.read_text())) == 5


def test_stats_of_one_formula_argument(capsys):
    assert main(["translate", "G F a & G F b", "--stats"]) == 0
    (row,) = _csv_rows(capsys.readouterr().out)
    assert row["file"] == "formula" and row["line"] == 1
    assert _without_timing(row) == _expected("G F a & G F b")


def test_comments_and_blank_lines_are_skipped_and_lines_numbered(tmp_path, capsys):
    f = tmp_path / "c.ltl"
    f.write_bytes(b"# header\n\n   \nG a\r\n  # indented comment\n\tF b  \n\n")
    assert main(["translate", "-F", str(f), "--stats=json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["line"], r["formula"], r["status"]) for r in rows] == [
        (4, "G a", "ok"), (6, "F b", "ok")]


def test_standard_input(monkeypatch, capsys):
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(b"G a\n# c\nF b\n")))
    assert main(["translate", "-F", "-", "--stats=json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["file"], r["line"], r["formula"]) for r in rows] == [
        ("<stdin>", 1, "G a"), ("<stdin>", 3, "F b")]


def test_standard_input_of_a_process():
    res = _run("translate", "-F", "-", stdin="\n".join(FIVE[:3]) + "\n")
    assert res.returncode == 0, res.stderr
    assert res.stdout.count("--END--") == 3 and res.stderr == ""


def test_ap_definitions_apply_to_every_formula_that_has_the_name(tmp_path, capsys):
    f = tmp_path / "ap.ltl"
    f.write_text("G F hi\nF G (hi | lo)\nG a\n", encoding="utf-8")
    args = ["translate", "-F", str(f), "--ap", "hi=P(goal) > 0.8", "--ap", "lo=P(goal) < 0.1"]
    assert main([*args, "--format", "json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["aps"] for d in data] == [["P(goal) > 0.8"], ["P(goal) > 0.8", "P(goal) < 0.1"],
                                        ["a"]]
    assert main([*args, "--ap", "nowhere=P(x) < 1"]) == 2
    _one_line_error(capsys.readouterr().err, "--ap nowhere: no formula has a proposition")


def test_the_bdd_packages_give_the_same_table(five, capsys):
    from automata.bdd import _cudd_available

    tables = []
    for backend in ("python", "cudd") if _cudd_available() else ("python",):
        assert main(["translate", "-F", str(five), "--stats=json", "--bdd", backend]) == 0
        tables.append([_without_timing(r) for r in json.loads(capsys.readouterr().out)])
    assert all(t == tables[0] for t in tables)


# -- bad lines, bad files, bad options ---------------------------------------------------------


def test_a_bad_line_stops_the_automata_and_leaves_the_output_alone(tmp_path):
    f = tmp_path / "bad.ltl"
    f.write_text("G a\n# fine so far\nF (b U\nG F c\n", encoding="utf-8")
    out = tmp_path / "out.hoa"
    out.write_text("what was there\n")
    res = _run("translate", "-F", str(f), "-o", str(out))
    assert res.returncode == 2
    _one_line_error(res.stderr, f"{f}:3:7: unexpected end of formula")
    assert out.read_text() == "what was there\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.ltl", "out.hoa"]  # no temp file
    res = _run("translate", "-F", str(f))
    assert res.returncode == 2 and res.stdout == ""


def test_the_column_of_an_indented_bad_line_is_the_files(tmp_path, capsys):
    f = tmp_path / "indented.ltl"
    f.write_text("G a\n    G (a U\n", encoding="utf-8")
    assert main(["translate", "-F", str(f)]) == 2
    _one_line_error(capsys.readouterr().err, f"{f}:2:11:")


def test_with_stats_a_bad_line_is_a_row_and_the_others_are_ok(tmp_path, capsys):
    f = tmp_path / "bad.ltl"
    f.write_text(f"{FIVE[0]}\nF (b U\n{FIVE[2]}\n", encoding="utf-8")
    table = tmp_path / "t.json"
    assert main(["translate", "-F", str(f), "--stats=json", "-o", str(table)]) == 2
    _one_line_error(capsys.readouterr().err, "1 of 3 formulas failed")
    rows = json.loads(table.read_text())
    assert [r["line"] for r in rows] == [1, 2, 3]
    assert rows[1]["status"].startswith(f"FormulaSyntaxError: {f}:2:7: unexpected end")
    assert rows[1]["states"] is None and rows[1]["deterministic"] is None
    assert [_without_timing(rows[i]) for i in (0, 2)] == [_expected(FIVE[0]),
                                                         _expected(FIVE[2])]


def test_with_stats_a_limit_is_a_row_and_the_batch_goes_on(tmp_path, capsys):
    f = tmp_path / "big.ltl"
    big = " & ".join(f"(F G p{i} | G F q{i})" for i in range(4))
    f.write_text(f"G a\n{big}\nF b\n", encoding="utf-8")
    assert main(["translate", "-F", str(f), "--stats", "--state-limit", "5"]) == 2
    captured = capsys.readouterr()
    rows = _csv_rows(captured.out)
    assert [r["status"] for r in rows][::2] == ["ok", "ok"]
    assert str(rows[1]["status"]).startswith("TranslationLimitError: ")
    assert "state limit of 5" in str(rows[1]["status"])
    assert rows[1]["seconds"] is not None


def test_without_stats_a_limit_names_the_line(tmp_path, capsys):
    f = tmp_path / "big.ltl"
    f.write_text("G a\n" + " & ".join(f"(F G p{i} | G F q{i})" for i in range(4)) + "\n")
    assert main(["translate", "-F", str(f), "--state-limit", "5"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    _one_line_error(captured.err, f"{f}:2: ", "state limit of 5")


def test_a_tiny_time_limit_stops_a_long_translation():
    # SLOW takes minutes; the budget is checked at every new state
    res = _run("translate", SLOW, "--time-limit", "0.001")
    assert res.returncode == 2 and res.stdout == ""
    _one_line_error(res.stderr, "time limit of 0.001 s", "--time-limit")


def test_a_tiny_time_limit_is_a_budget_row(tmp_path, capsys):
    f = tmp_path / "slow.ltl"
    f.write_text(f"G a\n{SLOW}\n", encoding="utf-8")
    assert main(["translate", "-F", str(f), "--stats=json", "--time-limit", "0.001"]) == 2
    rows = json.loads(capsys.readouterr().out)
    assert [r["line"] for r in rows] == [1, 2]  # (G a may or may not fit in 0.001 s)
    assert rows[1]["status"].startswith("TranslationBudgetError: the translation ran past its "
                                        "time limit of 0.001 s")


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--time-limit", "0"], "argument --time-limit: expected a positive number"),
        (["--time-limit", "nan"], "argument --time-limit"),
        (["--time-limit", "soon"], "argument --time-limit"),
        (["--memory-limit", "-1"], "argument --memory-limit: expected a positive number"),
        (["--state-limit", "0"], "argument --state-limit: expected a positive integer"),
        (["--bdd", "sylvan"], "argument --bdd: invalid choice"),
        (["--stats", "xml"], "argument --stats: invalid choice"),
    ],
)
def test_bad_limits_and_choices_are_refused(args, needle, five):
    res = _run("translate", "-F", str(five), *args)
    assert res.returncode == 2 and res.stdout == ""
    _one_line_error(res.stderr, needle)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["G a", "-F", "{five}"], "give a FORMULA or -F FILE, not both"),
        ([], "give a FORMULA, or -F FILE"),
        (["-F", "{five}", "--format", "png", "-o", "x.png"], "--format png holds one picture"),
        (["-F", "{five}", "-o", "{tmp}/x.svg"], "--format svg holds one picture"),
        (["-F", "{five}", "--stats", "--format", "hoa"], "--stats writes a table"),
        (["-F", "{tmp}/missing.ltl"], "missing.ltl: cannot read: No such file"),
        (["-F", "{tmp}"], "cannot read"),
        (["-F", "-", "-F", "-"], "standard input can be read only once"),
        (["-F", "{five}", "--simplex"], "--simplex needs --model"),
    ],
)
def test_bad_batches_are_one_line_and_exit_2(args, needle, five, tmp_path):
    args = [a.format(five=five, tmp=tmp_path) for a in args]
    res = _run("translate", *args, stdin="")
    assert res.returncode == 2 and res.stdout == ""
    _one_line_error(res.stderr, needle.format(tmp=tmp_path))
    assert not (tmp_path / "x.svg").exists()


def test_a_file_that_is_not_utf8_is_named(tmp_path, capsys):
    f = tmp_path / "latin1.ltl"
    f.write_bytes("G a\nF (P(caf\u00e9) > 0.5)\n".encode("latin-1"))
    assert main(["translate", "-F", str(f)]) == 2
    _one_line_error(capsys.readouterr().err, f"{f}:2: not UTF-8")


def test_an_empty_file_gives_an_empty_output(tmp_path, capsys):
    f = tmp_path / "empty.ltl"
    f.write_text("# nothing\n\n", encoding="utf-8")
    assert main(["translate", "-F", str(f)]) == 0
    assert capsys.readouterr().out == ""
    assert main(["translate", "-F", str(f), "--stats=json"]) == 0
    assert json.loads(capsys.readouterr().out) == []


# -- progress ----------------------------------------------------------------------------------


def test_progress_goes_to_a_terminal_only(five, capsys, monkeypatch):
    assert main(["translate", "-F", str(five), "--stats"]) == 0
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(cli, "_stderr_is_tty", lambda: True)
    assert main(["translate", "-F", str(five), "--stats"]) == 0
    captured = capsys.readouterr()
    progress = captured.err.strip().splitlines()
    assert [line.split(" ", 2)[1] for line in progress] == [f"[{i}/5]" for i in range(1, 6)]
    assert f"{five}:3: {FIVE[2]}" in progress[2]
    assert "[1/5]" not in captured.out and len(_csv_rows(captured.out)) == 5
    assert main(["translate", FIVE[0], "--stats"]) == 0  # one formula: no progress
    assert capsys.readouterr().err == ""


# -- property: the rows are the formula lines, one to one ---------------------------------------

_POOL = ["G a", "F b", "G F a", "a U b", "X (a & b)", "F G !a", "G (a -> F b)", "true"]
_NOISE = ["", "   ", "# a comment", "  # indented", "\t"]


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(st.sampled_from(_POOL).map(lambda f: ("f", f)),
                          st.sampled_from(_NOISE).map(lambda n: ("n", n))), max_size=10),
       st.sampled_from(["csv", "json"]))
def test_stats_rows_are_the_formula_lines(tmp_path_factory, lines, fmt):
    folder = tmp_path_factory.mktemp("prop")
    src, table = folder / "f.ltl", folder / "t.out"
    src.write_text("".join(f"  {text}\n" if kind == "f" else f"{text}\n"
                           for kind, text in lines), encoding="utf-8")
    assert main(["translate", "-F", str(src), f"--stats={fmt}", "-o", str(table)]) == 0
    out = table.read_text(encoding="utf-8")
    rows = json.loads(out) if fmt == "json" else _csv_rows(out)
    expected = [(i, text) for i, (kind, text) in enumerate(lines, start=1) if kind == "f"]
    assert [(r["line"], r["formula"]) for r in rows] == expected
    assert [_without_timing(r) for r in rows] == [_expected(text) for _, text in expected]


# -- the example of docs/cli.md ------------------------------------------------------------------


def test_the_docs_example_runs_as_written(tmp_path):
    doc = (REPO / "docs" / "cli.md").read_text(encoding="utf-8")
    section = doc[doc.index("## `iltl translate`"):]
    section = section[:section.index("\n## ", 1)]
    script = re.search(r"```sh\n(.*?)```", section, re.DOTALL)
    shown = re.search(r"```text\n(.*?)```", section, re.DOTALL)
    assert script and shown
    iltl = f'iltl() {{ "{sys.executable}" -m toolkit.cli "$@"; }}\n'
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    res = subprocess.run(["bash", "-c", iltl + script.group(1)], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2  # as the comment says: line 5 does not parse

    def masked(text: str) -> list[list[str]]:  # the seconds vary
        rows = list(csv.reader(io.StringIO(text)))
        return [r[:9] + r[10:] for r in rows]

    assert masked(res.stdout) == masked(shown.group(1))
    assert "iltl: error: 1 of 3 formulas failed (see the status column)" in section
    assert res.stderr.strip() == "iltl: error: 1 of 3 formulas failed (see the status column)"
    res = subprocess.run(["bash", "-c", iltl + "iltl translate -F formulas.txt -o all.hoa"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and not (tmp_path / "all.hoa").exists()
    assert res.stderr.strip() in " ".join(section.split())
