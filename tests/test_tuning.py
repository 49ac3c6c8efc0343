"""The tuned preset of the adaptive fuzzy controller (afcontrol.controllers.tuning) and the frozen-θ R².

* the derived settings are reproducible and finite for every shipped scenario,
  and Q gives the designed surface δ = c (ė + λ e) (P21 = c λ, P22 = c);
* adaptation does the work: with θ frozen at 0 the tuned run is much worse;
* the frozen-θ R² is exact on a synthetic case with a known θ*;
* the paper preset's numbers are unchanged.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import raises_exactly

from afcontrol.controllers import AdaptiveFuzzyController
from afcontrol.controllers.presets import PAPER, preset_params
from afcontrol.controllers.tuning import (
    DEFAULTS,
    ThetaSnapshot,
    frozen_estimate,
    frozen_theta_r2,
    tuned_params,
)
from afcontrol.errors import ConfigError
from afcontrol.fuzzy import GaussianSets, kron_basis
from afcontrol.metrics import window_rms
from afcontrol.reproduce.beyond import _base_setup, tuned_setup, two_link_scenario
from afcontrol.scenario import load_scenario, run_scenario
from afcontrol.scenario.build import run_setup
from afcontrol.scenario.design import scenario_tuning, tuning_inputs
from afcontrol.simulation import Result

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((REPO / "scripts" / "scenarios").glob("*.toml"))


def _finite(x) -> bool:
    if isinstance(x, dict):
        return all(_finite(v) for v in x.values())
    if isinstance(x, (list, tuple)):
        return all(_finite(v) for v in x)
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        return math.isfinite(x)
    return True


# ------------------------------------------------------------------------------------ derived settings


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_tuned_settings_are_reproducible_finite_and_consistent(path):
    sc = load_scenario(path)
    base = _base_setup(sc)
    a = scenario_tuning(sc, base.robot, base.trajectory, base.timing)
    b = scenario_tuning(sc, base.robot, base.trajectory, base.timing)
    assert a.to_dict() == b.to_dict()
    np.testing.assert_array_equal(a.params["Q"], b.params["Q"])
    for key in ("q_sets", "qd_sets", "qdd_sets"):
        for sa, sb in zip(a.params[key], b.params[key]):
            np.testing.assert_array_equal(sa.centres, sb.centres)
            np.testing.assert_array_equal(sa.widths, sb.widths)
    nb = a.numbers
    assert _finite(nb)
    n = base.robot.nv
    lam, alpha, c = (np.asarray(nb[k]) for k in ("lambda", "alpha", "c"))
    assert np.all((lam > 0) & (lam < alpha))
    assert np.all((c > 0) & (c <= 1))
    assert np.all(np.asarray(nb["k_sl"]) > 0) and np.all(np.asarray(nb["mu"]) > 0) and nb["eta"] > 0
    assert max(nb["discrete_spectral_radius"]) < 1.0
    assert np.linalg.eigvalsh(a.params["Q"]).min() > 0
    # the designed surface: P21 = c λ, P22 = c (P solves eq. 12 with the derived Q)
    ctrl = AdaptiveFuzzyController(base.robot, base.timing.dt_control, **a.params)
    np.testing.assert_allclose(ctrl.P21, np.diag(c * lam), rtol=1e-8, atol=1e-9 * c.max() * lam.max())
    np.testing.assert_allclose(ctrl.P22, np.diag(c), rtol=1e-8, atol=1e-9 * c.max())
    assert ctrl.rules1.n_inputs == 2 * n
    text = a.explain()
    assert all(f"  {key} = " in text for key in nb)


def test_unknown_tuning_option_is_rejected():
    sc = two_link_scenario(0.5, duration=1.0)
    base = _base_setup(sc)
    allowed = ", ".join(sorted(DEFAULTS)) + ", layout"
    with raises_exactly(ConfigError, f"tuned_params: unknown option 'gain'; allowed: {allowed}"):
        scenario_tuning(sc, base.robot, base.trajectory, base.timing, gain=2.0)


def test_tuned_preset_through_presets_module():
    sc = two_link_scenario(0.5, duration=1.0)
    base = _base_setup(sc)
    params = preset_params("tuned", "adaptive_fuzzy", base.robot, base.trajectory, base.timing,
                           **tuning_inputs(sc, base.robot))
    assert params["switching"] == "sat" and params["qdd_source"] == "reference" and params["qd_source"] == "reference"
    assert all(isinstance(s, GaussianSets) for s in params["q_sets"])


# ------------------------------------------------------------------------------------ adaptation does the work


def test_adaptation_does_the_work():
    sc = two_link_scenario(0.5, duration=10.0)
    base = _base_setup(sc)
    on, _ = tuned_setup(sc, base)
    off, _ = tuned_setup(sc, base, adapt=False)
    r_on, r_off = run_setup(on, progress=False), run_setup(off, progress=False)
    rms_on, rms_off = window_rms(r_on, 5.0, 10.0), window_rms(r_off, 5.0, 10.0)
    assert np.all(rms_on < 0.5 * rms_off), (rms_on, rms_off)
    assert np.all(rms_on < 1e-4)
    assert r_on.diagnostics["theta1_norm"][-1] > 1.0 and r_off.diagnostics["theta1_norm"][-1] == 0.0


# ------------------------------------------------------------------------------------ frozen-θ R²


def _synthetic(controller, theta1, theta2, K=400, dt=1e-3):
    """A logged trajectory whose true f is exactly θ*ᵀ F(x), F computed independently (kron_basis)."""
    t = np.arange(K) * dt
    w = np.array([1.3, 2.1])
    q = np.stack([0.8 * np.sin(w[0] * 10 * t), 1.5 * np.cos(w[1] * 10 * t)], axis=1)
    v = np.stack([8 * w[0] * np.cos(w[0] * 10 * t), -15 * w[1] * np.sin(w[1] * 10 * t)], axis=1)
    a_d = -0.5 * q
    s1, s2 = controller.rules1.sets, controller.rules2.sets
    f = np.zeros_like(q)
    for k in range(K):
        F1 = kron_basis(np.r_[q[k], v[k]], list(s1))
        F2 = kron_basis(np.r_[q[k], a_d[k]], list(s2))
        f[k] = theta1[0].T @ F1 + theta2[0].T @ F2
    z = np.zeros_like(q)
    res = Result(t=t, q=q, v=v, a=z, q_d=q, v_d=v, a_d=a_d, tau=z, tau_d=z, f=f, joint_names=("j1", "j2"),
                 metadata={"timing": {"dt_control": dt, "log_every": 1}})
    return res, f


def test_frozen_theta_r2_on_a_known_theta(two_link):
    sets_q = [GaussianSets.spread(-1.0, 1.0, 4), GaussianSets.spread(-2.0, 2.0, 3)]
    sets_v = [GaussianSets.spread(-12.0, 12.0, 3), GaussianSets.spread(-35.0, 35.0, 4)]
    sets_a = [GaussianSets.spread(-0.5, 0.5, 3), GaussianSets.spread(-1.0, 1.0, 3)]
    ctrl = AdaptiveFuzzyController(two_link, 1e-3, layout="full", q_sets=sets_q, qd_sets=sets_v, qdd_sets=sets_a,
                                   switching="sat", mu=1.0, qd_source="measured")
    rng = np.random.default_rng(7)
    th1 = np.zeros(ctrl.rules1.theta_shape)
    th2 = np.zeros(ctrl.rules2.theta_shape)
    th1[0, ctrl.rules1.active_rules(0)] = rng.normal(0.0, 3.0, (ctrl.rules1.n_active_rules, 2))
    th2[0, ctrl.rules2.active_rules(0)] = rng.normal(0.0, 3.0, (ctrl.rules2.n_active_rules, 2))
    res, f = _synthetic(ctrl, th1[:, ctrl.rules1.active_rules(0)], th2[:, ctrl.rules2.active_rules(0)])
    window = (0.1, 0.3)
    mask = (res.t >= window[0] - 1e-9) & (res.t <= window[1] + 1e-9)
    np.testing.assert_allclose(frozen_estimate(res, ctrl, th1, th2, rows=mask), f[mask], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(frozen_theta_r2(res, ctrl, th1, th2, window), [1.0, 1.0], rtol=0, atol=1e-12)
    # half the weights: f̂ = f/2, R² = 1 − Σ(f/2)² / Σ(f − f̄)²
    fw = f[mask]
    expect = 1.0 - ((0.5 * fw) ** 2).sum(0) / ((fw - fw.mean(0)) ** 2).sum(0)
    np.testing.assert_allclose(frozen_theta_r2(res, ctrl, 0.5 * th1, 0.5 * th2, window), expect, rtol=1e-10)
    # θ = 0: f̂ = 0, R² = 1 − Σ f² / Σ (f − f̄)²
    expect0 = 1.0 - (fw**2).sum(0) / ((fw - fw.mean(0)) ** 2).sum(0)
    np.testing.assert_allclose(frozen_theta_r2(res, ctrl, 0 * th1, 0 * th2, window), expect0, rtol=1e-10)
    with raises_exactly(ConfigError, "frozen_theta_r2: window (5, 6) s holds no logged row"):
        frozen_theta_r2(res, ctrl, th1, th2, (5.0, 6.0))


def test_theta_snapshot_is_the_weight_used_at_t0():
    sc = two_link_scenario(0.5, duration=1.0)
    setup, _ = tuned_setup(sc)
    snap = ThetaSnapshot(setup.controller, 0.5)
    res = run_setup(setup, progress=False, callback=snap, callback_every=1)
    k0 = int(np.argmin(np.abs(res.t - 0.5)))
    frozen = frozen_estimate(res, setup.controller, snap.theta1, snap.theta2, rows=np.arange(k0, res.t.size))
    np.testing.assert_allclose(frozen[0], res.diagnostics["fhat"][k0], rtol=1e-12, atol=1e-12)
    assert np.abs(frozen[-1] - res.diagnostics["fhat"][-1]).max() > 1e-6  # θ kept adapting after t0


def test_qd_source_reference_feeds_qd_d_to_F1(two_link):
    s = [GaussianSets.spread(-2.0, 2.0, 5)] * 2
    q, v, vd, ad = np.array([0.3, -0.4]), np.array([1.5, -0.7]), np.array([0.2, 0.9]), np.array([0.1, 0.2])
    for source, vel in (("measured", v), ("reference", vd)):
        c = AdaptiveFuzzyController(two_link, 1e-3, layout="full", q_sets=s, qd_sets=s, qdd_sets=s, qd_source=source)
        c.reset()
        c.compute(0.0, q, v, q, vd, ad)
        np.testing.assert_allclose(c.F1[0], kron_basis(np.r_[q, vel], s + s), rtol=1e-12, atol=1e-16)


def test_qd_source_is_checked(two_link):
    with raises_exactly(Exception, "AdaptiveFuzzyController: qd_source must be one of 'measured', 'reference', "
                                   "got 'estimated'"):
        AdaptiveFuzzyController(two_link, 1e-3, qd_source="estimated")


# ------------------------------------------------------------------------------------ the paper preset is unchanged

#: Recorded before the tuned preset existed (10 s, RK4 at 1 kHz): RMS e1 over [5, 10) s, τ1 at the last row,
#: ‖θ1‖ at the last row.
PAPER_NUMBERS = {
    "paper_afc_20.toml": (0.0012102581128354323, 30.389853610518763, 1.131308525484121e-05),
    "paper_afc_50.toml": (0.013864070755640476, 37.880159397228994, 6.409806510456576e-05),
}


@pytest.mark.parametrize("name", sorted(PAPER_NUMBERS))
def test_paper_preset_numbers_are_unchanged(name):
    res = run_scenario(REPO / "scripts" / "scenarios" / name, progress=False)
    e = res.diagnostics["e"]
    rms = float(np.sqrt(np.mean(e[res.t >= 5.0 - 1e-9] ** 2, axis=0))[0])
    got = (rms, float(res.tau[-1, 0]), float(res.diagnostics["theta1_norm"][-1]))
    np.testing.assert_allclose(got, PAPER_NUMBERS[name], rtol=1e-12, atol=0)
    params = res.metadata["controller"]["params"]
    assert params["qd_source"] == "measured" and params["qdd_source"] == "reference"
    assert params["switching"] == "sign" and params["k_sl"] == [2.5, 2.5] and params["eta1"] == 0.1
    np.testing.assert_allclose(params["Q"], np.eye(4), atol=1e-9)


def test_paper_preset_parameters_are_the_papers():
    assert PAPER["adaptive_fuzzy"] == {"alpha": 100.0, "beta": 100.0, "Q": 1.0, "sigma1": 1.0, "sigma2": 1.0,
                                       "d0": 0.5, "eta1": 0.1, "eta2": 0.1, "layout": "full", "switching": "sign"}


@pytest.mark.parametrize("p_true, p_design", [(0.5, 0.2), (0.2, 0.5)])
def test_tuned_preset_with_design_bounds_other_than_the_truth(p_true, p_design):
    from afcontrol.metrics import window_rms
    from afcontrol.scenario import build, load_scenario, run_setup

    sc = load_scenario(REPO / "scripts" / "scenarios" / "tuned_two_link_50.toml",
                       overrides={"plant.error.p": p_true, "controller.params.error_bound": p_design,
                                  "controller.params.disturbance_bound": 1.0, "controller.params.friction_bound": 0.0})
    setup = build(sc)
    assert setup.controller.params()["switching"] == "sat"
    res = run_setup(setup, progress=False)
    assert res.success
    assert np.all(window_rms(res, 25.0, 30.0) < 3e-5)


def test_tuning_reads_bounds_not_the_random_draws():
    from afcontrol.scenario import build, load_scenario

    def numbers(seed):
        sc = load_scenario(REPO / "scripts" / "scenarios" / "panda.toml",
                           overrides={"seed": seed, "plant.error": {"kind": "random", "mass": 0.3, "inertia": 0.3}})
        s = build(sc)
        return scenario_tuning(sc, s.robot, s.trajectory, s.timing).to_dict()["numbers"]

    assert numbers(1) == numbers(2)


def test_design_bound_errors():
    from afcontrol.errors import ConfigError
    from afcontrol.scenario import build, load_scenario

    path = REPO / "scripts" / "scenarios" / "tuned_two_link_50.toml"
    with pytest.raises(ConfigError, match=re.escape("controller.params: tuned preset: error_bound must be in [0, 1), "
                                                    "got 1.5")):
        build(load_scenario(path, overrides={"controller.params.error_bound": 1.5}))
    with pytest.raises(ConfigError, match=re.escape("controller.params.error_bound is a design bound of preset = "
                                                    "'tuned'")):
        build(load_scenario(path, overrides={"controller.params": {"error_bound": 0.3}}))


def test_tuned_preset_derives_its_settings_for_the_layout_that_runs():
    # layout = "full" on 3 joints: derived for the full grid (was: for per_joint, then run on the full grid)
    from afcontrol.scenario import build, scenario_from_dict

    data = {"robot": {"source": str(REPO / "urdf" / "three_link.urdf")}, "plant": {"error": {"kind": "scale", "p": 0.5}},
            "controller": {"params": {"preset": "tuned", "layout": "full"}},
            "trajectory": {"kind": "sinusoid", "amplitude": 0.5, "frequency": 0.2}, "timing": {"duration": 10.0}}
    full = build(scenario_from_dict(data))
    data["controller"]["params"].pop("layout")
    per_joint = build(scenario_from_dict(data))
    assert (full.controller.layout, full.tuning.numbers["layout"]) == ("full", "full")
    assert (per_joint.controller.layout, per_joint.tuning.numbers["layout"]) == ("per_joint", "per_joint")
    assert full.controller.eta1 == full.tuning.numbers["eta"] != per_joint.tuning.numbers["eta"]
    assert full.tuning.numbers["rules"] == [15625, 15625]


def test_tuned_params_takes_plain_values_and_refuses_a_signal_and_its_bound(two_link):
    from afcontrol.plant import Friction, PaperDisturbance
    from afcontrol.simulation import Timing
    from afcontrol.trajectories import PaperTrajectory

    traj, timing = PaperTrajectory(), Timing(1.0, 1e-3)
    with raises_exactly(ConfigError, "tuned_params: give disturbance or disturbance_bound, not both"):
        tuned_params(two_link, traj, timing, disturbance=PaperDisturbance(), disturbance_bound=1.0)
    with raises_exactly(ConfigError, "tuned_params: give friction or friction_bound, not both"):
        tuned_params(two_link, traj, timing, friction=Friction.none(2), friction_bound=0.1)
    a = tuned_params(two_link, traj, timing, error_bound=0.5, disturbance=PaperDisturbance(), samples=201)
    sc = two_link_scenario(0.5, duration=1.0)
    b = scenario_tuning(sc, two_link, traj, timing, samples=201)
    assert a.numbers == b.numbers and a.numbers["error_bound_p"] == 0.5
    assert b.reasons["error_bound_p"] == "plant.error: scale, p = 0.5"


def test_tuned_coupled_layout_sums_the_basis_power_of_every_group_feeding_an_output(two_link):
    """Φ_i = Σ over output i's groups of ‖F_g‖² (eq. 37: θᵀF of output i moves at η Φ_i δ_i); then η c Φ = ω²."""
    from afcontrol.plant import PaperDisturbance
    from afcontrol.simulation import Timing
    from afcontrol.trajectories import PaperTrajectory

    traj, timing = PaperTrajectory(), Timing(1.0, 1e-3)
    t = tuned_params(two_link, traj, timing, error_bound=0.5, disturbance=PaperDisturbance(), samples=51,
                     layout="coupled")
    nb, p = t.numbers, t.params
    assert nb["layout"] == p["layout"] == "coupled" and nb["rules"] == [150, 150]  # 2 (2·2 − 1) groups of 25
    c = AdaptiveFuzzyController(two_link, 1e-3, **p)
    ref = traj.sample(np.linspace(0.0, 1.0, 51))
    phi = np.zeros(2)
    for qd, vd, ad in zip(ref.qd, ref.vd, ref.ad):
        F1 = c.rules1.basis(np.concatenate([qd, vd]))
        F2 = c.rules2.basis(np.concatenate([qd, ad]))
        for g in range(c.rules1.n_groups):
            phi[c.rules1.group_outputs[g, 0]] += F1[g] @ F1[g] + F2[g] @ F2[g]
    np.testing.assert_allclose(nb["phi_mean"], phi / 51, rtol=1e-12)
    np.testing.assert_allclose(nb["eta"] * np.array(nb["c"]) * np.array(nb["phi_mean"]), np.square(nb["omega"]),
                               rtol=1e-12)
    per_joint = tuned_params(two_link, traj, timing, error_bound=0.5, disturbance=PaperDisturbance(), samples=51,
                             layout="per_joint")
    assert nb["eta"] < per_joint.numbers["eta"] / 2  # three groups per output share the same integral action


