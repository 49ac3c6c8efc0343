"""Slotine–Li adaptive control: the regressor, the closed loop on an exact model, parameter convergence, V."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import afcontrol
from afcontrol.controllers import SlotineLi, make_controller
from afcontrol.controllers.slotine_li import (from_pseudo_inertia, nominal_parameters, project_consistent,
                                              pseudo_inertia, regressor, slotine_li_gains, slotine_li_law)
from afcontrol.errors import GainError
from afcontrol.plant import Plant, ScaleError
from afcontrol.simulation import Timing, simulate
from afcontrol.trajectories import Sinusoid
from conftest import REPO, raises_exactly

DT = 1e-3


@pytest.fixture(scope="module")
def three_link():
    return afcontrol.load_robot(str(REPO / "urdf" / "three_link.urdf"))


def _mass(model, data, q):
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T


def test_regressor_is_m_qddr_plus_christoffel_c_qdr_plus_g(three_link):
    """Y θ = M q̈_r + C q̇_r + g, and its C is the Christoffel one: Ṁ − 2C skew-symmetric."""
    m, d = three_link.model, three_link.model.createData()
    theta = nominal_parameters(m)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, v, vr, ar = (rng.uniform(-2, 2, 3) for _ in range(4))
        g = pin.computeGeneralizedGravity(m, d, q)
        Cvr = regressor(m, d, q, v, vr, np.zeros(3)) @ theta - g
        # C(q, v) column by column from the polarized form
        C = np.column_stack([regressor(m, d, q, v, np.eye(3)[j], np.zeros(3)) @ theta - g for j in range(3)])
        np.testing.assert_allclose(C @ vr, Cvr, atol=1e-10)
        np.testing.assert_allclose(regressor(m, d, q, v, vr, ar) @ theta, _mass(m, d, q) @ ar + Cvr + g,
                                   atol=1e-10)
        np.testing.assert_allclose(C @ v, pin.rnea(m, d, q, v, np.zeros(3)) - g, atol=1e-10)
        h = 1e-6
        Mdot = (_mass(m, d, q + h * v) - _mass(m, d, q - h * v)) / (2 * h)
        N = Mdot - 2 * C
        np.testing.assert_allclose(N, -N.T, atol=1e-6)


def test_law_is_y_theta_minus_kd_s_and_euler_adaptation():
    rng = np.random.default_rng(0)
    Y, theta = rng.normal(size=(2, 5)), rng.normal(size=5)
    e, de = rng.normal(size=2), rng.normal(size=2)
    lam, kd, gamma = np.diag([3.0, 4.0]), np.array([[5.0, 1.0], [1.0, 6.0]]), rng.uniform(0.5, 2, 5)
    tau, s, theta1 = slotine_li_law(Y, e, de, lam, kd, gamma, theta, 0.01)
    np.testing.assert_allclose(s, de + lam @ e, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tau, Y @ theta - kd @ s, rtol=0, atol=1e-14)
    np.testing.assert_allclose(theta1, theta - 0.01 * gamma * (Y.T @ s), rtol=0, atol=1e-15)


def test_exact_model_error_follows_de_plus_lambda_e_zero(two_link):
    """θ̂ = θ on the exact plant and s(0) = 0: e(t) = e(0) exp(−λ t) (up to the zero-order hold)."""
    lam = np.array([4.0, 6.0])
    traj = Sinusoid([0.5, 0.4], [0.3, 0.2], [0.0, 1.0], [0.1, -0.2])
    ref = traj.evaluate(0.0)
    e0 = np.array([0.05, -0.03])
    ctrl = make_controller("slotine_li", two_link, DT, lam=lam, kd=50.0, gamma=0.0)
    res = simulate(two_link, Plant(two_link), ctrl, traj, Timing(duration=1.0, dt_sim=DT / 4, dt_control=DT),
                   q0=ref.qd + e0, v0=ref.vd - lam * e0, progress=False)
    assert res.success
    e = res.q - res.q_d
    expected = e0 * np.exp(-np.outer(res.t, lam))
    assert np.abs(e - expected).max() < 2e-3 * np.abs(e0).max()
    assert np.all(np.abs(e[-1]) < 0.02 * np.abs(e0))  # it did decay: exp(-4) = 0.018, exp(-6) = 0.0025


def _pe_trajectory():
    return Sinusoid([0.8, 0.9], [0.17, 0.29], [0.0, 0.0], [0.2, -0.3])


def test_parameters_converge_to_one_plus_p_theta_on_identifiable_combinations(two_link):
    """(1 + p) plant, persistently exciting reference: Y θ̂ → (1 + p) Y θ along the reference."""
    p = 0.4
    traj = _pe_trajectory()
    ref = traj.sample(np.linspace(0.0, 30.0, 601))
    v0 = traj.evaluate(0.0).vd  # start on the reference: no start-up transient
    g = slotine_li_gains(two_link, DT, ref.qd, ref.vd, ref.ad, error_bound=p, v0=v0)
    ctrl = SlotineLi(two_link, DT, **g.params)
    res = simulate(two_link, Plant(two_link, error=ScaleError(p)), ctrl, traj, Timing(duration=30.0, dt_sim=DT),
                   v0=v0, progress=False)
    assert res.success
    m, d = two_link.model, two_link.model.createData()
    theta = nominal_parameters(m)
    Ys = np.vstack([regressor(m, d, q, v, v, a) for q, v, a in zip(ref.qd, ref.vd, ref.ad)])
    rel = lambda th: np.linalg.norm(Ys @ (th - (1 + p) * theta)) / np.linalg.norm(Ys @ ((1 + p) * theta))
    assert rel(ctrl.theta0) == pytest.approx(p / (1 + p), rel=1e-9)  # start: the nominal model, 29 % off
    assert rel(ctrl.theta) < 0.02


def test_lyapunov_function_does_not_increase(two_link):
    """V = ½ sᵀ M s + ½ θ̃ᵀ Γ⁻¹ θ̃ with the plant's M and θ = (1 + p) θ0, no disturbance."""
    p = 0.3
    traj = _pe_trajectory()
    ref = traj.sample(np.linspace(0, 5, 201))
    q0, v0 = ref.qd[0] + 0.02, ref.vd[0]
    g = slotine_li_gains(two_link, DT, ref.qd, ref.vd, ref.ad, error_bound=p, q0=q0, v0=v0)
    ctrl = SlotineLi(two_link, DT, **g.params)
    plant = Plant(two_link, error=ScaleError(p))
    thetas = []
    res = simulate(two_link, plant, ctrl, traj, Timing(duration=5.0, dt_sim=DT), q0=q0, v0=v0,
                   progress=False, callback=lambda t, q, qd: thetas.append(ctrl.theta.copy()), callback_every=1)
    assert res.success
    s = res.diagnostics["s"]
    true = (1 + p) * ctrl.theta0
    # row k logs s(t_k); thetas[k] is θ̂(t_{k+1}), so θ̂(t_k) is thetas[k-1] (θ̂(t_0) = θ0)
    th = np.vstack([ctrl.theta0] + thetas[:-1])
    V = np.array([0.5 * s[k] @ plant.mass_matrix(res.q[k]) @ s[k] + 0.5 * np.sum((th[k] - true) ** 2 / ctrl.gamma)
                  for k in range(len(res.t))])
    inc = np.diff(V) / V[:-1]
    # the start-up transient (V halves per step there) has a few up-steps of the sampled loop; none afterwards
    assert inc[:10].max() < 0.05
    assert inc[10:].max() < 1e-9
    assert V[-1] < 0.05 * V[0]


