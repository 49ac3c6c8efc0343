"""Gaussian membership functions and the normalized fuzzy basis.

The paper (section 3.3) uses a singleton fuzzifier, product inference and
centre-average defuzzification, so a fuzzy system is ``y = θᵀ ψ(ω)`` (eq. 16)
with the fuzzy basis

    ψ_l = Π_j μ_j^{l_j}(ω_j) / Σ_i Π_j μ_j^{i_j}(ω_j),      l = 1..N      (eq. 17)

and, in the simulations of section 4, Gaussian membership functions

    μ_j(x) = exp(-((x - c_j) / w_j)²)                                  (eq. 47)

with five levels NB, NS, ZO, PS, PB centred at -π/6, -π/12, 0, π/12, π/6 and
width w = π/24.

Key fact (factorization). When the rules form a *full grid* (rule
``l = (l_1, ..., l_k)`` uses level ``l_j`` of input ``j``, every combination
present), the denominator of eq. (17) factorizes,
``Σ_i Π_j μ_j^{i_j}(x_j) = Π_j Σ_{l_j} μ_j^{l_j}(x_j)``, so the basis is the
Kronecker product of the per-input *normalized* memberships::

    ψ = μ̄_1 ⊗ μ̄_2 ⊗ ... ⊗ μ̄_k,      μ̄_j = μ_j / Σ_l μ_j^l.

The order is numpy's ``np.kron`` order: the LAST input varies fastest, i.e.
rule index ``r = Σ_t l_t · Π_{s>t} L_s``.

This is what makes the basis computable stably. Written literally, eq. (17)
underflows to 0/0 = nan as soon as every product is below the smallest float
(a few widths away from all centres: exp(-746) == 0). Each factor μ̄_j instead
is evaluated with the log-sum-exp shift: with ``z_l = ((x - c_l)/w_l)²`` and
m = argmin_l z_l,

    μ̄_l = exp(-(z_l - z_m)) / Σ_i exp(-(z_i - z_m)),

whose largest term is exactly 1, so the result is finite and sums to 1 for
every finite x. The shift ``z_l - z_m = (d_l - d_m)(d_l + d_m)`` with
``d = |x - c|/w`` is formed without cancellation: writing
``d_l = x·(s_l/w_l) - c_l·(s_l/w_l)`` with ``s_l = sign(x - c_l)``, the x terms
of ``d_l - d_m`` cancel exactly when both levels lie on the same side of x and
have the same width, so ``d_l - d_m = s (c_m - c_l)/w`` keeps the centres'
information even when ``x - c_l`` rounds to x (|x| ≫ |c|). The argmin m is
found from the signs of these differences, and a difference that overflows is
+inf and gives exactly 0, its correct limit. Far from every centre the basis
therefore becomes the one-hot vector of the level whose z grows slowest: the
widest set, and among equally wide sets the nearest centre.

For this to hold for every finite x (up to ±1.8e308) the sets are kept in a
sane range: |c| <= :data:`MAX_CENTRE` = 1e150 and w >= :data:`MIN_WIDTH` =
1e-150, so that c/w is finite.

:func:`literal_basis` keeps the literal eq. (17) for tests; :func:`kron_basis`
is the stable numpy reference. The numba kernels used in the control loop are
in :mod:`afcontrol.fuzzy.kernels` and implement the same arithmetic.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from afcontrol.errors import ConfigError, DimensionError

__all__ = ["MAX_CENTRE", "MIN_WIDTH", "PAPER_LABELS", "GaussianSets", "kron_basis", "literal_basis"]

#: Smallest accepted width (with MAX_CENTRE, keeps c/w finite).
MIN_WIDTH = 1e-150

#: Largest accepted centre magnitude.
MAX_CENTRE = 1e150

#: Labels of the paper's five levels (section 4).
PAPER_LABELS = ("NB", "NS", "ZO", "PS", "PB")


def _fmt(values: ArrayLike) -> str:
    """Format numbers as ``[a, b, ...]`` with full float precision, for messages."""
    return "[" + ", ".join(repr(float(v)) for v in np.ravel(values)) + "]"


def _as_float_array(value: object, what: str) -> NDArray[np.float64]:
    try:
        return np.array(value, dtype=np.float64)  # a copy, owned by the caller
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"GaussianSets: {what} must be real numbers, got {value!r}") from exc


@dataclass(frozen=True, eq=False)
class GaussianSets:
    """The Gaussian fuzzy sets (levels) of ONE input variable, eq. (47).

    ``μ_l(x) = exp(-((x - c_l) / w_l)²)`` for ``l = 0..L-1``.

    Attributes:
        centres: Centres ``c``, shape (L,), strictly increasing, finite and at
            most :data:`MAX_CENTRE` in magnitude, in the unit of the input
            (rad, rad/s or rad/s² for the paper's inputs).
        widths: Widths ``w``, shape (L,), positive, finite and at least
            :data:`MIN_WIDTH`, same unit as the centres. A scalar given at
            construction is broadcast to all levels.
        labels: Optional names of the levels, one per level (e.g. "NB").

    Both arrays are stored as read-only float64 copies.

    Raises:
        DimensionError: If centres are not 1-D, or widths/labels do not have
            one entry per level.
        ConfigError: If there is no level, a centre is not finite or too
            large, centres are not strictly increasing, or a width is not
            positive and finite or is below MIN_WIDTH.
    """

    centres: NDArray[np.float64]
    widths: NDArray[np.float64]
    labels: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        centres = _as_float_array(self.centres, "centres")
        if centres.ndim != 1:
            raise DimensionError(
                f"GaussianSets: centres must be a 1-D array, got shape {centres.shape}"
            )
        levels = centres.shape[0]
        if levels < 1:
            raise ConfigError("GaussianSets: need at least 1 level, got 0 centres")
        if not np.all(np.isfinite(centres)):
            raise ConfigError(f"GaussianSets: centres must be finite, got {_fmt(centres)}")
        if np.any(np.abs(centres) > MAX_CENTRE):
            raise ConfigError(
                f"GaussianSets: centres must have magnitude at most {MAX_CENTRE!r}, "
                f"got {_fmt(centres)}"
            )
        if np.any(np.diff(centres) <= 0.0):
            raise ConfigError(
                f"GaussianSets: centres must be strictly increasing, got {_fmt(centres)}"
            )

        widths = _as_float_array(self.widths, "widths")
        if widths.ndim == 0:
            widths = np.full(levels, float(widths))
        elif widths.shape != (levels,):
            raise DimensionError(
                f"GaussianSets: expected widths of shape ({levels},) or a scalar, "
                f"got {widths.shape}"
            )
        if not np.all(np.isfinite(widths) & (widths > 0.0)):
            raise ConfigError(
                f"GaussianSets: widths must be positive and finite, got {_fmt(widths)}"
            )
        if np.any(widths < MIN_WIDTH):
            raise ConfigError(
                f"GaussianSets: widths must be at least {MIN_WIDTH!r}, got {_fmt(widths)}"
            )

        labels = self.labels
        if labels is not None:
            if isinstance(labels, str):
                labels = (labels,)
            labels = tuple(labels)
            if len(labels) != levels:
                raise DimensionError(
                    f"GaussianSets: expected {levels} labels (one per level), got {len(labels)}"
                )
            if not all(isinstance(s, str) for s in labels):
                raise ConfigError(f"GaussianSets: labels must be strings, got {labels!r}")
            if len(set(labels)) != levels:
                raise ConfigError(f"GaussianSets: labels must be unique, got {labels!r}")

        centres.flags.writeable = False
        widths.flags.writeable = False
        inv_widths = 1.0 / widths
        inv_widths.flags.writeable = False
        object.__setattr__(self, "centres", centres)
        object.__setattr__(self, "widths", widths)
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "_inv_widths", inv_widths)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def paper(cls) -> GaussianSets:
        """The five sets of the paper's simulations (section 4, eq. 47).

        Returns:
            Levels NB, NS, ZO, PS, PB with centres -π/6, -π/12, 0, π/12, π/6
            and the common width π/24.
        """
        pi = math.pi
        return cls(
            centres=np.array([-pi / 6, -pi / 12, 0.0, pi / 12, pi / 6]),
            widths=pi / 24,
            labels=PAPER_LABELS,
        )

    @classmethod
    def spread(
        cls, lo: float, hi: float, levels: int = 5, labels: Sequence[str] | None = None
    ) -> GaussianSets:
        """Evenly spaced sets covering ``[lo, hi]``.

        The centres are ``np.linspace(lo, hi, levels)`` and every width equals
        the centre spacing ``(hi - lo) / (levels - 1)``, so neighbouring sets
        cross at μ = exp(-1/4) ≈ 0.78. (The paper's sets are narrower: width
        π/24 for a spacing of π/12; use :meth:`paper` for those.)

        Args:
            lo: Lowest centre, in the unit of the input.
            hi: Highest centre, ``hi > lo``.
            levels: Number of sets, at least 2.
            labels: Optional names, one per level.

        Returns:
            The sets.

        Raises:
            ConfigError: If lo, hi are not finite with ``lo < hi``, or if
                ``levels`` is not an integer >= 2.
        """
        if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 2:
            raise ConfigError(
                f"GaussianSets.spread: levels must be an integer >= 2, got {levels!r}"
            )
        lo_f, hi_f = float(lo), float(hi)
        if not (math.isfinite(lo_f) and math.isfinite(hi_f) and lo_f < hi_f):
            raise ConfigError(
                f"GaussianSets.spread: need finite lo < hi, got lo={lo_f!r}, hi={hi_f!r}"
            )
        levels = int(levels)
        return cls(
            centres=np.linspace(lo_f, hi_f, levels),
            widths=(hi_f - lo_f) / (levels - 1),
            labels=None if labels is None else tuple(labels),
        )

    # ------------------------------------------------------------------ properties
    @property
    def levels(self) -> int:
        """Number of sets L."""
        return int(self.centres.shape[0])

    @property
    def inv_widths(self) -> NDArray[np.float64]:
        """Reciprocal widths ``1/w``, shape (L,), read-only."""
        return self._inv_widths  # type: ignore[attr-defined]

    # ------------------------------------------------------------------ evaluation
    def membership(self, x: ArrayLike) -> NDArray[np.float64]:
        """Literal memberships μ_l(x) = exp(-((x - c_l)/w_l)²), eq. (47).

        No stabilization: far from every centre all values underflow to 0.

        Args:
            x: Input value(s), any shape S, unit of the centres.

        Returns:
            Array of shape S + (L,), values in [0, 1].
        """
        x = np.asarray(x, dtype=np.float64)
        with np.errstate(over="ignore"):
            d = (x[..., None] - self.centres) / self.widths
            return np.exp(-(d * d))

    def normalized(self, x: ArrayLike) -> NDArray[np.float64]:
        """Normalized memberships μ̄_l = μ_l / Σ_i μ_i, computed stably.

        Uses ``μ̄_l = exp(-(z_l - min z)) / Σ_i exp(-(z_i - min z))`` with
        ``z_l = ((x - c_l)/w_l)²``, the differences being formed without
        cancellation or overflow (see the module docstring), so the result is
        finite, in [0, 1] and sums to 1 for every finite x, ±1e300 included.

        Args:
            x: Input value(s), any shape S, unit of the centres.

        Returns:
            Array of shape S + (L,). Entries are nan where x is not finite.
        """
        x = np.asarray(x, dtype=np.float64)
        finite = np.isfinite(x)
        xs = np.where(finite, x, 0.0)
        c, iw = self.centres, self.inv_widths
        with np.errstate(over="ignore", invalid="ignore"):
            # Signed reciprocal widths s_l / w_l with s_l = sign(x - c_l): then
            # d_l = |x - c_l| / w_l = x (s_l/w_l) - c_l (s_l/w_l).
            siw = np.where(xs[..., None] >= c, iw, -iw)
            sciw = c * siw

            def gap(j: int, m: NDArray[np.int64]) -> NDArray[np.float64]:
                """d_j - d_m without cancellation.

                The x terms cancel exactly when both levels lie on the same
                side of x and have the same width.
                """
                siw_m = np.take_along_axis(siw, m[..., None], axis=-1)[..., 0]
                sciw_m = np.take_along_axis(sciw, m[..., None], axis=-1)[..., 0]
                return xs * (siw[..., j] - siw_m) - (sciw[..., j] - sciw_m)

            m = np.zeros(xs.shape, dtype=np.int64)  # argmin of d, by a scan
            for j in range(1, self.levels):
                m = np.where(gap(j, m) < 0.0, j, m)
            d = np.abs(xs[..., None] - c) * iw
            d_m = np.take_along_axis(d, m[..., None], axis=-1)
            weights = np.empty(xs.shape + (self.levels,))
            for j in range(self.levels):
                g = gap(j, m)
                excess = g * (d[..., j] + d_m[..., 0])  # z_j - z_m >= 0
                weights[..., j] = np.where(g > 0.0, np.exp(-np.where(g > 0.0, excess, 0.0)), 1.0)
        mu = weights / np.sum(weights, axis=-1, keepdims=True)
        return np.where(finite[..., None], mu, np.nan)

    # ------------------------------------------------------------------ dunder
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GaussianSets):
            return NotImplemented
        return (
            np.array_equal(self.centres, other.centres)
            and np.array_equal(self.widths, other.widths)
            and self.labels == other.labels
        )

    def __hash__(self) -> int:
        return hash((self.centres.tobytes(), self.widths.tobytes(), self.labels))

    def __repr__(self) -> str:
        labels = "" if self.labels is None else f", labels={self.labels!r}"
        return f"GaussianSets(centres={_fmt(self.centres)}, widths={_fmt(self.widths)}{labels})"


def _check_point(
    x: ArrayLike, sets_list: Sequence[GaussianSets], where: str
) -> NDArray[np.float64]:
    x = np.asarray(x, dtype=np.float64)
    k = len(sets_list)
    if k < 1:
        raise DimensionError(f"{where}: need at least one GaussianSets, got 0")
    if x.shape != (k,):
        raise DimensionError(f"{where}: expected x of shape ({k},), got {x.shape}")
    return x


def literal_basis(x: ArrayLike, sets_list: Sequence[GaussianSets]) -> NDArray[np.float64]:
    """The fuzzy basis of eq. (17), written literally (for tests).

    ``ψ_l = Π_j μ_j^{l_j}(x_j) / Σ_i Π_j μ_j^{i_j}(x_j)`` over the full grid of
    levels, with no stabilization: the products underflow a few widths away
    from the centres and the result is then nan (0/0).

    Args:
        x: One input point, shape (k,).
        sets_list: The k input variables' sets; input j has L_j levels.

    Returns:
        ψ, shape (Π_j L_j,), in np.kron order (last input varies fastest);
        all nan where the denominator is 0.

    Raises:
        DimensionError: If x does not have one entry per set.
    """
    x = _check_point(x, sets_list, "literal_basis")
    products = np.ones(1)
    for xj, sets in zip(x, sets_list):
        products = np.kron(products, sets.membership(xj))  # Π_j μ_j^{l_j}(x_j)
    with np.errstate(invalid="ignore", divide="ignore"):
        return products / np.sum(products)


def kron_basis(x: ArrayLike, sets_list: Sequence[GaussianSets]) -> NDArray[np.float64]:
    """The fuzzy basis of eq. (17), computed stably as μ̄_1 ⊗ ... ⊗ μ̄_k.

    Numpy reference for the numba kernel
    :func:`afcontrol.fuzzy.kernels.basis_into`.

    Args:
        x: One input point, shape (k,), finite.
        sets_list: The k input variables' sets; input j has L_j levels.

    Returns:
        ψ, shape (Π_j L_j,), in np.kron order (last input varies fastest);
        entries in [0, 1], summing to 1.

    Raises:
        DimensionError: If x does not have one entry per set.
    """
    x = _check_point(x, sets_list, "kron_basis")
    psi = np.ones(1)
    for xj, sets in zip(x, sets_list):
        psi = np.kron(psi, sets.normalized(xj))
    return psi
