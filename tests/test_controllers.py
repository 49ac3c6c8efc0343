"""Controllers: the Lyapunov solve, the control laws written literally, the interface.

Mathematics checked: P solves P A + Aᵀ P = −Q (eq. 12) and is positive
definite (and equals the closed form per joint for diagonal gains);
δ = [P21 P22] S (eq. 31); computed torque is τ = h0 + M0 (q̈_d − αė − βe)
(eqs. 4, 8); the robust controller adds u = −BᵀPSρ²/(‖SᵀPB‖ρ + γ) with
B = [0; I] (section 4); the adaptive fuzzy controller implements
eqs. (13), (15), (20), (31), (33), (37) with an explicit-Euler weight update
θ ← θ + η Δt F δᵀ, and the switching functions sgn (34), sat (48), tanh.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from afcontrol.controllers import (REGISTRY, AdaptiveFuzzyController, ComputedTorque, Controller, PDGravity,
                                   RobustController, make_controller)
from afcontrol.controllers.gains import check_positive_definite, error_gains
from afcontrol.errors import ConfigError, GainError
from afcontrol.fuzzy import GaussianSets, kron_basis, literal_basis
from conftest import raises_exactly, random_state

DT = 0.001


def pd_accel(alpha, beta, q, v, qd, vd, ad):
    """q̈_d − α ė − β e (eq. 8) for a vector-space robot."""
    return ad - alpha @ (v - vd) - beta @ (q - qd)


def reference(robot, rng):
    """A reference (q_d, q̇_d, q̈_d) near the robot's reference pose."""
    qd, vd = random_state(robot, rng, spread=0.3)
    return qd, vd, rng.uniform(-3.0, 3.0, robot.nv)


def lyapunov_residual(P, A, Q):
    return np.abs(P @ A + A.T @ P + Q).max() / np.abs(Q).max()


# -- the Lyapunov equation (12) ---------------------------------------------------------------
@pytest.mark.parametrize("gain", [100.0, 500.0])
def test_P_solves_the_lyapunov_equation_paper_gains(two_link, gain):
    for cls in (AdaptiveFuzzyController, RobustController):
        c = cls(two_link, DT, alpha=gain, beta=gain)
        A = np.block([[np.zeros((2, 2)), np.eye(2)], [-gain * np.eye(2), -gain * np.eye(2)]])
        np.testing.assert_array_equal(c.A, A)
        assert lyapunov_residual(c.P, A, np.eye(4)) < 1e-10
        np.testing.assert_array_equal(c.P, c.P.T)
        assert np.linalg.eigvalsh(c.P)[0] > 0
        # closed form per joint for Q = I: P21 = 1/(2β), P22 = (1 + β)/(2αβ), P11 = α/(2β) + (1 + β)/(2α)
        a = b = gain
        np.testing.assert_allclose(np.diag(c.P21), 1 / (2 * b), rtol=1e-12)
        np.testing.assert_allclose(np.diag(c.P22), (1 + b) / (2 * a * b), rtol=1e-12)
        np.testing.assert_allclose(np.diag(c.P[:2, :2]), a / (2 * b) + (1 + b) / (2 * a), rtol=1e-12)
        np.testing.assert_allclose(c.Q, np.eye(4), atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 4), seed=st.integers(0, 2**32 - 1))
def test_P_solves_the_lyapunov_equation_random_gains(n, seed):
    rng = np.random.default_rng(seed)
    alpha = np.diag(rng.uniform(0.5, 800.0, n))
    beta = np.diag(rng.uniform(0.5, 800.0, n))
    G = rng.normal(size=(2 * n, 2 * n))
    Q = G @ G.T + 0.1 * np.eye(2 * n)
    a, b, A, P, Qm = error_gains(alpha, beta, Q, n, who="test")
    np.testing.assert_array_equal(Qm, Q)
    assert lyapunov_residual(P, A, Q) < 1e-10
    assert np.linalg.eigvalsh(P)[0] > 0
    # diagonal gains and Q = I decouple: per joint the 2x2 closed form
    _, _, A1, P1, _ = error_gains(alpha, beta, 1.0, n, who="test")
    ai, bi = np.diag(alpha), np.diag(beta)
    np.testing.assert_allclose(np.diag(P1[n:, :n]), 1 / (2 * bi), rtol=1e-9)
    np.testing.assert_allclose(np.diag(P1[n:, n:]), (1 + bi) / (2 * ai * bi), rtol=1e-9)
    np.testing.assert_allclose(P1[n:, :n] - np.diag(np.diag(P1[n:, :n])), 0.0, atol=1e-12 * np.abs(P1).max())


