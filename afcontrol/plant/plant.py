"""The true plant: what the simulator integrates and the controller never sees.

It is built from a copy of the nominal model (the nominal model is never
mutated) and owns its own ``pin.Data``. Its forward dynamics is

    q̈ = M(q)⁻¹ (sat(τ) + τ_d − h(q, q̇) − τ_f(q̇))      (paper eq. 1, with friction)

computed by Pinocchio's ABA: the total torque sat(τ) + τ_d − τ_f(q̇) joint by
joint (:func:`joint_torque`), then ``pin.aba(plant.model, plant.data, q, q̇,
total)`` (for a model with mimic joints, which Pinocchio's ABA refuses, the same
q̈ from CRBA and RNEA: :func:`afcontrol.model.mimic.forward_dynamics`). The simulator does exactly that in its own fused kernels, with the
parameters :attr:`Plant.torque_limit` and :attr:`Plant.friction`.
"""

from __future__ import annotations

import numba
import numpy as np
import pinocchio as pin

from afcontrol.errors import DimensionError, ModelError, PhysicsError
from afcontrol.model.mimic import forward_dynamics, mass_matrix
from afcontrol.model.structure import joint_mismatch
from afcontrol.plant.disturbance import Disturbance, Zero
from afcontrol.plant.friction import Friction
from afcontrol.plant.parameters import check_physical


@numba.njit(cache=True, inline="always")
def saturate(tau, limit):
    """sat(τ): τ clipped to ±limit (N·m); ``limit <= 0`` means no limit."""
    if limit > 0.0:
        if tau > limit:
            return limit
        if tau < -limit:
            return -limit
    return tau


@numba.njit(cache=True, inline="always")
def joint_torque(tau, tau_d, v, limit, viscous, coulomb, smoothing):
    """sat(τ) + τ_d − b q̇ − c s(q̇) for one joint (N·m); ``limit <= 0`` means no limit."""
    t = saturate(tau, limit)
    if smoothing > 0.0:
        s = np.tanh(v / smoothing)
    else:
        s = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
    return t + tau_d - viscous * v - coulomb * s


@numba.njit(cache=True)
def total_torque_into(tau, tau_d, v, limit, viscous, coulomb, smoothing, out):
    """out = sat(τ) + τ_d − b q̇ − c s(q̇) (all (n,), N·m); limit <= 0 entries mean no limit."""
    for i in range(tau.shape[0]):
        out[i] = joint_torque(tau[i], tau_d[i], v[i], limit[i], viscous[i], coulomb[i], smoothing)


