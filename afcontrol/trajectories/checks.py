"""Checks of a reference against joint limits before it is simulated."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from afcontrol.errors import ConfigError, DimensionError, TrajectoryError
from afcontrol.trajectories._validation import FloatArray, as_float_array, as_joint_names, as_scalar
from afcontrol.trajectories.base import Trajectory

_OWNER = "check_limits"
#: Instants sampled at once (bounds the check's memory to a few MB for any duration).
CHUNK = 65536


def check_limits(
    trajectory: Trajectory,
    duration: float,
    lower: ArrayLike,
    upper: ArrayLike,
    velocity_limit: ArrayLike,
    joint_names: Sequence[str],
    samples_per_second: float = 200.0,
) -> None:
    """Check that q_d stays in [lower, upper] and |q̇_d| <= velocity_limit on [0, duration].

    The reference is sampled at ``ceil(duration * samples_per_second) + 1``
    evenly spaced instants, both ends included, :data:`CHUNK` instants at a time; a violation that lasts less
    than one sampling interval can be missed. Infinite limits are never
    violated (use them for continuous joints or unlimited velocities).

    The first violation in time is reported; at the same instant, a position
    violation before a velocity one, and the lowest joint index first. Values
    are printed with 3 decimals, or more when needed to tell the value from
    the limit, e.g.::

        reference leaves the position limits: joint 'panda_joint4' reaches
        -0.012 rad at t = 0.000 s, limits [-3.072, -0.070]
        reference leaves the velocity limits: joint 'shoulder' reaches
        -2.513 rad/s at t = 0.250 s, limits [-2.000, 2.000]

    (each on one line).

    Args:
        trajectory: The reference to check.
        duration: Length of the checked interval, s, > 0.
        lower: Lower position limits, shape (n,), rad; may be −inf.
        upper: Upper position limits, shape (n,), rad; may be +inf.
        velocity_limit: Velocity limits, shape (n,), rad/s, >= 0; may be +inf.
        joint_names: n names used in the message.
        samples_per_second: Sampling rate of the check, 1/s, > 0.

    Raises:
        TrajectoryError: If the reference leaves a limit (message as above),
            or if a limit is NaN, lower > upper or a velocity limit is negative.
        DimensionError: If a limit or the names do not match n joints.
        ConfigError: If ``duration`` or ``samples_per_second`` is not positive.
    """
    n = trajectory.n
    duration_s = as_scalar(duration, "duration", _OWNER)
    if duration_s <= 0.0:
        raise ConfigError(f"{_OWNER}: duration must be positive, got {duration_s!r}")
    rate = as_scalar(samples_per_second, "samples_per_second", _OWNER)
    if rate <= 0.0:
        raise ConfigError(f"{_OWNER}: samples_per_second must be positive, got {rate!r}")
    low = _limit_vector(lower, "lower", n)
    high = _limit_vector(upper, "upper", n)
    vmax = _limit_vector(velocity_limit, "velocity_limit", n)
    names = as_joint_names(joint_names, n, _OWNER)
    if np.any(low > high):
        j = int(np.argmax(low > high))
        raise TrajectoryError(
            f"{_OWNER}: joint {names[j]!r} has lower limit {float(low[j])!r} "
            f"above upper limit {float(high[j])!r}"
        )
    if np.any(vmax < 0.0):
        j = int(np.argmax(vmax < 0.0))
        raise TrajectoryError(
            f"{_OWNER}: joint {names[j]!r} has a negative velocity limit {float(vmax[j])!r}"
        )

    count = max(2, math.ceil(duration_s * rate - 1e-9) + 1)
    step = duration_s / (count - 1)
    for k0 in range(0, count, CHUNK):  # bounded memory for any duration; each chunk one vectorized sample
        times = np.arange(k0, min(k0 + CHUNK, count)) * step
        if k0 + CHUNK >= count:
            times[-1] = duration_s
        qd, vd, _ = trajectory.sample(times)
        position_bad = (qd < low) | (qd > high)
        velocity_bad = np.abs(vd) > vmax
        k_position = _first_row(position_bad)
        k_velocity = _first_row(velocity_bad)
        if k_position is not None or k_velocity is not None:
            break
    else:
        return
    if k_velocity is None or (k_position is not None and k_position <= k_velocity):
        assert k_position is not None
        j = int(np.argmax(position_bad[k_position]))
        value, bounds, kind, unit = qd[k_position, j], (low[j], high[j]), "position", "rad"
        k = k_position
    else:
        j = int(np.argmax(velocity_bad[k_velocity]))
        value, bounds, kind, unit = vd[k_velocity, j], (-vmax[j], vmax[j]), "velocity", "rad/s"
        k = k_velocity
    exceeded = bounds[0] if value < bounds[0] else bounds[1]
    digits = _digits_to_tell_apart(float(value), float(exceeded))
    raise TrajectoryError(
        f"reference leaves the {kind} limits: joint {names[j]!r} reaches "
        f"{value:.{digits}f} {unit} at t = {times[k]:.3f} s, "
        f"limits [{bounds[0]:.{digits}f}, {bounds[1]:.{digits}f}]"
    )


def _limit_vector(value: ArrayLike, name: str, n: int) -> FloatArray:
    """Read limits of shape (n,); infinities are allowed, NaN is not."""
    limits = as_float_array(value, name, _OWNER)
    if limits.shape != (n,):
        raise DimensionError(
            f"{_OWNER}: {name} must have shape ({n},) for a trajectory with n = {n} joints, "
            f"got shape {limits.shape}"
        )
    if np.any(np.isnan(limits)):
        j = int(np.argmax(np.isnan(limits)))
        raise TrajectoryError(f"{_OWNER}: {name}[{j}] is nan; use ±inf for no limit")
    return limits


def _first_row(mask: np.ndarray) -> int | None:
    """Index of the first row of a (K, n) boolean mask with a True entry, or None."""
    rows = mask.any(axis=1)
    return int(np.argmax(rows)) if rows.any() else None


def _digits_to_tell_apart(value: float, limit: float) -> int:
    """Fewest decimals >= 3 (at most 12) for which ``value`` and ``limit`` print differently."""
    for digits in range(3, 13):
        if f"{value:.{digits}f}" != f"{limit:.{digits}f}":
            return digits
    return 12
