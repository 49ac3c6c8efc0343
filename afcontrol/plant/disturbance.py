"""External disturbances τ_d(t) (paper eq. 1), evaluated on arrays of times.

Every disturbance gives ``sample(times) -> (K, n)`` in N·m; the simulator
tabulates it at the integrator's stage times, so any function of time works.

Per-joint scaling: a disturbance of 0.5 N·m is mild on the paper's 1 kg, 1 m
arm (M0 ≈ 1–5 kg·m²) but on a 7-joint arm's wrist, whose inertia is about
0.01 kg·m², the same torque is an acceleration of 50 rad/s². ``Scaled`` with
``scale = diag M0(q_ref)`` turns a value into "about that many rad/s² on every
joint".
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from afcontrol.errors import DimensionError, PhysicsError
from afcontrol.kinds import Key, Kind, Registry

#: Disturbance kinds of ``[[plant.disturbance]]``, by ``kind`` (registered in :mod:`afcontrol.plant`).
DISTURBANCES = Registry("disturbance")


def _vec(x, n: int | None, what: str) -> np.ndarray:
    a = np.atleast_1d(np.asarray(x, dtype=float))
    if a.ndim != 1:
        raise DimensionError(f"{what} must be a vector, got shape {a.shape}")
    if n is not None and a.shape[0] == 1 and n != 1:
        a = np.full(n, a[0])
    if n is not None and a.shape[0] != n:
        raise DimensionError(f"{what} has {a.shape[0]} entries, expected {n} (one per joint)")
    if not np.all(np.isfinite(a)):
        raise PhysicsError(f"{what} must be finite, got {a.tolist()}")
    return a


class Disturbance(Kind, ABC):
    """τ_d(t) on n joints.

    A scenario kind also declares ``kind`` and ``keys`` (:mod:`afcontrol.kinds`).
    """

    n: int

    @abstractmethod
    def sample(self, times) -> np.ndarray:
        """τ_d at times (K,), shape (K, n), N·m."""

    @abstractmethod
    def to_dict(self) -> dict:
        """Parameters as JSON-able data."""

    def __add__(self, other: "Disturbance") -> "Disturbance":
        return Sum((self, other))


@dataclass(frozen=True)
class Zero(Disturbance):
    """No disturbance."""

    n: int

    def sample(self, times):
        return np.zeros((np.size(times), self.n))

    def to_dict(self):
        return {"kind": "zero"}


@dataclass(frozen=True)
class PaperDisturbance(Disturbance):
    """The paper's section 4: τ_d = [0.5 cos t, 0.5 sin t] (N·m), two joints."""

    kind = "paper"
    keys = {}
    joints = 2

    n: int = 2

    def sample(self, times):
        t = np.atleast_1d(np.asarray(times, dtype=float))
        return 0.5 * np.stack([np.cos(t), np.sin(t)], axis=1)

    def to_dict(self):
        return {"kind": "paper"}


@dataclass(frozen=True)
class Sinusoidal(Disturbance):
    """τ_d,i = A_i sin(2π f_i t + φ_i) (A in N·m, f in Hz, φ in rad)."""

    kind = "sinusoidal"
    keys = {"amplitude": Key("per_joint", 0.0), "frequency": Key("per_joint", 0.0), "phase": Key("per_joint", 0.0)}

    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray = field(default_factory=lambda: np.zeros(1))

    def __post_init__(self):
        a = _vec(self.amplitude, None, "sinusoidal disturbance amplitude")
        n = a.shape[0]
        object.__setattr__(self, "amplitude", a)
        object.__setattr__(self, "frequency", _vec(self.frequency, n, "sinusoidal disturbance frequency"))
        object.__setattr__(self, "phase", _vec(self.phase, n, "sinusoidal disturbance phase"))

    @property
    def n(self) -> int:
        return self.amplitude.shape[0]

    def sample(self, times):
        t = np.atleast_1d(np.asarray(times, dtype=float))[:, None]
        return self.amplitude * np.sin(2 * np.pi * self.frequency * t + self.phase)

    def to_dict(self):
        return {"kind": "sinusoidal", "amplitude": self.amplitude.tolist(), "frequency": self.frequency.tolist(),
                "phase": self.phase.tolist()}


@dataclass(frozen=True)
class Constant(Disturbance):
    """A constant torque (N·m) per joint."""

    kind = "constant"
    keys = {"value": Key("per_joint", 0.0)}

    value: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "value", _vec(self.value, None, "constant disturbance value"))

    @property
    def n(self) -> int:
        return self.value.shape[0]

    def sample(self, times):
        return np.broadcast_to(self.value, (np.size(times), self.n)).copy()

    def to_dict(self):
        return {"kind": "constant", "value": self.value.tolist()}


