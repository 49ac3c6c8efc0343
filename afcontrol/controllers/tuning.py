"""The "tuned" preset of the adaptive fuzzy controller: settings derived from the arm, the reference and bounds.

With the paper's numbers (section 4) the estimator hardly learns: with Q = I
the filtered error δ = [P21 P22] S of eq. (31) is about 0.005 (ė + e), a
tiny, slow surface; the membership universes end at ±π/6 while the
reference reaches 2 rad, so the basis saturates; η = 0.1 is far too small
for that δ; and k_sl = σ1 + σ2 + d0 = 2.5 is below max |f + d|, so the
sliding condition of the proof does not hold. :func:`tuned_params` derives,
from plain values (nominal robot, reference, PD gains, error bound,
disturbance and friction or their bounds), settings under
which the estimator of eqs. (20)–(21) learns f, on any arm, without hand
tuning; :meth:`Tuning.explain` lists every number and its reason.

Derivation (per joint i; α, β the PD gains, diagonal; p the error bound)
---------------------------------------------------------------------------------
Plant gain. With M = (1 + p) M0 the acceleration responds to u with the gain
γ = 1/(1 + p), and p is known only as a bound: γ ∈ [1/(1 + p), 1/(1 − p)].

1. Surface (eqs. 12, 31). Choose P, then Q: ``P21 = c λ, P22 = c,
   P11 = c (λ α + β)`` give ``Q = −(P A + Aᵀ P) = blockdiag(2 c λ β,
   2 c (α − λ))``, positive definite iff 0 < λ < α (then det P =
   c²(λα + β − λ²) > 0 too). So δ = c (ė + λ e): on δ = 0 the error decays
   at the rate λ (the paper's Q = I gives about 1/s). λ is the fast root of
   s² + α s + β (α/2 if complex), capped at ``surface_rate``/dt and at
   ``lambda_ratio`` · α/(1 + p) (0.9 α/(1 + p)): see 3.
2. Switching term (eq. 48). u_sl = −k sat(δ/μ), k = ``margin`` · (estimate of
   max |f + d| along the reference); f ≈ −p (q̈_d + M0⁻¹ h0(q_d, q̇_d))
   − M0⁻¹ τ_f(q̇_d)/(1 − p) (eq. 19 with ΔM = p M0, Δh = p h0, plus the
   friction as a bound) and d = M0⁻¹ τ_d (eq. 7) from the scenario's
   disturbance signal. Outside the layer this is the sliding condition
   (42)–(45) with θ = 0. Inside it, u_sl = −(k c/μ)(ė + λ e); μ = c k/g puts
   the extra damping g = K − (α − λ) there, K = ``loop_rate``/dt (0.4/dt:
   K·dt·γ stays below 1 for γ up to 2), which sets μ at the scale δ has once
   the error is small. With a measurement lag τ_m (the controller sees the
   state late: d periods of delay, a difference velocity's lag through its
   filter, an actuator's time constant; ``measurement_lag``), the δ loop's
   lag is dt/2 (the hold) + τ_m, and K keeps the phase it loses at the
   crossover, γ K (dt/2 + τ_m), within the ideal rule's budget
   ``loop_rate`` (0.4 rad: K = 0.4/dt, lag dt/2, γ = 2) for every plant gain
   the error bound admits, γ <= 1/(1 − p̄), p̄ = min(p, 1/2):
   K = min(``loop_rate``/dt, 2 (1 − p̄) ``loop_rate``/(dt + 2 τ_m))
   (:func:`delta_loop_rate`) — the same K at τ_m = 0, where the ideal rule's
   blanket γ <= 2 is kept (every number without sensing unchanged); with a
   lag, that blanket would cut K by 2(1 − p) more than the error bound
   requires: on kinova (p = 0.2, 18-bit encoders, 200 Hz difference velocity, one
   period of delay) K = 71/s left the friction-dominated last wrist only
   8.7× better than the better baseline; K = 133/s gives 12×. (Measured on the
   2-link 50 % case with 16-bit encoders, a 100 Hz difference velocity and
   one period of delay: K = 400/s amplifies the velocity estimate's
   quantization noise to 4.6× computed torque's chattering; K = 56–64/s gives
   about 1.1–1.3× at RMS errors still 170–340× below the baselines'. Under
   noise-dominated sensing the chattering ratio to computed torque is about
   (K + λ)/α, the ratio of the two loops' velocity gains.)
3. Adaptation (eq. 37). Between samples f̂ = θᵀ F moves at η c Φ (ė + λ e),
   Φ = ‖F1‖² + ‖F2‖² (its mean along the reference): an integral action of
   gain ω² = η c Φ. With it the linearized loop inside the layer is
   s³ + γ(α + g) s² + γ(β + g λ + ω²) s + γ ω² λ, and an unlearned slow f of
   frequency ν leaves e ≈ ν |f| / (ω² λ): the issue's "η ‖F‖² λ". While
   |δ| > μ (the start-up) only the PD part damps it:
   s³ + γ α s² + γ(β + ω²) s + γ ω² λ, Hurwitz for every ω iff λ ≤ γ α,
   hence λ ≤ 0.9 α/(1 + p); with λ at the fast root (99/s for α = β = 100)
   f̂ winds up and, at p = 0.5, ω = α/2 oscillates. ω = ``adapt_ratio`` · α
   (0.4 α, at most λ): measured on the 2-link case (30 s), ω = 0.25 α leaves
   2.3–4e-5 rad at 50 %, ω = 0.5 α roughens the torque (1.4–1.7× computed
   torque's) and lowers the frozen-θ R² (the estimate chases f instead of
   learning it), ω = α gives 4–8×. One η serves all joints: η = max ω²/Φ
   and c_i = ω_i²/(η Φ_i) ≤ 1.
4. Universes (eq. 47). ``levels`` Gaussian sets per input, centres evenly
   over the input's range along the reference (q_d; q̇_d with 0; q̈_d),
   widened by ``range_margin`` of the span on each side and clipped to the
   joint's position and velocity limits; widths equal to the spacing
   (:meth:`GaussianSets.spread`). A continuous joint whose wrapped angle
   crosses ±π gets one set on q (the input is then ignored). Layout "full"
   for n ≤ 2 (625 rules per estimator), "per_joint" beyond.
5. Inputs. F2's acceleration input is q̈_d (``qdd_source = "reference"``):
   the backward difference of the velocity closes a fast loop through
   f2 = −p q̈. For the same reason F1's velocity input is q̇_d
   (``qd_source = "reference"``): once θ has learned a friction that is
   steep in q̇, the measured q̇ in F1 closes a fast velocity loop through
   f̂ (measured on kinova: torque bursts at 25 Hz, 7× computed torque's
   chattering; with q̇_d, 1×). Once the error is small, q̇ ≈ q̇_d.

6. Anti-windup (with a torque limit). Outside the boundary layer the
   adaptation is an integral action damped by the PD part alone: the loop
   s³ + γ α s² + γ(β + ω²) s + γ ω² λ of step 3 has a lightly damped pair
   near sqrt(β + ω²) (32 rad/s, 5 Hz, damping ratio 0.11 at γ = 1 for
   α = β = 100, ω = 40, λ = 60), and a torque at its limit lowers the
   effective γ further (the plant no longer follows u), so θ winds up
   while δ is far from the surface. With ``anti_windup`` (on by default when
   the scenario states torque limits: :func:`afcontrol.scenario.design.tuning_inputs`)
   joint i's outputs adapt only while |δ_i| <= μ_i (``adapt_zone = "layer"``,
   conditional integration): outside the layer the switching term k_sl
   (> max |f + d|, step 2) alone drives δ into it, and inside it the loop
   is the one of step 3 unchanged. Measured on the 2-link 50 % case from
   q̇(0) = [2, 2.5] rad/s with limits of 100 / 40 N·m and a 100 Hz actuator:
   without it θ winds up and the arm is lost (errors of 2.5–9 rad, commanded
   torques of 1e6–3e7 N·m); with it the error returns without an overshoot
   beyond the ringing band of :mod:`afcontrol.metrics`.

Check: the continuous poles (γ = 1) and the spectral radius of the sampled
loop (zero-order hold at dt, explicit Euler on θ as in the kernel) for
γ = 1/(1 + p), 1, 1/(1 − p) are reported.

Learning measure: :func:`frozen_theta_r2` (θ frozen at the window start,
evaluated along the same logged trajectory) with :class:`ThetaSnapshot`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from afcontrol.errors import ConfigError
from afcontrol.fuzzy import GaussianSets, RuleBase
from afcontrol.fuzzy.rulebase import DEFAULT_MAX_RULES

#: Parameter-error bound used when the scenario's plant has none.
DEFAULT_ERROR_BOUND = 0.2

#: Defaults of the derivation's few dimensionless choices (see the module docstring).
DEFAULTS = {"levels": 5, "margin": 1.25, "range_margin": 0.1, "adapt_ratio": 0.4, "loop_rate": 0.4,
            "surface_rate": 0.2, "lambda_ratio": 0.9, "samples": 2001}


@dataclass(frozen=True)
class Tuning:
    """Settings of the tuned preset and the numbers they come from.

    Attributes:
        params: Keyword arguments of
            :class:`~afcontrol.controllers.AdaptiveFuzzyController` (the sets
            as :class:`~afcontrol.fuzzy.GaussianSets` objects, Q as a (2n, 2n)
            array).
        numbers: Every derived number by name, JSON-able (per-joint values as lists).
        reasons: For each name in ``numbers``, one line saying how it was obtained.
    """

    params: dict
    numbers: dict
    reasons: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-able ``{"numbers": ..., "reasons": ...}``."""
        return {"numbers": dict(self.numbers), "reasons": dict(self.reasons)}

    def explain(self) -> str:
        """Every derived number with its reason, one block per number."""
        return explain_numbers("tuned adaptive fuzzy preset (afcontrol.controllers.tuning)", self.numbers,
                               self.reasons)

    def __repr__(self) -> str:
        nb = self.numbers
        return (f"Tuning(n={len(nb['lambda'])}, layout={nb['layout']!r}, lambda={_fmt(nb['lambda'])}, "
                f"eta={nb['eta']:.4g}, k_sl={_fmt(nb['k_sl'])}, mu={_fmt(nb['mu'])})")


