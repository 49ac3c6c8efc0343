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

from afcontrol.viz.live import LiveViewer
from afcontrol.viz.replay import animation_for, export_html, frame_indices, show_result
from afcontrol.viz.scene import RobotScene, missing_meshes_message, scene_geometry
from afcontrol.viz.server import LoopbackServer, connect, listening_sockets
from afcontrol.viz.view import ViewResult, view_result

__all__ = ["LiveViewer", "LoopbackServer", "RobotScene", "ViewResult", "animation_for", "connect", "export_html",
           "frame_indices", "listening_sockets", "missing_meshes_message", "scene_geometry", "show_result",
           "view_result"]
