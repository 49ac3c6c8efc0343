"""The user's own controllers: register(), --plugin FILE.py / MODULE, entry points, sweeps, refusals.

Checked: the worked example (examples/pid_gravity.py) runs through ``run``,
``compare`` and a sweep on two local worker processes; a sweep over
``controller.name`` on a scenario with adaptive-fuzzy parameters gives every
controller its own; a scenario naming a plugin controller is refused unless
the plugin was loaded explicitly; every bad plugin gets its one-line message;
the batch refuses plugin controllers (slotine_li has a compiled law) and a batched sweep falls
back to one-at-a-time runs.
"""

from __future__ import annotations

import re
import sys
import textwrap

import numpy as np
import pytest

import afcontrol.controllers.registry as registry
from afcontrol.cli.main import main
from afcontrol.controllers import Controller, controller_class, load_plugin, make_controller, register
from afcontrol.errors import ConfigError, PluginError, SimulationError
from afcontrol.plant import Plant
from afcontrol.simulation import Timing, simulate
from afcontrol.sweep import load_sweep, read_rows, run_sweep
from afcontrol.trajectories import PaperTrajectory
from conftest import REPO, raises_exactly

EXAMPLE = REPO / "examples" / "pid_gravity.py"
PAPER_20 = REPO / "scripts" / "scenarios" / "paper_afc_20.toml"


@pytest.fixture(autouse=True)
def clean_registry():
    """Each test starts from the built-ins and leaves them as they were."""
    saved = (dict(registry.REGISTRY), dict(registry.ORIGINS), dict(registry._LOADED), registry._entry_points_loaded)
    modules = set(sys.modules)
    yield
    registry.REGISTRY.clear()
    registry.REGISTRY.update(saved[0])
    registry.ORIGINS.clear()
    registry.ORIGINS.update(saved[1])
    registry._LOADED.clear()
    registry._LOADED.update(saved[2])
    registry._entry_points_loaded = saved[3]
    for name in set(sys.modules) - modules:
        if name.startswith("afcontrol_plugin_") or name.startswith("myctrl"):
            del sys.modules[name]


def _scenario(tmp_path, text: str, name: str = "s.toml"):
    """A copy of a shipped scenario in tmp_path (its robot path made absolute)."""
    path = tmp_path / name
    path.write_text(text.replace('source = "../../urdf/two_link.urdf"',
                                 f'source = "{(REPO / "urdf" / "two_link.urdf").as_posix()}"'))
    return path


class Hold(Controller):
    """τ = g0(q): holds nothing, a minimal valid controller."""

    name = "hold_gravity"

    def __init__(self, robot, dt, scale=1.0):
        super().__init__(robot, dt)
        self.scale = scale

    def reset(self):
        pass

    def compute(self, t, q, v, q_d, v_d, a_d):
        self.tau = self.scale * self.robot.gravity(q)
        return self.tau

    def params(self):
        return {"scale": self.scale}


def test_register_in_the_api_runs_on_the_single_run_step_loop(two_link):
    assert register(Hold) is Hold
    c = make_controller("hold_gravity", two_link, 1e-3, scale=0.5)
    res = simulate(two_link, Plant(two_link), c, PaperTrajectory(), Timing(duration=0.05, dt_sim=1e-3),
                   progress=False)
    assert res.success and res.metadata["controller"]["params"] == {"scale": 0.5}
    np.testing.assert_allclose(res.tau[0], 0.5 * two_link.gravity(res.q[0]), atol=1e-12)
    register(Hold)  # again: harmless
    assert controller_class("hold_gravity") is Hold


def _bad(tmp_path, body: str, name: str = "bad.py"):
    path = tmp_path / name
    path.write_text("from afcontrol.controllers import Controller\n" + textwrap.dedent(body))
    return path


BODY = """
class C(Controller):
    name = {name!r}
    def __init__(self, robot, dt{extra}):
        super().__init__(robot, dt)
    def reset(self): pass
    def compute(self, t, q, v, q_d, v_d, a_d): return self.tau
    def params(self): return {{}}
"""


