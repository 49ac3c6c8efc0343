"""URDF of a planar n-link arm, written with yourdfpy's object model.

The arm follows the conventions of ``urdf/two_link.urdf`` (the paper's
section 4 arm): links ``link1..linkn`` along +x at q = 0, revolute joints
``joint1..jointn`` about -y (relative angles, a positive q raises the arm),
motion in the vertical x-z plane with gravity along -z (Pinocchio's
default), a massless box ``base_link`` and a massless ``tool`` frame at the
last tip. With point masses, link i carries its mass m_i at its tip and has
zero rotational inertia, so ``planar_arm_urdf(2)`` is the point-mass double
pendulum::

    M11 = (m1 + m2) l1² + m2 l2² + 2 m2 l1 l2 cos q2
    M12 = m2 l2² + m2 l1 l2 cos q2,   M22 = m2 l2²

Pinocchio cannot write URDF; yourdfpy can, so the description is built as
``yourdfpy.Robot`` / ``Link`` / ``Joint`` objects and serialized.
"""

from __future__ import annotations

import math
import operator
import os
from pathlib import Path

import numpy as np

from afcontrol.errors import DimensionError, ModelError

#: Joint limits written for every joint: position ±2π rad, velocity rad/s, effort N·m.
POSITION_LIMIT = 2.0 * math.pi
VELOCITY_LIMIT = 100.0
EFFORT_LIMIT = 1000.0

_COLORS = {"base_grey": (0.4, 0.4, 0.4, 1.0), "link_blue": (0.2, 0.4, 0.8, 1.0), "mass_orange": (0.9, 0.5, 0.1, 1.0)}


def planar_arm_urdf(n: int, lengths=1.0, masses=1.0, name: str | None = None, point_masses: bool = True,
                    link_radius: float = 0.03) -> str:
    """Generate the URDF of a planar n-link arm in a vertical plane.

    Link i (1-based) has length l_i along its x axis and mass m_i. With
    ``point_masses=True`` the mass sits at the tip (inertial origin
    (l_i, 0, 0), zero rotational inertia); otherwise link i is a solid
    cylinder of radius r = ``link_radius``: centre of mass (l_i/2, 0, 0),
    I_xx = m r²/2, I_yy = I_zz = m (3 r² + l²)/12. The visuals (a thin
    cylinder per link, a sphere per point mass, a small base box) carry no mass.

    Args:
        n: Number of links and revolute joints, an integer >= 1.
        lengths: Link lengths l_i (m): one positive number for every link, or
            a sequence of n of them.
        masses: Link masses m_i (kg): one positive number, or n of them.
        name: The ``<robot name=...>`` (default ``"planar_<n>_link"``).
        point_masses: Point masses at the tips (True) or uniform cylinders (False).
        link_radius: Radius (m) of the link cylinders (visuals; also the
            inertia when ``point_masses=False``).

    Returns:
        The URDF XML, with a comment at the top that states the conventions.

    Raises:
        ModelError: ``n`` is not an integer >= 1; a length, mass or the
            radius is not a positive finite number; ``name`` is empty.
        DimensionError: ``lengths`` or ``masses`` is a sequence whose length is not n.
        TypeError: ``point_masses`` is not a bool.
    """
    import yourdfpy as yd  # costs ~0.7 s (trimesh): import only when used
    from lxml import etree

    n = _check_n(n)
    ls = _per_link(lengths, n, "lengths", "m")
    ms = _per_link(masses, n, "masses", "kg")
    radius = _positive(link_radius, "link_radius", "m")
    if not isinstance(point_masses, (bool, np.bool_)):
        raise TypeError(f"point_masses must be True or False, got {point_masses!r}")
    if name is None:
        name = f"planar_{n}_link"
    elif not isinstance(name, str) or not name.strip():
        raise ModelError(f"name must be a non-empty string, got {name!r}")

    def placed(x=0.0, pitch=0.0):
        """4x4 homogeneous transform: translation (x, 0, 0) m, rotation ``pitch`` rad about y."""
        c, s = math.cos(pitch), math.sin(pitch)
        return np.array([[c, 0.0, s, x], [0.0, 1.0, 0.0, 0.0], [-s, 0.0, c, 0.0], [0.0, 0.0, 0.0, 1.0]])

    def visual(geometry, material, origin):
        return yd.Visual(origin=origin, geometry=geometry, material=yd.Material(name=material))

    # A cylinder lies along its z axis: turning it by +90° about y puts it on x.
    upright = placed(pitch=math.pi / 2)
    links = [yd.Link(name="base_link", visuals=[
        visual(yd.Geometry(box=yd.Box(size=np.full(3, 4.0 * radius))), "base_grey", placed()),
    ])]
    joints = []
    parent, offset = "base_link", 0.0  # joint i sits at the tip of link i-1
    for i, (length, mass) in enumerate(zip(ls, ms), start=1):
        if point_masses:
            inertial = yd.Inertial(origin=placed(length), mass=mass, inertia=np.zeros((3, 3)))
        else:
            i_perp = mass * (3.0 * radius**2 + length**2) / 12.0
            inertial = yd.Inertial(origin=placed(length / 2.0), mass=mass,
                                   inertia=np.diag([mass * radius**2 / 2.0, i_perp, i_perp]))
        rod = placed(length / 2.0) @ upright
        visuals = [visual(yd.Geometry(cylinder=yd.Cylinder(radius=radius, length=length)), "link_blue", rod)]
        if point_masses:
            visuals.append(visual(yd.Geometry(sphere=yd.Sphere(radius=2.5 * radius)), "mass_orange", placed(length)))
        links.append(yd.Link(name=f"link{i}", inertial=inertial, visuals=visuals))
        joints.append(yd.Joint(
            name=f"joint{i}", type="revolute", parent=parent, child=f"link{i}",
            origin=placed(offset), axis=np.array([0.0, -1.0, 0.0]),
            limit=yd.Limit(effort=EFFORT_LIMIT, velocity=VELOCITY_LIMIT, lower=-POSITION_LIMIT, upper=POSITION_LIMIT)))
        parent, offset = f"link{i}", length
    links.append(yd.Link(name="tool"))
    joints.append(yd.Joint(name="tool_joint", type="fixed", parent=parent, child="tool", origin=placed(ls[-1])))
    materials = [yd.Material(name=k, color=yd.Color(rgba=np.array(v))) for k, v in _COLORS.items()]

    urdf = yd.URDF(robot=yd.Robot(name=name, links=links, joints=joints, materials=materials),
                   build_scene_graph=False, load_meshes=False)
    tree = urdf.write_xml()  # write_xml_string() of yourdfpy 0.0.60 mishandles its keyword arguments
    kind = "point masses at the link tips" if point_masses else "uniform solid cylinders"
    shown = name.replace("--", "- -")  # "--" may not appear inside an XML comment
    comment = [f"{shown}: planar {n}-link arm generated by afcontrol.model.planar.planar_arm_urdf.",
               f"Links along +x at q = 0; revolute joints joint1..joint{n} about -y (relative angles,",
               "a positive q raises the arm); motion in the vertical x-z plane, gravity along -z.",
               f"Lengths (m): {', '.join(map(repr, ls))}.",
               f"Masses (kg): {', '.join(map(repr, ms))}, {kind}."]
    tree.getroot().addprevious(etree.Comment("\n  " + "\n  ".join(comment) + "\n"))
    return '<?xml version="1.0"?>\n' + etree.tostring(tree, pretty_print=True, encoding="unicode")


