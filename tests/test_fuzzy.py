"""Tests of afcontrol.fuzzy: membership functions (eq. 47), the basis (eq. 17),
rule-base layouts and the numba kernels (eqs. 20, 37)."""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from afcontrol.errors import ConfigError, DimensionError
from afcontrol.fuzzy import (
    DEFAULT_MAX_RULES,
    GaussianSets,
    RuleBase,
    count_rules,
    kernels,
    kron_basis,
    literal_basis,
)
from afcontrol.fuzzy.rulebase import layout_groups

from conftest import REPO, raises_exactly

PI = math.pi
PAPER = GaussianSets.paper()
FINITE = st.floats(allow_nan=False, allow_infinity=False)
EXTREMES = [1e6, -1e6, 1e17, -1e17, 1e300, -1e300, 1.7976931348623157e308, -1.7976931348623157e308]


# ---------------------------------------------------------------- helpers
@st.composite
def gaussian_sets(draw, max_levels: int = 5) -> GaussianSets:
    """The paper's sets or random sets with 1..max_levels levels."""
    if draw(st.booleans()):
        return PAPER
    levels = draw(st.integers(1, max_levels))
    start = draw(st.floats(-5.0, 5.0))
    gaps = draw(st.lists(st.floats(0.05, 3.0), min_size=levels - 1, max_size=levels - 1))
    widths = draw(st.lists(st.floats(0.05, 3.0), min_size=levels, max_size=levels))
    return GaussianSets(start + np.concatenate([[0.0], np.cumsum(gaps)]), widths)


@st.composite
def rule_bases(draw) -> RuleBase:
    """Full layouts with n = 1, 2 and per-joint layouts with n = 1..3."""
    layout = draw(st.sampled_from(["full", "per_joint"]))
    n = draw(st.integers(1, 2 if layout == "full" else 3))
    sets = [draw(gaussian_sets()) for _ in range(2 * n)]
    return RuleBase(n, layout, sets)


def group_sets(rb: RuleBase, g: int) -> list[GaussianSets]:
    return [rb.sets[j] for j in rb.group_inputs[g]]


def literal_denominator(x: np.ndarray, sets_list: list[GaussianSets]) -> float:
    """Σ_i Π_j μ_j^{i_j}(x_j) of eq. (17), evaluated as Π_j Σ_l μ_j^l(x_j)."""
    return float(np.prod([np.sum(s.membership(xj)) for xj, s in zip(x, sets_list)]))


