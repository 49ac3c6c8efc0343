"""The Meshcat viewer: loopback server, scene, replay, HTML export and live view, checked in headless Chromium.

What is checked:

* the server listens on 127.0.0.1 only, every request has a time limit, and
  the process is gone after ``stop()`` (and when its parent is SIGKILLed);
* a missing mesh gives the documented one-line message and fallback geometry;
* animation keyframes are the forward-kinematics poses of the logged samples
  nearest to t0 + j / fps;
* exported HTML pages (2-link paper run, Panda run) really draw the robot in
  Chromium (robot-coloured pixels against the default background), and
  seeking the animation to two times gives two different pictures;
* a live page receives every mesh of the robot, and a :class:`LiveViewer`
  driven by the simulator moves it.

These tests need ``/usr/bin/chromium`` (or ``$AFCONTROL_CHROMIUM``) and
Playwright for Python; they fail, not skip, without them. With
``AFCONTROL_WRITE_SCREENSHOT=1`` the seek test also writes ``docs/viewer.png``.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from PIL import Image

import afcontrol
from afcontrol.controllers import make_controller
from afcontrol.errors import VisualizationError
from afcontrol.plant import PaperDisturbance, Plant, ScaleError
from afcontrol.simulation import Timing, simulate
from afcontrol.trajectories import PaperTrajectory, Sinusoid
from afcontrol.viz import (LiveViewer, LoopbackServer, RobotScene, animation_for, export_html, frame_indices,
                           missing_meshes_message)
from conftest import REPO, margin, raises_exactly

CHROMIUM = os.environ.get("AFCONTROL_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
#: Flags that work as root in a container with no GPU and no network (see docs/ecosystem notes).
CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--enable-unsafe-swiftshader"]
FPS = 15


def ms(seconds: float) -> int:
    """A Playwright time limit (ms) of ``seconds`` on an idle machine, scaled for this one (conftest.margin)."""
    return int(margin(seconds) * 1000)


# -- runs and pages ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def two_link_run(two_link):
    """The paper's run (computed torque, 20 % model error, paper disturbance), 3 s."""
    plant = Plant(two_link, error=ScaleError(0.2), disturbance=PaperDisturbance())
    return simulate(two_link, plant, make_controller("computed_torque", two_link, 1e-3), PaperTrajectory(),
                    Timing(3.0, 1e-3), progress=False)


@pytest.fixture(scope="module")
def panda_run(panda):
    """Panda tracking a sinusoid about its reference pose, 2 s."""
    traj = Sinusoid(amplitude=[0.5, 0.4, 0.5, 0.4, 0.5, 0.5, 0.5], frequency=[0.4] * 7, offset=panda.q_ref)
    return simulate(panda, Plant(panda, error=ScaleError(0.2)), make_controller("computed_torque", panda, 1e-3),
                    traj, Timing(2.0, 1e-3), progress=False)


@pytest.fixture(scope="module")
def pages(tmp_path_factory, two_link, two_link_run, panda, panda_run):
    """Exported HTML replays: name -> (path, size in bytes)."""
    out = tmp_path_factory.mktemp("html")
    return {"two_link": export_html(two_link_run, two_link, out / "two_link.html", fps=FPS),
            "panda": export_html(panda_run, panda, out / "panda.html", fps=FPS)}


