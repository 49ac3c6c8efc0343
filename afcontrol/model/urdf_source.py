"""Read, check and resolve a URDF before Pinocchio sees it.

Pinocchio's parser accepts several broken descriptions silently (negative or
NaN masses, non-physical inertias, models without joints) or answers with a
generic message. This module parses the XML itself (``xml.etree``: no external
entities are fetched), checks what afcontrol relies on, and rewrites every mesh
filename to an absolute path, so that Pinocchio gets a self-contained string.

Mesh filenames are resolved as follows:

* ``package://PKG/REST``: ``DIR/PKG/REST`` for each package directory ``DIR``,
  then ``DIR/REST`` when ``DIR`` itself is named ``PKG``;
* ``file:///abs/path`` and absolute paths: as written;
* relative paths: relative to the URDF file's folder (for an XML string, to
  ``base_dir``, by default the current directory).
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from afcontrol.errors import MeshNotFoundError, ModelError, ModelFileNotFoundError

#: Relative tolerance of the inertia checks (positive semi-definite, triangle inequality).
INERTIA_TOL = 1e-9


@dataclass(frozen=True)
class UrdfSource:
    """A checked URDF whose mesh paths are absolute.

    Attributes:
        xml: The URDF text with every resolvable mesh filename made absolute.
        origin: Where it came from (a file path, ``"<string>"``, or a robot name).
        name: The ``<robot name=...>``.
        meshes: Absolute paths of the meshes that were found.
        missing_meshes: ``(filename as written, paths searched)`` for each
            mesh that was not found (only kept when ``missing_meshes="skip"``).
        has_visual_meshes: Whether any ``<visual>`` uses a mesh file.
    """

    xml: str
    origin: str
    name: str
    meshes: tuple[str, ...] = ()
    missing_meshes: tuple[tuple[str, tuple[str, ...]], ...] = ()
    has_visual_meshes: bool = False
    package_dirs: tuple[str, ...] = field(default=())


def read_urdf_file(path: str | os.PathLike, package_dirs=(), missing_meshes: str = "error") -> UrdfSource:
    """Read and check a URDF file (see :func:`parse_urdf`)."""
    p = Path(path)
    if not p.is_file():
        where = "is a directory" if p.is_dir() else "does not exist"
        raise ModelFileNotFoundError(f"URDF file not found: {str(p)!r} {where}")
    text = p.read_text(encoding="utf-8", errors="replace")
    return parse_urdf(text, origin=str(p), base_dir=p.resolve().parent,
                      package_dirs=package_dirs, missing_meshes=missing_meshes)


def parse_urdf(text: str, origin: str = "<string>", base_dir=None, package_dirs=(),
               missing_meshes: str = "error") -> UrdfSource:
    """Check a URDF string and resolve its meshes.

    Args:
        text: URDF XML.
        origin: Name used in error messages.
        base_dir: Folder for relative mesh paths (default: current directory).
        package_dirs: Folders searched for ``package://`` meshes.
        missing_meshes: ``"error"`` (raise :class:`MeshNotFoundError`) or
            ``"skip"`` (drop that geometry and record it in ``missing_meshes``).

    Raises:
        ModelError: malformed XML, not a ``<robot>``, duplicate names, a
            non-finite number, a negative mass, a non-physical inertia.
        MeshNotFoundError: a mesh cannot be found (with ``"error"``).
    """
    if missing_meshes not in ("error", "skip"):
        raise ValueError(f"missing_meshes must be 'error' or 'skip', got {missing_meshes!r}")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"malformed URDF XML in {origin}: {exc}") from None
    if root.tag != "robot":
        raise ModelError(f"{origin} is not a URDF: its root element is <{root.tag}>, expected <robot>")
    _check_unique(root, "link", origin)
    _check_unique(root, "joint", origin)
    _check_numbers(root, origin)
    _check_tree(root, origin)
    for link in root.findall("link"):
        _check_inertial(link, origin)
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    if isinstance(package_dirs, (str, os.PathLike)):  # one folder, not a sequence of characters
        package_dirs = (package_dirs,)
    pkgs = tuple(str(Path(d)) for d in package_dirs)
    found, missing, has_visual_meshes = [], [], False
    for kind in ("visual", "collision"):
        for link in root.findall("link"):
            for geom_parent in list(link.findall(kind)):
                mesh = geom_parent.find("geometry/mesh")
                if mesh is None:
                    continue
                if kind == "visual":
                    has_visual_meshes = True
                written = mesh.get("filename", "")
                resolved, searched = resolve_mesh(written, base, pkgs)
                if resolved is None:
                    if missing_meshes == "error":
                        raise MeshNotFoundError(
                            f"mesh {written!r} of link {link.get('name')!r} ({kind}) not found; "
                            f"looked in: {', '.join(searched) if searched else '(nowhere: no package directory given)'}",
                            mesh=written, searched=tuple(searched))
                    missing.append((written, tuple(searched)))
                    link.remove(geom_parent)
                else:
                    mesh.set("filename", resolved)
                    found.append(resolved)
    xml = ET.tostring(root, encoding="unicode")
    return UrdfSource(xml=xml, origin=origin, name=root.get("name", ""), meshes=tuple(dict.fromkeys(found)),
                      missing_meshes=tuple(missing), has_visual_meshes=has_visual_meshes, package_dirs=pkgs)


def resolve_mesh(filename: str, base_dir: Path, package_dirs: tuple[str, ...]):
    """Return ``(absolute path or None, paths searched)`` for a mesh filename."""
    searched: list[str] = []
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        pkg, _, sub = rest.partition("/")
        for d in package_dirs:
            searched.append(os.path.join(d, pkg, sub))
            if os.path.basename(os.path.normpath(d)) == pkg:
                searched.append(os.path.join(d, sub))
    elif filename.startswith("file://"):
        searched.append(filename[len("file://"):])
    elif os.path.isabs(filename):
        searched.append(filename)
    else:
        searched.append(str(base_dir / filename))
    for cand in searched:
        if os.path.isfile(cand):
            return os.path.realpath(cand), searched
    return None, searched


JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


def _check_tree(root, origin: str) -> None:
    """Joints name existing links, joint types and limits are valid, and the links form one tree."""
    links = [lk.get("name") for lk in root.findall("link")]
    if not links:
        raise ModelError(f"{origin} has no <link>: a URDF needs at least one link")
    known = set(links)
    parent_of: dict[str, str] = {}
    for j in root.findall("joint"):
        name, kind = j.get("name"), j.get("type")
        if kind not in JOINT_TYPES:
            raise ModelError(f"{origin}: joint {name!r} has type {kind!r}; allowed: {', '.join(JOINT_TYPES)}")
        ends = {}
        for end in ("parent", "child"):
            el = j.find(end)
            if el is None or not el.get("link"):
                raise ModelError(f"{origin}: joint {name!r} has no <{end} link=...>")
            if el.get("link") not in known:
                raise ModelError(f"{origin}: joint {name!r} names {end} link {el.get('link')!r}, which does not exist")
            ends[end] = el.get("link")
        child = ends["child"]
        if child in parent_of:
            raise ModelError(f"{origin}: link {child!r} is the child of two joints ({parent_of[child]!r} and {name!r})")
        parent_of[child] = name
        if kind in ("revolute", "prismatic") and j.find("limit") is None:
            raise ModelError(f"{origin}: joint {name!r} ({kind}) has no <limit>; the URDF format requires "
                             f"lower, upper, effort and velocity for it")
        if kind in ("revolute", "continuous", "prismatic"):
            axis = j.find("axis")
            if axis is not None and all(float(x) == 0.0 for x in axis.get("xyz", "1 0 0").split()):
                raise ModelError(f"{origin}: joint {name!r} has a zero axis (xyz=\"{axis.get('xyz')}\")")
    roots = [lk for lk in links if lk not in parent_of]
    if len(roots) != 1:
        if not roots:
            raise ModelError(f"{origin}: the joints form a kinematic cycle (every link is some joint's child)")
        raise ModelError(f"{origin}: the links form {len(roots)} separate trees (root links: "
                         f"{', '.join(repr(r) for r in roots)}); a URDF must be one tree")
    # a cycle not through the root: walk up from every link
    parent_link = {j.find("child").get("link"): j.find("parent").get("link") for j in root.findall("joint")}
    for start in links:
        seen, link = set(), start
        while link in parent_link:
            if link in seen:
                raise ModelError(f"{origin}: the joints form a kinematic cycle through link {link!r}")
            seen.add(link)
            link = parent_link[link]


def _check_unique(root, tag: str, origin: str) -> None:
    seen: set[str] = set()
    for el in root.findall(tag):
        name = el.get("name")
        if name is None:
            raise ModelError(f"a <{tag}> in {origin} has no name attribute")
        if name in seen:
            raise ModelError(f"duplicate {tag} name {name!r} in {origin}")
        seen.add(name)


_NUMERIC = {
    "origin": ("xyz", "rpy"), "axis": ("xyz",), "mass": ("value",),
    "inertia": ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
    "limit": ("lower", "upper", "effort", "velocity"), "dynamics": ("damping", "friction"),
    "box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",), "mesh": ("scale",),
}


def _check_numbers(root, origin: str) -> None:
    for el in root.iter():
        for attr in _NUMERIC.get(el.tag, ()):
            raw = el.get(attr)
            if raw is None:
                continue
            owner = _owner(root, el)
            try:
                values = [float(tok) for tok in raw.split()]
            except ValueError:
                raise ModelError(f"{origin}: <{el.tag} {attr}={raw!r}> of {owner} is not a number") from None
            if not all(math.isfinite(v) for v in values):
                raise ModelError(f"{origin}: <{el.tag} {attr}={raw!r}> of {owner} is not finite")


def _owner(root, el) -> str:
    for tag in ("link", "joint"):
        for parent in root.findall(tag):
            if el is parent or any(el is sub for sub in parent.iter()):
                return f"{tag} {parent.get('name')!r}"
    return "the robot"


def _check_inertial(link, origin: str) -> None:
    inertial = link.find("inertial")
    if inertial is None:
        return
    name = link.get("name")
    mass_el = inertial.find("mass")
    mass = float(mass_el.get("value", "0")) if mass_el is not None else 0.0
    if mass < 0:
        raise ModelError(f"{origin}: link {name!r} has a negative mass {mass:g} kg; masses must be >= 0")
    ie = inertial.find("inertia")
    if ie is None:
        return
    g = {k: float(ie.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    inertia = np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]], [g["ixz"], g["iyz"], g["izz"]]])
    problem = inertia_problem(inertia)
    if problem:
        raise ModelError(f"{origin}: link {name!r} has a non-physical inertia: {problem}")


def inertia_problem(inertia: np.ndarray) -> str:
    """Return why a 3x3 rotational inertia (kg·m², about the COM) is not physical, or ``""``.

    Physical: symmetric positive semi-definite, and its principal moments satisfy
    the triangle inequality I1 + I2 >= I3 (a point mass, all zeros, is allowed).
    """
    scale = max(float(np.max(np.abs(inertia))), 1e-300)
    tol = INERTIA_TOL * scale
    if not np.all(np.isfinite(inertia)):
        return "entries are not finite"
    ev = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if ev[0] < -tol:
        return f"principal moments {np.array2string(ev, precision=4)} include a negative value"
    if ev[0] + ev[1] < ev[2] - tol:
        return (f"principal moments {np.array2string(ev, precision=4)} violate the triangle inequality "
                f"I1 + I2 >= I3")
    return ""
