"""Read, check and resolve a URDF before Pinocchio sees it.

Pinocchio's parser accepts several broken descriptions silently (negative or
NaN masses, non-physical inertias, models without joints) or answers with a
generic message. This module parses the XML itself (``xml.etree``: no external
entities are fetched), checks what afcontrol relies on, and rewrites every mesh
filename to an absolute path, so that Pinocchio gets a self-contained string.

Mesh filenames are resolved as follows:

* ``package://PKG/REST``, first found of:

  1. each package directory ``DIR`` given (``package_dirs``, ``--package-dir``):
     ``DIR/PKG/REST``, then ``DIR/REST`` when ``DIR`` itself is named ``PKG``;
  2. the URDF's own folder and its ancestors named ``PKG`` (a ROS description
     package: ``.../PKG/urdf/robot.urdf`` referencing ``package://PKG/meshes/x.stl``);
  3. each entry of ``ROS_PACKAGE_PATH`` (as in 1);
  4. each entry ``P`` of ``AMENT_PREFIX_PATH``: ``P/share/PKG/REST``;

* ``file:///abs/path`` and absolute paths: as written;
* relative paths: relative to the URDF file's folder (for an XML string, to
  ``base_dir``, by default the current directory).

A mesh that is found must also be a mesh file: an extension of
:data:`MESH_EXTENSIONS` and a first look at its bytes that fits that format
(:func:`mesh_file_problem`); anything else (a key, a token, ``/etc/passwd``) is
refused like a missing mesh and never read further. What happens to missing
and refused meshes is ``missing_meshes``: ``"error"`` (raise), ``"warn"`` or
``"skip"`` (drop that geometry and record it; dynamics need no meshes).
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from afcontrol.errors import MeshNotFoundError, MimicError, ModelError, ModelFileNotFoundError

#: Relative tolerance of the inertia checks (positive semi-definite, triangle inequality).
INERTIA_TOL = 1e-9
#: File extensions of the mesh formats read (by Pinocchio's loader for the geometry, by the viewer for drawing).
MESH_EXTENSIONS = (".dae", ".stl", ".obj", ".ply")
#: What ``missing_meshes`` may be.
MISSING_MESHES = ("error", "warn", "skip")


@dataclass(frozen=True)
class UrdfSource:
    """A checked URDF whose mesh paths are absolute.

    Attributes:
        xml: The URDF text with every resolvable mesh filename made absolute.
        origin: Where it came from (a file path, ``"<string>"``, or a robot name).
        name: The ``<robot name=...>``.
        meshes: Absolute paths of the meshes that were found.
        missing_meshes: ``(filename as written, paths searched)`` for each
            mesh that was not found (kept with ``missing_meshes="warn"`` or ``"skip"``).
        has_visual_meshes: Whether any ``<visual>`` uses a mesh file.
        package_dirs: Package directories given (step 1 of the lookup).
        rejected_meshes: ``(filename as written, why)`` for each file that
            was found but is not a mesh (dropped like a missing mesh).
        mimics: ``(follower, leader, multiplier, offset)`` of each ``<mimic>``
            joint (checked by :func:`mimic_specs`).
    """

    xml: str
    origin: str
    name: str
    meshes: tuple[str, ...] = ()
    missing_meshes: tuple[tuple[str, tuple[str, ...]], ...] = ()
    has_visual_meshes: bool = False
    package_dirs: tuple[str, ...] = field(default=())
    rejected_meshes: tuple[tuple[str, str], ...] = ()
    mimics: tuple[tuple[str, str, float, float], ...] = ()

    def mesh_report(self) -> str:
        """One line naming every missing and refused mesh ("" when there is none)."""
        return mesh_report(self.origin, self.missing_meshes, self.rejected_meshes)


def mesh_report(origin: str, missing_meshes=(), rejected_meshes=()) -> str:
    """``"ORIGIN: 2 meshes not found ('a.stl', 'b.stl'); 1 mesh file refused ('c.obj' (why))"``, or ``""``."""
    parts = mesh_problems(missing_meshes, rejected_meshes)
    return f"{origin}: {'; '.join(parts)}" if parts else ""


def mesh_problems(missing_meshes=(), rejected_meshes=()) -> list[str]:
    """The phrases of :func:`mesh_report`, one per kind of problem (each file named once).

    Args:
        missing_meshes: ``(filename as written, paths searched)`` pairs.
        rejected_meshes: ``(filename as written, why)`` pairs.
    """
    parts = []
    missing = list(dict.fromkeys(m for m, _ in missing_meshes))
    rejected = list(dict.fromkeys(f"{m!r} {why}" for m, why in rejected_meshes))
    if missing:
        parts.append(f"{len(missing)} mesh{'es' if len(missing) != 1 else ''} not found "
                     f"({', '.join(repr(m) for m in missing)})")
    if rejected:
        parts.append(f"{len(rejected)} mesh file{'s' if len(rejected) != 1 else ''} refused ({', '.join(rejected)})")
    return parts


def read_urdf_file(path: str | os.PathLike, package_dirs=(), missing_meshes: str = "error",
                   environ=None) -> UrdfSource:
    """Read and check a URDF file (see :func:`parse_urdf`)."""
    p = Path(path)
    if not p.is_file():
        where = "is a directory" if p.is_dir() else "does not exist"
        raise ModelFileNotFoundError(f"URDF file not found: {str(p)!r} {where}")
    text = p.read_text(encoding="utf-8", errors="replace")
    return parse_urdf(text, origin=str(p), base_dir=p.resolve().parent,
                      package_dirs=package_dirs, missing_meshes=missing_meshes, environ=environ)


def parse_urdf(text: str, origin: str = "<string>", base_dir=None, package_dirs=(),
               missing_meshes: str = "error", environ=None) -> UrdfSource:
    """Check a URDF string and resolve its meshes.

    Args:
        text: URDF XML.
        origin: Name used in error messages.
        base_dir: Folder for relative mesh paths (default: current directory).
        package_dirs: Folders searched first for ``package://`` meshes.
        missing_meshes: ``"error"`` (raise), ``"warn"`` or ``"skip"`` (drop
            that geometry and record it in ``missing_meshes`` or
            ``rejected_meshes``; the caller warns).
        environ: Where ``ROS_PACKAGE_PATH`` and ``AMENT_PREFIX_PATH`` are
            read (default: ``os.environ``).

    Raises:
        ModelError: malformed XML, not a ``<robot>``, duplicate names, a
            non-finite number, a negative mass, a non-physical inertia, a bad
            ``missing_meshes``, a mesh file that is not a mesh (with ``"error"``).
        MeshNotFoundError: a mesh cannot be found (with ``"error"``).
    """
    if missing_meshes not in MISSING_MESHES:
        raise ModelError(f"missing_meshes must be one of {', '.join(repr(m) for m in MISSING_MESHES)}, "
                         f"got {missing_meshes!r}")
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
    mimics = mimic_specs(root, origin)
    for link in root.findall("link"):
        _check_inertial(link, origin)
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    if isinstance(package_dirs, (str, os.PathLike)):  # one folder, not a sequence of characters
        package_dirs = (package_dirs,)
    pkgs = tuple(str(Path(d)) for d in package_dirs)
    lookup = PackageLookup.of(pkgs, base, os.environ if environ is None else environ)
    found, missing, rejected, problems, has_visual_meshes = [], [], [], [], False
    for kind in ("visual", "collision"):
        for link in root.findall("link"):
            for geom_parent in list(link.findall(kind)):
                mesh = geom_parent.find("geometry/mesh")
                if mesh is None:
                    continue
                if kind == "visual":
                    has_visual_meshes = True
                written = mesh.get("filename", "")
                resolved, searched = resolve_mesh(written, base, lookup)
                where = f"mesh {written!r} of link {link.get('name')!r} ({kind})"
                problem = "" if resolved is None else mesh_file_problem(resolved)
                if resolved is None:
                    problems.append((written, f"{where} not found; looked in: "
                                     f"{', '.join(searched) if searched else '(nowhere: no package directory given)'}",
                                     tuple(searched)))
                    missing.append((written, tuple(searched)))
                elif problem:
                    problems.append((written, f"{where} is not a mesh file: {resolved} {problem}", ()))
                    rejected.append((written, problem))
                else:
                    mesh.set("filename", resolved)
                    found.append(resolved)
                    continue
                link.remove(geom_parent)
    if problems and missing_meshes == "error":
        first, message, searched = problems[0]
        others = list(dict.fromkeys(w for w, _, _ in problems[1:] if w != first))
        if others:
            message += f"; also missing or not a mesh: {', '.join(repr(o) for o in others)}"
        if missing and missing[0][0] == first:
            raise MeshNotFoundError(message, mesh=first, searched=searched)
        raise ModelError(message)
    xml = ET.tostring(root, encoding="unicode")
    return UrdfSource(xml=xml, origin=origin, name=root.get("name", ""), meshes=tuple(dict.fromkeys(found)),
                      missing_meshes=tuple(missing), has_visual_meshes=has_visual_meshes, package_dirs=pkgs,
                      rejected_meshes=tuple(rejected), mimics=mimics)


#: Joint types a mimic joint and its leader may have (Pinocchio's mimic joints have one configuration number).
MIMIC_TYPES = ("revolute", "prismatic")


def mimic_specs(root, origin: str) -> tuple[tuple[str, str, float, float], ...]:
    """``(follower, leader, multiplier, offset)`` of every joint with a ``<mimic>``, checked.

    A follower and its leader must be revolute or prismatic joints (not
    continuous: Pinocchio's mimic joints have one configuration number), and
    the leader must not itself be a follower. A ``<mimic>`` on a fixed joint
    is ignored, as urdfdom does (a fixed joint does not move; Talos's arm URDF
    has six).

    Raises:
        MimicError: naming the joint and what is wrong.
    """
    joints = {j.get("name"): j for j in root.findall("joint")}
    specs = []
    for name, j in joints.items():
        el = j.find("mimic")
        if el is None or j.get("type") == "fixed":
            continue
        leader = el.get("joint")
        if not leader:
            raise MimicError(f"{origin}: the <mimic> of joint {name!r} names no leader (joint=...)")
        if leader == name:
            raise MimicError(f"{origin}: joint {name!r} mimics itself")
        if leader not in joints:
            raise MimicError(f"{origin}: joint {name!r} mimics {leader!r}, which is not a joint of the URDF")
        for who, kind in ((name, j.get("type")), (leader, joints[leader].get("type"))):
            if kind not in MIMIC_TYPES:
                role = "mimic joint" if who == name else f"leader of mimic joint {name!r}"
                raise MimicError(f"{origin}: joint {who!r} ({role}) is {kind}; a mimic joint and its leader must "
                                 f"be {' or '.join(MIMIC_TYPES)}")
        if joints[leader].find("mimic") is not None:
            raise MimicError(f"{origin}: joint {name!r} mimics {leader!r}, which itself mimics "
                             f"{joints[leader].find('mimic').get('joint')!r}; a leader must not be a mimic joint")
        specs.append((name, leader, float(el.get("multiplier", "1")), float(el.get("offset", "0"))))
    return tuple(specs)


@dataclass(frozen=True)
class PackageLookup:
    """Where ``package://`` meshes are looked for (see the module docstring for the order).

    Attributes:
        package_dirs: Folders given: ``DIR/PKG``, or ``DIR`` itself when it is named ``PKG``.
        ancestors: The URDF's folder and its ancestors: one named ``PKG`` is that package.
        ros_package_path: ``ROS_PACKAGE_PATH`` entries (as ``package_dirs``).
        prefixes: ``AMENT_PREFIX_PATH`` entries: ``P/share/PKG``.
    """

    package_dirs: tuple[str, ...] = ()
    ancestors: tuple[str, ...] = ()
    ros_package_path: tuple[str, ...] = ()
    prefixes: tuple[str, ...] = ()

    @classmethod
    def of(cls, package_dirs, base_dir: Path, environ) -> PackageLookup:
        """The lookup for a URDF in ``base_dir``, with the given folders and ``environ``'s ROS variables."""
        def entries(var):
            return tuple(e for e in str(environ.get(var, "")).split(os.pathsep) if e)

        base = Path(base_dir).resolve()
        return cls(tuple(package_dirs), tuple(str(a) for a in (base, *base.parents)),
                   entries("ROS_PACKAGE_PATH"), entries("AMENT_PREFIX_PATH"))

    def candidates(self, pkg: str, sub: str) -> list[str]:
        """Paths of ``package://pkg/sub``, in lookup order."""
        out = []
        for d in self.package_dirs:
            out.append(os.path.join(d, pkg, sub))
            if os.path.basename(os.path.normpath(d)) == pkg:
                out.append(os.path.join(d, sub))
        out += [os.path.join(a, sub) for a in self.ancestors if os.path.basename(a) == pkg]
        for d in self.ros_package_path:
            out.append(os.path.join(d, pkg, sub))
            if os.path.basename(os.path.normpath(d)) == pkg:
                out.append(os.path.join(d, sub))
        out += [os.path.join(p, "share", pkg, sub) for p in self.prefixes]
        return out


def mesh_file_problem(path: str) -> str:
    """Why the file at ``path`` is not a mesh afcontrol reads, or ``""``.

    Checks the extension (:data:`MESH_EXTENSIONS`) and the first bytes:
    binary STL (size 84 + 50 × triangle count) or ASCII STL (``solid`` ...
    ``facet``), Wavefront OBJ (a ``v`` and an ``f`` line), COLLADA (XML with a
    ``<COLLADA`` element), PLY (``ply`` magic). The full parse is Pinocchio's
    (geometry) and the viewer's (drawing); this keeps any other local file
    from reaching them.
    """
    ext = os.path.splitext(path)[1].lower()
    if ext not in MESH_EXTENSIONS:
        what = f"extension {ext!r}" if ext else "no extension"
        return f"({what}; allowed: {', '.join(MESH_EXTENSIONS)})"
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError as exc:
        return f"(cannot be read: {exc.strerror})"
    if ext == ".stl":
        if len(head) >= 84 and 84 + 50 * int.from_bytes(head[80:84], "little") == size and size > 84:
            return ""
        if head.lstrip().lower().startswith(b"solid") and b"facet" in head.lower():
            return ""
        return "(neither a binary nor an ASCII STL)"
    if ext == ".obj":
        with open(path, "rb") as f:
            lines = [ln.lstrip() for ln in f.read(4 << 20).splitlines()]
        if any(ln.startswith(b"v ") for ln in lines) and any(ln.startswith(b"f ") for ln in lines):
            return ""
        return "(no vertex and face lines: not a Wavefront OBJ)"
    if ext == ".dae":
        return "" if head.lstrip().startswith(b"<") and b"<COLLADA" in head else "(no <COLLADA> element)"
    return "" if head.startswith(b"ply") else "(no 'ply' header)"


def resolve_mesh(filename: str, base_dir: Path, lookup: PackageLookup | tuple = ()):
    """Return ``(absolute path or None, paths searched)`` for a mesh filename.

    ``lookup`` is a :class:`PackageLookup` (or a tuple of package directories only).
    """
    if not isinstance(lookup, PackageLookup):
        lookup = PackageLookup(tuple(str(d) for d in lookup))
    searched: list[str] = []
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        pkg, _, sub = rest.partition("/")
        searched = lookup.candidates(pkg, sub)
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
    "mimic": ("multiplier", "offset"), "box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",), "mesh": ("scale",),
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