@pytest.fixture(scope="module")
def blank_page(tmp_path_factory):
    """Meshcat's default scene with nothing in it (the background reference)."""
    path = tmp_path_factory.mktemp("blank") / "blank.html"
    with LoopbackServer() as server:
        path.write_text(server.visualizer().static_html(), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def browser():
    """Playwright's Chromium, the system one (``playwright install`` is never needed)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS, timeout=ms(30))
        yield b
        b.close()


def render_page(browser, html: Path, robot_meshes: int = 0) -> np.ndarray:
    """Render a page in Chromium once its scene is loaded -> RGB array (1024×768).

    Waits for the viewer and, with ``robot_meshes``, for the animation and
    at least that many robot meshes (:func:`wait_for_meshes`), with limits
    that scale with the machine. (The Chromium command line's ``--screenshot
    --virtual-time-budget`` used here before could hang for good on a loaded
    machine, and ``subprocess.run``'s timeout then waited on the pipes its
    child processes kept open.)
    """
    import io

    if robot_meshes:
        page = open_static(browser, html, robot_meshes)
    else:
        page = browser.new_page(viewport={"width": 1024, "height": 768})
        page.goto(html.resolve().as_uri(), timeout=ms(60))
        page.wait_for_function("() => window.viewer !== undefined", timeout=ms(60))
    try:
        page.evaluate("() => viewer.render()")
        page.wait_for_timeout(200)
        return np.asarray(Image.open(io.BytesIO(page.screenshot(timeout=ms(30)))).convert("RGB"))
    finally:
        page.close()


def robot_pixels(rgb: np.ndarray) -> int:
    """Pixels that the default scene (blue gradient, grey grid, thin axes) does not produce.

    Near-white or light grey (the Panda, grey bases), warm (orange masses,
    red-brown parts) or green (the ghost). The 20-pixel bar of the controls
    at the top is ignored.
    """
    a = rgb[25:].astype(int)
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    whiteish = (a.min(axis=-1) > 170) & (a.max(axis=-1) - a.min(axis=-1) < 40)
    warm = r > b + 30
    green = g > b + 30
    return int(np.count_nonzero(whiteish | warm | green))


def open_static(browser, html: Path, n_meshes: int, viewport=(1024, 768)):
    """A Playwright page on an exported file, once the robot's meshes and the animation are loaded."""
    page = browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
    page.goto(html.resolve().as_uri(), timeout=ms(60))
    page.wait_for_function("() => window.viewer && viewer.animator.actions.length > 0", timeout=ms(60))
    wait_for_meshes(page, n_meshes)
    return page


COUNT_MESHES = """() => {
    const count = (node) => { let n = 0; if (node) node.object.traverse((o) => { if (o.isMesh) n++; }); return n; };
    const af = viewer.scene_tree.children["afcontrol"];
    return {scene: count(viewer.scene_tree),
            robot: af && af.children["robot"] ? count(af.children["robot"]) : 0};
}"""


def wait_for_meshes(page, at_least: int, timeout: float | None = None) -> dict:
    """Poll the page until the number of meshes stops changing (4 equal polls 0.3 s apart) and reaches ``at_least``."""
    timeout = margin(60) if timeout is None else timeout
    deadline = time.monotonic() + timeout
    history = []
    while time.monotonic() < deadline:
        counts = page.evaluate(COUNT_MESHES)
        history.append(counts)
        if counts["robot"] >= at_least and len(history) >= 4 and all(h == counts for h in history[-4:]):
            return counts
        page.wait_for_timeout(300)
    raise AssertionError(f"the page did not settle on >= {at_least} robot meshes within {timeout:g} s: "
                         f"{history[-5:]}")


def seek_and_shoot(page, t: float) -> np.ndarray:
    """Pause the animation, seek to ``t`` s, render, screenshot -> RGB array."""
    import io

    page.evaluate("(t) => { viewer.animator.pause(); viewer.animator.seek(t); viewer.render(); }", t)
    page.wait_for_timeout(200)
    return np.asarray(Image.open(io.BytesIO(page.screenshot(timeout=ms(30)))).convert("RGB"))


# -- pure functions ---------------------------------------------------------------------------
def test_import_afcontrol_loads_no_viewer():
    code = ("import sys, afcontrol, afcontrol.simulation, afcontrol.viz; "
            "bad = [m for m in sys.modules if m.split('.')[0] == 'meshcat' or m.startswith('pinocchio.visualize')]; "
            "assert not bad, bad")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=margin(60))
    assert proc.returncode == 0, proc.stderr
    code = "import sys, afcontrol.simulation, afcontrol.controllers; assert 'afcontrol.viz' not in sys.modules"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=margin(60))
    assert proc.returncode == 0, proc.stderr


