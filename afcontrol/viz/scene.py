"""The robot and its reference "ghost" in a Meshcat scene.

:class:`RobotScene` draws the nominal model's visual geometry under
``/afcontrol/robot`` and a translucent copy, the ghost, under
``/afcontrol/ghost`` for the reference q_d(t). Each geometry object ``g`` is a
node ``/afcontrol/robot/<g>`` whose transform is the pose ``oMg`` of the
geometry in the world (``pin.forwardKinematics`` + ``pin.updateGeometryPlacements``);
the shape itself hangs below it at ``/afcontrol/robot/<g>/shape`` with a fixed
transform (mesh scale, axis conventions), so an animation only has to move the
pose nodes.

Meshes: a mesh file is read for the scene only when its extension is one of
:data:`~afcontrol.model.urdf_source.MESH_EXTENSIONS` and it parses as a mesh
with triangles (trimesh); what is sent to the viewer is only those triangles
(binary, with normals) and each part's colour (Collada materials are kept;
textures are not drawn), never the file's bytes. A file that does not parse
is drawn from the triangles Pinocchio loaded, or, if there are none, replaced
by simple geometry. With ``max_faces`` (HTML export: :data:`EXPORT_MAX_FACES`)
each mesh is decimated (quadric error, ``fast-simplification``) to at most
that many triangles. The ghost is the same triangles in one colour.

Where the URDF has no visual geometry, or some meshes are missing (the robot
was loaded with ``load_robot(..., missing_meshes="skip")``) or cannot be drawn,
the scene adds simple geometry (a cylinder along each link, between
consecutive joint origins, and a sphere at each joint) and reports it in one
line on the ``afcontrol.viz`` logger (shown on stderr when logging is not
configured) and in :attr:`RobotScene.message`.

Viewing remotely: see :mod:`afcontrol.viz.server` (``ssh -L 7000:127.0.0.1:7000
host``, then open http://127.0.0.1:7000/static/ locally).
"""

from __future__ import annotations

import functools
import logging
import math
import os
import re
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from afcontrol.errors import VisualizationError
from afcontrol.model.urdf_source import MESH_EXTENSIONS, mesh_problems

log = logging.getLogger("afcontrol.viz")

#: Root node of everything afcontrol draws.
ROOT = "/afcontrol"
#: RGBA of the ghost (reference) copy.
GHOST_COLOR = (0.15, 0.95, 0.35, 0.3)
#: RGBA of the fallback links and joints.
FALLBACK_COLOR = (0.95, 0.55, 0.1, 1.0)
#: Vertical field of view of Meshcat's default camera (degrees).
CAMERA_FOV = 75.0
#: Direction (world frame, z up) from the scene centre to the camera.
CAMERA_DIRECTION = (0.55, -1.0, 0.45)

#: Triangles per mesh file in an exported HTML page (the Panda's 7-20 k become 2 k; the look stays).
EXPORT_MAX_FACES = 2000
# three.js cylinders and cones run along y; coal's along z
_Y_TO_Z = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class SceneGeometry:
    """What a scene draws, independent of any viewer.

    Attributes:
        geometry_model: The robot's visual geometry plus any fallback objects.
        names: Node name of each geometry object (same order).
        fallback: Indices of the fallback objects in ``geometry_model``.
        unsupported: Names of visual objects that cannot be drawn.
        message: The one-line report of what is missing ("" when nothing is).
        kinds: How each object is drawn (``"file"``, ``"triangles"``, ``"box"``, ...; ``None``: not at all).
        parts: For each ``"file"`` object its :class:`MeshPart` tuple (else ``None``).
        max_faces: The decimation budget the parts were made with (``None``: full meshes).
    """

    geometry_model: pin.GeometryModel
    names: tuple[str, ...]
    fallback: tuple[int, ...]
    unsupported: tuple[str, ...]
    message: str
    kinds: tuple = ()
    parts: tuple = ()
    max_faces: int | None = None


class MeshPart(NamedTuple):
    """One coloured part of a mesh file.

    Attributes:
        vertices: (V, 3) float32, in the file's units (the URDF scale is applied by the scene).
        faces: (F, 3) uint32 vertex indices.
        rgba: The part's colour from the file (values in [0, 1]), or ``None`` when the file has none.
    """

    vertices: np.ndarray
    faces: np.ndarray
    rgba: tuple | None