def test_tuned_preset_with_layout_coupled_from_a_scenario():
    """[controller.params] preset = "tuned", layout = "coupled": derived for the coupled rule bases, and runs them."""
    from afcontrol.scenario import build, scenario_from_dict

    data = {"robot": {"source": str(REPO / "urdf" / "three_link.urdf")},
            "plant": {"error": {"kind": "random", "mass": 0.3, "com": 0.02, "inertia": 0.3}},
            "controller": {"params": {"preset": "tuned", "layout": "coupled"}},
            "trajectory": {"kind": "sinusoid", "amplitude": 0.5, "frequency": 0.2}, "timing": {"duration": 2.0}}
    s = build(scenario_from_dict(data))
    assert (s.controller.layout, s.tuning.numbers["layout"]) == ("coupled", "coupled")
    assert s.tuning.numbers["rules"] == [375, 375] and s.controller.theta1.shape == (15, 25, 1)
    assert s.controller.eta1 == s.tuning.numbers["eta"]
    data["controller"]["params"]["layout"] = "pairs"
    with raises_exactly(ConfigError, "<scenario>: controller.params: layout must be 'full', 'per_joint' or 'coupled', "
                                     "got 'pairs'"):
        build(scenario_from_dict(data))


def test_adapt_ratio_from_a_scenario_sets_the_adaptation_rate_of_the_tuned_preset():
    """controller.params.adapt_ratio: ω = adapt_ratio · α (at most λ) in the derivation; tuned preset only; checked."""
    from afcontrol.scenario import build, scenario_from_dict

    data = {"robot": {"source": str(REPO / "urdf" / "two_link.urdf")},
            "controller": {"params": {"preset": "tuned", "alpha": 100.0, "adapt_ratio": 0.3}},
            "trajectory": {"kind": "sinusoid", "amplitude": 0.5, "frequency": 0.2}, "timing": {"duration": 2.0}}
    s = build(scenario_from_dict(data))
    lam = np.asarray(s.tuning.numbers["lambda"])
    assert np.allclose(s.tuning.numbers["omega"], np.minimum(30.0, lam))
    assert "0.3 alpha" in s.tuning.explain()
    data["controller"]["params"]["adapt_ratio"] = 1.5
    with raises_exactly(ConfigError, "<scenario>: controller.params: tuned_params: adapt_ratio must be a number in "
                                     "(0, 1] (the adaptation's rate ω = adapt_ratio · α, at most λ), got 1.5"):
        build(scenario_from_dict(data))
    data["controller"]["params"]["preset"] = "paper"
    data["controller"]["params"]["adapt_ratio"] = 0.3
    with raises_exactly(ConfigError, "<scenario>: controller.params.adapt_ratio is read by preset = 'tuned' only "
                                     "(for adaptive_fuzzy)"):
        build(scenario_from_dict(data))


