"""The command line: outputs of run / compare / paper, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from afcontrol.cli.main import main
from afcontrol.simulation import Result

from conftest import REPO

TWO_LINK = str(REPO / "urdf" / "two_link.urdf")


def scenario_file(tmp_path, controller="adaptive_fuzzy", duration=0.5):
    p = tmp_path / "s.toml"
    p.write_text(f'''name = "cli_case"
[robot]
source = "{TWO_LINK}"
[plant.error]
kind = "scale"
p = 0.2
[[plant.disturbance]]
kind = "paper"
[controller]
name = "{controller}"
params = {{ preset = "paper" }}
[trajectory]
kind = "paper"
[timing]
duration = {duration}
dt_sim = 0.001
''')
    return p


def test_robots_lists_the_arms(capsys):
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    for name in ("panda", "ur5", "kinova", "double_pendulum_continuous"):
        assert f"  {name} " in out


def test_inspect_prints_the_summary(capsys):
    assert main(["inspect", TWO_LINK]) == 0
    out = capsys.readouterr().out
    assert "controlled joints: 2 (nq = 2, nv = 2)" in out
    assert "total moving mass: 2.000 kg" in out


def test_inspect_joint_selection_and_unknown_joint(capsys):
    assert main(["inspect", "panda", "--joints", "panda_joint1", "panda_joint2"]) == 0
    assert "controlled joints: 2 (nq = 2, nv = 2)" in capsys.readouterr().out
    assert main(["inspect", "panda", "--joints", "panda_joint9"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("afcontrol: error: unknown joint 'panda_joint9' (did you mean ")
    assert err.count("\n") == 1


def test_run_writes_result_metrics_and_plots(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(scenario_file(tmp_path)), "--out", str(out), "--csv"]) == 0
    names = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert names == ["metrics.json", "plots/error.png", "plots/estimate.png", "plots/torques.png",
                     "plots/tracking.png", "result.csv", "result.npz"]
    res = Result.load(out / "result.npz")
    assert res.t.shape == (500,) and res.success
    m = json.loads((out / "metrics.json").read_text())
    e = res.diagnostics["e"][res.t >= 0.25 - 1e-12]
    np.testing.assert_allclose(m["rms_error_window"], np.sqrt((e ** 2).mean(axis=0)), rtol=1e-12)
    assert (out / "result.csv").read_text().count("\n") == 501
    assert not list(tmp_path.glob(".out.*")), "the temporary folder was left behind"


def test_run_set_overrides_and_controller_switch(tmp_path):
    out = tmp_path / "o"
    assert main(["run", str(scenario_file(tmp_path)), "--out", str(out), "--no-plots", "--controller",
                 "computed_torque", "--set", "plant.error.p=0.5", "--set", "timing.duration=0.2"]) == 0
    res = Result.load(out / "result.npz")
    assert res.metadata["controller"]["name"] == "computed_torque"
    assert res.metadata["plant"]["error"]["p"] == 0.5 and res.t.shape == (200,)


def test_bad_set_is_a_one_line_error(tmp_path, capsys):
    assert main(["run", str(scenario_file(tmp_path)), "--set", "novalue"]) == 2
    assert capsys.readouterr().err == "afcontrol: error: --set expects KEY=VALUE, got 'novalue'\n"


def test_compare_writes_one_table(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", str(scenario_file(tmp_path, duration=0.3)), "--controllers", "computed_torque",
                 "robust", "--out", str(out), "--no-plots"]) == 0
    table = (out / "metrics.md").read_text()
    assert table.count("| computed_torque |") == 2 and table.count("| robust |") == 2
    js = json.loads((out / "metrics.json").read_text())
    assert set(js) == {"computed_torque", "robust"}


def test_view_of_a_missing_result_is_an_error(tmp_path, capsys):
    assert main(["view", str(tmp_path / "nope.npz")]) == 2
    assert capsys.readouterr().err == f"afcontrol: error: result file not found: {str(tmp_path / 'nope.npz')!r}\n"


def test_paper_writes_figures_report_and_claims(tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["paper", "--out", str(out), "--no-beyond"]) == 0
    for name in ("figure4.png", "figure5.png", "metrics.md", "metrics.json", "report.md", "report.json"):
        assert (out / name).is_file(), name
    report = json.loads((out / "report.json").read_text())
    metrics = json.loads((out / "metrics.json").read_text())
    claims = {c["id"]: c for c in report["claims"]}
    rms = {k: np.array(v["rms_error_window"]) for k, v in metrics.items()}
    assert claims["afc_20_tracks"]["holds"] == bool(np.all(rms["paper_afc_20"] < 1e-2))
    assert claims["afc_50_errors"]["holds"] == bool(np.all(rms["paper_afc_50"] > 2 * rms["paper_afc_20"]))
    assert claims["robust_less_precise_50"]["holds"] == bool(np.all(rms["paper_robust_50"] > rms["paper_afc_50"]))
    # what our simulation finds (the report says so plainly): at 50 % the paper's robust controller is
    # MORE precise than the paper's adaptive one, contrary to its section 4
    assert claims["robust_less_precise_50"]["holds"] is False
    assert claims["afc_20_tracks"]["holds"] is True
    assert "does not hold" in (out / "report.md").read_text()
    assert len(list((out / "results").glob("*.npz"))) == 8


def test_import_afcontrol_loads_no_viewer_or_plotting():
    code = ("import sys, afcontrol, afcontrol.scenario, afcontrol.metrics, afcontrol.simulation;"
            "bad = [m for m in ('matplotlib', 'meshcat', 'pinocchio.visualize') if m in sys.modules];"
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == ""


def test_console_script_is_installed():
    out = subprocess.run(["afcontrol", "robots"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "panda" in out.stdout


def test_run_html_export_and_view_html(tmp_path, capsys):
    out, html = tmp_path / "o", tmp_path / "run.html"
    assert main(["run", str(scenario_file(tmp_path, controller="computed_torque", duration=1.0)), "--out", str(out),
                 "--no-plots", "--html", str(html), "--fps", "10"]) == 0
    text = capsys.readouterr().out
    size = html.stat().st_size
    assert f"wrote {html} ({size / 1e6:.2f} MB)" in text
    page = html.read_text()
    assert page.lstrip().lower().startswith("<!doctype html") or "<html" in page[:500].lower()
    html2 = tmp_path / "view.html"
    assert main(["view", str(out / "result.npz"), "--html", str(html2), "--fps", "10"]) == 0
    assert html2.stat().st_size > 100_000


def test_html_into_a_missing_folder_is_refused_before_the_run(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", str(scenario_file(tmp_path)), "--out", str(out), "--html", str(tmp_path / "no" / "x.html")]) == 2
    assert capsys.readouterr().err == f"afcontrol: error: --html: folder {str(tmp_path / 'no')!r} does not exist\n"
    assert not out.exists()


def test_a_diverging_run_keeps_its_rows_and_says_why(tmp_path, capsys):
    sc = REPO / "scripts" / "scenarios" / "tuned_two_link_50.toml"  # has a metrics window [25, 30] s
    out = tmp_path / "o"
    assert main(["run", str(sc), "--out", str(out), "--no-plots", "--set", "controller.params.eta1=1e15"]) == 1
    text = capsys.readouterr().out
    assert "FAILED: simulation diverged at t = " in text and "(kept 2 rows)" in text
    assert "note: the run stopped before the metrics window: metrics of its second half" in text
    res = Result.load(out / "result.npz")
    assert not res.success and res.t.size == 2 and np.all(np.isfinite(res.q))
    m = json.loads((out / "metrics.json").read_text())
    assert m["success"] is False and m["message"] == res.message


def test_a_run_failing_at_the_first_step_writes_its_message(tmp_path, capsys):
    sc = REPO / "scripts" / "scenarios" / "paper_robust_20.toml"
    out = tmp_path / "o"
    assert main(["run", str(sc), "--out", str(out), "--set", "controller.params.rho=1e200"]) == 1
    m = json.loads((out / "metrics.json").read_text())
    assert m == {"success": False, "rows": 0, "note": "no row was logged",
                 "message": "controller returned a non-finite torque at t = 0.0000 s on joint 'joint1'"}


@pytest.mark.parametrize("args, message", [
    (["--out", "{tmp}/afile"], "output folder '{tmp}/afile' exists and is not a folder"),
    (["--export-plant", "{tmp}/no/p.urdf"], "--export-plant: folder '{tmp}/no' does not exist"),
    (["--controller", "robust", "--set", "controller.params.rho=3"],
     "--set controller.params.rho applies to the scenario's controller 'adaptive_fuzzy', not to --controller "
     "robust; use --set controller.baselines.robust.rho=..."),
])
def test_run_option_errors_before_running(args, message, tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    sc = str(REPO / "scripts" / "scenarios" / "paper_afc_20.toml")
    argv = ["run", sc] + [a.format(tmp=tmp_path) for a in args]
    if "--out" not in args:
        argv += ["--out", str(tmp_path / "o")]
    assert main(argv) == 2
    assert capsys.readouterr().err == f"afcontrol: error: {message.format(tmp=tmp_path)}\n"
    assert not (tmp_path / "o").exists()


def test_view_of_a_file_that_is_not_a_result(tmp_path, capsys):
    p = tmp_path / "empty.npz"
    p.write_bytes(b"")
    assert main(["view", str(p)]) == 2
    assert capsys.readouterr().err.startswith(f"afcontrol: error: {str(p)!r} is not an afcontrol result file: ")


def test_rerun_into_the_same_folder_removes_stale_plots(tmp_path):
    out = tmp_path / "o"
    assert main(["run", str(scenario_file(tmp_path, duration=0.2)), "--out", str(out)]) == 0
    assert (out / "plots" / "estimate.png").is_file()
    assert main(["run", str(scenario_file(tmp_path, duration=0.2)), "--out", str(out), "--controller",
                 "computed_torque"]) == 0
    assert not (out / "plots" / "estimate.png").exists() and (out / "plots" / "tracking.png").is_file()


@pytest.mark.parametrize("plant, message", [
    ('[plant.error]\nkind = "scale"\np = -1.5\n',
     "parameter error p = -1.5 would make every mass non-positive (1 + p = -0.5); p must be > -1"),
    ('[[plant.payload]]\nlink = "hand"\nmass = 1.0\n', "payload link 'hand' does not exist"),
])
def test_bad_plant_through_the_cli(plant, message, tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(f'name = "x"\n[robot]\nsource = "{TWO_LINK}"\n[timing]\nduration = 0.1\n' + plant)
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == f"afcontrol: error: {message}\n"
    assert not (tmp_path / "o").exists()


def test_run_prints_the_tuned_settings_that_ran(tmp_path, capsys):
    # one derivation: the printout is the controller's, design bounds included
    scenario = REPO / "scripts" / "scenarios" / "tuned_two_link_50.toml"
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--no-plots", "--set", "timing.duration=0.05",
                 "--set", "outputs.window=[0.0, 0.05]", "--set", "controller.params.error_bound=0.3", "--set", "controller.params.disturbance_bound=2.0"]) == 0
    text = capsys.readouterr().out
    assert "  error_bound_p = 0.3\n      design bound error_bound = 0.3\n" in text
    assert "  max_abs_d_estimate = [2, 2]\n" in text
    from afcontrol.scenario import build, load_scenario

    setup = build(load_scenario(scenario, overrides={"timing.duration": 0.05, "controller.params.error_bound": 0.3,
                                                     "controller.params.disturbance_bound": 2.0}))
    assert setup.tuning.explain() in text
    assert setup.controller.eta1 == setup.tuning.numbers["eta"]
    assert f"  eta = {setup.tuning.numbers['eta']:.4g}\n" in text