@pytest.mark.parametrize("cls", [AdaptiveFuzzyController, RobustController])
def test_delta_is_P21_e_plus_P22_de(robot, cls):
    rng = np.random.default_rng(1)
    c = cls(robot, DT, alpha=np.linspace(50, 150, robot.nv), beta=np.linspace(80, 120, robot.nv))
    n = robot.nv
    for _ in range(5):
        q, v = random_state(robot, rng)
        qd, vd, ad = reference(robot, rng)
        c.compute(0.0, q, v, qd, vd, ad)
        S = np.concatenate([q - qd, v - vd])
        d = c.diagnostics
        np.testing.assert_allclose(d["e"], q - qd, rtol=1e-15)
        np.testing.assert_allclose(d["de"], v - vd, rtol=1e-15)
        np.testing.assert_allclose(d["delta"], np.hstack([c.P[n:, :n], c.P[n:, n:]]) @ S, rtol=1e-12, atol=1e-15)


def test_delta_with_full_gain_matrices(two_link):
    """Coupled α, β and Q: P21 is not symmetric, so δ = P21 e + P22 ė (not P21ᵀ e) is tested for real."""
    alpha = np.array([[40.0, 15.0], [15.0, 30.0]])
    beta = np.array([[120.0, -30.0], [-30.0, 90.0]])
    Q = np.array([[2.0, 0.3, 0.1, 0.0], [0.3, 1.0, 0.0, 0.2], [0.1, 0.0, 1.5, -0.4], [0.0, 0.2, -0.4, 1.0]])
    for cls in (AdaptiveFuzzyController, RobustController):
        c = cls(two_link, DT, alpha=alpha, beta=beta, Q=Q)
        assert lyapunov_residual(c.P, c.A, Q) < 1e-10
        np.testing.assert_allclose(c.Q, Q, rtol=1e-10, atol=1e-12)
        assert np.abs(c.P21 - c.P21.T).max() > 1e-4
        q, v, qd, vd = np.array([0.1, -0.2]), np.array([0.3, 0.1]), np.array([0.0, 0.1]), np.array([-0.2, 0.4])
        c.compute(0.0, q, v, qd, vd, np.zeros(2))
        S = np.r_[q - qd, v - vd]
        np.testing.assert_allclose(c.diagnostics["delta"], (c.P @ S)[2:], rtol=1e-12, atol=1e-15)


# -- computed torque and the robust controller -------------------------------------------------
def test_computed_torque_is_h0_plus_M0_u(robot):
    rng = np.random.default_rng(2)
    n = robot.nv
    alpha = np.diag(rng.uniform(10, 50, n)) + 0.5 * np.eye(n, k=1)  # a full (non-symmetric) PD gain
    beta = np.diag(rng.uniform(50, 200, n))
    c = ComputedTorque(robot, DT, alpha=alpha, beta=beta)
    for _ in range(10):
        q, v = random_state(robot, rng)
        qd, vd, ad = reference(robot, rng)
        tau = c.compute(0.3, q, v, qd, vd, ad).copy()
        u = pd_accel(alpha, beta, q, v, qd, vd, ad)
        expected = robot.mass_matrix(q) @ u + robot.bias(q, v)
        np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())
        np.testing.assert_allclose(c.diagnostics["u"], u, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("rho, gamma", [(10.0, 0.001), (3.0, 0.5)])
def test_robust_controller_literal(robot, rho, gamma):
    rng = np.random.default_rng(3)
    n = robot.nv
    alpha, beta = np.diag(rng.uniform(50, 200, n)), np.diag(rng.uniform(50, 200, n))
    c = RobustController(robot, DT, alpha=alpha, beta=beta, rho=rho, gamma=gamma)
    P = c.P
    B = np.vstack([np.zeros((n, n)), np.eye(n)])
    for k in range(10):
        q, v = random_state(robot, rng)
        qd, vd, ad = reference(robot, rng)
        if k == 0:
            qd, vd = q.copy(), v.copy()  # S = 0: u = 0 (γ > 0 keeps it finite)
        tau = c.compute(0.0, q, v, qd, vd, ad).copy()
        S = np.concatenate([q - qd, v - vd])
        u = -(B.T @ P @ S) * rho ** 2 / (np.linalg.norm(S @ P @ B) * rho + gamma)
        expected = robot.bias(q, v) + robot.mass_matrix(q) @ (pd_accel(alpha, beta, q, v, qd, vd, ad) + u)
        np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())
        np.testing.assert_allclose(c.diagnostics["u_r"], u, rtol=1e-10, atol=1e-14)
        if k == 0:
            np.testing.assert_array_equal(c.diagnostics["u_r"], np.zeros(n))


