"""A single run on the compiled step (``simulate(step="compiled")``, the default where it applies) equals the
Python loop (``step="python"``) to 1e-9, for every registered controller and constructor parameter, every
integrator, sensing and stops; and the runs it cannot take go to the Python loop, each for a named reason."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import afcontrol
from afcontrol.controllers import ComputedTorque, make_controller
from afcontrol.errors import SimulationError
from afcontrol.plant import Friction, PaperDisturbance, Payload, Plant, ScaleError
from afcontrol.scenario import build, run_setup
from afcontrol.simulation import JOINT_FIELDS, Timing, simulate
from afcontrol.simulation.simulator import compiled_refusal
from afcontrol.trajectories import PaperTrajectory, Sinusoid
from conftest import raises_exactly
from test_batch import PythonLaw
from test_laws import DT, NON_DEFAULT, _cases, _max_diff
from test_sensing import EVERYTHING, SENSING_FIELDS, _scenario

REPO = Path(__file__).resolve().parents[1]


def _both(robot, plant, make, traj, timing, **kwargs):
    """The same run on each loop: (compiled result, its controller, Python result, its controller)."""
    cc, cp = make(), make()
    rc = simulate(robot, plant, cc, traj, timing, progress=False, step="compiled", **kwargs)
    rp = simulate(robot, plant, cp, traj, timing, progress=False, step="python", **kwargs)
    assert (rc.metadata["step"], rp.metadata["step"]) == ("compiled", "python")
    return rc, cc, rp, cp


@pytest.mark.parametrize("name, param", list(_cases()))
def test_compiled_equals_python_loop_for_every_parameter(two_link, name, param):
    kwargs = NON_DEFAULT[name][param]
    plant = Plant(two_link, error=ScaleError(0.3), disturbance=PaperDisturbance(),
                  friction=Friction(np.full(2, 0.1), np.full(2, 0.05), 0.05))
    rc, cc, rp, cp = _both(two_link, plant, lambda: make_controller(name, two_link, DT, **kwargs),
                           PaperTrajectory(), Timing(0.25, DT), q0=[0.05, -0.02])
    assert rc.success and rp.success and rc.t.size == rp.t.size == 250
    assert _max_diff(rc, rp) < 1e-9
    assert np.abs(cc.diag - cp.diag).max() < 1e-9 and np.abs(cc.tau - cp.tau).max() < 1e-9  # final state too
    assert np.abs(rc.f).max() > 0 and rc.metadata["controller"] == rp.metadata["controller"]


@pytest.mark.parametrize("integrator, viscous, dt_sim, log_every", [
    ("rk4", 0.1, 1e-3, 1), ("euler", 0.1, 2.5e-4, 3), ("implicit", 400.0, 1e-3, 2), ("auto", 400.0, 5e-4, 1)])
def test_compiled_equals_python_loop_for_every_integrator(panda, integrator, viscous, dt_sim, log_every):
    n = panda.nv
    plant = Plant(panda, error=ScaleError(0.2), friction=Friction(np.full(n, viscous), np.full(n, 0.2), 0.05),
                  torque_limit=np.full(n, 40.0))
    traj = Sinusoid(np.full(n, 0.2), np.full(n, 0.25), np.linspace(0, 1, n), panda.coordinates(panda.q_ref))
    timing = Timing(0.2, dt_sim, 1e-3, log_every=log_every)
    rc, cc, rp, cp = _both(panda, plant, lambda: make_controller("adaptive_fuzzy", panda, 1e-3), traj, timing,
                           integrator=integrator)
    assert rc.success and rp.success
    assert rc.metadata["timing"] == rp.metadata["timing"]
    assert rc.t.size == rp.t.size == len(range(0, 200, log_every))
    assert _max_diff(rc, rp) < 1e-9


def test_compiled_equals_python_loop_with_sensing_and_actuation():
    for overrides in (EVERYTHING, {**EVERYTHING, "sensing.delay": 0, "seed": 3}):
        setup = build(_scenario(overrides, 0.3))
        rc = run_setup(setup, progress=False, step="compiled")
        rp = run_setup(build(_scenario(overrides, 0.3)), progress=False, step="python")
        assert rc.success and rp.success and rc.metadata["sensing"] == rp.metadata["sensing"]
        for field in ("t", *JOINT_FIELDS, *SENSING_FIELDS):
            a, b = getattr(rc, field), getattr(rp, field)
            assert np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))) < 1e-9, field


def test_a_run_stops_at_the_same_step_with_the_same_message_on_both_loops(two_link):
    traj, timing, plant = PaperTrajectory(), Timing(0.4, DT), Plant(two_link, error=ScaleError(0.2))
    diverges = _both(two_link, plant, lambda: make_controller("computed_torque", two_link, DT, alpha=1e5),
                     traj, timing)
    nan_torque = _both(two_link, plant, lambda: make_controller("computed_torque", two_link, DT, beta=1e308), traj,
                       timing, q0=[1.0, -1.0])
    for rc, _, rp, _ in (diverges, nan_torque):
        assert not rc.success and (rc.message, rc.t.size) == (rp.message, rp.t.size)
        assert rc.metadata["timing"]["control_steps_done"] == rp.metadata["timing"]["control_steps_done"]
        assert _max_diff(rc, rp) < 1e-9
    assert diverges[0].message.startswith("simulation diverged at t = 0.0020 s: joint 'joint1' velocity reached")
    assert nan_torque[0].message == "controller returned a non-finite torque at t = 0.0000 s on joint 'joint1'"


def test_auto_takes_the_compiled_loop_where_it_can(two_link):
    plant, traj, timing = Plant(two_link), PaperTrajectory(), Timing(0.01, DT)
    r = simulate(two_link, plant, ComputedTorque(two_link, DT), traj, timing, progress=False)
    assert r.metadata["step"] == "compiled"
    r = simulate(two_link, plant, PythonLaw(two_link, DT), traj, timing, progress=False)
    assert r.metadata["step"] == "python" and r.success


def test_every_run_the_compiled_loop_cannot_take_is_named(two_link, pendulum_continuous, tmp_path):
    plant = Plant(two_link)
    ct = ComputedTorque(two_link, DT)
    assert compiled_refusal(two_link, plant, ct) is None
    assert compiled_refusal(two_link, plant, ct, callback=print) == \
        "a callback (a live viewer) is called from the Python loop"
    assert compiled_refusal(two_link, plant, PythonLaw(two_link, DT)) == "PythonLaw has no compiled law"

    class Tweaked(ComputedTorque):
        def compute(self, t, q, v, q_d, v_d, a_d):
            return super().compute(t, q, v, q_d, v_d, a_d) * 2.0

    assert compiled_refusal(two_link, plant, Tweaked(two_link, DT)) == "Tweaked overrides ComputedTorque.compute"
    other = afcontrol.load_robot(str(REPO / "urdf" / "two_link.urdf"), armature=[0.1, 0.1])
    assert compiled_refusal(two_link, plant, ComputedTorque(other, DT)) == \
        "the controller is not built on the robot's model (two_link)"
    pc = pendulum_continuous
    assert compiled_refusal(pc, Plant(pc), ComputedTorque(pc, DT)) == \
        "double_pendulum_continuous has joints that are not revolute or prismatic (nq = 4, nv = 2)"
    mimic = afcontrol.load_robot(str(REPO / "urdf" / "mimic_arm.urdf"))
    assert compiled_refusal(mimic, Plant(mimic), ComputedTorque(mimic, DT)) == f"{mimic.name} has mimic joints"
    payload = Plant(two_link, payloads=[Payload("link2", 0.5, t_on=0.005)])
    assert compiled_refusal(two_link, payload, ct) == "the plant has payload events (1)"
    heavy = two_link.model.copy()
    heavy.armature[:] = 0.2
    assert compiled_refusal(two_link, Plant(two_link, base=heavy), ct) == "the plant's armature is not the model's"
    longer = tmp_path / "longer.urdf"  # joint2 1.5 m from joint1, not 1 m
    longer.write_text((REPO / "urdf" / "two_link.urdf").read_text().replace(
        '<origin xyz="1 0 0" rpy="0 0 0"/>\n    <axis', '<origin xyz="1.5 0 0" rpy="0 0 0"/>\n    <axis'))
    bent = Plant(two_link, base=afcontrol.load_robot(str(longer)).model)
    assert compiled_refusal(two_link, bent, ct) == \
        "member 0's plant differs from the nominal model in more than its inertias"


def test_the_step_argument_is_checked(two_link):
    plant, traj, timing = Plant(two_link), PaperTrajectory(), Timing(0.01, DT)
    with raises_exactly(SimulationError, "step must be one of 'auto', 'compiled', 'python', got 'numba'"):
        simulate(two_link, plant, ComputedTorque(two_link, DT), traj, timing, step="numba")
    with raises_exactly(SimulationError, "step='compiled' cannot run this simulation: PythonLaw has no compiled "
                                         "law; use step='auto' or 'python'"):
        simulate(two_link, plant, PythonLaw(two_link, DT), traj, timing, step="compiled")


def test_the_prepared_entry_point_refuses_blocks_of_another_type(two_link, monkeypatch):
    """The step's compiled entry point is called without numba's argument checks: a tile refuses a reference
    or disturbance block whose numba type is not the one it was prepared for (a wrong layout would otherwise be
    read as this one), and a single run's f log is a one-row placeholder (f is computed after the run)."""
    from afcontrol.simulation import fused

    tiles = []
    prepare = fused.Tile.prepare

    def spy(self, REF, table, cfg):
        tiles.append((self, REF, table, cfg))
        return prepare(self, REF, table, cfg)

    monkeypatch.setattr(fused.Tile, "prepare", spy)
    r = simulate(two_link, Plant(two_link), ComputedTorque(two_link, DT), PaperTrajectory(), Timing(0.003, DT),
                 progress=False, step="compiled")
    tile, REF, table, cfg = tiles[0]
    assert tile.L[-1].shape == (1, 1, 2) and r.f.shape == (3, 2) and np.isfinite(r.f).all()
    tile.done = False  # (each call below is refused before the step runs: a valid one would log past the end)
    strided = np.zeros((1, 3, 4))[:, :, ::2]  # (1, 3, 2), not contiguous
    for ref, tab in ((strided, table), (REF.astype(np.float32), table), (REF, table[..., None])):
        with pytest.raises(TypeError, match="^the compiled step was prepared for "):
            tile.run(0, 1, ref, tab, cfg)