def check_basis(rb: RuleBase, x: np.ndarray) -> int:
    """Assert the basis properties at x; return how many groups met the literal formula."""
    F = rb.basis(x)
    assert F.shape == rb.basis_shape
    assert np.all(np.isfinite(F))
    assert np.all((F >= 0.0) & (F <= 1.0))
    np.testing.assert_allclose(F.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    compared = 0
    for g in range(rb.n_groups):
        active = rb.active_rules(g)
        padded = np.setdiff1d(np.arange(rb.n_rules), active)
        assert np.all(F[g, padded] == 0.0)
        xg = x[rb.group_inputs[g]]
        sets_g = group_sets(rb, g)
        # the numba kernel equals the numpy Kronecker reference
        np.testing.assert_allclose(F[g, active], kron_basis(xg, sets_g), rtol=0, atol=1e-14)
        psi = literal_basis(xg, sets_g)
        if np.all(np.isfinite(psi)) and literal_denominator(xg, sets_g) >= 1e-100:
            np.testing.assert_allclose(F[g, active], psi, rtol=0, atol=1e-12)
            compared += 1
    return compared


# ---------------------------------------------------------------- membership
def test_paper_sets_match_eq_47():
    assert PAPER.labels == ("NB", "NS", "ZO", "PS", "PB")
    np.testing.assert_array_equal(PAPER.centres, [-PI / 6, -PI / 12, 0.0, PI / 12, PI / 6])
    np.testing.assert_array_equal(PAPER.widths, np.full(5, PI / 24))
    mu_at_centres = PAPER.membership(PAPER.centres)  # (5, 5): row = x, column = level
    np.testing.assert_allclose(np.diag(mu_at_centres), 1.0, rtol=0, atol=0)
    for sign in (+1.0, -1.0):
        mu = PAPER.membership(PAPER.centres + sign * PI / 24)
        np.testing.assert_allclose(np.diag(mu), math.exp(-1.0), rtol=1e-14, atol=0)
    # off the diagonal, one spacing (2 widths) away: exp(-4)
    np.testing.assert_allclose(PAPER.membership(0.0)[[1, 3]], math.exp(-4.0), rtol=1e-14)


def test_spread_centres_and_widths():
    s = GaussianSets.spread(-1.0, 3.0, levels=5)
    np.testing.assert_array_equal(s.centres, [-1.0, 0.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(s.widths, np.ones(5))
    assert s.levels == 5 and s.labels is None
    s3 = GaussianSets.spread(0.0, 1.0, 3, labels=("lo", "mid", "hi"))
    np.testing.assert_array_equal(s3.widths, [0.5, 0.5, 0.5])
    assert s3.labels == ("lo", "mid", "hi")


def test_sets_are_frozen_and_compare_by_value():
    s = GaussianSets([0.0, 1.0], 0.5)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.widths = np.ones(2)  # type: ignore[misc]
    with pytest.raises(ValueError):
        s.centres[0] = 3.0
    assert s == GaussianSets(np.array([0.0, 1.0]), [0.5, 0.5])
    assert hash(s) == hash(GaussianSets([0.0, 1.0], 0.5))
    assert s != GaussianSets([0.0, 1.0], 0.25)
    np.testing.assert_array_equal(s.inv_widths, [2.0, 2.0])


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        (
            dict(centres=[0.0, 1.0], widths=[-1.0, 1.0]),
            ConfigError,
            "GaussianSets: widths must be positive and finite, got [-1.0, 1.0]",
        ),
        (
            dict(centres=[0.0, 1.0], widths=0.0),
            ConfigError,
            "GaussianSets: widths must be positive and finite, got [0.0, 0.0]",
        ),
        (
            dict(centres=[0.0, 1.0], widths=[1.0, np.nan]),
            ConfigError,
            "GaussianSets: widths must be positive and finite, got [1.0, nan]",
        ),
        (
            dict(centres=[0.0, 1.0], widths=[1.0, np.inf]),
            ConfigError,
            "GaussianSets: widths must be positive and finite, got [1.0, inf]",
        ),
        (
            dict(centres=[0.0, 1.0], widths=1e-200),
            ConfigError,
            "GaussianSets: widths must be at least 1e-150, got [1e-200, 1e-200]",
        ),
        (
            dict(centres=[0.0, 1.0], widths=[1.0, 1.0, 1.0]),
            DimensionError,
            "GaussianSets: expected widths of shape (2,) or a scalar, got (3,)",
        ),
        (
            dict(centres=[0.0, np.inf], widths=1.0),
            ConfigError,
            "GaussianSets: centres must be finite, got [0.0, inf]",
        ),
        (
            dict(centres=[np.nan], widths=1.0),
            ConfigError,
            "GaussianSets: centres must be finite, got [nan]",
        ),
        (
            dict(centres=[0.0, 2e150], widths=1.0),
            ConfigError,
            "GaussianSets: centres must have magnitude at most 1e+150, got [0.0, 2e+150]",
        ),
        (
            dict(centres=[0.0, 0.0, 1.0], widths=1.0),
            ConfigError,
            "GaussianSets: centres must be strictly increasing, got [0.0, 0.0, 1.0]",
        ),
        (
            dict(centres=[1.0, 0.0], widths=1.0),
            ConfigError,
            "GaussianSets: centres must be strictly increasing, got [1.0, 0.0]",
        ),
        (
            dict(centres=[], widths=1.0),
            ConfigError,
            "GaussianSets: need at least 1 level, got 0 centres",
        ),
        (
            dict(centres=[[0.0, 1.0], [2.0, 3.0]], widths=1.0),
            DimensionError,
            "GaussianSets: centres must be a 1-D array, got shape (2, 2)",
        ),
        (
            dict(centres=0.0, widths=1.0),
            DimensionError,
            "GaussianSets: centres must be a 1-D array, got shape ()",
        ),
        (
            dict(centres=[0.0, 1.0], widths=1.0, labels=("A",)),
            DimensionError,
            "GaussianSets: expected 2 labels (one per level), got 1",
        ),
        (
            dict(centres=[0.0, 1.0], widths=1.0, labels=("A", "A")),
            ConfigError,
            "GaussianSets: labels must be unique, got ('A', 'A')",
        ),
        (
            dict(centres=["a", "b"], widths=1.0),
            ConfigError,
            "GaussianSets: centres must be real numbers, got ['a', 'b']",
        ),
    ],
)
def test_bad_sets_are_refused_with_exact_messages(kwargs, error, message):
    with pytest.raises(error) as info:
        GaussianSets(**kwargs)
    assert str(info.value) == message


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((1.0, 0.0), "GaussianSets.spread: need finite lo < hi, got lo=1.0, hi=0.0"),
        ((0.0, 0.0), "GaussianSets.spread: need finite lo < hi, got lo=0.0, hi=0.0"),
        ((0.0, math.inf), "GaussianSets.spread: need finite lo < hi, got lo=0.0, hi=inf"),
        ((0.0, 1.0, 1), "GaussianSets.spread: levels must be an integer >= 2, got 1"),
        ((0.0, 1.0, 2.5), "GaussianSets.spread: levels must be an integer >= 2, got 2.5"),
    ],
)
def test_bad_spread_is_refused(args, message):
    with pytest.raises(ConfigError) as info:
        GaussianSets.spread(*args)
    assert str(info.value) == message


