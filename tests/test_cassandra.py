"""The Cassandra .pomdp reader and writer."""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import toolkit.cassandra as cas
from tests.conftest import MODELS, random_model
from toolkit.cassandra import PomdpFileWarning, format_pomdp, parse_pomdp, read_pomdp, write_pomdp
from toolkit.errors import ModelError, ParseError

# -- every shared model file ----------------------------------------------------------------------

MODEL_FILES = sorted(
    [*MODELS.glob("*/*.pomdp"), *MODELS.glob("*/*.POMDP")] if MODELS.exists() else []
)
BIG = {"RockSample_7_8.pomdp", "RockSample_5_7.pomdp"}  # covered by the benchmark and a slow test
# Files with a genuine error: the reader must reject them with the right position.
MALFORMED = {"floatreset.v0.pomdp": (41, 1, "found 'OO'")}


def _inventory() -> dict[str, dict[str, str]]:
    inv = MODELS / "INVENTORY.tsv"
    out = {}
    if inv.exists():
        for row in csv.reader(inv.open(), delimiter="\t"):
            out[row[0]] = dict(kv.split("=", 1) for kv in row[2:6])
    return out


INVENTORY = _inventory()


def _load_any(path: Path):
    """Strictly if the file is exact, else with renormalize=True after a clear strict error."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PomdpFileWarning)
        try:
            return read_pomdp(path), False
        except ModelError as e:
            assert "renormalize" in str(e) and str(path) in str(e)
            return read_pomdp(path, renormalize=True), True


@pytest.mark.skipif(not MODEL_FILES, reason="../shared/models is not available")
@pytest.mark.parametrize(
    "path", [p for p in MODEL_FILES if p.name not in BIG], ids=lambda p: f"{p.parent.name}/{p.name}"
)
def test_every_shared_file_loads_and_round_trips(path: Path, tmp_path: Path):
    if path.name in MALFORMED:
        line, col, found = MALFORMED[path.name]
        with pytest.raises(ParseError) as e:
            read_pomdp(path)
        assert (e.value.line, e.value.column) == (line, col) and found in str(e.value)
        return
    model, _ = _load_any(path)
    key = f"{path.parent.name}/{path.name}"
    if key in INVENTORY:  # sizes as recorded independently in INVENTORY.tsv
        inv = INVENTORY[key]
        assert (model.n_states, model.n_actions, model.n_observations) == (
            int(inv["S"]), int(inv["A"]), int(inv["O"]))
        if inv["disc"] != "None":
            assert model.discount == pytest.approx(float(inv["disc"]))
    out = tmp_path / "again.pomdp"
    write_pomdp(model, out)
    again = read_pomdp(out)
    assert again.allclose(model, atol=0.0)
    assert again.is_sparse == model.is_sparse


@pytest.mark.slow
def test_rocksample_7_8_loads_sparse():
    path = MODELS / "zmdp_generated" / "RockSample_7_8.pomdp"
    if not path.exists():
        pytest.skip("RockSample_7_8.pomdp is not available")
    m = read_pomdp(path)
    assert (m.n_states, m.n_actions, m.n_observations) == (12545, 13, 2)
    assert m.is_sparse and m.nnz == 163085


def test_tiger_file_semantics():
    path = MODELS / "cassandra_paynt" / "tiger.95.pomdp"
    if not path.exists():
        pytest.skip("tiger.95.pomdp is not available")
    m = read_pomdp(path)
    a = m.action_index("listen")
    np.testing.assert_allclose(m.Z[a], [[0.85, 0.15], [0.15, 0.85]])
    np.testing.assert_allclose(m.R, [[-1, -1], [-100, 10], [10, -100]])
    np.testing.assert_allclose(m.p0, [0.5, 0.5])


# -- the format, feature by feature ---------------------------------------------------------------

HEAD = "discount: 0.9\nvalues: reward\nstates: a b c\nactions: x y\nobservations: o p\n"


def _parse(body: str, head: str = HEAD, **kw):
    return parse_pomdp(head + body, file="t.pomdp", **kw)


IDENT = "T: * identity\nO: * uniform\n"


@pytest.mark.parametrize(
    ("start", "p0"),
    [
        ("start: 0.2 0.3 0.5", [0.2, 0.3, 0.5]),
        ("start: b", [0, 1, 0]),
        ("start: 2", [0, 0, 1]),
        ("start: uniform", [1 / 3] * 3),
        ("start include: a c", [0.5, 0, 0.5]),
        ("start exclude: 0", [0, 0.5, 0.5]),
        ("", [1 / 3] * 3),
    ],
)
def test_start_forms(start, p0):
    m = _parse(start + "\n" + IDENT)
    np.testing.assert_allclose(m.p0, p0)


def test_transition_forms_wildcards_and_override_order():
    body = """