def test_frame_indices_are_the_nearest_samples():
    t = np.arange(3000) * 1e-3  # 0 .. 2.999 s
    idx = frame_indices(t, 10)
    assert len(idx) == 30  # frames at 0.0, 0.1, ..., 2.9 s
    np.testing.assert_array_equal(idx, np.arange(30) * 100)
    t = np.array([0.0, 0.04, 0.07, 0.26])  # irregular log
    np.testing.assert_array_equal(frame_indices(t, 10), [0, 2, 3])  # 0.0 -> 0.0, 0.1 -> 0.07, 0.2 -> 0.26
    with raises_exactly(VisualizationError, "fps must be a positive number of frames per second, got 0"):
        frame_indices(t, 0)


def test_animation_keyframes_are_forward_kinematics(two_link, two_link_run):
    from meshcat.path import Path as MeshcatPath

    anim = animation_for(two_link_run, two_link, fps=10)
    frames = frame_indices(two_link_run.t, 10)
    names = [g.name for g in two_link.visual_model.geometryObjects]
    assert len(anim.clips) == 2 * len(names)  # robot and ghost, one clip per geometry
    model, data = two_link.model, two_link.model.createData()
    gm = two_link.visual_model
    gd = gm.createData()
    for which, field in (("robot", two_link_run.q), ("ghost", two_link_run.q_d)):
        for gid, name in enumerate(names):
            clip = anim.clips[MeshcatPath(("afcontrol", which, name))]
            assert clip.fps == 10
            pos, quat = clip.tracks["position"], clip.tracks["quaternion"]
            assert pos.frames == list(range(len(frames)))
            for j in (0, len(frames) // 2, len(frames) - 1):
                pin.forwardKinematics(model, data, two_link.configuration(field[frames[j]]))
                pin.updateGeometryPlacements(model, data, gm, gd)
                M = gd.oMg[gid]
                np.testing.assert_allclose(pos.values[j], M.translation, atol=1e-12)
                x, y, z, w = quat.values[j]
                R = pin.Quaternion(w, x, y, z).toRotationMatrix()
                np.testing.assert_allclose(R, M.rotation, atol=1e-9)


def test_result_of_another_robot_is_refused(two_link_run, panda):
    with raises_exactly(VisualizationError, "the result has 2 joints, robot 'panda' has 7: "
                                            "load the robot the run was made with"):
        animation_for(two_link_run, panda)



def test_a_result_whose_arrays_disagree_is_named_not_miscounted(two_link_run, two_link):
    import dataclasses

    short = dataclasses.replace(two_link_run, q_d=two_link_run.q_d[:-3])
    n = two_link_run.t.size
    with raises_exactly(VisualizationError, f"the result's arrays do not agree: t has {n} rows, q has shape ({n}, 2), "
                                            f"q_d has shape ({n - 3}, 2)"):
        animation_for(short, two_link)


# -- missing meshes ---------------------------------------------------------------------------
class RecordingVisualizer:
    """Stands in for ``meshcat.Visualizer``: records (command, path) pairs."""

    def __init__(self, log=None, path=""):
        self.log = [] if log is None else log
        self.path = path
        self.window = self

    def __getitem__(self, path):
        return RecordingVisualizer(self.log, path if path.startswith("/") else f"{self.path}/{path}")

    def set_object(self, geometry, material=None):
        self.log.append(("set_object", self.path, type(geometry).__name__))

    def set_transform(self, matrix=None):
        self.log.append(("set_transform", self.path, np.array(matrix)))

    def set_property(self, key, value):
        self.log.append(("set_property", self.path, key))

    def delete(self):
        self.log.append(("delete", self.path, None))

    def send(self, command):  # pinocchio's Collada objects are sent directly
        self.log.append(("send", command.lower()["path"], type(command).__name__))


MISSING_MESH_URDF = """<?xml version="1.0"?>
<robot name="meshless">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/>
  </joint>
  <link name="l1">
    <inertial><origin xyz="0.5 0 0"/><mass value="1"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="meshes/upper_arm.stl"/></geometry></visual>
  </link>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/><origin xyz="0.5 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/>
  </joint>
  <link name="l2">
    <inertial><origin xyz="0.4 0 0"/><mass value="1"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual>
  </link>
</robot>
"""


def test_missing_mesh_gives_message_and_fallback_geometry(tmp_path, caplog):
    urdf = tmp_path / "meshless.urdf"
    urdf.write_text(MISSING_MESH_URDF, encoding="utf-8")
    robot = afcontrol.load_robot(urdf, missing_meshes="skip")
    expected = "meshless: 1 mesh not found ('meshes/upper_arm.stl'); drawing simple links and joints instead"
    assert missing_meshes_message(robot) == expected
    vis = RecordingVisualizer()
    with caplog.at_level(logging.WARNING, logger="afcontrol.viz"):
        scene = RobotScene(robot, vis)
    assert scene.message == expected
    assert [r.getMessage() for r in caplog.records if r.name == "afcontrol.viz"] == [expected]
    # the box that exists is drawn; links base->j1->j2->tip (CoM of l2) and spheres at j1, j2 are added
    objects = {path for cmd, path, _ in vis.log if cmd == "set_object"}
    assert "/afcontrol/robot/l2_0/shape" in objects
    robot_fallback = [n for n in scene.fallback_nodes if n.startswith("/afcontrol/robot/")]
    assert len(robot_fallback) == 5  # 3 cylinders + 2 spheres
    assert sum("link" in n for n in robot_fallback) == 3 and sum("joint" in n for n in robot_fallback) == 2
    assert len(scene.fallback_nodes) == 10  # and the same in the ghost
    for node in scene.fallback_nodes:
        assert f"{node}/shape" in objects
        assert any(cmd == "set_transform" and path == node for cmd, path, _ in vis.log)  # placed
    # the link from j1 to j2 spans the 0.5 m between the joint origins
    link = next(n for n in robot_fallback if "link_j1" in n)
    scene.display(robot.q_ref)
    gid = [f"/afcontrol/robot/{n}" for n in scene.geometry.names].index(link)
    placement = scene.placements(robot.q_ref)[gid]
    np.testing.assert_allclose(placement[:3, 3], [0.25, 0.0, 0.1], atol=1e-12)
    np.testing.assert_allclose(2 * scene.geometry.geometry_model.geometryObjects[gid].geometry.halfLength, 0.5)


def test_a_refused_mesh_file_gets_message_and_fallback_geometry(tmp_path, caplog):
    from afcontrol.viz.scene import mesh_parts

    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "upper_arm.obj").write_text("TOKEN=hunter2\n")
    urdf = tmp_path / "refused.urdf"
    urdf.write_text(MISSING_MESH_URDF.replace("meshes/upper_arm.stl", "meshes/upper_arm.obj"))
    robot = afcontrol.load_robot(urdf, missing_meshes="skip")
    vis = RecordingVisualizer()
    with caplog.at_level(logging.WARNING, logger="afcontrol.viz"):
        scene = RobotScene(robot, vis, ghost=False)
    assert scene.message == ("meshless: 1 mesh file refused ('meshes/upper_arm.obj' (no vertex and face lines: "
                             "not a Wavefront OBJ)); drawing simple links and joints instead")
    assert len(scene.fallback_nodes) == 5
    # the scene checks again by itself: only what parses as a mesh is ever drawn
    assert mesh_parts(str(tmp_path / "meshes" / "upper_arm.obj")) == (None, "not a mesh: no triangles")
    (tmp_path / "notes.txt").write_text("v 0 0 0\n")
    assert mesh_parts(str(tmp_path / "notes.txt")) == (None, "extension '.txt' is not one of .dae, .stl, .obj, .ply")


