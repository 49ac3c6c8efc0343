"""Bad input to the model layer: each case raises its own error class with an exact message.

The same cases, given to ``afcontrol inspect X``, must print one line
``afcontrol: error: <message>`` to stderr and exit with status 2 (those tests
skip until :mod:`afcontrol.cli.main` exists).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from afcontrol.errors import (AfcontrolError, DimensionError, MeshNotFoundError, ModelError,
                              ModelFileNotFoundError, UnknownNameError, UnknownRobotError)
from afcontrol.model import load_robot
from conftest import raises_exactly

REPO = Path(__file__).resolve().parents[1]
TWO_LINK_PATH = REPO / "urdf" / "two_link.urdf"
TWO_LINK = TWO_LINK_PATH.read_text()

ZERO_INERTIA = 'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"'
JOINT2_ORIGIN = '<origin xyz="1 0 0" rpy="0 0 0"/>\n    <axis'
FIXED_ONLY = ('<robot name="rigid"><link name="a"/><link name="b"/>'
              '<joint name="weld" type="fixed"><parent link="a"/><child link="b"/></joint></robot>')


def mutated(old: str, new: str) -> str:
    """two_link.urdf with the first ``old`` replaced by ``new`` (``old`` must occur)."""
    assert old in TWO_LINK, old
    return TWO_LINK.replace(old, new, 1)


def _write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    return str(path)


# Each case: tmp_path -> (source given to load_robot / `afcontrol inspect`, error class, exact message).
def _missing_file(tmp_path):
    src = str(tmp_path / "nope.urdf")
    return src, ModelFileNotFoundError, f"URDF file not found: {src!r} does not exist"


def _directory(tmp_path):
    return str(tmp_path), ModelFileNotFoundError, f"URDF file not found: {str(tmp_path)!r} is a directory"


def _malformed_xml(tmp_path):
    src = _write(tmp_path, '<robot name="x"><link name="a"></robot>')
    return src, ModelError, f"malformed URDF XML in {src}: mismatched tag: line 1, column 33"


def _not_a_robot(tmp_path):
    src = _write(tmp_path, "<sdf/>")
    return src, ModelError, f"{src} is not a URDF: its root element is <sdf>, expected <robot>"


def _no_movable_joint(tmp_path):
    src = _write(tmp_path, FIXED_ONLY)
    return src, ModelError, f"{src} has no movable joint (every joint is fixed); afcontrol needs at least one"


def _unknown_robot(tmp_path):
    return ("pandaa", UnknownRobotError,
            "unknown robot 'pandaa': it is not an example-robot-data robot nor an existing file; "
            "close matches: panda (`afcontrol robots` lists the arms)")


def _not_an_arm(tmp_path):
    # anymal exists in example-robot-data but has a floating base; never suggest the name itself.
    return ("anymal", UnknownRobotError,
            "unknown robot 'anymal': it is not a fixed-base URDF robot nor an existing file; "
            "close matches: panda (`afcontrol robots` lists the arms)")


def _missing_mesh(tmp_path):
    src = _write(tmp_path, mutated('<sphere radius="0.075"/>', '<mesh filename="meshes/ball.stl"/>'))
    where = tmp_path.resolve() / "meshes" / "ball.stl"
    return src, MeshNotFoundError, f"mesh 'meshes/ball.stl' of link 'link1' (visual) not found; looked in: {where}"


def _missing_package_mesh(tmp_path):
    src = _write(tmp_path, mutated('<sphere radius="0.075"/>', '<mesh filename="package://my_arm/ball.stl"/>'))
    return (src, MeshNotFoundError, "mesh 'package://my_arm/ball.stl' of link 'link1' (visual) not found; "
            "looked in: (nowhere: no package directory given)")


def _duplicate_joint(tmp_path):
    src = _write(tmp_path, mutated('<joint name="joint2"', '<joint name="joint1"'))
    return src, ModelError, f"duplicate joint name 'joint1' in {src}"


def _duplicate_link(tmp_path):
    src = _write(tmp_path, mutated('<link name="tool"/>', '<link name="link1"/>').replace(
        '<child link="tool"/>', '<child link="link1"/>'))
    return src, ModelError, f"duplicate link name 'link1' in {src}"


def _negative_mass(tmp_path):
    src = _write(tmp_path, mutated('<mass value="1"/>', '<mass value="-1"/>'))
    return src, ModelError, f"{src}: link 'link1' has a negative mass -1 kg; masses must be >= 0"


def _nan_mass(tmp_path):
    src = _write(tmp_path, mutated('<mass value="1"/>', '<mass value="nan"/>'))
    return src, ModelError, f"{src}: <mass value='nan'> of link 'link1' is not finite"


def _text_mass(tmp_path):
    src = _write(tmp_path, mutated('<mass value="1"/>', '<mass value="one"/>'))
    return src, ModelError, f"{src}: <mass value='one'> of link 'link1' is not a number"


def _inf_origin(tmp_path):
    src = _write(tmp_path, mutated(JOINT2_ORIGIN, JOINT2_ORIGIN.replace('xyz="1 0 0"', 'xyz="inf 0 0"')))
    return src, ModelError, f"{src}: <origin xyz='inf 0 0'> of joint 'joint2' is not finite"


def _negative_inertia(tmp_path):
    src = _write(tmp_path, mutated(ZERO_INERTIA, 'ixx="-0.5" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"'))
    return src, ModelError, (f"{src}: link 'link1' has a non-physical inertia: "
                             "principal moments [-0.5  1.   1. ] include a negative value")


def _triangle_inertia(tmp_path):
    src = _write(tmp_path, mutated(ZERO_INERTIA, 'ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="3"'))
    return src, ModelError, (f"{src}: link 'link1' has a non-physical inertia: "
                             "principal moments [1. 1. 3.] violate the triangle inequality I1 + I2 >= I3")


def _floating_joint(tmp_path):
    src = _write(tmp_path, mutated('type="revolute"', 'type="floating"'))
    return src, ModelError, ("joint 'joint1' has 6 degrees of freedom (JointModelFreeFlyer); "
                             "afcontrol controls 1-DoF joints (revolute, continuous, prismatic) only")


def _missing_child_link(tmp_path):
    src = _write(tmp_path, mutated('<child link="link2"/>', '<child link="link9"/>'))
    return src, ModelError, f"{src}: joint 'joint2' names child link 'link9', which does not exist"


def _unknown_joint_type(tmp_path):
    src = _write(tmp_path, mutated('type="revolute"', 'type="hinge"'))
    return src, ModelError, (f"{src}: joint 'joint1' has type 'hinge'; allowed: revolute, continuous, prismatic, "
                             f"fixed, floating, planar")


def _revolute_without_limit(tmp_path):
    import re as _re

    text = _re.sub(r"<limit[^>]*/>", "", TWO_LINK, count=1)
    src = _write(tmp_path, text)
    return src, ModelError, (f"{src}: joint 'joint1' (revolute) has no <limit>; the URDF format requires lower, "
                             f"upper, effort and velocity for it")


def _zero_axis(tmp_path):
    src = _write(tmp_path, mutated('<axis xyz="0 -1 0"/>', '<axis xyz="0 0 0"/>'))
    return src, ModelError, f'{src}: joint \'joint1\' has a zero axis (xyz="0 0 0")'


def _two_roots(tmp_path):
    src = _write(tmp_path, mutated("</robot>", '<link name="stray"/></robot>'))
    return src, ModelError, (f"{src}: the links form 2 separate trees (root links: 'base_link', 'stray'); "
                             f"a URDF must be one tree")


def _massless_moving_link(tmp_path):
    src = _write(tmp_path, FIXED_ONLY.replace('type="fixed"', 'type="continuous"'))
    return src, ModelError, (f"{src}: the mass matrix M0 is singular at the reference pose: joint(s) 'weld' move "
                             f"no mass (a moving link without <inertial>?); every controlled joint must move some "
                             f"inertia")


CASES = {f.__name__.lstrip("_"): f for f in (
    _missing_file, _directory, _malformed_xml, _not_a_robot, _no_movable_joint, _unknown_robot, _not_an_arm,
    _missing_mesh, _missing_package_mesh, _duplicate_joint, _duplicate_link, _negative_mass, _nan_mass,
    _text_mass, _inf_origin, _negative_inertia, _triangle_inertia, _floating_joint, _missing_child_link,
    _unknown_joint_type, _revolute_without_limit, _zero_axis, _two_roots, _massless_moving_link)}


@pytest.mark.parametrize("case", CASES)
def test_bad_source_raises_exact_message(case, tmp_path):
    src, cls, message = CASES[case](tmp_path)
    with pytest.raises(cls, match=f"^{re.escape(message)}$") as info:
        load_robot(src)
    assert str(info.value) == message
    assert isinstance(info.value, AfcontrolError)


def test_errors_also_inherit_the_builtin(tmp_path):
    for case, builtin in (("missing_file", FileNotFoundError), ("missing_mesh", FileNotFoundError),
                          ("unknown_robot", KeyError), ("negative_mass", ValueError)):
        src, _, _ = CASES[case](tmp_path)
        with pytest.raises(builtin):
            load_robot(src)


def test_the_same_xml_as_a_string_names_its_origin():
    xml = mutated('<mass value="1"/>', '<mass value="-2.5"/>')
    with pytest.raises(ModelError, match=re.escape("<string>: link 'link1' has a negative mass -2.5 kg")):
        load_robot(xml)
    with pytest.raises(ModelError, match=re.escape("malformed URDF XML in <string>: mismatched tag")):
        load_robot('<robot name="x"><link name="a"></robot>')


def test_missing_mesh_error_carries_the_mesh_and_where_it_looked(tmp_path):
    src, _, _ = _missing_mesh(tmp_path)
    with pytest.raises(MeshNotFoundError) as info:
        load_robot(src)
    assert info.value.mesh == "meshes/ball.stl"
    assert info.value.searched == (str(tmp_path.resolve() / "meshes" / "ball.stl"),)
    xml = mutated('<sphere radius="0.075"/>', '<mesh filename="package://my_arm/ball.stl"/>')
    with pytest.raises(MeshNotFoundError) as info:
        load_robot(xml, package_dirs=[tmp_path / "a", tmp_path / "my_arm"])
    assert info.value.searched == (str(tmp_path / "a" / "my_arm" / "ball.stl"),
                                   str(tmp_path / "my_arm" / "my_arm" / "ball.stl"),
                                   str(tmp_path / "my_arm" / "ball.stl"))
    assert str(info.value) == ("mesh 'package://my_arm/ball.stl' of link 'link1' (visual) not found; looked in: "
                               + ", ".join(info.value.searched))


def test_missing_meshes_option_is_checked():
    with raises_exactly(ModelError, "missing_meshes must be one of 'error', 'warn', 'skip', got 'ignore'"):
        load_robot(TWO_LINK_PATH, missing_meshes="ignore")


# -- joint names -----------------------------------------------------------------------------
MOVABLE = "the model's movable joints are: joint1, joint2"


@pytest.mark.parametrize("kwargs, message", [
    ({"joints": ["joint3"]}, f"unknown joint 'joint3' (did you mean 'joint2', 'joint1'?); {MOVABLE}"),
    ({"joints": ["elbow"]}, f"unknown joint 'elbow'; {MOVABLE}"),
    ({"locked": ["jiont2"]}, f"unknown joint 'jiont2' (did you mean 'joint2', 'joint1'?); {MOVABLE}"),
    ({"pose": {"joint_1": 0.3}}, f"unknown joint 'joint_1' (did you mean 'joint1', 'joint2'?); {MOVABLE}"),
])
def test_unknown_joint_name_lists_close_matches(kwargs, message):
    with pytest.raises(UnknownNameError, match=f"^{re.escape(message)}$"):
        load_robot(TWO_LINK_PATH, **kwargs)


@pytest.mark.parametrize("kwargs, message", [
    ({"joints": ["joint1"], "locked": ["joint2"]},
     "give either joints (the ones to control) or locked (the ones to hold), not both"),
    ({"joints": []}, "joints is empty: name at least one joint to control"),
    ({"joints": "joint1"}, "joint names must be a list of names, got the string 'joint1'"),
    ({"locked": ["joint1", "joint2"]},
     f"every movable joint of {TWO_LINK_PATH} would be locked; control at least one"),
    ({"joints": ["joint1"], "pose": {"joint2": float("nan")}}, "pose of joint 'joint2' must be finite, got nan"),
])
def test_bad_joint_selection(kwargs, message):
    with pytest.raises(ModelError, match=f"^{re.escape(message)}$"):
        load_robot(TWO_LINK_PATH, **kwargs)


def test_panda_unknown_joint_suggests_the_right_one():
    message = ("unknown joint 'panda_jiont4' (did you mean 'panda_joint4', 'panda_joint7', 'panda_joint6'?); "
               "the model's movable joints are: " + ", ".join([f"panda_joint{i}" for i in range(1, 8)]
                                                              + ["panda_finger_joint1", "panda_finger_joint2"]))
    with pytest.raises(UnknownNameError, match=f"^{re.escape(message)}$"):
        load_robot("panda", joints=["panda_joint1", "panda_jiont4"])


# -- state shapes ----------------------------------------------------------------------------
def test_wrong_state_shapes_raise_dimension_error():
    robot = load_robot(TWO_LINK_PATH)
    with pytest.raises(DimensionError, match=re.escape("two_link: expected q of shape (2,), got (3,)")):
        robot.mass_matrix(np.zeros(3))
    with pytest.raises(DimensionError, match=re.escape("two_link: expected v of shape (2,), got (2, 1)")):
        robot.bias(np.zeros(2), np.zeros((2, 1)))
    with pytest.raises(DimensionError, match=re.escape("two_link: expected u of shape (2,), got ()")):
        robot.feedback_torque(np.zeros(2), np.zeros(2), 0.0)


# -- the planar generator --------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, cls, message", [
    ({"n": 0}, ModelError, "n must be an integer >= 1 (the number of links), got 0"),
    ({"n": -2}, ModelError, "n must be an integer >= 1 (the number of links), got -2"),
    ({"n": 2.0}, ModelError, "n must be an integer >= 1 (the number of links), got 2.0"),
    ({"n": True}, ModelError, "n must be an integer >= 1 (the number of links), got True"),
    ({"n": "3"}, ModelError, "n must be an integer >= 1 (the number of links), got '3'"),
    ({"n": 2, "lengths": -1.0}, ModelError, "lengths must be a positive finite number (m), got -1.0"),
    ({"n": 2, "lengths": 0}, ModelError, "lengths must be a positive finite number (m), got 0.0"),
    ({"n": 3, "lengths": [1.0, 0.5, float("inf")]}, ModelError,
     "lengths[2] must be a positive finite number (m), got inf"),
    ({"n": 3, "lengths": [1.0, 2.0]}, DimensionError,
     "lengths must be one number or a sequence of n = 3 numbers, got shape (2,)"),
    ({"n": 2, "lengths": [[1.0, 2.0]]}, DimensionError,
     "lengths must be one number or a sequence of n = 2 numbers, got shape (1, 2)"),
    ({"n": 2, "lengths": "1"}, ModelError, "lengths must be a positive number (m) or a sequence of 2, got '1'"),
    ({"n": 2, "masses": float("nan")}, ModelError, "masses must be a positive finite number (kg), got nan"),
    ({"n": 2, "masses": [1.0, -3.0]}, ModelError, "masses[1] must be a positive finite number (kg), got -3.0"),
    ({"n": 2, "masses": [1.0, None]}, ModelError,
     "masses must be a positive number (kg) or a sequence of 2, got [1.0, None]"),
    ({"n": 2, "masses": [True, True]}, ModelError,
     "masses must be a positive number (kg) or a sequence of 2, got [True, True]"),
    ({"n": 2, "link_radius": 0.0}, ModelError, "link_radius must be a positive finite number (m), got 0.0"),
    ({"n": 2, "name": ""}, ModelError, "name must be a non-empty string, got ''"),
    ({"n": 2, "point_masses": 1}, TypeError, "point_masses must be True or False, got 1"),
])
def test_planar_generator_rejects_bad_parameters(kwargs, cls, message):
    from afcontrol.model.planar import planar_arm_urdf

    with pytest.raises(cls, match=f"^{re.escape(message)}$"):
        planar_arm_urdf(**kwargs)


def test_planar_generator_accepts_numpy_scalars_and_arrays():
    from afcontrol.model.planar import planar_arm_urdf

    a = planar_arm_urdf(np.int64(2), lengths=np.array([1.0, 1.0]), masses=np.float32(1.0))
    assert a == planar_arm_urdf(2)


# -- the CLI: `afcontrol inspect X` ----------------------------------------------------------
def _cli_main():
    return pytest.importorskip("afcontrol.cli.main").main


def _run_cli(main, argv):
    try:
        return main(argv)
    except SystemExit as exc:  # argparse-style exits count too
        return exc.code


@pytest.mark.parametrize("case", CASES)
def test_cli_inspect_prints_one_error_line_and_exits_2(case, tmp_path, capsys):
    main = _cli_main()
    src, _, message = CASES[case](tmp_path)
    status = _run_cli(main, ["inspect", src])
    out, err = capsys.readouterr()
    assert status == 2
    assert err == f"afcontrol: error: {message}\n"
    assert out == ""


def test_cli_inspect_of_a_good_file_exits_0(capsys):
    main = _cli_main()
    status = _run_cli(main, ["inspect", str(TWO_LINK_PATH)])
    out, err = capsys.readouterr()
    assert status == 0
    assert "joint1" in out and "joint2" in out
    assert "total moving mass: 2.000 kg" in out


def test_make_planar_urdf_script_reports_bad_parameters(tmp_path, capsys):
    import runpy

    main = runpy.run_path(str(REPO / "scripts" / "make_planar_urdf.py"))["main"]
    with pytest.raises(SystemExit) as info:
        main(["0", str(tmp_path / "x.urdf")])
    assert info.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == (
        "make_planar_urdf.py: error: n must be an integer >= 1 (the number of links), got 0")
    assert not (tmp_path / "x.urdf").exists()
