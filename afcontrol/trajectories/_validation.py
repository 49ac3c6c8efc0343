"""Shared argument checks and number formatting for the trajectory classes.

Every check raises with a message of the form ``"<Owner>: <what was expected>,
<what arrived>"`` so that tests can compare messages word for word.
"""

from __future__ import annotations

import operator
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afcontrol.errors import ConfigError, DimensionError, TrajectoryError

FloatArray = NDArray[np.float64]


def as_float_array(value: Any, name: str, owner: str) -> FloatArray:
    """Convert ``value`` to a new float64 array, without reshaping it.

    Raises:
        TrajectoryError: If ``value`` is a string or cannot be read as numbers.
    """
    if isinstance(value, (str, bytes)):
        raise TrajectoryError(f"{owner}: {name} must be numeric, got {value!r}")
    try:
        return np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{owner}: {name} must be numeric, got {value!r}") from None


def require_finite(array: FloatArray, name: str, owner: str) -> None:
    """Raise if any entry of ``array`` is NaN or infinite, naming the first one.

    Raises:
        TrajectoryError: ``"<owner>: <name> must be finite, got inf"`` for a
            scalar, ``"<owner>: <name> must be finite, but <name>[1] = nan"``
            for an array.
    """
    bad = ~np.isfinite(array)
    if not bad.any():
        return
    if array.ndim == 0:
        raise TrajectoryError(f"{owner}: {name} must be finite, got {float(array)!r}")
    index = tuple(int(i) for i in np.argwhere(bad)[0])
    where = "[" + ", ".join(str(i) for i in index) + "]"
    raise TrajectoryError(
        f"{owner}: {name} must be finite, but {name}{where} = {float(array[index])!r}"
    )


def as_vector(value: Any, name: str, owner: str) -> FloatArray:
    """Read a finite vector of shape (n,) with n >= 1 (no scalar broadcasting).

    Raises:
        DimensionError: If the array is not one-dimensional or is empty.
        TrajectoryError: If it is not numeric or not finite.
    """
    array = as_float_array(value, name, owner)
    if array.ndim != 1:
        raise DimensionError(f"{owner}: {name} must have shape (n,), got shape {array.shape}")
    if array.shape[0] == 0:
        raise DimensionError(f"{owner}: {name} must have at least one joint, got shape (0,)")
    require_finite(array, name, owner)
    return array


def as_scalar(value: Any, name: str, owner: str) -> float:
    """Read one finite float.

    Raises:
        DimensionError: If ``value`` is an array with more than zero dimensions.
        TrajectoryError: If it is not numeric or not finite.
    """
    array = as_float_array(value, name, owner)
    if array.ndim != 0:
        raise DimensionError(f"{owner}: {name} must be a scalar, got shape {array.shape}")
    require_finite(array, name, owner)
    return float(array)


def as_positive_int(value: Any, name: str, owner: str) -> int:
    """Read a strictly positive integer (``bool`` is rejected).

    Raises:
        ConfigError: If ``value`` is not an integer or is not positive.
    """
    if isinstance(value, bool):
        raise ConfigError(f"{owner}: {name} must be a positive integer, got {value!r}")
    try:
        number = operator.index(value)
    except TypeError:
        raise ConfigError(f"{owner}: {name} must be a positive integer, got {value!r}") from None
    if number < 1:
        raise ConfigError(f"{owner}: {name} must be a positive integer, got {number}")
    return number


def as_knot_times(value: Any, name: str, owner: str) -> FloatArray:
    """Read strictly increasing, finite times of shape (K,) with K >= 2.

    Raises:
        DimensionError: If the array is not one-dimensional.
        TrajectoryError: If K < 2, a time is not finite or the times do not
            strictly increase.
    """
    times = as_float_array(value, name, owner)
    if times.ndim != 1:
        raise DimensionError(f"{owner}: {name} must have shape (K,), got shape {times.shape}")
    if times.shape[0] < 2:
        raise TrajectoryError(f"{owner}: {name} needs at least 2 entries, got {times.shape[0]}")
    require_finite(times, name, owner)
    steps = np.diff(times)
    if np.any(steps <= 0.0):
        k = int(np.argmax(steps <= 0.0)) + 1
        raise TrajectoryError(
            f"{owner}: {name} must be strictly increasing, but {name}[{k}] = "
            f"{float(times[k])!r} is not greater than {name}[{k - 1}] = {float(times[k - 1])!r}"
        )
    return times


def as_joint_names(value: Sequence[str], n: int, owner: str) -> tuple[str, ...]:
    """Read ``n`` distinct, non-empty joint names.

    Raises:
        DimensionError: If there are not exactly ``n`` names.
        ConfigError: If a name is not a non-empty string or is repeated.
    """
    if isinstance(value, str):
        raise ConfigError(f"{owner}: joint_names must be a sequence of strings, got {value!r}")
    names = tuple(value)
    if len(names) != n:
        raise DimensionError(
            f"{owner}: joint_names has {len(names)} names but the trajectory has n = {n} joints"
        )
    for i, name in enumerate(names):
        if not isinstance(name, str) or not name.strip():
            raise ConfigError(f"{owner}: joint_names[{i}] must be a non-empty string, got {name!r}")
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise ConfigError(f"{owner}: joint name {name!r} appears more than once")
        seen.add(name)
    return names


def frozen(array: FloatArray) -> FloatArray:
    """Return a C-contiguous float64 copy of ``array`` that cannot be written to."""
    out = np.ascontiguousarray(array, dtype=np.float64).copy()
    out.flags.writeable = False
    return out


def fmt_vector(array: FloatArray) -> str:
    """Format a vector compactly for ``repr``: ``[1, 0.159155]``."""
    return "[" + ", ".join(f"{float(x):.6g}" for x in np.ravel(array)) + "]"
