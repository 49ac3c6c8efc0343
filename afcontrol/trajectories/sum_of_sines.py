"""Sum-of-sines reference: several sines per joint (excitation and benchmark references)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from afcontrol.errors import AfcontrolError, ConfigError, DimensionError
from afcontrol.kinds import Key
from afcontrol.trajectories._validation import FloatArray, as_float_array, frozen, require_finite
from afcontrol.trajectories.base import Trajectory


@njit(cache=True)
def _sum_of_sines_into(t, offset, amplitude, omega, phase, qd, vd, ad):  # pragma: no cover - numba
    """q_i = o_i + Σ_k A_ik sin(ω_ik t + φ_ik) and its two derivatives, in place (terms padded with A = 0)."""
    for i in range(qd.shape[0]):
        q = offset[i]
        v = 0.0
        a = 0.0
        for k in range(amplitude.shape[1]):
            angle = omega[i, k] * t + phase[i, k]
            s = math.sin(angle)
            aw = amplitude[i, k] * omega[i, k]
            q += amplitude[i, k] * s
            v += aw * math.cos(angle)
            a -= aw * omega[i, k] * s
        qd[i] = q
        vd[i] = v
        ad[i] = a


class SumOfSines(Trajectory):
    """Per joint a sum of sines, q_d,i(t) = o_i + Σ_k A_ik sin(2π f_ik t + φ_ik).

    Derivatives: q̇_d,i = Σ_k A_ik ω_ik cos(ω_ik t + φ_ik) and
    q̈_d,i = −Σ_k A_ik ω_ik² sin(ω_ik t + φ_ik), with ω_ik = 2π f_ik.

    Each joint has its own number of terms: ``amplitude[i]`` is joint i's list
    of amplitudes (a number for one term), ``frequency[i]`` a list of the same
    length (or a number shared by the joint's terms), ``phase`` likewise or a
    number for every term. ``offset`` is a number or one per joint.

    Example:
        ``SumOfSines([[0.5, 0.2], [0.3]], [[0.4, 1.1], [0.7]])`` has two terms on
        joint 1 and one on joint 2.

    Args:
        amplitude: A, n entries (each a number or a list of K_i numbers), rad.
        frequency: f, Hz, same layout as ``amplitude`` (per joint a number or K_i numbers).
        phase: φ, rad: a number, or n entries as ``frequency``.
        offset: o, rad: a number or n numbers.

    Raises:
        DimensionError: When a layout does not match ``amplitude``'s, e.g.
            ``"SumOfSines: joint 2 has 2 amplitudes but 3 frequencies"``.
        TrajectoryError: When a value is not finite.
    """

    #: The scenario's ``[trajectory] kind`` and the keys this kind reads.
    kind = "sum_of_sines"
    keys = {"amplitude": Key("terms"), "frequency": Key("terms"), "phase": Key("terms", 0.0),
            "offset": Key("per_joint_or_pose", "pose")}

    @classmethod
    def from_keys(cls, robot, amplitude, frequency, phase, offset) -> "SumOfSines":
        """The scenario's lists (n entries each for amplitude and frequency), offset already per joint."""
        n = robot.nv
        for key, value in (("amplitude", amplitude), ("frequency", frequency)):
            if not isinstance(value, list) or len(value) != n:
                raise ConfigError(f"trajectory.{key} of kind 'sum_of_sines' must be a list of {n} entries "
                                  f"(one per joint, each a number or a list of numbers)")
        try:
            return cls(amplitude, frequency, phase, offset)
        except AfcontrolError as exc:
            raise ConfigError(f"trajectory: {exc}") from None

    def __init__(self, amplitude, frequency, phase=0.0, offset=0.0) -> None:
        owner = type(self).__name__
        if not isinstance(amplitude, (list, tuple, np.ndarray)) or len(amplitude) == 0:
            raise DimensionError(f"{owner}: amplitude must be a list with one entry per joint, got {amplitude!r}")
        amps = [np.atleast_1d(as_float_array(a, "amplitude", owner)) for a in amplitude]
        n = len(amps)
        for i, a in enumerate(amps):
            if a.ndim != 1 or a.size == 0:
                raise DimensionError(f"{owner}: joint {i + 1}'s amplitudes must be a number or a non-empty list")
        freqs = self._per_term(frequency, amps, "frequencies", owner, per_joint_required=True)
        phases = self._per_term(phase, amps, "phases", owner, per_joint_required=False)
        off = as_float_array(offset, "offset", owner)
        if off.ndim > 1 or (off.ndim == 1 and off.shape != (n,)):
            raise DimensionError(f"{owner}: offset must be a number or {n} numbers (one per joint), "
                                 f"got shape {off.shape}")
        width = max(a.size for a in amps)
        A, F, P = (np.zeros((n, width)) for _ in range(3))
        for i in range(n):
            k = amps[i].size
            A[i, :k], F[i, :k], P[i, :k] = amps[i], freqs[i], phases[i]
        for name, array in (("amplitude", A), ("frequency", F), ("phase", P), ("offset", off)):
            require_finite(array, name, owner)
        self.n = n
        self.terms = tuple(a.size for a in amps)
        self.amplitude, self.frequency, self.phase = frozen(A), frozen(F), frozen(P)
        self.offset = frozen(np.broadcast_to(off, (n,)))
        self._omega = frozen(2.0 * np.pi * F)

    @staticmethod
    def _per_term(value, amps, what: str, owner: str, per_joint_required: bool) -> list:
        n = len(amps)
        if not isinstance(value, (list, tuple, np.ndarray)):
            if per_joint_required:
                raise DimensionError(f"{owner}: {what} must be a list with one entry per joint ({n}), got {value!r}")
            return [np.full(a.size, float(value)) for a in amps]
        if len(value) != n:
            raise DimensionError(f"{owner}: {what} has {len(value)} entries but amplitude has {n} (one per joint)")
        out = []
        for i, (v, a) in enumerate(zip(value, amps)):
            arr = as_float_array(v, what, owner)
            if arr.ndim == 0:  # a number: shared by the joint's terms (a list must match term by term)
                arr = np.full(a.size, float(arr))
            if arr.shape != a.shape:
                raise DimensionError(f"{owner}: joint {i + 1} has {a.size} amplitude(s) but {arr.size} {what}")
            out.append(arr)
        return out

    def evaluate_into(self, t: float, qd: FloatArray, vd: FloatArray, ad: FloatArray) -> None:
        """Write q_d(t), q̇_d(t), q̈_d(t) into arrays of shape (n,); see :class:`Trajectory`."""
        _sum_of_sines_into(t, self.offset, self.amplitude, self._omega, self.phase, qd, vd, ad)

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"kind": "sum_of_sines", "n", "amplitude", "frequency", "phase", "offset"}`` (per joint lists)."""
        def rows(x):
            return [x[i, :k].tolist() for i, k in enumerate(self.terms)]

        return {"kind": self.kind, "n": self.n, "amplitude": rows(self.amplitude),
                "frequency": rows(self.frequency), "phase": rows(self.phase), "offset": self.offset.tolist()}

    def __repr__(self) -> str:
        return f"SumOfSines(n={self.n}, terms={list(self.terms)}, offset={np.round(self.offset, 6).tolist()})"
