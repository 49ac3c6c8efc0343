"""The command line: outputs of run / compare / paper, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from afcontrol.cli.main import main
from afcontrol.simulation import Result

from conftest import REPO, margin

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
                     "plots/tracking.png", "report.html", "result.csv", "result.npz"]  # report.html: issue 13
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


def test_paper_checks_out_and_html_before_running_the_cases(tmp_path, monkeypatch, capsys):
    from afcontrol.reproduce import paper

    monkeypatch.setattr(paper, "run_cases", lambda echo=print: pytest.fail("the cases ran before the check"))
    taken = tmp_path / "taken"
    taken.write_text("a file")
    assert main(["paper", "--out", str(taken)]) == 2
    assert capsys.readouterr().err == f"afcontrol: error: output folder {str(taken)!r} exists and is not a folder\n"
    missing = tmp_path / "no" / "run.html"
    assert main(["paper", "--out", str(tmp_path / "p"), "--html", str(missing)]) == 2
    assert capsys.readouterr().err == f"afcontrol: error: --html: folder {str(missing.parent)!r} does not exist\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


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
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=margin(120), check=True)
    assert out.stdout.strip() == ""


def test_console_script_is_installed():
    out = subprocess.run(["afcontrol", "robots"], capture_output=True, text=True, timeout=margin(120))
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
    assert "RMS e (window)" not in text  # no per-joint window table for a run that diverged
    res = Result.load(out / "result.npz")
    assert not res.success and res.t.size == 2 and np.all(np.isfinite(res.q))
    m = json.loads((out / "metrics.json").read_text())
    assert m["success"] is False and m["message"] == res.message
    assert (m["status"], m["flags"], m["label"], m["rows"]) == ("diverged", [], "FAILED (diverged)", 2)
    assert m["rms_error_window"] is None and m["max_error_window"] is None and m["r2_window"] is None
    assert f"FAILED: {res.message} (kept 2 rows); wall time " in text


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


def test_a_run_removes_the_temporary_folder_a_killed_run_left_beside_its_output(tmp_path, capsys):
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    leftover = tmp_path / f".out.{proc.pid}.k2j3h4ab"
    (leftover / "plots").mkdir(parents=True)
    (leftover / "result.npz").write_bytes(b"half-written")
    assert main(["run", str(scenario_file(tmp_path, duration=0.05)), "--out", str(tmp_path / "out"), "--no-plots"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "s.toml"]


def _saved_result(tmp_path, capsys):
    """A short run's result.npz as (arrays by name, the decoded JSON header)."""
    out = tmp_path / "out"
    assert main(["run", str(scenario_file(tmp_path, duration=0.05)), "--out", str(out), "--no-plots"]) == 0
    capsys.readouterr()
    with np.load(out / "result.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    return arrays, json.loads(str(arrays["header"]))


def _view_altered(tmp_path, arrays, header) -> int:
    """Write the altered arrays and header as bad.npz and return the exit code of ``afcontrol view`` on it."""
    arrays["header"] = np.array(json.dumps(header))
    np.savez_compressed(tmp_path / "bad.npz", **arrays)
    return main(["view", str(tmp_path / "bad.npz"), "--html", str(tmp_path / "bad.html")])


@pytest.mark.parametrize("change, message", [
    ({"t": "reversed"}, "'t' must increase, but t[1] = 0.048 follows t[0] = 0.049"),
    ({"header_metadata": None}, "its header has no 'metadata'"),
    ({"header_metadata": [1]}, "header 'metadata' must be a JSON object, got list"),
    ({"q": "strings"}, "'q' must hold real numbers, got dtype <U1"),
    ({"q": "truncated"}, "'q' must have shape (50, 2) for 50 times and the header's 2 joint names, got (47, 2)"),
])
def test_view_of_a_hostile_result_is_one_line(tmp_path, capsys, change, message):
    arrays, header = _saved_result(tmp_path, capsys)
    for key, value in change.items():
        if key.startswith("header_"):
            header.pop(key[7:]) if value is None else header.__setitem__(key[7:], value)
        elif value == "reversed":
            arrays[key] = arrays[key][::-1].copy()
        elif value == "strings":
            arrays[key] = np.full(arrays[key].shape, "a")
        else:
            arrays[key] = arrays[key][:-3]
    assert _view_altered(tmp_path, arrays, header) == 2
    path = str(tmp_path / "bad.npz")
    assert capsys.readouterr().err == f"afcontrol: error: {path!r} is not an afcontrol result file: {message}\n"
    assert not (tmp_path / "bad.html").exists()


@pytest.mark.parametrize("meta, message", [
    ({"scenario": [1]}, "the result's metadata 'scenario' must be a JSON object, got list"),
    ({"robot": 5}, "the result's metadata 'robot' must be a JSON object, got int"),
    ({"robot": {"origin": 3}}, "the result does not say which robot it was computed with"),
])
def test_view_checks_the_metadata_it_reads(tmp_path, capsys, meta, message):
    arrays, header = _saved_result(tmp_path, capsys)
    header["metadata"] = meta
    assert _view_altered(tmp_path, arrays, header) == 2
    assert capsys.readouterr().err == f"afcontrol: error: {message}\n"


def test_a_deeply_nested_set_value_is_one_line(tmp_path, capsys):
    deep = "[" * 50_000 + "]" * 50_000
    assert main(["run", str(scenario_file(tmp_path)), "--set", f"initial.q={deep}", "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == "afcontrol: error: --set initial.q: the value nests lists or tables too deeply\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


# -- meshes: package lookup, missing and non-mesh files ---------------------------------------
def _hostile_arm(tmp_path):
    """two_link.urdf inside a ROS package: a mesh via package:// (a real OBJ with a secret in a comment),
    one at a secret local file that is not a mesh, one missing."""
    pkg = tmp_path / "ws" / "arm_description"
    (pkg / "meshes").mkdir(parents=True)
    corners = "".join(f"v {x} {y} {z}\n" for x in (-0.05, 0.05) for y in (-0.05, 0.05) for z in (-0.05, 0.05))
    faces = "f 1 2 4\nf 1 4 3\nf 5 7 8\nf 5 8 6\nf 1 5 6\nf 1 6 2\nf 3 4 8\nf 3 8 7\nf 1 3 7\nf 1 7 5\nf 2 6 8\nf 2 8 4\n"
    (pkg / "meshes" / "tip.obj").write_text(corners + faces + "# KEY=hunter2-in-a-comment\n")
    (tmp_path / "secret").mkdir()
    (tmp_path / "secret" / "token.obj").write_text("TOKEN=hunter2-do-not-leak\n")
    text = (REPO / "urdf" / "two_link.urdf").read_text()
    text = text.replace('<sphere radius="0.075"/>', '<mesh filename="package://arm_description/meshes/tip.obj"/>', 1)
    text = text.replace('<sphere radius="0.075"/>', '<mesh filename="../../../secret/token.obj"/>', 1)
    text = text.replace('<box size="0.12 0.12 0.12"/>', '<mesh filename="package://arm_description/meshes/gone.stl"/>')
    urdf = pkg / "urdf" / "arm.urdf"
    urdf.parent.mkdir()
    urdf.write_text(text)
    return urdf


def test_run_and_view_go_on_without_bad_meshes_and_leak_nothing(tmp_path, capsys, caplog):
    import logging

    urdf = _hostile_arm(tmp_path)
    sc = scenario_file(tmp_path, controller="computed_torque", duration=0.2)
    sc.write_text(sc.read_text().replace(TWO_LINK, str(urdf)))
    assert main(["inspect", str(urdf), "--missing-meshes", "error"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("afcontrol: error: mesh 'package://arm_description/meshes/gone.stl' of link 'base_link' "
                          "(visual) not found; looked in: ") and err.count("\n") == 1
    assert err.rstrip().endswith("; also missing or not a mesh: '../../../secret/token.obj'")
    with caplog.at_level(logging.WARNING, logger="afcontrol.model"):
        assert main(["run", str(sc), "--out", str(tmp_path / "out"), "--no-plots"]) == 0  # warn: goes on
    assert [r.getMessage() for r in caplog.records] == [
        f"{urdf}: 1 mesh not found ('package://arm_description/meshes/gone.stl'); 1 mesh file refused "
        f"('../../../secret/token.obj' (no vertex and face lines: not a Wavefront OBJ)); going on without them "
        f"(dynamics need no meshes; a viewer draws simple geometry)"]
    page = tmp_path / "page.html"
    assert main(["view", str(tmp_path / "out" / "result.npz"), "--html", str(page), "--fps", "5"]) == 0
    data = page.read_bytes()
    # the mesh found through the URDF's own package is drawn, as triangles, not as the file's bytes
    for secret in (b"TOKEN=hunter2-do-not-leak", b"KEY=hunter2-in-a-comment"):
        assert secret not in data and not any(form in data for form in _base64_forms(secret)), secret
    assert main(["run", str(sc), "--out", str(tmp_path / "out2"), "--no-plots", "--missing-meshes", "error"]) == 2
    assert not (tmp_path / "out2").exists()


def _base64_forms(secret: bytes) -> list[bytes]:
    """The secret's base64 text at each of the 3 alignments it can have inside a longer base64 string."""
    import base64

    forms = []
    for shift in range(3):
        enc = base64.b64encode(b"\0" * shift + secret)
        forms.append(enc[4 if shift else 0:-4])
    return forms


def test_package_dir_flag_on_run(tmp_path, capsys):
    import trimesh

    elsewhere = tmp_path / "elsewhere" / "my_arm" / "meshes"
    elsewhere.mkdir(parents=True)
    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(elsewhere / "tip.stl")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text((REPO / "urdf" / "two_link.urdf").read_text().replace(
        '<sphere radius="0.075"/>', '<mesh filename="package://my_arm/meshes/tip.stl"/>'))
    sc = scenario_file(tmp_path, controller="computed_torque", duration=0.1)
    sc.write_text(sc.read_text().replace(TWO_LINK, str(urdf)).replace("[plant.error]", 'missing_meshes = "error"\n'
                                                                                    "[plant.error]"))
    assert main(["run", str(sc), "--out", str(tmp_path / "a"), "--no-plots"]) == 2
    assert "mesh 'package://my_arm/meshes/tip.stl' of link 'link1' (visual) not found" in capsys.readouterr().err
    assert main(["run", str(sc), "--out", str(tmp_path / "b"), "--no-plots",
                 "--package-dir", str(tmp_path / "elsewhere")]) == 0
    meta = Result.load(tmp_path / "b" / "result.npz").metadata["scenario"]["data"]["robot"]
    assert meta["package_dirs"] == [str((tmp_path / "elsewhere").resolve())]
    assert meta["missing_meshes"] == "error"


def _status_line(text: str) -> str:
    """The run's summary line, without its wall time and output folder (which vary)."""
    line = next(x for x in text.splitlines() if "; wall time " in x)
    return line.split("; wall time ")[0]


def test_a_saturated_run_that_does_not_track_says_so(tmp_path, capsys):
    sc = REPO / "scripts" / "scenarios" / "paper_afc_20.toml"
    out = tmp_path / "o"
    assert main(["run", str(sc), "--out", str(out), "--no-plots", "--set", "plant.torque_limit=[5, 5]"]) == 0
    assert _status_line(capsys.readouterr().out) == (
        "completed; SATURATED: joint1 99.6 % of steps (peak applied 5 N·m, commanded 3208 N·m), joint2 87.5 % of "
        "steps (peak applied 5 N·m, commanded 1536 N·m); NOT TRACKING: joint1 window RMS e 1.89 rad > 0.5 × "
        "reference RMS 0.666 rad, joint2 window RMS e 1.18 rad > 0.5 × reference RMS 1.33 rad")
    m = json.loads((out / "metrics.json").read_text())
    assert (m["status"], m["flags"], m["label"]) == ("completed", ["saturated", "not tracking"],
                                                     "completed, SATURATED, NOT TRACKING")
    assert m["peak_applied_torque"] == [5.0, 5.0] and m["peak_torque"][0] > 3000
    assert m["summary"].startswith("completed; SATURATED: joint1 99.6 % of steps")


def test_a_clean_run_and_a_payload_event_in_the_summary_line(tmp_path, capsys):
    sc = REPO / "scripts" / "scenarios" / "paper_afc_20.toml"
    assert main(["run", str(sc), "--out", str(tmp_path / "a"), "--no-plots", "--set", "timing.duration=3.0",
                 "--set", 'plant.payload=[{link = "link2", mass = 0.5, t_on = 2.0}]']) == 0
    assert _status_line(capsys.readouterr().out) == \
        "completed; events: payload of 0.5 kg attached to 'link2' at t = 2.000 s"
    assert main(["run", str(sc), "--out", str(tmp_path / "b"), "--no-plots", "--set", "timing.duration=3.0"]) == 0
    assert _status_line(capsys.readouterr().out) == "completed"


def test_compare_marks_a_diverged_run_and_shows_no_window_metrics(tmp_path, capsys):
    sc = REPO / "scripts" / "scenarios" / "paper_afc_20.toml"
    out = tmp_path / "c"
    assert main(["compare", str(sc), "--controllers", "adaptive_fuzzy", "computed_torque", "--out", str(out),
                 "--no-plots", "--set", "controller.params.eta1=1e15", "--set", "timing.duration=2.0"]) == 1
    text = capsys.readouterr().out
    assert "  adaptive_fuzzy: FAILED: simulation diverged at t = 0.0020 s: joint 'joint1' velocity reached " in text
    assert "  computed_torque: completed\n" in text
    table = (out / "metrics.md").read_text().splitlines()
    assert table[0].endswith("| status |")
    assert table[2] == "| adaptive_fuzzy | joint1 | – | – | – | – | – | FAILED (diverged) |"
    assert table[4].startswith("| computed_torque | joint1 | 9.") and table[4].endswith("| n/a | completed |")
    assert "| adaptive_fuzzy | joint2 | – | – | – | – | – | FAILED (diverged) |" in text
    js = json.loads((out / "metrics.json").read_text())
    assert js["adaptive_fuzzy"]["rms_error_window"] is None and js["adaptive_fuzzy"]["status"] == "diverged"


def test_version_flag_and_python_dash_m(capsys):
    import afcontrol

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out == f"afcontrol {afcontrol.__version__}\n"
    proc = subprocess.run([sys.executable, "-m", "afcontrol", "--version"], capture_output=True, text=True,
                          cwd=REPO, timeout=120)
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, f"afcontrol {afcontrol.__version__}\n", "")
    proc = subprocess.run([sys.executable, "-m", "afcontrol", "inspect", "nowhere_robot_xyz"], capture_output=True,
                          text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 2 and proc.stderr.startswith("afcontrol: error: ") and "Traceback" not in proc.stderr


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


def test_run_and_compare_show_the_startup_peaks_and_overshoots(tmp_path, capsys):
    sc = scenario_file(tmp_path, controller="computed_torque", duration=0.3)
    assert main(["run", str(sc), "--out", str(tmp_path / "r"), "--no-plots", "--no-report",
                 "--set", "outputs.startup_window=0.1"]) == 0
    text = capsys.readouterr().out
    assert " peak tau start-up  peak tau window overshoots" in text
    assert "(start-up: [0, 0.1] s; peak tau: of the torque reaching the plant, before its limit, N·m; " in text
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["startup"] == [0.0, 0.1] and len(m["startup_peak_torque"]) == 2 and len(m["startup_overshoots"]) == 2
    assert main(["compare", str(sc), "--controllers", "computed_torque", "--out", str(tmp_path / "c"), "--no-plots",
                 "--no-report"]) == 0
    text = capsys.readouterr().out
    assert "  computed_torque: start-up [0, 0.299] s: peak τ " in text  # shorter than 1 s: all its rows
    table = (tmp_path / "c" / "metrics.md").read_text()
    assert ("| run | joint | peak abs τ, start-up (N·m) | peak abs τ, window (N·m) | start-up / window peak τ "
            "| start-up overshoots | status |") in table
    assert table.count("| computed_torque, start-up | joint") == 2


def test_step_picks_the_loop_and_is_checked_before_anything_is_written(tmp_path, capsys):
    """--step of run and compare: the loop that ran is in the result; a loop the run cannot take, or a name that
    is not a loop, is one line with exit code 2 and nothing written."""
    from afcontrol.cli.main import STEPS
    from afcontrol.simulation.simulator import STEPS as SIMULATE_STEPS

    assert STEPS == SIMULATE_STEPS
    sc = str(scenario_file(tmp_path, duration=0.05))
    for step, ran in (("python", "python"), ("compiled", "compiled"), ("auto", "compiled")):
        out = tmp_path / step
        assert main(["run", sc, "--out", str(out), "--no-plots", "--no-report", "--step", step]) == 0
        assert Result.load(out / "result.npz").metadata["step"] == ran
    out = tmp_path / "cmp"
    assert main(["compare", sc, "--controllers", "computed_torque", "robust", "--out", str(out), "--no-plots",
                 "--no-report", "--step", "python"]) == 0
    assert [Result.load(out / f"{c}.npz").metadata["step"] for c in ("computed_torque", "robust")] == ["python"] * 2
    capsys.readouterr()  # a plugin's controller with --step compiled: tests/test_plugins.py
    assert main(["run", sc, "--view", "--out", str(tmp_path / "no"), "--step", "compiled"]) == 2  # no server started
    assert capsys.readouterr() == ("", "afcontrol: error: --step compiled cannot run this scenario: a callback (a "
                                       "live viewer) is called from the Python loop; use --step auto or python\n")
    assert not (tmp_path / "no").exists()
    with pytest.raises(SystemExit) as exc:
        main(["run", sc, "--step", "numba"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument --step: invalid choice: 'numba' (choose from 'auto', 'compiled', 'python')" in err
