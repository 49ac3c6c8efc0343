"""The adaptive fuzzy sliding-mode controller of the paper (section 3).

    τ = h0(q, q̇) + M0(q) u                                    (4)
    u = u_al + u_sl                                            (15)
    u_al = −f̂ + q̈_d − α ė − β e                                (13)
    f̂ = θ1ᵀ F1(q, q̇) + θ2ᵀ F2(q, q̈)                            (20)–(21)
    u_sl = −k_sl sgn(δ),  k_sl = σ1 + σ2 + d0                   (31), (33)
    δ = [P21 P22] S,  S = [e; ė],  P A + Aᵀ P = −Q              (31)–(32), (12)
    θ̇1 = η1 F1 δᵀ,  θ̇2 = η2 F2 δᵀ                              (37)

Reading choices (see the README): the paper prints F2(q, q̇) in eqs. (36)–(37)
where F2(q, q̈) is meant; q̈ is not measured, so F2's second input is q̈_d
(``qdd_source="reference"``, the default) or the backward difference of the
measured velocity (``"backward_difference"``: the previous step's
acceleration, zero at the first step). F1's velocity input is the measured
q̇ (``qd_source="measured"``, the paper and the default) or q̇_d
(``"reference"``, used by the tuned preset, see
:mod:`afcontrol.controllers.tuning`). The adaptation law is integrated by
explicit Euler over the control period: the torque at t_k uses θ(t_k), then
θ(t_{k+1}) = θ(t_k) + η Δt F δᵀ.

The whole step except the RNEA call is one numba kernel over a packed
workspace (see :mod:`afcontrol.controllers.workspace`). F1 and F2 take the
same q with the same sets, so the kernel computes those normalized
memberships once; each basis is then an outer product of Kronecker factors
(:func:`afcontrol.fuzzy.kernels.outer_basis_into`).
"""

from __future__ import annotations

import numba
import numpy as np
import pinocchio as pin

from afcontrol.controllers.base import Controller, DiagLayout
from afcontrol.controllers.gains import error_gains, positive_scalar
from afcontrol.controllers.tuning import tuned_params
from afcontrol.controllers.kernels import (_DIAG, _DRIVE, COMMON, drive_rows, filtered_error, pack,
                                           pd_acceleration, slots)
from afcontrol.controllers.workspace import f1, f2, f3, header, i1, i2
from afcontrol.errors import GainError, SimulationError
from afcontrol.fuzzy import GaussianSets, RuleBase
from afcontrol.fuzzy.kernels import estimate_adapt_t_into, normalized_into, outer_basis_into, outer_work_size

SWITCHING = {"sign": 0, "sat": 1, "tanh": 2}
QDD_SOURCES = {"reference": 0, "backward_difference": 1}
QD_SOURCES = {"measured": 0, "reference": 1}
ADAPT_ZONES = {"all": 0, "layer": 1}

#: The diagnostics, declared once: their offsets in diag (and in the kernel) derive from this.
AFC_DIAG = DiagLayout(("e", "de", "delta", "fhat1", "fhat2", "fhat", "u_al", "u_sl", "u"),
                      ("theta1_norm", "theta2_norm"))
#: The workspace's pieces, in order (float, then int); the kernel's slots derive from them.
AFC_FLOATS = COMMON + ("alpha", "beta", "P21", "P22", "k_sl", "mu", "v_prev", "scal", "c1", "iw1", "c2", "iw2",
                       "x1", "x2", "mu1", "mu2", "F1", "F2", "theta1", "theta2", "work", "delta_a")
AFC_INTS = ("nl1", "gi1", "go1", "nl2", "gi2", "go2", "flags", "share_q")
_S = slots(AFC_FLOATS + AFC_INTS)
(_ALPHA, _BETA, _P21, _P22, _KSL, _MU, _VPREV, _SCAL, _C1, _IW1, _C2, _IW2, _X1, _X2, _MU1, _MU2, _F1, _F2, _TH1,
 _TH2, _WORK, _DELTA_A) = (_S[k] for k in AFC_FLOATS[len(COMMON):])