def test_single_level_set_is_always_one():
    s = GaussianSets([0.5], 0.1)
    np.testing.assert_array_equal(s.normalized([0.5, -1e308, 3.0, 1e308]), np.ones((4, 1)))


def test_normalized_equals_membership_over_its_sum_near_the_centres():
    x = np.linspace(-1.0, 1.0, 201)  # within 8 widths of a centre: sums are not tiny
    mu = PAPER.membership(x)
    assert mu.shape == (201, 5)
    np.testing.assert_allclose(PAPER.normalized(x), mu / mu.sum(axis=1, keepdims=True), atol=1e-14)


@pytest.mark.parametrize("x", EXTREMES)
def test_normalized_is_the_limit_one_hot_far_away(x):
    # equal widths: the nearest centre takes everything (PB for x > 0, NB for x < 0)
    expected = np.zeros(5)
    expected[4 if x > 0 else 0] = 1.0
    np.testing.assert_array_equal(PAPER.normalized(x), expected)
    assert np.all(PAPER.membership(x) == 0.0)  # the literal values have underflowed


def test_normalized_far_away_with_unequal_widths_prefers_the_widest_set():
    s = GaussianSets([-1.0, 0.0, 1.0], [1.0, 2.0, 1.0])
    np.testing.assert_array_equal(s.normalized([1e300, -1e300]), [[0.0, 1.0, 0.0]] * 2)


def test_normalized_of_nonfinite_input_is_nan():
    assert np.all(np.isnan(PAPER.normalized([np.nan, np.inf, -np.inf])))


def test_literal_basis_is_nan_where_all_products_underflow():
    psi = literal_basis([100.0, 0.0], [PAPER, PAPER])  # 100 rad is 760 widths from PB
    assert psi.shape == (25,) and np.all(np.isnan(psi))
    stable = kron_basis([100.0, 0.0], [PAPER, PAPER])
    np.testing.assert_allclose(stable, np.kron([0, 0, 0, 0, 1.0], PAPER.normalized(0.0)), atol=0)


def test_kron_order_last_input_fastest():
    a = GaussianSets([0.0, 1.0], 0.7)
    b = GaussianSets([0.0, 1.0, 2.0], 0.9)
    x = np.array([0.3, 1.6])
    psi = kron_basis(x, [a, b])
    mu_a, mu_b = a.normalized(x[0]), b.normalized(x[1])
    expected = [mu_a[i] * mu_b[j] for i in range(2) for j in range(3)]
    np.testing.assert_allclose(psi, expected, rtol=1e-15)
    with pytest.raises(DimensionError) as info:
        kron_basis([0.0], [a, b])
    assert str(info.value) == "kron_basis: expected x of shape (2,), got (1,)"


# ---------------------------------------------------------------- basis properties
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_basis_properties_at_arbitrary_finite_inputs(data):
    rb = data.draw(rule_bases())
    x = np.array(data.draw(st.lists(FINITE, min_size=rb.n_inputs, max_size=rb.n_inputs)))
    check_basis(rb, x)


