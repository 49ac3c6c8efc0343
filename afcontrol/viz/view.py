"""One call for the command line: export a run to HTML and/or serve it in a browser.

``view_result(result, robot, html="run.html", open_server=True)`` writes the
HTML file, starts a loopback-only Meshcat server, shows the replay, prints
the URL and blocks until Ctrl-C (then stops the server).

Viewing remotely: the server listens on 127.0.0.1 only. From your own
machine run ``ssh -L 7000:127.0.0.1:7000 user@remote-host`` (use the port
printed), then open http://127.0.0.1:7000/static/ locally. Never expose the
server on the network.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import NamedTuple

from afcontrol.errors import VisualizationError


class ViewResult(NamedTuple):
    """What :func:`view_result` did.

    Attributes:
        html: Path of the HTML file written, or ``None``.
        html_bytes: Its size in bytes, or ``None``.
        web_url: URL of the server that was started, or ``None``.
        server: The running :class:`~afcontrol.viz.server.LoopbackServer` when
            ``block=False`` (the caller stops it), else ``None``.
    """

    html: Path | None
    html_bytes: int | None
    web_url: str | None
    server: object | None


def view_result(result, robot, html=None, open_server: bool = True, fps: float = 30, *, port: int | None = None,
                ghost: bool = True, block: bool = True, out=print) -> ViewResult:
    """Export and/or serve the replay of a run.

    Args:
        result: A :class:`~afcontrol.simulation.Result`.
        robot: The :class:`~afcontrol.model.RobotModel` it was computed on.
        html: Write a self-contained HTML replay here (``None``: do not).
        open_server: Start a Meshcat server on 127.0.0.1 and show the replay in it.
        fps: Animation frames per second.
        port: Web port of the server (default: first free from 7000).
        ghost: Show the reference ghost.
        block: With a server, wait for Ctrl-C and then stop it; with
            ``block=False`` return at once with the server running.
        out: Where messages go (a ``print``-like function).

    Raises:
        VisualizationError: nothing to do, the server failed, or the result does not fit the robot.
    """
    from afcontrol.viz.replay import export_html, result_configurations, show_result
    from afcontrol.viz.server import LoopbackServer

    if html is None and not open_server:
        raise VisualizationError("nothing to do: give an HTML file, or open_server=True")
    result_configurations(result, robot, fps)
    html_path = size = None
    if html is not None:
        html_path, size = export_html(result, robot, html, fps, ghost=ghost)
        out(f"wrote {html_path} ({size / 1e6:.1f} MB)")
    if not open_server:
        return ViewResult(html_path, size, None, None)
    server = LoopbackServer(port=port).start()
    try:
        show_result(result, robot, server.visualizer(), fps, ghost=ghost)
        p = server.web_url.rsplit(":", 1)[1].split("/")[0]
        out(f"Meshcat viewer: {server.web_url}  (listening on 127.0.0.1 only)")
        out(f"On a remote machine: run `ssh -L {p}:127.0.0.1:{p} <this host>` locally, then open {server.web_url}")
        if not block:
            return ViewResult(html_path, size, server.web_url, server)
        out("Press Ctrl-C to stop the server.")
        try:
            while server.running:
                time.sleep(0.25)
            out("the Meshcat server exited")
        except KeyboardInterrupt:
            out("stopping the Meshcat server")
        url = server.web_url
    except BaseException:
        server.stop()
        raise
    server.stop()
    return ViewResult(html_path, size, url, None)
