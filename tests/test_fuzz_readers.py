"""Fuzzing of the readers (issue 15): mutated inputs load or end in one clean IltlError line.

A few hundred cases with a fixed seed; ``benchmarks/fuzz_readers.py`` runs 10,000 per reader.
The .pomdp seeds include the small files of ../shared/models/ when it is present (the built-in
domains' files otherwise); PRISM and DRN are skipped when stormpy does not import.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from toolkit.cli import main

REPO = Path(__file__).resolve().parents[1]
SEED = 20260115
CASES = {"pomdp": 80, "hoa": 60, "iltl": 60, "learned": 60, "fsc": 40, "sarsop": 40,
         "prism": 30, "drn": 30}


def _fuzz() -> ModuleType:
    name = "iltl_fuzz_readers"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, REPO / "benchmarks" / "fuzz_readers.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("reader", list(CASES))
def test_mutated_inputs_load_or_fail_cleanly(reader: str, tmp_path: Path) -> None:
    fz = _fuzz()
    r = fz.build_reader(reader, tmp_path / "seeds", max_seed_bytes=20_000, max_shared=25)
    if r is None:
        pytest.skip("stormpy does not import")
    st = fz.run_reader(r, CASES[reader], seed=SEED, timeout=10.0, memory_mb=2048,
                       work=tmp_path / "cases")
    assert st.cases == CASES[reader]
    bad = [e for e in st.examples if e[1] in fz.FAILURES]
    assert not bad, "\n".join(f"#{i} {o} [{m}] {w}" for i, o, m, w in bad[:10])
    assert st.counts.get("error", 0) + st.counts.get("error, no line", 0) > 0


def test_mutations_are_reproducible() -> None:
    fz = _fuzz()
    data = b"discount: 0.95\nstates: 2\nT: listen\nidentity\n"
    runs = [fz.mutate(data, np.random.default_rng([1, 2, k]))[0] for k in range(20)]
    again = [fz.mutate(data, np.random.default_rng([1, 2, k]))[0] for k in range(20)]
    assert runs == again and len(set(runs)) > 10


# -- the command line: exit 2 and exactly one line "iltl: error: ..." ----------------------------


def _one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, (argv, err)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("iltl: error: "), err
    return lines[0]


def test_cli_info_mutated_pomdp(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["domain", "tiger", "-o", str(tmp_path / "t.pomdp")]) == 0
    capsys.readouterr()
    data = (tmp_path / "t.pomdp").read_bytes()
    bad = [data.replace(b"discount: ", b"discount: nan "), data[: len(data) // 2],
           data.replace(b"states:", b"states: -1 "), b"\xff\xfe" + data.decode().encode("utf-16"),
           data.replace(b"0.85", b"1e400", 1),
           b"discount: 0.9\nstates: 1" + b"0" * 30 + b"\nactions: 1\nobservations: 1\n",
           b"discount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nT: 0 : " + b"9" * 5000]
    for k, b in enumerate(bad):
        f = tmp_path / f"m{k}.pomdp"
        f.write_bytes(b)
        assert str(f) in _one_line_exit_2(["info", str(f)], capsys)


def test_cli_translate_mutated_hoa(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from automata.translator import translate

    data = translate("G(a -> F b)").to_hoa().encode()
    bad = [data[: len(data) // 2], data.replace(b"States:", b"States: -3 "),
           data.replace(b"--END--", b""), data.replace(b"Start: 0", b"Start: 99999999999999999"),
           data.replace(b"AP:", b"AP: 1e400")]
    for k, b in enumerate(bad):
        f = tmp_path / f"m{k}.hoa"
        f.write_bytes(b)
        assert str(f) in _one_line_exit_2(["translate", str(f)], capsys)


def test_cli_translate_hoa_not_utf8(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from automata.translator import translate

    f = tmp_path / "latin.hoa"
    f.write_bytes(b"\xff" + translate("G(a -> F b)").to_hoa().encode())
    assert f"{f}:1:1: not UTF-8" in _one_line_exit_2(["translate", str(f)], capsys)


def _verify(policy: Path) -> list[str]:
    return ["verify", "tiger", "--policy", str(policy), "--formula", "true", "--method", "exact"]


def test_cli_verify_mutated_fsc(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = json.dumps(_fuzz().TIGER_FSC)
    bad = [text[:-5], text.replace('"initial": 0', '"initial": 1e400'),
           text.replace('"initial": 0', '"initial": -1'), text.replace("listen", "jump"),
           text.replace(": 1", ": NaN"), "\x00" + text]
    for k, b in enumerate(bad):
        f = tmp_path / f"m{k}.json"
        f.write_text(b)
        assert str(f) in _one_line_exit_2(_verify(f), capsys)
    f = tmp_path / "utf16.json"
    f.write_bytes(text.encode("utf-16"))
    assert str(f) in _one_line_exit_2(_verify(f), capsys)


def test_cli_verify_mutated_sarsop(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from toolkit.policy import alpha_policy, write_sarsop_policy

    good = tmp_path / "good.policy"
    write_sarsop_policy(alpha_policy([[-1.5, 10.0], [10.0, -1.5]], [1, 2]), good, "tiger")
    data = good.read_bytes()
    bad = [data[: len(data) // 2], data.replace(b'action="1"', b'action="1e400"'),
           data.replace(b'action="1"', b'action="-1"'), data.replace(b"10", b"nan 7", 1),
           data.replace(b"10", b"abc", 1), b"\x00" + data,
           data.replace(b'action="1"', b'action="' + b"9" * 30 + b'"')]
    for k, b in enumerate(bad):
        f = tmp_path / f"m{k}.policy"
        f.write_bytes(b)
        assert str(f) in _one_line_exit_2(_verify(f), capsys)


def test_cli_verify_mutated_learned_policy(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    pol = tmp_path / "p.json"
    assert main(["solve", "tiger", "--formula", "true", "--budget", "1", "-o", str(pol)]) == 0
    capsys.readouterr()
    npz = pol.with_suffix(".npz")
    meta, arrays = pol.read_text(), npz.read_bytes()
    bad_json = [meta[: len(meta) // 2], meta.replace('"tau": ', '"tau": "x", "t": '),
                meta.replace('"patience": ', '"patience": 1e400, "p": '),
                meta.replace('"version": 1', '"version": -1')]
    for b in bad_json:
        pol.write_text(b)
        npz.write_bytes(arrays)
        assert str(pol) in _one_line_exit_2(_verify(pol), capsys)
    pol.write_text(meta)
    for z in (arrays[: len(arrays) // 2], arrays[:30] + b"\x00" * 40 + arrays[70:], b""):
        npz.write_bytes(z)
        assert str(npz) in _one_line_exit_2(_verify(pol), capsys)