def explain_numbers(title: str, numbers: dict, reasons: dict) -> str:
    """``title``, then each derived number (``  key = value``) with its reason indented below it."""
    lines = [title]
    for key, value in numbers.items():
        lines.append(f"  {key} = {_fmt(value)}")
        if key in reasons:
            lines.append(f"      {reasons[key]}")
    return "\n".join(lines)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _per_joint(value, n: int, what: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"tuned preset: {what} must be a number or a list of {n} numbers, got {value!r}") from None
    if a.ndim == 0:
        a = np.full(n, float(a))
    elif a.shape == (n, n) and np.array_equal(a, np.diag(np.diag(a))):
        a = np.diag(a).copy()
    elif a.shape != (n,):
        raise ConfigError(f"tuned preset: {what} must be a number, a list of {n} numbers or a diagonal "
                          f"{n}x{n} matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a) & (a > 0)):
        raise ConfigError(f"tuned preset: {what} must be positive and finite, got {a.tolist()}")
    return a


#: Design bounds the tuned preset accepts instead of the scenario's description of the uncertainty.
DESIGN_KEYS = ("error_bound", "disturbance_bound", "friction_bound")


def _design_vec(value, n: int, what: str) -> np.ndarray:
    a = np.atleast_1d(np.asarray(value, dtype=float))
    if a.shape == (1,):
        a = np.full(n, a[0])
    if a.shape != (n,) or not np.all(np.isfinite(a) & (a >= 0)):
        raise ConfigError(f"tuned preset: {what} must be a number >= 0 or a list of {n}, got {value!r}")
    return a


def _spread_sets(lo, hi, lim_lo, lim_hi, floor: float, margin: float, levels: int) -> list[GaussianSets]:
    span = np.maximum(hi - lo, floor)
    mid = 0.5 * (lo + hi)
    a = np.maximum(mid - (0.5 + margin) * span, lim_lo)
    b = np.minimum(mid + (0.5 + margin) * span, lim_hi)
    return [GaussianSets.spread(float(a[i]), float(b[i]), levels) for i in range(len(a))]


def _position_sets(robot, qd, margin: float, levels: int) -> tuple[list[GaussianSets], list[str]]:
    """Sets of the q inputs, in the controller's joint coordinates.

    A continuous joint's coordinate is its angle wrapped to (−π, π]
    (:meth:`RobotModel.coordinates`); if the reference crosses ±π there, the
    coordinate jumps by 2π and no universe on a line fits it: that input then
    gets a single set (its normalized membership is 1, the input is ignored).
    """
    lo, hi = qd.min(0).copy(), qd.max(0).copy()
    single = []
    for i, joint in enumerate(robot.joints):
        if joint.continuous:
            w = np.angle(np.exp(1j * qd[:, i]))
            if w.max() - w.min() > (hi[i] - lo[i]) + 1e-9:
                single.append(joint.name)
            lo[i], hi[i] = w.min(), w.max()
    sets = _spread_sets(lo, hi, robot.lower, robot.upper, 0.1, margin, levels)
    for i, joint in enumerate(robot.joints):
        if joint.name in single:
            sets[i] = GaussianSets(centres=[0.0], widths=math.pi)
    return sets, single


def _loop_matrices(alpha, beta, lam, g, eta_phi, gamma, dt):
    """Continuous A and ZOH-discretized Ad of the linear loop (e, ė, f̂) of one joint, plant gain γ."""
    # u = -(alpha + g) ė - (beta + g lam) e - f̂ ;  ë = γ u ;  f̂˙ = ηΦ (ė + λ e)
    kp, kd = beta + g * lam, alpha + g
    A = np.array([[0.0, 1.0, 0.0], [-gamma * kp, -gamma * kd, -gamma], [eta_phi * lam, eta_phi, 0.0]])
    # sampled: the control is held over dt; the integrator of f̂ is explicit Euler (as in the kernel)
    Ad = np.array([[1.0 - 0.5 * dt * dt * gamma * kp, dt - 0.5 * dt * dt * gamma * kd, -0.5 * dt * dt * gamma],
                   [-dt * gamma * kp, 1.0 - dt * gamma * kd, -dt * gamma],
                   [dt * eta_phi * lam, dt * eta_phi, 1.0]])
    return A, Ad


class _Reference:
    """The reference sampled at ``samples`` times over [0, T]: ts (K,), qd, vd, ad (K, n)."""

    def __init__(self, trajectory, duration: float, samples: int):
        self.ts = np.linspace(0.0, duration, samples)
        ref = trajectory.sample(self.ts)
        self.qd, self.vd, self.ad = ref.qd, ref.vd, ref.ad


def _checked_options(options: dict) -> tuple[dict, str | None]:
    unknown = sorted(set(options) - set(DEFAULTS) - {"layout"})
    if unknown:
        raise ConfigError(f"tuned_params: unknown option {unknown[0]!r}; allowed: "
                          f"{', '.join(sorted(DEFAULTS))}, layout")
    if "adapt_ratio" in options:
        r = options["adapt_ratio"]
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (0.0 < r <= 1.0):
            raise ConfigError(f"tuned_params: adapt_ratio must be a number in (0, 1] (the adaptation's rate "
                              f"ω = adapt_ratio · α, at most λ), got {r!r}")
    return {**DEFAULTS, **{k: v for k, v in options.items() if k != "layout"}}, options.get("layout")


def _checked_error_bound(p) -> float:
    try:
        p = float(p)
    except (TypeError, ValueError):
        p = math.nan
    if not (math.isfinite(p) and p >= 0.0):
        raise ConfigError(f"tuned preset: error_bound must be a number >= 0, got {p!r}")
    return p


def surface_rate(alpha, beta, p: float, dt: float, surface_rate: float, lambda_ratio: float) -> np.ndarray:
    """Step 1: λ, the fast root of s² + α s + β (α/2 if complex), capped at surface_rate/dt and
    lambda_ratio·α/(1 + p); 1/s, (n,)."""
    disc = alpha**2 - 4.0 * beta
    root = np.where(disc >= 0, 0.5 * (alpha + np.sqrt(np.maximum(disc, 0.0))), 0.5 * alpha)
    return np.minimum(np.minimum(root, surface_rate / dt), lambda_ratio * alpha / (1.0 + p))


def uncertainty_bounds(robot, ref: _Reference, p: float, disturbance=None, disturbance_bound=None, friction=None,
                       friction_bound=None):
    """Step 2a: estimates of max |f|, max |d| and max |f + d| along the reference, rad/s², each (n,).

    f ≈ −p (q̈_d + M0⁻¹ h0(q_d, q̇_d)) − M0⁻¹ τ_f(q̇_d)/(1 − min(p, 1/2)) and
    d = M0⁻¹ τ_d(t) (eq. 7). τ_d is ``disturbance.sample(ts)`` (N·m), or its
    bound ``disturbance_bound`` = |M0⁻¹τ_d| per joint (rad/s², added to max |f|);
    τ_f is ``friction.torque(q̇_d)`` (N·m), or ``friction_bound`` · sign(q̇_d).
    Neither: no disturbance, no friction.
    """
    n = robot.nv
    qd, vd, ad = ref.qd, ref.vd, ref.ad
    taud = None if disturbance is None else disturbance.sample(ref.ts)
    fric_bound = None if friction_bound is None else _design_vec(friction_bound, n, "friction_bound")
    pf = min(p, 0.5)
    f_est = np.zeros_like(qd)
    d_est = np.zeros_like(qd)
    for k in range(qd.shape[0]):
        qk = robot.configuration(qd[k])
        Minv = np.linalg.inv(robot.mass_matrix(qk))
        if fric_bound is not None:
            tau_f = fric_bound * np.sign(vd[k])
        elif friction is not None:
            tau_f = friction.torque(vd[k])
        else:
            tau_f = np.zeros(n)
        f_est[k] = -p * (ad[k] + Minv @ robot.bias(qk, vd[k])) - Minv @ tau_f / (1.0 - pf)
        if taud is not None:
            d_est[k] = Minv @ taud[k]
    f_max = np.abs(f_est).max(axis=0)
    if taud is None:
        d_max = np.zeros(n) if disturbance_bound is None else _design_vec(disturbance_bound, n, "disturbance_bound")
        fd_max = f_max + d_max
    else:
        d_max = np.abs(d_est).max(axis=0)
        fd_max = np.abs(f_est + d_est).max(axis=0)
    return f_max, d_max, fd_max


def delta_loop_rate(dt: float, loop_rate: float, lag: float = 0.0, p: float = 0.5) -> float:
    """Step 2b's K, 1/s: the δ loop's phase budget γ K (dt/2 + τ_m) <= loop_rate for every plant gain γ <= 1/(1 − p̄).

    K = loop_rate/dt without a lag (γ up to 2, the ideal rule); with a measurement lag τ_m > 0,
    K = min(loop_rate/dt, 2 (1 − p̄) loop_rate/(dt + 2 τ_m)), p̄ = min(p, 1/2): the same phase lost at the
    crossover as the ideal rule's, for the plant gains the error bound p admits (at p >= 1/2:
    loop_rate/(dt + 2 τ_m)).
    """
    if lag == 0.0:
        return loop_rate / dt
    return min(loop_rate / dt, 2.0 * (1.0 - min(p, 0.5)) * loop_rate / (dt + 2.0 * lag))


def switching_gains(fd_max, alpha, lam, dt: float, margin: float, loop_rate: float, lag: float = 0.0,
                    p: float = 0.5):
    """Step 2b: k_sl = margin · max |f + d| (rad/s²), K = :func:`delta_loop_rate` and g = K − (α − λ) (1/s)."""
    k_sl = margin * np.maximum(fd_max, 1e-3)
    K = delta_loop_rate(dt, loop_rate, lag, p)
    g = np.maximum(K - (alpha - lam), 0.1 * K)
    return k_sl, K, g


def universes(robot, ref: _Reference, range_margin: float, levels: int):
    """Step 4: the sets of q, q̇_d (with 0) and q̈_d over the reference's range, within the joint limits."""
    n = robot.nv
    vlim = np.where(np.isfinite(robot.velocity_limit) & (robot.velocity_limit > 0), robot.velocity_limit, np.inf)
    q_sets, wrapped = _position_sets(robot, ref.qd, range_margin, levels)
    qd_sets = _spread_sets(np.minimum(ref.vd.min(0), 0.0), np.maximum(ref.vd.max(0), 0.0), -vlim, vlim, 0.1,
                           range_margin, levels)
    qdd_sets = _spread_sets(ref.ad.min(0), ref.ad.max(0), np.full(n, -np.inf), np.full(n, np.inf), 0.1,
                            range_margin, levels)
    return q_sets, wrapped, qd_sets, qdd_sets


def basis_power(n: int, layout: str, q_sets, qd_sets, qdd_sets, ref: _Reference, max_rules: int):
    """Step 3a: Φ = ‖F1‖² + ‖F2‖² per output along the reference, (K, n), and the two rule bases."""
    rules1 = RuleBase(n, layout, q_sets + qd_sets, max_rules=max_rules)
    rules2 = RuleBase(n, layout, q_sets + qdd_sets, max_rules=max_rules)
    qd, vd, ad = ref.qd, ref.vd, ref.ad
    phi = np.zeros((qd.shape[0], n))
    F1, F2 = rules1.zeros_basis(), rules2.zeros_basis()
    s1, s2 = rules1.make_scratch(), rules2.make_scratch()
    for k in range(qd.shape[0]):
        rules1.basis_into(np.concatenate([qd[k], vd[k]]), F1, s1)
        rules2.basis_into(np.concatenate([qd[k], ad[k]]), F2, s2)
        phi[k] = _output_power(rules1, F1) + _output_power(rules2, F2)
    return phi, rules1, rules2


def _output_power(rules: RuleBase, F) -> np.ndarray:
    """Σ over the groups feeding output i of ‖F_g‖²: how fast θᵀF of output i moves per unit δ_i, (n,)."""
    sq = (F**2).sum(axis=1)
    out = np.zeros(rules.n)
    for g in range(rules.n_groups):
        out[rules.group_outputs[g]] += sq[g]
    return out


def adaptation_gains(phi_mean, alpha, lam, adapt_ratio: float):
    """Step 3b: ω = adapt_ratio·α (at most λ), one η = max ω²/Φ, c_i = ω_i²/(η Φ_i) ≤ 1, ηcΦ."""
    omega = np.minimum(adapt_ratio * alpha, lam)
    eta = float(np.max(omega**2 / phi_mean))
    c = np.minimum(omega**2 / (eta * phi_mean), 1.0)  # per-joint scale of δ: η c_i Φ_i = ω_i² with one η
    return omega, eta, c, eta * c * phi_mean


def loop_check(alpha, beta, lam, g, eta_phi, p: float, dt: float):
    """Real parts of the continuous poles (γ = 1) and the worst discrete spectral radius over
    γ = 1/(1 + p), 1, 1/(1 − min(p, 1/2)), per joint."""
    gammas = (1.0 / (1.0 + p), 1.0, 1.0 / (1.0 - min(p, 0.5)))
    poles, radius = [], []
    for i in range(alpha.shape[0]):
        A, _ = _loop_matrices(alpha[i], beta[i], lam[i], g[i], eta_phi[i], 1.0, dt)
        poles.append(sorted(np.linalg.eigvals(A).real.tolist()))
        radius.append(max(float(np.abs(np.linalg.eigvals(_loop_matrices(alpha[i], beta[i], lam[i], g[i],
                                                                         eta_phi[i], gm, dt)[1])).max())
                          for gm in gammas))
    return poles, radius


def tuned_params(robot, trajectory, timing, *, alpha=100.0, beta=100.0, error_bound: float = DEFAULT_ERROR_BOUND,
                 error_source: str = "", disturbance=None, disturbance_bound=None, friction=None,
                 friction_bound=None, max_rules: int = DEFAULT_MAX_RULES, measurement_lag: float = 0.0,
                 anti_windup: bool = False, anti_windup_source: str = "", **options) -> Tuning:
    """Derive the tuned preset of the adaptive fuzzy controller from plain values.

    Only the nominal model, the reference and BOUNDS of the uncertainty are
    read — the numbers a designer states as bounds, as the paper picks d0 and
    ρ — never the perturbed plant's parameters (random draws, payloads).
    Reading them from a scenario is :func:`afcontrol.scenario.design.scenario_tuning`.

    Args:
        robot: Nominal :class:`~afcontrol.model.RobotModel`.
        trajectory: The reference (n = robot.nv).
        timing: :class:`~afcontrol.simulation.Timing` (dt_control, duration).
        alpha, beta: PD gains of eq. (9), scalar, (n,) or diagonal (n, n) (default 100).
        error_bound: p, the relative bound of the parameter error (≥ 0); ``error_source`` says where it came from.
        disturbance: τ_d(t) as an object with ``sample(times) -> (K, n)`` N·m, or None.
        disturbance_bound: Instead, |M0⁻¹τ_d| per joint, rad/s² (scalar or (n,)).
        friction: τ_f(q̇) as an object with ``torque(v) -> (n,)`` N·m, or None.
        friction_bound: Instead, |τ_f| per joint, N·m (scalar or (n,)).
        max_rules: Largest rule base accepted (:class:`~afcontrol.fuzzy.RuleBase`).
        measurement_lag: τ_m >= 0, s: how late the controller sees the state and acts (sensing delay,
            difference velocity, filter, actuator lag; step 2); 0: the exact state, applied at once.
        **options: Overrides of :data:`DEFAULTS` (levels, margin, range_margin, adapt_ratio,
            loop_rate, surface_rate, lambda_ratio, samples) and ``layout`` ("full", "per_joint" or
            "coupled"; default full for n <= 2): the settings are derived for that layout (Φ_i sums
            ‖F_g‖² over the groups feeding output i).
        anti_windup: True: adapt only inside the boundary layer (step 6, ``adapt_zone = "layer"``);
            ``anti_windup_source`` says why it is on or off.

    Returns:
        A :class:`Tuning`.

    Raises:
        ConfigError: Unknown option, or α, β that are not positive diagonal gains.
    """
    o, layout = _checked_options(options)
    for what, signal, bound in (("disturbance", disturbance, disturbance_bound), ("friction", friction, friction_bound)):
        if signal is not None and bound is not None:
            raise ConfigError(f"tuned_params: give {what} or {what}_bound, not both")
    n = robot.nv
    dt = float(timing.dt_control)
    alpha = _per_joint(alpha, n, "alpha")
    beta = _per_joint(beta, n, "beta")
    layout = layout or ("full" if n <= 2 else "per_joint")
    levels = int(o["levels"])
    p = _checked_error_bound(error_bound)

    lam = surface_rate(alpha, beta, p, dt, o["surface_rate"], o["lambda_ratio"])
    ref = _Reference(trajectory, float(timing.duration), int(o["samples"]))
    f_max, d_max, fd_max = uncertainty_bounds(robot, ref, p, disturbance, disturbance_bound, friction, friction_bound)
    if not isinstance(anti_windup, bool):
        raise ConfigError(f"tuned preset: anti_windup must be true or false, got {anti_windup!r}")
    if not (isinstance(measurement_lag, (int, float)) and math.isfinite(measurement_lag) and measurement_lag >= 0):
        raise ConfigError(f"tuned_params: measurement_lag must be a time >= 0 s, got {measurement_lag!r}")
    k_sl, K, g = switching_gains(fd_max, alpha, lam, dt, o["margin"], o["loop_rate"], float(measurement_lag), p)
    q_sets, wrapped, qd_sets, qdd_sets = universes(robot, ref, o["range_margin"], levels)
    phi, rules1, rules2 = basis_power(n, layout, q_sets, qd_sets, qdd_sets, ref, max_rules)
    phi_mean = phi.mean(axis=0)
    omega, eta, c, eta_phi = adaptation_gains(phi_mean, alpha, lam, o["adapt_ratio"])
    Q = np.zeros((2 * n, 2 * n))
    Q[:n, :n] = np.diag(2.0 * c * lam * beta)
    Q[n:, n:] = np.diag(2.0 * c * (alpha - lam))
    mu = c * k_sl / g
    poles, radius = loop_check(alpha, beta, lam, g, eta_phi, p, dt)

    params = {"alpha": alpha.tolist(), "beta": beta.tolist(), "Q": Q, "sigma1": 0.0, "sigma2": 0.0,
              "d0": float(d_max.max()), "k_sl": k_sl, "eta1": eta, "eta2": eta, "layout": layout,
              "q_sets": q_sets, "qd_sets": qd_sets, "qdd_sets": qdd_sets, "switching": "sat", "mu": mu,
              "qdd_source": "reference", "qd_source": "reference"}
    if anti_windup:
        params["adapt_zone"] = "layer"
    if max_rules != DEFAULT_MAX_RULES:
        params["max_rules"] = max_rules

    def universe(sets):
        return [[float(s.centres[0]), float(s.centres[-1]), float(s.widths[0])] for s in sets]

    numbers = {
        "alpha": alpha.tolist(), "beta": beta.tolist(), "dt": dt, "error_bound_p": p,
        "lambda": lam.tolist(), "c": c.tolist(), "Q_diag": np.diag(Q).tolist(),
        "max_abs_f_estimate": f_max.tolist(), "max_abs_d_estimate": d_max.tolist(),
        "max_abs_f_plus_d_estimate": fd_max.tolist(), "k_sl": k_sl.tolist(),
        "delta_damping_K": float(K), "boundary_gain_g": g.tolist(), "mu": mu.tolist(),
        "layout": layout, "levels": levels, "rules": [rules1.n_active_rules, rules2.n_active_rules],
        "q_universe": universe(q_sets), "q_input_ignored": wrapped, "qd_universe": universe(qd_sets),
        "qdd_universe": universe(qdd_sets),
        "phi_mean": phi_mean.tolist(), "phi_range": [float(phi.min()), float(phi.max())],
        "omega": omega.tolist(), "eta": eta, "eta_phi": eta_phi.tolist(),
        "eta_phi_lambda": (eta_phi * lam).tolist(),
        "loop_poles": poles, "discrete_spectral_radius": radius,
    }
    reasons = _reasons(o, error_source or f"error_bound = {p:g}")
    if anti_windup:  # (off: eq. 37 everywhere, as without it; nothing to list)
        numbers["anti_windup"] = True
        reasons["anti_windup"] = ((anti_windup_source + ": " if anti_windup_source else "")
                                  + "theta adapts only inside the boundary layer |delta_i| <= mu_i (step 6)")
    if measurement_lag > 0:
        numbers["measurement_lag"] = float(measurement_lag)
        reasons["measurement_lag"] = ("sensing delay + the difference velocity's lag T/2 + aT/(1 - a), "
                                       "a = exp(-2 pi f_c T) + the actuator's time constant, s")
        reasons["delta_damping_K"] = (f"min({o['loop_rate']:g}/dt, 2 (1 - min(p, 1/2)) {o['loop_rate']:g}/(dt + 2 "
                                      f"measurement_lag)): damping of the delta loop inside the boundary layer, its "
                                      f"lag dt/2 + measurement_lag, phase gamma K lag <= {o['loop_rate']:g} for plant "
                                      f"gains gamma <= 1/(1 - min(p, 1/2)), 1/s")
    return Tuning(params=params, numbers=numbers, reasons=reasons)


def _reasons(o: dict, p_source: str) -> dict:
    rm = o["range_margin"]
    return {
        "alpha": "scenario's controller.params.alpha (default 100), per joint",
        "beta": "scenario's controller.params.beta (default 100), per joint",
        "dt": "control period, s",
        "error_bound_p": p_source,
        "lambda": f"fast root of s^2 + alpha s + beta (alpha/2 if complex), at most {o['surface_rate']:g}/dt and "
                  f"{o['lambda_ratio']:g} alpha/(1 + p); delta_i = c_i (de_i + lambda_i e_i), 1/s",
        "c": "scale of delta: c_i = omega_i^2 / (eta phi_i), so that one eta gives every joint "
             "eta c_i phi_i = omega_i^2",
        "Q_diag": "Q = blockdiag(2 c lambda beta, 2 c (alpha - lambda)) (eq. 12), positive definite iff "
                  "0 < lambda < alpha; then P21 = c lambda, P22 = c",
        "max_abs_f_estimate": "max over the reference of |p (qdd_d + M0^-1 h0) + M0^-1 tau_f / (1 - p)|, rad/s^2",
        "max_abs_d_estimate": "max over the reference of |M0^-1 tau_d(t)| (eq. 7), rad/s^2",
        "max_abs_f_plus_d_estimate": "max of |f + d| with the estimates above, rad/s^2",
        "k_sl": f"{o['margin']:g} x max |f + d|: the sliding condition of eqs. (42)-(45) with theta = 0, rad/s^2",
        "delta_damping_K": f"{o['loop_rate']:g}/dt: damping of the delta loop inside the boundary layer, 1/s",
        "boundary_gain_g": "K - (alpha - lambda): the damping u_sl = -(k/mu) delta adds inside the layer, 1/s",
        "mu": "c k_sl / g, boundary layer of sat(delta/mu), in units of delta",
        "layout": "the layout asked for (controller.params.layout), else full grid for n <= 2, per-joint groups "
                  "beyond",
        "levels": "Gaussian sets per input, widths = centre spacing",
        "rules": "rules of F1 and F2",
        "q_universe": f"[first centre, last centre, width] over q_d's range +-{rm:g} span, within joint limits, rad",
        "q_input_ignored": "continuous joints whose wrapped angle crosses +-pi along the reference (one set on q)",
        "qd_universe": "same for dq_d (0 included), within velocity limits, rad/s",
        "qdd_universe": "same for ddq_d (F2's second input is ddq_d), rad/s^2",
        "phi_mean": "mean along the reference of ||F1||^2 + ||F2||^2 per output",
        "phi_range": "its smallest and largest sampled value",
        "omega": f"{o['adapt_ratio']:g} alpha, at most lambda: rate of the adaptation's integral action, 1/s",
        "eta": "eta1 = eta2 = max_i omega_i^2 / phi_i",
        "eta_phi": "eta c phi = omega^2: integral gain of f-hat on (de + lambda e), 1/s^2",
        "eta_phi_lambda": "omega^2 lambda: a slow unlearned f of frequency nu leaves e ~ nu |f| / this, 1/s^3",
        "loop_poles": "real parts of the poles of the linearized (e, de, f-hat) loop inside the layer, 1/s",
        "discrete_spectral_radius": "of its zero-order-hold discretization at dt, worst of plant gains "
                                    "1/(1+p), 1, 1/(1-p) (< 1: stable)",
    }


# ------------------------------------------------------------------------------------ has θ learned f?


class ThetaSnapshot:
    """Simulator callback that copies θ1, θ2 of an adaptive fuzzy controller at the time t0.

    Use as ``simulate(..., callback=snap, callback_every=1)``. The simulator
    calls it after the controller's step at t_k, which has already integrated
    the weights to θ(t_{k+1}); the copy is taken at the step with
    t_k + Δt = t0, so :attr:`theta1`, :attr:`theta2` are θ(t0), the weights
    the controller uses at t0.

    Attributes:
        t0: Snapshot time, s (> 0, a multiple of the control period).
        theta1, theta2: Copies of the weights, None until taken.
    """

    def __init__(self, controller, t0: float):
        self.controller = controller
        self.t0 = float(t0)
        self.theta1 = None
        self.theta2 = None

    def __call__(self, t, q, q_d) -> None:
        if self.theta1 is None and t + 1.5 * self.controller.dt > self.t0:
            self.theta1 = self.controller.theta1.copy()
            self.theta2 = self.controller.theta2.copy()


def frozen_estimate(result, controller, theta1, theta2, rows=None) -> np.ndarray:
    """f̂ of fixed weights along a logged trajectory: θ1ᵀ F1(q, q̇) + θ2ᵀ F2(q, x2) (eqs. 20–21).

    F1, F2 are the controller's rule bases; x2, F2's acceleration input, is
    the logged q̈_d for ``qdd_source = "reference"``, or the backward
    difference of the logged velocity for ``"backward_difference"`` (which
    needs ``log_every = 1``; zero at the first row, as in the controller).

    Args:
        result: A :class:`~afcontrol.simulation.Result` (q in joint coordinates).
        controller: The :class:`~afcontrol.controllers.AdaptiveFuzzyController`
            that ran it (its ``rules1``, ``rules2``, ``qdd_source``, ``dt``).
        theta1, theta2: Weights of shapes ``rules1.theta_shape``, ``rules2.theta_shape``.
        rows: Optional boolean mask or index array of the rows to evaluate.

    Returns:
        f̂, (K', n) for the K' selected rows, rad/s².
    """
    q = np.asarray(result.q, dtype=float)
    v = np.asarray(result.v, dtype=float)
    vel = np.asarray(result.v_d, dtype=float) if getattr(controller, "qd_source", "measured") == "reference" else v
    if controller.qdd_source == "reference":
        acc = np.asarray(result.a_d, dtype=float)
    else:
        log_every = int(((result.metadata or {}).get("timing") or {}).get("log_every", 1))
        if log_every != 1:
            raise ConfigError("frozen_estimate: qdd_source = 'backward_difference' needs a result logged at every "
                              f"control step (log_every = 1), got log_every = {log_every}")
        acc = np.vstack([np.zeros((1, v.shape[1])), np.diff(v, axis=0) / controller.dt])
    idx = np.arange(q.shape[0]) if rows is None else np.arange(q.shape[0])[rows]
    r1, r2 = controller.rules1, controller.rules2
    F1, F2 = r1.zeros_basis(), r2.zeros_basis()
    s1, s2 = r1.make_scratch(), r2.make_scratch()
    out = np.zeros((idx.size, q.shape[1]))
    for j, k in enumerate(idx):
        r1.basis_into(np.concatenate([q[k], vel[k]]), F1, s1)
        r2.basis_into(np.concatenate([q[k], acc[k]]), F2, s2)
        out[j] = r1.estimate(theta1, F1) + r2.estimate(theta2, F2)
    return out


def frozen_theta_r2(result, controller, theta1, theta2, window) -> np.ndarray:
    """R² of the frozen-weight estimate against the true f over a window [t0, t1].

    Reading: θ has *learned* f (rather than chased it) if the weights frozen
    at the window start, θ(t0), still reproduce f over the window:
    f̂_frozen(t) = θ(t0)ᵀ F(x(t)) is evaluated along the same logged
    trajectory x(t) of the adapting run (:func:`frozen_estimate`), and
    compared with the logged true f (eq. 6) by :func:`afcontrol.metrics.r2_score`.
    A fast adaptation can make the adapting f̂ follow f by chasing it (the
    adapting R² of ``Metrics.r2_window``); only a learned θ keeps the
    frozen R² near 1.

    Args:
        result: The adapting run.
        controller: Its controller.
        theta1, theta2: θ(t0), e.g. from :class:`ThetaSnapshot`.
        window: (t0, t1), s.

    Returns:
        R² per joint, (n,).

    Raises:
        ConfigError: The window holds no logged row.
    """
    from afcontrol.metrics import r2_score

    t = np.asarray(result.t, dtype=float)
    t0, t1 = (float(x) for x in window)
    mask = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    if not mask.any():
        raise ConfigError(f"frozen_theta_r2: window ({t0:g}, {t1:g}) s holds no logged row")
    fhat = frozen_estimate(result, controller, theta1, theta2, rows=mask)
    return r2_score(np.asarray(result.f, dtype=float)[mask], fhat)
