"""Sinusoidal reference, one sine per joint."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from afcontrol.errors import DimensionError
from afcontrol.kinds import Key
from afcontrol.trajectories._validation import (
    FloatArray,
    as_float_array,
    as_positive_int,
    fmt_vector,
    frozen,
    require_finite,
)
from afcontrol.trajectories.base import Trajectory


@njit(cache=True)
def _sinusoid_into(t, offset, amplitude, omega, phase, qd, vd, ad):  # pragma: no cover - numba
    """q_i = o_i + A_i sin(ω_i t + φ_i) and its two derivatives, in place."""
    for i in range(qd.shape[0]):
        angle = omega[i] * t + phase[i]
        s = math.sin(angle)
        c = math.cos(angle)
        qd[i] = offset[i] + amplitude[i] * s
        vd[i] = amplitude[i] * omega[i] * c
        ad[i] = -amplitude[i] * omega[i] * omega[i] * s


@njit(cache=True)
def _sinusoid_samples(times, offset, amplitude, omega, phase, qd, vd, ad):  # pragma: no cover - numba
    """Row k of (K, n) arrays = :func:`_sinusoid_into` at times[k] (the same expressions, bit for bit)."""
    for k in range(times.shape[0]):
        t = times[k]
        for i in range(qd.shape[1]):
            angle = omega[i] * t + phase[i]
            s = math.sin(angle)
            c = math.cos(angle)
            qd[k, i] = offset[i] + amplitude[i] * s
            vd[k, i] = amplitude[i] * omega[i] * c
            ad[k, i] = -amplitude[i] * omega[i] * omega[i] * s


class Sinusoid(Trajectory):
    """Per-joint sinusoid q_d,i(t) = o_i + A_i sin(2π f_i t + φ_i).

    Derivatives: q̇_d,i = A_i ω_i cos(ω_i t + φ_i) and
    q̈_d,i = −A_i ω_i² sin(ω_i t + φ_i), with ω_i = 2π f_i.

    Without ``n``, ``amplitude`` must be an array of shape (n,) and defines n;
    ``frequency``, ``phase`` and ``offset`` are then either scalars (shared by
    every joint) or arrays of the same shape. With ``n=`` given, every
    argument, ``amplitude`` included, may be a scalar.

    Example:
        The paper's section 4 reference q_d = [sin t, 2 sin t] is
        ``Sinusoid(amplitude=[1.0, 2.0], frequency=1 / (2 * np.pi))``.

    Args:
        amplitude: A, shape (n,) or scalar with ``n=``, rad.
        frequency: f, shape (n,) or scalar, Hz (may be zero or negative).
        phase: φ, shape (n,) or scalar, rad.
        offset: o, shape (n,) or scalar, rad.
        n: Number of joints; needed only to broadcast a scalar amplitude.

    Raises:
        DimensionError: If an argument is not a scalar or of shape (n,), e.g.
            ``"Sinusoid: amplitude has shape (3,) but frequency has shape (2,)"``.
        TrajectoryError: If an argument is not finite.
        ConfigError: If ``n`` is not a positive integer.
    """

    kind = "sinusoid"
    keys = {"amplitude": Key("per_joint", 0.0), "frequency": Key("per_joint", 0.0), "phase": Key("per_joint", 0.0),
            "offset": Key("per_joint_or_pose", "pose")}

    def __init__(
        self,
        amplitude: ArrayLike,
        frequency: ArrayLike,
        phase: ArrayLike = 0.0,
        offset: ArrayLike = 0.0,
        *,
        n: int | None = None,
    ) -> None:
        owner = type(self).__name__
        raw = {
            "amplitude": as_float_array(amplitude, "amplitude", owner),
            "frequency": as_float_array(frequency, "frequency", owner),
            "phase": as_float_array(phase, "phase", owner),
            "offset": as_float_array(offset, "offset", owner),
        }
        for name, array in raw.items():
            if array.ndim > 1:
                raise DimensionError(
                    f"{owner}: {name} must be a scalar or have shape (n,), got shape {array.shape}"
                )
        if n is None:
            amp = raw["amplitude"]
            if amp.ndim == 0:
                raise DimensionError(
                    f"{owner}: amplitude is a scalar, so the number of joints is unknown; "
                    "pass n= or an amplitude of shape (n,)"
                )
            if amp.shape[0] == 0:
                raise DimensionError(
                    f"{owner}: amplitude must have at least one joint, got shape (0,)"
                )
            n_joints = amp.shape[0]
            for name, array in raw.items():
                if array.ndim == 1 and array.shape != amp.shape:
                    raise DimensionError(
                        f"{owner}: amplitude has shape {amp.shape} "
                        f"but {name} has shape {array.shape}"
                    )
        else:
            n_joints = as_positive_int(n, "n", owner)
            for name, array in raw.items():
                if array.ndim == 1 and array.shape != (n_joints,):
                    raise DimensionError(
                        f"{owner}: {name} has shape {array.shape} but n = {n_joints} "
                        f"requires shape ({n_joints},) or a scalar"
                    )
        for name, array in raw.items():
            require_finite(array, name, owner)

        self.n = n_joints
        self.amplitude = frozen(np.broadcast_to(raw["amplitude"], (n_joints,)))
        self.frequency = frozen(np.broadcast_to(raw["frequency"], (n_joints,)))
        self.phase = frozen(np.broadcast_to(raw["phase"], (n_joints,)))
        self.offset = frozen(np.broadcast_to(raw["offset"], (n_joints,)))
        self._omega = frozen(2.0 * np.pi * self.frequency)

    def evaluate_into(self, t: float, qd: FloatArray, vd: FloatArray, ad: FloatArray) -> None:
        """Write q_d(t), q̇_d(t), q̈_d(t) into arrays of shape (n,); see :class:`Trajectory`."""
        _sinusoid_into(t, self.offset, self.amplitude, self._omega, self.phase, qd, vd, ad)

    def _sample_into(self, times: FloatArray, qd: FloatArray, vd: FloatArray, ad: FloatArray) -> None:
        _sinusoid_samples(times, self.offset, self.amplitude, self._omega, self.phase, qd, vd, ad)

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"kind": "sinusoid", "n", "amplitude", "frequency", "phase", "offset"}``."""
        return {
            "kind": "sinusoid",
            "n": self.n,
            "amplitude": self.amplitude.tolist(),
            "frequency": self.frequency.tolist(),
            "phase": self.phase.tolist(),
            "offset": self.offset.tolist(),
        }

    def __repr__(self) -> str:
        return (
            f"Sinusoid(amplitude={fmt_vector(self.amplitude)}, "
            f"frequency={fmt_vector(self.frequency)}, phase={fmt_vector(self.phase)}, "
            f"offset={fmt_vector(self.offset)})"
        )