def missing_meshes_message(robot, missing=None, unsupported=()) -> str:
    """The one-line report printed when the scene has to draw fallback geometry ("" when it does not).

    Args:
        robot: The :class:`~afcontrol.model.RobotModel`.
        missing: Mesh filenames as written in the URDF (default: ``robot.missing_meshes``).
        unsupported: Names of geometry objects that cannot be drawn.

    Mesh files the loader refused (``robot.rejected_meshes``) are named too.
    """
    if missing is None:
        missing = [m[0] if isinstance(m, (tuple, list)) else str(m) for m in robot.missing_meshes]
    parts = mesh_problems([(m, ()) for m in missing], getattr(robot, "rejected_meshes", ()))
    if unsupported:
        parts.append(f"cannot draw {', '.join(repr(u) for u in unsupported)}")
    nvis = 0 if robot.visual_model is None else len(robot.visual_model.geometryObjects)
    if not parts and nvis == 0:
        parts.append("the model has no visual geometry")
    if not parts:
        return ""
    return f"{robot.name}: {'; '.join(parts)}; drawing simple links and joints instead"


def scene_geometry(robot, max_faces: int | None = None) -> SceneGeometry:
    """The geometry a :class:`RobotScene` draws for ``robot`` (visuals + fallback links/joints when needed).

    Args:
        max_faces: Decimate each mesh file to at most this many triangles (``None``: keep them all).
    """
    if max_faces is not None and (isinstance(max_faces, bool) or not isinstance(max_faces, int) or max_faces < 12):
        raise VisualizationError(f"max_faces must be an integer >= 12 or None, got {max_faces!r}")
    gm = pin.GeometryModel() if robot.visual_model is None else pin.GeometryModel(robot.visual_model)
    kinds, parts = [], []
    for g in gm.geometryObjects:
        kind, mesh = _shape_kind(g), None
        if kind == "file":
            mesh, why = mesh_parts(g.meshPath, max_faces)
            if mesh is None:
                kind = "triangles" if _has_triangles(g.geometry) else None
                log.warning("%s: cannot read %r for display (%s); %s", robot.name, g.meshPath, why,
                            "drawing its triangles instead" if kind else "drawing simple links and joints instead")
        kinds.append(kind)
        parts.append(mesh)
    unsupported = tuple(g.name for g, k in zip(gm.geometryObjects, kinds) if k is None)
    message = missing_meshes_message(robot, unsupported=unsupported)
    fallback: list[int] = []
    if message:
        for obj in _fallback_objects(robot.model, {g.name for g in gm.geometryObjects}):
            fallback.append(gm.addGeometryObject(obj))
            kinds.append(_shape_kind(obj))
            parts.append(None)
    names = []
    for g in gm.geometryObjects:
        base = re.sub(r"[^A-Za-z0-9_.\-]", "_", g.name) or "geometry"
        name, k = base, 1
        while name in names:
            k += 1
            name = f"{base}_{k}"
        names.append(name)
    return SceneGeometry(gm, tuple(names), tuple(fallback), unsupported, message, tuple(kinds), tuple(parts),
                         max_faces)


def mesh_parts(path: str, max_faces: int | None = None) -> tuple[tuple[MeshPart, ...] | None, str]:
    """Parse a mesh file into coloured triangle parts: ``(parts, "")``, or ``(None, why)`` if it is not a mesh.

    Only files with an extension of :data:`MESH_EXTENSIONS` are opened. With
    ``max_faces``, parts are decimated (quadric error) so that the file has at
    most about that many triangles, each part in proportion to its size
    (parts below 64 triangles are kept). Results are cached per file
    (path, size and modification time) and budget.
    """
    ext = os.path.splitext(path)[1].lower()
    if ext not in MESH_EXTENSIONS:
        return None, f"{f'extension {ext!r}' if ext else 'no extension'} is not one of {', '.join(MESH_EXTENSIONS)}"
    try:
        st = os.stat(path)
    except OSError as exc:
        return None, exc.strerror or str(exc)
    return _mesh_parts(os.path.realpath(path), max_faces, st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=256)