# -- the adaptive fuzzy controller -------------------------------------------------------------
IN_UNIVERSE = [  # states inside the paper's universe ±π/6, so that the basis is spread over many rules
    (np.array([0.10, -0.20]), np.array([0.30, 0.05]), np.array([0.12, -0.15]), np.array([0.25, 0.0]),
     np.array([0.2, -0.1])),
    (np.array([-0.05, 0.25]), np.array([-0.10, 0.20]), np.array([0.0, 0.2]), np.array([-0.2, 0.1]),
     np.array([-0.3, 0.4])),
    (np.array([0.30, 0.00]), np.array([0.00, -0.35]), np.array([0.2, 0.05]), np.array([0.1, -0.3]),
     np.array([0.0, 0.1])),
]


def test_adaptive_step_full_layout(two_link):
    eta1, eta2, dt = 0.3, 0.7, 0.002  # different rates, so that a swap would show
    c = AdaptiveFuzzyController(two_link, dt, eta1=eta1, eta2=eta2)
    assert c.layout == "full" and c.theta1.shape == (1, 625, 2) and c.F1.shape == (1, 625)
    paper = GaussianSets.paper()
    theta1, theta2 = np.zeros((625, 2)), np.zeros((625, 2))
    for step, (q, v, qd, vd, ad) in enumerate(IN_UNIVERSE):
        tau = c.compute(step * dt, q, v, qd, vd, ad).copy()
        d = c.diagnostics
        # the basis of eq. (17): F1 = ψ(q, q̇), F2 = ψ(q, q̈_d), literal formula
        F1 = literal_basis(np.r_[q, v], [paper] * 4)
        F2 = literal_basis(np.r_[q, ad], [paper] * 4)
        np.testing.assert_allclose(c.F1[0], F1, rtol=1e-10, atol=1e-16)
        np.testing.assert_allclose(c.F2[0], F2, rtol=1e-10, atol=1e-16)
        assert c.F1[0].sum() == pytest.approx(1.0, abs=1e-14)
        assert np.count_nonzero(c.F1[0] > 1e-6) > 10
        # the torque uses θ(t_k), from before this step's update (eqs. 13, 15, 20, 31)
        delta = c.P21 @ (q - qd) + c.P22 @ (v - vd)
        np.testing.assert_allclose(d["delta"], delta, rtol=1e-12)
        fh1, fh2 = theta1.T @ F1, theta2.T @ F2
        np.testing.assert_allclose(d["fhat1"], fh1, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(d["fhat2"], fh2, rtol=1e-9, atol=1e-15)
        u = pd_accel(c.alpha, c.beta, q, v, qd, vd, ad) - (fh1 + fh2) - 2.5 * np.sign(delta)
        np.testing.assert_allclose(d["u"], u, rtol=1e-10)
        np.testing.assert_allclose(tau, two_link.mass_matrix(q) @ u + two_link.bias(q, v), rtol=1e-10)
        if step == 0:
            assert np.all(d["fhat"] == 0.0)  # θ(0) = 0
        # one explicit-Euler step of eq. (37)
        theta1 = theta1 + eta1 * dt * np.outer(c.F1[0], d["delta"])
        theta2 = theta2 + eta2 * dt * np.outer(c.F2[0], d["delta"])
        np.testing.assert_allclose(c.theta1[0], theta1, rtol=1e-12, atol=1e-20)
        np.testing.assert_allclose(c.theta2[0], theta2, rtol=1e-12, atol=1e-20)
        if step == 0:
            np.testing.assert_allclose(c.theta1[0], np.outer(F1, delta) * eta1 * dt, rtol=1e-9, atol=1e-20)
        assert d["theta1_norm"] == pytest.approx(np.linalg.norm(c.theta1), rel=1e-12)
        assert d["theta2_norm"] == pytest.approx(np.linalg.norm(c.theta2), rel=1e-12)
    assert np.abs(c.theta1).max() > 0


def test_adaptive_step_per_joint_layout(panda):
    eta1, eta2 = 0.4, 0.9
    c = AdaptiveFuzzyController(panda, DT, eta1=eta1, eta2=eta2)
    assert c.layout == "per_joint" and c.theta1.shape == (7, 25, 1) and c.F1.shape == (7, 25)
    paper = GaussianSets.paper()
    rng = np.random.default_rng(4)
    theta1, theta2 = np.zeros((7, 25)), np.zeros((7, 25))
    for step in range(3):
        # small angles: the per-joint inputs lie inside the universe ±π/6
        q, v, qd = rng.uniform(-0.4, 0.4, 7), rng.uniform(-0.4, 0.4, 7), rng.uniform(-0.4, 0.4, 7)
        vd, ad = rng.uniform(-0.4, 0.4, 7), rng.uniform(-0.4, 0.4, 7)
        tau = c.compute(0.0, q, v, qd, vd, ad).copy()
        d = c.diagnostics
        for i in range(7):
            np.testing.assert_allclose(c.F1[i], kron_basis([q[i], v[i]], [paper, paper]), rtol=1e-12, atol=1e-16)
            np.testing.assert_allclose(c.F2[i], kron_basis([q[i], ad[i]], [paper, paper]), rtol=1e-12, atol=1e-16)
        fh = np.einsum("gr,gr->g", theta1, c.F1) + np.einsum("gr,gr->g", theta2, c.F2)
        np.testing.assert_allclose(d["fhat"], fh, rtol=1e-9, atol=1e-15)
        u = pd_accel(c.alpha, c.beta, q, v, qd, vd, ad) - fh - 2.5 * np.sign(d["delta"])
        np.testing.assert_allclose(tau, panda.feedback_torque(q, v, u), rtol=1e-10, atol=1e-10)
        # group i feeds joint i only: θ1[i, :, 0] += η1 Δt F1[i] δ_i
        theta1 = theta1 + eta1 * DT * c.F1 * d["delta"][:, None]
        theta2 = theta2 + eta2 * DT * c.F2 * d["delta"][:, None]
        np.testing.assert_allclose(c.theta1[:, :, 0], theta1, rtol=1e-12, atol=1e-20)
        np.testing.assert_allclose(c.theta2[:, :, 0], theta2, rtol=1e-12, atol=1e-20)


def test_adaptive_step_coupled_layout(panda):
    """The compiled step on the coupled layout against its closed form: group g of output i is the Kronecker
    product of the memberships of its two inputs (q_i with y_i, q_j or y_j; y = q̇ for F1, q̈_d for F2), f̂_i sums
    output i's 13 groups, and every group of output i adapts with δ_i."""
    eta1, eta2 = 0.4, 0.9
    c = AdaptiveFuzzyController(panda, DT, eta1=eta1, eta2=eta2, layout="coupled")
    assert c.layout == "coupled" and c.theta1.shape == (91, 25, 1) and c.F2.shape == (91, 25)
    gin, gout = c.rules1.group_inputs, c.rules1.group_outputs[:, 0]
    paper = GaussianSets.paper()
    rng = np.random.default_rng(8)
    theta1, theta2 = np.zeros((91, 25)), np.zeros((91, 25))
    for step in range(3):
        q, v, qd = rng.uniform(-0.4, 0.4, 7), rng.uniform(-0.4, 0.4, 7), rng.uniform(-0.4, 0.4, 7)
        vd, ad = rng.uniform(-0.4, 0.4, 7), rng.uniform(-0.4, 0.4, 7)
        tau = c.compute(0.0, q, v, qd, vd, ad).copy()
        d = c.diagnostics
        x1, x2 = np.concatenate([q, v]), np.concatenate([q, ad])
        for g, (a, b) in enumerate(gin):
            np.testing.assert_allclose(c.F1[g], kron_basis([x1[a], x1[b]], [paper, paper]), rtol=1e-12, atol=1e-16)
            np.testing.assert_allclose(c.F2[g], kron_basis([x2[a], x2[b]], [paper, paper]), rtol=1e-12, atol=1e-16)
        fh = np.bincount(gout, np.einsum("gr,gr->g", theta1, c.F1) + np.einsum("gr,gr->g", theta2, c.F2), 7)
        np.testing.assert_allclose(d["fhat"], fh, rtol=1e-9, atol=1e-15)
        u = pd_accel(c.alpha, c.beta, q, v, qd, vd, ad) - fh - 2.5 * np.sign(d["delta"])
        np.testing.assert_allclose(tau, panda.feedback_torque(q, v, u), rtol=1e-10, atol=1e-10)
        theta1 = theta1 + eta1 * DT * c.F1 * d["delta"][gout][:, None]
        theta2 = theta2 + eta2 * DT * c.F2 * d["delta"][gout][:, None]
        np.testing.assert_allclose(c.theta1[:, :, 0], theta1, rtol=1e-12, atol=1e-20)
        np.testing.assert_allclose(c.theta2[:, :, 0], theta2, rtol=1e-12, atol=1e-20)
    assert np.abs(theta1).sum(axis=1).min() > 0  # every group learned


@pytest.mark.parametrize("kwargs", [dict(eta1=0.0, eta2=0.0), dict(adapt=False)])
def test_without_adaptation_it_is_computed_torque_plus_switching(robot, kwargs):
    rng = np.random.default_rng(5)
    n = robot.nv
    sigma1, sigma2, d0 = 0.3, 0.2, 0.1
    c = AdaptiveFuzzyController(robot, DT, alpha=30.0, beta=200.0, sigma1=sigma1, sigma2=sigma2, d0=d0, **kwargs)
    np.testing.assert_array_equal(c.k_sl, np.full(n, sigma1 + sigma2 + d0))  # eq. (33)
    ct = ComputedTorque(robot, DT, alpha=30.0, beta=200.0)
    for k in range(8):
        q, v = random_state(robot, rng)
        qd, vd, ad = reference(robot, rng)
        tau = c.compute(k * DT, q, v, qd, vd, ad).copy()
        delta = c.diagnostics["delta"]
        assert np.all(delta != 0)
        u_sl = -(sigma1 + sigma2 + d0) * np.sign(delta)
        expected = ct.compute(k * DT, q, v, qd, vd, ad) + robot.mass_matrix(q) @ u_sl
        np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())
        np.testing.assert_allclose(tau, pin.rnea(robot.model, robot.model.createData(), q, v,
                                                 pd_accel(c.alpha, c.beta, q, v, qd, vd, ad) + u_sl),
                                   rtol=1e-12, atol=1e-12)
        assert not np.any(c.theta1) and not np.any(c.theta2)
        assert c.diagnostics["theta1_norm"] == 0.0 and c.diagnostics["fhat"].tolist() == [0.0] * n


