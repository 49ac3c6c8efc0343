"""Meshcat viewer for afcontrol runs (optional: ``pip install afcontrol[viz]``).

Nothing in the core imports this package, and this package imports meshcat
(and ``pinocchio.visualize``) only inside functions and constructors.

* :class:`LoopbackServer`: a Meshcat server on 127.0.0.1 only, in a child process.
* :class:`RobotScene`: the robot and a translucent reference "ghost" in a viewer.
* :func:`animation_for`, :func:`show_result`, :func:`export_html`: replay a run.
* :class:`LiveViewer`: a simulator callback that shows the run while it is computed.
* :func:`view_result`: export and/or serve a run (for the command line).

Viewing on a remote machine, safely: the server never listens on the
network. Forward its port over SSH from your own machine::

    ssh -L 7000:127.0.0.1:7000 user@remote-host

then open http://127.0.0.1:7000/static/ in your local browser (use the port
the server printed). Or export an HTML file and copy it.
"""

from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load lazily (below)
    from afcontrol.viz.live import LiveViewer
    from afcontrol.viz.replay import animation_for, export_html, frame_indices, show_result
    from afcontrol.viz.scene import RobotScene, missing_meshes_message, scene_geometry
    from afcontrol.viz.server import LoopbackServer, connect, listening_sockets
    from afcontrol.viz.view import ViewResult, view_result

_EXPORTS = {
    "LiveViewer": "live",
    "animation_for": "replay", "export_html": "replay", "frame_indices": "replay", "show_result": "replay",
    "RobotScene": "scene", "missing_meshes_message": "scene", "scene_geometry": "scene",
    "LoopbackServer": "server", "connect": "server", "listening_sockets": "server",
    "ViewResult": "view", "view_result": "view",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):  # PEP 562: submodules load on first use (``python -m afcontrol.viz.server`` stays clean)
    if name in _EXPORTS:
        value = getattr(import_module(f"afcontrol.viz.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'afcontrol.viz' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