def _mesh_parts(path: str, max_faces, size: int, mtime_ns: int):  # noqa: ARG001 - size, mtime: cache keys
    try:
        import trimesh
    except ImportError:
        return None, "trimesh is not installed (pip install afcontrol[viz])"
    try:
        scene = trimesh.load(path, force="scene")
        meshes = [m for m in scene.dump() if isinstance(m, trimesh.Trimesh) and len(m.faces) > 0]
    except Exception as exc:  # noqa: BLE001 - any parser failure means "not a mesh we can draw"
        return None, f"not a mesh: {str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__}"
    if not meshes:
        return None, "not a mesh: no triangles"
    total = sum(len(m.faces) for m in meshes)
    parts = []
    for m in meshes:
        rgba = _part_color(m)  # before decimation, which drops materials
        m = trimesh.Trimesh(m.vertices, m.faces, process=True)  # shared corners: a third of the vertices
        if max_faces is not None and total > max_faces and len(m.faces) > 64:
            target = max(16, int(len(m.faces) * max_faces / total))
            if target < len(m.faces):
                m = _decimated(m, target)
        v = np.asarray(m.vertices, dtype=np.float32)
        f = np.asarray(m.faces, dtype=np.uint32)
        if not np.all(np.isfinite(v)):
            return None, "not a mesh: non-finite vertices"
        parts.append(MeshPart(v, f, rgba))
    return tuple(parts), ""


def _decimated(mesh, target: int):
    """``mesh`` with about ``target`` triangles (quadric decimation), or ``mesh`` itself if that is unavailable."""
    try:
        out = mesh.simplify_quadric_decimation(face_count=target)
    except ImportError:
        log.warning("fast-simplification is not installed: exported meshes keep all their triangles "
                    "(pip install afcontrol[viz])")
        return mesh
    return out if len(out.faces) > 0 else mesh


def _part_color(mesh) -> tuple | None:
    """A part's RGBA in [0, 1]: its material's main colour, else its face/vertex colours' (``None`` if it has none)."""
    visual = mesh.visual
    try:
        material = getattr(visual, "material", None)
        if material is not None:
            rgba = getattr(material, "main_color", None)
        else:  # ColorVisuals: kind is None when the file gave no colours (then the URDF's colour is used)
            rgba = visual.main_color if getattr(visual, "kind", None) is not None else None
    except Exception:  # noqa: BLE001 - a colour is optional
        rgba = None
    if rgba is None:
        return None
    c = np.asarray(rgba, dtype=float).ravel()[:4] / 255.0
    return tuple(float(x) for x in c) if c.size == 4 and np.all(np.isfinite(c)) else None


def geometry_placements(model: pin.Model, data: pin.Data, geometry_model: pin.GeometryModel,
                        geometry_data: pin.GeometryData, q: np.ndarray) -> list[np.ndarray]:
    """World pose oMg (4×4 homogeneous) of every geometry object at configuration ``q`` (nq,)."""
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geometry_model, geometry_data)
    return [m.homogeneous for m in geometry_data.oMg]