_NL1, _GI1, _GO1, _NL2, _GI2, _GO2, _FLAGS, _SHARE_Q = (_S[k] for k in AFC_INTS)
_E, _DE, _DELTA, _FH1, _FH2, _FH, _UAL, _USL, _U = (AFC_DIAG.offset(k)[0] for k in AFC_DIAG.vectors)
_TH1N, _TH2N = (AFC_DIAG.offset(k) for k in AFC_DIAG.scalars)


@numba.njit(cache=True)
def afc_step(qc, qdc, v, vd, ad, ws):
    """One control step on the packed workspace ws.

    Writes diag = [e, ė, δ, f̂1, f̂2, f̂, u_al, u_sl, u, ‖θ1‖, ‖θ2‖] (:data:`AFC_DIAG`, a piece of ws) and
    the drive u, and updates θ1, θ2. The single run and the batch's compiled step both call it.
    """
    n = qc.shape[0]
    iws = header(ws)
    diag = f1(ws, iws, _DIAG)
    e = diag[_E * n:_E * n + n]
    de = diag[_DE * n:_DE * n + n]
    delta = diag[_DELTA * n:_DELTA * n + n]
    fh1 = diag[_FH1 * n:_FH1 * n + n]
    fh2 = diag[_FH2 * n:_FH2 * n + n]
    fh = diag[_FH * n:_FH * n + n]
    ual = diag[_UAL * n:_UAL * n + n]
    usl = diag[_USL * n:_USL * n + n]
    u = diag[_U * n:_U * n + n]
    drive = f2(ws, iws, _DRIVE)
    alpha = f2(ws, iws, _ALPHA)
    beta = f2(ws, iws, _BETA)
    ksl = f1(ws, iws, _KSL)
    mu = f1(ws, iws, _MU)
    vprev = f1(ws, iws, _VPREV)
    scal = f1(ws, iws, _SCAL)  # [gain1, gain2, dt]
    flags = i1(iws, _FLAGS)  # [switching, qdd source, adapt, first step, qd source, adapt zone]
    x1 = f1(ws, iws, _X1)
    x2 = f1(ws, iws, _X2)
    F1 = f2(ws, iws, _F1)
    F2 = f2(ws, iws, _F2)
    th1 = f3(ws, iws, _TH1)
    th2 = f3(ws, iws, _TH2)
    go1 = i2(iws, _GO1)
    go2 = i2(iws, _GO2)

    pd_acceleration(qc, qdc, v, vd, ad, alpha, beta, e, de, ual)
    filtered_error(f2(ws, iws, _P21), f2(ws, iws, _P22), e, de, delta)
    for i in range(n):
        x1[i] = qc[i]
        x1[n + i] = v[i] if flags[4] == 0 else vd[i]
        x2[i] = qc[i]
        if flags[1] == 0:
            x2[n + i] = ad[i]
        elif flags[3] == 1:
            x2[n + i] = 0.0
        else:
            x2[n + i] = (v[i] - vprev[i]) / scal[2]
        vprev[i] = v[i]
    flags[3] = 0
    # normalized memberships (eq. 47); F1 and F2 see the same q: with the same q sets, computed once
    c1, iw1, nl1, mu1 = f2(ws, iws, _C1), f2(ws, iws, _IW1), i1(iws, _NL1), f2(ws, iws, _MU1)
    c2, iw2, nl2, mu2 = f2(ws, iws, _C2), f2(ws, iws, _IW2), i1(iws, _NL2), f2(ws, iws, _MU2)
    normalized_into(x1, c1, iw1, nl1, mu1)
    if i1(iws, _SHARE_Q)[0] == 1:
        normalized_into(x2[n:], c2[n:], iw2[n:], nl2[n:], mu2[n:])
        for j in range(n):
            for l in range(mu1.shape[1]):
                mu2[j, l] = mu1[j, l]
    else:
        normalized_into(x2, c2, iw2, nl2, mu2)
    # the bases of eq. (17), a Kronecker product of the memberships
    work = f1(ws, iws, _WORK)
    outer_basis_into(mu1, i2(iws, _GI1), work, F1)
    outer_basis_into(mu2, i2(iws, _GI2), work, F2)
    g1 = scal[0] if flags[2] == 1 else 0.0
    g2 = scal[1] if flags[2] == 1 else 0.0
    da = delta
    if flags[5] == 1:  # adapt_zone "layer": θ̇ = η F δ_aᵀ, δ_a,i = δ_i inside the layer |δ_i| <= μ_i, else 0
        da = f1(ws, iws, _DELTA_A)
        for i in range(n):
            da[i] = delta[i] if -mu[i] <= delta[i] <= mu[i] else 0.0
    # f̂ with θ(t_k), then θ(t_{k+1}) = θ(t_k) + η Δt F δᵀ (eq. 37, explicit Euler), in one pass
    diag[_TH1N[0] * n + _TH1N[1]] = estimate_adapt_t_into(th1, F1, go1, da, g1, fh1)
    diag[_TH2N[0] * n + _TH2N[1]] = estimate_adapt_t_into(th2, F2, go2, da, g2, fh2)
    sw = flags[0]
    for i in range(n):
        fh[i] = fh1[i] + fh2[i]
        ual[i] -= fh[i]
        d = delta[i]
        if sw == 0:
            s = 1.0 if d > 0.0 else (-1.0 if d < 0.0 else 0.0)
        elif sw == 1:
            s = d / mu[i]
            if s > 1.0:
                s = 1.0
            elif s < -1.0:
                s = -1.0
        else:
            s = np.tanh(d / mu[i])
        usl[i] = -ksl[i] * s
        u[i] = ual[i] + usl[i]
        drive[0, i] = u[i]


