"""Export the true plant as a URDF, so another simulator can load the same "true" robot.

The URDF is the nominal robot's (with absolute mesh paths), rewritten with yourdfpy: the inertial of each
controlled (or mimic) joint's child link becomes the plant's body inertia (what Pinocchio simulates: that link plus
every link merged into it through fixed or locked joints), and the merged links get no inertial. Loading the
file with the same locked joints gives the plant's dynamics exactly (M, h to rounding; a test checks it).
Payloads attached later in a run (t_on > 0) are not included; those attached from the start are.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from afcontrol.errors import ModelError


def plant_urdf(plant, robot) -> str:
    """The plant as URDF text (see the module docstring).

    Args:
        plant: A :class:`~afcontrol.plant.Plant` built on ``robot``.
        robot: The nominal :class:`~afcontrol.model.RobotModel`.
    """
    import yourdfpy
    from lxml import etree

    if not robot.urdf_xml:
        raise ModelError("the robot has no URDF text to export (it was not loaded from a URDF)")
    if not plant.base_is_nominal:
        raise ModelError("the plant has a base model of its own (plant.source or armature outside the model), "
                         "which a URDF of the nominal arm's joints cannot carry; export that model's URDF instead")
    if np.any(np.asarray(plant.model.armature) != 0.0):
        raise ModelError("the plant has armature (rotor inertia), which a URDF cannot carry")
    urdf = yourdfpy.URDF.load(io.StringIO(robot.urdf_xml), filename_handler=yourdfpy.filename_handler_null,
                              load_meshes=False, build_scene_graph=False)
    joints = {j.name: j for j in urdf.robot.joints}
    links = {lk.name: lk for lk in urdf.robot.links}
    children: dict[str, list] = {}
    for j in urdf.robot.joints:
        children.setdefault(j.parent, []).append(j)
    controlled = set(robot.joint_names) | {m.name for m in robot.mimic}  # a mimic joint's link is a body of its own
    model = plant.model
    for jid in range(1, model.njoints):
        name = model.names[jid]
        if name not in joints:
            raise ModelError(f"joint {name!r} of the plant is not in the robot's URDF")
        child = joints[name].child
        merged = _merged_links(child, children, controlled)
        I = model.inertias[jid]
        lk = links[child]
        lk.inertial = yourdfpy.Inertial(origin=_translation(np.asarray(I.lever)), mass=float(I.mass),
                                        inertia=np.array(I.inertia))
        for other in merged:
            links[other].inertial = None
    tree = urdf.write_xml()
    _restore_mimics(tree, urdf)
    head = etree.Comment(f" true plant of {robot.name} exported by afcontrol: {plant.error!r}; "
                         f"load it with the same locked joints: {sorted(robot.locked)} ")
    tree.getroot().insert(0, head)
    return etree.tostring(tree, pretty_print=True, encoding="unicode")


def export_plant_urdf(plant, robot, path: str | os.PathLike) -> Path:
    """Write :func:`plant_urdf` to ``path`` atomically and return the path."""
    p = Path(path)
    text = plant_urdf(plant, robot)
    tmp = p.with_name(p.name + ".part")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, p)
    return p


def _merged_links(child: str, children: dict, controlled: set) -> list[str]:
    """Links below ``child`` reached without crossing a controlled joint (Pinocchio merges them into its body)."""
    out, stack = [], [child]
    while stack:
        link = stack.pop()
        for j in children.get(link, []):
            if j.name in controlled:
                continue
            out.append(j.child)
            stack.append(j.child)
    return out


def _restore_mimics(tree, urdf) -> None:
    """Put back the ``<mimic>`` of each joint, which yourdfpy (0.0.60) reads but does not write."""
    from lxml import etree

    by_name = {el.get("name"): el for el in tree.getroot().iter("joint")}
    for j in urdf.robot.joints:
        if j.mimic is not None and by_name[j.name].find("mimic") is None:
            etree.SubElement(by_name[j.name], "mimic", attrib={
                "joint": j.mimic.joint, "multiplier": repr(float(j.mimic.multiplier if j.mimic.multiplier is not None
                                                                 else 1.0)),
                "offset": repr(float(j.mimic.offset if j.mimic.offset is not None else 0.0))})


def _translation(p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T