class RobotScene:
    """The robot (and optionally its reference ghost) in a Meshcat viewer.

    Creating a scene sends the geometry to the viewer (under ``root``; an
    existing ``root`` is deleted first), frames the camera on the reference
    pose ``robot.q_ref`` and displays it.

    Args:
        robot: The nominal :class:`~afcontrol.model.RobotModel`.
        vis: A ``meshcat.Visualizer`` (e.g. ``LoopbackServer().visualizer()``).
        ghost: Also draw the translucent reference copy.
        root: Meshcat path of the scene.
        ghost_color: RGBA of the ghost, values in [0, 1].
        max_faces: Decimate each mesh file to at most this many triangles
            (``None``, the default: full meshes; the HTML export uses
            :data:`EXPORT_MAX_FACES`).

    Attributes:
        message: One line describing missing or undrawable meshes ("" if none).
        robot_nodes, ghost_nodes: Meshcat path of each geometry's pose node
            (``ghost_nodes`` is empty without a ghost).
        fallback_nodes: Paths of the fallback links and joints (robot and ghost).
        geometry: The :class:`SceneGeometry`.
    """

    def __init__(self, robot, vis, ghost: bool = True, *, root: str = ROOT, ghost_color=GHOST_COLOR,
                 max_faces: int | None = None):
        import meshcat.geometry  # noqa: F401 - fail here, with a clear error, if meshcat is missing

        self.robot = robot
        self.vis = vis
        self.ghost = bool(ghost)
        self.root = "/" + root.strip("/")
        self.ghost_color = tuple(float(c) for c in ghost_color)
        if len(self.ghost_color) != 4 or not all(0.0 <= c <= 1.0 for c in self.ghost_color):
            raise VisualizationError(f"ghost_color must be 4 numbers (RGBA) in [0, 1], got {ghost_color!r}")
        self.geometry = scene_geometry(robot, max_faces)
        self.model = robot.model
        self.data = self.model.createData()
        self.geometry_data = self.geometry.geometry_model.createData()
        self.message = self.geometry.message
        self.robot_nodes = tuple(f"{self.root}/robot/{n}" for n in self.geometry.names)
        self.ghost_nodes = tuple(f"{self.root}/ghost/{n}" for n in self.geometry.names) if self.ghost else ()
        self.fallback_nodes = tuple(nodes[i] for nodes in (self.robot_nodes, self.ghost_nodes) if nodes
                                    for i in self.geometry.fallback)
        if self.message:
            log.warning(self.message)
        self.load()

    # -- loading ----------------------------------------------------------------------------
    def load(self) -> None:
        """(Re)send the whole scene: robot, ghost, camera, reference pose."""
        self.vis[self.root].delete()
        g = self.geometry
        for obj, kind, parts, node in zip(g.geometry_model.geometryObjects, g.kinds, g.parts, self.robot_nodes):
            self._send_shape(obj, kind, parts, node, ghost=False)
        for obj, kind, parts, node in zip(g.geometry_model.geometryObjects, g.kinds, g.parts, self.ghost_nodes):
            self._send_shape(obj, kind, parts, node, ghost=True)
        q = self.robot.q_ref
        self.frame_camera(*self.bounding_spheres([q]))
        self.display(q, q if self.ghost else None)

    def _send_shape(self, obj, kind, parts, node: str, ghost: bool) -> None:
        import meshcat.geometry as mg

        if kind is None:
            return

        def material(rgba):
            opts = {"depthWrite": False} if ghost else {}
            return mg.MeshPhongMaterial(color=_rgb_int(rgba), opacity=float(rgba[3]),
                                        transparent=bool(rgba[3] < 1.0), **opts)

        color = self.ghost_color if ghost else tuple(float(c) for c in obj.meshColor)
        shape_path = f"{node}/shape"
        target = self.vis[shape_path]
        geom = obj.geometry
        scale = np.diag([*np.asarray(obj.meshScale, dtype=float), 1.0])
        intrinsic = scale
        if kind == "file":
            colors = [color if ghost or obj.overrideMaterial or p.rgba is None else p.rgba for p in parts]
            groups: dict[tuple, list[MeshPart]] = {}
            for p, c in zip(parts, colors):
                groups.setdefault(c, []).append(p)
            for k, (c, group) in enumerate(groups.items()):
                vertices, faces = _concatenate(group)
                where = target if len(groups) == 1 else self.vis[f"{shape_path}/part_{k}"]
                where.set_object(_mesh_with_normals(vertices, faces), material(c))
        elif kind == "triangles":
            vertices, faces = _triangles(geom)
            target.set_object(_mesh_with_normals(vertices, faces), material(color))
            intrinsic = np.eye(4)  # Pinocchio's loader already applied the mesh scale
        elif kind == "box":
            target.set_object(mg.Box([float(x) for x in 2.0 * geom.halfSide]), material(color))
        elif kind == "sphere":
            target.set_object(mg.Sphere(float(geom.radius)), material(color))
        elif kind == "ellipsoid":
            target.set_object(mg.Ellipsoid([float(x) for x in geom.radii]), material(color))
        elif kind == "cylinder":
            target.set_object(mg.Cylinder(2.0 * float(geom.halfLength), float(geom.radius)), material(color))
            intrinsic = scale @ _Y_TO_Z
        elif kind == "cone":
            target.set_object(mg.Cylinder(2.0 * float(geom.halfLength), radiusTop=0.0,
                                          radiusBottom=float(geom.radius)), material(color))
            intrinsic = scale @ _Y_TO_Z
        elif kind == "capsule":
            vertices, faces = _capsule(2.0 * float(geom.halfLength), float(geom.radius))
            target.set_object(_mesh_with_normals(vertices, faces), material(color))
        if not np.allclose(intrinsic, np.eye(4)):
            target.set_transform(intrinsic)

    # -- poses ------------------------------------------------------------------------------
    def placements(self, q_config) -> list[np.ndarray]:
        """World pose (4×4) of each geometry at configuration ``q_config`` (nq,)."""
        q = np.asarray(q_config, dtype=float)
        if q.shape != (self.model.nq,):
            raise VisualizationError(f"{self.robot.name}: expected a configuration of shape ({self.model.nq},), "
                                     f"got {q.shape}")
        return geometry_placements(self.model, self.data, self.geometry.geometry_model, self.geometry_data, q)

    def display(self, q_config, q_d_config=None) -> None:
        """Place the robot at ``q_config`` and the ghost at ``q_d_config`` (configurations, (nq,))."""
        for node, T in zip(self.robot_nodes, self.placements(q_config)):
            self.vis[node].set_transform(T)
        if self.ghost and q_d_config is not None:
            for node, T in zip(self.ghost_nodes, self.placements(q_d_config)):
                self.vis[node].set_transform(T)

    def bounding_spheres(self, configurations) -> tuple[np.ndarray, np.ndarray]:
        """Spheres that hold the geometry over the given configurations (for the camera).

        Returns:
            ``(centres (P, 3), radii (P,))`` in metres: one per geometry and
            configuration (its bounding box's centre and radius), plus the world origin.
        """
        local = [_bounding_sphere(g) for g in self.geometry.geometry_model.geometryObjects]
        centres, radii = [np.zeros(3)], [0.0]
        for q in configurations:
            for T, (c, r) in zip(self.placements(q), local):
                centres.append(T[:3, :3] @ c + T[:3, 3])
                radii.append(r)
        return np.array(centres), np.array(radii)

    # -- camera -----------------------------------------------------------------------------
    def set_camera(self, position, target=(0.0, 0.0, 0.0)) -> None:
        """Put the camera at ``position``, aimed at ``target`` (world frame, z up, metres).

        With meshcat 0.3.2 the orbit controls of a page always aim at the
        world origin: their target is not part of the protocol, and
        ``MeshcatVisualizer.setCameraPosition`` fails. So this resets
        ``/Cameras/default`` to the identity and sets the position of
        ``/Cameras/default/rotated/<object>`` (a y-up frame: world (x, y, z)
        is (x, z, −y) there). ``target`` is only remembered
        (:attr:`camera_target`): :func:`~afcontrol.viz.export_html` writes it
        into the page; a live page keeps aiming at the origin.
        """
        p = np.asarray(position, dtype=float)
        self.camera_position = p.copy()
        self.camera_target = np.asarray(target, dtype=float).copy()
        self.vis["/Cameras/default"].set_transform(np.eye(4))
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", [float(p[0]), float(p[2]), float(-p[1])])

    def frame_camera(self, centres, radii=None, *, aim_at_centre: bool = False) -> None:
        """Place the camera so that the spheres (``centres`` (P, 3), ``radii`` (P,), m) are all in view.

        The camera looks at the target o (the origin, or with
        ``aim_at_centre`` the centre of the spheres' bounding box) from
        :data:`CAMERA_DIRECTION` d, at the smallest distance D that keeps each
        sphere inside a cone of 85 % of the vertical half field of view α: with
        a = (c − o)·d and b = |c − o − a d|, D = max (a + (b + r) / tan α).
        """
        c = np.asarray(centres, dtype=float).reshape(-1, 3)
        r = np.zeros(len(c)) if radii is None else np.asarray(radii, dtype=float).reshape(len(c))
        target = 0.5 * ((c - r[:, None]).min(axis=0) + (c + r[:, None]).max(axis=0)) if aim_at_centre else np.zeros(3)
        d = np.asarray(CAMERA_DIRECTION, dtype=float)
        d /= np.linalg.norm(d)
        rel = c - target
        a = rel @ d
        b = np.linalg.norm(rel - np.outer(a, d), axis=1)
        tan_alpha = math.tan(0.85 * math.radians(CAMERA_FOV / 2))
        distance = max(float(np.max(a + (b + r) / tan_alpha)), float(np.max(a + 2 * r)), 0.5)
        self.set_camera(target + distance * d, target)

    def delete(self) -> None:
        """Remove the scene from the viewer."""
        self.vis[self.root].delete()

    def __repr__(self) -> str:
        extra = f", fallback ({len(self.geometry.fallback)} objects)" if self.geometry.fallback else ""
        return (f"RobotScene({self.robot.name!r}, {len(self.robot_nodes)} geometries, ghost={self.ghost}{extra}, "
                f"root={self.root!r})")