def test_projection_keeps_parameters_physically_consistent():
    rng = np.random.default_rng(1)
    pi = np.array([[2.0, 0.1, 0.0, 0.2, 0.3, 0.0, 0.3, 0.0, 0.0, 0.1]])
    J = pseudo_inertia(pi)
    np.testing.assert_allclose(from_pseudo_inertia(J), pi, atol=1e-15)
    theta = np.concatenate([[-1.0, 0.5, 0.2, 0.0, 0.01, 0.0, 5.0, 0.0, 0.0, 0.01], [-0.3, 0.2]])
    assert project_consistent(theta, 1, np.array([1e-6]))
    assert theta[0] > 0 and theta[10] == 0.0 and theta[11] == 0.2
    w = np.linalg.eigvalsh(pseudo_inertia(theta[None, :10]))
    assert w.min() >= 1e-6 * (1 - 1e-9)
    inertia = from_pseudo_inertia(pseudo_inertia(theta[None, :10]))[0]
    ev = np.linalg.eigvalsh(pin.Inertia.FromDynamicParameters(inertia).inertia)  # inertia about the COM
    assert ev.min() > 0 and ev[0] + ev[1] >= ev[2] - 1e-12
    good = rng.normal(size=10)
    good = from_pseudo_inertia(np.eye(4)[None] * 2.0)[0]
    before = good.copy()
    assert not project_consistent(good, 1, np.array([1e-6]))
    np.testing.assert_array_equal(good, before)


