"""The robot and its reference "ghost" in a Meshcat scene.

:class:`RobotScene` draws the nominal model's visual geometry under
``/afcontrol/robot`` and a translucent copy, the ghost, under
``/afcontrol/ghost`` for the reference q_d(t). Each geometry object ``g`` is a
node ``/afcontrol/robot/<g>`` whose transform is the pose ``oMg`` of the
geometry in the world (``pin.forwardKinematics`` + ``pin.updateGeometryPlacements``);
the shape itself hangs below it at ``/afcontrol/robot/<g>/shape`` with a fixed
transform (mesh scale, axis conventions), so an animation only has to move the
pose nodes.

Meshes: the robot is drawn from the mesh files (Collada files keep their own
colours and textures); the ghost is drawn from the triangles Pinocchio already
loaded (binary, several times smaller than Collada text) in one colour.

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

import logging
import math
import os
import re
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from afcontrol.errors import VisualizationError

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

_MESH_FORMATS = {".dae": "dae", ".stl": "stl", ".obj": "obj"}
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
    """

    geometry_model: pin.GeometryModel
    names: tuple[str, ...]
    fallback: tuple[int, ...]
    unsupported: tuple[str, ...]
    message: str


def missing_meshes_message(robot, missing=None, unsupported=()) -> str:
    """The one-line report printed when the scene has to draw fallback geometry ("" when it does not).

    Args:
        robot: The :class:`~afcontrol.model.RobotModel`.
        missing: Mesh filenames as written in the URDF (default: ``robot.missing_meshes``).
        unsupported: Names of geometry objects that cannot be drawn.
    """
    if missing is None:
        missing = [m[0] if isinstance(m, (tuple, list)) else str(m) for m in robot.missing_meshes]
    missing = list(dict.fromkeys(missing))
    parts = []
    if missing:
        parts.append(f"{len(missing)} mesh{'es' if len(missing) != 1 else ''} not found "
                     f"({', '.join(repr(m) for m in missing)})")
    if unsupported:
        parts.append(f"cannot draw {', '.join(repr(u) for u in unsupported)}")
    nvis = 0 if robot.visual_model is None else len(robot.visual_model.geometryObjects)
    if not parts and nvis == 0:
        parts.append("the model has no visual geometry")
    if not parts:
        return ""
    return f"{robot.name}: {'; '.join(parts)}; drawing simple links and joints instead"