# -- geometry helpers -------------------------------------------------------------------------
def _shape_kind(obj) -> str | None:
    import coal

    geom = obj.geometry
    path = obj.meshPath or ""
    ext = os.path.splitext(path)[1].lower()
    if isinstance(geom, coal.Box):
        return "box"
    if isinstance(geom, coal.Sphere):
        return "sphere"
    if isinstance(geom, coal.Ellipsoid):
        return "ellipsoid"
    if isinstance(geom, coal.Capsule):
        return "capsule"
    if isinstance(geom, coal.Cone):
        return "cone"
    if isinstance(geom, coal.Cylinder):
        return "cylinder"
    if ext in MESH_EXTENSIONS and isinstance(geom, (coal.BVHModelBase, coal.ConvexBase)):
        return "file"
    return "triangles" if _has_triangles(geom) else None


def _has_triangles(geom) -> bool:
    import coal

    if isinstance(geom, coal.BVHModelBase):
        return geom.num_tris > 0
    return isinstance(geom, coal.ConvexBase) and geom.num_polygons > 0


def _concatenate(parts) -> tuple[np.ndarray, np.ndarray]:
    """One (V, 3) float32 vertex array and (F, 3) uint32 face array from several :class:`MeshPart`."""
    vertices, faces, offset = [], [], 0
    for p in parts:
        vertices.append(p.vertices)
        faces.append(p.faces + np.uint32(offset))
        offset += len(p.vertices)
    return np.concatenate(vertices), np.concatenate(faces)