def test_the_delta_loop_keeps_its_phase_budget_for_the_plant_gains_the_error_bound_admits():
    """K = min(0.4/dt, 2(1 − p̄) 0.4/(dt + 2τ_m)): γ_max K (dt/2 + τ_m) = 0.4 rad at γ_max = 1/(1 − p̄)."""
    from afcontrol.controllers.tuning import delta_loop_rate

    dt, lag = 1e-3, 1.9e-3
    assert delta_loop_rate(dt, 0.4) == 0.4 / dt  # no lag: the ideal rule, unchanged
    assert delta_loop_rate(dt, 0.4, lag, 0.5) == pytest.approx(0.4 / (dt + 2 * lag), rel=1e-15)  # γ up to 2
    assert delta_loop_rate(dt, 0.4, lag, 0.9) == delta_loop_rate(dt, 0.4, lag, 0.5)  # p̄ = min(p, 1/2)
    for p in (0.0, 0.2, 0.5):
        K = delta_loop_rate(dt, 0.4, lag, p)
        assert K / (1 - p) * (dt / 2 + lag) == pytest.approx(0.4, rel=1e-12)
    assert delta_loop_rate(dt, 0.4, 1e-5, 0.0) == 0.4 / dt  # a tiny lag: never above the ideal gain


def test_the_tuned_preset_on_a_friction_dominated_arm_with_sensors_keeps_its_loop_gain():
    """kinova (p = 0.2), 18-bit encoders, 200 Hz difference velocity, one period of delay: K = 133/s, not 71/s.

    With K = 0.4/(dt + 2 τ_m) and τ_m = T + T/2 + 1/(2π f_c) (2.3 ms) the last wrist, whose Coulomb
    friction the fuzzy basis cannot resolve, was only 8.7x better than the better baseline (12x now).
    """
    from afcontrol.scenario.sensing import difference_lag

    sc = load_scenario(REPO / "scripts" / "scenarios" / "kinova.toml",
                       overrides={"sensing.encoder_bits": 18, "sensing.velocity": "difference",
                                  "sensing.velocity_cutoff": 200.0, "sensing.delay": 1, "timing.duration": 1.0})
    _, tuning = tuned_setup(sc)
    lag = 0.001 + difference_lag(0.001, 200.0)
    assert tuning.numbers["measurement_lag"] == pytest.approx(lag, rel=1e-15)
    assert tuning.numbers["delta_damping_K"] == pytest.approx(2 * 0.8 * 0.4 / (0.001 + 2 * lag), rel=1e-12)
    assert 133 < tuning.numbers["delta_damping_K"] < 134
    assert tuning.numbers["boundary_gain_g"] == pytest.approx([tuning.numbers["delta_damping_K"] - 25.0] * 6)


