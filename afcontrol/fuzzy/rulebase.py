"""Rule-base layouts of one fuzzy estimator (paper section 3.4, eqs. 16-21).

The paper splits the uncertainty as ``f = f¹(q, q̇) + f²(q, q̈)`` (eq. 18) and
approximates each part with one fuzzy system, ``f̂¹ = θ¹ᵀ F¹(q, q̇)`` and
``f̂² = θ²ᵀ F²(q, q̈)`` (eq. 20). One :class:`RuleBase` describes ONE such
estimator: its input is ``x = [first n, second n]`` (e.g. ``[q, q̇]``), so
J = 2n inputs, and its output is f̂ ∈ R^n.

Rules are organised in G groups; group g sees k inputs ``group_inputs[g]``,
owns a full grid of rules over them (its basis is the Kronecker product of the
inputs' normalized memberships, see :mod:`afcontrol.fuzzy.membership`) and
weights ``θ[g]`` of shape (R, m) whose column j feeds output
``group_outputs[g, j]``:

* ``"full"`` (the paper): G = 1 group over all J inputs, m = n outputs,
  Π_j L_j rules; θ[0] is the paper's (N, n) matrix θ.
* ``"per_joint"`` (decoupled): G = n groups, group i sees (x_i, x_{n+i}) and
  feeds output i only (m = 1), L_i · L_{n+i} rules each.
* ``"coupled"``: G = n(2n − 1) groups of two inputs, m = 1: output i owns its
  per-joint group and, for every other joint j, (x_i, x_j) and (x_i, x_{n+j})
  (:func:`layout_groups`): an additive expansion in pairs that sees the other
  joints' states, which a random per-link error couples into f_i (M0⁻¹ΔM is
  then not diagonal). 25 n(2n − 1) rules with five levels: 2275 on 7 joints.

Sizes with five levels per input (the paper's NB..PB):

===  ===  =======================  =================  ========================
 n    J   full: 5^(2n) rules        per_joint: 25 n    coupled: 25 n (2n − 1)
===  ===  =======================  =================  ========================
 1    2   25                        25                 25
 2    4   625 (the paper)           50                 150
 3    6   15 625                    75                 375
 4    8   390 625 (refused)         100                700
 5   10   9 765 625 (refused)       125                1 125
 6   12   244 140 625 (refused)     150                1 650
 7   14   6 103 515 625 (refused)   175                2 275
===  ===  =======================  =================  ========================

"refused" means above the default ``max_rules = 20_000``: the full grid grows
as 5^(2n) and is only usable for small arms; use ``layout='per_joint'`` there.

Storage is padded for numba: every input's sets are padded to Lmax levels
(padded levels have membership exactly 0 and are excluded from the
normalization) and every group stores R = Lmax**k rules; rules that use a
padded level have basis 0. With equal level counts nothing is padded.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from afcontrol.errors import ConfigError, DimensionError
from afcontrol.fuzzy import kernels
from afcontrol.fuzzy.membership import GaussianSets

__all__ = ["DEFAULT_MAX_RULES", "LAYOUTS", "RuleBase", "count_rules", "layout_groups"]

#: The accepted layout names.
LAYOUTS = ("full", "per_joint", "coupled")

#: Default cap on the number of rules stored per group.
DEFAULT_MAX_RULES = 20_000


def available_memory() -> int:
    """Bytes of memory available now (Linux ``MemAvailable``; else the physical memory; else unbounded)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        import os

        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        return 1 << 62


def _gb(nbytes: int) -> str:
    return f"{nbytes / 1e9:.3g} GB" if nbytes >= 1e9 else f"{nbytes / 1e6:.3g} MB"


def _check_layout(layout: object) -> str:
    if not isinstance(layout, str) or layout not in LAYOUTS:
        raise ConfigError(f"layout must be 'full', 'per_joint' or 'coupled', got {layout!r}")
    return layout


def _check_n(n: object, where: str) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ConfigError(f"{where}: n must be a positive integer (joint count), got {n!r}")
    return int(n)


