"""Replay a finished run in Meshcat: an animation in the viewer, or a self-contained HTML file.

The animation holds, for every frame, the world pose of each geometry of
the robot (from ``Result.q``) and of its ghost (from ``Result.q_d``),
computed with ``pin.forwardKinematics`` + ``pin.updateGeometryPlacements``.
Frames are taken from the result's own time stamps at ``fps`` frames per
second (the logged sample nearest to each frame time; no interpolation, so
continuous joints never spin through a wrap). The browser's "Animations"
panel plays, pauses and scrubs it (``time``).

An exported HTML file contains the Meshcat viewer, every mesh and the
animation: open it anywhere, no server needed. Each mesh file is decimated to
at most ``max_faces`` triangles (default
:data:`~afcontrol.viz.scene.EXPORT_MAX_FACES` = 2000; the look stays) and
sent as binary triangles, so its size is about

    0.85 MB (viewer JavaScript) + 35 B × triangles (robot and ghost, base64) + 124 B × nodes × frames,

nodes = 2 × geometries with the ghost. Measured (runs of 2-3 s at 15 fps):
the 2-link arm (primitives) 0.9 MB; the Panda 2.3 MB (19.5 MB when its
Collada files were inlined whole; 9.8 MB with ``max_faces=None``).

Viewing remotely: copy the HTML file, or see :mod:`afcontrol.viz.server`
(``ssh -L 7000:127.0.0.1:7000 host``, then open http://127.0.0.1:7000/static/).
"""

from __future__ import annotations

import html as _html
import logging
from pathlib import Path

import numpy as np

from afcontrol.errors import VisualizationError
from afcontrol.viz.scene import EXPORT_MAX_FACES, ROOT, RobotScene, geometry_placements, scene_geometry

log = logging.getLogger("afcontrol.viz")


def frame_indices(t, fps: float) -> np.ndarray:
    """Indices into ``t`` (K,) of the samples nearest to ``t[0] + j / fps``, j = 0, 1, ... up to ``t[-1]``."""
    t = np.asarray(t, dtype=float)
    if not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
        raise VisualizationError(f"fps must be a positive number of frames per second, got {fps!r}")
    if t.size == 0:
        raise VisualizationError("the result is empty (no logged samples): nothing to show")
    count = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    wanted = t[0] + np.arange(count) / fps
    idx = np.clip(np.searchsorted(t, wanted), 1, max(t.size - 1, 1))
    if t.size == 1:
        return np.zeros(count, dtype=int)
    left = idx - 1
    return np.where(np.abs(t[left] - wanted) <= np.abs(t[idx] - wanted), left, idx)


def result_configurations(result, robot, fps: float):
    """Configurations of the animation frames.

    Returns:
        ``(indices, q, q_d)``: result rows used (F,), robot and reference
        configurations (F, nq). Non-finite rows (a diverged run) repeat the last finite one.

    Raises:
        VisualizationError: the result and the robot have different joint counts, or the result is empty.
    """
    q_all, qd_all = np.asarray(result.q, dtype=float), np.asarray(result.q_d, dtype=float)
    if q_all.ndim != 2 or q_all.shape[1] != robot.nv:
        raise VisualizationError(f"the result has {q_all.shape[-1] if q_all.ndim == 2 else '?'} joints, "
                                 f"robot {robot.name!r} has {robot.nv}: load the robot the run was made with")
    if qd_all.shape != q_all.shape or q_all.shape[0] != np.shape(result.t)[0]:
        raise VisualizationError(f"the result's arrays do not agree: t has {np.shape(result.t)[0]} rows, q has shape "
                                 f"{q_all.shape}, q_d has shape {qd_all.shape}")
    meta = (result.metadata or {}).get("robot", {})
    if meta.get("name") not in (None, robot.name):
        log.warning("the result was computed on robot %r, showing it on %r", meta.get("name"), robot.name)
    idx = frame_indices(result.t, fps)
    qs, qds = [], []
    last_q = last_qd = robot.q_ref
    for k in idx:
        if np.all(np.isfinite(q_all[k])):
            last_q = robot.configuration(q_all[k])
        if np.all(np.isfinite(qd_all[k])):
            last_qd = robot.configuration(qd_all[k])
        qs.append(last_q)
        qds.append(last_qd)
    return idx, np.array(qs), np.array(qds)


def animation_for(result, robot, fps: float = 30, *, ghost: bool = True, root: str = ROOT, scene=None):
    """A ``meshcat.animation.Animation`` of the run: per-geometry poses of the robot (q) and the ghost (q_d).

    Args:
        result: A :class:`~afcontrol.simulation.Result` of ``robot``.
        robot: The nominal :class:`~afcontrol.model.RobotModel` the run used.
        fps: Frames per second of the animation (frame j is at t[0] + j / fps).
        ghost: Animate the ghost too.
        root: Meshcat root of the scene (as in :class:`RobotScene`).
        scene: A :class:`RobotScene` to take the nodes from (overrides ``ghost`` and ``root``).
    """
    from meshcat.animation import Animation, AnimationFrameVisualizer
    from meshcat.path import Path as MeshcatPath

    if scene is not None:
        geometry, robot_nodes, ghost_nodes = scene.geometry, scene.robot_nodes, scene.ghost_nodes
    else:
        geometry = scene_geometry(robot)
        base = "/" + root.strip("/")
        robot_nodes = tuple(f"{base}/robot/{n}" for n in geometry.names)
        ghost_nodes = tuple(f"{base}/ghost/{n}" for n in geometry.names) if ghost else ()
    _, qs, qds = result_configurations(result, robot, fps)
    model = robot.model
    data = model.createData()
    gm = geometry.geometry_model
    gd = gm.createData()
    anim = Animation(default_framerate=fps)
    top = MeshcatPath(())
    for j, (q, qd) in enumerate(zip(qs, qds)):
        frame = AnimationFrameVisualizer(anim, top, j)
        for node, T in zip(robot_nodes, geometry_placements(model, data, gm, gd, q)):
            frame[node].set_transform(T)
        if ghost_nodes:
            for node, T in zip(ghost_nodes, geometry_placements(model, data, gm, gd, qd)):
                frame[node].set_transform(T)
    return anim


