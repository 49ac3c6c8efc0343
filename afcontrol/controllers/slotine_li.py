"""Slotine–Li adaptive control: regressor adaptation of the inertial (and friction) parameters.

    s = ė + Λ e,  q̇_r = q̇_d − Λ e,  q̈_r = q̈_d − Λ ė
    τ = Y(q, q̇, q̇_r, q̈_r) θ̂ − K_D s
    θ̂̇ = −Γ Yᵀ s

with Y θ = M(q) q̈_r + C(q, q̇) q̇_r + g(q) [+ B q̇ + F_c tanh(q̇/ε)], θ the 10
inertial parameters of every moving link (Pinocchio's order m, m c, I_xx,
I_xy, I_yy, I_xz, I_yz, I_zz, about the joint frame) and optionally one
viscous and one Coulomb coefficient per joint. C is the Christoffel matrix, so
Ṁ − 2C is skew-symmetric and V = ½ sᵀ M s + ½ θ̃ᵀ Γ⁻¹ θ̃ has V̇ = −sᵀ K_D s on
an exact model class (Slotine & Li, 1987).

Y from Pinocchio's joint-torque regressor R(q, v, a) (R θ = rnea(q, v, a)):
C(q, q̇) q̇_r is the symmetric bilinear form of the Coriolis vector
c(q, v) = C(q, v) v, so by polarization

    Y = R(q, 0, q̈_r) + ¼ [R(q, q̇ + q̇_r, 0) − R(q, q̇ − q̇_r, 0)]

(gravity cancels in the difference). The law is compiled
(:func:`~afcontrol.controllers.slotine_kernels.slotine_li_step`, one numba
function for the single run and the batch): it builds this Y in one
Newton–Euler pass, equal to Pinocchio's to rounding; :func:`regressor` (three
Pinocchio calls) is the reference the tests and the gain derivation use. The
single run's τ is g0(q) + w, w = Y θ̂ − K_D s − g0(q) the law's drive.

Discrete time, like the fuzzy law: the torque at t_k uses θ̂(t_k), then
θ̂(t_{k+1}) = θ̂(t_k) − Δt Γ Yᵀ s (explicit Euler), then the optional
projection. θ̂(0) is the nominal model's parameters (friction 0).

Projection (``projection=True``): each link's pseudo-inertia
J = [[½ tr(I)·1 − I, m c], [(m c)ᵀ, m]] (4×4) is kept positive definite
(eigenvalues clipped at 1e-6 of the nominal trace), which is positive mass and
a COM inertia satisfying the triangle inequality; friction coefficients are
kept ≥ 0. It is a projection in the Frobenius metric of J, not Γ⁻¹'s: the
Lyapunov argument holds exactly without it.

:func:`slotine_li_gains` derives Λ, K_D and Γ from plain values (the robot,
samples of the reference, dt, an error bound), so that the controller is a
strong baseline on any arm; :func:`slotine_li_tuned` (the class's ``tune``) is
it on a sampled reference, the tuned preset of a scenario.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np
import pinocchio as pin

from afcontrol.controllers.base import Controller, DiagLayout
from afcontrol.controllers.gains import as_matrix, check_positive_definite, positive_scalar
from afcontrol.controllers.kernels import drive_rows, pack
from afcontrol.controllers.slotine_kernels import (SL_FLOATS, SL_INTS, friction_columns_into, law_into, project_into,
                                                   slotine_li_step, tree_arrays)
from afcontrol.errors import GainError
from afcontrol.model.mimic import refuse_mimic

#: Why Slotine–Li refuses a robot with mimic joints (the regressor Y(q, q̇, q̇_r, q̈_r) is Pinocchio's).
_MIMIC_HINT = "Pinocchio's joint torque regressor refuses them; use another controller, or lock the leader"

#: Inertial parameters per moving link (Pinocchio's dynamic parameters).
LINK_PARAMS = 10


@numba.njit(cache=True)
def assemble_into(r0, rp, rm, v, viscous, coulomb, eps, Y):
    """Y = R(q, 0, q̈_r) + ¼[R(q, q̇ + q̇_r, 0) − R(q, q̇ − q̇_r, 0)], then the friction columns
    [diag(q̇) if viscous, diag(tanh(q̇/ε)) if coulomb]; Y (n, P) is overwritten."""
    n, m = r0.shape
    Y[:, :] = 0.0
    for i in range(n):
        for j in range(m):
            Y[i, j] = r0[i, j] + 0.25 * (rp[i, j] - rm[i, j])
    friction_columns_into(Y, m, v, viscous, coulomb, eps)


def slotine_li_law(Y, e, de, lam, kd, gamma, theta, dt):
    """One step of the law (:func:`law_into`): plain arrays in, arrays out.

    Args:
        Y: Regressor at (q, q̇, q̇_r, q̈_r), (n, P).
        e, de: Position and velocity errors q − q_d, q̇ − q̇_d, (n,).
        lam, kd: Λ (1/s) and K_D (N·m·s/rad), (n, n).
        gamma: Diagonal of Γ, (P,).
        theta: θ̂(t_k), (P,) (not changed).
        dt: Control period (s).

    Returns:
        (τ (n,) N·m, s (n,) rad/s, θ̂(t_{k+1}) (P,)) with τ = Y θ̂ − K_D s, θ̂⁺ = θ̂ − Δt Γ Yᵀ s.
    """
    n = e.shape[0]
    tau, s, nxt = np.zeros(n), np.zeros(n), np.array(theta, dtype=float)
    law_into(np.ascontiguousarray(Y, dtype=float), np.asarray(e, float), np.asarray(de, float),
             np.ascontiguousarray(lam, dtype=float), np.ascontiguousarray(kd, dtype=float),
             np.asarray(gamma, float), nxt, float(dt), True, tau, s)
    return tau, s, nxt


def regressor_parts(model, data, q, vp, vm, ar, zero):
    """R(q, 0, q̈_r), R(q, q̇ + q̇_r, 0), R(q, q̇ − q̇_r, 0) for :func:`assemble_into` (vp = q̇ + q̇_r, vm = q̇ − q̇_r)."""
    r0 = pin.computeJointTorqueRegressor(model, data, q, zero, ar).copy()
    rp = pin.computeJointTorqueRegressor(model, data, q, vp, zero).copy()
    rm = pin.computeJointTorqueRegressor(model, data, q, vm, zero)
    return r0, rp, rm


def regressor(model, data, q, v, vr, ar, viscous: bool = False, coulomb: bool = False,
              smoothing: float = 0.01) -> np.ndarray:
    """Y (n, 10·n_links [+ friction]): Y θ = M(q) q̈_r + C(q, v) v_r + g(q) [+ B q̇ + F_c tanh(q̇/ε)].

    C is the Christoffel matrix (Ṁ − 2C skew-symmetric).

    Args:
        model, data: Pinocchio model and its own data.
        q: Configuration (nq,); v, vr, ar: velocity, reference velocity (rad/s) and
            reference acceleration (rad/s²), (nv,).
        viscous, coulomb, smoothing: The optional friction columns (ε = smoothing, rad/s).
    """
    v, vr, ar = (np.asarray(x, dtype=float) for x in (v, vr, ar))
    n = v.shape[0]
    r0, rp, rm = regressor_parts(model, data, q, v + vr, v - vr, ar, np.zeros(n))
    Y = np.zeros((n, r0.shape[1] + n * (int(viscous) + int(coulomb))))
    assemble_into(r0, rp, rm, v, viscous, coulomb, float(smoothing), Y)
    return Y


def reference_terms(e, de, lam, v_d, a_d):
    """q̇_r = q̇_d − Λ e and q̈_r = q̈_d − Λ ė, (n,) each."""
    return v_d - lam @ e, a_d - lam @ de


def nominal_parameters(model) -> np.ndarray:
    """θ of the model's moving links, (10·(njoints − 1),), Pinocchio's order."""
    return np.concatenate([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])


def pseudo_inertia(pi: np.ndarray) -> np.ndarray:
    """4×4 pseudo-inertias (L, 4, 4) of dynamic parameters (L, 10)."""
    m, h = pi[:, 0], pi[:, 1:4]
    ixx, ixy, iyy, ixz, iyz, izz = (pi[:, k] for k in range(4, 10))
    inertia = np.stack([np.stack([ixx, ixy, ixz], -1), np.stack([ixy, iyy, iyz], -1), np.stack([ixz, iyz, izz], -1)], 1)
    tr = ixx + iyy + izz
    J = np.zeros((pi.shape[0], 4, 4))
    J[:, :3, :3] = 0.5 * tr[:, None, None] * np.eye(3) - inertia
    J[:, :3, 3] = h
    J[:, 3, :3] = h
    J[:, 3, 3] = m
    return J


def from_pseudo_inertia(J: np.ndarray) -> np.ndarray:
    """Dynamic parameters (L, 10) of pseudo-inertias (L, 4, 4)."""
    sigma = J[:, :3, :3]
    inertia = np.trace(sigma, axis1=1, axis2=2)[:, None, None] * np.eye(3) - sigma
    return np.stack([J[:, 3, 3], J[:, 0, 3], J[:, 1, 3], J[:, 2, 3], inertia[:, 0, 0], inertia[:, 0, 1],
                     inertia[:, 1, 1], inertia[:, 0, 2], inertia[:, 1, 2], inertia[:, 2, 2]], axis=1)


def project_consistent(theta: np.ndarray, n_links: int, floor: np.ndarray) -> bool:
    """Clip each link's pseudo-inertia eigenvalues at ``floor`` (L,) and friction at 0, in place; True if changed.

    The law's own projection (:func:`~afcontrol.controllers.slotine_kernels.project_into`).
    """
    return bool(project_into(theta, int(n_links), np.ascontiguousarray(floor, dtype=float)))


class SlotineLi(Controller):
    """Slotine–Li adaptive controller (regressor adaptation of the inertial parameters).

    Args:
        robot: Nominal model (θ̂(0) are its link parameters).
        dt: Control period (s).
        lam: Λ, 1/s (scalar, (n,) or (n, n), positive definite). None: derived
            by :func:`slotine_li_gains` from the robot and dt at its reference pose.
        kd: K_D, N·m·s/rad (positive definite). None: derived likewise.
        gamma: Diagonal of Γ, scalar or (P,), ≥ 0 (0 freezes a parameter). None: derived.
        viscous, coulomb: Add per-joint viscous / Coulomb friction columns.
        coulomb_smoothing: ε of tanh(q̇/ε) in the Coulomb column, rad/s.
        projection: Keep θ̂ physically consistent (see the module docstring).
        adapt: False freezes θ̂ at θ̂(0) (then the law is a PD + nominal inverse dynamics).

    Attributes:
        theta: θ̂, (P,), changed only by :meth:`compute` and :meth:`reset`.
        theta0: θ̂(0), (P,).
    """

    #: The diagnostics, declared once.
    DIAG = DiagLayout(("e", "de", "s"), ("theta_change",))

    name = "slotine_li"
    law = staticmethod(slotine_li_step)
    #: Built from a scenario without a preset, the gains are derived from it (:func:`slotine_li_tuned`).
    default_preset = "tuned"
    #: The tuned preset reads the scenario's α and β (its shared bandwidth), not constructor keywords.
    tuning_keys = ("alpha", "beta")

    def __init__(self, robot, dt: float, lam=None, kd=None, gamma=None, viscous: bool = False,
                 coulomb: bool = False, coulomb_smoothing: float = 0.01, projection: bool = False,
                 adapt: bool = True):
        super().__init__(robot, dt)
        who = type(self).__name__
        refuse_mimic(robot.model, who, _MIMIC_HINT)
        n = self.n
        for flag, what in ((viscous, "viscous"), (coulomb, "coulomb"), (projection, "projection"), (adapt, "adapt")):
            if not isinstance(flag, bool):
                raise GainError(f"{who}: {what} must be true or false, got {flag!r}")
        self.viscous, self.coulomb, self.projection, self.adapt = viscous, coulomb, projection, adapt
        self.coulomb_smoothing = positive_scalar(coulomb_smoothing, "coulomb_smoothing", who=who)
        model = robot.model
        self.n_links = model.njoints - 1
        self.theta0 = np.concatenate([nominal_parameters(model), np.zeros(n * (int(viscous) + int(coulomb)))])
        P = self.theta0.size
        if lam is None or kd is None or gamma is None:
            derived = slotine_li_gains(robot, dt, viscous=viscous, coulomb=coulomb).params
            lam = derived["lam"] if lam is None else lam
            kd = derived["kd"] if kd is None else kd
            gamma = derived["gamma"] if gamma is None else gamma
        self.lam = as_matrix(lam, n, "lam", who=who)
        self.kd = as_matrix(kd, n, "kd", who=who)
        check_positive_definite(self.lam, "lam", who=who)
        check_positive_definite(self.kd, "kd", who=who)
        g = np.atleast_1d(np.asarray(gamma, dtype=float))
        if g.shape == (1,):
            g = np.full(P, g[0])
        if g.shape != (P,) or not np.all(np.isfinite(g) & (g >= 0)):
            raise GainError(f"{who}: gamma must be a number or a list of {P} numbers >= 0 (one per parameter: "
                            f"{LINK_PARAMS} per link x {self.n_links} links + friction), got shape {g.shape}")
        self.gamma = g
        traces = np.trace(pseudo_inertia(self.theta0[:LINK_PARAMS * self.n_links].reshape(-1, LINK_PARAMS)),
                          axis1=1, axis2=2)
        self._set_layout()
        g0 = np.asarray(model.gravity.linear, dtype=float)
        tree = tree_arrays(model, who)
        J = model.njoints
        floats = {"diag": self.diag, "drive": drive_rows(n, velocity=0.0), "lam": self.lam, "kd": self.kd,
                  "gamma": self.gamma, "theta": self.theta0, "theta0": self.theta0,
                  "floor": 1e-6 * np.maximum(traces, 1e-6), "scal": [self.dt, self.coulomb_smoothing, *g0],
                  "Rp": tree["Rp"], "pp": tree["pp"], "axis": tree["axis"], "ref": np.zeros((6, n)),
                  "Y": np.zeros((n, P)), "R": np.zeros((J, 3, 3)), "p": np.zeros((J, 3)), "kin": np.zeros((8, J, 6)),
                  "Phi": np.zeros((J, J, 6)), "A": np.zeros((6, LINK_PARAMS)), "torque": np.zeros(n),
                  "g0": np.zeros(n), "armature": np.asarray(model.armature, dtype=float)}
        ints = {"parent": tree["parent"], "kind": tree["kind"], "idx": tree["idx"],
                "flags": [int(viscous), int(coulomb), int(projection), int(adapt)]}
        self._w = pack(SL_FLOATS, floats, SL_INTS, ints)
        self._ws = self._w.ws  # the law's only buffer
        self.diag = self._w.view("diag")
        self.theta = self._w.view("theta")
        self._drive_w = self._w.view("drive")[1]

    def reset(self) -> None:
        self.theta[:] = self.theta0
        self.diag[:] = 0.0

    def regressor(self, q, v, vr, ar) -> np.ndarray:
        """Y (n, P) at (q, q̇, q̇_r, q̈_r), friction columns included (Pinocchio's regressor)."""
        return regressor(self.robot.model, self._data, q, v, vr, ar, self.viscous, self.coulomb,
                         self.coulomb_smoothing)

    def compute(self, t, q, v, q_d, v_d, a_d):
        qc, qdc = self._coords(q, q_d)
        slotine_li_step(qc, qdc, v, v_d, a_d, self._ws)  # the law: drive w = Y θ̂ − K_D s − g0(q)
        g = pin.computeGeneralizedGravity(self.robot.model, self._data, q)
        np.add(g, self._drive_w, out=self.tau)
        return self.tau

    def params(self) -> dict:
        return {"lam": self.lam.tolist(), "kd": self.kd.tolist(), "gamma": self.gamma.tolist(),
                "viscous": self.viscous, "coulomb": self.coulomb, "coulomb_smoothing": self.coulomb_smoothing,
                "projection": self.projection, "adapt": self.adapt}

    def __repr__(self) -> str:
        return (f"SlotineLi(n={self.n}, P={self.theta.size}, lam={np.diag(self.lam).round(4).tolist()}, "
                f"kd_diag={np.round(np.diag(self.kd), 4).tolist()}, projection={self.projection})")


# ------------------------------------------------------------------------------------ gains


#: The derivation's dimensionless choices (see :func:`slotine_li_gains`).
GAIN_DEFAULTS = {"surface_rate": 0.2, "loop_rate": 0.4, "adapt_ratio": 0.4, "step_bound": 2.0,
                 "startup_rate": 0.5, "friction_share": 0.1}


@dataclass(frozen=True)
class SlotineLiGains:
    """Derived gains: ``params`` (keywords of :class:`SlotineLi`), ``numbers`` and their ``reasons``."""

    params: dict
    numbers: dict
    reasons: dict = field(default_factory=dict)

    def explain(self) -> str:
        """Every derived number with its reason."""
        from afcontrol.controllers.tuning import explain_numbers

        return explain_numbers("slotine_li gains (afcontrol.controllers.slotine_li.slotine_li_gains)", self.numbers,
                               self.reasons)


def _parameter_scales(model) -> np.ndarray:
    """Per-parameter magnitude w (10 per link): m, m r (×3), m r² (×6) with r the link's radius of gyration."""
    th = nominal_parameters(model).reshape(-1, LINK_PARAMS)
    total = max(float(th[:, 0].sum()), 1e-6)
    out = []
    for pi in th:
        m = max(float(pi[0]), 1e-3 * total)
        tr = float(pi[4] + pi[6] + pi[9])
        r = max(math.sqrt(max(tr, 0.0) / (2.0 * m)), 0.02)
        out.append([m] + [m * r] * 3 + [m * r * r] * 6)
    return np.asarray(out).ravel()


def slotine_li_gains(robot, dt: float, qd=None, vd=None, ad=None, *, q0=None, v0=None, alpha=100.0, beta=100.0,
                     error_bound: float = 0.2, viscous: bool = False, coulomb: bool = False,
                     coulomb_smoothing: float = 0.01, **options) -> SlotineLiGains:
    """Derive Λ, K_D and Γ of :class:`SlotineLi` from plain values.

    Per joint, with the same choices as the tuned fuzzy preset (so the two are compared at one bandwidth):

    1. Λ = the fast root of s² + α s + β (α/2 if complex), at most ``surface_rate``/dt: the rate of e on s = 0.
    2. K_D = K · M̄0, K = ``loop_rate``/dt, M̄0 the mean of M0 along the reference (its pose without one): the
       s loop M ṡ = −K_D s decays at about K; K is lowered until dt · K_D / ((1 − p) M0) stays below
       ``step_bound`` along the reference (the explicit-Euler limit 2 of that loop, lightest plant of the bound p).
    3. Γ = γ0 · diag(w²), w the magnitude of each parameter (link mass m, first moments m r, inertias m r², r
       the link's radius of gyration; friction: ``friction_share`` of the joint's largest nominal torque along
       the reference, divided by its largest speed for the viscous column), so every parameter adapts at the
       same relative rate; γ0 sets the integral action M0⁻¹ Y Γ Yᵀ of the adaptation, along the reference, to
       ω² on the most excited joint, ω = ``adapt_ratio`` · α (at most Λ), the tuned fuzzy preset's rate.
       At the start the errors make q̈_r = q̈_d − Λ ė large (Λ times the initial velocity error, or Λ² e(0)
       once K_D has brought s to 0), and with it Y; γ0 is lowered so that the adaptation loop's rate there,
       √(γ0 λ_max(M0⁻¹ Y W Yᵀ)), stays below
       ``startup_rate``/dt (explicit Euler of θ̂ at the control period diverges within milliseconds beyond
       about 1/dt).

    Args:
        robot: Nominal :class:`~afcontrol.model.RobotModel`.
        dt: Control period (s).
        qd, vd, ad: Reference samples (K, n) in joint coordinates (rad, rad/s, rad/s²), the first at t = 0;
            None: the robot's pose at rest.
        q0, v0: Initial state (n,) in joint coordinates; default: at rest on the reference's start.
        alpha, beta: The PD gains the scenario states (scalar or (n,)), 1/s and 1/s².
        error_bound: Bound p of the relative parameter error, in [0, 1).
        viscous, coulomb, coulomb_smoothing: The friction columns (as :class:`SlotineLi`).
        **options: Overrides of :data:`GAIN_DEFAULTS`.

    Returns:
        A :class:`SlotineLiGains`.
    """
    from afcontrol.errors import ConfigError

    unknown = sorted(set(options) - set(GAIN_DEFAULTS))
    if unknown:
        raise ConfigError(f"slotine_li_gains: unknown option {unknown[0]!r}; allowed: {', '.join(GAIN_DEFAULTS)}")
    o = {**GAIN_DEFAULTS, **options}
    refuse_mimic(robot.model, "slotine_li_gains", _MIMIC_HINT)
    n = robot.nv
    dt = positive_scalar(dt, "dt", who="slotine_li_gains")
    p = float(error_bound)
    if not (math.isfinite(p) and 0.0 <= p < 1.0):
        raise ConfigError(f"slotine_li_gains: error_bound must be in [0, 1), got {error_bound!r}")
    a = np.broadcast_to(np.asarray(alpha, float), (n,)).copy()
    b = np.broadcast_to(np.asarray(beta, float), (n,)).copy()
    if qd is None:
        qd = robot.coordinates(robot.q_ref)[None, :]
        vd = np.zeros((1, n))
        ad = np.zeros((1, n))
    qd, vd, ad = (np.asarray(x, float).reshape(-1, n) for x in (qd, vd, ad))

    disc = a**2 - 4.0 * b
    root = np.where(disc >= 0, 0.5 * (a + np.sqrt(np.maximum(disc, 0.0))), 0.5 * a)
    lam = np.minimum(root, o["surface_rate"] / dt)

    model = robot.model
    data = model.createData()
    Ms = [robot.mass_matrix(robot.configuration(x)) for x in qd]
    Mbar = np.mean(Ms, axis=0)
    K = o["loop_rate"] / dt
    rate = max(float(np.linalg.eigvals(np.linalg.solve(M, Mbar)).real.max()) for M in Ms) / (1.0 - min(p, 0.5))
    K = min(K, o["step_bound"] / (dt * rate))
    kd = K * Mbar

    w = _parameter_scales(model)
    taus = np.array([pin.rnea(model, data, robot.configuration(x), v, acc) for x, v, acc in zip(qd, vd, ad)])
    tmax = np.abs(taus).max(axis=0)
    cshare = o["friction_share"] * np.maximum(tmax, 1e-3 * max(float(tmax.max()), 1e-3))
    vmax = np.maximum(np.abs(vd).max(axis=0), 0.1)
    fw = ([cshare / vmax] if viscous else []) + ([cshare] if coulomb else [])
    w = np.concatenate([w] + fw)
    W = w * w
    omega = np.minimum(o["adapt_ratio"] * a, lam)
    phi = np.zeros(n)
    for x, v, acc, M in zip(qd, vd, ad, Ms):
        qk = robot.configuration(x)
        Y = regressor(model, data, qk, v, v, acc, viscous, coulomb, coulomb_smoothing)
        phi += np.diag(np.linalg.solve(M, (Y * W) @ Y.T))
    phi /= qd.shape[0]
    gamma_ref = float(np.min(omega**2 / np.maximum(phi, 1e-12)))
    q0 = qd[0] if q0 is None else np.asarray(q0, float)
    v0 = np.zeros(n) if v0 is None else np.asarray(v0, float)
    c0 = robot.configuration(q0)
    M0 = robot.mass_matrix(c0)
    e0, L = q0 - qd[0], np.diag(lam)
    g_start = 0.0
    # the initial state, and the same position error once K_D has brought s to 0 (de = -Lambda e0)
    for v_k in (v0, vd[0] - L @ e0):
        vr0, ar0 = reference_terms(e0, v_k - vd[0], L, vd[0], ad[0])
        Y0 = regressor(model, data, c0, v_k, vr0, ar0, viscous, coulomb, coulomb_smoothing)
        g_start = max(g_start, float(np.linalg.eigvals(np.linalg.solve(M0, (Y0 * W) @ Y0.T)).real.max()))
    gamma_start = (o["startup_rate"] / dt) ** 2 / max(g_start, 1e-12)
    gamma0 = min(gamma_ref, gamma_start)
    gamma = gamma0 * W

    params = {"lam": lam.tolist(), "kd": kd, "gamma": gamma, "viscous": viscous, "coulomb": coulomb,
              "coulomb_smoothing": float(coulomb_smoothing)}
    numbers = {"alpha": a.tolist(), "beta": b.tolist(), "dt": dt, "error_bound_p": p, "lambda": lam.tolist(),
               "loop_rate_K": K, "kd_diag": np.diag(kd).tolist(), "omega": omega.tolist(),
               "phi": phi.tolist(), "gamma_reference": gamma_ref,
               "startup_excitation": g_start, "gamma_startup": gamma_start, "gamma0": gamma0,
               "parameters": int(gamma.size),
               "reference_samples": int(qd.shape[0])}
    reasons = {
        "alpha": "the scenario's alpha (default 100), per joint", "beta": "the scenario's beta (default 100)",
        "dt": "control period, s", "error_bound_p": "bound of the relative parameter error",
        "lambda": f"Lambda: fast root of s^2 + alpha s + beta, at most {o['surface_rate']:g}/dt; "
                  f"s = de + Lambda e, 1/s",
        "loop_rate_K": f"K_D = K Mbar0: {o['loop_rate']:g}/dt, lowered so that dt K_D/((1 - p) M0) <= "
                       f"{o['step_bound']:g} along the reference, 1/s",
        "kd_diag": "diagonal of K_D = K Mbar0 (Mbar0: mean nominal mass matrix along the reference), N m s/rad",
        "omega": f"{o['adapt_ratio']:g} alpha, at most Lambda: rate of the adaptation's integral action, 1/s",
        "phi": "mean along the reference of diag(M0^-1 Y W Y^T), W = diag(w^2) the parameter magnitudes squared",
        "gamma_reference": "min_i omega_i^2 / phi_i: the adaptation rate omega on the most excited joint",
        "startup_excitation": "lambda_max(M0^-1 Y W Y^T) at the initial state (qdd_r = qdd_d - Lambda de(0)) and with "
                              "its position error on s = 0 (qdd_r = qdd_d + Lambda^2 e(0)), the larger, 1/s^2",
        "gamma_startup": f"({o['startup_rate']:g}/dt)^2 / startup_excitation: explicit Euler of theta stays stable "
                         f"at the start",
        "gamma0": "Gamma = gamma0 W, gamma0 = min(gamma_reference, gamma_startup)",
        "parameters": "10 inertial parameters per moving link (+ friction columns)",
        "reference_samples": "samples of the reference the gains were computed on",
    }
    return SlotineLiGains(params=params, numbers=numbers, reasons=reasons)


def slotine_li_tuned(robot, trajectory, timing, *, q0=None, v0=None, alpha=100.0, beta=100.0,
                     error_bound: float = 0.2, viscous: bool = False, coulomb: bool = False,
                     coulomb_smoothing: float = 0.01, samples: int = 2001) -> SlotineLiGains:
    """The tuned preset of :class:`SlotineLi` (its ``tune``): :func:`slotine_li_gains` on the reference
    sampled at ``samples`` points over [0, timing.duration], at the control period.

    Args:
        robot, trajectory, timing: Nominal model, reference, :class:`~afcontrol.simulation.Timing`.
        q0, v0: Initial state (n,); default at rest on the reference's start.
        alpha, beta: PD gains of the shared bandwidth (scalar or (n,)), 1/s and 1/s².
        error_bound: Bound p of the relative parameter error (≥ 0.95 is taken as 0.95).
        viscous, coulomb, coulomb_smoothing: The friction columns the gains are derived for.
    """
    ref = trajectory.sample(np.linspace(0.0, float(timing.duration), samples))
    return slotine_li_gains(robot, timing.dt_control, ref.qd, ref.vd, ref.ad, q0=q0, v0=v0, alpha=alpha, beta=beta,
                            error_bound=min(float(error_bound), 0.95), viscous=bool(viscous),
                            coulomb=bool(coulomb), coulomb_smoothing=float(coulomb_smoothing))


SlotineLi.tune = staticmethod(slotine_li_tuned)