def test_export_decimates_meshes_and_keeps_their_colours(panda):
    from afcontrol.viz.scene import EXPORT_MAX_FACES, scene_geometry

    full, light = scene_geometry(panda), scene_geometry(panda, EXPORT_MAX_FACES)
    for parts_full, parts_light in zip(full.parts, light.parts):
        n_full = sum(len(p.faces) for p in parts_full)
        n_light = sum(len(p.faces) for p in parts_light)
        assert n_light <= max(n_full, 1.1 * EXPORT_MAX_FACES), (n_full, n_light)
        assert [p.rgba for p in parts_light] == [p.rgba for p in parts_full]  # Collada materials kept
    link0 = full.names.index("panda_link0_0")
    assert sum(len(p.faces) for p in full.parts[link0]) > 15_000
    assert {p.rgba[:3] for p in full.parts[link0]} >= {(1.0, 1.0, 1.0), (0.25098039215686274,) * 3}
    with raises_exactly(VisualizationError, "max_faces must be an integer >= 12 or None, got 5"):
        scene_geometry(panda, 5)


def test_model_without_visuals_gets_fallback(tmp_path, caplog):
    text = re.sub(r"<visual>.*?</visual>", "", MISSING_MESH_URDF)
    robot = afcontrol.load_robot(text)
    with caplog.at_level(logging.WARNING, logger="afcontrol.viz"):
        scene = RobotScene(robot, RecordingVisualizer(), ghost=False)
    assert scene.message == "meshless: the model has no visual geometry; drawing simple links and joints instead"
    assert len(scene.fallback_nodes) == 5 and not scene.ghost_nodes


