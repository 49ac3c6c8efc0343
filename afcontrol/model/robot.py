"""The nominal robot model: M0(q), h0(q, q̇) and the paper's eq. (4).

A :class:`RobotModel` wraps a Pinocchio model that is never mutated, with its
own ``pin.Data``. The true plant (:mod:`afcontrol.plant`) is built from a copy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from afcontrol.errors import DimensionError, ModelError
from afcontrol.model.mimic import MimicJoint, mass_matrix, mimic_pairs

#: Pinocchio joint types whose configuration is a plain angle or length.
_VECTOR_JOINTS = ("JointModelR", "JointModelP")


@dataclass(frozen=True)
class JointInfo:
    """One controlled joint.

    Attributes:
        name: Joint name in the URDF.
        type: Pinocchio short name, e.g. ``"JointModelRZ"``.
        continuous: True for an unbounded revolute joint (nq = 2, nv = 1).
        lower, upper: Position limits (rad or m; ``±inf`` when unbounded).
        velocity: Velocity limit (rad/s or m/s; ``inf`` when none).
        effort: Effort limit (N·m or N; ``inf`` when none).
        damping, friction: The URDF's ``<dynamics>`` values (a leader's include its
            mimic followers', seen through q̇_f = k q̇_l: k² b_f and |k| c_f).
    """

    name: str
    type: str
    continuous: bool
    lower: float
    upper: float
    velocity: float
    effort: float
    damping: float
    friction: float


class RobotModel:
    """Nominal model of an n-joint arm.

    Attributes:
        model: The Pinocchio model (never mutated; the plant copies it).
        visual_model: Pinocchio visual geometry, or ``None``.
        name: Robot name.
        origin: Where the model came from (file path, ``"<string>"``, or a robot name).
        urdf_xml: The checked URDF text with absolute mesh paths (full model, before locking).
        q_ref: Reference configuration, shape (nq,): where locked joints are
            held and the default initial pose.
        locked: Locked joint names and their values.
        missing_meshes: ``(filename, paths searched)`` of the meshes that were
            not found (when loaded with ``missing_meshes="warn"`` or ``"skip"``).
        has_visual_meshes: Whether the URDF's visuals use mesh files.
        package_dirs: Folders given for ``package://`` meshes.
        rejected_meshes: ``(filename, why)`` of the mesh files that were
            found but refused (not a mesh), dropped like missing ones.
        mimic: The :class:`~afcontrol.model.mimic.MimicJoint` followers of the
            controlled joints (not controlled; in the model as Pinocchio mimic
            joints, nq = nv = 0). A leader's ``JointInfo`` damping and friction
            include its followers' (k² b_f and |k| c_f: a follower's own
            ``<dynamics>`` seen through q̇_f = k q̇_l).
    """

    def __init__(self, model: pin.Model, visual_model=None, *, name: str = "robot", origin: str = "",
                 urdf_xml: str = "", q_ref=None, locked=None, missing_meshes=(), has_visual_meshes=False,
                 package_dirs=(), rejected_meshes=(), mimic=None):
        self.model = model
        self.data = model.createData()
        self.visual_model = visual_model
        self.name = name
        self.origin = origin
        self.urdf_xml = urdf_xml
        self.q_ref = np.array(pin.neutral(model) if q_ref is None else q_ref, dtype=float)
        self.locked = dict(locked or {})
        self.missing_meshes = tuple(missing_meshes)
        self.has_visual_meshes = bool(has_visual_meshes)
        self.package_dirs = tuple(package_dirs)
        self.rejected_meshes = tuple(rejected_meshes)
        self.mimic = tuple(mimic) if mimic is not None else tuple(
            MimicJoint(model.names[f], model.names[lead], k, c) for f, lead, k, c in mimic_pairs(model))
        if {m.name for m in self.mimic} != {model.names[f] for f, *_ in mimic_pairs(model)}:
            raise ModelError(f"{name}: mimic names {sorted(m.name for m in self.mimic)}, but the model's mimic "
                             f"joints are {sorted(model.names[f] for f, *_ in mimic_pairs(model))}")
        self.joints = tuple(self._joint_info(j) for j in range(1, model.njoints)
                            if model.joints[j].shortname() != "JointModelMimic")
        #: True when every joint is a plain revolute or prismatic one (q and q̇ have the same size).
        self.is_vector_space = model.nq == model.nv and all(j.type.startswith(_VECTOR_JOINTS) and "UB" not in j.type
                                                              for j in self.joints)
        self._neutral = pin.neutral(model)

    # -- sizes and names ------------------------------------------------------------------
    @property
    def nq(self) -> int:
        """Configuration size."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Velocity size = number of controlled joints n."""
        return self.model.nv

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Controlled joint names, in velocity order."""
        return tuple(j.name for j in self.joints)

    @property
    def lower(self) -> np.ndarray:
        """Lower position limits in joint coordinates, shape (nv,)."""
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        """Upper position limits in joint coordinates, shape (nv,)."""
        return np.array([j.upper for j in self.joints])

    @property
    def velocity_limit(self) -> np.ndarray:
        """Velocity limits, shape (nv,)."""
        return np.array([j.velocity for j in self.joints])

    @property
    def effort_limit(self) -> np.ndarray:
        """Effort limits, shape (nv,)."""
        return np.array([j.effort for j in self.joints])

    def _joint_info(self, jid: int) -> JointInfo:
        m = self.model
        jm = m.joints[jid]
        iq, iv = jm.idx_q, jm.idx_v
        if jm.nv != 1:
            raise ModelError(f"joint {m.names[jid]!r} has {jm.nv} degrees of freedom ({jm.shortname()}); "
                             f"afcontrol controls 1-DoF joints (revolute, continuous, prismatic) only")
        continuous = jm.nq == 2
        lo, hi = (-np.inf, np.inf) if continuous else (float(m.lowerPositionLimit[iq]), float(m.upperPositionLimit[iq]))
        if lo >= hi and not continuous and lo == 0.0 and hi == 0.0:
            lo, hi = -np.inf, np.inf  # a URDF that writes no usable limits
        vel = float(m.velocityLimit[iv]) or np.inf
        eff = float(m.effortLimit[iv]) or np.inf
        followers = [f for f in self.mimic if f.leader == m.names[jid]]
        damping = float(m.damping[iv]) + sum(f.multiplier ** 2 * f.damping for f in followers)
        friction = float(m.friction[iv]) + sum(abs(f.multiplier) * f.friction for f in followers)
        return JointInfo(m.names[jid], jm.shortname(), continuous, lo, hi, vel, eff, damping, friction)

    # -- nominal dynamics -----------------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        """M0(q) from CRBA, symmetric, shape (nv, nv), kg·m²."""
        return mass_matrix(self.model, self.data, self._check(q, self.nq, "q"))

    def bias(self, q, v) -> np.ndarray:
        """h0(q, q̇): Coriolis, centrifugal and gravity torques (RNEA at zero acceleration), shape (nv,), N·m."""
        return pin.nonLinearEffects(self.model, self.data, self._check(q, self.nq, "q"), self._check(v, self.nv, "v")).copy()

    def gravity(self, q) -> np.ndarray:
        """Gravity torque g0(q), shape (nv,), N·m."""
        return pin.computeGeneralizedGravity(self.model, self.data, self._check(q, self.nq, "q")).copy()

    def feedback_torque(self, q, v, u) -> np.ndarray:
        """τ = h0(q, q̇) + M0(q) u (paper eq. 4), as one RNEA call; shape (nv,), N·m.

        Args:
            q: Configuration, shape (nq,).
            v: Joint velocity, shape (nv,).
            u: Commanded acceleration, shape (nv,), rad/s².
        """
        return pin.rnea(self.model, self.data, self._check(q, self.nq, "q"), self._check(v, self.nv, "v"),
                        self._check(u, self.nv, "u")).copy()

    # -- configuration space --------------------------------------------------------------
    def configuration(self, coords) -> np.ndarray:
        """Configuration (nq,) of joint coordinates (nv,) (angles; cos/sin pairs for continuous joints)."""
        coords = self._check(coords, self.nv, "joint coordinates")
        if self.is_vector_space:
            return coords.copy()
        return pin.integrate(self.model, self._neutral, coords)

    def coordinates(self, q) -> np.ndarray:
        """Joint coordinates (nv,) of a configuration (nq,): the angle of a continuous joint in (-π, π]."""
        q = self._check(q, self.nq, "q")
        if self.is_vector_space:
            return q.copy()
        return pin.difference(self.model, self._neutral, q)

    def error(self, q, q_d) -> np.ndarray:
        """Tracking error e = q ⊖ q_d (Pinocchio's ``difference(q_d, q)``), shape (nv,)."""
        q = self._check(q, self.nq, "q")
        q_d = self._check(q_d, self.nq, "q_d")
        if self.is_vector_space:
            return q - q_d
        return pin.difference(self.model, q_d, q)

    def integrate(self, q, dq) -> np.ndarray:
        """q ⊕ dq (Pinocchio's ``integrate``), shape (nq,)."""
        return pin.integrate(self.model, self._check(q, self.nq, "q"), self._check(dq, self.nv, "dq"))

    # -- misc -----------------------------------------------------------------------------
    def link_masses(self) -> dict[str, float]:
        """Mass (kg) carried by each joint's body (fixed links merged by Pinocchio)."""
        return {self.model.names[i]: float(self.model.inertias[i].mass) for i in range(1, self.model.njoints)}

    @property
    def mesh_report(self) -> str:
        """One line naming every mesh that was dropped (missing or refused), or ``""``."""
        from afcontrol.model.urdf_source import mesh_report

        return mesh_report(self.origin, self.missing_meshes, self.rejected_meshes)

    @property
    def total_mass(self) -> float:
        """Total moving mass (kg)."""
        return float(sum(self.model.inertias[i].mass for i in range(1, self.model.njoints)))

    def summary(self) -> str:
        """A readable multi-line description (joints, limits, masses, meshes)."""
        from afcontrol.model.summary import summary_text

        return summary_text(self)

    def _check(self, x, size: int, what: str) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        if a.shape != (size,):
            raise DimensionError(f"{self.name}: expected {what} of shape ({size},), got {a.shape}")
        return a

    def __repr__(self) -> str:
        return f"RobotModel({self.name!r}, nq={self.nq}, nv={self.nv}, joints={list(self.joint_names)})"