def _triangles(geom) -> tuple[np.ndarray, np.ndarray]:
    import coal

    if isinstance(geom, coal.BVHModelBase):
        vertices = np.asarray(geom.vertices(), dtype=np.float32)
        tris = (geom.tri_indices(k) for k in range(geom.num_tris))
    else:
        vertices = np.asarray(geom.points(), dtype=np.float32)
        tris = (geom.polygons(k) for k in range(geom.num_polygons))
    faces = np.array([[t[0], t[1], t[2]] for t in tris], dtype=np.uint32).reshape(-1, 3)
    return vertices, faces


def _mesh_with_normals(vertices: np.ndarray, faces: np.ndarray):
    """A ``TriangularMeshGeometry`` that also carries area-weighted vertex normals (for Phong shading)."""
    import meshcat.geometry as mg

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    normals = np.zeros_like(v)
    for k in range(3):
        np.add.at(normals, f[:, k], fn)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.where(length > 0, normals / np.where(length > 0, length, 1.0), np.array([0.0, 0.0, 1.0]))

    class _NormalMesh(mg.TriangularMeshGeometry):
        __slots__ = ("normals",)

        def lower(self, object_data):
            data = super().lower(object_data)
            data["data"]["attributes"]["normal"] = mg.pack_numpy_array(self.normals.T)
            return data

    mesh = _NormalMesh(np.asarray(vertices, dtype=np.float32), np.asarray(faces, dtype=np.uint32))
    mesh.normals = normals.astype(np.float32)
    return mesh