def test_gains_are_derived_and_explained(two_link):
    traj = _pe_trajectory()
    ref = traj.sample(np.linspace(0, 10, 101))
    g = slotine_li_gains(two_link, DT, ref.qd, ref.vd, ref.ad, error_bound=0.2, viscous=True, coulomb=True)
    n = g.numbers
    assert n["lambda"] == pytest.approx([98.98979485566356] * 2)
    assert n["loop_rate_K"] <= 0.4 / DT and n["parameters"] == 24
    assert n["gamma0"] == pytest.approx(min(n["gamma_reference"], n["gamma_startup"]))
    assert np.all(g.params["gamma"] > 0) and g.params["gamma"].shape == (24,)
    assert "gamma0 = " in g.explain() and "Lambda: fast root" in g.explain()
    c = SlotineLi(two_link, DT, **g.params)
    assert c.theta.shape == (24,) and c.regressor(ref.qd[3], ref.vd[3], ref.vd[3], ref.ad[3]).shape == (2, 24)


def test_bad_gains_are_refused_with_one_line(two_link):
    with raises_exactly(GainError, "SlotineLi: gamma must be a number or a list of 20 numbers >= 0 (one per "
                                   "parameter: 10 per link x 2 links + friction), got shape (3,)"):
        SlotineLi(two_link, DT, gamma=[1.0, 2.0, 3.0])
    with raises_exactly(GainError, "SlotineLi: lam must be positive definite, its smallest eigenvalue is -1"):
        SlotineLi(two_link, DT, lam=-1.0)
    with raises_exactly(GainError, "SlotineLi: viscous must be true or false, got 1"):
        SlotineLi(two_link, DT, viscous=1)


PAPER_20 = REPO / "scripts" / "scenarios" / "paper_afc_20.toml"


def test_scenario_derives_the_gains_and_the_cli_prints_them(tmp_path, capsys):
    from afcontrol.cli.main import main
    from afcontrol.scenario import build, load_scenario
    from afcontrol.scenario.slotine_li import slotine_li_tuning

    sc = load_scenario(PAPER_20)
    setup = build(sc, controller="slotine_li")  # a baseline without parameters: the derived gains
    g = slotine_li_tuning(sc, setup.robot, setup.trajectory, setup.timing)
    np.testing.assert_array_equal(setup.controller.gamma, g.params["gamma"])
    np.testing.assert_array_equal(setup.controller.kd, g.params["kd"])
    assert g.numbers["error_bound_p"] == 0.2 and g.numbers["gamma0"] == g.numbers["gamma_startup"]
    own = build(sc, controller="slotine_li", params={"gamma": 0.5, "viscous": True})  # explicit values win
    assert np.all(own.controller.gamma == 0.5) and own.controller.theta.size == 22
    tight = build(sc, controller="slotine_li", params={"preset": "tuned", "error_bound": 0.6})
    assert not np.array_equal(tight.controller.kd, setup.controller.kd)  # K_D is bounded by the lightest plant
    from afcontrol.errors import ConfigError

    with raises_exactly(ConfigError, f"{PAPER_20}: controller.params: design bound 'friction_bound' is not used by "
                                     f"slotine_li's tuned preset; allowed: error_bound"):
        build(sc, controller="slotine_li", params={"preset": "tuned", "friction_bound": 1.0})
    with raises_exactly(ConfigError, f"{PAPER_20}: controller.params: preset 'tuned' exists for adaptive_fuzzy and "
                                     f"slotine_li only, not 'pd_gravity'"):
        build(sc, controller="pd_gravity", params={"preset": "tuned"})
    out = tmp_path / "run"
    assert main(["run", str(PAPER_20), "--controller", "slotine_li", "--out", str(out), "--no-plots",
                 "--set", "timing.duration=0.5"]) == 0
    text = capsys.readouterr().out
    assert "slotine_li gains (afcontrol.controllers.slotine_li.slotine_li_gains)" in text
    assert f"  gamma0 = {g.numbers['gamma0']:.4g}" in text and (out / "result.npz").is_file()


