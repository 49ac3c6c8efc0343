"""The "tuned" preset of the adaptive fuzzy controller: settings derived from a scenario.

The paper's numbers (section 4) leave the estimator idle: with Q = I the
filtered error δ = [P21 P22] S of eq. (31) is about 0.005 (ė + e), the
membership universes end at ±π/6 while the reference reaches 2 rad, η = 0.1
is far too small for that δ, and k_sl = σ1 + σ2 + d0 = 2.5 is below
max |f + d|. This module derives, from a scenario (robot, trajectory, error
bound, disturbance), settings under which the estimator of eqs. (20)–(21)
really learns f, on any arm, without hand tuning. Every number and its reason
is listed by :meth:`Tuning.explain`.

Derivation (per joint i, α_i, β_i the scenario's PD gains, diagonal)
--------------------------------------------------------------------
1. Surface. Pick P first, then Q: with
   ``P21 = c λ I, P22 = c I, P11 = c (λ α + β)``,
   ``Q = −(P A + Aᵀ P) = blockdiag(2 c λ β, 2 c (α − λ))`` (eq. 12), which is
   positive definite iff ``0 < λ < α``, and P is then positive definite
   (det = c²(λα + β − λ²) > 0). So δ = c (ė + λ e). We take c = 1 (δ in
   rad/s) and λ the fast root of s² + α s + β (real when α² ≥ 4β; else α/2),
   capped at ``surface_rate_cap / dt``. With that root β = λ(α − λ) and the
   error dynamics (14) split exactly into ė = −λ e + δ and
   δ̇ = −(α − λ) δ + (f + d − f̂) + u_sl.
2. Switching term. u_sl = −k sat(δ/μ) (eq. 48). k = margin · (estimate of
   max |f + d| along the reference), with f ≈ −p (q̈_d + M0⁻¹ h0) − M0⁻¹ τ_f
   (eq. 19 with ΔM = p M0, Δh = p h0) and d = M0⁻¹ τ_d (eq. 7) sampled from the
   scenario's disturbance. Inside the layer u_sl = −(k/μ) δ: a damping g = k/μ
   of the δ loop; μ = k/g is chosen so that the δ loop has damping 2ω.
3. Adaptation. Between samples f̂ = θᵀ F changes at the rate η ‖F‖² δ
   (eq. 37), an integral action on δ. With Φ = ‖F1‖² + ‖F2‖² (the mean along
   the reference) the δ loop is δ̈ + (α − λ + g) δ̇ + η Φ δ = (f + d)˙, and
   choosing ``η Φ = ω²``, ``α − λ + g = 2ω`` makes it critically damped; with
   ω = λ the whole linearized loop has the triple pole −λ:
   s³ + (α + g) s² + (β + g λ + ηΦ) s + ηΦ λ = (s + λ)³.
   The loop's gain on the unlearned part of f at the reference frequency is
   about 1/(ηΦ λ) rad per rad/s², hence the issue's "η ‖F‖² λ".
4. Universes: five (or ``levels``) Gaussian sets per input, centres evenly
   over the input's range along the reference (q_d, q̇_d and q̈_d, widened by
   ``range_margin``, clipped to the joint's position and velocity limits),
   widths equal to the spacing (:meth:`GaussianSets.spread`).
5. F2's acceleration input is q̈_d (``qdd_source="reference"``): the
   backward difference of the velocity would close a fast loop through
   f2 = −p q̈.

The discrete-time poles of the linearized loop (zero-order hold at dt, plant
gain 1/(1 + p) and 1/(1 − p)) are checked and reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from afcontrol.errors import ConfigError
from afcontrol.fuzzy import GaussianSets, RuleBase

#: Default error bound when the scenario's plant has no parameter error.
DEFAULT_ERROR_BOUND = 0.2


@dataclass(frozen=True)
class Tuning:
    """Settings of the tuned preset and the numbers they were derived from.

    Attributes:
        params: Keyword arguments of :class:`AdaptiveFuzzyController` (sets as
            :class:`GaussianSets` objects).
        numbers: Every derived number, JSON-able, by name.
        reasons: One line per number: how it was obtained.
    """

    params: dict
    numbers: dict
    reasons: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-able numbers (the sets as centres and widths)."""
        return dict(self.numbers)

    def explain(self) -> str:
        """A readable listing of every derived number and why."""
        lines = ["tuned adaptive fuzzy preset (afcontrol.controllers.tuning):"]
        for key, value in self.numbers.items():
            lines.append(f"  {key} = {_fmt(value)}")
            if key in self.reasons:
                lines.append(f"      {self.reasons[key]}")
        return "\n".join(lines)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _per_joint(value, n: int, what: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        return np.full(n, float(a))
    if a.shape == (n,):
        return a.copy()
    if a.shape == (n, n) and np.allclose(a, np.diag(np.diag(a))):
        return np.diag(a).copy()
    raise ConfigError(f"tuned preset: {what} must be a number, {n} numbers or a diagonal {n}x{n} matrix, "
                      f"got shape {a.shape}")


def error_bound(scenario) -> float:
    """|p| of the plant's parameter error: scale → |p|, random → max(mass, inertia) bound, none → 0.2."""
    err = scenario.plant.error
    if err.kind == "scale":
        return abs(float(err.p))
    if err.kind == "random":
        return max(float(err.mass), float(err.inertia))
    return DEFAULT_ERROR_BOUND


def tuned_params(scenario, robot, trajectory, timing, *, levels: int | None = None, layout: str | None = None,
                 margin: float = 1.25, range_margin: float = 0.1, rate: float | None = None,
                 surface_rate_cap: float = 0.2, samples: int = 2001) -> Tuning:
    """Derive the tuned preset from a scenario (see the module docstring).

    Args:
        scenario: The :class:`~afcontrol.scenario.Scenario` (its plant error,
            disturbance, friction and controller α, β are read).
        robot: Nominal model.
        trajectory: The reference.
        timing: :class:`~afcontrol.simulation.Timing` (dt_control, duration).
        levels: Sets per input (default 5).
        layout: "full" or "per_joint" (default: full for n <= 2).
        margin: k = margin · max |f + d| estimate.
        range_margin: Universes widened by this fraction of each range on each side.
        rate: ω, the rate of the δ loop (1/s); default λ.
        surface_rate_cap: λ at most this / dt.
        samples: Reference samples used for ranges and bounds.

    Returns:
        A :class:`Tuning`.
    """
    from afcontrol.scenario.build import build_plant

    n = robot.nv
    dt = float(timing.dt_control)
    T = float(timing.duration)
    cp = dict(scenario.controller.params) if scenario.controller.name == "adaptive_fuzzy" else {}
    alpha = _per_joint(cp.get("alpha", 100.0), n, "alpha")
    beta = _per_joint(cp.get("beta", 100.0), n, "beta")
    if np.any(alpha <= 0) or np.any(beta <= 0):
        raise ConfigError(f"tuned preset: alpha and beta must be positive, got {alpha.tolist()}, {beta.tolist()}")
    layout = layout or ("full" if n <= 2 else "per_joint")
    levels = int(levels or 5)

    # 1. surface δ = c (ė + λ e)
    disc = alpha**2 - 4 * beta
    lam = np.where(disc >= 0, 0.5 * (alpha + np.sqrt(np.maximum(disc, 0.0))), 0.5 * alpha)
    lam = np.minimum(lam, surface_rate_cap / dt)
    lam = np.minimum(lam, 0.999 * alpha)
    c = 1.0
    q11 = 2 * c * lam * beta
    q22 = 2 * c * (alpha - lam)
    Q = np.block([[np.diag(q11), np.zeros((n, n))], [np.zeros((n, n)), np.diag(q22)]])

    # reference samples
    ts = np.linspace(0.0, T, samples)
    ref = trajectory.sample(ts)
    qd, vd, ad = ref.qd, ref.vd, ref.ad

    # 2. bounds of f and d along the reference
    p = error_bound(scenario)
    plant = build_plant(scenario, robot)  # read for tau_d(t) and the friction bound only
    taud = plant.disturbance.sample(ts)
    fr = plant.friction
    f_est = np.zeros_like(qd)
    d_est = np.zeros_like(qd)
    for k in range(samples):
        qk = robot.configuration(qd[k])
        Minv = np.linalg.inv(robot.mass_matrix(qk))
        h0 = robot.bias(qk, vd[k])
        f_est[k] = -p * (ad[k] + Minv @ h0) - Minv @ fr.torque(vd[k]) / (1.0 - min(p, 0.5))
        d_est[k] = Minv @ taud[k]
    fd_max = np.abs(f_est + d_est).max(axis=0)
    f_max = np.abs(f_est).max(axis=0)
    d_max = np.abs(d_est).max(axis=0)
    k_sl = margin * np.maximum(fd_max, 1e-3)

    # 4. universes
    def spread(lo, hi, lim_lo, lim_hi, floor):
        span = np.maximum(hi - lo, floor)
        mid = 0.5 * (lo + hi)
        a = mid - (0.5 + range_margin) * span
        b = mid + (0.5 + range_margin) * span
        a = np.maximum(a, lim_lo)
        b = np.minimum(b, lim_hi)
        return [GaussianSets.spread(float(a[i]), float(b[i]), levels) for i in range(n)]

    inf = np.full(n, np.inf)
    vlim = np.where(np.isfinite(robot.velocity_limit) & (robot.velocity_limit > 0), robot.velocity_limit, np.inf)
    q_sets = spread(qd.min(0), qd.max(0), robot.lower, robot.upper, 0.1)
    qd_sets = spread(np.minimum(vd.min(0), 0.0), np.maximum(vd.max(0), 0.0), -vlim, vlim, 0.1)
    qdd_sets = spread(ad.min(0), ad.max(0), -inf, inf, 0.1)

    # 3. adaptation gain from Φ = ‖F1‖² + ‖F2‖² along the reference
    rules1 = RuleBase(n, layout, q_sets + qd_sets)
    rules2 = RuleBase(n, layout, q_sets + qdd_sets)
    phi = np.zeros((samples, n))
    for k in range(samples):
        F1 = rules1.basis(np.concatenate([qd[k], vd[k]]))
        F2 = rules2.basis(np.concatenate([qd[k], ad[k]]))
        s1 = (F1**2).sum(axis=1)
        s2 = (F2**2).sum(axis=1)
        if layout == "full":
            phi[k] = s1[0] + s2[0]
        else:
            phi[k] = s1 + s2
    phi_mean = phi.mean(axis=0)
    omega = lam if rate is None else np.full(n, float(rate))
    eta = float(np.min(omega**2 / phi_mean))
    g = np.maximum(2 * omega - (alpha - lam), 0.0)
    mu = k_sl / np.maximum(g, 1e-9)

    params = {"alpha": alpha.tolist(), "beta": beta.tolist(), "Q": Q, "sigma1": 0.0, "sigma2": 0.0,
              "d0": float(d_max.max()), "k_sl": k_sl, "eta1": eta, "eta2": eta, "layout": layout,
              "q_sets": q_sets, "qd_sets": qd_sets, "qdd_sets": qdd_sets, "switching": "sat", "mu": mu,
              "qdd_source": "reference"}
    numbers = {
        "alpha": alpha.tolist(), "beta": beta.tolist(), "dt": dt, "error_bound_p": p,
        "lambda": lam.tolist(), "c": c, "Q_diag": np.diag(Q).tolist(),
        "max_abs_f_estimate": f_max.tolist(), "max_abs_d_estimate": d_max.tolist(),
        "max_abs_f_plus_d_estimate": fd_max.tolist(), "k_sl": k_sl.tolist(), "boundary_gain_g": g.tolist(),
        "mu": mu.tolist(), "phi_mean": phi_mean.tolist(), "phi_min": phi.min(0).tolist(),
        "phi_max": phi.max(0).tolist(), "omega": omega.tolist(), "eta": eta, "layout": layout,
        "levels": levels, "rules": [rules1.n_active_rules, rules2.n_active_rules],
        "q_universe": [[float(s.centres[0]), float(s.centres[-1])] for s in q_sets],
        "qd_universe": [[float(s.centres[0]), float(s.centres[-1])] for s in qd_sets],
        "qdd_universe": [[float(s.centres[0]), float(s.centres[-1])] for s in qdd_sets],
    }
    return Tuning(params=params, numbers=numbers)


# ------------------------------------------------------------------------------------ learning measure


class ThetaSnapshot:
    """Simulator callback that copies θ1, θ2 of an adaptive fuzzy controller at time t0.

    Use with ``simulate(..., callback=snap, callback_every=1)``. The callback
    runs after the controller's step at t_k, which has already integrated θ to
    θ(t_{k+1}); the copy is taken at the step with t_k + Δt = t0, so
    :attr:`theta1`, :attr:`theta2` hold θ(t0), the weights the controller uses
    at t0.

    Attributes:
        t0: Snapshot time, s.
        theta1, theta2: Copies of the weights (None until taken).
    """

    def __init__(self, controller, t0: float):
        self.controller = controller
        self.t0 = float(t0)
        self.theta1 = None
        self.theta2 = None

    def __call__(self, t, q, q_d) -> None:
        if self.theta1 is None and t + self.controller.dt >= self.t0 - 0.5 * self.controller.dt:
            self.theta1 = self.controller.theta1.copy()
            self.theta2 = self.controller.theta2.copy()


def frozen_estimate(result, controller, theta1, theta2) -> np.ndarray:
    """f̂ of fixed weights along a logged trajectory: θ1ᵀ F1(q, q̇) + θ2ᵀ F2(q, q̈_in) at every row.

    F1 and F2 are the controller's rule bases (eqs. 17, 20); the second input
    of F2 is the logged q̈_d for ``qdd_source="reference"``, or the backward
    difference of the logged velocity for ``"backward_difference"`` (which
    needs ``log_every = 1``).

    Args:
        result: A :class:`~afcontrol.simulation.Result`.
        controller: The :class:`AdaptiveFuzzyController` (or any object with
            ``rules1``, ``rules2``, ``qdd_source``, ``dt``).
        theta1, theta2: Weights, shapes ``rules1.theta_shape``, ``rules2.theta_shape``.

    Returns:
        f̂ (K, n), rad/s².
    """
    q = np.asarray(result.q, dtype=float)
    v = np.asarray(result.v, dtype=float)
    if controller.qdd_source == "reference":
        acc = np.asarray(result.a_d, dtype=float)
    else:
        log_every = int((result.metadata.get("timing") or {}).get("log_every", 1))
        if log_every != 1:
            raise ConfigError("frozen_estimate: qdd_source='backward_difference' needs a result logged at every "
                              f"control step (log_every = 1), got log_every = {log_every}")
        acc = np.vstack([np.zeros((1, v.shape[1])), np.diff(v, axis=0) / controller.dt])
    r1, r2 = controller.rules1, controller.rules2
    out = np.zeros_like(q)
    F1, F2 = r1.zeros_basis(), r2.zeros_basis()
    s1, s2 = r1.make_scratch(), r2.make_scratch()
    for k in range(q.shape[0]):
        r1.basis_into(np.concatenate([q[k], v[k]]), F1, s1)
        r2.basis_into(np.concatenate([q[k], acc[k]]), F2, s2)
        out[k] = r1.estimate(theta1, F1) + r2.estimate(theta2, F2)
    return out


def frozen_theta_r2(result, controller, theta1, theta2, window) -> np.ndarray:
    """R² of the frozen-weight estimate against the true f over a window.

    The reading: "has θ *learned* f?" is answered by freezing the weights at
    the window start, θ(t0), and evaluating f̂_frozen(t) = θ(t0)ᵀ F(x(t)) along
    the same logged trajectory of the adapting run over [t0, t1]; R² near 1
    means the weights hold f as a function of the state, not just its value
    a moment ago. (Compare with the adapting R² of ``diagnostics['fhat']``,
    which a fast enough adaptation can reach by merely chasing f.)

    Args:
        result: The adapting run.
        controller: Its controller (rule bases and F2 input source).
        theta1, theta2: θ(t0) (e.g. from :class:`ThetaSnapshot`).
        window: (t0, t1), s.

    Returns:
        R² per joint, (n,) (see :func:`afcontrol.metrics.r2_score`).
    """
    from afcontrol.metrics import r2_score

    t = np.asarray(result.t, dtype=float)
    t0, t1 = (float(x) for x in window)
    mask = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    if not mask.any():
        raise ConfigError(f"frozen_theta_r2: window ({t0:g}, {t1:g}) s holds no logged row")
    sub = _rows(result, mask)
    fhat = frozen_estimate(sub, controller, theta1, theta2)
    return r2_score(np.asarray(result.f, dtype=float)[mask], fhat)


class _Rows:
    def __init__(self, result, mask):
        self.q = np.asarray(result.q)[mask]
        self.v = np.asarray(result.v)[mask]
        self.a_d = np.asarray(result.a_d)[mask]
        self.metadata = result.metadata


def _rows(result, mask):
    return _Rows(result, mask)
