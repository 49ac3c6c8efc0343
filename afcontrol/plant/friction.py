"""Joint friction of the true plant: viscous + Coulomb, optionally smoothed."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from afcontrol.errors import DimensionError, PhysicsError
from afcontrol.kinds import Key, Kind, Registry

#: Friction kinds of ``[plant.friction]``, by ``source`` ("none": no friction).
FRICTIONS = Registry("friction", none=True)


@dataclass(frozen=True)
class Friction(Kind):
    """τ_f(q̇) = b ⊙ q̇ + c ⊙ s(q̇), opposing motion.

    s(q̇) = sign(q̇) when ``smoothing == 0``, else tanh(q̇ / smoothing).

    Attributes:
        viscous: b, shape (n,), N·m·s/rad, >= 0.
        coulomb: c, shape (n,), N·m, >= 0.
        smoothing: Velocity scale of the tanh (rad/s), >= 0.

    Scenario kind ``source = "params"``: the coefficients as given.
    """

    kind = "params"
    keys = {"viscous": Key("per_joint", 0.0), "coulomb": Key("per_joint", 0.0), "smoothing": Key("number", 0.0)}

    viscous: np.ndarray = field(default_factory=lambda: np.zeros(0))
    coulomb: np.ndarray = field(default_factory=lambda: np.zeros(0))
    smoothing: float = 0.0

    def __post_init__(self):
        b = np.atleast_1d(np.asarray(self.viscous, dtype=float))
        c = np.atleast_1d(np.asarray(self.coulomb, dtype=float))
        if b.shape != c.shape or b.ndim != 1:
            raise DimensionError(f"friction: viscous has shape {b.shape} but coulomb has shape {c.shape}")
        for name, a in (("viscous", b), ("coulomb", c)):
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                raise PhysicsError(f"friction: {name} coefficients must be finite and >= 0, got {a.tolist()}")
        if not (np.isfinite(self.smoothing) and self.smoothing >= 0):
            raise PhysicsError(f"friction: smoothing must be finite and >= 0 (rad/s), got {self.smoothing}")
        object.__setattr__(self, "viscous", b)
        object.__setattr__(self, "coulomb", c)

    @classmethod
    def none(cls, n: int) -> "Friction":
        """No friction on n joints."""
        return cls(np.zeros(n), np.zeros(n))

    @classmethod
    def from_urdf(cls, robot, smoothing: float = 0.0) -> "Friction":
        """The URDF's ``<dynamics damping friction>`` of each controlled joint."""
        return cls(np.array([j.damping for j in robot.joints]), np.array([j.friction for j in robot.joints]),
                   smoothing)

    @property
    def n(self) -> int:
        return self.viscous.shape[0]

    def torque(self, v) -> np.ndarray:
        """τ_f for joint velocity v (n,), N·m."""
        v = np.asarray(v, dtype=float)
        s = np.sign(v) if self.smoothing == 0 else np.tanh(v / self.smoothing)
        return self.viscous * v + self.coulomb * s

    def to_dict(self) -> dict:
        return {"viscous": self.viscous.tolist(), "coulomb": self.coulomb.tolist(), "smoothing": self.smoothing}


class UrdfFriction(Kind):
    """Scenario kind ``source = "urdf"``: :meth:`Friction.from_urdf` with the given smoothing (rad/s)."""

    kind = "urdf"
    keys = {"smoothing": Key("number", 0.0)}

    @classmethod
    def from_keys(cls, robot, smoothing: float) -> Friction:
        return Friction.from_urdf(robot, smoothing)
