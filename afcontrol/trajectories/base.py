"""Base class of reference trajectories.

A reference trajectory gives, for n joints, the desired position q_d(t), velocity
q̇_d(t) and acceleration q̈_d(t) that the tracking error e = q − q_d of the
paper's equation (9) is measured against. Units are rad, rad/s and rad/s² for
revolute joints (m, m/s, m/s² for prismatic ones); time t is in s.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from afcontrol.errors import DimensionError, TrajectoryError
from afcontrol.kinds import Kind, Registry
from afcontrol.trajectories._validation import FloatArray, as_float_array


class TrajectoryPoint(NamedTuple):
    """The reference at one instant.

    Attributes:
        qd: Desired positions q_d(t), shape (n,), rad.
        vd: Desired velocities q̇_d(t), shape (n,), rad/s.
        ad: Desired accelerations q̈_d(t), shape (n,), rad/s².
    """

    qd: FloatArray
    vd: FloatArray
    ad: FloatArray


class TrajectorySamples(NamedTuple):
    """The reference at K instants, time on axis 0.

    Attributes:
        qd: Desired positions, shape (K, n), rad.
        vd: Desired velocities, shape (K, n), rad/s.
        ad: Desired accelerations, shape (K, n), rad/s².
    """

    qd: FloatArray
    vd: FloatArray
    ad: FloatArray


#: Trajectory kinds of ``[trajectory]``, by ``kind`` (registered in :mod:`afcontrol.trajectories`).
TRAJECTORIES = Registry("trajectory")


class Trajectory(Kind, ABC):
    """A reference q_d(t), q̇_d(t), q̈_d(t) for n joints.

    Subclasses set :attr:`n` in their constructor, validate every parameter
    there, and implement :meth:`evaluate_into`, :meth:`to_dict` and
    ``__repr__``. A scenario kind also declares ``kind`` and ``keys``
    (:mod:`afcontrol.kinds`). Parameters are stored as read-only arrays: a trajectory does
    not change after construction.

    Attributes:
        n: Number of joints.
    """

    n: int

    @abstractmethod
    def evaluate_into(self, t: float, qd: FloatArray, vd: FloatArray, ad: FloatArray) -> None:
        """Write q_d(t), q̇_d(t), q̈_d(t) into preallocated arrays.

        This is the hot path (called every control step), so it allocates
        nothing and checks nothing: the caller passes a finite ``t`` and three
        C-contiguous float64 arrays of shape (n,).

        Args:
            t: Time, s.
            qd: Output, desired positions, shape (n,), rad. Overwritten.
            vd: Output, desired velocities, shape (n,), rad/s. Overwritten.
            ad: Output, desired accelerations, shape (n,), rad/s². Overwritten.
        """

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """Return the parameters as plain JSON-able data (for result metadata).

        Returns:
            A dict of str, int, float, lists and ``None`` only, with a ``"kind"``
            entry naming the trajectory type.
        """

    def evaluate(self, t: float) -> TrajectoryPoint:
        """Return q_d(t), q̇_d(t), q̈_d(t) in new arrays.

        Args:
            t: Time, s.

        Returns:
            A :class:`TrajectoryPoint` of three arrays of shape (n,).

        Raises:
            TrajectoryError: If ``t`` is not a finite number.
        """
        t = _as_time(t)
        qd, vd, ad = np.empty(self.n), np.empty(self.n), np.empty(self.n)
        self.evaluate_into(t, qd, vd, ad)
        return TrajectoryPoint(qd, vd, ad)

    def sample(self, times: ArrayLike) -> TrajectorySamples:
        """Evaluate the reference at several instants.

        Args:
            times: Instants, shape (K,), s, in any order.

        Returns:
            A :class:`TrajectorySamples` of three arrays of shape (K, n); row k
            is the reference at ``times[k]``, bit for bit what
            :meth:`evaluate_into` gives.

        Raises:
            DimensionError: If ``times`` is not one-dimensional.
            TrajectoryError: If a time is not finite.
        """
        ts = as_float_array(times, "times", "sample")
        if ts.ndim != 1:
            raise DimensionError(f"sample: times must have shape (K,), got shape {ts.shape}")
        if not np.all(np.isfinite(ts)):
            k = int(np.argmax(~np.isfinite(ts)))
            raise TrajectoryError(
                f"sample: times must be finite, but times[{k}] = {float(ts[k])!r}"
            )
        qd = np.empty((ts.shape[0], self.n))
        vd = np.empty_like(qd)
        ad = np.empty_like(qd)
        self._sample_into(np.ascontiguousarray(ts), qd, vd, ad)
        return TrajectorySamples(qd, vd, ad)

    def _sample_into(self, times: FloatArray, qd: FloatArray, vd: FloatArray, ad: FloatArray) -> None:
        """Fill rows k of (K, n) arrays with the reference at finite ``times[k]``, bit for bit what
        :meth:`evaluate_into` gives. This loop calls :meth:`evaluate_into` per instant; subclasses
        override it with a vectorized (numba or numpy) version of the same arithmetic."""
        for k in range(times.shape[0]):
            self.evaluate_into(float(times[k]), qd[k], vd[k], ad[k])


def _as_time(t: Any) -> float:
    """Read one finite time in s, or raise :class:`TrajectoryError`."""
    if isinstance(t, (str, bytes)):
        raise TrajectoryError(f"evaluate: t must be a number, got {t!r}")
    try:
        value = float(t)
    except (TypeError, ValueError):
        raise TrajectoryError(f"evaluate: t must be a number, got {t!r}") from None
    if not math.isfinite(value):
        raise TrajectoryError(f"evaluate: t must be finite, got {value!r}")
    return value