class Plant:
    """The "true" robot.

    Args:
        robot: The nominal :class:`~afcontrol.model.RobotModel` (only copied).
        base: The true robot's own ``pin.Model`` before ``error`` (e.g. from an
            identified URDF, or the nominal model with armature the controller
            does not know): same joints as ``robot`` (names, kinds, axes, tree;
            checked), any masses, inertias, placements, armature and gravity.
            Default: the nominal model.
        error: A parameter error with ``apply(model, rng)`` (:class:`ScaleError`,
            :class:`RandomError`), or ``None`` for the exact model.
        friction: :class:`Friction`, or ``None``.
        disturbance: :class:`~afcontrol.plant.disturbance.Disturbance`, or ``None``.
        torque_limit: Actuator limits (n,) in N·m, ``"urdf"`` for the URDF's
            effort limits, or ``None`` (no saturation).
        payloads: :class:`Payload` objects (attached at their ``t_on``).
        rng: numpy Generator, required by random parameter errors.
    """

    def __init__(self, robot, *, base: pin.Model | None = None, error=None, friction: Friction | None = None,
                 disturbance: Disturbance | None = None, torque_limit=None, payloads=(), rng=None):
        n = robot.nv
        self.robot_name = robot.name
        self.nq, self.nv = robot.nq, n
        self.error = error
        if base is not None:
            mismatch = joint_mismatch(robot.model, base)
            if mismatch:
                raise ModelError(f"the plant's base model does not have the joints of {robot.name}: {mismatch}")
        #: True when the plant is the nominal model plus ``error`` (no ``base`` of its own).
        self.base_is_nominal = base is None
        source = robot.model if base is None else base
        model = pin.Model(source) if error is None else error.apply(source, rng)
        check_physical(model)
        self.model = model
        self.data = model.createData()
        self._aba = forward_dynamics(model)  # pin.aba, or CRBA + RNEA with mimic joints
        self.friction = friction if friction is not None else Friction.none(n)
        if self.friction.n != n:
            raise DimensionError(f"friction has {self.friction.n} joints, the robot has {n}")
        self.disturbance = disturbance if disturbance is not None else Zero(n)
        if self.disturbance.n != n:
            raise DimensionError(f"disturbance acts on {self.disturbance.n} joints, the robot has {n}")
        if torque_limit is None:
            limit = np.zeros(n)
        elif isinstance(torque_limit, str):
            if torque_limit != "urdf":
                raise PhysicsError(f"torque_limit must be 'urdf', a list of {n} positive numbers or none, "
                                   f"got {torque_limit!r}")
            limit = robot.effort_limit.copy()
            bad = [robot.joint_names[i] for i in range(n) if not (np.isfinite(limit[i]) and limit[i] > 0)]
            if bad:
                raise PhysicsError(f"torque_limit = 'urdf' but the URDF gives no positive effort limit for {bad}")
        else:
            limit = np.atleast_1d(np.asarray(torque_limit, dtype=float))
            if limit.shape != (n,):
                raise DimensionError(f"torque_limit has shape {limit.shape}, expected ({n},)")
            if not np.all(np.isfinite(limit)) or np.any(limit <= 0):
                raise PhysicsError(f"torque limits must be positive and finite (N·m), got {limit.tolist()}")
        self.torque_limit = limit
        self.has_torque_limit = bool(np.any(limit > 0))
        self.payloads = tuple(sorted(payloads, key=lambda p: p.t_on))
        self._payload_inertias = [p.joint_and_inertia(model) for p in self.payloads]
        self._base_inertias = [model.inertias[i].copy() for i in range(model.njoints)]
        self._tau_total = np.zeros(n)
        self.reset()

    # -- events ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the initial plant (payloads with t_on = 0 attached, later ones not)."""
        for i, inertia in enumerate(self._base_inertias):
            self.model.inertias[i] = inertia.copy()
        self._attached = 0
        self.apply_events(0.0)

    @property
    def event_times(self) -> tuple[float, ...]:
        """Times (s) at which the plant changes (payloads attached)."""
        return tuple(p.t_on for p in self.payloads if p.t_on > 0)

    @property
    def next_event_time(self) -> float:
        """Time of the next pending event, or inf."""
        return self.payloads[self._attached].t_on if self._attached < len(self.payloads) else np.inf

    def apply_events(self, t: float) -> list[str]:
        """Attach every payload due at time t; returns a description of each."""
        done = []
        while self._attached < len(self.payloads) and self.payloads[self._attached].t_on <= t:
            p = self.payloads[self._attached]
            jid, inertia = self._payload_inertias[self._attached]
            self.model.inertias[jid] = self.model.inertias[jid] + inertia
            self._attached += 1
            done.append(f"payload of {p.mass:g} kg attached to {p.link!r} at t = {t:.3f} s")
        return done

    # -- dynamics -------------------------------------------------------------------------
    def acceleration_into(self, q, v, tau, tau_d, out) -> None:
        """out = q̈ (nv,) for configuration q (nq,), velocity v, command τ and disturbance τ_d (N·m)."""
        f = self.friction
        total_torque_into(tau, tau_d, v, self.torque_limit, f.viscous, f.coulomb, f.smoothing, self._tau_total)
        out[:] = self._aba(self.model, self.data, q, v, self._tau_total)

    def acceleration_view(self, q, v, tau, tau_d) -> np.ndarray:
        """Like :meth:`acceleration_into`, but returns Pinocchio's own ``data.ddq`` (no copy; overwritten by the next call;
        a new array for a model with mimic joints)."""
        f = self.friction
        total_torque_into(tau, tau_d, v, self.torque_limit, f.viscous, f.coulomb, f.smoothing, self._tau_total)
        return self._aba(self.model, self.data, q, v, self._tau_total)

    def acceleration(self, q, v, tau, tau_d=None) -> np.ndarray:
        """q̈ = M⁻¹(sat(τ) + τ_d − h − τ_f), shape (nv,), rad/s²."""
        out = np.zeros(self.nv)
        td = np.zeros(self.nv) if tau_d is None else np.asarray(tau_d, dtype=float)
        self.acceleration_into(np.asarray(q, float), np.asarray(v, float), np.asarray(tau, float), td, out)
        return out

    def applied_torque(self, tau) -> np.ndarray:
        """The actuator's torque sat(τ), shape (nv,)."""
        tau = np.asarray(tau, dtype=float)
        if not self.has_torque_limit:
            return tau.copy()
        lim = np.where(self.torque_limit > 0, self.torque_limit, np.inf)
        return np.clip(tau, -lim, lim)

    def mass_matrix(self, q) -> np.ndarray:
        """The plant's M(q), shape (nv, nv)."""
        return mass_matrix(self.model, self.data, np.asarray(q, float))

    def bias(self, q, v) -> np.ndarray:
        """The plant's h(q, q̇) (without friction), shape (nv,)."""
        return pin.nonLinearEffects(self.model, self.data, np.asarray(q, float), np.asarray(v, float)).copy()

    def inverse_dynamics(self, q, v, a) -> np.ndarray:
        """τ such that the plant (without friction, disturbance, saturation) accelerates at a."""
        return pin.rnea(self.model, self.data, np.asarray(q, float), np.asarray(v, float), np.asarray(a, float)).copy()

    def to_dict(self) -> dict:
        """Description as JSON-able data (stored in results)."""
        err = None if self.error is None else {"kind": type(self.error).__name__, **self.error.__dict__}
        return {"error": err, "base": "nominal" if self.base_is_nominal else "own",
                "armature": np.asarray(self.model.armature, float).tolist(),
                "gravity": np.asarray(self.model.gravity.linear, float).tolist(),
                "friction": self.friction.to_dict(), "disturbance": self.disturbance.to_dict(),
                "torque_limit": self.torque_limit.tolist(),
                "payloads": [{**p.__dict__, "offset": list(p.offset)} for p in self.payloads]}

    def __repr__(self) -> str:
        return (f"Plant({self.robot_name!r}, error={self.error!r}, friction={self.friction.n} joints, "
                f"disturbance={type(self.disturbance).__name__}, payloads={len(self.payloads)})")
