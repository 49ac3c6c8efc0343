"""Numba kernels of the fuzzy approximators (paper eqs. 17, 20, 37, 47).

Every kernel is ``@numba.njit(cache=True)``, works on preallocated arrays and
allocates nothing, so it can be called from Python and from inside another njit
function (a controller's step); :func:`outer_work_size` is a plain helper. The
array arguments are the padded rule-base layout of
:class:`afcontrol.fuzzy.rulebase.RuleBase`:

* ``centres``, ``inv_widths``: (J, Lmax) float64, input j's sets in the first
  ``nlev[j]`` columns (the padding is never read);
* ``nlev``: (J,) int64, true level count of each input;
* ``group_inputs``: (G, k) int64, the inputs of each rule group;
* ``group_outputs``: (G, m) int64, the estimator output fed by column j of
  each group's weights;
* ``theta``: (G, R, m) float64 weights, ``R = Lmax**k`` (``theta_t`` of
  :func:`estimate_adapt_t_into`: the same weights stored transposed, (G, m, R),
  the layout the adaptive controller keeps);
* ``F``: (G, R) float64 basis.

The kernels do not check shapes; :class:`RuleBase` does.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["adapt_into", "basis_into", "estimate_adapt_t_into", "estimate_into", "kron_into", "normalized_into",
           "outer_basis_into", "outer_work_size"]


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


@numba.njit(cache=True, inline="always")
def kron_into(mu, inputs, out):  # pragma: no cover - compiled
    """``out[:Lmax**k] = μ̄_{inputs[0]} ⊗ ... ⊗ μ̄_{inputs[k-1]}`` (np.kron order) over the padded level axis.

    Args:
        mu: Normalized memberships, shape (J, Lmax) (see :func:`normalized_into`).
        inputs: The k inputs, shape (k,), int64 (k = 0 gives ``out[0] = 1``).
        out: Output, at least Lmax**k entries; the first Lmax**k are overwritten.

    Returns:
        Lmax**k, the number of entries written.
    """
    lmax = mu.shape[1]
    out[0] = 1.0
    size = 1
    for t in range(inputs.shape[0]):
        j = inputs[t]
        # Expand in place, from the back: entry idx moves to idx*lmax + l >= idx.
        for idx in range(size - 1, -1, -1):
            val = out[idx]
            base = idx * lmax
            for l in range(lmax - 1, -1, -1):
                out[base + l] = val * mu[j, l]
        size *= lmax
    return size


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
    for g in range(group_inputs.shape[0]):
        kron_into(mu_scratch, group_inputs[g], out[g])


def outer_work_size(lmax: int, k: int) -> int:
    """Length of the ``work`` scratch of :func:`outer_basis_into` for groups of k inputs with Lmax levels."""
    return lmax ** (k // 2) + lmax ** (k - k // 2)


@numba.njit(cache=True, inline="always")
def _outer_into(a, na, b, nb, row):  # pragma: no cover - compiled
    """``row[ia·nb + ib] = a[ia] · b[ib]``: the Kronecker product of two vectors, the inner loop contiguous."""
    for ia in range(na):
        fa = a[ia]
        base = ia * nb
        for ib in range(nb):
            row[base + ib] = fa * b[ib]


@numba.njit(cache=True)
def outer_basis_into(mu, group_inputs, work, out):  # pragma: no cover - compiled
    """Fuzzy basis of every rule group, eq. (17), from the normalized memberships, as an outer product.

    With ``h = k // 2``, ``a = μ̄_{j_1} ⊗ ... ⊗ μ̄_{j_h}`` and
    ``b = μ̄_{j_{h+1}} ⊗ ... ⊗ μ̄_{j_k}``, ``out[g] = a ⊗ b``: the entries of
    :func:`basis_into` (np.kron order), each the product of the same k
    memberships, grouped as (first h)·(last k − h); for k = 2 (per_joint) that
    is the same product, for larger k it may differ in the last bit. The
    inner loop runs over the Lmax**(k−h) entries of b, contiguously (25 for the
    paper's full grid).

    Args:
        mu: Normalized memberships, shape (J, Lmax), from :func:`normalized_into`.
        group_inputs: Shape (G, k), int64.
        work: Scratch, at least :func:`outer_work_size` (Lmax, k) entries
            (unused when k = 2).
        out: Output, shape (G, Lmax**k), overwritten.
    """
    k = group_inputs.shape[1]
    h = k // 2
    lmax = mu.shape[1]
    for g in range(group_inputs.shape[0]):
        if k == 2:  # per_joint: a and b are two rows of mu
            _outer_into(mu[group_inputs[g, 0]], lmax, mu[group_inputs[g, 1]], lmax, out[g])
        else:
            na = kron_into(mu, group_inputs[g, :h], work)
            b = work[na:]
            nb = kron_into(mu, group_inputs[g, h:], b)
            _outer_into(work, na, b, nb, out[g])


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
def estimate_adapt_t_into(theta_t, F, group_outputs, delta, gain, fhat):  # pragma: no cover - compiled
    """f̂ = θᵀF with the current θ, then θ += gain·F δᵀ, in one pass; returns ‖θ‖ (Frobenius) after the update.

    Equivalent to :func:`estimate_into` followed by :func:`adapt_into`, with
    the weights stored transposed, ``theta_t[g, j, r] = θ[g, r, j]``: each
    output's weights are contiguous, so the loop over rules streams one row of
    θ and the basis (about 1.8x faster than one pass over the (G, R, m)
    layout for the paper's two-joint grid, whose m = 2 columns interleave). The
    sums may be reassociated (vectorized), so f̂ can differ from the plain loop
    in the last bits; ``gain = 0`` leaves θ unchanged.

    Args:
        theta_t: Weights, shape (G, m, R), updated in place.
        F: Basis, shape (G, R).
        group_outputs: Shape (G, m), int64.
        delta: Filtered error, shape (n,).
        gain: η · Δt.
        fhat: Output, shape (n,), overwritten.
    """
    for i in range(fhat.shape[0]):
        fhat[i] = 0.0
    sq = 0.0
    for g in range(theta_t.shape[0]):
        Fg = F[g]
        for j in range(theta_t.shape[1]):
            o = group_outputs[g, j]
            gd = gain * delta[o]
            row = theta_t[g, j]
            acc = 0.0
            for r in range(row.shape[0]):
                f = Fg[r]
                th = row[r]
                acc += th * f
                th += gd * f
                row[r] = th
                sq += th * th
            fhat[o] += acc
    return np.sqrt(sq)
