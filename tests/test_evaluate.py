"""Discounted-return estimates (toolkit.evaluate) against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from automata.translator import translate
from toolkit.domains import tiger
from toolkit.errors import IltlError
from toolkit.evaluate import discounted_return
from toolkit.policy import BeliefPolicy
from toolkit.product import product


def test_always_listen_is_deterministic():
    model = tiger()
    est = discounted_return(product(model, translate("true")), lambda b: 0,
                            rng=np.random.default_rng(0), runs=50, horizon=100)
    assert est.mean == pytest.approx(-(1 - 0.95**100) / 0.05, abs=1e-9)
    assert est.stderr == pytest.approx(0.0, abs=1e-9)
    assert est.truncation == pytest.approx(0.95**100 * 100 / 0.05)


@pytest.mark.parametrize("seed", range(5))
def test_always_open_left_interval_covers_the_closed_form(seed):
    # each step: tiger behind the left door w.p. 1/2 (the doors reset it uniformly)
    model = tiger()
    est = discounted_return(product(model, translate('G F (P("tiger-left") > 0.9)')),
                            BeliefPolicy(lambda b: 1, batch=lambda B: np.ones(len(B), int)),
                            rng=np.random.default_rng(seed), runs=4000,
                            horizon=50, confidence=0.999)
    exact = -45 * (1 - 0.95**50) / 0.05
    assert est.lower + est.truncation <= exact <= est.upper - est.truncation


def test_bad_arguments():
    prod = product(tiger(), translate("true"))
    with pytest.raises(IltlError, match="runs"):
        discounted_return(prod, lambda b: 0, rng=np.random.default_rng(0), runs=1)
    with pytest.raises(IltlError, match="Generator"):
        discounted_return(prod, lambda b: 0, rng=0)  # type: ignore[arg-type]
