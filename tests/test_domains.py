"""Tests of the domain generators in :mod:`toolkit.domains`.

Where a classic file exists in ``../shared/models`` the generated model is compared with it
numerically; those tests skip when the shared folder is absent. The files are read with a
small test-only reader (below) for the entry formats these particular files use.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from toolkit.domains import (
    DOMAINS,
    exact_landmark_gridworld,
    gridworld,
    rocksample,
    tag,
    tiger,
)
from toolkit.errors import ModelError
from toolkit.model import POMDP

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
MODELS = SHARED / "models"


def _reference(relative: str) -> Path:
    path = MODELS / relative
    if not path.is_file():
        pytest.skip(f"reference file {path} is not available")
    return path


# -- a test-only reader for Cassandra .pomdp files -------------------------------------------


@dataclasses.dataclass
class Ref:
    """The numbers of a .pomdp file: T as sparse matrices, the rest dense."""

    states: list[str]
    actions: list[str]
    observations: list[str]
    discount: float
    T: list[sp.csr_array]
    Z: np.ndarray
    R: np.ndarray
    p0: np.ndarray


_KEYWORDS = frozenset(
    ("discount", "values", "states", "actions", "observations", "start", "T", "O", "R")
)


def _entries(text: str) -> list[str]:
    """Split a file into entries: a keyword line plus its continuation lines, joined."""
    out: list[str] = []
    for raw in text.splitlines():
        line = raw.partition("#")[0].strip()
        if not line:
            continue
        head, colon, _ = line.partition(":")
        if colon and head.rstrip() in _KEYWORDS:
            out.append(line)
        elif out:
            out[-1] += " " + line
        else:
            raise ValueError(f"unexpected line {line!r}")
    return out


def read_reference(path: Path) -> Ref:
    """Read ``path`` (Cassandra format, subset): later entries override earlier ones.

    Handles the names lists (or counts), ``start:`` (numbers or ``uniform``), single entries
    ``T: a : s : s' p`` and ``O: a : s' : o p`` with ``*`` wildcards, rows ``T: a : s`` and
    matrices ``T: a`` / ``O: a`` (numbers, ``identity``, ``uniform``), and rewards
    ``R: a : s : * : * v``, which is all the reference files here use.
    """
    names: dict[str, list[str]] = {}
    ids: dict[str, dict[str, int]] = {}
    discount = math.nan
    p0: np.ndarray | None = None
    n_a = n_s = n_o = 0
    # T as (a, s, s', p) columns in file order; the last assignment of an entry wins
    ta: list[int] = []
    ts: list[int] = []
    tn: list[int] = []
    tp: list[float] = []
    Z = R = np.zeros(0)

    def pick(kind: str, tok: str) -> slice | int:
        return slice(None) if tok == "*" else ids[kind][tok]

    def expand(kind: str, tok: str) -> list[int]:
        return list(range(len(names[kind]))) if tok == "*" else [ids[kind][tok]]

    def t_set(a: list[int], s: list[int], s2: list[int], p: float) -> None:
        for ai in a:
            for si in s:
                for sj in s2:
                    ta.append(ai)
                    ts.append(si)
                    tn.append(sj)
                    tp.append(p)

    for entry in _entries(path.read_text()):
        kw, _, rest = entry.partition(":")
        kw, rest = kw.strip(), rest.strip()
        if kw == "T" or kw == "O":
            parts = rest.split(":")
            if len(parts) == 3:  # the common single-entry form, kept fast
                a_tok, s_tok = parts[0].strip(), parts[1].strip()
                target, p_tok = parts[2].split()
                p = float(p_tok)
                if kw == "O":
                    Z[
                        pick("actions", a_tok), pick("states", s_tok), pick("observations", target)
                    ] = p
                elif a_tok != "*" and s_tok != "*" and target != "*":
                    ta.append(ids["actions"][a_tok])
                    ts.append(ids["states"][s_tok])
                    tn.append(ids["states"][target])
                    tp.append(p)
                elif a_tok == s_tok == target == "*" and p == 0.0:
                    for column in (ta, ts, tn, tp):
                        column.clear()
                else:
                    t_set(
                        expand("actions", a_tok),
                        expand("states", s_tok),
                        expand("states", target),
                        p,
                    )
                continue
            head, *data = rest.replace(":", " ").split()
            if kw == "T":
                acts = expand("actions", head)
                if len(parts) == 2:  # T: a : s <row>
                    src, *data = data
                    rows = {ids["states"][src]: np.array(data, dtype=float)}
                elif data == ["identity"]:
                    rows = {s: np.eye(n_s)[s] for s in range(n_s)}
                elif data == ["uniform"]:
                    rows = {s: np.full(n_s, 1.0 / n_s) for s in range(n_s)}
                else:
                    rows = dict(enumerate(np.array(data, dtype=float).reshape(n_s, n_s)))
                for s, row in rows.items():
                    for j in range(n_s):
                        t_set(acts, [s], [j], float(row[j]))
            else:
                a_idx = pick("actions", head)
                if len(parts) == 2:  # O: a : s' <row>
                    dst, *data = data
                    Z[a_idx, ids["states"][dst], :] = np.array(data, dtype=float)
                elif data == ["uniform"]:
                    Z[a_idx] = 1.0 / n_o
                else:
                    Z[a_idx] = np.array(data, dtype=float).reshape(n_s, n_o)
        elif kw == "R":
            parts = rest.split(":")
            value = parts[-1].split()
            if len(parts) != 4 or parts[2].strip() != "*" or value[0] != "*":
                raise ValueError(f"unsupported reward entry {entry[:60]!r}")
            R[pick("actions", parts[0].strip()), pick("states", parts[1].strip())] = float(value[1])
        elif kw in ("states", "actions", "observations"):
            toks = rest.split()
            if len(toks) == 1 and toks[0].isdigit():
                toks = [str(i) for i in range(int(toks[0]))]
            names[kw] = toks
            ids[kw] = {t: i for i, t in enumerate(toks)}
            if len(names) == 3:
                n_a, n_s, n_o = (len(names[k]) for k in ("actions", "states", "observations"))
                Z = np.zeros((n_a, n_s, n_o))
                R = np.zeros((n_a, n_s))
        elif kw == "discount":
            discount = float(rest)
        elif kw == "values":
            assert rest == "reward"
        elif kw == "start":
            p0 = np.full(n_s, 1.0 / n_s) if rest == "uniform" else np.array(rest.split(), float)
        else:
            raise ValueError(f"unsupported entry {entry[:60]!r}")

    key = (np.array(ta, dtype=np.int64) * n_s + np.array(ts)) * n_s + np.array(tn)
    _, first_from_end = np.unique(key[::-1], return_index=True)
    last = key.size - 1 - first_from_end
    a_arr, s_arr, n_arr = np.array(ta)[last], np.array(ts)[last], np.array(tn)[last]
    p_arr = np.array(tp)[last]
    T = []
    for a in range(n_a):
        sel = (a_arr == a) & (p_arr != 0)
        T.append(sp.csr_array((p_arr[sel], (s_arr[sel], n_arr[sel])), shape=(n_s, n_s)))
    assert p0 is not None, "no start: line"
    return Ref(names["states"], names["actions"], names["observations"], discount, T, Z, R, p0)


def max_abs_diff_T(model: POMDP, ref: Ref) -> float:
    worst = 0.0
    for mine, theirs in zip(model.T, ref.T, strict=True):
        diff = (sp.csr_array(mine) - theirs).data
        if diff.size:
            worst = max(worst, float(np.abs(diff).max()))
    return worst


def assert_matches(model: POMDP, ref: Ref, atol: float) -> None:
    assert (model.n_states, model.n_actions, model.n_observations) == (
        len(ref.states),
        len(ref.actions),
        len(ref.observations),
    )
    assert model.discount == pytest.approx(ref.discount, abs=1e-12)
    assert max_abs_diff_T(model, ref) <= atol
    np.testing.assert_allclose(model.Z, ref.Z, rtol=0, atol=atol)
    np.testing.assert_allclose(model.R, ref.R, rtol=0, atol=atol)
    np.testing.assert_allclose(model.p0, ref.p0, rtol=0, atol=atol)


def check_valid(model: POMDP) -> None:
    """Shapes and stochasticity (the model validates itself; this double-checks)."""
    n_s, n_a, n_o = model.n_states, model.n_actions, model.n_observations
    assert len(model.T) == n_a
    for m in model.T:
        assert m.shape == (n_s, n_s)
        np.testing.assert_allclose(np.asarray(m.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    assert model.Z.shape == (n_a, n_s, n_o)
    np.testing.assert_allclose(model.Z.sum(axis=2), 1.0, atol=1e-12)
    assert model.R.shape == (n_a, n_s)
    assert model.p0.sum() == pytest.approx(1.0)


# -- Tiger -----------------------------------------------------------------------------------


def test_tiger_equals_tiger95_file() -> None:
    ref = read_reference(_reference("cassandra_paynt/tiger.95.pomdp"))
    model = tiger()
    assert model.states == tuple(ref.states)
    assert model.actions == tuple(ref.actions)
    assert model.observations == tuple(ref.observations)
    assert_matches(model, ref, atol=1e-12)


def test_tiger_structure_and_parameters() -> None:
    m = tiger(listen_accuracy=0.7, discount=0.9, listen_cost=-2, open_reward=5, penalty=-50)
    check_valid(m)
    listen, left, right = (m.action_index(a) for a in ("listen", "open-left", "open-right"))
    np.testing.assert_array_equal(m.T_dense()[listen], np.eye(2))
    np.testing.assert_array_equal(m.T_dense()[left], np.full((2, 2), 0.5))
    np.testing.assert_allclose(m.Z[listen], [[0.7, 0.3], [0.3, 0.7]])
    np.testing.assert_array_equal(m.Z[right], np.full((2, 2), 0.5))
    np.testing.assert_array_equal(m.R, [[-2, -2], [-50, 5], [5, -50]])
    assert m.discount == 0.9
    np.testing.assert_array_equal(m.p0, [0.5, 0.5])


@pytest.mark.parametrize(
    ("kwargs", "param"),
    [
        ({"listen_accuracy": 1.5}, "listen_accuracy"),
        ({"listen_accuracy": "high"}, "listen_accuracy"),
        ({"discount": 0.0}, "discount"),
        ({"discount": 1.5}, "discount"),
        ({"penalty": math.inf}, "penalty"),
        ({"listen_cost": math.nan}, "listen_cost"),
    ],
)
def test_tiger_rejects_bad_parameters(kwargs: dict[str, object], param: str) -> None:
    with pytest.raises(ModelError, match=param):
        tiger(**kwargs)  # type: ignore[arg-type]


# -- RockSample ------------------------------------------------------------------------------


@pytest.mark.parametrize(("n", "k"), [(4, 4), (5, 5), (5, 7), (7, 8)])
def test_rocksample_equals_zmdp_file(n: int, k: int) -> None:
    ref = read_reference(_reference(f"zmdp_generated/RockSample_{n}_{k}.pomdp"))
    model = rocksample(n, k)
    if (n, k) in ((4, 4), (5, 5)):  # the larger files number their states and actions
        assert model.states == tuple(ref.states)
        assert model.actions == tuple(ref.actions)
        assert model.observations == tuple(ref.observations)
    assert model.is_sparse
    # the files print 6 decimals
    assert_matches(model, ref, atol=1e-6)


def test_rocksample_structure() -> None:
    m = rocksample(4, 4)
    check_valid(m)
    assert m.n_states == 4 * 4 * 16 + 1
    assert m.actions == ("amn", "ame", "ams", "amw", "ac0", "ac1", "ac2", "ac3", "as")
    assert m.observations == ("ogood", "obad")
    assert m.states[-1] == "st"
    st = m.state_index("st")
    for a in range(m.n_actions):  # deterministic, terminal absorbing with reward 0
        assert m.T[a].nnz == m.n_states
        assert m.T[a][[st], :].toarray()[0, st] == 1.0
        assert m.R[a, st] == 0.0
    start = [m.state_index(f"s02{r:04b}") for r in range(16)]
    np.testing.assert_allclose(m.p0[start], 1 / 16)
    # exit east from (3, y): +10, into st
    ame = m.action_index("ame")
    s = m.state_index("s311010")
    assert m.R[ame, s] == 10.0
    assert m.T[ame][[s], :].toarray()[0, st] == 1.0
    # rock 0 sits at (3, 1): sampling a good rock 0 pays +10 and makes it bad
    a_s = m.action_index("as")
    assert m.R[a_s, s] == 10.0
    assert m.T[a_s][[s], :].toarray()[0, m.state_index("s310010")] == 1.0
    assert m.R[a_s, m.state_index("s310010")] == -10.0
    # no rock at (0, 0): sampling is illegal
    assert m.R[a_s, m.state_index("s000000")] == -100.0
    # checking rock 0 from its own cell is exact (efficiency 1)
    ac0 = m.action_index("ac0")
    np.testing.assert_allclose(m.Z[ac0, s], [1.0, 0.0])
    np.testing.assert_allclose(m.Z[ac0, m.state_index("s310111")], [0.0, 1.0])


def test_rocksample_half_efficiency_distance() -> None:
    m = rocksample(4, 4, half_efficiency_distance=2.0)
    ac1 = m.action_index("ac1")  # rock 1 at (2, 1); from (0, 1) the distance is 2
    good = m.state_index("s010100")
    assert m.Z[ac1, good, 0] == pytest.approx(0.5 + 0.5 * 0.5)


def test_rocksample_other_sizes_need_positions_or_rng() -> None:
    with pytest.raises(ModelError, match="rock_positions"):
        rocksample(6, 3)
    m = rocksample(3, 2, rock_positions=[(0, 0), (2, 2)], start=(1, 1))
    check_valid(m)
    assert m.n_states == 9 * 4 + 1
    assert np.flatnonzero(m.p0).tolist() == [m.state_index(f"s11{r:02b}") for r in range(4)]
    k0 = rocksample(2, 0)
    check_valid(k0)
    assert k0.actions == ("amn", "ame", "ams", "amw", "as")


def test_rocksample_rng_is_reproducible_and_leaves_global_state_alone() -> None:
    # the legacy global state is what is under test, hence the noqa
    before = np.random.get_state(legacy=False)  # noqa: NPY002
    a = rocksample(6, 5, rng=np.random.default_rng(7))
    after = np.random.get_state(legacy=False)  # noqa: NPY002
    assert before["state"]["pos"] == after["state"]["pos"]
    assert np.array_equal(before["state"]["key"], after["state"]["key"])
    b = rocksample(6, 5, rng=np.random.default_rng(7))
    c = rocksample(6, 5, rng=np.random.default_rng(8))
    assert a.allclose(b)
    assert not a.allclose(c)
    check_valid(a)


def test_rocksample_large_boards_use_separated_names() -> None:
    m = rocksample(11, 1, rock_positions=[(10, 10)])
    assert m.states[0] == "s0_0_0"
    assert m.state_index("s10_10_1") == m.n_states - 2
    assert len(set(m.states)) == m.n_states


def test_rocksample_7_8_generation_is_fast() -> None:
    t0 = time.perf_counter()
    m = rocksample(7, 8)
    elapsed = time.perf_counter() - t0
    assert m.n_states == 12_545 and m.is_sparse
    assert elapsed < 10.0


@pytest.mark.parametrize(
    ("kwargs", "param"),
    [
        ({"n": 0, "k": 0}, "n"),
        ({"n": 2.5, "k": 0}, "n"),
        ({"n": 2, "k": 5}, "k"),
        ({"n": 3, "k": 2, "rock_positions": [(0, 0)]}, "rock_positions"),
        ({"n": 3, "k": 2, "rock_positions": [(0, 0), (3, 0)]}, "rock_positions"),
        ({"n": 3, "k": 2, "rock_positions": [(0, 0), (0, 0)]}, "rock_positions"),
        ({"n": 3, "k": 1, "rng": 42}, "rng"),
        ({"n": 4, "k": 4, "start": (4, 0)}, "start"),
        ({"n": 4, "k": 4, "half_efficiency_distance": 0}, "half_efficiency_distance"),
        ({"n": 4, "k": 4, "discount": -1}, "discount"),
        ({"n": 4, "k": 4, "exit_reward": math.nan}, "exit_reward"),
        ({"n": 8, "k": 30, "rng": np.random.default_rng(0)}, "states"),
    ],
)
def test_rocksample_rejects_bad_parameters(kwargs: dict[str, object], param: str) -> None:
    with pytest.raises(ModelError, match=param):
        rocksample(**kwargs)  # type: ignore[arg-type]


# -- Tag -------------------------------------------------------------------------------------

#: (robot cell, opponent cell) pairs where tag-avoid.pomdp's opponent breaks its own rule
#: (documented in toolkit/domains/tag.py), with the file's opponent distribution there.
TAG_FILE_QUIRKS = {
    (19, 19): {9: 0.25, 18: 0.25, 19: 0.5},
    (27, 27): {24: 1 / 6, 26: 1 / 6, 27: 0.5, 28: 1 / 6},
    (27, 24): {21: 0.2, 23: 0.2, 24: 0.4, 25: 0.2},
    (25, 23): {20: 0.2, 23: 0.6, 25: 0.2},
}


def test_tag_equals_tag_avoid_file_except_documented_rows() -> None:
    ref = read_reference(_reference("cassandra_paynt/tag-avoid.pomdp"))
    model = tag()
    assert model.actions == tuple(ref.actions)
    assert model.observations == tuple(ref.observations)
    assert model.discount == ref.discount
    np.testing.assert_array_equal(model.Z, ref.Z)
    np.testing.assert_array_equal(model.R, ref.R)
    np.testing.assert_allclose(model.p0, ref.p0, rtol=0, atol=1e-8)  # printed as 0.00118906
    quirk_rows = {30 * r + o for r, o in TAG_FILE_QUIRKS}
    for a in range(model.n_actions):
        mine = model.T[a].toarray()
        theirs = ref.T[a].toarray()
        diff = np.abs(mine - theirs).max(axis=1)
        bad = set(np.flatnonzero(diff > 1e-6).tolist())
        assert bad == (quirk_rows if a < 4 else set())
        for (r, o), dist in TAG_FILE_QUIRKS.items() if a < 4 else ():
            s = 30 * r + o
            robot = np.flatnonzero(mine[s])[0] // 30
            row = {int(j) % 30: float(theirs[s, j]) for j in np.flatnonzero(theirs[s])}
            assert {j: round(p, 5) for j, p in row.items()} == {
                j: round(p, 5) for j, p in dist.items()
            }
            assert all(j // 30 == robot for j in np.flatnonzero(theirs[s]))
        np.testing.assert_allclose(np.delete(mine, list(bad), 0), np.delete(theirs, list(bad), 0))


def test_tag_structure() -> None:
    m = tag()
    check_valid(m)
    assert (m.n_states, m.n_actions, m.n_observations) == (870, 5, 30)
    assert m.actions == ("North", "South", "East", "West", "Catch")
    assert m.states[:2] == ("r0_o0", "r0_o1") and m.states[29] == "r0_tagged"
    tagged = m.region("tagged")
    assert len(tagged) == 29
    for a in range(5):
        for s in tagged:
            assert m.T[a][[s], :].toarray()[0, s] == 1.0
    catch = m.action_index("Catch")
    assert m.R[catch, m.state_index("r5_o5")] == 10.0
    assert m.R[catch, m.state_index("r5_o6")] == -10.0
    assert m.T[catch][[m.state_index("r5_o5")], :].toarray()[0, m.state_index("r5_tagged")] == 1
    north = m.action_index("North")
    # robot at cell 15 = (5, 1) goes north to 20 = (5, 2); opponent at 0 = (0, 0) is cornered
    row = m.T[north][[m.state_index("r15_o0")], :].toarray()[0]
    assert row[m.state_index("r20_o0")] == pytest.approx(1.0)
    assert m.Z[north, m.state_index("r3_o3"), m.observation_index("yes")] == 1.0
    assert m.Z[north, m.state_index("r3_o4"), m.observation_index("o3")] == 1.0
    assert m.p0[list(tagged)].sum() == 0.0
    np.testing.assert_allclose(m.p0[m.p0 > 0], 1 / 841)


@pytest.mark.parametrize(
    ("kwargs", "param"),
    [({"discount": 2}, "discount"), ({"away_prob": -0.1}, "away_prob")],
)
def test_tag_rejects_bad_parameters(kwargs: dict[str, object], param: str) -> None:
    with pytest.raises(ModelError, match=param):
        tag(**kwargs)  # type: ignore[arg-type]


# -- grid world ------------------------------------------------------------------------------


def test_gridworld_default_layout() -> None:
    m = gridworld()
    check_valid(m)
    assert m.n_states == m.n_observations == 16
    assert m.actions == ("north", "south", "east", "west", "stay")
    assert m.states[0] == "c0_0" and m.states[5] == "c1_1" and m.states[-1] == "c3_3"
    assert [m.states[i] for i in m.region("hazard")] == ["c1_2"]
    assert [m.states[i] for i in m.region("goal")] == ["c3_3"]
    assert m.p0[m.state_index("c0_0")] == 1.0
    assert m.R[0, m.state_index("c0_0")] == -1.0
    assert m.R[2, m.state_index("c3_3")] == -1.0 + 10.0
    assert m.R[4, m.state_index("c1_2")] == -1.0 - 10.0


def test_gridworld_slip_and_sensor() -> None:
    m = gridworld(slip=0.2, sensor_accuracy=0.7, landmarks=[(3, 0)])
    T = m.T_dense()
    east, stay = m.action_index("east"), m.action_index("stay")
    c = m.state_index
    # from the interior cell (1, 1): 0.8 east, 0.2 spread over 4 neighbours
    row = T[east, c("c1_1")]
    assert row[c("c2_1")] == pytest.approx(0.8 + 0.05)
    for nb in ("c0_1", "c1_0", "c1_2"):
        assert row[c(nb)] == pytest.approx(0.05)
    # bumping into the east wall at (3, 1): stays with 0.8, slips to 3 neighbours
    row = T[east, c("c3_1")]
    assert row[c("c3_1")] == pytest.approx(0.8)
    assert row[c("c2_1")] == pytest.approx(0.2 / 3)
    assert T[stay, c("c0_0"), c("c0_0")] == pytest.approx(0.8)
    # sensing: right cell with 0.7, else a neighbour; exact at the landmark
    z = m.Z[stay, c("c0_0")]
    assert z[m.observation_index("o0_0")] == pytest.approx(0.7)
    assert z[m.observation_index("o1_0")] == pytest.approx(0.15)
    assert m.Z[east, c("c3_0"), m.observation_index("o3_0")] == 1.0


def test_gridworld_options() -> None:
    m = gridworld(
        5,
        3,
        hazard=[(2, 1), (2, 2)],
        goal=(4, 2),
        landmarks=(),
        start=[(0, 0), (0, 1)],
        absorbing=[(4, 2)],
        step_cost=-0.5,
        goal_reward=1.0,
        hazard_penalty=-3.0,
    )
    check_valid(m)
    assert m.region("hazard") == (m.state_index("c2_1"), m.state_index("c2_2"))
    np.testing.assert_allclose(m.p0[list(m.region("start"))], 0.5)
    g = m.state_index("c4_2")
    for a in range(m.n_actions):
        assert m.T[a][g, g] == 1.0
    assert m.R[0, g] == 0.5
    assert m.R[0, m.state_index("c2_2")] == -3.5
    tiny = gridworld(1, 1, hazard=(), goal=(0, 0), landmarks=(), start=(0, 0))
    check_valid(tiny)


def _reachable_beliefs(m: POMDP, limit: int = 1000) -> set[tuple[float, ...]]:
    T = m.T_dense()
    seen = {tuple(np.round(m.p0, 12))}
    frontier = [m.p0]
    while frontier:
        b = frontier.pop()
        for a in range(m.n_actions):
            pred = b @ T[a]
            for o in range(m.n_observations):
                post = pred * m.Z[a, :, o]
                if post.sum() <= 1e-15:
                    continue
                key = tuple(np.round(post / post.sum(), 12))
                if key not in seen:
                    seen.add(key)
                    frontier.append(post / post.sum())
                    assert len(seen) <= limit, "reachable beliefs do not look finite"
    return seen


def test_exact_landmark_gridworld_has_finite_beliefs() -> None:
    m = exact_landmark_gridworld(3, 3, hazard=(1, 1), goal=(2, 2), start=[(0, 0), (0, 2)])
    check_valid(m)
    np.testing.assert_array_equal(m.Z[0], np.eye(9))
    beliefs = _reachable_beliefs(m)
    assert len(beliefs) == 9 + 1  # the point masses and p0
    same = gridworld(3, 3, hazard=(1, 1), goal=(2, 2), landmarks="all", start=[(0, 0), (0, 2)])
    assert np.array_equal(same.Z, m.Z)
    with pytest.raises(ModelError, match="landmarks"):
        exact_landmark_gridworld(landmarks=())


def test_exits_gridworld_absorbs_and_reads_exactly_at_hazard_and_goal() -> None:
    from toolkit.domains import DOMAINS, exits_gridworld

    m = exits_gridworld()
    check_valid(m)
    assert DOMAINS["gridworld-exits"] is exits_gridworld
    for region in ("hazard", "goal"):
        (s,) = m.region(region)
        for a in range(m.n_actions):
            assert m.T_dense()[a][s, s] == 1.0  # absorbing
            assert m.Z[a][s, s] == 1.0  # read exactly on arrival
    # elsewhere the sensor is noisy, as in the plain grid world
    plain = gridworld()
    (start,) = m.region("start")
    np.testing.assert_array_equal(m.Z[0][start + 1], plain.Z[0][start + 1])


@pytest.mark.parametrize(
    ("kwargs", "param"),
    [
        ({"width": 0}, "width"),
        ({"height": True}, "height"),
        ({"width": 100, "height": 100}, "cells"),
        ({"hazard": (4, 0)}, "hazard"),
        ({"goal": [(1, 1), (1, 1)]}, "goal"),
        ({"goal": (1, 2)}, "hazard"),
        ({"landmarks": "some"}, "landmarks"),
        ({"start": []}, "start"),
        ({"start": "c0_0"}, "start"),
        ({"slip": 1.2}, "slip"),
        ({"sensor_accuracy": -0.1}, "sensor_accuracy"),
        ({"discount": 0}, "discount"),
        ({"goal_reward": math.inf}, "goal_reward"),
        ({"absorbing": [(0, 9)]}, "absorbing"),
    ],
)
def test_gridworld_rejects_bad_parameters(kwargs: dict[str, object], param: str) -> None:
    with pytest.raises(ModelError, match=param):
        gridworld(**kwargs)  # type: ignore[arg-type]


# -- registry --------------------------------------------------------------------------------


def test_registry_constructors_work_without_arguments() -> None:
    assert set(DOMAINS) == {"tiger", "rocksample", "tag", "gridworld", "gridworld-exits",
                            "reachavoid", "patrol", "rocksample-safe", "tag-safe", "localise"}
    for name, make in DOMAINS.items():
        model = make()
        assert isinstance(model, POMDP), name
        check_valid(model)
