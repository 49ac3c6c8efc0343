"""Gain handling: α, β, Q as matrices, checks, and the Lyapunov solve of eq. (12)."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from afcontrol.errors import GainError


def as_matrix(value, n: int, what: str, *, who: str) -> np.ndarray:
    """Turn a scalar (s·I), a vector (diag) or an (n, n) matrix into an (n, n) float matrix."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise GainError(f"{who}: {what} must be a number, a list of {n} numbers or a {n}x{n} matrix, "
                        f"got {value!r}") from None
    if a.ndim == 0:
        m = float(a) * np.eye(n)
    elif a.shape == (n,):
        m = np.diag(a)
    elif a.shape == (n, n):
        m = a.copy()
    else:
        raise GainError(f"{who}: {what} must be a number, a list of {n} numbers or a {n}x{n} matrix, "
                        f"got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise GainError(f"{who}: {what} must be finite, got {a.tolist()}")
    return m


def check_positive_definite(m: np.ndarray, what: str, *, who: str, symmetric: bool = False) -> None:
    """Raise unless m is positive definite (its symmetric part, or m itself when ``symmetric``)."""
    if symmetric and not np.allclose(m, m.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(m).max())):
        raise GainError(f"{who}: {what} must be symmetric")
    ev = np.linalg.eigvalsh(0.5 * m + 0.5 * m.T)  # halves first: no overflow for a gain near the float limit
    if ev[0] <= 0:
        raise GainError(f"{who}: {what} must be positive definite, its smallest eigenvalue is {ev[0]:.6g}")


def positive_scalar(value, what: str, *, who: str, allow_zero: bool = False) -> float:
    """A finite scalar > 0 (or >= 0 with ``allow_zero``)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise GainError(f"{who}: {what} must be a number, got {value!r}") from None
    ok = np.isfinite(x) and (x >= 0 if allow_zero else x > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise GainError(f"{who}: {what} must be finite and {bound}, got {x:g}")
    return x


def error_matrix(alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """A = [[0, I], [−β, −α]] of eq. (11), shape (2n, 2n).

    The paper calls A "positive definite"; what the argument needs (and what
    holds for positive definite α, β) is that A is Hurwitz.
    """
    n = alpha.shape[0]
    return np.block([[np.zeros((n, n)), np.eye(n)], [-beta, -alpha]])


def check_hurwitz(A: np.ndarray, *, who: str) -> None:
    """Raise unless every eigenvalue of A has a negative real part."""
    re = np.linalg.eigvals(A).real.max()
    if re >= 0:
        raise GainError(f"{who}: A = [[0, I], [-beta, -alpha]] must be Hurwitz, its largest eigenvalue real part "
                        f"is {re:.6g}")


def solve_lyapunov(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """P solving P A + Aᵀ P = −Q (eq. 12), symmetrized; scipy's Bartels–Stewart solver."""
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -Q)
    return 0.5 * (P + P.T)


def error_gains(alpha, beta, Q, n: int, *, who: str):
    """Check α, β, Q and return (α, β, A, P, Q) as matrices."""
    a = as_matrix(alpha, n, "alpha", who=who)
    b = as_matrix(beta, n, "beta", who=who)
    check_positive_definite(a, "alpha", who=who)
    check_positive_definite(b, "beta", who=who)
    A = error_matrix(a, b)
    check_hurwitz(A, who=who)
    q = as_matrix(Q, 2 * n, "Q", who=who)
    check_positive_definite(q, "Q", who=who, symmetric=True)
    P = solve_lyapunov(A, q)
    check_positive_definite(P, "P (the Lyapunov solution)", who=who)
    return a, b, A, P, q