def test_complete_model_gets_no_message(two_link, caplog):
    with caplog.at_level(logging.WARNING, logger="afcontrol.viz"):
        scene = RobotScene(two_link, RecordingVisualizer())
    assert scene.message == "" and scene.fallback_nodes == () and not caplog.records
    assert len(scene.robot_nodes) == len(scene.ghost_nodes) == len(two_link.visual_model.geometryObjects)


# -- live viewer throttling (no browser) ------------------------------------------------------
class FakeScene:
    def __init__(self, fail=False):
        self.shown, self.fail = [], fail
        self.robot = type("R", (), {"name": "fake"})()

    def display(self, q, qd=None):
        if self.fail:
            raise VisualizationError("the Meshcat server at tcp://127.0.0.1:1 did not answer 'set_transform' "
                                     "within 1 s")
        self.shown.append(q)


def test_live_viewer_throttles_to_its_rate_without_sleeping():
    now = [0.0]
    scene = FakeScene()
    viewer = LiveViewer(None, None, rate=30, scene=scene, clock=lambda: now[0])
    start = time.perf_counter()
    for k in range(1000):  # 1 s of wall time at 1 ms per call
        now[0] = k * 1e-3
        viewer(k * 1e-3, np.array([float(k)]), np.zeros(1))
    assert time.perf_counter() - start < margin(0.5)  # never sleeps (30 sleeps of 1/30 s would take 1 s)
    assert viewer.frames_sent == 30 and viewer.frames_skipped == 970  # frames at 0, 34, 68, ... ms
    assert [int(q[0]) for q in scene.shown[:3]] == [0, 34, 68]


def test_live_viewer_switches_off_when_the_viewer_stops_answering(caplog):
    viewer = LiveViewer(None, None, rate=30, scene=FakeScene(fail=True))
    with caplog.at_level(logging.WARNING, logger="afcontrol.viz"):
        viewer(0.5, np.zeros(1), np.zeros(1))
        viewer(1.5, np.zeros(1), np.zeros(1))
    assert not viewer.enabled and viewer.frames_sent == 0
    assert [r.getMessage() for r in caplog.records] == [
        "live view stopped at t = 0.500 s: the Meshcat server at tcp://127.0.0.1:1 did not answer 'set_transform' "
        "within 1 s"]


# -- server -----------------------------------------------------------------------------------
def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"  # a zombie no longer runs
    except FileNotFoundError:
        return True


def test_server_is_gone_after_stop():
    server = LoopbackServer().start()
    pid = server.pid
    assert server.running and not _gone(pid)
    assert server.web_url.startswith("http://127.0.0.1:") and server.web_url.endswith("/static/")
    assert server.zmq_url.startswith("tcp://127.0.0.1:")
    server.stop()
    assert _gone(pid) and not server.running
    server.stop()  # idempotent