# ------------------------------------------------------------------------------------ start-up: the anti-windup


def _startup_data(**params) -> dict:
    return {"robot": {"source": str(REPO / "urdf" / "two_link.urdf")},
            "controller": {"params": {"preset": "tuned", **params}},
            "trajectory": {"kind": "sinusoid", "amplitude": 0.5, "frequency": 0.2}, "timing": {"duration": 2.0}}


def test_a_stated_torque_limit_turns_the_anti_windup_on_and_the_key_sets_it():
    from afcontrol.scenario import build, scenario_from_dict

    free = build(scenario_from_dict(_startup_data()))
    assert "adapt_zone" not in free.tuning.params and "anti_windup" not in free.tuning.numbers
    assert free.controller.adapt_zone == "all"
    data = _startup_data()
    data["plant"] = {"torque_limit": [100.0, 40.0]}
    limited = build(scenario_from_dict(data))
    assert limited.tuning.params["adapt_zone"] == "layer" and limited.controller.adapt_zone == "layer"
    assert ("  anti_windup = True\n      plant.torque_limit is stated: theta adapts only inside the boundary layer "
            "|delta_i| <= mu_i (step 6)") in limited.tuning.explain()
    # the same derivation otherwise
    assert {k: v for k, v in limited.tuning.numbers.items() if k != "anti_windup"} == free.tuning.numbers
    data["controller"]["params"]["anti_windup"] = False
    assert build(scenario_from_dict(data)).controller.adapt_zone == "all"
    on = build(scenario_from_dict(_startup_data(anti_windup=True)))
    assert on.controller.adapt_zone == "layer"
    assert "controller.params.anti_windup: theta adapts only inside" in on.tuning.explain()
    with raises_exactly(ConfigError, "<scenario>: controller.params: tuned preset: anti_windup must be true or false, "
                                     "got 'yes'"):
        build(scenario_from_dict(_startup_data(anti_windup="yes")))
    with raises_exactly(ConfigError, "<scenario>: controller.params.anti_windup is read by preset = 'tuned' only "
                                     "(for adaptive_fuzzy)"):
        build(scenario_from_dict({**_startup_data(anti_windup=True),
                                  "controller": {"params": {"preset": "paper", "anti_windup": True}}}))