def test_switching_functions(two_link):
    mu = np.array([0.001, 0.002])
    k_sl = np.array([1.5, 4.0])
    q, v = np.array([0.3, -0.4]), np.array([0.1, 0.2])
    # e = [0.002, 0.5]: δ ≈ 0.005 e (+ 0 ė) = [1e-5, 2.5e-3]: joint 1 inside the boundary layer, joint 2 outside
    qd, vd, ad = q - np.array([0.002, 0.5]), v.copy(), np.zeros(2)
    expected = {
        "sign": lambda d: -k_sl * np.sign(d),
        "sat": lambda d: -k_sl * np.clip(d / mu, -1.0, 1.0),
        "tanh": lambda d: -k_sl * np.tanh(d / mu),
    }
    for name, law in expected.items():
        c = AdaptiveFuzzyController(two_link, DT, k_sl=k_sl, switching=name, mu=None if name == "sign" else mu)
        for sgn in (1.0, -1.0):
            c.reset()
            c.compute(0.0, q, v, q + sgn * (qd - q), vd, ad)
            d = c.diagnostics
            ratio = d["delta"] / mu
            assert abs(ratio[0]) < 1 < abs(ratio[1])
            np.testing.assert_allclose(d["u_sl"], law(d["delta"]), rtol=1e-14)
            np.testing.assert_array_equal(d["u"], d["u_al"] + d["u_sl"])
        # on the sliding surface δ = 0 every switching function gives 0 (sgn(0) = 0, eq. 34)
        c.reset()
        c.compute(0.0, q, v, q, v, ad)
        np.testing.assert_array_equal(c.diagnostics["delta"], [0.0, 0.0])
        np.testing.assert_array_equal(c.diagnostics["u_sl"], [0.0, 0.0])
    # sat is linear inside the layer, saturated outside
    c = AdaptiveFuzzyController(two_link, DT, k_sl=k_sl, switching="sat", mu=mu)
    c.compute(0.0, q, v, qd, vd, ad)
    assert c.diagnostics["u_sl"][1] == -k_sl[1]