@dataclass(frozen=True)
class Step(Disturbance):
    """A torque (N·m) per joint applied from ``t_on`` (s) on."""

    kind = "step"
    keys = {"value": Key("per_joint", 0.0), "t_on": Key("number", 0.0)}

    value: np.ndarray
    t_on: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "value", _vec(self.value, None, "step disturbance value"))
        if not (np.isfinite(self.t_on) and self.t_on >= 0):
            raise PhysicsError(f"step disturbance t_on must be finite and >= 0 (s), got {self.t_on}")

    @property
    def n(self) -> int:
        return self.value.shape[0]

    def sample(self, times):
        t = np.atleast_1d(np.asarray(times, dtype=float))
        return (t >= self.t_on)[:, None] * self.value

    def to_dict(self):
        return {"kind": "step", "value": self.value.tolist(), "t_on": self.t_on}


@dataclass(frozen=True)
class BandLimitedNoise(Disturbance):
    """Seeded band-limited noise: a sum of random-phase cosines below ``cutoff``.

    τ_d,i(t) = std_i √(2/K) Σ_k cos(2π f_ik t + φ_ik), f_ik ~ U(0, cutoff),
    φ_ik ~ U(0, 2π): zero mean, standard deviation ``std``, no power above
    ``cutoff``, defined at every t, and the same for the same seed.

    Attributes:
        std: Standard deviation per joint (N·m), shape (n,).
        cutoff: Highest frequency (Hz), > 0.
        seed: Seed of the generator that draws the frequencies and phases.
        components: Number of cosines K per joint.
    """

    kind = "noise"
    keys = {"std": Key("per_joint", 0.0), "cutoff": Key("number", 1.0), "seed": Key("seed", None)}

    std: np.ndarray
    cutoff: float
    seed: int
    components: int = 64

    def __post_init__(self):
        std = _vec(self.std, None, "noise std")
        if np.any(std < 0):
            raise PhysicsError(f"noise std must be >= 0, got {std.tolist()}")
        if not (np.isfinite(self.cutoff) and self.cutoff > 0):
            raise PhysicsError(f"noise cutoff must be positive and finite (Hz), got {self.cutoff}")
        if int(self.components) < 1:
            raise PhysicsError(f"noise components must be >= 1, got {self.components}")
        object.__setattr__(self, "std", std)
        rng = np.random.default_rng(self.seed)
        shape = (std.shape[0], int(self.components))
        object.__setattr__(self, "_freq", rng.uniform(0.0, self.cutoff, size=shape))
        object.__setattr__(self, "_phase", rng.uniform(0.0, 2 * np.pi, size=shape))

    @property
    def n(self) -> int:
        return self.std.shape[0]

    def sample(self, times):
        t = np.atleast_1d(np.asarray(times, dtype=float))
        arg = 2 * np.pi * self._freq[None, :, :] * t[:, None, None] + self._phase[None, :, :]
        return self.std * np.sqrt(2.0 / self._freq.shape[1]) * np.cos(arg).sum(axis=2)

    def to_dict(self):
        return {"kind": "noise", "std": self.std.tolist(), "cutoff": self.cutoff, "seed": self.seed,
                "components": self.components}


@dataclass(frozen=True)
class Sum(Disturbance):
    """The sum of several disturbances on the same joints."""

    parts: tuple

    def __post_init__(self):
        flat = []
        for p in self.parts:
            flat.extend(p.parts if isinstance(p, Sum) else [p])
        ns = {p.n for p in flat}
        if len(ns) != 1:
            raise DimensionError(f"disturbances to add act on different joint counts: {sorted(ns)}")
        object.__setattr__(self, "parts", tuple(flat))

    @property
    def n(self) -> int:
        return self.parts[0].n

    def sample(self, times):
        return sum(p.sample(times) for p in self.parts)

    def to_dict(self):
        return {"kind": "sum", "parts": [p.to_dict() for p in self.parts]}


@dataclass(frozen=True)
class Scaled(Disturbance):
    """A disturbance multiplied per joint: τ_d,i = scale_i · base_i(t)."""

    base: Disturbance
    scale: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "scale", _vec(self.scale, self.base.n, "disturbance scale"))

    @property
    def n(self) -> int:
        return self.base.n

    def sample(self, times):
        return self.base.sample(times) * self.scale

    def to_dict(self):
        return {"kind": "scaled", "scale": self.scale.tolist(), "base": self.base.to_dict()}
