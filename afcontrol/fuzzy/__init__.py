"""Fuzzy logic systems of the adaptive fuzzy controller (paper sections 3.3-3.4).

* :mod:`~afcontrol.fuzzy.membership`: Gaussian sets of one input (eq. 47) and
  the normalized basis of eq. (17), which on a full grid with product
  inference is the Kronecker product μ̄_1 ⊗ ... ⊗ μ̄_k of the per-input
  normalized memberships (computed stably).
* :mod:`~afcontrol.fuzzy.rulebase`: rule-base layouts of one estimator
  ("full", the paper's grid, "per_joint", or "coupled": per-joint groups plus
  pairs with the other joints' inputs), sized by the joint count.
* :mod:`~afcontrol.fuzzy.kernels`: allocation-free numba kernels for the
  basis (eq. 17), the estimate f̂ = θᵀ F (eq. 20) and the adaptation step of
  θ̇ = η F δᵀ (eq. 37), callable from other njit code.
"""

import afcontrol.numba_cache  # noqa: F401 - before any kernel: their cache stamps cover every kernel file
from afcontrol.fuzzy import kernels
from afcontrol.fuzzy.membership import (
    MAX_CENTRE,
    MIN_WIDTH,
    PAPER_LABELS,
    GaussianSets,
    kron_basis,
    literal_basis,
)
from afcontrol.fuzzy.rulebase import DEFAULT_MAX_RULES, LAYOUTS, RuleBase, count_rules

__all__ = [
    "DEFAULT_MAX_RULES",
    "LAYOUTS",
    "MAX_CENTRE",
    "MIN_WIDTH",
    "PAPER_LABELS",
    "GaussianSets",
    "RuleBase",
    "count_rules",
    "kernels",
    "kron_basis",
    "literal_basis",
]