def test_adapt_zone_layer_adapts_only_inside_the_boundary_layer(two_link):
    """adapt_zone = "layer": θ̇ = η F δᵀ on the outputs whose |δ_i| <= μ_i, zero on the others (anti-windup)."""
    mu = np.array([0.001, 0.002])
    q, v = np.array([0.3, -0.4]), np.array([0.1, 0.2])
    # e = [0.002, 0.5]: δ ≈ [1e-5, 2.5e-3]: joint 1 inside the layer, joint 2 outside (see test_switching_functions)
    qd, vd, ad = q - np.array([0.002, 0.5]), v.copy(), np.zeros(2)
    runs = {}
    for zone in ("all", "layer"):
        c = AdaptiveFuzzyController(two_link, DT, eta1=0.5, eta2=0.5, switching="sat", mu=mu, adapt_zone=zone)
        c.reset()
        c.compute(0.0, q, v, qd, vd, ad)
        assert abs(c.diagnostics["delta"][0]) < mu[0] and abs(c.diagnostics["delta"][1]) > mu[1]
        runs[zone] = (c.theta1[0].copy(), c.theta2[0].copy(), c.diagnostics["u"].copy(), c.params()["adapt_zone"])
    (a1, a2, ua, za), (l1, l2, ul, zl) = runs["all"], runs["layer"]
    assert (za, zl) == ("all", "layer")
    np.testing.assert_array_equal(ua, ul)  # the torque at t_k uses θ(t_k) = 0 either way
    np.testing.assert_array_equal(l1[:, 0], a1[:, 0])  # joint 1's outputs: the same update
    np.testing.assert_array_equal(l2[:, 0], a2[:, 0])
    assert np.abs(a1[:, 0]).max() > 0 and np.abs(a1[:, 1]).max() > 0  # "all" adapts both outputs
    assert np.all(l1[:, 1] == 0.0) and np.all(l2[:, 1] == 0.0)  # "layer" froze joint 2's outputs
    with raises_exactly(GainError, "AdaptiveFuzzyController: adapt_zone must be one of 'all', 'layer', got 'inside'"):
        AdaptiveFuzzyController(two_link, DT, switching="sat", mu=mu, adapt_zone="inside")
    with raises_exactly(GainError, "AdaptiveFuzzyController: adapt_zone='layer' adapts inside the boundary layer mu "
                                   "of 'sat' or 'tanh'; switching='sign' has none"):
        AdaptiveFuzzyController(two_link, DT, adapt_zone="layer")


