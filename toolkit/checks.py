"""Argument checks shared by the simulators, estimators and verifiers: one-line errors.

Each check returns the value it accepted (converted: a Python ``int``, a ``float``) and raises
``error`` -- :class:`~toolkit.errors.IltlError` unless the caller names a subclass, such as
:class:`verification.stats.MonteCarloError` -- with a message that names the argument.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from toolkit.errors import IltlError


def check_rng(rng: Any, error: type[IltlError] = IltlError) -> np.random.Generator:
    """``rng`` itself when it is a :class:`numpy.random.Generator`, the only source of
    randomness the simulators take (never a seed or the global state)."""
    if not isinstance(rng, np.random.Generator):
        raise error(f"rng must be a numpy Generator (np.random.default_rng(seed)), got "
                    f"{type(rng).__name__}")
    return rng


def check_int(name: str, value: Any, minimum: int, error: type[IltlError] = IltlError) -> int:
    """``value`` as an ``int`` when it is a whole number (not a bool) of at least ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise error(f"{name} = {value!r}: must be a whole number")
    if value < minimum:
        raise error(f"{name} = {value!r}: must be at least {minimum}")
    return int(value)


def check_open_unit(name: str, value: Any, error: type[IltlError] = IltlError) -> float:
    """``value`` as a ``float`` when it lies strictly between 0 and 1 (a confidence level)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise error(f"{name} = {value!r}: must be a number strictly between 0 and 1") from None
    if not 0.0 < x < 1.0:
        raise error(f"{name} = {value!r}: must lie strictly between 0 and 1")
    return x


__all__ = ["check_int", "check_open_unit", "check_rng"]
