"""verification.stats: intervals against scipy and brute-force coverage, sample sizes, SPRT."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sst

from toolkit.errors import IltlError
from verification.stats import (
    MonteCarloError,
    check_sprt,
    clopper_pearson,
    hoeffding_precision,
    interval,
    okamoto_sample_size,
    sprt_boundaries,
    sprt_first_decision,
    sprt_llr,
    wilson,
)

CONF = st.sampled_from([0.8, 0.9, 0.95, 0.99, 0.999])


@st.composite
def counts(draw: st.DrawFn) -> tuple[int, int]:
    n = draw(st.integers(1, 3000))
    return draw(st.integers(0, n)), n


@pytest.mark.parametrize(("fn", "method"), [(clopper_pearson, "exact"), (wilson, "wilson")])
@settings(max_examples=150, deadline=None)
@given(kn=counts(), c=CONF)
def test_intervals_match_scipy(fn, method: str, kn: tuple[int, int], c: float) -> None:
    """Clopper--Pearson is scipy's "exact" interval, Wilson its "wilson" one."""
    k, n = kn
    ref = sst.binomtest(k, n).proportion_ci(confidence_level=c, method=method)
    lo, hi = fn(k, n, c)
    assert lo == pytest.approx(ref.low, abs=1e-10) and hi == pytest.approx(ref.high, abs=1e-10)
    assert lo <= k / n <= hi


def test_intervals_vectorise_like_scalars() -> None:
    n = np.array([10, 10, 50, 200])
    k = np.array([0, 10, 17, 3])
    for fn in (clopper_pearson, wilson):
        lo, hi = fn(k, n, 0.95)
        for i in range(4):
            assert (lo[i], hi[i]) == pytest.approx(fn(int(k[i]), int(n[i]), 0.95), abs=1e-15)
    assert interval("wilson", 3, 10, 0.9) == wilson(3, 10, 0.9)
    assert interval("clopper-pearson", 3, 10, 0.9) == clopper_pearson(3, 10, 0.9)


def _coverage(fn, n: int, p: float, c: float) -> float:
    """P(lower <= p <= upper) for Binomial(n, p), summed over every outcome k."""
    k = np.arange(n + 1)
    lo, hi = fn(k, np.full(n + 1, n), c)
    return float(sst.binom.pmf(k, n, p)[(lo <= p) & (p <= hi)].sum())


@pytest.mark.parametrize("n", [5, 20, 57, 200])
@pytest.mark.parametrize("c", [0.9, 0.99])
def test_clopper_pearson_coverage_is_at_least_nominal_for_every_p(n: int, c: float) -> None:
    ps = np.concatenate([np.linspace(0.0, 1.0, 201), [1e-4, 0.5 / n, 1 - 0.5 / n]])
    worst = min(_coverage(clopper_pearson, n, float(p), c) for p in ps)
    assert worst >= c - 1e-12


def test_wilson_coverage_is_not_guaranteed_but_close() -> None:
    # The brute-force coverage tells the two intervals apart (so the check above can fail).
    ps = np.linspace(0.001, 0.999, 999)
    cov = [_coverage(wilson, 20, float(p), 0.95) for p in ps]
    assert min(cov) < 0.95
    assert np.mean(cov) > 0.93


@settings(max_examples=200, deadline=None)
@given(st.floats(0.001, 0.4), st.floats(0.5, 0.9999))
def test_okamoto_is_the_smallest_n_of_the_hoeffding_bound(eps: float, c: float) -> None:
    n = okamoto_sample_size(eps, c)
    assert 2 * math.exp(-2 * n * eps * eps) <= (1 - c) * (1 + 1e-12)
    if n > 1:
        assert 2 * math.exp(-2 * (n - 1) * eps * eps) > (1 - c) * (1 - 1e-12)
    assert hoeffding_precision(n, c) <= eps * (1 + 1e-12)


@pytest.mark.parametrize(("eps", "c"), [(0.1, 0.95), (0.05, 0.99), (0.2, 0.9)])
def test_okamoto_sample_size_holds_for_the_exact_binomial(eps: float, c: float) -> None:
    n = okamoto_sample_size(eps, c)
    k = np.arange(n + 1)
    for p in np.linspace(0.0, 1.0, 41):
        miss = sst.binom.pmf(k, n, p)[np.abs(k / n - p) >= eps].sum()
        assert miss <= 1 - c


def test_okamoto_known_value() -> None:
    # ln(2 / 0.01) / (2 * 0.01^2) = 26491.6...
    assert okamoto_sample_size(0.01, 0.99) == 26492