def test_the_startup_scenario_converges_without_ringing():
    """scripts/scenarios/two_link_startup.toml, 3 s: q̇(0) = [2, 2.5] rad/s, limits 100 / 40 N·m, 100 Hz actuator.

    With the anti-windup (on: the scenario states its torque limits) the error returns with at most one
    overshoot per joint and tracks; without it θ winds up while the torque is at its limit and the arm is lost.
    """
    from afcontrol.metrics import compute_metrics

    sc = load_scenario(REPO / "scripts" / "scenarios" / "two_link_startup.toml",
                       overrides={"timing.duration": 3.0, "outputs.window": [2.0, 3.0]})
    setup = _build(sc)
    assert setup.controller.adapt_zone == "layer"
    m = compute_metrics(run_setup(setup, progress=False), window=(2.0, 3.0), startup=sc.outputs.startup_window)
    assert m.flags == ("saturated",)  # at start-up only, and it says so
    assert m.saturated_fraction.max() < 0.05
    assert m.startup_overshoots.max() <= 1 and m.ringing_joints() == []
    assert m.rms_error_window.max() < 3e-4  # measured 7.0e-5, 1.3e-4 rad
    assert np.all(m.startup_torque_ratio > 5)  # the start-up peak is the start-up's, not the steady state's
    lost = compute_metrics(run_setup(_build(sc.with_overrides({"controller.params.anti_windup": False})),
                                     progress=False), window=(2.0, 3.0))
    assert lost.flags == ("saturated", "not tracking") and lost.rms_error_window.min() > 0.1


def _build(sc):
    from afcontrol.scenario import build

    return build(sc)