@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_basis_equals_literal_eq_17_near_the_centres(data):
    rb = data.draw(rule_bases())
    # each input within 3 widths of one of its centres: the literal formula is finite
    x = np.empty(rb.n_inputs)
    for j, s in enumerate(rb.sets):
        level = data.draw(st.integers(0, s.levels - 1))
        x[j] = s.centres[level] + data.draw(st.floats(-3.0, 3.0)) * s.widths[level]
    assert check_basis(rb, x) == rb.n_groups


@pytest.mark.parametrize("layout", ["full", "per_joint"])
@pytest.mark.parametrize("x", EXTREMES)
def test_basis_stays_finite_and_one_hot_at_extreme_inputs(layout, x):
    rb = RuleBase.paper(2, layout)
    F = rb.basis(np.full(4, x))
    assert np.all(np.isfinite(F))
    np.testing.assert_allclose(F.sum(axis=1), 1.0, atol=1e-12)
    last = rb.n_rules - 1 if x > 0 else 0  # all inputs at PB (or NB)
    assert np.all(F[:, last] == 1.0)


def test_basis_into_matches_basis_and_reuses_buffers():
    rb = RuleBase.paper(2, "full")
    out, scratch = rb.zeros_basis(), rb.make_scratch()
    x = np.array([0.1, -0.2, 0.05, 0.4])
    assert rb.basis_into(x, out, scratch) is out
    np.testing.assert_array_equal(out, rb.basis(x))
    np.testing.assert_allclose(scratch, np.stack([PAPER.normalized(v) for v in x]), atol=1e-15)


@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_outer_basis_equals_the_kronecker_basis(data):
    """outer_basis_into (the controllers' kernel): (first half ⊗) ⊗ (second half ⊗) = basis_into, to rounding."""
    rb = data.draw(rule_bases())
    x = np.array(data.draw(st.lists(st.floats(-6.0, 6.0), min_size=rb.n_inputs, max_size=rb.n_inputs)))
    mu = rb.make_scratch()
    kernels.normalized_into(x, rb.centres, rb.inv_widths, rb.nlev, mu)
    out = np.full(rb.basis_shape, np.nan)
    work = np.zeros(kernels.outer_work_size(rb.max_levels, rb.inputs_per_group))
    kernels.outer_basis_into(mu, rb.group_inputs, work, out)
    F = rb.basis(x)
    if rb.inputs_per_group == 2:  # the same product of two memberships
        np.testing.assert_array_equal(out, F)
    else:  # the same k factors, grouped differently: a few ulps (subnormal products aside)
        np.testing.assert_allclose(out, F, rtol=1e-15, atol=1e-300)


def test_mixed_level_counts_are_padded_with_zero_rules():
    three = GaussianSets([-1.0, 0.0, 1.0], 0.8)
    sets = [PAPER, three, GaussianSets([0.0], 1.0), three]
    rb = RuleBase(2, "full", sets)
    assert rb.max_levels == 5 and rb.n_rules == 5**4
    assert rb.n_active_rules == 5 * 3 * 1 * 3
    np.testing.assert_array_equal(rb.nlev, [5, 3, 1, 3])
    x = np.array([0.2, -0.4, 7.0, 0.9])
    assert check_basis(rb, x) == 1
    pj = RuleBase(2, "per_joint", sets)
    assert pj.n_rules == 25 and pj.n_active_rules == 5 * 1 + 3 * 3
    np.testing.assert_array_equal(pj.active_rules(0), [0, 5, 10, 15, 20])
    np.testing.assert_array_equal(pj.active_rules(1), [0, 1, 2, 5, 6, 7, 10, 11, 12])
    assert check_basis(pj, x) == 2


