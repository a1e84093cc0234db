"""Argument checks shared by the public functions: one-line errors naming argument, value, range."""
from __future__ import annotations

import numpy as np

from .errors import TerramechError

__all__ = ["as_checked_array", "argument_shape", "require_finite", "frozen_array"]


def _describe(low: float, high: float, low_open: bool, high_open: bool) -> str:
    left = "(" if low_open else "["
    right = ")" if high_open else "]"
    return f"{left}{low:g}, {high:g}{right}"


def as_checked_array(
    name: str,
    value,
    *,
    low: float = -np.inf,
    high: float = np.inf,
    low_open: bool = False,
    high_open: bool = False,
    hint: str = "",
) -> np.ndarray:
    """Return ``value`` as a float64 array after checking every element is finite and in range.

    NaN fails every comparison, so it is reported like any other out-of-range value.

    Raises
    ------
    TerramechError
        Naming ``name``, the first offending value (with its index for arrays) and the range.
    """
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TerramechError(f"{name} must be a number or an array of numbers, got {value!r}") from exc
    above = array > low if low_open else array >= low
    below = array < high if high_open else array <= high
    inside = above & below & np.isfinite(array)
    if not np.all(inside):
        bad_index = np.unravel_index(np.argmin(inside), array.shape) if array.ndim else ()
        where = f"[{', '.join(str(int(i)) for i in bad_index)}]" if array.ndim else ""
        message = (
            f"{name}{where} = {float(array[bad_index])!r} is outside the allowed range "
            f"{_describe(low, high, low_open, high_open)}"
        )
        raise TerramechError(f"{message}; {hint}" if hint else message)
    return array


def argument_shape(**shapes: tuple[int, ...]) -> tuple[int, ...]:
    """Broadcast shape of the named arguments' shapes, or an error naming every argument's shape."""
    try:
        return np.broadcast_shapes(*shapes.values())
    except ValueError as exc:
        listed = ", ".join(f"{name} {tuple(shape)}" for name, shape in shapes.items())
        raise TerramechError(f"the argument shapes do not broadcast together: {listed}") from exc


def require_finite(**values) -> None:
    """Raise if a computed result is NaN or infinite instead of returning it.

    Only parameters far outside the physical range (moduli near the largest double, a 10 m wheel
    with n near 3) get here; the message says so rather than passing a NaN on.
    """
    for name, value in values.items():
        if not np.all(np.isfinite(value)):
            raise TerramechError(
                f"{name} is not finite: the soil and wheel parameters give stresses beyond double "
                "precision (check the moduli, the wheel size and their units)"
            )


def frozen_array(array: np.ndarray):
    """A read-only copy of ``array``, or a plain float for 0-d input (keeps scalar soils light)."""
    if array.ndim == 0:
        return float(array)
    out = np.array(array, dtype=np.float64)
    out.setflags(write=False)
    return out