def layout_groups(n: int, layout: str) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The rule groups of a layout: ``(group_inputs (G, k), group_outputs (G, m))``, int64.

    Input indices refer to ``x = [first n, second n]`` (``[q, q̇]`` or ``[q, q̈]``).

    * ``"full"``: G = 1, k = 2n, m = n: one group over every input, feeding every output.
    * ``"per_joint"``: G = n, k = 2, m = 1: group i is (x_i, x_{n+i}) → output i.
    * ``"coupled"``: G = n(2n − 1), k = 2, m = 1: output i owns its per-joint group
      (x_i, x_{n+i}), then (x_i, x_j) and (x_i, x_{n+j}) for every other joint j in
      increasing order: f̂_i = g_ii(q_i, y_i) + Σ_{j≠i} [g_ij(q_i, q_j) + h_ij(q_i, y_j)], an
      additive (second-order ANOVA) expansion that sees the other joints' positions and
      velocities (F¹) or accelerations (F²), which a random per-link error couples in.
    """
    n = _check_n(n, "layout_groups")
    layout = _check_layout(layout)
    if layout == "full":
        return np.arange(2 * n, dtype=np.int64)[None, :], np.arange(n, dtype=np.int64)[None, :]
    pairs = []
    for i in range(n):
        pairs.append((i, n + i))
        if layout == "coupled":
            others = [j for j in range(n) if j != i]
            pairs += [(i, j) for j in others] + [(i, n + j) for j in others]
    gi = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    return gi, gi[:, :1].copy()


def count_rules(n: int, layout: str, levels: int = 5) -> int:
    """Documented rule count of one estimator with ``levels`` sets per input.

    Computed with Python integers, without building anything.

    Args:
        n: Joint count (the estimator has J = 2n inputs).
        layout: "full", "per_joint" or "coupled".
        levels: Sets per input (5 in the paper).

    Returns:
        ``levels**(2n)`` for "full", ``n * levels**2`` for "per_joint",
        ``n (2n − 1) levels**2`` for "coupled".

    Raises:
        ConfigError: On a bad n, layout or level count.
    """
    n = _check_n(n, "count_rules")
    layout = _check_layout(layout)
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 1:
        raise ConfigError(f"count_rules: levels must be a positive integer, got {levels!r}")
    levels = int(levels)
    if layout == "full":
        return levels ** (2 * n)
    return (n if layout == "per_joint" else n * (2 * n - 1)) * levels**2


def _readonly(a: NDArray) -> NDArray:
    a.flags.writeable = False
    return a


class RuleBase:
    """Rule-base layout of one fuzzy estimator f̂ = θᵀ F(x) (eqs. 16, 17, 20).

    Immutable description; the weights θ and the basis F are arrays owned by
    the caller (see :meth:`zeros_theta`, :meth:`basis`).

    Args:
        n: Joint count; the estimator input is x ∈ R^J with J = 2n,
            ``x = [first n, second n]`` (``[q, q̇]`` for F¹, ``[q, q̈]`` for F²).
        layout: "full" (one group, the paper), "per_joint" (n groups) or "coupled"
            (n(2n − 1) groups of two inputs, :func:`layout_groups`).
        sets: J :class:`GaussianSets`, one per input, in the order of x; they
            may have different level counts.
        max_rules: Largest accepted number of stored rules per group,
            R = Lmax**k.

    Attributes:
        n: Joint count.
        layout: Layout name.
        sets: The J sets, a tuple.
        centres: (J, Lmax) float64, read-only, padded centres.
        inv_widths: (J, Lmax) float64, read-only, padded reciprocal widths
            (padding is 0 and never read).
        nlev: (J,) int64, read-only, true level count of each input.
        group_inputs: (G, k) int64, read-only.
        group_outputs: (G, m) int64, read-only.

    Raises:
        ConfigError: On a bad n or layout name, or too many rules.
        DimensionError: If ``sets`` does not hold 2n GaussianSets.
    """

    def __init__(
        self,
        n: int,
        layout: str,
        sets: Sequence[GaussianSets],
        *,
        max_rules: int = DEFAULT_MAX_RULES,
    ) -> None:
        n = _check_n(n, "RuleBase")
        layout = _check_layout(layout)
        if (
            isinstance(max_rules, bool)
            or not isinstance(max_rules, (int, np.integer))
            or max_rules < 1
        ):
            raise ConfigError(f"RuleBase: max_rules must be a positive integer, got {max_rules!r}")
        sets = tuple(sets)
        n_in = 2 * n
        if len(sets) != n_in:
            raise DimensionError(
                f"RuleBase: expected 2n = {n_in} GaussianSets (one per input), got {len(sets)}"
            )
        for j, s in enumerate(sets):
            if not isinstance(s, GaussianSets):
                raise ConfigError(
                    f"RuleBase: sets[{j}] must be a GaussianSets, got {type(s).__name__}"
                )

        nlev = np.array([s.levels for s in sets], dtype=np.int64)
        lmax = int(nlev.max())
        group_inputs, group_outputs = layout_groups(n, layout)
        k = group_inputs.shape[1]

        stored = lmax**k  # Python int: no overflow
        if stored > max_rules:
            if layout == "full":
                raise ConfigError(
                    f"full rule base for {n} joints has {lmax}^{k} = {stored} rules, more than "
                    f"max_rules = {max_rules}; use layout='per_joint' "
                    f"({n} groups of {lmax}^2 = {lmax**2} rules) or pass a larger max_rules"
                )
            raise ConfigError(
                f"{layout} rule base has {lmax}^{k} = {stored} rules per group, more than "
                f"max_rules = {max_rules}; use fewer levels or pass a larger max_rules"
            )

        groups, outputs = group_inputs.shape[0], group_outputs.shape[1]
        need = 8 * groups * stored * (2 * outputs + 1)  # θ (G, R, m) and a copy while packed, F (G, R); bytes
        available = available_memory()
        if need > available:
            raise ConfigError(
                f"{layout} rule base for {n} joints has {lmax}^{k} = {stored} rules per group: its weights and "
                f"basis need about {_gb(need)}, more than the {_gb(available)} of memory available; use "
                + ("layout='per_joint' or " if layout == "full" else "") + "fewer levels"
            )

        centres = np.zeros((n_in, lmax))
        inv_widths = np.zeros((n_in, lmax))
        for j, s in enumerate(sets):
            centres[j, : s.levels] = s.centres
            inv_widths[j, : s.levels] = s.inv_widths

        self.n = n
        self.layout = layout
        self.sets = sets
        self.max_rules = int(max_rules)
        self.centres = _readonly(centres)
        self.inv_widths = _readonly(inv_widths)
        self.nlev = _readonly(nlev)
        self.group_inputs = _readonly(np.ascontiguousarray(group_inputs))
        self.group_outputs = _readonly(np.ascontiguousarray(group_outputs))
        self._lmax = lmax
        self._k = k
        self._n_rules = stored

    # ------------------------------------------------------------------ constructors
    @classmethod
    def uniform(
        cls,
        n: int,
        layout: str,
        first: GaussianSets,
        second: GaussianSets,
        *,
        max_rules: int = DEFAULT_MAX_RULES,
    ) -> RuleBase:
        """Rule base with the same sets on each half of the input.

        Args:
            n: Joint count.
            layout: "full", "per_joint" or "coupled".
            first: Sets of the n first inputs (e.g. q, in rad).
            second: Sets of the n second inputs (e.g. q̇ in rad/s or q̈ in rad/s²).
            max_rules: As in the constructor.

        Returns:
            ``RuleBase(n, layout, [first] * n + [second] * n)``.
        """
        n = _check_n(n, "RuleBase.uniform")
        return cls(n, layout, [first] * n + [second] * n, max_rules=max_rules)

    @classmethod
    def paper(cls, n: int = 2, layout: str = "full", **kwargs: int) -> RuleBase:
        """Rule base with the paper's five sets (eq. 47) on every input.

        Args:
            n: Joint count (2 in the paper).
            layout: "full" (the paper: 625 rules for n = 2) or "per_joint".
            **kwargs: ``max_rules``.

        Returns:
            The rule base.
        """
        s = GaussianSets.paper()
        return cls.uniform(n, layout, s, s, **kwargs)

    # ------------------------------------------------------------------ sizes
    @property
    def n_inputs(self) -> int:
        """J = 2n, the length of the input vector x."""
        return 2 * self.n

    @property
    def n_groups(self) -> int:
        """G, the number of rule groups (1 for "full", n for "per_joint", n(2n − 1) for "coupled")."""
        return int(self.group_inputs.shape[0])

    @property
    def inputs_per_group(self) -> int:
        """k, the inputs of each group (2n for "full", 2 otherwise)."""
        return self._k

    @property
    def n_outputs_per_group(self) -> int:
        """m, the weight columns of each group (n for "full", 1 otherwise)."""
        return int(self.group_outputs.shape[1])

    @property
    def max_levels(self) -> int:
        """Lmax, the padded level count."""
        return self._lmax

    @property
    def n_rules(self) -> int:
        """R = Lmax**k, rules per group as stored (padded rules included)."""
        return self._n_rules

    @property
    def n_active_rules(self) -> int:
        """Σ_g Π_{j in group g} L_j, the true rule count (625 for the paper)."""
        return sum(math.prod(int(self.nlev[j]) for j in row) for row in self.group_inputs)

    @property
    def theta_shape(self) -> tuple[int, int, int]:
        """(G, R, m), the shape of the weights θ."""
        return (self.n_groups, self.n_rules, self.n_outputs_per_group)

    @property
    def basis_shape(self) -> tuple[int, int]:
        """(G, R), the shape of the basis F."""
        return (self.n_groups, self.n_rules)

    def active_rules(self, g: int) -> NDArray[np.int64]:
        """Stored indices of group g's true (unpadded) rules, in np.kron order.

        ``basis(x)[g, active_rules(g)]`` equals
        ``kron_basis(x[group_inputs[g]], [sets[j] for j in group_inputs[g]])``.

        Args:
            g: Group index, 0 <= g < G.

        Returns:
            int64 array of length Π_{j in group g} L_j.
        """
        if not 0 <= g < self.n_groups:
            raise DimensionError(
                f"RuleBase.active_rules: expected 0 <= g < {self.n_groups}, got {g}"
            )
        idx = np.zeros(1, dtype=np.int64)
        for j in self.group_inputs[g]:
            idx = (idx[:, None] * self._lmax + np.arange(self.nlev[j])[None, :]).ravel()
        return idx

    # ------------------------------------------------------------------ arrays
    def zeros_theta(self) -> NDArray[np.float64]:
        """Zero weights θ, shape (G, R, m) = :attr:`theta_shape`."""
        return np.zeros(self.theta_shape)

    def zeros_basis(self) -> NDArray[np.float64]:
        """Zero basis F, shape (G, R) = :attr:`basis_shape`."""
        return np.zeros(self.basis_shape)

    def make_scratch(self) -> NDArray[np.float64]:
        """Scratch for the kernel's normalized memberships, shape (J, Lmax)."""
        return np.zeros((self.n_inputs, self._lmax))

    # ------------------------------------------------------------------ evaluation
    def _point(self, x: ArrayLike, where: str) -> NDArray[np.float64]:
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.shape != (self.n_inputs,):
            raise DimensionError(f"{where}: expected x of shape ({self.n_inputs},), got {x.shape}")
        return x

    @staticmethod
    def _check_out(a: NDArray, shape: tuple[int, ...], name: str, where: str) -> None:
        if not isinstance(a, np.ndarray) or a.shape != shape:
            got = a.shape if isinstance(a, np.ndarray) else type(a).__name__
            raise DimensionError(f"{where}: expected {name} of shape {shape}, got {got}")
        if a.dtype != np.float64 or not a.flags.c_contiguous or not a.flags.writeable:
            what = [w for w, bad in (("dtype " + str(a.dtype), a.dtype != np.float64),
                                     ("not C-contiguous", not a.flags.c_contiguous),
                                     ("read-only", not a.flags.writeable)) if bad]
            raise DimensionError(
                f"{where}: {name} must be a writeable C-contiguous float64 array, got {', '.join(what)}"
            )

    def _array(self, a: ArrayLike, shape: tuple[int, ...], name: str, where: str) -> NDArray:
        a = np.ascontiguousarray(a, dtype=np.float64)
        if a.shape != shape:
            raise DimensionError(f"{where}: expected {name} of shape {shape}, got {a.shape}")
        return a

    def basis(self, x: ArrayLike) -> NDArray[np.float64]:
        """Fuzzy basis F(x) of every group, eq. (17), computed stably.

        Args:
            x: Estimator input, shape (J,) = (2n,), e.g. ``[q, q̇]`` (rad, rad/s).

        Returns:
            New array, shape (G, R); each group's row is in [0, 1] and sums
            to 1 (padded rules are 0). nan where x is not finite.

        Raises:
            DimensionError: If x has the wrong shape.
        """
        x = self._point(x, "RuleBase.basis")
        out = self.zeros_basis()
        kernels.basis_into(
            x, self.centres, self.inv_widths, self.nlev, self.group_inputs, self.make_scratch(), out
        )
        return out

    def basis_into(
        self, x: ArrayLike, out: NDArray[np.float64], mu_scratch: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """Like :meth:`basis`, writing into ``out``.

        Args:
            x: Estimator input, shape (J,).
            out: Output, shape (G, R), float64, C-contiguous, overwritten.
            mu_scratch: Optional (J, Lmax) float64 scratch (see
                :meth:`make_scratch`); allocated when omitted.

        Returns:
            ``out``.

        Raises:
            DimensionError: If an array has the wrong shape or dtype.
        """
        where = "RuleBase.basis_into"
        x = self._point(x, where)
        self._check_out(out, self.basis_shape, "out", where)
        if mu_scratch is None:
            mu_scratch = self.make_scratch()
        else:
            self._check_out(mu_scratch, (self.n_inputs, self._lmax), "mu_scratch", where)
        kernels.basis_into(
            x, self.centres, self.inv_widths, self.nlev, self.group_inputs, mu_scratch, out
        )
        return out

    def estimate(self, theta: ArrayLike, F: ArrayLike) -> NDArray[np.float64]:
        """Fuzzy estimate f̂ = θᵀ F (eq. 20).

        ``f̂_i = Σ_g Σ_r θ[g, r, j] F[g, r]`` over the (g, j) with
        ``group_outputs[g, j] == i``.

        Args:
            theta: Weights, shape (G, R, m), in the unit of f (rad/s² for the
                paper's f = f¹ + f²).
            F: Basis, shape (G, R), from :meth:`basis`.

        Returns:
            f̂, shape (n,).

        Raises:
            DimensionError: If theta or F has the wrong shape.
        """
        where = "RuleBase.estimate"
        theta = self._array(theta, self.theta_shape, "theta", where)
        F = self._array(F, self.basis_shape, "F", where)
        fhat = np.zeros(self.n)
        kernels.estimate_into(theta, F, self.group_outputs, fhat)
        return fhat

    def adapt_into(
        self, theta: NDArray[np.float64], F: ArrayLike, delta: ArrayLike, gain: float
    ) -> NDArray[np.float64]:
        """Integrate the adaptation law θ̇ = η F δᵀ (eq. 37) over one period.

        ``θ[g, r, j] += gain · F[g, r] · δ[group_outputs[g, j]]``, in place.

        Args:
            theta: Weights, shape (G, R, m), float64, C-contiguous, updated.
            F: Basis, shape (G, R).
            delta: Filtered error δ (eq. 31), shape (n,).
            gain: η · Δt, with Δt the control period (s).

        Returns:
            ``theta``.

        Raises:
            DimensionError: If an array has the wrong shape or dtype.
        """
        where = "RuleBase.adapt_into"
        self._check_out(theta, self.theta_shape, "theta", where)
        F = self._array(F, self.basis_shape, "F", where)
        delta = self._array(delta, (self.n,), "delta", where)
        kernels.adapt_into(theta, F, self.group_outputs, delta, float(gain))
        return theta

    def __repr__(self) -> str:
        return (
            f"RuleBase(n={self.n}, layout={self.layout!r}, groups={self.n_groups}, "
            f"rules={self.n_active_rules}, theta_shape={self.theta_shape})"
        )
