"""Parameter checks shared by the domain generators.

Every check raises :class:`toolkit.errors.ModelError` with a message that names the offending
parameter, so that ``iltl domain NAME --param ...`` can print it as one line.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any, TypeAlias

import numpy as np

from toolkit.errors import ModelError

Cell: TypeAlias = tuple[int, int]


def check_int(name: str, value: Any, minimum: int, maximum: int | None = None) -> int:
    """``value`` as an int in ``[minimum, maximum]`` (bools and non-integral numbers refused)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ModelError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if v < minimum or (maximum is not None and v > maximum):
        upper = "" if maximum is None else f" and <= {maximum}"
        raise ModelError(f"{name} = {v}: must be >= {minimum}{upper}")
    return v


def check_real(name: str, value: Any) -> float:
    """``value`` as a finite float."""
    if isinstance(value, bool):
        raise ModelError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ModelError(f"{name} = {value!r}: must be finite")
    return v


def check_probability(name: str, value: Any) -> float:
    """``value`` as a float in ``[0, 1]``."""
    v = check_real(name, value)
    if not 0.0 <= v <= 1.0:
        raise ModelError(f"{name} = {value!r}: must be a probability in [0, 1]")
    return v


def check_positive(name: str, value: Any) -> float:
    """``value`` as a finite float > 0."""
    v = check_real(name, value)
    if v <= 0.0:
        raise ModelError(f"{name} = {value!r}: must be > 0")
    return v


def check_discount(value: Any) -> float:
    """The discount factor, in ``(0, 1]``."""
    v = check_real("discount", value)
    if not 0.0 < v <= 1.0:
        raise ModelError(f"discount = {value!r}: must lie in (0, 1]")
    return v


def check_cell(name: str, cell: Any, width: int, height: int) -> Cell:
    """An ``(x, y)`` pair of ints with ``0 <= x < width`` and ``0 <= y < height``."""
    try:
        x, y = cell
    except (TypeError, ValueError):
        raise ModelError(f"{name}: expected an (x, y) pair, got {cell!r}") from None
    for v in (x, y):
        if isinstance(v, bool) or not isinstance(v, int | np.integer):
            raise ModelError(f"{name}: coordinates must be integers, got {cell!r}")
    x, y = int(x), int(y)
    if not (0 <= x < width and 0 <= y < height):
        raise ModelError(
            f"{name} = {(x, y)}: outside the {width} x {height} grid "
            f"(x in 0..{width - 1}, y in 0..{height - 1})"
        )
    return x, y


def is_cell(value: Any) -> bool:
    """Whether ``value`` looks like one ``(x, y)`` pair rather than a collection of pairs."""
    return (
        isinstance(value, Sequence)
        and not isinstance(value, str)
        and len(value) == 2
        and all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in value)
    )


def check_cells(
    name: str, cells: Any, width: int, height: int, *, distinct: bool = True
) -> tuple[Cell, ...]:
    """A single ``(x, y)`` pair or an iterable of pairs, as a tuple of in-range cells."""
    if cells is None:
        return ()
    if is_cell(cells):
        cells = [cells]
    if isinstance(cells, str) or not isinstance(cells, Iterable):
        raise ModelError(f"{name}: expected an (x, y) pair or a list of pairs, got {cells!r}")
    out: list[Cell] = []
    for i, c in enumerate(cells):
        cell = check_cell(f"{name}[{i}]", c, width, height)
        if distinct and cell in out:
            raise ModelError(f"{name}: cell {cell} is listed twice")
        out.append(cell)
    return tuple(out)


def grid_moves(width: int, height: int,
               moves: Sequence[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """For a ``width x height`` grid (cell ``y * width + x``): ``target[a, c]``, the cell that
    move ``moves[a] = (dx, dy)`` leads to from ``c`` (``c`` itself where the boundary blocks
    it), and ``inside[a, c]``, whether that move stays inside the grid."""
    idx = np.arange(width * height)
    x, y = idx % width, idx // width
    target, inside = [], []
    for dx, dy in moves:
        xp, yp = x + dx, y + dy
        ok = (xp >= 0) & (xp < width) & (yp >= 0) & (yp < height)
        target.append(np.where(ok, yp * width + xp, idx))
        inside.append(ok)
    return np.array(target), np.array(inside)