def scene_geometry(robot) -> SceneGeometry:
    """The geometry a :class:`RobotScene` draws for ``robot`` (visuals + fallback links/joints when needed)."""
    gm = pin.GeometryModel() if robot.visual_model is None else pin.GeometryModel(robot.visual_model)
    unsupported = tuple(g.name for g in gm.geometryObjects if _shape_kind(g) is None)
    message = missing_meshes_message(robot, unsupported=unsupported)
    fallback: list[int] = []
    if message:
        for obj in _fallback_objects(robot.model, {g.name for g in gm.geometryObjects}):
            fallback.append(gm.addGeometryObject(obj))
    names = []
    for g in gm.geometryObjects:
        base = re.sub(r"[^A-Za-z0-9_.\-]", "_", g.name) or "geometry"
        name, k = base, 1
        while name in names:
            k += 1
            name = f"{base}_{k}"
        names.append(name)
    return SceneGeometry(gm, tuple(names), tuple(fallback), unsupported, message)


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

    Attributes:
        message: One line describing missing or undrawable meshes ("" if none).
        robot_nodes, ghost_nodes: Meshcat path of each geometry's pose node
            (``ghost_nodes`` is empty without a ghost).
        fallback_nodes: Paths of the fallback links and joints (robot and ghost).
        geometry: The :class:`SceneGeometry`.
    """

    def __init__(self, robot, vis, ghost: bool = True, *, root: str = ROOT, ghost_color=GHOST_COLOR):
        import meshcat.geometry  # noqa: F401 - fail here, with a clear error, if meshcat is missing

        self.robot = robot
        self.vis = vis
        self.ghost = bool(ghost)
        self.root = "/" + root.strip("/")
        self.ghost_color = tuple(float(c) for c in ghost_color)
        if len(self.ghost_color) != 4 or not all(0.0 <= c <= 1.0 for c in self.ghost_color):
            raise VisualizationError(f"ghost_color must be 4 numbers (RGBA) in [0, 1], got {ghost_color!r}")
        self.geometry = scene_geometry(robot)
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
        objs = self.geometry.geometry_model.geometryObjects
        for obj, node in zip(objs, self.robot_nodes):
            self._send_shape(obj, node, ghost=False)
        for obj, node in zip(objs, self.ghost_nodes):
            self._send_shape(obj, node, ghost=True)
        q = self.robot.q_ref
        self.frame_camera(*self.bounding_spheres([q]))
        self.display(q, q if self.ghost else None)

    def _send_shape(self, obj, node: str, ghost: bool) -> None:
        import meshcat.geometry as mg

        kind = _shape_kind(obj)
        if kind is None:
            return
        color = self.ghost_color if ghost else tuple(float(c) for c in obj.meshColor)
        opts = {"depthWrite": False} if ghost else {}
        material = mg.MeshPhongMaterial(color=_rgb_int(color), opacity=float(color[3]),
                                        transparent=bool(color[3] < 1.0), **opts)
        shape_path = f"{node}/shape"
        target = self.vis[shape_path]
        geom = obj.geometry
        scale = np.diag([*np.asarray(obj.meshScale, dtype=float), 1.0])
        intrinsic = scale
        if kind == "file" and not ghost:
            fmt = _MESH_FORMATS[os.path.splitext(obj.meshPath)[1].lower()]
            try:
                if fmt == "dae" and not obj.overrideMaterial:
                    from pinocchio.visualize.meshcat_visualizer import DaeMeshGeometry

                    shape = DaeMeshGeometry(obj.meshPath)  # keeps the file's colours and textures
                    shape.path = target.path
                else:
                    loader = {"dae": mg.DaeMeshGeometry, "stl": mg.StlMeshGeometry, "obj": mg.ObjMeshGeometry}[fmt]
                    shape = loader.from_file(obj.meshPath)
            except Exception as exc:  # noqa: BLE001 - unreadable file or texture: Pinocchio's triangles will do
                log.warning("%s: cannot read %r for display (%s); drawing its triangles instead",
                            self.robot.name, obj.meshPath, str(exc).strip().splitlines()[0] if str(exc) else exc)
                kind = "triangles"
            else:
                if isinstance(shape, mg.MeshGeometry):
                    target.set_object(shape, material)
                else:
                    target.window.send(shape)
        if kind == "file" and not ghost:
            pass
        elif kind in ("file", "triangles"):
            vertices, faces = _triangles(geom)
            target.set_object(_mesh_with_normals(vertices, faces), material)
            intrinsic = np.eye(4)  # Pinocchio's loader already applied the mesh scale
        elif kind == "box":
            target.set_object(mg.Box([float(x) for x in 2.0 * geom.halfSide]), material)
        elif kind == "sphere":
            target.set_object(mg.Sphere(float(geom.radius)), material)
        elif kind == "ellipsoid":
            target.set_object(mg.Ellipsoid([float(x) for x in geom.radii]), material)
        elif kind == "cylinder":
            target.set_object(mg.Cylinder(2.0 * float(geom.halfLength), float(geom.radius)), material)
            intrinsic = scale @ _Y_TO_Z
        elif kind == "cone":
            target.set_object(mg.Cylinder(2.0 * float(geom.halfLength), radiusTop=0.0,
                                          radiusBottom=float(geom.radius)), material)
            intrinsic = scale @ _Y_TO_Z
        elif kind == "capsule":
            vertices, faces = _capsule(2.0 * float(geom.halfLength), float(geom.radius))
            target.set_object(_mesh_with_normals(vertices, faces), material)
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
    if ext in _MESH_FORMATS and os.path.isfile(path) and isinstance(geom, (coal.BVHModelBase, coal.ConvexBase)):
        return "file"
    if isinstance(geom, coal.BVHModelBase) and geom.num_tris > 0:
        return "triangles"
    if isinstance(geom, coal.ConvexBase) and geom.num_polygons > 0:
        return "triangles"
    return None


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
