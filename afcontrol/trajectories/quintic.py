"""Rest-to-rest quintic polynomial between two poses."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from afcontrol.errors import DimensionError, TrajectoryError
from afcontrol.kinds import Key
from afcontrol.trajectories._validation import FloatArray, as_scalar, as_vector, fmt_vector, frozen
from afcontrol.trajectories.base import Trajectory


class Quintic(Trajectory):
    """Rest-to-rest quintic q_d(t) = q₀ + (q₁ − q₀) p(s), s = (t − t₀)/T.

    With p(s) = 10 s³ − 15 s⁴ + 6 s⁵, the reference starts and ends with zero
    velocity and zero acceleration:

        q̇_d = (q₁ − q₀) p'(s) / T,   p'(s) = 30 s² − 60 s³ + 30 s⁴,
        q̈_d = (q₁ − q₀) p''(s) / T², p''(s) = 60 s − 180 s² + 120 s³.

    s is clipped to [0, 1], so the reference is held at q₀ before t₀ and at q₁
    after t₀ + T; q_d is C² everywhere (the jerk jumps at t₀ and t₀ + T).

    Args:
        q_start: q₀, shape (n,), rad.
        q_goal: q₁, shape (n,), rad.
        duration: T > 0, s.
        t_start: t₀, s.

    Raises:
        DimensionError: If the poses are not of the same shape (n,).
        TrajectoryError: If a value is not finite or ``duration`` is not
            positive, e.g. ``"Quintic: duration must be positive, got -1.0"``.
    """

    kind = "quintic"
    keys = {"start": Key("per_joint_or_pose", "pose"), "goal": Key("per_joint"), "duration": Key("number", 1.0),
            "t_start": Key("number", 0.0)}

    @classmethod
    def from_keys(cls, robot, start, goal, duration, t_start) -> "Quintic":
        return cls(start, goal, duration, t_start)

    def __init__(
        self, q_start: ArrayLike, q_goal: ArrayLike, duration: float, t_start: float = 0.0
    ) -> None:
        owner = type(self).__name__
        start = as_vector(q_start, "q_start", owner)
        goal = as_vector(q_goal, "q_goal", owner)
        if goal.shape != start.shape:
            raise DimensionError(
                f"{owner}: q_start has shape {start.shape} but q_goal has shape {goal.shape}"
            )
        duration_s = as_scalar(duration, "duration", owner)
        if duration_s <= 0.0:
            raise TrajectoryError(f"{owner}: duration must be positive, got {duration_s!r}")
        self.n = start.shape[0]
        self.q_start = frozen(start)
        self.q_goal = frozen(goal)
        self.duration = duration_s
        self.t_start = as_scalar(t_start, "t_start", owner)
        self._delta = frozen(goal - start)

    @property
    def t_end(self) -> float:
        """Time at which the goal is reached, t₀ + T, s."""
        return self.t_start + self.duration

    def evaluate_into(self, t: float, qd: FloatArray, vd: FloatArray, ad: FloatArray) -> None:
        """Write q_d(t), q̇_d(t), q̈_d(t) into arrays of shape (n,); see :class:`Trajectory`."""
        T = self.duration
        s = (t - self.t_start) / T
        s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
        s2 = s * s
        p = s2 * s * (10.0 + s * (-15.0 + 6.0 * s))
        dp = s2 * (30.0 + s * (-60.0 + 30.0 * s)) / T
        ddp = s * (60.0 + s * (-180.0 + 120.0 * s)) / (T * T)
        if s == 1.0:  # Exactly the goal, not q₀ + (q₁ − q₀) with its rounding.
            np.copyto(qd, self.q_goal)
        else:
            np.multiply(self._delta, p, out=qd)
            np.add(qd, self.q_start, out=qd)
        np.multiply(self._delta, dp, out=vd)
        np.multiply(self._delta, ddp, out=ad)

    def _sample_into(self, times: FloatArray, qd: FloatArray, vd: FloatArray, ad: FloatArray) -> None:
        # the same operations as evaluate_into, elementwise over the instants (IEEE: bit for bit the same)
        T = self.duration
        s = (times - self.t_start) / T
        s = np.where(s < 0.0, 0.0, np.where(s > 1.0, 1.0, s))[:, None]
        s2 = s * s
        p = s2 * s * (10.0 + s * (-15.0 + 6.0 * s))
        dp = s2 * (30.0 + s * (-60.0 + 30.0 * s)) / T
        ddp = s * (60.0 + s * (-180.0 + 120.0 * s)) / (T * T)
        np.add(self._delta * p, self.q_start, out=qd)
        np.copyto(qd, self.q_goal, where=s == 1.0)
        np.multiply(self._delta, dp, out=vd)
        np.multiply(self._delta, ddp, out=ad)

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"kind": "quintic", "q_start", "q_goal", "duration", "t_start"}``."""
        return {
            "kind": "quintic",
            "n": self.n,
            "q_start": self.q_start.tolist(),
            "q_goal": self.q_goal.tolist(),
            "duration": self.duration,
            "t_start": self.t_start,
        }

    def __repr__(self) -> str:
        return (
            f"Quintic(q_start={fmt_vector(self.q_start)}, q_goal={fmt_vector(self.q_goal)}, "
            f"duration={self.duration:g}, t_start={self.t_start:g})"
        )
