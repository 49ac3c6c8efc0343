"""Fused per-step arithmetic of the controllers (numba), no allocation."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def pd_acceleration(qc, qdc, v, vd, ad, alpha, beta, e, de, u):
    """e = q − q_d, ė = q̇ − q̇_d, u = q̈_d − α ė − β e (eq. 8); all (n,), α, β (n, n)."""
    n = qc.shape[0]
    for i in range(n):
        e[i] = qc[i] - qdc[i]
        de[i] = v[i] - vd[i]
    for i in range(n):
        acc = ad[i]
        for j in range(n):
            acc -= alpha[i, j] * de[j] + beta[i, j] * e[j]
        u[i] = acc


@numba.njit(cache=True, inline="always")
def filtered_error(P21, P22, e, de, delta):
    """δ = [P21 P22] S = P21 e + P22 ė (eqs. 31–32)."""
    n = e.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += P21[i, j] * e[j] + P22[i, j] * de[j]
        delta[i] = acc


@numba.njit(cache=True)
def computed_torque_step(qc, qdc, v, vd, ad, alpha, beta, diag):
    """diag = [e, ė, u] for computed torque; returns nothing (u is diag[2n:3n])."""
    n = qc.shape[0]
    pd_acceleration(qc, qdc, v, vd, ad, alpha, beta, diag[0:n], diag[n:2 * n], diag[2 * n:3 * n])


@numba.njit(cache=True)
def robust_step(qc, qdc, v, vd, ad, alpha, beta, P21, P22, rho, gamma, diag):
    """diag = [e, ė, δ, u_r, u]: u_r = −δ ρ² / (‖δ‖ ρ + γ), u = q̈_d − αė − βe + u_r."""
    n = qc.shape[0]
    e = diag[0:n]
    de = diag[n:2 * n]
    delta = diag[2 * n:3 * n]
    ur = diag[3 * n:4 * n]
    u = diag[4 * n:5 * n]
    pd_acceleration(qc, qdc, v, vd, ad, alpha, beta, e, de, u)
    filtered_error(P21, P22, e, de, delta)
    norm = 0.0
    for i in range(n):
        norm += delta[i] * delta[i]
    norm = np.sqrt(norm)
    scale = rho * rho / (norm * rho + gamma)
    for i in range(n):
        ur[i] = -delta[i] * scale
        u[i] += ur[i]


@numba.njit(cache=True)
def pd_gravity_torque(qc, qdc, v, vd, g, kp, kd, diag, tau):
    """diag = [e, ė]; τ = g − Kp e − Kd ė (all (n,), Kp, Kd (n, n))."""
    n = qc.shape[0]
    for i in range(n):
        diag[i] = qc[i] - qdc[i]
        diag[n + i] = v[i] - vd[i]
    for i in range(n):
        acc = g[i]
        for j in range(n):
            acc -= kp[i, j] * diag[j] + kd[i, j] * diag[n + j]
        tau[i] = acc