def test_qdd_source_backward_difference(two_link):
    dt = 0.004
    c = AdaptiveFuzzyController(two_link, dt, qdd_source="backward_difference")
    paper = [GaussianSets.paper()] * 4
    (q1, v1, qd, vd, ad), (q2, v2, *_), (q3, v3, *_) = IN_UNIVERSE
    c.compute(0.0, q1, v1, qd, vd, ad)
    np.testing.assert_allclose(c.F2[0], kron_basis(np.r_[q1, 0.0, 0.0], paper), rtol=1e-12, atol=1e-16)
    c.compute(dt, q2, v2, qd, vd, ad)
    np.testing.assert_allclose(c.F2[0], kron_basis(np.r_[q2, (v2 - v1) / dt], paper), rtol=1e-12, atol=1e-16)
    c.compute(2 * dt, q3, v3, qd, vd, ad)
    np.testing.assert_allclose(c.F2[0], kron_basis(np.r_[q3, (v3 - v2) / dt], paper), rtol=1e-12, atol=1e-16)
    c.reset()  # forgets the previous velocity: zero again at the first step
    c.compute(0.0, q3, v3, qd, vd, ad)
    np.testing.assert_allclose(c.F2[0], kron_basis(np.r_[q3, 0.0, 0.0], paper), rtol=1e-12, atol=1e-16)
    # the default source is the reference acceleration
    r = AdaptiveFuzzyController(two_link, dt)
    r.compute(dt, q2, v2, qd, vd, ad)
    np.testing.assert_allclose(r.F2[0], kron_basis(np.r_[q2, ad], paper), rtol=1e-12, atol=1e-16)


def test_adaptive_diagnostics_are_consistent(two_link):
    c = AdaptiveFuzzyController(two_link, DT, eta1=50.0, eta2=20.0)
    rng = np.random.default_rng(6)
    for k in range(30):
        q, v, ad = rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.5, 0.5, 2)
        c.compute(k * DT, q, v, np.zeros(2), np.zeros(2), ad)
        d = c.diagnostics
        np.testing.assert_array_equal(d["u"], d["u_al"] + d["u_sl"])
        np.testing.assert_array_equal(d["fhat"], d["fhat1"] + d["fhat2"])
        np.testing.assert_allclose(d["u_al"], -d["fhat"] + pd_accel(c.alpha, c.beta, q, v, 0, 0, ad),
                                   rtol=1e-12, atol=1e-14)
        assert d["theta1_norm"] == pytest.approx(np.linalg.norm(c.theta1), rel=1e-12)
        assert d["theta2_norm"] == pytest.approx(np.linalg.norm(c.theta2), rel=1e-12)
    assert d["theta1_norm"] > 0 and np.abs(d["fhat"]).max() > 0


def test_controllers_use_wrapped_error_on_continuous_joints(pendulum_continuous):
    """e = q ⊖ q_d (Pinocchio's difference): 3.1 rad against −3.1 rad is an error of 6.2 − 2π."""
    robot = pendulum_continuous
    q = robot.configuration([3.1, 0.5])
    qd = robot.configuration([-3.1, 0.4])
    e = np.array([6.2 - 2 * np.pi, 0.1])
    v, vd, ad = np.array([0.2, -0.1]), np.array([0.1, 0.0]), np.array([0.5, -0.5])
    for name, cls in REGISTRY.items():
        c = cls(robot, DT)
        tau = c.compute(0.0, q, v, qd, vd, ad).copy()
        np.testing.assert_allclose(c.diagnostics["e"], e, rtol=1e-12, atol=1e-13, err_msg=name)
        assert np.all(np.isfinite(tau))
    ct = ComputedTorque(robot, DT, alpha=10.0, beta=50.0)
    tau = ct.compute(0.0, q, v, qd, vd, ad)
    u = ad - 10.0 * (v - vd) - 50.0 * e
    np.testing.assert_allclose(tau, robot.mass_matrix(q) @ u + robot.bias(q, v), rtol=1e-10)