def show_result(result, robot, vis, fps: float = 30, *, ghost: bool = True, play: bool = True,
                repetitions: int = 1, aim_at_centre: bool = False, scene: RobotScene | None = None,
                max_faces: int | None = None) -> RobotScene:
    """Draw the robot in ``vis`` and send the run's animation (play/pause/scrub in the browser).

    The camera is framed on the whole motion (aimed at the origin, or at the
    motion's centre with ``aim_at_centre``: see :meth:`RobotScene.set_camera`);
    the first frame is displayed.

    Args:
        scene: A :class:`RobotScene` already in ``vis`` (e.g. the one a
            :class:`~afcontrol.viz.LiveViewer` used during the run) to reuse
            instead of sending the meshes again; ``ghost`` is then the scene's.
        max_faces: Triangles per mesh file of a new scene (``None``: all; see :class:`RobotScene`).

    Returns:
        The :class:`RobotScene`.
    """
    _, qs, qds = result_configurations(result, robot, fps)  # validate before drawing anything
    if scene is None:
        scene = RobotScene(robot, vis, ghost=ghost, max_faces=max_faces)
    ghost = scene.ghost
    step = max(1, len(qs) // 25)
    scene.frame_camera(*scene.bounding_spheres(list(qs[::step]) + list(qds[::step]) + [qs[-1]]),
                       aim_at_centre=aim_at_centre)
    scene.display(qs[0], qds[0] if ghost else None)
    vis.set_animation(animation_for(result, robot, fps, scene=scene), play=play, repetitions=repetitions)
    return scene


def export_html(result, robot, path, fps: float = 30, *, ghost: bool = True, play: bool = True,
                repetitions: int = 1, title: str | None = None,
                max_faces: int | None = EXPORT_MAX_FACES) -> tuple[Path, int]:
    """Write a self-contained HTML replay of the run (viewer, meshes and animation inlined).

    Meshcat's own scene handler builds the page in this process
    (:class:`~afcontrol.viz.offline.OfflineWindow`: the page a Meshcat server
    would build, without starting one). The file is written atomically: a
    temporary file in the same folder, then renamed, so a failure never leaves
    a half-written file.

    Args:
        result, robot, fps, ghost, play, repetitions: As in :func:`show_result`.
        path: Output file (``.html``); its folder must exist.
        title: Page title (default: robot and controller names).
        max_faces: Triangles per mesh file in the page (default
            :data:`~afcontrol.viz.scene.EXPORT_MAX_FACES`; ``None``: full meshes).

    Returns:
        ``(path, size in bytes)``.
    """
    from afcontrol.viz.offline import offline_visualizer

    path = Path(path)
    if not path.parent.is_dir():
        raise VisualizationError(f"cannot write {str(path)!r}: folder {str(path.parent)!r} does not exist")
    result_configurations(result, robot, fps)  # fail before drawing anything
    vis = offline_visualizer()
    scene = show_result(result, robot, vis, fps, ghost=ghost, play=play, repetitions=repetitions,
                        aim_at_centre=True, max_faces=max_faces)
    page = vis.static_html()
    if title is None:
        controller = (result.metadata or {}).get("controller", {}).get("name")
        title = f"afcontrol: {robot.name}" + (f", {controller}" if controller else "")
    page = page.replace("<title>MeshCat</title>", f"<title>{_html.escape(title)}</title>", 1)
    page = _aim_orbit_controls(page, scene.camera_target)
    from afcontrol.output import write_bytes_atomic

    return write_bytes_atomic(path, page.encode("utf-8"))


def _aim_orbit_controls(page: str, target) -> str:
    """Make the page's orbit controls aim at ``target`` (world, z up) instead of the origin.

    The static page defines ``var viewer = new MeshCat.Viewer(...)``; three.js
    is y up there: world (x, y, z) is (x, z, −y).
    """
    x, y, z = (float(v) for v in target)
    script = (f"<script>if (window.viewer && viewer.controls) {{ viewer.controls.target.set({x!r}, {z!r}, {-y!r}); "
              f"viewer.controls.update(); viewer.set_dirty(); }}</script>")
    marker = '<script id="embedded-json"></script>'
    if marker not in page:
        log.warning("unexpected Meshcat page layout: the exported page's camera aims at the origin")
        return page
    return page.replace(marker, script + "\n" + marker, 1)
