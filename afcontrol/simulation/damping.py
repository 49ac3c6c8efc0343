"""Stiff joint damping: when explicit RK4 cannot integrate the viscous friction, and the step that can.

The viscous term −B q̇ (B = diag b, N·m·s/rad) of the plant (eq. 1 with
friction) alone gives M q̈ = −B q̇, whose rates are the eigenvalues λ of
M(q)⁻¹ B (1/s). Explicit RK4 is stable only for h λ ≤ 2.785 (its stability
limit on the negative real axis), semi-implicit Euler for h λ ≤ 2. A URDF
that gives a light wrist (1e-4 kg·m²) 2 N·m·s/rad of damping has λ ≈ 1.2e4
1/s: at h = 1 ms, h λ ≈ 12 and RK4 diverges within a few steps.

The ``"implicit"`` integrator (MuJoCo's ``implicitfast`` idea) is semi-implicit
Euler with the damping taken at the new velocity:

    M (q̇⁺ − q̇)/h = τ_tot(q̇) − h(q, q̇) − B (q̇⁺ − q̇),   τ_tot = sat(τ) + τ_d − B q̇ − c s(q̇)
    ⇔ (M + h B) a = τ_tot − h(q, q̇),   q̇⁺ = q̇ + h a,   q⁺ = q ⊕ h q̇⁺

i.e. M a = sat(τ) + τ_d − c s(q̇) − h(q, q̇) − B q̇⁺. Since B is diagonal,
M + h B is the mass matrix of the same model with its armature raised by
h b_i, so ``a`` is one ABA call on that model (:func:`damped_model`; the batch
raises its trees' armature the same way). The damping part of a step then
multiplies q̇ by (1 + h M⁻¹B)⁻¹: contracting for every h (M⁻¹B has real
eigenvalues ≥ 0), and L-stable (a mode with h λ ≫ 1 is damped out in one
step, as the continuous one is). Everything else (gravity, Coriolis, Coulomb
friction, the torque) is explicit, as in semi-implicit Euler, first order.

``"auto"`` (the default) picks RK4 unless h λ_max(M(q0)⁻¹ B) > :data:`STIFF`
(= 1, well inside RK4's 2.785: M(q) changes along the motion and payloads
change it), then ``"implicit"``; for a batch, implicit when any member needs it.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import scipy.linalg

from afcontrol.errors import SimulationError

#: Integrators a run accepts ("auto" resolves to "rk4" or "implicit", :func:`resolve_integrator`).
INTEGRATORS = ("auto", "rk4", "euler", "implicit")
#: RK4's stability limit on the negative real axis: h λ beyond it diverges.
RK4_LIMIT = 2.785
#: h λ_max(M⁻¹B) beyond which "auto" integrates the damping implicitly.
STIFF = 1.0


def check_integrator(integrator) -> None:
    """Raise a one-line :class:`SimulationError` unless ``integrator`` is one of :data:`INTEGRATORS`."""
    if integrator not in INTEGRATORS:
        raise SimulationError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")


def _mass_matrix(model, q) -> np.ndarray:
    M = pin.crba(model, model.createData(), np.asarray(q, dtype=float))
    return np.triu(M) + np.triu(M, 1).T


def stiffness(model, q, viscous, h: float) -> float:
    """h λ_max(M(q)⁻¹ B), B = diag(viscous): the damping's step size in units of its fastest rate."""
    b = np.asarray(viscous, dtype=float)
    if not np.any(b > 0):
        return 0.0
    return float(h * scipy.linalg.eigh(np.diag(b), _mass_matrix(model, q), eigvals_only=True)[-1])


def time_constants(model, q, viscous) -> np.ndarray:
    """Each joint's damping/inertia time constant 1 / ((M(q)⁻¹)_ii b_i), s (inf without damping), shape (nv,).

    (M⁻¹)_ii⁻¹ is the inertia the joint moves when the others are free (its
    articulated inertia), the one its damping acts on.
    """
    b = np.asarray(viscous, dtype=float)
    rate = np.diag(np.linalg.inv(_mass_matrix(model, q))) * b
    with np.errstate(divide="ignore"):
        return np.where(rate > 0, 1.0 / np.where(rate > 0, rate, 1.0), np.inf)


def resolve_integrator(integrator: str, stiffnesses) -> str:
    """The integrator a run uses: "auto" -> "implicit" if any stiffness (h λ_max) exceeds STIFF, else "rk4"."""
    check_integrator(integrator)
    if integrator != "auto":
        return integrator
    return "implicit" if max(stiffnesses, default=0.0) > STIFF else "rk4"


def stiff_joints_note(names, taus, h: float, integrator: str) -> str:
    """Why an explicit run likely diverged: the joints whose damping time constant is shorter than h, or "".

    E.g. ``joint 'joint7': damping/inertia time constant 8.21e-05 s is shorter than dt_sim = 0.001 s
    (integrator 'rk4' is explicit in the damping; 'implicit' or 'auto' integrates it stably)``.
    """
    if integrator == "implicit":
        return ""
    stiff = [f"joint {name!r}: damping/inertia time constant {t:.3g} s is shorter than dt_sim = {h:g} s"
             for name, t in zip(names, taus) if t < h]
    if not stiff:
        return ""
    return (", ".join(stiff) + f" (integrator {integrator!r} is explicit in the damping; 'implicit' or 'auto' "
                               f"integrates it stably)")


def with_cause(message: str, note: str) -> str:
    """A divergence message with its likely cause appended (other messages, or no note: unchanged)."""
    if not note or not message.startswith("simulation diverged"):
        return message
    return f"{message}; likely cause: {note}"


def damped_model(model, viscous, h: float):
    """A copy of ``model`` whose armature is raised by h b_i: its M is M + h B (the implicit step's matrix)."""
    out = pin.Model(model)
    out.armature = np.asarray(model.armature, dtype=float) + h * np.asarray(viscous, dtype=float)
    return out
