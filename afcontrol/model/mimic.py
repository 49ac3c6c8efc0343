"""Mimic joints: a follower that moves with its leader, q_f = multiplier · q_l + offset (URDF ``<mimic>``).

A follower is not a controlled joint: it has no entry in q or q̇ (Pinocchio's
``JointModelMimic``: nq = nv = 0), and it moves the links hanging from it. With
G the constant mimic Jacobian (q̇_full = G q̇; G has a 1 in each joint's own
column and ``multiplier`` in the follower's row, leader's column),

    M0(q) = Gᵀ M_full(q_full) G,    h0(q, q̇) = Gᵀ h_full(q_full, G q̇),

where q_full places every follower at ``multiplier · q_l + offset``. Pinocchio's
CRBA and RNEA compute exactly these (``tests/test_mimic.py`` checks them against
a closed form). Its ABA, ``computeMinverse`` and joint torque regressor refuse
mimic joints; :func:`forward_dynamics` gives the plant q̈ = M⁻¹(τ − h) from CRBA
and RNEA instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from afcontrol.errors import MimicError


@dataclass(frozen=True)
class MimicJoint:
    """One follower joint (not controlled): q_f = multiplier · q_leader + offset.

    Attributes:
        name: The follower's joint name.
        leader: The joint it follows (a controlled or locked joint).
        multiplier: Ratio q_f / q_leader (the URDF's ``multiplier``, default 1).
        offset: q_f at q_leader = 0 (rad or m; the URDF's ``offset``, default 0).
        kind: ``"revolute"`` or ``"prismatic"``.
        lower, upper: The follower's own position limits (rad or m; ``±inf`` when none).
        velocity: The follower's velocity limit (``inf`` when none).
        damping, friction: The follower's ``<dynamics>`` (N·m·s/rad, N·m), acting on its own axis.

    ``kind``, the limits and the dynamics come from the URDF; a :class:`~afcontrol.model.RobotModel`
    made from a bare Pinocchio model gets the defaults (Pinocchio's mimic joint does not expose them).
    """

    name: str
    leader: str
    multiplier: float
    offset: float
    kind: str = "revolute"
    lower: float = -math.inf
    upper: float = math.inf
    velocity: float = math.inf
    damping: float = 0.0
    friction: float = 0.0

    def position(self, q_leader: float) -> float:
        """q_f (rad or m) for the leader at ``q_leader``."""
        return self.multiplier * float(q_leader) + self.offset

    @property
    def law(self) -> str:
        """``"q = 0.5·q_joint1 + 0.2"``."""
        sign = "-" if self.offset < 0 else "+"
        return f"q = {self.multiplier:g}·q_{self.leader} {sign} {abs(self.offset):g}"


def mimic_pairs(model: pin.Model) -> list[tuple[int, int, float, float]]:
    """``(follower id, leader id, multiplier, offset)`` of every mimic joint of a Pinocchio model."""
    out = []
    for f, lead in zip(model.mimicking_joints, model.mimicked_joints):
        jm = model.joints[int(f)].extract()
        out.append((int(f), int(lead), float(jm.scaling), float(jm.offset)))
    return out


def has_mimic(model: pin.Model) -> bool:
    """Whether the model has a mimic joint."""
    return len(model.mimicking_joints) > 0


def mass_matrix(model: pin.Model, data, q) -> np.ndarray:
    """M(q) from CRBA, symmetric, shape (nv, nv), kg·m².

    With mimic joints CRBA runs in Pinocchio's WORLD convention: in 4.1 the
    LOCAL one (the default) adds the mimic coupling into the off-diagonal of M
    again at every call on the same ``data`` (``tests/test_mimic.py`` shows it).
    """
    conv = pin.Convention.WORLD if has_mimic(model) else pin.Convention.LOCAL
    M = pin.crba(model, data, q, conv)
    return np.triu(M) + np.triu(M, 1).T


def mimic_aba(model: pin.Model, data, q, v, tau) -> np.ndarray:
    """q̈ = M(q)⁻¹ (τ − h(q, q̇)) from CRBA and RNEA (``pin.aba``'s result, for a model with mimic joints).

    Args:
        q: Configuration (nq,); v, tau: velocity (nv,) and joint torques (nv,), N·m.

    Returns:
        q̈ (nv,), rad/s², a new array.
    """
    return np.linalg.solve(mass_matrix(model, data, q), tau - pin.nonLinearEffects(model, data, q, v))


def forward_dynamics(model: pin.Model):
    """The forward dynamics function ``f(model, data, q, v, tau) -> q̈`` for ``model``:
    ``pin.aba``, or :func:`mimic_aba` when the model has mimic joints (which Pinocchio's ABA refuses)."""
    return mimic_aba if has_mimic(model) else pin.aba


def refuse_mimic(model: pin.Model, part: str, hint: str = "") -> None:
    """Raise :class:`~afcontrol.errors.MimicError` naming the first follower when ``model`` has mimic joints.

    The message reads ``"PART does not handle mimic joints: joint 'j2' mimics 'j1'; HINT"``.
    """
    pairs = mimic_pairs(model)
    if pairs:
        f, lead = pairs[0][:2]
        raise MimicError(f"{part} does not handle mimic joints: joint {model.names[f]!r} mimics "
                         f"{model.names[lead]!r}" + (f"; {hint}" if hint else ""))