# ---------------------------------------------------------------- sizes
@pytest.mark.parametrize("n", range(1, 8))
def test_documented_sizes(n):
    assert count_rules(n, "full") == 5 ** (2 * n)
    assert count_rules(n, "per_joint") == 25 * n
    pj = RuleBase.paper(n, "per_joint")
    assert (pj.n_groups, pj.n_rules, pj.n_active_rules) == (n, 25, 25 * n)
    assert pj.theta_shape == (n, 25, 1) and pj.basis_shape == (n, 25)
    np.testing.assert_array_equal(pj.group_inputs, np.stack([np.arange(n), np.arange(n) + n], 1))
    np.testing.assert_array_equal(pj.group_outputs, np.arange(n)[:, None])
    if 5 ** (2 * n) <= DEFAULT_MAX_RULES:  # n = 1, 2, 3
        full = RuleBase.paper(n, "full")
        assert (full.n_groups, full.n_rules, full.n_active_rules) == (1, 5 ** (2 * n), 5 ** (2 * n))
        assert full.theta_shape == (1, 5 ** (2 * n), n)
        np.testing.assert_array_equal(full.group_outputs, [np.arange(n)])
    else:  # n = 4..7: refused before anything is allocated
        with pytest.raises(ConfigError) as info:
            RuleBase.paper(n, "full")
        assert str(info.value) == (
            f"full rule base for {n} joints has 5^{2 * n} = {5 ** (2 * n)} rules, more than "
            f"max_rules = 20000; use layout='per_joint' ({n} groups of 5^2 = 25 rules) "
            "or pass a larger max_rules"
        )


def test_paper_full_grid_has_625_rules_and_max_rules_is_a_hard_limit():
    assert RuleBase.paper().n_active_rules == 625
    assert RuleBase.paper(3, "full", max_rules=15625).n_rules == 15625
    with pytest.raises(ConfigError) as info:
        RuleBase.uniform(3, "full", PAPER, PAPER, max_rules=10_000)
    assert str(info.value) == (
        "full rule base for 3 joints has 5^6 = 15625 rules, more than max_rules = 10000; "
        "use layout='per_joint' (3 groups of 5^2 = 25 rules) or pass a larger max_rules"
    )
    with pytest.raises(ConfigError) as info:
        RuleBase.paper(1, "per_joint", max_rules=24)
    assert str(info.value) == (
        "per_joint rule base has 5^2 = 25 rules per group, more than max_rules = 24; "
        "use fewer levels or pass a larger max_rules"
    )


# ---------------------------------------------------------------- the coupled layout
def test_coupled_layout_groups_and_rule_count_are_exact():
    """Output i: (q_i, y_i), then (q_i, q_j) and (q_i, y_j) for the other joints j; n(2n − 1) groups of 25 rules."""
    gi, go = layout_groups(3, "coupled")
    np.testing.assert_array_equal(gi, [[0, 3], [0, 1], [0, 2], [0, 4], [0, 5],
                                       [1, 4], [1, 0], [1, 2], [1, 3], [1, 5],
                                       [2, 5], [2, 0], [2, 1], [2, 3], [2, 4]])
    np.testing.assert_array_equal(go, [[0]] * 5 + [[1]] * 5 + [[2]] * 5)
    rb = RuleBase.paper(3, "coupled")
    np.testing.assert_array_equal(rb.group_inputs, gi)
    assert (rb.n_groups, rb.inputs_per_group, rb.n_outputs_per_group) == (15, 2, 1)
    assert rb.n_active_rules == count_rules(3, "coupled") == 375
    assert count_rules(7, "coupled") == 2275 and count_rules(7, "coupled", levels=3) == 91 * 9
    assert count_rules(1, "coupled") == count_rules(1, "per_joint") == 25
    np.testing.assert_array_equal(layout_groups(1, "coupled")[0], layout_groups(1, "per_joint")[0])
    assert repr(rb) == "RuleBase(n=3, layout='coupled', groups=15, rules=375, theta_shape=(15, 25, 1))"
    with raises_exactly(ConfigError, "coupled rule base has 5^2 = 25 rules per group, more than max_rules = 24; "
                                     "use fewer levels or pass a larger max_rules"):
        RuleBase.paper(2, "coupled", max_rules=24)


def test_coupled_basis_is_the_kronecker_product_of_each_groups_two_inputs():
    rng = np.random.default_rng(5)
    sets = [GaussianSets(np.linspace(-1.0, 1.0, 3 + j % 3), 0.4 + 0.1 * j) for j in range(8)]
    rb = RuleBase(4, "coupled", sets)
    x = rng.uniform(-1.2, 1.2, size=8)
    F = rb.basis(x)
    for g, (a, b) in enumerate(rb.group_inputs):
        row = np.zeros(rb.n_rules)
        row[rb.active_rules(g)] = np.kron(sets[a].normalized(x[a]), sets[b].normalized(x[b]))
        np.testing.assert_allclose(F[g], row, rtol=1e-14, atol=1e-300)
        assert F[g].sum() == pytest.approx(1.0, abs=1e-14)


