"""Interpolating spline through timed waypoints."""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from afcontrol.errors import ConfigError, DimensionError
from afcontrol.kinds import Key
from afcontrol.trajectories._validation import (
    FloatArray,
    as_float_array,
    as_knot_times,
    frozen,
    require_finite,
)
from afcontrol.trajectories.base import Trajectory


@njit(cache=True)
def _ppoly_into(t, breaks, coeffs, q_first, q_last, qd, vd, ad):  # pragma: no cover - numba
    """Evaluate a piecewise polynomial and its first two derivatives, in place.

    ``coeffs`` has shape (k+1, K−1, n) in scipy's PPoly layout: on piece i,
    q(t) = Σ_m coeffs[m, i] (t − breaks[i])^(k−m). Outside [breaks[0],
    breaks[-1]] the first or last pose is held with zero velocity and
    acceleration.
    """
    n = qd.shape[0]
    if t < breaks[0] or t > breaks[-1]:
        q_hold = q_first if t < breaks[0] else q_last
        for j in range(n):
            qd[j] = q_hold[j]
            vd[j] = 0.0
            ad[j] = 0.0
        return
    pieces = breaks.shape[0] - 1
    i = np.searchsorted(breaks, t, side="right") - 1
    if i > pieces - 1:
        i = pieces - 1
    dt = t - breaks[i]
    order = coeffs.shape[0]
    for j in range(n):
        # Horner's scheme for the value, the first derivative and half the second.
        p = coeffs[0, i, j]
        dp = 0.0
        half_ddp = 0.0
        for m in range(1, order):
            half_ddp = half_ddp * dt + dp
            dp = dp * dt + p
            p = p * dt + coeffs[m, i, j]
        qd[j] = p
        vd[j] = dp
        ad[j] = 2.0 * half_ddp


@njit(cache=True)
def _ppoly_samples(times, breaks, coeffs, q_first, q_last, qd, vd, ad):  # pragma: no cover - numba
    """Row k of (K, n) arrays = :func:`_ppoly_into` at times[k]."""
    for k in range(times.shape[0]):
        _ppoly_into(times[k], breaks, coeffs, q_first, q_last, qd[k], vd[k], ad[k])


#: End conditions of the cubic spline: rest at both ends, or scipy's not-a-knot (q⃛ continuous at the second
#: and the last-but-one knot, so a cubic polynomial is reproduced exactly).
END_CONDITIONS = ("clamped", "not-a-knot")


def _clamped_coefficients(times: FloatArray, waypoints: FloatArray, degree: int, end: str = "clamped",
                          velocities: FloatArray | None = None) -> FloatArray:
    """PPoly coefficients, shape (degree+1, K−1, n), of the interpolant (rest-to-rest unless told otherwise)."""
    # imported here: scipy.interpolate (with scipy.optimize) costs about 0.4 s, and only splines need it
    from scipy.interpolate import CubicHermiteSpline, CubicSpline, make_interp_spline

    if velocities is not None:
        return np.ascontiguousarray(CubicHermiteSpline(times, waypoints, velocities, axis=0).c)
    if degree == 3:
        return np.ascontiguousarray(CubicSpline(times, waypoints, axis=0, bc_type=end).c)
    zero = np.zeros(waypoints.shape[1])
    rest = [(1, zero), (2, zero)]
    bspline = make_interp_spline(times, waypoints, k=5, bc_type=(rest, rest), axis=0)
    # Local Taylor coefficients on each piece; BSpline evaluates at a knot from the right.
    coeffs = np.empty((6, times.shape[0] - 1, waypoints.shape[1]))
    factorial = 1.0
    for order in range(6):
        if order > 0:
            factorial *= order
        coeffs[5 - order] = bspline(times[:-1], nu=order) / factorial
    return coeffs


