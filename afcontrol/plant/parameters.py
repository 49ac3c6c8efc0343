"""Parameter errors of the true plant: how it differs from the nominal model.

Every function returns a NEW ``pin.Model``; the nominal model is never touched.

A parameter-error kind of ``[plant.error]`` declares ``kind`` and ``keys``
(:mod:`afcontrol.kinds`), ``apply(model, rng) -> pin.Model`` and
``bound() -> (p, reason)``: the relative error bound a designer states, which
the tuned preset reads (never the draws).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from afcontrol.errors import PhysicsError, UnknownNameError
from afcontrol.kinds import Key, Kind, Registry
from afcontrol.model.urdf_source import inertia_problem


#: Parameter-error kinds of ``[plant.error]``, by ``kind`` ("none": the exact model).
ERRORS = Registry("parameter error", none=True)


@dataclass(frozen=True)
class ScaleError(Kind):
    """The paper's case: every body's mass and inertia scaled by (1 + p).

    This gives exactly M = (1 + p) M0 and h = (1 + p) h0 (gravity included),
    i.e. ΔM = p M0 and Δh = p h0 in the paper's eq. (3).

    Attributes:
        p: Relative error, > -1 (0.2 for the paper's "20 %").
    """

    kind = "scale"
    keys = {"p": Key("number", 0.0)}

    p: float

    def __post_init__(self):
        if not np.isfinite(self.p):
            raise PhysicsError(f"parameter error p must be finite, got {self.p}")
        if self.p <= -1.0:
            raise PhysicsError(f"parameter error p = {self.p:g} would make every mass non-positive "
                               f"(1 + p = {1 + self.p:g}); p must be > -1")

    def apply(self, model: pin.Model, rng=None) -> pin.Model:
        """Return a scaled copy of ``model``."""
        out = pin.Model(model)
        s = 1.0 + self.p
        for i in range(1, out.njoints):
            I = out.inertias[i]
            out.inertias[i] = pin.Inertia(s * I.mass, I.lever.copy(), s * I.inertia)
        return out

    def bound(self) -> tuple[float, str]:
        """|p|, and where it comes from."""
        return abs(float(self.p)), f"p = {float(self.p):g}"


@dataclass(frozen=True)
class RandomError(Kind):
    """Seeded random per-body errors, always physically valid.

    For each body: mass × (1 + U(−mass, mass)); centre of mass + U(−com, com)
    per axis (m); the second-moment matrix Σ = tr(I)/2·1 − I of the
    rotational inertia I (about the COM) has its eigenvalues scaled by
    (1 + U(−inertia, inertia)), so that I' = tr(Σ')·1 − Σ' stays positive
    semi-definite and satisfies the triangle inequality; I' is then scaled
    with the mass.

    Attributes:
        mass: Relative mass bound, in [0, 1).
        com: Absolute COM offset bound (m), >= 0.
        inertia: Relative bound on the second moments, in [0, 1).
    """

    kind = "random"
    keys = {"mass": Key("number", 0.2), "com": Key("number", 0.0), "inertia": Key("number", 0.2)}

    mass: float = 0.2
    com: float = 0.0
    inertia: float = 0.2

    def __post_init__(self):
        for name in ("mass", "inertia"):
            v = getattr(self, name)
            if not (np.isfinite(v) and 0.0 <= v < 1.0):
                raise PhysicsError(f"random {name} error bound must be in [0, 1) so that it stays physical, got {v}")
        if not (np.isfinite(self.com) and self.com >= 0.0):
            raise PhysicsError(f"random com error bound must be finite and >= 0 (m), got {self.com}")

    def apply(self, model: pin.Model, rng: np.random.Generator) -> pin.Model:
        """Return a randomly perturbed copy of ``model`` (draws from ``rng``)."""
        if not isinstance(rng, np.random.Generator):
            raise TypeError("RandomError.apply needs an explicit numpy Generator rng (np.random.default_rng(seed))")
        out = pin.Model(model)
        for i in range(1, out.njoints):
            I = out.inertias[i]
            if I.mass == 0.0:
                continue
            fm = 1.0 + rng.uniform(-self.mass, self.mass)
            lever = I.lever + rng.uniform(-self.com, self.com, size=3)
            sigma = 0.5 * np.trace(I.inertia) * np.eye(3) - I.inertia
            w, R = np.linalg.eigh(0.5 * (sigma + sigma.T))
            w = np.clip(w, 0.0, None) * (1.0 + rng.uniform(-self.inertia, self.inertia, size=3))
            sigma2 = (R * w) @ R.T
            inertia = fm * (np.trace(sigma2) * np.eye(3) - sigma2)
            out.inertias[i] = pin.Inertia(fm * I.mass, lever, 0.5 * (inertia + inertia.T))
        return out

    def bound(self) -> tuple[float, str]:
        """max(mass, inertia), and where it comes from."""
        return (max(float(self.mass), float(self.inertia)),
                f"bound max(mass, inertia) = max({float(self.mass):g}, {float(self.inertia):g})")


@dataclass(frozen=True)
class Payload:
    """An extra point-like mass rigidly attached to a link, possibly from a time on.

    Attributes:
        link: Link (frame) name in the URDF.
        mass: kg, > 0.
        offset: Position in the link frame (m), shape (3,).
        radius: Radius of the solid sphere used for its inertia (m), >= 0.
        t_on: Time (s) at which it is attached; 0 means from the start.
    """

    link: str
    mass: float
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    t_on: float = 0.0

    def __post_init__(self):
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise PhysicsError(f"payload mass must be positive and finite (kg), got {self.mass}")
        off = np.asarray(self.offset, dtype=float)
        if off.shape != (3,) or not np.all(np.isfinite(off)):
            raise PhysicsError(f"payload offset must be 3 finite numbers (m), got {self.offset}")
        if not (np.isfinite(self.radius) and self.radius >= 0):
            raise PhysicsError(f"payload radius must be finite and >= 0 (m), got {self.radius}")
        if not (np.isfinite(self.t_on) and self.t_on >= 0):
            raise PhysicsError(f"payload t_on must be finite and >= 0 (s), got {self.t_on}")

    def joint_and_inertia(self, model: pin.Model) -> tuple[int, pin.Inertia]:
        """The joint that carries the payload and the payload's spatial inertia in that joint's frame."""
        if not model.existFrame(self.link, pin.FrameType.BODY):  # a link, even if a joint has its name
            names = sorted({f.name for f in model.frames})
            import difflib

            close = difflib.get_close_matches(self.link, names, n=3, cutoff=0.5)
            hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
            raise UnknownNameError(f"payload link {self.link!r} does not exist{hint}")
        frame = model.frames[model.getFrameId(self.link, pin.FrameType.BODY)]
        jid = frame.parentJoint
        if jid == 0:
            raise PhysicsError(f"payload link {self.link!r} is fixed to the world; attach it to a moving link")
        I_rot = (0.4 * self.mass * self.radius ** 2) * np.eye(3)
        local = pin.Inertia(self.mass, np.asarray(self.offset, dtype=float), I_rot)
        return jid, frame.placement.act(local)


def check_physical(model: pin.Model, what: str = "plant") -> None:
    """Raise :class:`PhysicsError` if a body of ``model`` has a non-physical mass or inertia."""
    for i in range(1, model.njoints):
        I = model.inertias[i]
        if not np.isfinite(I.mass) or I.mass < 0:
            raise PhysicsError(f"{what}: body of joint {model.names[i]!r} has mass {I.mass}; masses must be finite and >= 0")
        problem = inertia_problem(I.inertia)
        if problem:
            raise PhysicsError(f"{what}: body of joint {model.names[i]!r} has a non-physical inertia: {problem}")
