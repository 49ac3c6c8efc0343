"""The control laws of the model-based controllers (numba), each written once, and their shared pieces.

Every registered controller keeps its parameters, state, scratch and
diagnostics in ONE packed workspace ``ws`` (:mod:`afcontrol.controllers.workspace`)
and has one law ``law(qc, qdc, v, vd, ad, ws)``: joint coordinates q, q_d,
velocities q̇, q̇_d and q̈_d in, diagnostics and *drive* out. Every workspace
starts with the same two float pieces (:data:`COMMON`):

* ``diag`` (D,): the diagnostics, laid out by the controller's
  :class:`~afcontrol.controllers.base.DiagLayout` (the kernels take their
  offsets from it);
* ``drive`` (3, n) = [u, w, c]: the torque is τ = RNEA0(q, c ⊙ q̇, u) + w =
  h0 + M0 u (eq. 4) for c = 1, w = 0, or g0(q) + w for c = 0, u = 0 (PD + gravity).

The single run calls the law and then Pinocchio's RNEA; the batch's compiled
step (:mod:`afcontrol.simulation.fused`) calls the same law on each member's
workspace (one row of the stacked workspaces) and its own RNEA in lanes. No
allocation.
"""

from __future__ import annotations

import numba
import numpy as np

from afcontrol.controllers.base import DiagLayout
from afcontrol.controllers.workspace import Workspace, f1, f2, header, slot_numbers

#: The float pieces every law's workspace starts with, in this order.
COMMON = ("diag", "drive")
_DIAG, _DRIVE = 0, 1


def slots(names: tuple[str, ...]) -> dict[str, int]:
    """{piece name: slot} of a workspace whose float pieces are ``names`` (starting with :data:`COMMON`)."""
    if names[:len(COMMON)] != COMMON:
        raise ValueError(f"a law's workspace starts with {COMMON}, got {names[:len(COMMON)]}")
    return slot_numbers(names, ())


def pack(floats: tuple[str, ...], values: dict, ints: tuple[str, ...] = (), int_values: dict | None = None):
    """Build a law's :class:`Workspace` with the float pieces ``floats`` (then ``ints``) in their declared order."""
    if set(values) != set(floats):
        raise ValueError(f"workspace pieces {sorted(values)} do not match the declared {sorted(floats)}")
    w = Workspace(floats, ints)
    for name in floats:
        w.add_float(name, values[name])
    for name in ints:
        w.add_int(name, int_values[name])
    return w.build()


def drive_rows(n: int, velocity: float = 1.0) -> np.ndarray:
    """The initial drive (3, n): u = 0, w = 0, c = ``velocity``."""
    d = np.zeros((3, n))
    d[2] = velocity
    return d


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


# ---------------------------------------------------------------------------------- computed torque

CT_DIAG = DiagLayout(("e", "de", "u"))
CT_FLOATS = COMMON + ("alpha", "beta")
_CT = slots(CT_FLOATS)
_CT_ALPHA, _CT_BETA = _CT["alpha"], _CT["beta"]
_CT_E, _CT_DE, _CT_U = (CT_DIAG.offset(k)[0] for k in ("e", "de", "u"))


@numba.njit(cache=True)
def computed_torque_law(qc, qdc, v, vd, ad, ws):  # pragma: no cover - compiled
    """Computed torque (eq. 8): diag = [e, ė, u], drive u = q̈_d − α ė − β e."""
    n = qc.shape[0]
    iws = header(ws)
    diag = f1(ws, iws, _DIAG)
    u = diag[_CT_U * n:_CT_U * n + n]
    pd_acceleration(qc, qdc, v, vd, ad, f2(ws, iws, _CT_ALPHA), f2(ws, iws, _CT_BETA),
                    diag[_CT_E * n:_CT_E * n + n], diag[_CT_DE * n:_CT_DE * n + n], u)
    drive = f2(ws, iws, _DRIVE)
    for i in range(n):
        drive[0, i] = u[i]