def test_bad_plugins_get_one_line_naming_the_file_and_the_fault(tmp_path):
    f = _bad(tmp_path, BODY.format(name="", extra=""))
    with raises_exactly(PluginError, f"plugin file {str(f)!r}: controller class C has no name (set the class "
                                     f'attribute name = "my_controller")'):
        load_plugin(str(f))
    f = _bad(tmp_path, BODY.format(name="robust", extra=""))
    with raises_exactly(PluginError, f"plugin file {str(f)!r}: controller name 'robust' of C clashes with the "
                                     f"built-in RobustController; choose another name"):
        load_plugin(str(f))
    f = _bad(tmp_path, BODY.format(name="mine", extra=", gain"))
    with raises_exactly(PluginError, f"plugin file {str(f)!r}: controller class C: __init__ must be (self, robot, "
                                     f"dt, ...) with a default for every other parameter and no *args/**kwargs, got "
                                     f"(self, robot, dt, gain)"):
        load_plugin(str(f))
    f = _bad(tmp_path, BODY.format(name="mine", extra=", **kw"))
    with pytest.raises(PluginError, match=r"__init__ must be \(self, robot, dt, .*got \(self, robot, dt, \*\*kw\)$"):
        load_plugin(str(f))
    f = _bad(tmp_path, "\n\nx = 1\nraise RuntimeError('no robot here')\n")
    with raises_exactly(PluginError, f"plugin file {str(f)!r}: import failed: RuntimeError: no robot here (line 5)"):
        load_plugin(str(f))
    f = _bad(tmp_path, "def broken(:\n")
    with pytest.raises(PluginError, match=rf"^plugin file {re.escape(repr(str(f)))}: import failed: SyntaxError: "
                                          r".* \(line 2\)$"):
        load_plugin(str(f))
    f = _bad(tmp_path, "x = 1\n")
    with raises_exactly(PluginError, f"plugin file {str(f)!r}: defines no subclass of "
                                     f"afcontrol.controllers.Controller"):
        load_plugin(str(f))
    with raises_exactly(PluginError, "plugin file 'nowhere/missing.py': file not found"):
        load_plugin("nowhere/missing.py")
    with raises_exactly(PluginError, "plugin module 'no_such_pkg_xyz.ctrl': no module named 'no_such_pkg_xyz' "
                                     "(is it installed, or on PYTHONPATH?)"):
        load_plugin("no_such_pkg_xyz.ctrl")
    with raises_exactly(PluginError, "register: expected a subclass of afcontrol.controllers.Controller, got 3"):
        register(3)

    class Half(Controller):
        name = "half"

        def reset(self):
            pass

    with raises_exactly(PluginError, "register: controller class "
                                     "test_bad_plugins_get_one_line_naming_the_file_and_the_fault.<locals>.Half does "
                                     "not implement compute, params"):
        register(Half)
    assert "mine" not in registry.REGISTRY and "half" not in registry.REGISTRY


def test_two_plugins_cannot_take_one_name(tmp_path):
    a = _bad(tmp_path, BODY.format(name="twin", extra=""), "a.py")
    b = _bad(tmp_path, BODY.format(name="twin", extra=""), "b.py")
    load_plugin(str(a))
    assert load_plugin(str(a)) == load_plugin(str(a))  # loading again: the same classes, not a clash
    with raises_exactly(PluginError, f"plugin file {str(b)!r}: controller name 'twin' of C is already registered "
                                     f"by plugin file {str(a)!r}; choose another name"):
        load_plugin(str(b))