T: * : * : * 0
T: x : a : b 1.0          # single entry
T: x : b
0.25 0.25 0.5
T: x : c uniform
T: y identity
T: y : * : * 0
T: y : * : c 1
T: y : c reset
start: uniform
"""
    with pytest.raises(ParseError, match="'start:' must come before"):
        _parse(body + IDENT)
    body = body.replace("start: uniform\n", "")
    m = _parse("start: 0.5 0.5 0\n" + body + "O: * uniform\n")
    x, y = m.T_dense()
    np.testing.assert_allclose(x, [[0, 1, 0], [0.25, 0.25, 0.5], [1 / 3] * 3])
    np.testing.assert_allclose(y, [[0, 0, 1], [0, 0, 1], [0.5, 0.5, 0]])


def test_matrix_forms_and_counts():
    head = "discount: 0.5\nstates: 2\nactions: 1\nobservations: 3\n"
    body = "T: 0\n0.1 0.9\n1 0\nO: 0\n1 0 0\n0 0.5 0.5\nR: 0 : 1 : * : * 4\n"
    m = parse_pomdp(head + body)
    assert m.states == ("0", "1") and m.observations == ("0", "1", "2")
    np.testing.assert_allclose(m.T[0], [[0.1, 0.9], [1, 0]])
    np.testing.assert_allclose(m.Z[0], [[1, 0, 0], [0, 0.5, 0.5]])
    np.testing.assert_allclose(m.R, [[0, 4]])


def test_rewards_reduced_by_expectation():
    body = """T: * : * : * 0