def _capsule(length: float, radius: float, segments: int = 24, rings: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a capsule along z (cylinder of ``length`` with hemispherical ends)."""
    verts, faces = [], []
    # rings of latitude from the bottom pole to the top pole; the cylinder is the gap between the hemispheres
    lats = [(-length / 2, -math.pi / 2 + math.pi / 2 * i / rings) for i in range(1, rings + 1)]
    lats += [(length / 2, math.pi / 2 * i / rings) for i in range(0, rings)]
    verts.append((0.0, 0.0, -length / 2 - radius))
    for zc, phi in lats:
        for s in range(segments):
            th = 2 * math.pi * s / segments
            verts.append((radius * math.cos(phi) * math.cos(th), radius * math.cos(phi) * math.sin(th),
                          zc + radius * math.sin(phi)))
    verts.append((0.0, 0.0, length / 2 + radius))
    top = len(verts) - 1
    for s in range(segments):
        faces.append((0, 1 + (s + 1) % segments, 1 + s))
    for r in range(len(lats) - 1):
        a, b = 1 + r * segments, 1 + (r + 1) * segments
        for s in range(segments):
            s1 = (s + 1) % segments
            faces.append((a + s, a + s1, b + s))
            faces.append((a + s1, b + s1, b + s))
    last = 1 + (len(lats) - 1) * segments
    for s in range(segments):
        faces.append((last + s, last + (s + 1) % segments, top))
    return np.array(verts, dtype=np.float32), np.array(faces, dtype=np.uint32)


def _bounding_sphere(obj) -> tuple[np.ndarray, float]:
    """Centre (3,) in the geometry frame and radius (m) of a geometry object's bounding box."""
    geom = obj.geometry
    try:
        geom.computeLocalAABB()
        centre, radius = np.array(geom.aabb_center, dtype=float), float(geom.aabb_radius)
    except (AttributeError, RuntimeError):
        return np.zeros(3), 0.05
    if _shape_kind(obj) not in ("file", "triangles"):  # Pinocchio's mesh loader already applied the scale
        scale = np.abs(np.asarray(obj.meshScale, dtype=float))
        centre, radius = centre * scale, radius * float(np.max(scale))
    return centre, radius


def _rgb_int(rgba) -> int:
    r, g, b = (min(255, max(0, int(round(float(c) * 255)))) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


def _fallback_objects(model: pin.Model, taken: set) -> list:
    """Cylinders between consecutive joint origins and spheres at the joints (world → joint 1 included)."""
    import coal

    segments = []  # (parent joint, start, end) in the parent joint's frame
    for j in range(1, model.njoints):
        parent = model.parents[j]
        segments.append((parent, np.zeros(3), np.array(model.jointPlacements[j].translation)))
    children = {model.parents[j] for j in range(1, model.njoints)}
    for j in range(1, model.njoints):
        if j in children:
            continue
        # a tip link: reach the farthest frame attached to it, or its centre of mass
        tips = [np.array(f.placement.translation) for f in model.frames if f.parentJoint == j]
        tips.append(np.array(model.inertias[j].lever))
        far = max(tips, key=np.linalg.norm)
        if np.linalg.norm(far) > 1e-6:
            segments.append((j, np.zeros(3), far))
    reach = sum(float(np.linalg.norm(b - a)) for _, a, b in segments)
    r_link = min(max(0.02 * reach, 0.008), 0.06)
    objs = []

    def name(base):
        n, k = f"afcontrol_fallback_{base}", 1
        while n in taken:
            k += 1
            n = f"afcontrol_fallback_{base}_{k}"
        taken.add(n)
        return n

    for i, (parent, a, b) in enumerate(segments):
        d = b - a
        length = float(np.linalg.norm(d))
        if length < 1e-6:
            continue
        R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), d / length).toRotationMatrix()
        M = pin.SE3(R, 0.5 * (a + b))
        link = f"{model.names[parent]}_to_{i}" if parent else f"base_{i}"
        obj = pin.GeometryObject(name(f"link_{link}"), int(parent), M, coal.Cylinder(r_link, length))
        obj.meshColor = np.array(FALLBACK_COLOR)
        objs.append(obj)
    for j in range(1, model.njoints):
        obj = pin.GeometryObject(name(f"joint_{model.names[j]}"), j, pin.SE3.Identity(), coal.Sphere(1.6 * r_link))
        obj.meshColor = np.array(FALLBACK_COLOR)
        objs.append(obj)
    return objs