def test_coupled_estimate_with_only_the_per_joint_groups_is_the_per_joint_estimate():
    """Identity: θ zero on the coupling groups gives exactly the per_joint estimator; θ on one of them adds
    θ_gᵀ F_g to its output only; the adaptation feeds every group its output's δ."""
    rng = np.random.default_rng(6)
    n = 3
    pj, cp = RuleBase.paper(n, "per_joint"), RuleBase.paper(n, "coupled")
    x = rng.uniform(-0.5, 0.5, size=2 * n)
    theta_pj = rng.normal(size=pj.theta_shape)
    theta_cp = cp.zeros_theta()
    own = [g for g in range(cp.n_groups) if cp.group_inputs[g, 1] == n + cp.group_outputs[g, 0]]
    assert own == [0, 5, 10]
    theta_cp[own] = theta_pj
    F = cp.basis(x)
    np.testing.assert_array_equal(cp.estimate(theta_cp, F), pj.estimate(theta_pj, pj.basis(x)))
    theta_cp[7, :, 0] = rng.normal(size=cp.n_rules)  # output 1's (q_1, q_2) group
    extra = theta_cp[7, :, 0] @ F[7]
    np.testing.assert_allclose(cp.estimate(theta_cp, F) - pj.estimate(theta_pj, pj.basis(x)), [0.0, extra, 0.0],
                               atol=1e-14)
    delta = np.array([0.5, -2.0, 1.5])
    theta = cp.adapt_into(cp.zeros_theta(), F, delta, 0.01)
    for g in range(cp.n_groups):
        np.testing.assert_array_equal(theta[g, :, 0], 0.01 * F[g] * delta[cp.group_outputs[g, 0]])


# ---------------------------------------------------------------- rule-base errors
def test_bad_layout_name():
    with pytest.raises(ConfigError) as info:
        RuleBase.paper(2, "grid")
    assert str(info.value) == "layout must be 'full', 'per_joint' or 'coupled', got 'grid'"
    with pytest.raises(ConfigError) as info:
        count_rules(2, "grid")
    assert str(info.value) == "layout must be 'full', 'per_joint' or 'coupled', got 'grid'"
    with raises_exactly(ConfigError, "layout must be 'full', 'per_joint' or 'coupled', got 'Coupled'"):
        layout_groups(2, "Coupled")
    with raises_exactly(ConfigError, "layout_groups: n must be a positive integer (joint count), got 0"):
        layout_groups(0, "coupled")


@pytest.mark.parametrize(
    ("make", "error", "message"),
    [
        (
            lambda: RuleBase(2, "full", [PAPER] * 3),
            DimensionError,
            "RuleBase: expected 2n = 4 GaussianSets (one per input), got 3",
        ),
        (
            lambda: RuleBase(0, "full", []),
            ConfigError,
            "RuleBase: n must be a positive integer (joint count), got 0",
        ),
        (
            lambda: RuleBase(1, "full", [PAPER, "NB"]),
            ConfigError,
            "RuleBase: sets[1] must be a GaussianSets, got str",
        ),
        (
            lambda: RuleBase(1, "full", [PAPER, PAPER], max_rules=0),
            ConfigError,
            "RuleBase: max_rules must be a positive integer, got 0",
        ),
    ],
)
def test_bad_rule_base_arguments(make, error, message):
    with pytest.raises(error) as info:
        make()
    assert str(info.value) == message