T: x : * : a 0.5
T: x : * : b 0.5
T: y identity
O: * : a : o 1
O: * : b : o 0.5
O: * : b : p 0.5
O: * : c : p 1
R: * : * : * : * 1
R: x : a : b : p 8         # reached with T 0.5 * O 0.5
R: x : a : a
2 3
R: y : c
1 1
2 2
5 6
"""
    m = _parse(body)
    # x from a: 0.5 * (1 * 2) [to a, obs o] + 0.5 * (0.5 * 1 [b, o] + 0.5 * 8 [b, p]) = 3.25
    assert m.R[0, 0] == pytest.approx(3.25)
    assert m.R[0, 1] == pytest.approx(1.0)
    assert m.R[1, 2] == pytest.approx(6.0)  # y stays in c, observes p
    assert m.R[1, 0] == pytest.approx(1.0)
    cost = _parse(body, head=HEAD.replace("values: reward", "values: cost"))
    np.testing.assert_allclose(cost.R, -m.R)


def test_comments_regions_and_colon_tolerance():
    text = HEAD + "#@region goal: c\n#@region pair: a 1\n# just a comment\n" + IDENT
    m = parse_pomdp(text)
    assert dict(m.regions) == {"goal": (2,), "pair": (0, 1)}
    with pytest.warns(PomdpFileWarning, match="':' before a number"):
        m = _parse("T: x : a : b : 1.0\nT: x : b : b 1\nT: x : c : c 1\nT: y identity\n"
                   "O: * uniform\n")
    assert m.T[0][0, 1] == 1.0


def test_missing_discount_and_plural_values_warn():
    text = HEAD.replace("discount: 0.9\n", "").replace("reward", "rewards") + IDENT
    with pytest.warns(PomdpFileWarning) as rec:
        m = parse_pomdp(text)
    assert m.discount == 1.0 and len(rec) == 2


@pytest.mark.parametrize(
    ("text", "line", "col", "needle"),
    [
        (HEAD + "T: x : a : zz 1.0\n", 6, 12, "expected a state name or index"),
        (HEAD + "T: x : a : b\n", 7, 1, "expected a number (a transition probability)"),
        (HEAD + "T: x : a\n0.5 0.5\nO: * uniform\n", 8, 1, "a row of T"),
        (HEAD + "T: x : a : b nan\n", 6, 14, "expected a number"),
        (HEAD + "Q: x\n", 6, 1, "expected 'T:', 'O:', 'R:'"),
        (HEAD + "T: q : a : b 1\n", 6, 4, "action name or index"),
        (HEAD + "T x : a : b 1\n", 6, 1, "expected ':' after 'T'"),
        ("states: a b\nactions: x\nstates: c\n", 3, 1, "found 'states'"),
        (HEAD + "O: x : a : o 1\ndiscount: 0.5\n", 7, 1, "must come before"),
        ("discount: 0.9\nstates: a a\n", 2, 11, "duplicate name 'a'"),
        ("states: 2\nactions: 1\nT: 0 identity\n", 3, 1, "must come before entries"),
    ],
)
def test_parse_errors_give_file_line_column(text, line, col, needle):
    with pytest.raises(ParseError) as e:
        parse_pomdp(text, file="bad.pomdp")
    err = e.value
    assert (err.file, err.line, err.column) == ("bad.pomdp", line, col), str(err)
    assert needle in str(err) and str(err).startswith(f"bad.pomdp:{line}:{col}: ")


def test_missing_sections_and_unreadable_file(tmp_path):
    with pytest.raises(ParseError, match="missing observations:"):
        parse_pomdp("states: 2\nactions: 1\n", file="f")
    with pytest.raises(ParseError, match="cannot read"):
        read_pomdp(tmp_path / "absent.pomdp")


def test_model_errors_name_the_file():
    with pytest.raises(ModelError, match=r"^t\.pomdp: T\[x, a, :\]"):
        _parse("T: x : a : b 0.5\nT: y identity\nO: * uniform\n")


# -- a reference interpreter of the format, against the reader -----------------------------------

N_S, N_A, N_O = 3, 2, 2
S_NAMES, A_NAMES, O_NAMES = ["a", "b", "c"], ["x", "y"], ["o", "p"]


def _field(draw, names):
    k = draw(st.integers(-1, len(names) - 1))
    if k < 0:
        return "*", slice(None)
    return draw(st.sampled_from([names[k], str(k)])), k


@st.composite
def _entries(draw):
    """Random T/O/R entries in every shape, with their meaning on dense reference arrays."""
    ops, lines = [], []
    value = st.sampled_from([0.0, 0.25, 0.5, 1.0, 2.0, -3.0])
    for _ in range(draw(st.integers(1, 12))):
        kind = draw(st.sampled_from("TOR"))
        a_txt, a = _field(draw, A_NAMES)
        if kind == "T":
            shape = draw(st.sampled_from(["cell", "row", "matrix", "identity", "uniform"]))
            if shape == "cell":
                s_txt, s = _field(draw, S_NAMES)
                t_txt, t = _field(draw, S_NAMES)
                v = draw(value)
                lines.append(f"T: {a_txt} : {s_txt} : {t_txt} {v}")
                ops.append(("T", (a, s, t), v))
            elif shape == "row":
                s_txt, s = _field(draw, S_NAMES)
                row = [draw(value) for _ in range(N_S)]
                lines.append(f"T: {a_txt} : {s_txt}\n" + " ".join(map(str, row)))
                ops.append(("T", (a, s, slice(None)), np.array(row)))
            elif shape == "matrix":
                m = [draw(value) for _ in range(N_S * N_S)]
                lines.append(f"T: {a_txt}\n" + " ".join(map(str, m)))
                ops.append(("T", (a,), np.array(m).reshape(N_S, N_S)))
            elif shape == "identity":
                lines.append(f"T: {a_txt} identity")
                ops.append(("T", (a,), np.eye(N_S)))
            else:
                lines.append(f"T: {a_txt} uniform")
                ops.append(("T", (a,), np.full((N_S, N_S), 1 / N_S)))
        elif kind == "O":
            s_txt, s = _field(draw, S_NAMES)
            if draw(st.booleans()):
                o_txt, o = _field(draw, O_NAMES)
                v = draw(value)
                lines.append(f"O: {a_txt} : {s_txt} : {o_txt} {v}")
                ops.append(("O", (a, s, o), v))
            else:
                row = [draw(value) for _ in range(N_O)]
                lines.append(f"O: {a_txt} : {s_txt} " + " ".join(map(str, row)))
                ops.append(("O", (a, s, slice(None)), np.array(row)))
        else:
            s_txt, s = _field(draw, S_NAMES)
            shape = draw(st.sampled_from(["cell", "row", "matrix"]))
            if shape == "cell":
                t_txt, t = _field(draw, S_NAMES)
                o_txt, o = _field(draw, O_NAMES)
                v = draw(value)
                lines.append(f"R: {a_txt} : {s_txt} : {t_txt} : {o_txt} {v}")
                ops.append(("R", (a, s, t, o), v))
            elif shape == "row":
                t_txt, t = _field(draw, S_NAMES)
                row = [draw(value) for _ in range(N_O)]
                lines.append(f"R: {a_txt} : {s_txt} : {t_txt}\n" + " ".join(map(str, row)))
                ops.append(("R", (a, s, t, slice(None)), np.array(row)))
            else:
                m = [draw(value) for _ in range(N_S * N_O)]
                lines.append(f"R: {a_txt} : {s_txt}\n" + " ".join(map(str, m)))
                ops.append(("R", (a, s), np.array(m).reshape(N_S, N_O)))
    return "\n".join(lines) + "\n", ops


def _reference(ops):
    T = np.zeros((N_A, N_S, N_S))
    Z = np.zeros((N_A, N_S, N_O))
    R = np.zeros((N_A, N_S, N_S, N_O))
    for kind, idx, v in ops:
        {"T": T, "O": Z, "R": R}[kind][idx] = v
    return T, Z, R


@pytest.mark.parametrize("sparse_path", [False, True])
@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=_entries())
def test_reader_matches_reference_interpreter(data, sparse_path, monkeypatch):
    body, ops = data
    if sparse_path:  # force the sparse accumulation used for large models
        monkeypatch.setattr(cas, "DENSE_LIMIT", 0)
    head = "states: a b c\nactions: x y\nobservations: o p\n"
    raw = cas._Parser(head + body, "gen.pomdp").parse()
    raw.begin_entries() if not raw.seen_entry else None
    T_ref, Z_ref, R_ref = _reference(ops)
    T = np.stack([np.asarray(m.todense()) for m in raw._sparse_T()]) if sparse_path else raw.T
    np.testing.assert_array_equal(T, T_ref)
    np.testing.assert_array_equal(raw.Z, Z_ref)
    # The reduction of R assumes distributions (it runs just before validation): give it some.
    Tn, Zn = _stochastic(T_ref), _stochastic(Z_ref)
    expected = np.einsum("ast,ato,asto->as", Tn, Zn, R_ref)
    np.testing.assert_allclose(raw._expected_R(list(Tn), Zn), expected, atol=1e-12)


def _stochastic(x):
    x = np.abs(x)
    x[x.sum(axis=-1) == 0] = 1.0
    return x / x.sum(axis=-1, keepdims=True)


# -- writing ---------------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_s=st.integers(1, 40), n_a=st.integers(1, 4),
       n_o=st.integers(1, 5), sparse=st.booleans())
def test_write_then_read_is_identity(seed, n_s, n_a, n_o, sparse):
    m = random_model(np.random.default_rng(seed), n_s, n_a, n_o)
    if sparse:
        m = m.with_storage("sparse")
    again = parse_pomdp(format_pomdp(m), storage="sparse" if sparse else "dense")
    assert again.allclose(m, atol=0.0)


def test_named_regions_round_trip(tiger):
    import dataclasses
    from types import MappingProxyType

    m = dataclasses.replace(tiger, regions=MappingProxyType({"left": (0,)}))
    again = parse_pomdp(format_pomdp(m))
    assert again.allclose(m, atol=0.0) and again.region("left") == (0,)


def test_write_is_atomic(tiger, tmp_path, monkeypatch):
    target = tmp_path / "t.pomdp"
    target.write_text("old")

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(cas, "format_pomdp", lambda m: "new")
    monkeypatch.setattr("os.replace", boom)
    with pytest.raises(RuntimeError):
        write_pomdp(tiger, target)
    assert target.read_text() == "old"
    assert list(tmp_path.iterdir()) == [target]