def test_beyond_tables_carry_slotine_li_beside_the_others():
    """The 'beyond the paper' targets and Markdown accept the Slotine-Li rows (synthetic numbers, no simulation)."""
    from types import SimpleNamespace

    from afcontrol.reproduce.beyond import ARM_RUNS, TWO_LINK_RUNS, Run, markdown, targets

    assert "Slotine-Li" in TWO_LINK_RUNS and "Slotine-Li" in ARM_RUNS
    two = {p: {k: Run(k, None, None, {"rms_late": [1e-5, 2e-5], "rms_early": [2e-5, 3e-5], "chattering": [0.1, 0.1],
                                      "chattering_vs_ct": [1.0, 1.0], "frozen_r2": [0.9, 0.9], "r2": [0.9, 0.9],
                                      "frozen_r2_f_plus_d": [0.9, 0.9], "status": "completed"})
               for k in TWO_LINK_RUNS} for p in (0.2, 0.5)}
    for runs in two.values():
        runs["paper AFC"].numbers.update(theta_norm_end=[1.0, 1.0], max_abs_fhat_late=[1.0, 1.0])
        runs["tuned AFC"].numbers.update(theta_norm_end=[1.0, 1.0], max_abs_fhat_late=[1.0, 1.0],
                                         max_abs_f_late=[1.0, 1.0])
    res = SimpleNamespace(joint_names=("j1", "j2"))
    arm = {k: Run(k, res, None, {"rms_second_half": [1e-4, 2e-4 if k == "Slotine-Li" else 3e-4],
                                 "chattering_vs_ct": [1.0, 1.5], "steady_tv_vs_ct": [1.0, 1.0], "success": True,
                                 "message": "completed", "status": "completed"}) for k in ARM_RUNS}
    tg = targets(two, {"arm": arm})
    assert {t["id"] for t in tg} >= {"arm_arm_better", "arm_arm_calm"}
    md = markdown({"two_link": two, "arms": {"arm": arm}, "targets": tg}, "explained", 1.0)
    assert "| Slotine-Li | 1.00e-05, 2.00e-05 |" in md
    assert "| arm | j2 | 3.00e-04 | 3.00e-04 | 3.00e-04 | 2.00e-04 | 1.50 | 1.00 | 1.50 | completed |" in md


@pytest.mark.parametrize("override, message", [
    ("initial.q=[0.1, 0.2, 0.3]", "initial.q must be a number or a list of 2 numbers (one per joint), got 3 values"),
    ('initial.q=["a", "b"]', "initial.q must be a number or a list of 2 numbers (one per joint), got ['a', 'b'] "
                             "(a list)"),
    ('controller.baselines.slotine_li.error_bound="abc"',
     "controller.params: tuned preset: error_bound must be in [0, 1), got 'abc'"),
])
def test_a_bad_value_for_the_slotine_li_tuning_is_one_line(tmp_path, capsys, override, message):
    from afcontrol.cli.main import main

    args = ["run", str(PAPER_20), "--controller", "slotine_li", "--set", override, "--out", str(tmp_path / "o")]
    assert main(args) == 2
    assert capsys.readouterr().err == f"afcontrol: error: {PAPER_20}: {message}\n"
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ the compiled law (single run and batch)


def _compiled_regressor(c, q, v, q_d, v_d, a_d):
    """Run the law once on a throw-away copy of c's workspace; return (Y, g0, q̇_r, q̈_r) as it computed them."""
    from afcontrol.controllers.slotine_kernels import slotine_li_step

    ws = c._ws.copy()
    slotine_li_step(*c._coords(q, q_d), v, v_d, a_d, ws)
    view = lambda name: ws[c._w.iws[4 * c._w.slots[name]]:][:c._w.view(name).size].reshape(c._w.view(name).shape)
    ref = view("ref")
    return view("Y"), view("g0"), ref[2].copy(), ref[3].copy()


@pytest.mark.parametrize("arm", ["panda", "ur5", "three_link"])
def test_compiled_regressor_equals_pinocchios(arm, three_link):
    robot = three_link if arm == "three_link" else afcontrol.load_robot(arm)
    n, m, d = robot.nv, robot.model, robot.model.createData()
    c = SlotineLi(robot, DT, lam=np.linspace(3.0, 7.0, n), kd=2.0, gamma=0.1, viscous=True, coulomb=True)
    rng = np.random.default_rng(3)
    for _ in range(3):
        q, v, v_d, a_d = rng.uniform(-1.5, 1.5, size=(4, n))
        q_d = q + rng.normal(scale=0.1, size=n)
        Y, g0, vr, ar = _compiled_regressor(c, q, v, q_d, v_d, a_d)
        np.testing.assert_allclose(vr, v_d - c.lam @ (q - q_d), rtol=0, atol=1e-14)
        np.testing.assert_allclose(ar, a_d - c.lam @ (v - v_d), rtol=0, atol=1e-14)
        ref = regressor(m, d, q, v, vr, ar, True, True, 0.01)
        assert np.abs(ref).max() > 1.0 and np.abs(Y - ref).max() < 1e-12 * np.abs(ref).max()
        np.testing.assert_allclose(g0, pin.computeGeneralizedGravity(m, d, q), rtol=0, atol=1e-12)


