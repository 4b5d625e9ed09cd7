"""Hostile input gives a clean error in bounded time: no code execution, hang or crash.

Also checks that ``import automata`` stays cheap and that the docs' examples parse.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import automata
from automata import FormulaSyntaxError, parse, to_text
from toolkit.errors import ParseError

ROOT = Path(__file__).resolve().parents[2]

HOSTILE = {
    "python code": "__import__('os').system('true')",
    "python call": '__import__("os").system("true")',
    "dunder chain": "().__class__.__bases__[0].__subclasses__()",
    "lambda": "lambda: 0",
    "10,000 nested parentheses": "(" * 10_000 + "p" + ")" * 10_000,
    "10,000 nested brackets in b[]": "b" + "[" * 10_000 + "s" + "]" * 10_000 + " > 0",
    "1 MB formula": "p & " * 250_000 + "p",
    "deep X chain": "X " * 20_000 + "p",
    "deep negation chain": "!" * 50_000 + "p",
    "deep until chain": "p U " * 20_000 + "p",
    "deep power chain": "b[a]" + "^b[a]" * 5_000 + " > 0",
    "deep unary minus": "-" * 50_000 + "b[a] > 0",
    "deep function nesting": "exp(" * 900 + "b[a]" + ")" * 900 + " > 0",
    "huge power": "P(a) < 9^9^9^9",
    "huge product": "P(a) < " + "*".join(["2^4000"] * 2_000),
    "long literal": "P(a) < " + "9" * 50_000,
    "huge exponent": "P(a) < 1e999999999",
    "huge bound": "F[0:" + "9" * 5_000 + "] p",
    "huge X count": "X[999999999999] p",
    "nul byte": "p \x00 q",
    "unterminated string": 'P("abc) > 0',
    "control characters": "\x1b[31m p",
    "unicode": "p ∧ q",
}


@pytest.mark.parametrize("name", list(HOSTILE))
def test_hostile_input_is_a_clean_error(name: str) -> None:
    text = HOSTILE[name]
    with pytest.raises(FormulaSyntaxError) as info:
        parse(text)
    err = info.value
    assert isinstance(err, ParseError)
    lines = str(err).splitlines()
    assert len(lines) == 3 and "^" in lines[2]
    assert len(lines[1]) < 100  # the excerpt is a window, not the whole formula


def test_long_but_legal_formula_parses_in_bounded_time() -> None:
    text = "p & " * 20_000 + "p"  # 80,000 characters, under the limit
    f = parse(text)  # (its time is measured in benchmarks/, not asserted)
    assert len(f.args) == 20_001
    assert parse(to_text(f)) == f


def test_limits_are_configurable() -> None:
    with pytest.raises(FormulaSyntaxError, match="limit is 10"):
        parse("p & q & r & s", max_length=10)
    with pytest.raises(FormulaSyntaxError, match="deeper than 3"):
        parse("X X X X p", max_depth=3)
    with pytest.raises(FormulaSyntaxError, match="brackets nested deeper than 2"):
        parse("(((p)))", max_depth=2)
    assert parse("X X X X p", max_depth=10).depth == 5


def test_no_code_runs(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    payload = f"__import__('pathlib').Path({str(marker)!r}).touch()"
    for text in (payload, f"P(a) < {payload}", f"b[{payload}] > 0", f'"{payload}"'):
        try:
            parse(text)
        except FormulaSyntaxError:
            pass
    assert not marker.exists()


def test_import_is_cheap() -> None:
    # cheap means: the heavy packages are imported lazily (the time itself is not asserted)
    code = (
        "import sys; import automata; "
        "print(sorted(m for m in ('sympy', 'lark') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    )
    assert out.stdout.strip() == "[]", out.stdout
    assert set(automata.__all__) <= set(dir(automata))


def test_docs_examples_parse() -> None:
    doc = (ROOT / "docs" / "language.md").read_text()
    block = doc.split("## Examples from robotics", 1)[1].split("```", 2)[1]
    lines = [ln for ln in block.splitlines() if ln.strip() and not ln.startswith("#")]
    assert len(lines) >= 8
    for line in lines:
        f = parse(line)
        assert parse(to_text(f)) == f