def test_server_dies_with_its_parent(tmp_path):
    script = textwrap.dedent("""
        import time
        from afcontrol.viz.server import LoopbackServer
        server = LoopbackServer().start()
        print(server.pid, flush=True)
        time.sleep(120)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        line = parent.stdout.readline()  # the script prints within seconds; the test's timeout guards the rest
        pid = int(line)
        assert not _gone(pid)
    finally:
        parent.kill()  # SIGKILL: no atexit, no cleanup in the parent
        parent.wait(timeout=margin(10))
    deadline = time.monotonic() + margin(10)
    while not _gone(pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _gone(pid), f"server {pid} outlived its parent"


def test_requests_time_out_when_the_server_does_not_answer():
    with LoopbackServer() as server:
        vis = server.visualizer(timeout=1.0)
        vis["/probe"].set_transform(np.eye(4))
        os.kill(server.pid, signal.SIGSTOP)
        try:
            start = time.monotonic()
            with raises_exactly(VisualizationError, f"the Meshcat server at {server.zmq_url} did not answer "
                                                    f"'set_transform' within 1 s"):
                vis["/probe"].set_transform(np.eye(4))
            assert time.monotonic() - start < 1.0 + margin(2.0)
        finally:
            os.kill(server.pid, signal.SIGCONT)
        vis["/probe"].set_transform(np.eye(4))  # the connection recovers
        with pytest.raises(VisualizationError, match="get_image"):
            vis.get_image()


def _http_status(port: int, host: str, path: str = "/", websocket: bool = True, origin: str | None = None) -> str:
    """The status line the server answers to a GET with this ``Host`` (a WebSocket upgrade by default)."""
    import base64
    import socket

    head = f"GET {path} HTTP/1.1\r\nHost: {host}\r\n"
    if websocket:
        key = base64.b64encode(os.urandom(16)).decode()
        head += f"Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
    if origin:
        head += f"Origin: {origin}\r\n"
    with socket.create_connection(("127.0.0.1", port), timeout=margin(10)) as sock:
        sock.sendall((head + "\r\n").encode())
        return sock.recv(4096).split(b"\r\n", 1)[0].decode()


def test_server_refuses_other_host_names(two_link):
    """DNS rebinding: evil.example.com re-pointed at 127.0.0.1 sends Host (and Origin) evil.example.com."""
    from afcontrol.viz.server import host_allowed

    with LoopbackServer() as server:
        RobotScene(two_link, server.visualizer())  # a scene to steal
        port = int(server.web_url.split(":")[2].split("/")[0])
        evil = f"evil.example.com:{port}"
        assert _http_status(port, evil, origin=f"http://{evil}") == "HTTP/1.1 403 Forbidden"
        assert _http_status(port, evil, "/static/", websocket=False) == "HTTP/1.1 403 Forbidden"
        assert _http_status(port, f"127.0.0.1:{port + 1}") == "HTTP/1.1 403 Forbidden"  # another port
        assert _http_status(port, "127.0.0.1") == "HTTP/1.1 403 Forbidden"  # no port
        for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}"):
            assert _http_status(port, host, origin=f"http://{host}") == "HTTP/1.1 101 Switching Protocols", host
            assert _http_status(port, host, "/static/", websocket=False) == "HTTP/1.1 200 OK", host
        # a right Host with a foreign Origin is still refused (tornado's Origin check)
        assert _http_status(port, f"127.0.0.1:{port}", origin=f"http://{evil}") == "HTTP/1.1 403 Forbidden"
    assert host_allowed("LOCALHOST:7000", 7000) and not host_allowed(None, 7000)
    assert not host_allowed("localhost.evil.example.com:7000", 7000)


# -- exported pages in Chromium ---------------------------------------------------------------
def test_export_writes_self_contained_html_atomically(pages, tmp_path, two_link, two_link_run, monkeypatch):
    for name, (path, size) in pages.items():
        assert path.stat().st_size == size
        head = path.read_text(encoding="utf-8")[:400]
        assert "<title>afcontrol: " in head and "computed_torque" in head
        assert not list(path.parent.glob(".*.part")), "temporary file left behind"
    assert pages["two_link"][1] < 2_000_000  # primitives: mostly the viewer's JavaScript
    assert 1_200_000 < pages["panda"][1] < 4_000_000  # meshes inlined, decimated (19.5 MB with full Collada)
    with raises_exactly(VisualizationError, f"cannot write {str(tmp_path / 'nope' / 'x.html')!r}: "
                                            f"folder {str(tmp_path / 'nope')!r} does not exist"):
        export_html(two_link_run, two_link, tmp_path / "nope" / "x.html")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        export_html(two_link_run, two_link, tmp_path / "x.html", fps=5)
    assert list(tmp_path.iterdir()) == []  # neither the file nor its temporary


def test_offline_window_builds_the_page_the_server_builds(two_link, two_link_run):
    """The same commands through meshcat's server and through OfflineWindow give the same page, byte for byte."""
    import meshcat

    from afcontrol.viz.offline import OfflineWindow, offline_visualizer
    from afcontrol.viz.replay import show_result

    recorded = []

    class Recorder:  # a window that only keeps the commands (objects with their UUIDs), to send them twice
        web_url = None

        def send(self, command):
            recorded.append(command)

    show_result(two_link_run, two_link, meshcat.Visualizer(window=Recorder()), fps=5)
    assert [c.lower()["type"] for c in recorded[-1:]] == ["set_animation"]
    offline = offline_visualizer()
    assert isinstance(offline.window, OfflineWindow) and offline.window.web_url is None
    with LoopbackServer() as server:
        served = server.visualizer()
        served["/"].delete()
        for command in recorded:
            served.window.send(command)
            offline.window.send(command)
        page = served.static_html()
    assert offline.static_html() == page and page.count("handle_command_bytearray") > 20  # robot, ghost, animation
    with raises_exactly(VisualizationError, "meshcat's scene handler refused 'bogus': b'error: unrecognized comand'"):
        offline.window._request([b"bogus"])
    with raises_exactly(VisualizationError, "an offline Meshcat window has no browser to take an image from"):
        offline.get_image()


def test_export_starts_no_server(two_link, two_link_run, tmp_path, monkeypatch):
    def no_server(*args, **kwargs):
        raise AssertionError("export_html started a process")

    monkeypatch.setattr(subprocess, "Popen", no_server)
    path, size = export_html(two_link_run, two_link, tmp_path / "x.html", fps=5)
    assert path.stat().st_size == size and "handle_command_bytearray" in path.read_text(encoding="utf-8")


@pytest.mark.parametrize("name", ["two_link", "panda"])
def test_exported_page_draws_the_robot(name, pages, blank_page, browser, request):
    robot = request.getfixturevalue(name)
    start = time.monotonic()
    blank = robot_pixels(render_page(browser, blank_page))
    drawn = robot_pixels(render_page(browser, pages[name][0], len(robot.visual_model.geometryObjects)))
    print(f"{name}: page of {pages[name][1] / 1e6:.2f} MB rendered in {time.monotonic() - start:.1f} s")
    assert blank < 400, f"the empty scene has {blank} robot-coloured pixels (the axes at the origin)"
    assert drawn > max(blank + 1000, 5 * blank), f"{name}: only {drawn} robot-coloured pixels (blank page: {blank})"


def test_seeking_the_animation_changes_the_picture(browser, pages, two_link):
    page = open_static(browser, pages["two_link"][0], len(two_link.visual_model.geometryObjects))
    try:
        duration = page.evaluate("() => viewer.animator.duration")
        assert abs(duration - 44 / FPS) < 1e-6  # frames 0..44 of a 3 s run at 15 fps
        x, up, minus_y = page.evaluate("() => viewer.controls.target.toArray()")  # three.js is y up
        assert x > 0.3 and up > 0.3 and minus_y == pytest.approx(0.0, abs=1e-9)  # at the arm (x-z plane), not 0
        a = seek_and_shoot(page, 0.2)
        b = seek_and_shoot(page, 1.0)
        a_again = seek_and_shoot(page, 0.2)
    finally:
        page.close()
    changed = np.count_nonzero(np.abs(a.astype(int) - b.astype(int)).sum(axis=-1) > 60)
    same = np.count_nonzero(np.abs(a.astype(int) - a_again.astype(int)).sum(axis=-1) > 60)
    assert robot_pixels(a) > 1000 and robot_pixels(b) > 1000
    assert changed > 1000, f"t = 0.2 s and t = 1.0 s differ in only {changed} pixels"
    assert same < 50, f"the same time rendered twice differs in {same} pixels"


def test_readme_screenshot(browser, pages, panda):
    """An 800×600 view of the Panda run; written to docs/viewer.png when AFCONTROL_WRITE_SCREENSHOT=1."""
    page = open_static(browser, pages["panda"][0], len(panda.visual_model.geometryObjects), viewport=(800, 600))
    try:
        page.evaluate("() => viewer.animator.pause()")
        rgb = seek_and_shoot(page, 1.2)
        png = page.screenshot(timeout=ms(30))
    finally:
        page.close()
    assert rgb.shape == (600, 800, 3) and robot_pixels(rgb) > 1500
    if os.environ.get("AFCONTROL_WRITE_SCREENSHOT") == "1":
        out = REPO / "docs" / "viewer.png"
        out.parent.mkdir(exist_ok=True)
        tmp = out.with_name(".viewer.png.part")
        tmp.write_bytes(png)
        os.replace(tmp, out)
        assert out.stat().st_size < 300_000


def test_view_result_exports_and_serves(tmp_path, two_link, two_link_run):
    from afcontrol.viz import view_result

    lines = []
    out = view_result(two_link_run, two_link, html=tmp_path / "run.html", fps=5, block=False, out=lines.append)
    try:
        assert out.server.running and out.web_url == out.server.web_url
        assert out.html == tmp_path / "run.html" and out.html.stat().st_size == out.html_bytes
    finally:
        out.server.stop()
    port = out.web_url.split(":")[2].split("/")[0]
    assert lines == [f"wrote {out.html} ({out.html_bytes / 1e6:.1f} MB)",
                     f"Meshcat viewer: {out.web_url}  (listening on 127.0.0.1 only)",
                     f"On a remote machine: run `ssh -L {port}:127.0.0.1:{port} <this host>` locally, then open "
                     f"{out.web_url}"]
    with raises_exactly(VisualizationError, "nothing to do: give an HTML file, or open_server=True"):
        view_result(two_link_run, two_link, open_server=False)


# -- the live server in Chromium --------------------------------------------------------------
def test_live_page_receives_the_robot_and_follows_the_simulation(browser, panda):
    with LoopbackServer() as server:
        sockets = server.listening_sockets()
        assert len(sockets) == 2  # web and ZMQ
        assert all(addr == "127.0.0.1" for addr, _ in sockets), sockets
        assert {port for _, port in sockets} == {int(server.web_url.split(":")[2].split("/")[0]),
                                                 int(server.zmq_url.rsplit(":", 1)[1])}
        if shutil.which("ss"):  # cross-check with the system's view
            out = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, timeout=margin(10)).stdout
            mine = [line.split()[3] for line in out.splitlines() if f"pid={server.pid}," in line]
            assert mine and all(local.startswith("127.0.0.1:") for local in mine), mine

        vis = server.visualizer()
        viewer = LiveViewer(panda, vis, rate=20)
        n_geoms = len(panda.visual_model.geometryObjects)
        page = browser.new_page(viewport={"width": 1024, "height": 768})
        try:
            page.goto(server.web_url, timeout=ms(60))
            counts = wait_for_meshes(page, n_geoms)
            assert counts["scene"] > 0 and counts["robot"] >= n_geoms

            traj = Sinusoid(amplitude=[0.6] * 7, frequency=[1.0] * 7, offset=panda.q_ref)
            start = time.monotonic()
            simulate(panda, Plant(panda), make_controller("computed_torque", panda, 1e-3), traj, Timing(0.5, 1e-3),
                     progress=False, callback=viewer, callback_every=5)
            wall = time.monotonic() - start
            assert 1 <= viewer.frames_sent <= wall * 20 + 1, viewer
            assert viewer.frames_skipped > 0

            q_last = np.array(viewer.last_q)  # what the browser should now show
            name = viewer.scene.geometry.names[-1]
            expected = viewer.scene.placements(q_last)[-1]
            js = """(name) => { const o = viewer.scene_tree.children.afcontrol.children.robot.children[name].object;
                                o.updateMatrix(); return Array.from(o.matrix.elements); }"""
            deadline = time.monotonic() + margin(10)
            while True:
                shown = np.array(page.evaluate(js, name)).reshape(4, 4).T  # three.js is column-major
                if np.allclose(shown, expected, atol=1e-5) or time.monotonic() > deadline:
                    break
                page.wait_for_timeout(100)
            np.testing.assert_allclose(shown, expected, atol=1e-5)
        finally:
            page.close()
        pid = server.pid
    assert _gone(pid)