def test_wrong_shapes_are_refused():
    rb = RuleBase.paper(2, "full")
    cases = [
        (lambda: rb.basis(np.zeros(3)), "RuleBase.basis: expected x of shape (4,), got (3,)"),
        (
            lambda: rb.basis(np.zeros((4, 1))),
            "RuleBase.basis: expected x of shape (4,), got (4, 1)",
        ),
        (
            lambda: rb.basis_into(np.zeros(4), np.zeros(625)),
            "RuleBase.basis_into: expected out of shape (1, 625), got (625,)",
        ),
        (
            lambda: rb.basis_into(np.zeros(4), np.zeros((1, 625), dtype=np.float32)),
            "RuleBase.basis_into: out must be a writeable C-contiguous float64 array, "
            "got dtype float32",
        ),
        (
            lambda: rb.adapt_into(rb.zeros_theta().transpose(0, 2, 1).copy().transpose(0, 2, 1), rb.zeros_basis(),
                                  np.zeros(2), 0.1),
            "RuleBase.adapt_into: theta must be a writeable C-contiguous float64 array, got not C-contiguous",
        ),
        (
            lambda: rb.estimate(np.zeros((625, 2)), rb.zeros_basis()),
            "RuleBase.estimate: expected theta of shape (1, 625, 2), got (625, 2)",
        ),
        (
            lambda: rb.estimate(rb.zeros_theta(), np.zeros(625)),
            "RuleBase.estimate: expected F of shape (1, 625), got (625,)",
        ),
        (
            lambda: rb.adapt_into(rb.zeros_theta(), rb.zeros_basis(), np.zeros(3), 0.1),
            "RuleBase.adapt_into: expected delta of shape (2,), got (3,)",
        ),
    ]
    for call, message in cases:
        with pytest.raises(DimensionError) as info:
            call()
        assert str(info.value) == message


# ---------------------------------------------------------------- estimate and adaptation
@pytest.mark.parametrize(("n", "layout"), [(2, "full"), (3, "per_joint"), (1, "full")])
def test_estimate_equals_an_explicit_loop(n, layout):
    rng = np.random.default_rng(7)
    rb = RuleBase.paper(n, layout)
    theta = rng.normal(size=rb.theta_shape)
    F = rb.basis(rng.uniform(-0.6, 0.6, size=2 * n))
    expected = np.zeros(n)
    for g in range(rb.n_groups):
        for r in range(rb.n_rules):
            for j in range(rb.n_outputs_per_group):
                expected[rb.group_outputs[g, j]] += theta[g, r, j] * F[g, r]
    np.testing.assert_allclose(rb.estimate(theta, F), expected, rtol=1e-13, atol=1e-14)
    if layout == "full":  # the paper's f̂ = θᵀ F with θ of shape (N, n)
        np.testing.assert_allclose(rb.estimate(theta, F), theta[0].T @ F[0], rtol=1e-13)