def _sets(value, n: int, role: str, who: str) -> list[GaussianSets]:
    """n GaussianSets for one half of an estimator's input from: None (paper), a GaussianSets, or a list."""
    if value is None:
        return [GaussianSets.paper()] * n
    if isinstance(value, GaussianSets):
        return [value] * n
    value = list(value)
    if len(value) != n or not all(isinstance(s, GaussianSets) for s in value):
        raise GainError(f"{who}: {role} sets must be one GaussianSets or a list of {n}, got {len(value)} items")
    return value


class AdaptiveFuzzyController(Controller):
    """Adaptive fuzzy sliding-mode control (paper section 3, Theorem 4).

    Args:
        robot: Nominal model (n = robot.nv joints).
        dt: Control period Δt (s).
        alpha, beta: Positive definite gains (scalar, (n,) or (n, n)); paper: 100.
        Q: Positive definite (2n, 2n) weight of eq. (12) (scalar = s·I); paper: I.
        sigma1, sigma2: Bounds of the approximation errors (eq. 23); paper: 1.
        d0: Disturbance bound (eq. 7); paper: 0.5.
        k_sl: Switching gain override, scalar or (n,); default σ1 + σ2 + d0 (eq. 33).
        eta1, eta2: Adaptation rates of eq. (37); paper: 0.1.
        layout: "full" (the paper's grid), "per_joint", "coupled" (per-joint groups plus pairs
            with the other joints' q and q̇ or q̈: n(2n − 1) groups, see
            :func:`afcontrol.fuzzy.rulebase.layout_groups`), or "auto" (full for n <= 2, else per_joint).
        q_sets, qd_sets, qdd_sets: Membership sets of the q, q̇, q̈ inputs
            (one GaussianSets for all joints or a list of n); default: the
            paper's five sets, centres ±π/6, ±π/12, 0, width π/24 (eq. 47).
        switching: "sign" (eq. 34), "sat" (eq. 48) or "tanh".
        mu: Boundary layer of sat/tanh in units of δ, scalar or (n,).
        qdd_source: "reference" (q̈_d) or "backward_difference".
        qd_source: F1's velocity input: "measured" (q̇, the paper's F1(q, q̇), default)
            or "reference" (q̇_d: no fast loop through f̂ when the learned f is steep in q̇).
        adapt: False freezes θ (then the controller is computed torque plus the switching term).
        adapt_zone: Where θ adapts: "all" (eq. 37 everywhere, the paper) or "layer": joint i's
            outputs adapt only while |δ_i| <= μ_i (inside the boundary layer), else θ̇ = 0 there —
            a conditional-integration anti-windup: outside the layer (a start-up error, a torque
            at its limit) the switching term alone drives δ into the layer, and the integral
            action learns nothing from a transient (see :mod:`afcontrol.controllers.tuning`).
        max_rules: Largest full grid accepted.

    Attributes:
        theta1, theta2: Fuzzy weights, views of shape (G, R, m) into the
            workspace (stored transposed, (G, m, R), so that each output's
            weights are contiguous for the kernel; the views are therefore
            not C-contiguous); changed only by :meth:`compute` and :meth:`reset`.
        P: Lyapunov solution (2n, 2n); P21, P22 its lower blocks.
        rules1, rules2: The two :class:`~afcontrol.fuzzy.RuleBase` layouts.
    """

    name = "adaptive_fuzzy"
    DIAG = AFC_DIAG
    law = staticmethod(afc_step)
    tune = staticmethod(tuned_params)  # the tuned preset
    # read by the tuned preset only: the adaptation's rate ω = adapt_ratio · α; adapt only inside the layer
    tuning_keys = ("adapt_ratio", "anti_windup")

    def __init__(self, robot, dt: float, alpha=100.0, beta=100.0, Q=1.0, sigma1=1.0, sigma2=1.0, d0=0.5,
                 k_sl=None, eta1=0.1, eta2=0.1, layout="auto", q_sets=None, qd_sets=None, qdd_sets=None,
                 switching="sign", mu=None, qdd_source="reference", adapt=True, max_rules=20_000,
                 qd_source="measured", adapt_zone="all"):
        super().__init__(robot, dt)
        who = type(self).__name__
        n = self.n
        self.alpha, self.beta, self.A, self.P, self.Q = error_gains(alpha, beta, Q, n, who=who)
        self.sigma1 = positive_scalar(sigma1, "sigma1", who=who, allow_zero=True)
        self.sigma2 = positive_scalar(sigma2, "sigma2", who=who, allow_zero=True)
        self.d0 = positive_scalar(d0, "d0", who=who, allow_zero=True)
        self.eta1 = positive_scalar(eta1, "eta1", who=who, allow_zero=True)
        self.eta2 = positive_scalar(eta2, "eta2", who=who, allow_zero=True)
        if k_sl is None:
            ksl = np.full(n, self.sigma1 + self.sigma2 + self.d0)
        else:
            ksl = np.broadcast_to(np.asarray(k_sl, dtype=float), (n,)).copy() if np.ndim(k_sl) == 0 \
                else np.asarray(k_sl, dtype=float)
            if ksl.shape != (n,) or not np.all(np.isfinite(ksl)) or np.any(ksl < 0):
                raise GainError(f"{who}: k_sl must be a finite number >= 0 or a list of {n} of them, got {k_sl!r}")
        self.k_sl = ksl
        if switching not in SWITCHING:
            raise GainError(f"{who}: switching must be one of {', '.join(map(repr, SWITCHING))}, got {switching!r}")
        self.switching = switching
        if switching == "sign":
            if mu is not None:
                raise GainError(f"{who}: mu is the boundary layer of 'sat' and 'tanh'; switching='sign' takes none")
            mu_v = np.ones(n)
        else:
            if mu is None:
                raise GainError(f"{who}: switching={switching!r} needs mu, the boundary layer in units of delta")
            mu_v = np.broadcast_to(np.asarray(mu, dtype=float), (n,)).copy() if np.ndim(mu) == 0 \
                else np.asarray(mu, dtype=float)
            if mu_v.shape != (n,) or not np.all(np.isfinite(mu_v)) or np.any(mu_v <= 0):
                raise GainError(f"{who}: mu must be a positive finite number or a list of {n}, got {mu!r}")
        self.mu = None if switching == "sign" else mu_v
        if qdd_source not in QDD_SOURCES:
            raise GainError(f"{who}: qdd_source must be one of {', '.join(map(repr, QDD_SOURCES))}, "
                            f"got {qdd_source!r}")
        self.qdd_source = qdd_source
        if qd_source not in QD_SOURCES:
            raise GainError(f"{who}: qd_source must be one of {', '.join(map(repr, QD_SOURCES))}, "
                            f"got {qd_source!r}")
        self.qd_source = qd_source
        if adapt_zone not in ADAPT_ZONES:
            raise GainError(f"{who}: adapt_zone must be one of {', '.join(map(repr, ADAPT_ZONES))}, "
                            f"got {adapt_zone!r}")
        if adapt_zone == "layer" and switching == "sign":
            raise GainError(f"{who}: adapt_zone='layer' adapts inside the boundary layer mu of 'sat' or 'tanh'; "
                            f"switching='sign' has none")
        self.adapt_zone = adapt_zone
        self.adapt = bool(adapt)
        if layout == "auto":
            layout = "full" if n <= 2 else "per_joint"
        qs = _sets(q_sets, n, "q", who)
        self.rules1 = RuleBase(n, layout, qs + _sets(qd_sets, n, "qd", who), max_rules=max_rules)
        self.rules2 = RuleBase(n, layout, qs + _sets(qdd_sets, n, "qdd", who), max_rules=max_rules)
        self.layout = layout
        self.P21 = self.P[n:, :n].copy()
        self.P22 = self.P[n:, n:].copy()

        self._set_layout()
        floats = {"diag": self.diag, "drive": drive_rows(n), "alpha": self.alpha, "beta": self.beta,
                  "P21": self.P21, "P22": self.P22, "k_sl": self.k_sl, "mu": mu_v, "v_prev": np.zeros(n),
                  "scal": [self.eta1 * self.dt, self.eta2 * self.dt, self.dt],
                  "c1": self.rules1.centres, "iw1": self.rules1.inv_widths,
                  "c2": self.rules2.centres, "iw2": self.rules2.inv_widths,
                  "x1": np.zeros(2 * n), "x2": np.zeros(2 * n),
                  "mu1": self.rules1.make_scratch(), "mu2": self.rules2.make_scratch(),
                  "F1": self.rules1.zeros_basis(), "F2": self.rules2.zeros_basis(),
                  # stored transposed, (G, m, R): each output's weights contiguous (estimate_adapt_t_into)
                  "theta1": self.rules1.zeros_theta().transpose(0, 2, 1),
                  "theta2": self.rules2.zeros_theta().transpose(0, 2, 1),
                  "work": np.zeros(max(outer_work_size(r.max_levels, r.inputs_per_group)
                                       for r in (self.rules1, self.rules2))), "delta_a": np.zeros(n)}
        ints = {"nl1": self.rules1.nlev, "gi1": self.rules1.group_inputs, "go1": self.rules1.group_outputs,
                "nl2": self.rules2.nlev, "gi2": self.rules2.group_inputs, "go2": self.rules2.group_outputs,
                "flags": [SWITCHING[switching], QDD_SOURCES[qdd_source], int(self.adapt), 1,
                          QD_SOURCES[qd_source], ADAPT_ZONES[adapt_zone]],
                "share_q": [int(self._same_q_sets())]}
        self._w = w = pack(AFC_FLOATS, floats, AFC_INTS, ints)
        self._ws = w.ws  # the kernel's only buffer argument
        self.theta1 = w.view("theta1").transpose(0, 2, 1)  # (G, R, m) views of the (G, m, R) storage
        self.theta2 = w.view("theta2").transpose(0, 2, 1)
        self.F1 = w.view("F1")
        self.F2 = w.view("F2")
        self._flags = w.view("flags")
        self.diag = w.view("diag")  # written by the kernel in place
        self._u = w.view("drive")[0]
        self._model = robot.model
        self._vs = robot.is_vector_space

    def _same_q_sets(self) -> bool:
        """Whether F1 and F2 use the same sets on their q half (then the kernel computes those memberships once)."""
        n, r1, r2 = self.n, self.rules1, self.rules2
        return (r1.max_levels == r2.max_levels and np.array_equal(r1.nlev[:n], r2.nlev[:n])
                and np.array_equal(r1.centres[:n], r2.centres[:n])
                and np.array_equal(r1.inv_widths[:n], r2.inv_widths[:n]))

    @classmethod
    def check_batch(cls, controllers) -> None:
        """Members of one batch need the same rule-base structure (layout, level counts)."""
        cs = list(controllers)
        c0 = cs[0]
        for b, c in enumerate(cs):
            for rb, rb0, which in ((c.rules1, c0.rules1, "F1"), (c.rules2, c0.rules2, "F2")):
                same = (rb.centres.shape == rb0.centres.shape and np.array_equal(rb.nlev, rb0.nlev)
                        and np.array_equal(rb.group_inputs, rb0.group_inputs)
                        and np.array_equal(rb.group_outputs, rb0.group_outputs))
                if not same:
                    raise SimulationError(
                        f"batched adaptive fuzzy controllers need the same rule-base structure; member {b} "
                        f"has {which} layout {rb.layout!r} with levels {rb.nlev.tolist()}, member 0 has "
                        f"{rb0.layout!r} with {rb0.nlev.tolist()}")

    def reset(self) -> None:
        """θ(0) = 0 (the paper), no previous velocity."""
        self.theta1[...] = 0.0
        self.theta2[...] = 0.0
        self._w.view("v_prev")[:] = 0.0
        self._flags[3] = 1
        self.diag[:] = 0.0

    def compute(self, t, q, v, q_d, v_d, a_d):
        if self._vs:  # joint coordinates are q itself
            afc_step(q, q_d, v, v_d, a_d, self._ws)
        else:
            qc, qdc = self._coords(q, q_d)
            afc_step(qc, qdc, v, v_d, a_d, self._ws)
        tau = self.tau = pin.rnea(self._model, self._data, q, v, self._u)  # τ = h0 + M0 u, the one RNEA
        return tau

    def params(self) -> dict:
        return {"alpha": self.alpha.tolist(), "beta": self.beta.tolist(), "Q": self.Q.tolist(),
                "sigma1": self.sigma1, "sigma2": self.sigma2, "d0": self.d0, "k_sl": self.k_sl.tolist(),
                "eta1": self.eta1, "eta2": self.eta2, "layout": self.layout, "switching": self.switching,
                "mu": None if self.mu is None else self.mu.tolist(), "qdd_source": self.qdd_source,
                "qd_source": self.qd_source, "adapt": self.adapt, "adapt_zone": self.adapt_zone}

    def __repr__(self) -> str:
        return (f"AdaptiveFuzzyController(n={self.n}, layout={self.layout!r}, rules={self.rules1.n_active_rules}"
                f"+{self.rules2.n_active_rules}, switching={self.switching!r}, eta=({self.eta1:g}, {self.eta2:g}), "
                f"k_sl=[{', '.join(f'{k:.4g}' for k in self.k_sl)}], qdd_source={self.qdd_source!r})")
