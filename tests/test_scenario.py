"""Scenario files: schema checks with exact messages, building, round trips, shipped scenarios."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from afcontrol.cli.main import main
from afcontrol.errors import ConfigError, TrajectoryError
from afcontrol.reproduce.cases import paper_scenarios
from afcontrol.scenario import build, load_scenario, run_scenario, scenario_from_dict
from afcontrol.simulation import Result

from conftest import REPO, raises_exactly

SCENARIOS = REPO / "scripts" / "scenarios"
TWO_LINK = str(REPO / "urdf" / "two_link.urdf")


def short(**over) -> dict:
    """A 0.2 s two-link scenario as a mapping."""
    d = {"name": "short", "robot": {"source": TWO_LINK},
         "plant": {"error": {"kind": "scale", "p": 0.2}, "disturbance": [{"kind": "paper"}]},
         "controller": {"name": "computed_torque", "params": {"alpha": 20.0, "beta": 100.0}},
         "trajectory": {"kind": "paper"}, "timing": {"duration": 0.2, "dt_sim": 0.001}}
    for k, v in over.items():
        d[k] = v
    return d


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


BASE = f'''name = "bad"
[robot]
source = "{TWO_LINK}"
[trajectory]
kind = "paper"
[timing]
duration = 0.1
'''

BAD = [
    ("unknown_key", BASE + "[plant]\nfrction = 1\n",
     "{f}: unknown key 'plant.frction'; allowed keys in [plant]: error, friction, disturbance, disturbance_scale, "
     "torque_limit, payload, source"),
    ("unknown_top", "colour = 1\n" + BASE,
     "{f}: unknown key 'colour'; allowed keys: robot, name, description, seed, plant, controller, trajectory, "
     "initial, timing, outputs, sensing, actuation"),
    ("wrong_type", BASE.replace("duration = 0.1", 'duration = "long"'),
     "{f}: timing.duration must be an integer or a number, got 'long' (a string)"),
    ("wrong_literal", BASE.replace('kind = "paper"', 'kind = "circle"'),
     "{f}: trajectory.kind must be one of 'paper', 'sinusoid', 'quintic', 'spline', 'csv', 'sum_of_sines', got 'circle' (a string)"),
    ("missing_robot", 'name = "x"\n[timing]\nduration = 1.0\n',
     "{f}: missing required table [robot] (with source = a URDF path or robot name)"),
    ("not_multiple", BASE.replace("duration = 0.1", "duration = 0.1\ndt_sim = 0.001\ndt_control = 0.0025"),
     "{f}: timing: dt_control = 0.0025 s must be an integer multiple of dt_sim = 0.001 s (ratio 2.5)"),
    ("negative_duration", BASE.replace("duration = 0.1", "duration = -1.0"),
     "{f}: timing: duration must be a positive number of seconds, got -1.0"),
    ("not_pd", BASE + '[controller]\nname = "computed_torque"\nparams = { alpha = [10.0, -1.0] }\n',
     "{f}: controller.params: ComputedTorque: alpha must be positive definite, its smallest eigenvalue is -1"),
    ("unknown_param", BASE + '[controller]\nname = "robust"\nparams = { alpah = 1.0 }\n',
     "{f}: controller.params: unknown parameter 'alpah' for robust; allowed: alpha, beta, Q, rho, gamma"),
    ("unknown_controller", BASE + '[controller]\nname = "lqr"\n',
     "{f}: unknown controller 'lqr'; choose from adaptive_fuzzy, computed_torque, pd_gravity, robust, slotine_li"),
    ("bad_toml", BASE + "[plant\n", None),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_scenarios_fail_with_their_message(case, tmp_path):
    _, text, message = case
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        build(load_scenario(path))
    if message is None:
        assert str(info.value).startswith(f"{path}: invalid TOML: ")
    else:
        assert str(info.value) == message.format(f=path)


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_scenarios_through_the_cli_write_nothing(case, tmp_path, capsys):
    _, text, message = case
    path = write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("afcontrol: error: ")
    if message is not None:
        assert err == f"afcontrol: error: {message.format(f=path)}\n"
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_reference_outside_limits_is_reported_before_the_run(tmp_path):
    d = short(trajectory={"kind": "sinusoid", "amplitude": [8.0, 0.1], "frequency": [0.1, 0.1]},
              timing={"duration": 5.0, "dt_sim": 0.001})
    with raises_exactly(TrajectoryError, "reference leaves the position limits: joint 'joint1' reaches 6.290 rad "
                                         "at t = 1.440 s, limits [-6.283, 6.283]"):
        build(scenario_from_dict(d))


def test_round_trip_load_run_save_load(tmp_path):
    sc = scenario_from_dict(short())
    res = run_scenario(sc, progress=False)
    path = res.save(tmp_path / "r.npz")
    back = Result.load(path)
    for name in ("t", "q", "v", "a", "q_d", "tau", "tau_d", "f"):
        np.testing.assert_array_equal(getattr(res, name), getattr(back, name))
    assert back.metadata["scenario"]["data"] == sc.raw
    again = run_scenario(scenario_from_dict(back.metadata["scenario"]["data"]), progress=False)
    np.testing.assert_array_equal(again.q, res.q)


def test_overrides_change_the_run():
    sc = scenario_from_dict(short())
    sc2 = sc.with_overrides({"plant.error.p": 0.5, "controller.params.alpha": 30.0})
    assert sc2.plant.error.p == 0.5 and sc2.controller.params["alpha"] == 30.0
    assert sc.plant.error.p == 0.2
    with raises_exactly(ConfigError, "<scenario>: unknown key 'plant.error.q'; allowed keys in [plant.error]: "
                                     "kind, p, mass, com, inertia"):
        sc.with_overrides({"plant.error.q": 1})


def test_paths_are_relative_to_the_scenario_file(tmp_path):
    (tmp_path / "sub").mkdir()
    csv = tmp_path / "sub" / "ref.csv"
    t = np.linspace(0, 1, 11)
    np.savetxt(csv, np.column_stack([t, 0.1 * t ** 2 * (3 - 2 * t), -0.1 * t ** 2 * (3 - 2 * t)]), delimiter=",",
               header="t,joint1,joint2", comments="")
    p = tmp_path / "sub" / "s.toml"
    p.write_text(BASE.replace('kind = "paper"', 'kind = "csv"\nfile = "ref.csv"'))
    setup = build(load_scenario(p))
    assert setup.trajectory.n == 2
    np.testing.assert_allclose(setup.trajectory.evaluate(1.0).qd, [0.1, -0.1], atol=1e-12)


def test_shipped_paper_files_equal_the_builtin_cases():
    for name, data in paper_scenarios().items():
        on_disk = tomllib.loads((SCENARIOS / f"{name}.toml").read_text())
        assert on_disk == data, name


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_builds(path):
    setup = build(load_scenario(path))
    assert setup.robot.nv == setup.trajectory.n == setup.controller.n
    assert setup.timing.control_steps == round(setup.timing.duration / setup.timing.dt_control)


def test_baselines_inherit_alpha_beta_and_take_their_own_tables():
    d = short(controller={"name": "adaptive_fuzzy", "params": {"preset": "paper", "alpha": 50.0, "beta": 60.0},
                          "baselines": {"pd_gravity": {"kp": 10.0, "kd": 2.0}}})
    sc = scenario_from_dict(d)
    ct = build(sc, controller="computed_torque").controller
    assert np.allclose(np.diag(ct.alpha), 50.0) and np.allclose(np.diag(ct.beta), 60.0)
    pd = build(sc, controller="pd_gravity").controller
    assert np.allclose(np.diag(pd.kp), 10.0)
    rob = build(sc, controller="robust").controller
    assert rob.rho == 10.0 and np.allclose(np.diag(rob.alpha), 50.0)


# ---------------------------------------------------------------- hostile files: one line, exit 2, nothing written

INT64 = "-9223372036854775808 to 9223372036854775807"
STEPS = ("{f}: timing: duration = {d} s at dt_sim = {h} s is {n} integration steps, more than the 1e+10 a run may "
         "take (about a day at 1e5 steps/s); shorten the duration or raise dt_sim")


def _deep_key() -> str:
    key = "description" + "[0]" * 31
    return key[:60] + "..."


HOSTILE = [
    ("name_dotdot", BASE.replace('name = "bad"', 'name = "../../../x"'),
     "{f}: name must be {rule}, got '../../../x' (it names the output folder results/<name>)"),
    ("name_empty", BASE.replace('name = "bad"', 'name = ""'),
     "{f}: name must be {rule}, got '' (it names the output folder results/<name>)"),
    ("name_nul", BASE.replace('name = "bad"', 'name = "a\\u0000b"'),
     "{f}: name must be {rule}, got 'a\\x00b' (it names the output folder results/<name>)"),
    ("name_slash", BASE.replace('name = "bad"', 'name = "a/b"'),
     "{f}: name must be {rule}, got 'a/b' (it names the output folder results/<name>)"),
    ("utf16", BASE.encode("utf-16"),
     "{f}: a scenario file must be UTF-8 text; byte 0xff at offset 0 is not UTF-8 (binary, UTF-16 or Latin-1?): "
     "save it as UTF-8"),
    ("latin1", ('description = "caf\xe9"\n' + BASE).encode("latin-1"),
     "{f}: a scenario file must be UTF-8 text; byte 0xe9 at offset 18 is not UTF-8 (binary, UTF-16 or Latin-1?): "
     "save it as UTF-8"),
    ("binary", bytes(range(128, 256)) * 4,
     "{f}: a scenario file must be UTF-8 text; byte 0x80 at offset 0 is not UTF-8 (binary, UTF-16 or Latin-1?): "
     "save it as UTF-8"),
    ("deep_50000", "x = " + "[" * 50_000 + "]" * 50_000 + "\n" + BASE,
     "{f}: invalid TOML: tables or lists nested deeper than Python can parse (at most 32 levels are allowed)"),
    ("deep_40", "description = " + "[" * 40 + "]" * 40 + "\n" + BASE,
     "{f}: " + _deep_key() + " nests tables or lists more than 32 levels deep"),
    ("too_large", "# " + "x" * (4 * 2**20) + "\n" + BASE,
     "{f}: a scenario file is at most 4 MiB; this one is larger (long data belongs in a CSV trajectory file)"),
    ("long_description", f'description = "{"x" * 20_000}"\n' + BASE,
     "{f}: description is 20000 characters long; text values are limited to 10000 characters"),
    ("duration_int_beyond_64_bits", BASE.replace("duration = 0.1", "duration = 99999999999999999999999999"),
     "{f}: timing.duration = 99999999999999999999999999 is beyond TOML's 64-bit integers (" + INT64 + ")"),
    ("duration_1e9", BASE.replace("duration = 0.1", "duration = 1e9"),
     STEPS.replace("{d}", "1e+09").replace("{h}", "0.001").replace("{n}", "1e+12")),
    ("duration_1e9_unchecked",
     BASE.replace('kind = "paper"', 'kind = "paper"\ncheck_limits = false').replace("duration = 0.1", "duration = 1e9"),
     STEPS.replace("{d}", "1e+09").replace("{h}", "0.001").replace("{n}", "1e+12")),
    ("duration_1e26", BASE.replace("duration = 0.1", "duration = 1e26"),
     STEPS.replace("{d}", "1e+26").replace("{h}", "0.001").replace("{n}", "1e+29")),
    ("dt_sim_1e-300", BASE.replace("duration = 0.1", "duration = 0.1\ndt_sim = 1e-300"),
     STEPS.replace("{d}", "0.1").replace("{h}", "1e-300").replace("{n}", "1e+299")),
    ("duration_20000", BASE.replace("duration = 0.1", "duration = 20000"),
     "{f}: timing: the log of this run would take 2.83 GiB (20000000 rows of 19 numbers), more than the 2 GiB "
     "allowed; log every k-th control step with log_every >= 2, or shorten the run (duration = 20000 s at "
     "dt_control = 0.001 s)"),
    ("initial_q_strings", BASE + '[initial]\nq = ["a", "b"]\n',
     "{f}: initial.q must be a number or a list of 2 numbers (one per joint), got ['a', 'b'] (a list)"),
    ("initial_q_nested", BASE + '[initial]\nq = [[0.0, 0.0]]\n',
     "{f}: initial.q must be a number or a list of 2 numbers (one per joint), got [[0.0, 0.0]] (a list)"),
    ("seed_negative", "seed = -1\n" + BASE, "{f}: seed must be an integer >= 0, got -1"),
    ("noise_seed_negative", BASE + '[[plant.disturbance]]\nkind = "noise"\nstd = 0.1\nseed = -3\n',
     "{f}: plant.disturbance[0].seed must be an integer >= 0, got -3"),
]


def _write_any(tmp_path: Path, content) -> Path:
    p = tmp_path / "s.toml"
    if isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_text(content, encoding="utf-8")
    return p


@pytest.mark.parametrize("case", HOSTILE, ids=[c[0] for c in HOSTILE])
def test_hostile_scenarios_fail_with_one_line(case, tmp_path):
    from afcontrol.output import NAME_RULE

    _, content, message = case
    path = _write_any(tmp_path, content)
    with raises_exactly(ConfigError, message.format(f=path, rule=NAME_RULE)):
        build(load_scenario(path))


@pytest.mark.parametrize("case", HOSTILE, ids=[c[0] for c in HOSTILE])
def test_hostile_scenarios_through_the_cli_leave_results_empty(case, tmp_path, capsys, monkeypatch):
    from afcontrol.output import NAME_RULE

    _, content, message = case
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results").mkdir()
    path = _write_any(tmp_path, content)
    assert main(["run", "s.toml", "--no-plots"]) == 2
    assert capsys.readouterr().err == f"afcontrol: error: {message.format(f='s.toml', rule=NAME_RULE)}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results", "s.toml"]
    assert list((tmp_path / "results").iterdir()) == []
    assert path.is_file()


def test_an_absolute_name_writes_nowhere(tmp_path, capsys, monkeypatch):
    from afcontrol.output import NAME_RULE

    target = tmp_path / "elsewhere"
    monkeypatch.chdir(tmp_path)
    write(tmp_path, BASE.replace('name = "bad"', f'name = "{target}"'))
    assert main(["run", "s.toml"]) == 2
    shown = repr(str(target)) if len(str(target)) <= 60 else \
        f"{str(target)[:60]!r}... ({len(str(target))} characters)"
    assert capsys.readouterr().err == (f"afcontrol: error: s.toml: name must be {NAME_RULE}, got {shown} "
                                       f"(it names the output folder results/<name>)\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_a_name_set_through_overrides_is_checked_too():
    from afcontrol.output import NAME_RULE

    sc = scenario_from_dict(short())
    with raises_exactly(ConfigError, f"<scenario>: name must be {NAME_RULE}, got '../up' (it names the output "
                                     f"folder results/<name>)"):
        sc.with_overrides({"name": "../up"})


def test_a_50_mb_description_through_the_api_is_refused():
    with raises_exactly(ConfigError, "<scenario>: description is 50000000 characters long; text values are "
                                     "limited to 10000 characters"):
        scenario_from_dict(short(description="x" * 50_000_000))


def test_a_metrics_window_outside_the_run_is_refused_before_any_work(tmp_path, capsys):
    """run/compare refuse an outputs.window outside [0, duration] before building or simulating (exit 2, one line,
    nothing written); the API's build() does not judge it (metrics do, with their own window)."""
    path = tmp_path / "short.toml"
    path.write_text(f'''[robot]\nsource = "{(REPO / "urdf" / "two_link.urdf").as_posix()}"\n[outputs]\nwindow = [25.0, 30.0]\n'''
                    '''[trajectory]\nkind = "sinusoid"\namplitude = 0.5\nfrequency = 0.2\n[timing]\nduration = 6.0\n''',
                    encoding="utf-8")
    for command in ("run", "compare"):
        out = tmp_path / command
        assert main([command, str(path), "--out", str(out), "--no-report"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"afcontrol: error: {path}: outputs.window [25, 30] s must satisfy 0 <= t0 < t1 <= "
                       f"timing.duration = 6 s"]
        assert not out.exists()
    assert main(["run", str(path), "--out", str(tmp_path / "ok"), "--no-report", "--no-plots",
                 "--set", "outputs.window=[4.0, 6.0]", "--set", "timing.duration=6.0"]) == 0


@pytest.mark.parametrize(("value", "message"), [
    ("0.0", "outputs.startup_window must be a time > 0 s (the start-up window [0, S] of the start-up metrics), got 0.0"),
    ("-1", "outputs.startup_window must be a time > 0 s (the start-up window [0, S] of the start-up metrics), got -1"),
    ("8.0", "outputs.startup_window = 8 s must be at most timing.duration = 6 s"),
])
def test_a_startup_window_that_is_not_a_time_in_the_run_is_refused_before_any_work(tmp_path, capsys, value, message):
    """outputs.startup_window S: run/compare refuse S <= 0 or S > duration (exit 2, one line, nothing written)."""
    from afcontrol.scenario.build import check_startup

    path = tmp_path / "s.toml"
    path.write_text(f'''[robot]\nsource = "{(REPO / "urdf" / "two_link.urdf").as_posix()}"\n'''
                    '''[trajectory]\nkind = "sinusoid"\namplitude = 0.5\nfrequency = 0.2\n[timing]\nduration = 6.0\n''',
                    encoding="utf-8")
    for command in ("run", "compare"):
        out = tmp_path / command
        assert main([command, str(path), "--out", str(out), "--no-report", "--set",
                     f"outputs.startup_window={value}"]) == 2
        assert capsys.readouterr().err.strip().splitlines() == [f"afcontrol: error: {path}: {message}"]
        assert not out.exists()
    check_startup(None, 6.0, "x")  # the default (1 s in the metrics) and the whole run are accepted
    check_startup(6.0, 6.0, "x")
    with raises_exactly(ConfigError, "x: outputs.startup_window must be a time > 0 s (the start-up window [0, S] of "
                                     "the start-up metrics), got True"):
        check_startup(True, 6.0, "x")