@pytest.mark.parametrize(("n", "layout"), [(2, "full"), (3, "per_joint"), (1, "full"), (3, "full")])
def test_estimate_adapt_equals_estimate_then_adapt(n, layout):
    """The fused pass on the transposed weights θᵀ[g, j, r] = θ[g, r, j]: f̂ with the old θ, then the update."""
    rng = np.random.default_rng(11)
    rb = RuleBase.paper(n, layout)
    theta0 = rng.normal(size=rb.theta_shape)
    F = rb.basis(rng.uniform(-0.6, 0.6, size=2 * n))
    delta, gain = rng.normal(size=n), 0.1 * 1e-3
    theta_t, fhat = theta0.transpose(0, 2, 1).copy(), np.full(n, np.nan)  # a copy: C order, never a view
    norm = kernels.estimate_adapt_t_into(theta_t, F, rb.group_outputs, delta, gain, fhat)
    theta = theta_t.transpose(0, 2, 1)
    np.testing.assert_allclose(fhat, rb.estimate(theta0, F), rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(theta, rb.adapt_into(theta0.copy(), F, delta, gain), rtol=1e-15, atol=0)
    assert norm == pytest.approx(np.linalg.norm(theta), rel=1e-13)


def test_adapt_full_layout_adds_gain_times_outer_F_delta():
    rng = np.random.default_rng(1)
    rb = RuleBase.paper(2, "full")
    F = rb.basis(np.array([0.1, 0.3, -0.2, 0.0]))
    delta, gain = np.array([0.7, -1.3]), 0.1 * 1e-3  # η Δt
    theta0 = rng.normal(size=rb.theta_shape)
    theta = theta0.copy()
    assert rb.adapt_into(theta, F, delta, gain) is theta
    np.testing.assert_array_equal(theta[0], theta0[0] + np.outer(gain * F[0], delta))
    zero = rb.zeros_theta()
    kernels.adapt_into(zero, F, rb.group_outputs, delta, gain)
    np.testing.assert_array_equal(zero[0], np.outer(gain * F[0], delta))


def test_adapt_per_joint_layout_feeds_each_group_its_joint_error():
    rng = np.random.default_rng(2)
    rb = RuleBase.paper(3, "per_joint")
    F = rb.basis(rng.uniform(-0.5, 0.5, size=6))
    delta, gain = np.array([0.5, -2.0, 1.5]), 0.01
    theta0 = rng.normal(size=rb.theta_shape)
    theta = rb.adapt_into(theta0.copy(), F, delta, gain)
    for i in range(3):
        np.testing.assert_array_equal(theta[i, :, 0], theta0[i, :, 0] + gain * F[i] * delta[i])


# ---------------------------------------------------------------- kernels from njit code
@numba.njit
def _controller_like_step(x, centres, inv_widths, nlev, gin, gout, mu, F, theta, fhat, delta, gain):
    kernels.basis_into(x, centres, inv_widths, nlev, gin, mu, F)
    kernels.estimate_into(theta, F, gout, fhat)
    kernels.adapt_into(theta, F, gout, delta, gain)


def test_kernels_are_callable_from_other_njit_functions():
    rng = np.random.default_rng(3)
    rb = RuleBase.paper(2, "full")
    x = rng.uniform(-0.5, 0.5, size=4)
    theta0 = rng.normal(size=rb.theta_shape)
    theta, F, fhat = theta0.copy(), rb.zeros_basis(), np.zeros(2)
    delta = np.array([0.2, -0.1])
    _controller_like_step(
        x, rb.centres, rb.inv_widths, rb.nlev, rb.group_inputs, rb.group_outputs,
        rb.make_scratch(), F, theta, fhat, delta, 0.5,
    )
    np.testing.assert_array_equal(F, rb.basis(x))
    np.testing.assert_allclose(fhat, rb.estimate(theta0, F), rtol=1e-14)
    np.testing.assert_array_equal(theta[0], theta0[0] + np.outer(0.5 * F[0], delta))


def test_repr_is_readable():
    assert repr(RuleBase.paper()) == (
        "RuleBase(n=2, layout='full', groups=1, rules=625, theta_shape=(1, 625, 2))"
    )
    assert repr(GaussianSets([0.0, 1.0], 0.5, ("a", "b"))) == (
        "GaussianSets(centres=[0.0, 1.0], widths=[0.5, 0.5], labels=('a', 'b'))"
    )


def test_a_rule_base_larger_than_memory_is_refused_with_the_estimate(monkeypatch):
    from afcontrol.fuzzy import rulebase

    s = GaussianSets.paper()
    monkeypatch.setattr(rulebase, "available_memory", lambda: 2 * 10**9)
    # 4 joints, full: 5^8 = 390 625 rules, θ (1, R, 4) twice and F (1, R): 8 (2·4 + 1) R bytes = 28.1 MB
    RuleBase.uniform(4, "full", s, s, max_rules=10**6)
    with raises_exactly(ConfigError, "full rule base for 6 joints has 5^12 = 244140625 rules per group: its weights "
                                     "and basis need about 25.4 GB, more than the 2 GB of memory available; use "
                                     "layout='per_joint' or fewer levels"):
        RuleBase.uniform(6, "full", s, s, max_rules=10**12)
    assert 0 < rulebase.available_memory()


def test_a_controller_with_a_too_large_rule_base_is_a_one_line_error(tmp_path, monkeypatch):
    from afcontrol.fuzzy import rulebase
    from afcontrol.scenario import build, scenario_from_dict

    monkeypatch.setattr(rulebase, "available_memory", lambda: 10**5)
    sc = scenario_from_dict({"robot": {"source": str(REPO / "urdf" / "three_link.urdf")},
                             "controller": {"params": {"layout": "full", "max_rules": 10**9}},
                             "trajectory": {"kind": "sinusoid", "amplitude": 0.1, "frequency": 0.5},
                             "timing": {"duration": 0.1}})
    with raises_exactly(ConfigError, "<scenario>: controller.params: full rule base for 3 joints has 5^6 = 15625 "
                                     "rules per group: its weights and basis need about 0.875 MB, more than the 0.1 MB "
                                     "of memory available; use layout='per_joint' or fewer levels"):
        build(sc)