class Spline(Trajectory):
    """Rest-to-rest spline interpolating waypoints at strictly increasing times.

    ``degree=3`` (default) is the clamped cubic spline
    (``scipy.interpolate.CubicSpline(bc_type="clamped")``): C² on
    [t_0, t_{K−1}], zero velocity at both ends, the smallest ∫‖q̈‖² dt among C²
    interpolants with those end conditions. Its acceleration at the ends is
    generally not zero, so q̈_d jumps there when the hold starts or ends.

    ``degree=5`` is the quintic spline with zero velocity *and* acceleration at
    both ends (``make_interp_spline(k=5)``): C⁴ inside and C² including the
    holds, at the price of a larger overshoot between distant waypoints. With
    two waypoints it is exactly :class:`Quintic`.

    ``end="not-a-knot"`` (cubic only) replaces the rest conditions by
    scipy's not-a-knot ones: the end velocities are whatever the data imply,
    and a cubic polynomial sampled at the knots is reproduced exactly.
    ``velocities`` (shape (K, n)) gives q̇ at every knot instead: the
    piecewise cubic Hermite interpolant, C¹ (q̈ jumps at the knots), through
    the given positions *and* velocities.

    Outside [times[0], times[-1]] the first (last) waypoint is held with zero
    velocity and acceleration (a jump in q̇ where the ends do not rest). Evaluation uses the piecewise-polynomial
    coefficients in a small compiled kernel (no allocation per call).

    Args:
        times: Knot times t_k, shape (K,), K >= 2, strictly increasing, s.
        waypoints: Poses q_k at those times, shape (K, n), rad.
        degree: 3 or 5, see above.
        end: ``"clamped"`` (rest, default) or ``"not-a-knot"`` (degree 3).
        velocities: q̇ at each knot, shape (K, n), rad/s (degree 3, clamped), or ``None``.

    Raises:
        DimensionError: If ``waypoints`` or ``velocities`` is not of shape (K, n).
        TrajectoryError: If a value is not finite, K < 2 or the times do not
            strictly increase.
        ConfigError: If ``degree`` is neither 3 nor 5, or ``end``/``velocities``
            do not go with it.
    """

    kind = "spline"
    keys = {"times": Key("list"), "waypoints": Key("list"), "degree": Key("integer", 3),
            "end_condition": Key("choice", "clamped", choices=END_CONDITIONS)}

    @classmethod
    def from_keys(cls, robot, times, waypoints, degree, end_condition) -> "Spline":
        try:
            return cls(times, waypoints, degree=degree, end=end_condition)
        except ConfigError as exc:
            raise ConfigError(f"trajectory: {exc}") from None

    def __init__(self, times: ArrayLike, waypoints: ArrayLike, *, degree: int = 3, end: str = "clamped",
                 velocities: ArrayLike | None = None) -> None:
        owner = type(self).__name__
        self._setup(owner, times, waypoints, degree, points_name="waypoints", end=end, velocities=velocities)

    def _setup(
        self, owner: str, times: ArrayLike, points: ArrayLike, degree: int, points_name: str,
        end: str = "clamped", velocities: ArrayLike | None = None,
    ) -> None:
        """Validate, fit and store; shared with :class:`CsvTrajectory`."""
        if isinstance(degree, bool) or degree not in (3, 5):
            raise ConfigError(f"{owner}: degree must be 3 or 5, got {degree!r}")
        if end not in END_CONDITIONS:
            raise ConfigError(f"{owner}: end must be one of {', '.join(map(repr, END_CONDITIONS))}, got {end!r}")
        if end != "clamped" and degree != 3:
            raise ConfigError(f"{owner}: end = {end!r} is for the cubic spline (degree 3), got degree {degree}")
        if velocities is not None and (degree != 3 or end != "clamped"):
            raise ConfigError(f"{owner}: given velocities make a cubic Hermite spline; "
                              f"they go with neither degree 5 nor end = 'not-a-knot'")
        ts = as_knot_times(times, "times", owner)
        qs = as_float_array(points, points_name, owner)
        if qs.ndim != 2 or qs.shape[0] != ts.shape[0] or qs.shape[1] == 0:
            raise DimensionError(
                f"{owner}: times has shape {ts.shape} so {points_name} must have shape "
                f"({ts.shape[0]}, n) with n >= 1, got shape {qs.shape}"
            )
        require_finite(qs, points_name, owner)
        vs = None
        if velocities is not None:
            vs = as_float_array(velocities, "velocities", owner)
            if vs.shape != qs.shape:
                raise DimensionError(f"{owner}: velocities must have the shape of {points_name} {qs.shape}, "
                                     f"got shape {vs.shape}")
            require_finite(vs, "velocities", owner)
        self.n = qs.shape[1]
        self.degree = int(degree)
        self.end = end
        self.times = frozen(ts)
        self._points = frozen(qs)
        self.velocities = None if vs is None else frozen(vs)
        self._coeffs = frozen(_clamped_coefficients(ts, qs, self.degree, end, vs))
        self._q_first = frozen(qs[0])
        self._q_last = frozen(qs[-1])

    @property
    def waypoints(self) -> FloatArray:
        """The interpolated poses, shape (K, n), rad (read-only)."""
        return self._points

    @property
    def t_end(self) -> float:
        """Time of the last waypoint, s."""
        return float(self.times[-1])

    def evaluate_into(self, t: float, qd: FloatArray, vd: FloatArray, ad: FloatArray) -> None:
        """Write q_d(t), q̇_d(t), q̈_d(t) into arrays of shape (n,); see :class:`Trajectory`."""
        _ppoly_into(t, self.times, self._coeffs, self._q_first, self._q_last, qd, vd, ad)

    def _sample_into(self, times: FloatArray, qd: FloatArray, vd: FloatArray, ad: FloatArray) -> None:
        _ppoly_samples(times, self.times, self._coeffs, self._q_first, self._q_last, qd, vd, ad)

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"kind": "spline", "n", "degree", "end", "times", "waypoints"}`` (and ``"velocities"`` if given)."""
        out = {
            "kind": "spline",
            "n": self.n,
            "degree": self.degree,
            "end": self.end,
            "times": self.times.tolist(),
            "waypoints": self._points.tolist(),
        }
        if self.velocities is not None:
            out["velocities"] = self.velocities.tolist()
        return out

    def __repr__(self) -> str:
        return (
            f"Spline(n={self.n}, {self.times.shape[0]} waypoints, "
            f"t in [{self.times[0]:g}, {self.times[-1]:g}] s, degree={self.degree})"
        )
