"""Statistics for Monte Carlo verification: binomial confidence intervals, sample sizes, SPRT.

Pure functions of counts; nothing here simulates. A Monte Carlo verifier observes ``k``
accepting runs out of ``n`` independent runs, each accepting with the unknown probability
``p``. The functions give

* confidence intervals for ``p``: :func:`clopper_pearson` (exact: its coverage is at least the
  nominal level for every ``p`` and ``n``) and :func:`wilson` (the score interval: shorter,
  coverage close to nominal but not guaranteed);
* the sample size :func:`okamoto_sample_size` from the Chernoff--Hoeffding bound (Okamoto,
  1959): ``P(|k/n - p| > eps) <= 2 exp(-2 n eps^2)``, so ``n >= ln(2 / delta) / (2 eps^2)``
  runs give precision ``eps`` with confidence ``1 - delta``;
* the pieces of Wald's sequential probability ratio test (SPRT) of ``P >= p + delta`` against
  ``P <= p - delta`` (the indifference region of Younes and Simmons' statistical model
  checking): :func:`sprt_boundaries`, :func:`sprt_llr`, :func:`sprt_first_decision`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import stats as _st

from toolkit.errors import MonteCarloError

__all__ = [
    "MonteCarloError",
    "clopper_pearson",
    "hoeffding_precision",
    "interval",
    "okamoto_sample_size",
    "sprt_boundaries",
    "sprt_first_decision",
    "sprt_llr",
    "wilson",
]


def check_confidence(confidence: Any) -> float:
    c = float(confidence)
    if not 0.0 < c < 1.0:
        raise MonteCarloError(f"confidence = {confidence!r}: must lie strictly between 0 and 1")
    return c


def _check_counts(k: Any, n: Any) -> tuple[np.ndarray, np.ndarray]:
    ka = np.asarray(k)
    na = np.asarray(n)
    if not (np.issubdtype(ka.dtype, np.integer) or np.all(np.mod(ka, 1) == 0)):
        raise MonteCarloError(f"successes k = {k!r}: must be whole numbers")
    if not (np.issubdtype(na.dtype, np.integer) or np.all(np.mod(na, 1) == 0)):
        raise MonteCarloError(f"runs n = {n!r}: must be whole numbers")
    ka = ka.astype(np.int64)
    na = na.astype(np.int64)
    if np.any(na < 1):
        raise MonteCarloError(f"runs n = {n!r}: an interval needs at least one run")
    if np.any(ka < 0) or np.any(ka > na):
        raise MonteCarloError(f"successes k = {k!r} must lie in 0..n (n = {n!r})")
    return ka, na


def _out(lo: np.ndarray, hi: np.ndarray) -> tuple[Any, Any]:
    if lo.ndim == 0:
        return float(lo), float(hi)
    return lo, hi


def clopper_pearson(k: Any, n: Any, confidence: float = 0.99) -> tuple[Any, Any]:
    """The Clopper--Pearson interval for ``p`` after ``k`` successes in ``n`` trials.

    The bounds are Beta quantiles: ``lower = Beta(alpha/2; k, n-k+1)`` (0 when ``k = 0``) and
    ``upper = Beta(1-alpha/2; k+1, n-k)`` (1 when ``k = n``), ``alpha = 1 - confidence``. It
    inverts two one-sided binomial tests, so ``P(lower <= p <= upper) >= confidence`` for every
    ``p``. ``k`` and ``n`` may be arrays (broadcast); scalars give floats.
    """
    c = check_confidence(confidence)
    ka, na = _check_counts(k, n)
    a = 1.0 - c
    with np.errstate(all="ignore"):
        lo = np.where(ka == 0, 0.0, _st.beta.ppf(a / 2, np.maximum(ka, 1), na - ka + 1))
        hi = np.where(ka == na, 1.0, _st.beta.ppf(1 - a / 2, ka + 1, np.maximum(na - ka, 1)))
    return _out(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))


def wilson(k: Any, n: Any, confidence: float = 0.99) -> tuple[Any, Any]:
    """The Wilson score interval (no continuity correction) for ``k`` successes in ``n``.

    With ``z`` the ``1 - alpha/2`` normal quantile and ``phat = k/n``::

        centre = (phat + z^2 / 2n) / (1 + z^2 / n)
        half   = z / (1 + z^2 / n) * sqrt(phat (1 - phat) / n + z^2 / 4n^2)
    """
    c = check_confidence(confidence)
    ka, na = _check_counts(k, n)
    z = float(_st.norm.ppf(1 - (1 - c) / 2))
    ph = ka / na
    z2n = z * z / na
    centre = (ph + z2n / 2) / (1 + z2n)
    half = z / (1 + z2n) * np.sqrt(ph * (1 - ph) / na + z2n / (4 * na))
    lo = np.clip(centre - half, 0.0, 1.0)
    hi = np.clip(centre + half, 0.0, 1.0)
    # The exact interval ends at 0 (k = 0) and 1 (k = n); keep them exact, not 1e-17 off.
    lo = np.where(ka == 0, 0.0, lo)
    hi = np.where(ka == na, 1.0, hi)
    return _out(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))


def interval(method: str, k: Any, n: Any, confidence: float) -> tuple[Any, Any]:
    """``clopper_pearson`` or ``wilson`` by name (``"clopper-pearson"``, ``"wilson"``)."""
    if method == "clopper-pearson":
        return clopper_pearson(k, n, confidence)
    if method == "wilson":
        return wilson(k, n, confidence)
    raise MonteCarloError(f"interval = {method!r}: use 'clopper-pearson' or 'wilson'")


def _check_precision(precision: Any) -> float:
    e = float(precision)
    if not 0.0 < e < 1.0 or not math.isfinite(e):
        raise MonteCarloError(f"precision = {precision!r}: must lie strictly between 0 and 1")
    return e


def okamoto_sample_size(precision: float, confidence: float) -> int:
    """The number of runs ``n = ceil(ln(2 / (1 - confidence)) / (2 precision^2))``.

    By the Chernoff--Hoeffding bound (Okamoto 1959), ``P(|k/n - p| >= precision) <=
    2 exp(-2 n precision^2)``, which is at most ``1 - confidence`` for this ``n``, whatever
    ``p`` is.
    """
    e = _check_precision(precision)
    c = check_confidence(confidence)
    return max(1, math.ceil(math.log(2.0 / (1.0 - c)) / (2.0 * e * e)))


def hoeffding_precision(n: int, confidence: float) -> float:
    """The precision ``sqrt(ln(2 / (1 - confidence)) / (2 n))`` that ``n`` runs guarantee."""
    c = check_confidence(confidence)
    if int(n) < 1:
        raise MonteCarloError(f"runs n = {n!r}: must be positive")
    return math.sqrt(math.log(2.0 / (1.0 - c)) / (2.0 * int(n)))


# -- Wald's SPRT ---------------------------------------------------------------------------------


def check_sprt(threshold: Any, indifference: Any, alpha: Any, beta: Any) -> tuple[float, float]:
    """Validate SPRT settings; return ``(p_lo, p_hi) = (threshold - delta, threshold + delta)``."""
    p = float(threshold)
    d = float(indifference)
    if not math.isfinite(p) or not 0.0 <= p <= 1.0:
        raise MonteCarloError(f"threshold = {threshold!r}: must be a probability in [0, 1]")
    if not math.isfinite(d) or d <= 0.0:
        raise MonteCarloError(f"indifference = {indifference!r}: must be positive")
    if p - d < 0.0 or p + d > 1.0:
        raise MonteCarloError(
            f"the indifference region [{p - d:g}, {p + d:g}] (threshold {p:g} +- {d:g}) must lie "
            "inside [0, 1]"
        )
    for name, v in (("alpha", alpha), ("beta", beta)):
        x = float(v)
        if not 0.0 < x < 0.5:
            raise MonteCarloError(f"{name} = {v!r}: an error probability in (0, 0.5) is needed")
    return p - d, p + d


def sprt_boundaries(alpha: float, beta: float) -> tuple[float, float]:
    """Wald's thresholds on the log-likelihood ratio: ``(ln(beta/(1-alpha)), ln((1-beta)/alpha))``.

    With ``llr = ln L(p_lo) / L(p_hi)``: at or below the first, accept ``P >= p_hi``; at or
    above the second, accept ``P <= p_lo``. Wald's inequalities bound the error
    probabilities by ``alpha / (1 - beta)`` and ``beta / (1 - alpha)``.
    """
    return math.log(beta / (1.0 - alpha)), math.log((1.0 - beta) / alpha)


def sprt_llr(successes: Any, failures: Any, p_lo: float, p_hi: float) -> Any:
    """``ln L(p_lo) - ln L(p_hi)`` after ``successes`` and ``failures`` (arrays broadcast).

    ``p_lo = 0`` or ``p_hi = 1`` are allowed: one success (failure) then rules ``p_lo``
    (``p_hi``) out, and the ratio is ``-inf`` (``+inf``).
    """
    s = np.asarray(successes, dtype=float)
    f = np.asarray(failures, dtype=float)
    with np.errstate(divide="ignore"):
        ls = math.log(p_lo / p_hi) if p_lo > 0 else -math.inf
        lf = math.log((1 - p_lo) / (1 - p_hi)) if p_hi < 1 else math.inf
    # 0 * inf is 0 here: a count of zero contributes nothing.
    with np.errstate(invalid="ignore"):
        out = np.where(s > 0, s * ls, 0.0) + np.where(f > 0, f * lf, 0.0)
    return float(out) if out.ndim == 0 else out


def sprt_first_decision(
    outcomes: Any, p_lo: float, p_hi: float, alpha: float, beta: float,
    successes: int = 0, failures: int = 0,
) -> tuple[str, int]:
    """Feed Bernoulli ``outcomes`` one by one into the SPRT that has seen ``successes`` and
    ``failures`` so far; return ``(decision, used)``.

    ``decision`` is ``"accept"`` (``P >= p_hi`` accepted), ``"reject"`` (``P <= p_lo``) or
    ``"continue"``; ``used`` is how many of ``outcomes`` were consumed (all of them for
    ``"continue"``).
    """
    x = np.asarray(outcomes, dtype=bool)
    lo, hi = sprt_boundaries(alpha, beta)
    # Check the state before any new outcome too (a test can be decided at the start).
    s = successes + np.concatenate(([0], np.cumsum(x)))
    f = failures + np.arange(x.size + 1) - (s - successes)
    llr = np.atleast_1d(sprt_llr(s, f, p_lo, p_hi))
    hit = np.flatnonzero((llr <= lo) | (llr >= hi))
    if hit.size == 0:
        return "continue", int(x.size)
    i = int(hit[0])
    return ("accept" if llr[i] <= lo else "reject"), i