# -- the interface, for every registered controller --------------------------------------------
CONFIGS = [(name, {}) for name in sorted(REGISTRY)] + [
    ("adaptive_fuzzy", dict(qdd_source="backward_difference", switching="tanh", mu=0.01, eta1=5.0, eta2=5.0)),
    ("adaptive_fuzzy", dict(switching="sat", mu=[0.01] * 2, layout="per_joint")),
]


@pytest.mark.parametrize("name, kwargs", CONFIGS, ids=lambda x: x if isinstance(x, str) else ",".join(x))
def test_controller_interface(two_link, panda, name, kwargs):
    for robot in (two_link, panda):
        if robot is panda and kwargs.get("mu") == [0.01] * 2:
            kwargs = {**kwargs, "mu": 0.01}
        c = make_controller(name, robot, DT, **kwargs)
        assert isinstance(c, REGISTRY[name]) and isinstance(c, Controller) and c.name == name
        assert c._data is not robot.data  # its own scratch data
        n = robot.nv
        rng = np.random.default_rng(8)
        states = [(*random_state(robot, rng), *reference(robot, rng)) for _ in range(6)]

        def run():
            out = []
            for k, (q, v, qd, vd, ad) in enumerate(states):
                tau = c.compute(k * DT, q, v, qd, vd, ad)
                assert tau.shape == (n,) and tau.dtype == np.float64
                assert np.all(np.isfinite(tau))
                out.append((tau.copy(), c.diag.copy()))
            return out

        first = run()
        c.reset()
        again = run()
        for (t1, d1), (t2, d2) in zip(first, again):
            np.testing.assert_array_equal(t1, t2)
            np.testing.assert_array_equal(d1, d2)
        fresh = make_controller(name, robot, DT, **kwargs)
        np.testing.assert_array_equal(fresh.compute(0.0, *states[0]), first[0][0])
        # the layout tiles diag exactly: contiguous, no overlap, no gap
        off = 0
        for key, (o, shape) in sorted(c.diag_layout.items(), key=lambda kv: kv[1][0]):
            assert o == off, key
            view = c.diagnostic(key)
            assert view.shape == tuple(shape) and np.shares_memory(view, c.diag)
            off += int(np.prod(shape)) if shape else 1
        assert off == c.diag.size
        assert set(c.diagnostics) == set(c.diag_layout)
        assert {"e", "de"} <= set(c.diag_layout)
        json.dumps(c.params())
        assert type(c).__name__ in repr(c)


# -- rejected gains, word for word -------------------------------------------------------------
NOT_SYMMETRIC = np.eye(4) + np.diag([0.1, 0, 0], k=1)


@pytest.mark.parametrize("build, message", [
    (lambda r: ComputedTorque(r, DT, alpha=[1.0, -1.0]),
     "ComputedTorque: alpha must be positive definite, its smallest eigenvalue is -1"),
    (lambda r: RobustController(r, DT, beta=np.diag([2.0, 0.0])),
     "RobustController: beta must be positive definite, its smallest eigenvalue is 0"),
    (lambda r: ComputedTorque(r, DT, alpha=[1.0, 2.0, 3.0]),
     "ComputedTorque: alpha must be a number, a list of 2 numbers or a 2x2 matrix, got shape (3,)"),
    (lambda r: AdaptiveFuzzyController(r, DT, beta=[100.0, np.nan]),
     "AdaptiveFuzzyController: beta must be finite, got [100.0, nan]"),
    (lambda r: RobustController(r, DT, Q=NOT_SYMMETRIC), "RobustController: Q must be symmetric"),
    (lambda r: AdaptiveFuzzyController(r, DT, Q=-1.0),
     "AdaptiveFuzzyController: Q must be positive definite, its smallest eigenvalue is -1"),
    (lambda r: ComputedTorque(r, 0.0), "ComputedTorque: control period dt must be positive and finite (s), got 0.0"),
    (lambda r: PDGravity(r, -0.001), "PDGravity: control period dt must be positive and finite (s), got -0.001"),
    (lambda r: AdaptiveFuzzyController(r, DT, switching="smooth"),
     "AdaptiveFuzzyController: switching must be one of 'sign', 'sat', 'tanh', got 'smooth'"),
    (lambda r: AdaptiveFuzzyController(r, DT, switching="sat"),
     "AdaptiveFuzzyController: switching='sat' needs mu, the boundary layer in units of delta"),
    (lambda r: AdaptiveFuzzyController(r, DT, mu=0.1),
     "AdaptiveFuzzyController: mu is the boundary layer of 'sat' and 'tanh'; switching='sign' takes none"),
    (lambda r: AdaptiveFuzzyController(r, DT, switching="tanh", mu=[0.1, 0.0]),
     "AdaptiveFuzzyController: mu must be a positive finite number or a list of 2, got [0.1, 0.0]"),
    (lambda r: AdaptiveFuzzyController(r, DT, qdd_source="measured"),
     "AdaptiveFuzzyController: qdd_source must be one of 'reference', 'backward_difference', got 'measured'"),
    (lambda r: AdaptiveFuzzyController(r, DT, k_sl=-1.0),
     "AdaptiveFuzzyController: k_sl must be a finite number >= 0 or a list of 2 of them, got -1.0"),
    (lambda r: AdaptiveFuzzyController(r, DT, eta1=-0.1),
     "AdaptiveFuzzyController: eta1 must be finite and >= 0, got -0.1"),
    (lambda r: RobustController(r, DT, gamma=0.0), "RobustController: gamma must be finite and > 0, got 0"),
    (lambda r: PDGravity(r, DT, kd=[1.0, 0.0]), "PDGravity: kd must be positive definite, its smallest eigenvalue is 0"),
])
def test_bad_gains_are_rejected(two_link, build, message):
    with raises_exactly(GainError, message):
        build(two_link)