def test_sprt_llr_is_the_binomial_likelihood_ratio() -> None:
    for s, f in [(0, 0), (3, 7), (40, 2), (0, 12)]:
        ref = sst.binom.logpmf(s, s + f, 0.4) - sst.binom.logpmf(s, s + f, 0.6)
        assert sprt_llr(s, f, 0.4, 0.6) == pytest.approx(ref, abs=1e-9)
    assert sprt_llr(1, 0, 0.0, 0.2) == -math.inf
    assert sprt_llr(0, 5, 0.0, 0.2) == pytest.approx(5 * math.log(1 / 0.8))
    assert sprt_llr(0, 1, 0.8, 1.0) == math.inf


def test_sprt_first_decision_matches_a_step_by_step_loop() -> None:
    rng = np.random.default_rng(3)
    lo, hi = sprt_boundaries(0.05, 0.05)
    for p in (0.3, 0.5, 0.55, 0.7):
        x = rng.random(400) < p
        dec, used = sprt_first_decision(x, 0.45, 0.55, 0.05, 0.05, successes=2, failures=1)
        s, f, ref, ref_used = 2, 1, "continue", len(x)
        for i, xi in enumerate(x):
            s, f = s + int(xi), f + int(not xi)
            llr = s * math.log(0.45 / 0.55) + f * math.log(0.55 / 0.45)
            if llr <= lo or llr >= hi:
                ref, ref_used = ("accept" if llr <= lo else "reject"), i + 1
                break
        assert (dec, used) == (ref, ref_used)


def _operating_characteristic(p: float, p_lo: float, p_hi: float, a: float, b: float,
                              n_max: int) -> tuple[float, float, float]:
    """Exact P(accept), P(reject), P(undecided after n_max) of the SPRT, by dynamic programming
    over the number of successes (independent of sprt_first_decision)."""
    lo, hi = math.log(b / (1 - a)), math.log((1 - b) / a)
    ls, lf = math.log(p_lo / p_hi), math.log((1 - p_lo) / (1 - p_hi))
    mass = np.array([1.0])  # mass[s] after n runs, still undecided
    acc = rej = 0.0
    for n in range(1, n_max + 1):
        new = np.zeros(n + 1)
        new[:-1] += mass * (1 - p)
        new[1:] += mass * p
        s = np.arange(n + 1)
        llr = s * ls + (n - s) * lf
        acc += new[llr <= lo].sum()
        rej += new[llr >= hi].sum()
        new[(llr <= lo) | (llr >= hi)] = 0.0
        mass = new
    return acc, rej, float(mass.sum())


@pytest.mark.parametrize(("a", "b"), [(0.05, 0.05), (0.01, 0.1)])
def test_sprt_error_probabilities_obey_walds_bounds(a: float, b: float) -> None:
    p_lo, p_hi = check_sprt(0.5, 0.1, a, b)
    acc, rej, left = _operating_characteristic(p_lo, p_lo, p_hi, a, b, 2000)
    assert left < 1e-9 and acc <= b / (1 - a)
    acc, rej, left = _operating_characteristic(p_hi, p_lo, p_hi, a, b, 2000)
    assert left < 1e-9 and rej <= a / (1 - b)
    # and sprt_first_decision agrees with the exact operating characteristic in simulation
    rng = np.random.default_rng(11)
    wins = sum(sprt_first_decision(rng.random(3000) < p_hi, p_lo, p_hi, a, b)[0] == "accept"
               for _ in range(400))
    assert abs(wins / 400 - acc) < 4 * math.sqrt(acc * (1 - acc) / 400) + 1e-9


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: clopper_pearson(3, 10, 1.0), "confidence"),
        (lambda: clopper_pearson(3, 10, 0.0), "confidence"),
        (lambda: wilson(11, 10, 0.9), "successes"),
        (lambda: wilson(-1, 10, 0.9), "successes"),
        (lambda: clopper_pearson(0, 0, 0.9), "runs"),
        (lambda: clopper_pearson(1.5, 3, 0.9), "successes"),
        (lambda: interval("agresti", 1, 3, 0.9), "interval"),
        (lambda: okamoto_sample_size(-0.01, 0.9), "precision"),
        (lambda: okamoto_sample_size(0.0, 0.9), "precision"),
        (lambda: okamoto_sample_size(0.1, 1.2), "confidence"),
        (lambda: hoeffding_precision(0, 0.9), "runs"),
        (lambda: check_sprt(0.95, 0.1, 0.05, 0.05), "indifference region"),
        (lambda: check_sprt(0.5, -0.1, 0.05, 0.05), "indifference"),
        (lambda: check_sprt(0.5, 0.1, 0.6, 0.05), "alpha"),
        (lambda: check_sprt(0.5, 0.1, 0.05, 0.0), "beta"),
        (lambda: check_sprt(1.5, 0.1, 0.05, 0.05), "threshold"),
    ],
)
def test_bad_settings_raise_one_clear_line(call, field: str) -> None:
    with pytest.raises(MonteCarloError, match=field) as e:
        call()
    assert isinstance(e.value, IltlError) and "\n" not in str(e.value)
