"""Shared fixtures. Tests that read ../shared/ skip cleanly when it is absent."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from toolkit.model import POMDP

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
MODELS = SHARED / "models"


def shared_path(*parts: str) -> Path:
    """A path under ../shared/, or a clean skip of the calling test when it is missing."""
    p = SHARED.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"{p} is not available")
    return p


@pytest.fixture
def tiger() -> POMDP:
    """The classic Tiger problem (tiger.95), built by hand for tests that need no files."""
    T = np.array(
        [
            [[1.0, 0.0], [0.0, 1.0]],
            [[0.5, 0.5], [0.5, 0.5]],
            [[0.5, 0.5], [0.5, 0.5]],
        ]
    )
    Z = np.array(
        [
            [[0.85, 0.15], [0.15, 0.85]],
            [[0.5, 0.5], [0.5, 0.5]],
            [[0.5, 0.5], [0.5, 0.5]],
        ]
    )
    R = np.array([[-1.0, -1.0], [-100.0, 10.0], [10.0, -100.0]])
    return POMDP.create(
        ["tiger-left", "tiger-right"],
        ["listen", "open-left", "open-right"],
        ["tiger-left", "tiger-right"],
        T,
        Z,
        R,
        0.95,
        name="tiger",
    )


def random_model(
    rng: np.random.Generator, n_s: int, n_a: int, n_o: int, *, zeros: float = 0.3
) -> POMDP:
    """A random valid POMDP with some structural zeros (every row keeps one non-zero)."""

    def stochastic(shape: tuple[int, ...]) -> np.ndarray:
        x = rng.random(shape) * (rng.random(shape) > zeros)
        idx = rng.integers(shape[-1], size=shape[:-1])
        np.put_along_axis(x, idx[..., None], rng.random(shape[:-1])[..., None] + 0.1, axis=-1)
        return x / x.sum(axis=-1, keepdims=True)

    return POMDP.create(
        n_s,
        n_a,
        n_o,
        stochastic((n_a, n_s, n_s)),
        stochastic((n_a, n_s, n_o)),
        rng.normal(size=(n_a, n_s)),
        float(rng.uniform(0.5, 0.99)),
        stochastic((n_s,)),
    )