def test_cli_bad_plugin_is_one_line_exit_2(tmp_path, capsys):
    f = _bad(tmp_path, BODY.format(name="", extra=""))
    out = tmp_path / "out"
    assert main(["run", str(PAPER_20), "--plugin", str(f), "--controller", "x", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == (f"afcontrol: error: plugin file {str(f)!r}: controller class C has no name (set the class "
                   f'attribute name = "my_controller")\n')
    assert not out.exists()


def test_scenario_file_alone_never_imports_code(tmp_path, capsys):
    sc = _scenario(tmp_path, PAPER_20.read_text().replace('name = "adaptive_fuzzy"', 'name = "pid_gravity"'))
    assert 'name = "pid_gravity"' in sc.read_text()
    assert main(["run", str(sc), "--out", str(tmp_path / "o"), "--no-plots"]) == 2
    assert "unknown controller 'pid_gravity'; choose from adaptive_fuzzy, computed_torque, pd_gravity, robust, " \
           "slotine_li" in capsys.readouterr().err
    assert not any(m.startswith("afcontrol_plugin_") for m in sys.modules)


def test_example_runs_through_run_and_compare(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(PAPER_20), "--plugin", str(EXAMPLE), "--controller", "pid_gravity", "--out", str(out),
                 "--no-plots", "--set", "timing.duration=1.0"]) == 0
    assert "PIDGravity(" in capsys.readouterr().out and (out / "result.npz").is_file()
    from afcontrol.simulation import Result

    res = Result.load(out / "result.npz")
    assert res.metadata["controller"]["name"] == "pid_gravity" and res.success
    out = tmp_path / "cmp"
    assert main(["compare", str(PAPER_20), "--plugin", str(EXAMPLE), "--controllers", "pid_gravity", "slotine_li",
                 "computed_torque", "--out", str(out), "--no-plots", "--set", "timing.duration=1.0"]) == 0
    table = (out / "metrics.md").read_text()
    assert "| pid_gravity | joint1 |" in table and "| slotine_li | joint1 |" in table
    assert {p.name for p in out.glob("*.npz")} == {"pid_gravity.npz", "slotine_li.npz", "computed_torque.npz"}


def test_module_plugin_and_entry_point(tmp_path, monkeypatch):
    pkg = tmp_path / "myctrl"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "pid.py").write_text(EXAMPLE.read_text().replace('name = "pid_gravity"', 'name = "pid_module"'))
    (pkg / "ep.py").write_text(EXAMPLE.read_text().replace('name = "pid_gravity"', 'name = "pid_entry"'))
    dist = tmp_path / "myctrl-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: myctrl\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[afcontrol.controllers]\npid_entry = myctrl.ep:PIDGravity\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    (cls,) = load_plugin("myctrl.pid")
    assert cls.name == "pid_module" and controller_class("pid_module") is cls
    assert "pid_entry" not in registry.REGISTRY  # installed, not yet looked up
    ep = controller_class("pid_entry")  # the first lookup of an unknown name loads the entry points
    assert ep.__module__ == "myctrl.ep" and "pid_entry" in registry.names()
    assert registry.ORIGINS["pid_entry"] == "entry point 'pid_entry' (myctrl.ep:PIDGravity, package myctrl)"


SWEEP = """
name = "byo"
[grid]
"controller.name" = ["pid_gravity", "robust", "computed_torque", "slotine_li", "adaptive_fuzzy"]
[overrides]
"timing.duration" = 0.3
[execution]
batch = {batch}
[outputs]
window = [0.1, 0.3]
"""


@pytest.mark.parametrize("batch", [1, 5])
def test_sweep_over_controllers_gives_each_its_parameters_and_loads_plugins_in_workers(tmp_path, batch):
    # the base scenario sets adaptive-fuzzy parameters that robust, computed torque, ... do not take
    base = _scenario(tmp_path, PAPER_20.read_text().replace('preset = "paper"', 'preset = "tuned"\nq_sets = "auto"'),
                     "tuned.toml")
    assert 'q_sets = "auto"' in base.read_text()
    path = tmp_path / "byo.toml"
    path.write_text(f'scenario = "{base.as_posix()}"\n' + SWEEP.format(batch=batch))
    with raises_exactly(ConfigError, f"{path}: member 0 (controller.name=pid_gravity): unknown controller "
                                     f"'pid_gravity'; choose from adaptive_fuzzy, computed_torque, pd_gravity, "
                                     f"robust, slotine_li"):
        load_sweep(path)  # the sweep file cannot name code: the plugin is loaded by the caller
    load_plugin(str(EXAMPLE))
    sweep = load_sweep(path)
    params = {m.scenario["controller"]["name"]: m.scenario["controller"]["params"] for m in sweep.members}
    shared = {"preset": "paper", "alpha": 100.0, "beta": 100.0}  # as compare: paper preset, the scenario's gains
    assert params["robust"] == shared and params["computed_torque"] == shared
    assert params["pid_gravity"] == {} and params["slotine_li"] == {}
    assert params["adaptive_fuzzy"] == {"preset": "tuned", "q_sets": "auto", "alpha": 100.0, "beta": 100.0}
    report = run_sweep(sweep, tmp_path / "out", workers=2, progress=False, echo=lambda *a: None,
                       plugins=[str(EXAMPLE)])
    rows = {r["controller"]: r for r in read_rows(report.table)}
    assert sorted(rows) == ["adaptive_fuzzy", "computed_torque", "pid_gravity", "robust", "slotine_li"]
    assert {c: r["status"] for c, r in rows.items()} == dict.fromkeys(rows, "completed"), \
        {c: r["error"] for c, r in rows.items()}
    assert len({r["worker"] for r in rows.values()}) >= 1 and report.failed == 0


