"""Closed-form dynamics of the point-mass double pendulum (``urdf/two_link.urdf``).

Convention (the URDF's): relative joint angles q = (q1, q2), rad; q = 0 is the
arm stretched out horizontally; a positive angle raises the arm; gravity g
(m/s²) points down in the plane of motion. Link i has length l_i (m) and a
point mass m_i (kg) at its tip, so the tips are at

    p1 = l1 (cos q1, sin q1),   p2 = p1 + l2 (cos(q1 + q2), sin(q1 + q2)).

The Lagrange equations give M(q) q̈ + h(q, q̇) = τ (paper eq. 1) with
h = C(q, q̇) q̇ + g(q) and

    M11 = (m1 + m2) l1² + m2 l2² + 2 m2 l1 l2 cos q2
    M12 = M21 = m2 l2² + m2 l1 l2 cos q2
    M22 = m2 l2²
    h1 = -m2 l1 l2 sin q2 (2 q̇1 q̇2 + q̇2²) + (m1 + m2) g l1 cos q1 + m2 g l2 cos(q1 + q2)
    h2 =  m2 l1 l2 sin q2 q̇1² + m2 g l2 cos(q1 + q2)

This replaces the paper's printed eq. (46), which mixes absolute and relative
angles and is not a physical arm.
"""

from __future__ import annotations

import numpy as np

#: Gravity (m/s²), Pinocchio's default magnitude.
G = 9.81


def mass_matrix(q, m1: float = 1.0, m2: float = 1.0, l1: float = 1.0, l2: float = 1.0) -> np.ndarray:
    """M(q), shape (2, 2), kg·m², for q of shape (2,) in rad."""
    c2 = np.cos(q[1])
    m12 = m2 * l2**2 + m2 * l1 * l2 * c2
    return np.array([[(m1 + m2) * l1**2 + m2 * l2**2 + 2.0 * m2 * l1 * l2 * c2, m12],
                     [m12, m2 * l2**2]])


def gravity(q, m1: float = 1.0, m2: float = 1.0, l1: float = 1.0, l2: float = 1.0, g: float = G) -> np.ndarray:
    """g(q) = ∂V/∂q, shape (2,), N·m."""
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return np.array([(m1 + m2) * g * l1 * c1 + m2 * g * l2 * c12, m2 * g * l2 * c12])


def coriolis(q, v, m2: float = 1.0, l1: float = 1.0, l2: float = 1.0) -> np.ndarray:
    """C(q, q̇) q̇, shape (2,), N·m, for q̇ of shape (2,) in rad/s."""
    k = m2 * l1 * l2 * np.sin(q[1])
    return np.array([-k * (2.0 * v[0] * v[1] + v[1] ** 2), k * v[0] ** 2])


def bias(q, v, m1: float = 1.0, m2: float = 1.0, l1: float = 1.0, l2: float = 1.0, g: float = G) -> np.ndarray:
    """h(q, q̇) = C(q, q̇) q̇ + g(q), shape (2,), N·m."""
    return coriolis(q, v, m2, l1, l2) + gravity(q, m1, m2, l1, l2, g)


def planar_tips(q, lengths) -> np.ndarray:
    """Tip positions of a planar chain with relative angles, shape (n, 2), m: row k is (x_k, z_k)."""
    phi = np.cumsum(q)
    return np.cumsum(np.asarray(lengths)[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1), axis=0)


def planar_tip_jacobians(q, lengths) -> np.ndarray:
    """∂p_k/∂q_j of every tip, shape (n, 2, n): ∂p_k/∂q_j = Σ_{i=j..k} l_i (-sin φ_i, cos φ_i) for j <= k."""
    n = len(q)
    phi = np.cumsum(q)
    d = np.asarray(lengths)[:, None] * np.stack([-np.sin(phi), np.cos(phi)], axis=1)  # (n, 2): link i's share
    J = np.zeros((n, 2, n))
    for k in range(n):
        for j in range(k + 1):
            J[k, :, j] = d[j:k + 1].sum(axis=0)
    return J


def planar_mass_matrix(q, lengths, masses) -> np.ndarray:
    """M(q) = Σ_k m_k J_kᵀ J_k of a planar chain of tip point masses, shape (n, n), kg·m²."""
    J = planar_tip_jacobians(q, lengths)
    return np.einsum("k,kai,kaj->ij", np.asarray(masses, dtype=float), J, J)


def planar_gravity(q, lengths, masses, g: float = G) -> np.ndarray:
    """g(q) = Σ_k m_k g ∂z_k/∂q of a planar chain of tip point masses, shape (n,), N·m."""
    J = planar_tip_jacobians(q, lengths)
    return g * np.einsum("k,kj->j", np.asarray(masses, dtype=float), J[:, 1, :])


# -- the same arm with joint 2 a mimic of joint 1 ----------------------------------------------
# q2 = k q1 + c leaves one coordinate q = q1, and link 2 at the absolute angle φ = q + q2 = (1 + k) q + c.
# The tips move with p1' = l1 q̇ (−sin q, cos q) and p2' = p1' + l2 (1 + k) q̇ (−sin φ, cos φ), so the
# kinetic energy ½ m(q) q̇² and the potential V(q) = m1 g l1 sin q + m2 g (l1 sin q + l2 sin φ) give
#
#     m(q) = (m1 + m2) l1² + m2 l2² (1 + k)² + 2 m2 l1 l2 (1 + k) cos(k q + c)       (φ − q = k q + c)
#     h(q, q̇) = ½ m'(q) q̇² + V'(q)
#             = −m2 l1 l2 k (1 + k) sin(k q + c) q̇² + (m1 + m2) g l1 cos q + m2 g l2 (1 + k) cos((1 + k) q + c)


def mimic_mass(q: float, k: float, c: float, m1: float = 1.0, m2: float = 1.0, l1: float = 1.0,
               l2: float = 1.0) -> float:
    """m(q) (kg·m²) of the two-link arm whose joint 2 mimics joint 1 (q2 = k q1 + c), q in rad."""
    return (m1 + m2) * l1**2 + m2 * l2**2 * (1.0 + k) ** 2 + 2.0 * m2 * l1 * l2 * (1.0 + k) * np.cos(k * q + c)


def mimic_bias(q: float, v: float, k: float, c: float, m1: float = 1.0, m2: float = 1.0, l1: float = 1.0,
               l2: float = 1.0, g: float = G) -> float:
    """h(q, q̇) (N·m) of the two-link arm whose joint 2 mimics joint 1 (q2 = k q1 + c)."""
    return (-m2 * l1 * l2 * k * (1.0 + k) * np.sin(k * q + c) * v**2
            + (m1 + m2) * g * l1 * np.cos(q) + m2 * g * l2 * (1.0 + k) * np.cos((1.0 + k) * q + c))