# ---------------------------------------------------------------------------------- robust

ROBUST_DIAG = DiagLayout(("e", "de", "delta", "u_r", "u"))
ROBUST_FLOATS = COMMON + ("alpha", "beta", "P21", "P22", "scal")  # scal = [ρ, γ]
_RB = slots(ROBUST_FLOATS)
_RB_ALPHA, _RB_BETA, _RB_P21, _RB_P22, _RB_SCAL = (_RB[k] for k in ("alpha", "beta", "P21", "P22", "scal"))
_RB_E, _RB_DE, _RB_DELTA, _RB_UR, _RB_U = (ROBUST_DIAG.offset(k)[0] for k in ("e", "de", "delta", "u_r", "u"))


@numba.njit(cache=True)
def robust_law(qc, qdc, v, vd, ad, ws):  # pragma: no cover - compiled
    """diag = [e, ė, δ, u_r, u]: u_r = −δ ρ² / (‖δ‖ ρ + γ), drive u = q̈_d − αė − βe + u_r."""
    n = qc.shape[0]
    iws = header(ws)
    diag = f1(ws, iws, _DIAG)
    e = diag[_RB_E * n:_RB_E * n + n]
    de = diag[_RB_DE * n:_RB_DE * n + n]
    delta = diag[_RB_DELTA * n:_RB_DELTA * n + n]
    ur = diag[_RB_UR * n:_RB_UR * n + n]
    u = diag[_RB_U * n:_RB_U * n + n]
    scal = f1(ws, iws, _RB_SCAL)
    rho, gamma = scal[0], scal[1]
    pd_acceleration(qc, qdc, v, vd, ad, f2(ws, iws, _RB_ALPHA), f2(ws, iws, _RB_BETA), e, de, u)
    filtered_error(f2(ws, iws, _RB_P21), f2(ws, iws, _RB_P22), e, de, delta)
    norm = 0.0
    for i in range(n):
        norm += delta[i] * delta[i]
    norm = np.sqrt(norm)
    scale = rho * rho / (norm * rho + gamma)
    drive = f2(ws, iws, _DRIVE)
    for i in range(n):
        ur[i] = -delta[i] * scale
        u[i] += ur[i]
        drive[0, i] = u[i]


# ---------------------------------------------------------------------------------- PD + gravity

PD_DIAG = DiagLayout(("e", "de"))
PD_FLOATS = COMMON + ("kp", "kd")
_PD = slots(PD_FLOATS)
_PD_KP, _PD_KD = _PD["kp"], _PD["kd"]
_PD_E, _PD_DE = (PD_DIAG.offset(k)[0] for k in ("e", "de"))


@numba.njit(cache=True)
def pd_gravity_law(qc, qdc, v, vd, ad, ws):  # pragma: no cover - compiled
    """diag = [e, ė]; drive w = −Kp e − Kd ė (u = 0, c = 0: τ = g0(q) + w)."""
    n = qc.shape[0]
    iws = header(ws)
    diag = f1(ws, iws, _DIAG)
    kp = f2(ws, iws, _PD_KP)
    kd = f2(ws, iws, _PD_KD)
    drive = f2(ws, iws, _DRIVE)
    for i in range(n):
        diag[_PD_E * n + i] = qc[i] - qdc[i]
        diag[_PD_DE * n + i] = v[i] - vd[i]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc -= kp[i, j] * diag[_PD_E * n + j] + kd[i, j] * diag[_PD_DE * n + j]
        drive[1, i] = acc


@numba.njit(cache=True)
def pd_gravity_step(qc, qdc, v, vd, ad, ws, g, tau):  # pragma: no cover - compiled
    """The single run's PD + gravity step in one call: :func:`pd_gravity_law`, then τ = g + w (g = g0(q), (n,))."""
    pd_gravity_law(qc, qdc, v, vd, ad, ws)
    drive = f2(ws, header(ws), _DRIVE)
    for i in range(tau.shape[0]):
        tau[i] = g[i] + drive[1, i]