def test_batch_refuses_plugin_controllers(two_link):
    from afcontrol.batch import simulate_batch

    register(Hold)
    traj, timing = PaperTrajectory(), Timing(duration=0.01, dt_sim=1e-3)
    for name, cls_name in (("hold_gravity", "Hold"),):
        ctrls = [make_controller(name, two_link, 1e-3) for _ in range(2)]
        with raises_exactly(SimulationError, f"batched simulation does not support {cls_name}; supported: "
                                             f"AdaptiveFuzzyController, ComputedTorque, PDGravity, RobustController, SlotineLi"):
            simulate_batch(two_link, [Plant(two_link), Plant(two_link)], ctrls, traj, timing, progress=False)



def _registered(name: str) -> bool:
    from afcontrol.controllers.registry import REGISTRY

    return name in REGISTRY


def test_dask_workers_load_the_plugins(tmp_path):
    distributed = pytest.importorskip("distributed")
    from afcontrol.sweep.engines import DaskEngine

    load_plugin(str(EXAMPLE))
    path = tmp_path / "byo.toml"
    path.write_text(f'scenario = "{PAPER_20.as_posix()}"\n' + SWEEP.format(batch=1).replace(
        '"robust", "computed_torque", "slotine_li", "adaptive_fuzzy"', '"robust"'))
    sweep = load_sweep(path)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  host="127.0.0.1") as cluster:
        engine = DaskEngine(cluster.scheduler_address, plugins=[str(EXAMPLE)])
        try:  # the worker plugin has imported the file on every worker before any task
            assert list(engine.client.run(_registered, "pid_gravity").values()) == [True, True]
        finally:
            engine.close()
        report = run_sweep(sweep, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False,
                           echo=lambda *a: None, plugins=[str(EXAMPLE)])
    rows = {r["controller"]: r["status"] for r in read_rows(report.table)}
    assert rows == {"pid_gravity": "completed", "robust": "completed"}


def test_sweep_member_uses_the_controllers_baseline_table_and_sweep_params_on_top(tmp_path):
    text = PAPER_20.read_text().replace('preset = "paper"', 'preset = "tuned"\nq_sets = "auto"')
    base = _scenario(tmp_path, text + '\n[controller.baselines.robust]\nrho = 20.0\n', "base.toml")
    path = tmp_path / "sw.toml"
    path.write_text(f'scenario = "{base.as_posix()}"\n[grid]\n"controller.name" = ["robust", "adaptive_fuzzy"]\n'
                    f'"controller.params.alpha" = [50.0]\n')
    members = {m.scenario["controller"]["name"]: m.scenario["controller"]["params"] for m in load_sweep(path).members}
    assert members["robust"] == {"rho": 20.0, "alpha": 50.0}
    assert members["adaptive_fuzzy"] == {"preset": "tuned", "q_sets": "auto", "alpha": 50.0, "beta": 100.0}


def test_cli_sweep_loads_the_plugin_in_its_workers(tmp_path, capsys):
    path = tmp_path / "one.toml"
    path.write_text(f'scenario = "{PAPER_20.as_posix()}"\n' + SWEEP.format(batch=1).replace(
        '"pid_gravity", "robust", "computed_torque", "slotine_li", "adaptive_fuzzy"', '"pid_gravity"'))
    assert main(["sweep", str(path), "--workers", "1", "--out", str(tmp_path / "no")]) == 2  # no --plugin: refused
    assert "unknown controller 'pid_gravity'" in capsys.readouterr().err and not (tmp_path / "no").exists()
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--plugin", str(EXAMPLE), "--workers", "1", "--out", str(out)]) == 0
    (row,) = read_rows(out / "results.csv")
    assert row["controller"] == "pid_gravity" and row["status"] == "completed"


def test_step_compiled_refuses_a_plugin_controller_before_anything_is_written(tmp_path, capsys):
    """``--step compiled`` with a controller written in Python (no compiled law): one line, exit 2, no output."""
    out = tmp_path / "no"
    argv = ["run", str(PAPER_20), "--plugin", str(EXAMPLE), "--controller", "pid_gravity", "--out", str(out),
            "--step", "compiled"]
    assert main(argv) == 2
    assert capsys.readouterr().err == ("afcontrol: error: --step compiled cannot run this scenario: PIDGravity has no "
                                       "compiled law; use --step auto or python\n")
    assert not out.exists()