def export_urdf(xml: str, path: str | os.PathLike) -> Path:
    """Write URDF text to ``path`` (UTF-8) and return the path."""
    p = Path(path)
    p.write_text(xml, encoding="utf-8")
    return p


def _check_n(n) -> int:
    if isinstance(n, (bool, np.bool_)):
        raise ModelError(f"n must be an integer >= 1 (the number of links), got {n!r}")
    try:
        k = operator.index(n)
    except TypeError:
        raise ModelError(f"n must be an integer >= 1 (the number of links), got {n!r}") from None
    if k < 1:
        raise ModelError(f"n must be an integer >= 1 (the number of links), got {k}")
    return int(k)


def _per_link(value, n: int, what: str, unit: str) -> list[float]:
    """``value`` as n positive finite floats (a scalar is repeated)."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        raw = np.asarray(None)
    if raw.dtype.kind not in "iuf":
        raise ModelError(f"{what} must be a positive number ({unit}) or a sequence of {n}, got {value!r}")
    if raw.ndim == 0:
        return [_positive(raw, what, unit)] * n
    if raw.shape != (n,):
        raise DimensionError(f"{what} must be one number or a sequence of n = {n} numbers, got shape {raw.shape}")
    return [_positive(x, f"{what}[{i}]", unit) for i, x in enumerate(raw)]


def _positive(x, what: str, unit: str) -> float:
    """``x`` as a float, checked positive and finite."""
    if isinstance(x, (str, bytes, bool, np.bool_)):
        raise ModelError(f"{what} must be a positive finite number ({unit}), got {x!r}")
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ModelError(f"{what} must be a positive finite number ({unit}), got {x!r}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ModelError(f"{what} must be a positive finite number ({unit}), got {v!r}")
    return v
