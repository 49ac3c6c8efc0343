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