def test_make_controller_rejects_unknown_names_and_parameters(two_link):
    with raises_exactly(TypeError, "computed_torque: unknown parameter(s) gamma; allowed: alpha, beta"):
        make_controller("computed_torque", two_link, DT, gamma=1.0)
    with raises_exactly(TypeError, "robust: unknown parameter(s) eta1, sigma; allowed: alpha, beta, Q, rho, gamma"):
        make_controller("robust", two_link, DT, sigma=1.0, eta1=0.1)
    with raises_exactly(ConfigError, "unknown controller 'fuzzy'; choose from adaptive_fuzzy, computed_torque, "
                                     "pd_gravity, robust, slotine_li"):
        make_controller("fuzzy", two_link, DT)
    assert sorted(REGISTRY) == ["adaptive_fuzzy", "computed_torque", "pd_gravity", "robust", "slotine_li"]


def test_pd_gravity_law(robot):
    rng = np.random.default_rng(9)
    n = robot.nv
    kp, kd = rng.uniform(10, 100, n), rng.uniform(1, 10, n)
    c = PDGravity(robot, DT, kp=kp, kd=kd)
    for _ in range(5):
        q, v = random_state(robot, rng)
        qd, vd, ad = reference(robot, rng)
        expected = robot.gravity(q) - kp * (q - qd) - kd * (v - vd)
        np.testing.assert_allclose(c.compute(0.0, q, v, qd, vd, ad), expected, rtol=1e-12, atol=1e-12)
    # default gains: about β = 100, α = 20 per joint, scaled by diag M0(q_ref)
    d = PDGravity(robot, DT)
    np.testing.assert_allclose(np.diag(d.kp), 100 * np.diag(robot.mass_matrix(robot.q_ref)), rtol=1e-14)


def test_one_parameter_check_for_constructors_and_scenarios():
    from afcontrol.controllers import SCENARIO_KEYS, unknown_parameters

    assert SCENARIO_KEYS == ("preset", "error_bound", "disturbance_bound", "friction_bound")
    given = {"alpha": 1.0, "preset": "tuned", "error_bound": 0.3, "alfa": 2.0}
    unknown, allowed = unknown_parameters("adaptive_fuzzy", given)
    assert unknown == ["alfa", "error_bound", "preset"] and allowed[:3] == ["alpha", "beta", "Q"]
    assert unknown_parameters("adaptive_fuzzy", given, scenario=True)[0] == ["alfa"]
    with raises_exactly(TypeError, "adaptive_fuzzy: unknown parameter(s) preset; allowed: " + ", ".join(allowed)):
        make_controller("adaptive_fuzzy", None, DT, preset="tuned")


def test_positive_definite_check_of_a_gain_near_the_float_limit_does_not_overflow():
    # 1e308 + 1e308 overflows: the symmetric part is taken as m/2 + mᵀ/2 (exact for every other gain)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_positive_definite(np.diag([1e308, 1.0]), "Q", who="robust")
        with raises_exactly(GainError, "robust: Q must be positive definite, its smallest eigenvalue is -1e+308"):
            check_positive_definite(np.diag([-1e308, 1.0]), "Q", who="robust")
