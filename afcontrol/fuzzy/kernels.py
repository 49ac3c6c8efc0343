"""Numba kernels of the fuzzy approximators (paper eqs. 17, 20, 37, 47).

Every function is ``@numba.njit(cache=True)``, works on preallocated arrays and
allocates nothing, so it can be called from Python and from inside another
njit function (a controller's step). The array arguments are the padded
rule-base layout of :class:`afcontrol.fuzzy.rulebase.RuleBase`:

* ``centres``, ``inv_widths``: (J, Lmax) float64, input j's sets in the first
  ``nlev[j]`` columns (the padding is never read);
* ``nlev``: (J,) int64, true level count of each input;
* ``group_inputs``: (G, k) int64, the inputs of each rule group;
* ``group_outputs``: (G, m) int64, the estimator output fed by column j of
  each group's weights;
* ``theta``: (G, R, m) float64 weights, ``R = Lmax**k``;
* ``F``: (G, R) float64 basis.

The kernels do not check shapes; :class:`RuleBase` does.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["adapt_into", "basis_into", "estimate_adapt_into", "estimate_into", "normalized_into"]


@numba.njit(cache=True)
def normalized_into(x, centres, inv_widths, nlev, mu):  # pragma: no cover - compiled
    """Stable normalized Gaussian memberships of every input (eq. 47).

    ``mu[j, l] = exp(-(z_l - z_m)) / Σ_i exp(-(z_i - z_m))`` with
    ``z_l = ((x_j - c_{j,l}) · inv_w_{j,l})²`` and ``m = argmin z`` for
    ``l < nlev[j]``, exactly 0 for the padded levels. Same arithmetic as
    :meth:`afcontrol.fuzzy.membership.GaussianSets.normalized` (see that
    module's docstring): ``z_l - z_m = (d_l - d_m)(d_l + d_m)`` with the gap
    ``d_l - d_m`` formed without cancellation, so the result is finite for
    every finite x. A non-finite ``x[j]`` gives nan in row j.

    Args:
        x: Input point, shape (J,), float64.
        centres: Shape (J, Lmax).
        inv_widths: Reciprocal widths, shape (J, Lmax).
        nlev: Levels per input, shape (J,), int64.
        mu: Output, shape (J, Lmax), overwritten.
    """
    n_in = x.shape[0]
    lmax = mu.shape[1]
    # Row mu[j] first holds the signed reciprocal widths s_l/w_l, with
    # s_l = sign(x - c_l), so that d_l = |x - c_l|/w_l = x·s_l/w_l - c_l·s_l/w_l;
    # then it is overwritten, level by level, with the weights exp(-(z_l - z_m)).
    for j in range(n_in):
        nl = nlev[j]
        xj = x[j]
        if not math.isfinite(xj):
            for l in range(nl):
                mu[j, l] = np.nan
        else:
            siw = mu[j]
            for l in range(nl):
                siw[l] = inv_widths[j, l] if xj >= centres[j, l] else -inv_widths[j, l]
            # argmin of d by a scan on the signs of the gaps
            m = 0
            for l in range(1, nl):
                gap = xj * (siw[l] - siw[m]) - (centres[j, l] * siw[l] - centres[j, m] * siw[m])
                if gap < 0.0:
                    m = l
            siw_m = siw[m]
            sciw_m = centres[j, m] * siw_m
            d_m = abs(xj - centres[j, m]) * inv_widths[j, m]
            total = 0.0
            for l in range(nl):
                s_l = siw[l]
                gap = xj * (s_l - siw_m) - (centres[j, l] * s_l - sciw_m)
                if gap > 0.0:
                    d_l = abs(xj - centres[j, l]) * inv_widths[j, l]
                    w = math.exp(-(gap * (d_l + d_m)))  # z_l - z_m >= 0
                else:
                    w = 1.0
                siw[l] = w
                total += w
            for l in range(nl):
                mu[j, l] = mu[j, l] / total
        for l in range(nl, lmax):
            mu[j, l] = 0.0


@numba.njit(cache=True)
def basis_into(x, centres, inv_widths, nlev, group_inputs, mu_scratch, out):  # pragma: no cover
    """Fuzzy basis of every rule group, eq. (17), as a Kronecker product.

    For group g with inputs ``group_inputs[g] = (j_1, ..., j_k)``,
    ``out[g] = μ̄_{j_1} ⊗ ... ⊗ μ̄_{j_k}`` (np.kron order, last input fastest)
    over the padded level axis; rules that use a padded level get exactly 0.

    Args:
        x: Input point, shape (J,), float64.
        centres: Shape (J, Lmax).
        inv_widths: Shape (J, Lmax).
        nlev: Shape (J,), int64.
        group_inputs: Shape (G, k), int64.
        mu_scratch: Scratch, shape (J, Lmax), overwritten with the normalized
            memberships.
        out: Output, shape (G, Lmax**k), overwritten.
    """
    normalized_into(x, centres, inv_widths, nlev, mu_scratch)
    lmax = mu_scratch.shape[1]
    n_groups = group_inputs.shape[0]
    k = group_inputs.shape[1]
    for g in range(n_groups):
        out[g, 0] = 1.0
        size = 1
        for t in range(k):
            j = group_inputs[g, t]
            # Expand in place, from the back: entry idx moves to idx*lmax + l >= idx.
            for idx in range(size - 1, -1, -1):
                val = out[g, idx]
                base = idx * lmax
                for l in range(lmax - 1, -1, -1):
                    out[g, base + l] = val * mu_scratch[j, l]
            size *= lmax


@numba.njit(cache=True)
def estimate_into(theta, F, group_outputs, fhat):  # pragma: no cover - compiled
    """Fuzzy estimate ``f̂ = θᵀ F`` (eq. 20), summed over rule groups.

    ``fhat[i] = Σ_g Σ_r θ[g, r, j] F[g, r]`` over the (g, j) with
    ``group_outputs[g, j] == i``.

    Args:
        theta: Weights, shape (G, R, m).
        F: Basis, shape (G, R).
        group_outputs: Shape (G, m), int64, values in [0, n).
        fhat: Output, shape (n,), zeroed then accumulated.
    """
    for i in range(fhat.shape[0]):
        fhat[i] = 0.0
    n_groups = theta.shape[0]
    n_rules = theta.shape[1]
    m = theta.shape[2]
    for g in range(n_groups):
        for j in range(m):
            acc = 0.0
            for r in range(n_rules):
                acc += theta[g, r, j] * F[g, r]
            fhat[group_outputs[g, j]] += acc


@numba.njit(cache=True)
def adapt_into(theta, F, group_outputs, delta, gain):  # pragma: no cover - compiled
    """One explicit-Euler step of the adaptation law θ̇ = η F δᵀ (eq. 37).

    ``θ[g, r, j] += gain · F[g, r] · δ[group_outputs[g, j]]``, with
    ``gain = η · Δt`` for a control period Δt (s) and adaptation rate η.

    Args:
        theta: Weights, shape (G, R, m), updated in place.
        F: Basis, shape (G, R).
        group_outputs: Shape (G, m), int64.
        delta: Filtered error δ = [P21 P22] S (eq. 31), shape (n,).
        gain: η · Δt, float.
    """
    n_groups = theta.shape[0]
    n_rules = theta.shape[1]
    m = theta.shape[2]
    for g in range(n_groups):
        for r in range(n_rules):
            gf = gain * F[g, r]
            for j in range(m):
                theta[g, r, j] += gf * delta[group_outputs[g, j]]


@numba.njit(cache=True, fastmath={"reassoc", "contract"})
def estimate_adapt_into(theta, F, group_outputs, delta, gain, fhat):  # pragma: no cover - compiled
    """f̂ = θᵀF with the current θ, then θ += gain·F δᵀ, in one pass; returns ‖θ‖ (Frobenius) after the update.

    Equivalent to :func:`estimate_into` followed by :func:`adapt_into`, but θ is
    read once, in memory order. The sums may be reassociated (vectorized), so
    f̂ can differ from the plain loop in the last bits; the update of each θ
    entry is exact. ``gain = 0`` leaves θ unchanged.

    Args:
        theta: Weights, shape (G, R, m), updated in place.
        F: Basis, shape (G, R).
        group_outputs: Shape (G, m), int64.
        delta: Filtered error, shape (n,).
        gain: η · Δt.
        fhat: Output, shape (n,), overwritten.
    """
    for i in range(fhat.shape[0]):
        fhat[i] = 0.0
    n_groups = theta.shape[0]
    n_rules = theta.shape[1]
    m = theta.shape[2]
    sq = 0.0
    gd = np.empty(m)
    acc = np.empty(m)
    for g in range(n_groups):
        for j in range(m):
            gd[j] = gain * delta[group_outputs[g, j]]
            acc[j] = 0.0
        for r in range(n_rules):
            f = F[g, r]
            for j in range(m):
                th = theta[g, r, j]
                acc[j] += th * f
                th += gd[j] * f
                theta[g, r, j] = th
                sq += th * th
        for j in range(m):
            fhat[group_outputs[g, j]] += acc[j]
    return np.sqrt(sq)