def test_compiled_regressor_handles_prismatic_and_refuses_other_joints():
    model = pin.Model()
    j1 = model.addJoint(0, pin.JointModelPZ(), pin.SE3.Identity(), "slide")
    model.appendBodyToJoint(j1, pin.Inertia(2.0, np.array([0.1, 0.0, 0.2]), np.diag([0.1, 0.2, 0.3])), pin.SE3.Identity())
    j2 = model.addJoint(j1, pin.JointModelRevoluteUnaligned(np.array([0.6, 0.0, 0.8])),
                        pin.SE3(pin.utils.rotate("x", 0.3), np.array([0.0, 0.5, 0.1])), "turn")
    model.appendBodyToJoint(j2, pin.Inertia(1.0, np.array([0.3, 0.1, 0.0]), np.diag([0.05, 0.1, 0.1])),
                            pin.SE3.Identity())
    from afcontrol.model.robot import RobotModel

    robot = RobotModel(model)
    c = SlotineLi(robot, DT, lam=5.0, kd=1.0, gamma=0.1)
    q, v, q_d, v_d, a_d = np.array([[0.2, -0.7], [0.5, 1.1], [0.1, -0.5], [0.3, 0.2], [-1.0, 2.0]])
    Y, g0, vr, ar = _compiled_regressor(c, q, v, q_d, v_d, a_d)
    d = model.createData()
    np.testing.assert_allclose(Y, regressor(model, d, q, v, vr, ar), rtol=0, atol=1e-12)
    from afcontrol.controllers.slotine_kernels import tree_arrays

    model.addJoint(j2, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")  # RobotModel refuses it first
    with raises_exactly(GainError, "SlotineLi: the regressor handles 1-DoF revolute and prismatic joints only; "
                                   "joint 'ball' is JointModelSpherical"):
        tree_arrays(model)


def test_batched_slotine_li_equals_single_runs_with_non_default_parameters(two_link):
    from afcontrol.batch import simulate_batch
    from afcontrol.plant import Friction, PaperDisturbance
    from afcontrol.trajectories import PaperTrajectory

    kw = dict(lam=[8.0, 12.0], kd=[[20.0, 2.0], [2.0, 10.0]], gamma=np.linspace(0.2, 2.0, 24), viscous=True,
              coulomb=True, coulomb_smoothing=0.05, projection=True)
    traj, timing = PaperTrajectory(), Timing(0.3, DT)
    plants = [Plant(two_link, error=ScaleError(p), disturbance=PaperDisturbance(),
                    friction=Friction(np.full(2, 0.2), np.full(2, 0.1), 0.05)) for p in (0.2, 0.6, -0.3)]
    q0s = [[0.05, -0.02], [-0.03, 0.04], [0.0, 0.0]]
    batch = [SlotineLi(two_link, DT, **kw) for _ in plants]
    results = simulate_batch(two_link, plants, batch, traj, timing, q0s=q0s, progress=False)
    for b, (plant, rb) in enumerate(zip(plants, results)):
        single = SlotineLi(two_link, DT, **kw)
        rs = simulate(two_link, plant, single, traj, timing, q0=q0s[b], progress=False)
        assert rb.success and rs.success and rb.metadata["controller"] == rs.metadata["controller"]
        for key in ("q", "v", "tau"):
            assert np.abs(getattr(rb, key) - getattr(rs, key)).max() < 1e-9
        for key in rs.diagnostics:
            assert np.abs(rb.diagnostics[key] - rs.diagnostics[key]).max() < 1e-9
        assert np.abs(batch[b].theta - single.theta).max() < 1e-9  # the final estimate too
        assert rs.diagnostics["theta_change"][-1] > 0.1  # it adapted


# ------------------------------------------------------------------ the tuned preset from a scenario


def test_scenario_alpha_and_beta_set_the_slotine_li_gains_own_or_inherited():
    from afcontrol.errors import ConfigError
    from afcontrol.scenario import build, load_scenario

    sc = load_scenario(PAPER_20)
    own = build(sc, controller="slotine_li", params={"alpha": 50.0, "beta": 400.0})
    np.testing.assert_allclose(np.diag(own.controller.lam), [40.0, 40.0])  # fast root of s^2 + 50 s + 400
    assert own.tuning.numbers["alpha"] == [50.0, 50.0] and own.tuning.numbers["beta"] == [400.0, 400.0]
    shared = sc.with_overrides({"controller.params.alpha": 50.0, "controller.params.beta": 400.0})
    baseline = build(shared, controller="slotine_li")  # a baseline: the scenario's bandwidth
    np.testing.assert_array_equal(baseline.controller.lam, own.controller.lam)
    np.testing.assert_array_equal(baseline.controller.gamma, own.controller.gamma)
    with raises_exactly(ConfigError, f"{PAPER_20}: controller.params.alpha is read by preset = 'tuned' only "
                                     f"(for slotine_li)"):
        build(sc, controller="slotine_li", params={"preset": "paper", "alpha": 50.0})


def test_any_class_with_a_tune_gets_the_tuned_preset(two_link):
    from types import SimpleNamespace

    from afcontrol.controllers import ComputedTorque, register
    from afcontrol.controllers.registry import REGISTRY
    from afcontrol.errors import ConfigError
    from afcontrol.scenario import build, load_scenario

    seen = {}

    def tune(robot, trajectory, timing, *, alpha=100.0, error_bound=0.0, q0=None):
        seen.update(alpha=alpha, error_bound=error_bound, q0=q0)
        return SimpleNamespace(params={"alpha": 2.0 * alpha, "beta": 25.0}, explain=lambda: "tuned")

    class TunedCT(ComputedTorque):
        name = "tuned_ct"

    TunedCT.tune = staticmethod(tune)
    sc = load_scenario(PAPER_20)
    register(TunedCT)
    try:
        setup = build(sc, controller="tuned_ct", params={"preset": "tuned", "alpha": 30.0, "error_bound": 0.4})
        assert seen["alpha"] == 30.0 and seen["error_bound"] == 0.4 and seen["q0"] is not None
        np.testing.assert_array_equal(np.diag(setup.controller.alpha), [30.0, 30.0])  # an explicit value wins
        np.testing.assert_array_equal(np.diag(setup.controller.beta), [25.0, 25.0])  # the derived one
        assert setup.tuning.explain() == "tuned"
        with raises_exactly(ConfigError, f"{PAPER_20}: controller.params: design bound 'friction_bound' is not used "
                                         f"by tuned_ct's tuned preset; allowed: error_bound"):
            build(sc, controller="tuned_ct", params={"preset": "tuned", "friction_bound": 1.0})
        with raises_exactly(ConfigError, f"{PAPER_20}: controller.params: preset 'tuned' exists for adaptive_fuzzy, "
                                         f"slotine_li and tuned_ct only, not 'pd_gravity'"):
            build(sc, controller="pd_gravity", params={"preset": "tuned"})
        TunedCT.tune = staticmethod(lambda robot, timing: None)
        with raises_exactly(ConfigError, f"{PAPER_20}: controller.params: tuned_ct's tune must take (robot, "
                                         f"trajectory, timing, ...) first, got (robot, timing)"):
            build(sc, controller="tuned_ct", params={"preset": "tuned"})
        TunedCT.tune = staticmethod(lambda robot, trajectory, timing: {"alpha": 1.0})
        with raises_exactly(ConfigError, f"{PAPER_20}: controller.params: tuned_ct's tune must return an object "
                                         f"with a dict 'params', got dict"):
            build(sc, controller="tuned_ct", params={"preset": "tuned"})
    finally:
        REGISTRY.pop("tuned_ct", None)


def test_the_nominal_armature_is_a_known_term_of_the_law():
    from conftest import TWO_LINK_URDF

    robot = afcontrol.load_robot(TWO_LINK_URDF, armature=[0.3, 0.1])
    q, v, a = np.array([0.4, -0.8]), np.array([1.0, -0.5]), np.array([2.0, 3.0])
    for arm in (robot, afcontrol.load_robot(TWO_LINK_URDF)):
        c = SlotineLi(arm, DT, lam=5.0, kd=2.0, gamma=0.0)
        # on the reference (e = ė = 0: s = 0, q̇_r = q̇, q̈_r = q̈_d) the law is the nominal inverse dynamics
        np.testing.assert_allclose(c.compute(0.0, q, v, q, v, a), pin.rnea(arm.model, arm.model.createData(), q, v, a),
                                   rtol=0, atol=1e-12)
    assert np.asarray(robot.model.armature).tolist() == [0.3, 0.1]
