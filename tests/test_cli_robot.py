"""``afcontrol run ROBOT`` / ``compare ROBOT``: a URDF path or a robot name runs its default scenario."""

from __future__ import annotations

import json
import tomllib

import numpy as np

from afcontrol.cli.main import main
from afcontrol.simulation import JOINT_FIELDS, Result

from conftest import TWO_LINK_URDF

SHORT = ["--set", "timing.duration=0.3", "--no-plots"]


def test_run_a_urdf_and_rerun_its_scenario_to_identical_numbers(tmp_path, capsys):
    first, second = tmp_path / "first", tmp_path / "second"
    assert main(["run", str(TWO_LINK_URDF), "--out", str(first), *SHORT]) == 0
    out = capsys.readouterr().out
    assert f"wrote the scenario used to {first / 'scenario.toml'}" in out
    text = (first / "scenario.toml").read_text()
    assert text.startswith("# afcontrol scenario generated for two_link (2 joints: joint1, joint2).\n")
    data = tomllib.loads(text)
    assert data["timing"]["duration"] == 0.3 and data["robot"]["source"] == str(TWO_LINK_URDF)
    assert main(["run", str(first / "scenario.toml"), "--out", str(second), "--no-plots"]) == 0
    assert not (second / "scenario.toml").exists()  # a scenario file is not written again
    a, b = Result.load(first / "result.npz"), Result.load(second / "result.npz")
    assert a.t.size == 300 and a.success
    for name in JOINT_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.metadata["scenario"]["data"] == data == b.metadata["scenario"]["data"]
    assert json.loads((first / "metrics.json").read_text())["rms_error_window"] == \
        json.loads((second / "metrics.json").read_text())["rms_error_window"]


def test_run_an_example_robot_data_name(tmp_path, capsys):
    assert main(["run", "double_pendulum", "--out", str(tmp_path / "dp"), *SHORT]) == 0
    data = tomllib.loads((tmp_path / "dp" / "scenario.toml").read_text())
    assert data["robot"]["source"] == "double_pendulum" and data["name"] == "double_pendulum"
    assert Result.load(tmp_path / "dp" / "result.npz").success


def test_compare_a_robot_runs_the_three_default_controllers(tmp_path, capsys):
    assert main(["compare", str(TWO_LINK_URDF), "--out", str(tmp_path / "c"), *SHORT]) == 0
    metrics = json.loads((tmp_path / "c" / "metrics.json").read_text())
    assert sorted(metrics) == ["adaptive_fuzzy", "computed_torque", "robust"]
    assert (tmp_path / "c" / "scenario.toml").is_file()


def test_a_missing_urdf_or_unknown_robot_is_a_one_line_error(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.urdf"), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("afcontrol: error: ") and err.count("\n") == 1 and "nope.urdf" in err
    assert main(["run", "pandaa", "--out", str(tmp_path / "x")]) == 2
    assert "unknown robot 'pandaa'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_rerunning_the_written_scenario_into_its_own_folder_keeps_it(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(TWO_LINK_URDF), *SHORT]) == 0  # default folder results/two_link
    written = tmp_path / "results" / "two_link" / "scenario.toml"
    text = written.read_text()
    assert main(["run", str(written), *SHORT[2:]]) == 0  # same name, same folder
    assert written.read_text() == text


def test_run_a_urdf_whose_package_is_found_only_through_package_dir(tmp_path, capsys):
    mesh = tmp_path / "pkgs" / "arm_meshes" / "meshes" / "tip.stl"
    mesh.parent.mkdir(parents=True)
    import trimesh

    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(mesh)
    urdf = tmp_path / "desc" / "arm.urdf"
    urdf.parent.mkdir()
    urdf.write_text(TWO_LINK_URDF.read_text().replace(
        '<sphere radius="0.075"/>', '<mesh filename="package://arm_meshes/meshes/tip.stl"/>', 1))
    strict = ["--missing-meshes", "error", "--no-report"]
    assert main(["run", str(urdf), "--out", str(tmp_path / "no"), *SHORT, *strict]) == 2
    assert "mesh 'package://arm_meshes/meshes/tip.stl' of link" in capsys.readouterr().err
    out = tmp_path / "yes"
    assert main(["run", str(urdf), "--out", str(out), *SHORT, *strict, "--package-dir", str(tmp_path / "pkgs")]) == 0
    data = tomllib.loads((out / "scenario.toml").read_text())
    assert data["robot"]["package_dirs"] == [str(tmp_path / "pkgs")] and data["robot"]["missing_meshes"] == "error"
    assert main(["run", str(out / "scenario.toml"), "--out", str(tmp_path / "again"), "--no-plots", "--no-report"]) == 0
