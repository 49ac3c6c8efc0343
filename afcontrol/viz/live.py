"""Watch a simulation while it runs.

:class:`LiveViewer` is a simulator callback::

    from afcontrol.viz import LoopbackServer, LiveViewer
    with LoopbackServer() as server:
        print(server.web_url)                      # open it in a browser
        viewer = LiveViewer(robot, server.visualizer(), rate=30)
        result = simulate(robot, plant, controller, trajectory, timing,
                          callback=viewer, callback_every=10)

It sends a frame (robot at q, ghost at q_d) at most ``rate`` times per second
of wall time and drops the calls that come too early; it never sleeps, so
the simulation runs at its own speed. If the viewer stops answering (every
request has a time limit), live display is switched off with one warning and
the simulation goes on.

Viewing remotely: see :mod:`afcontrol.viz.server` (``ssh -L 7000:127.0.0.1:7000
host``, then open http://127.0.0.1:7000/static/ locally).
"""

from __future__ import annotations

import logging
import time

import numpy as np

from afcontrol.errors import VisualizationError
from afcontrol.viz.scene import RobotScene

log = logging.getLogger("afcontrol.viz")


class LiveViewer:
    """Simulator callback ``viewer(t, q_config, q_d_config)`` that shows the robot and its reference.

    Args:
        robot: The nominal :class:`~afcontrol.model.RobotModel`.
        vis: A ``meshcat.Visualizer``.
        rate: Maximum frames per second (wall time), > 0.
        ghost: Show the reference ghost.
        scene: An existing :class:`RobotScene` to drive (default: a new one in ``vis``).
        clock: Wall clock in seconds (for tests).

    Attributes:
        frames_sent, frames_skipped: Counters.
        last_t, last_q: Time and configuration (a copy) of the last frame sent.
        enabled: False once the viewer failed to answer.
    """

    def __init__(self, robot, vis, rate: float = 30, *, ghost: bool = True, scene: RobotScene | None = None,
                 clock=time.monotonic):
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not rate > 0:
            raise VisualizationError(f"rate must be a positive number of frames per second, got {rate!r}")
        self.scene = scene if scene is not None else RobotScene(robot, vis, ghost=ghost)
        self.period = 1.0 / float(rate)
        self.clock = clock
        self.frames_sent = 0
        self.frames_skipped = 0
        self.enabled = True
        self.last_t = None
        self.last_q = None
        self._next = float("-inf")

    def __call__(self, t, q_config, q_d_config=None) -> None:
        """Show configuration ``q_config`` (nq,) and reference ``q_d_config`` (nq,), unless too early."""
        if not self.enabled:
            return
        now = self.clock()
        if now < self._next:
            self.frames_skipped += 1
            return
        self._next = now + self.period
        try:
            self.scene.display(q_config, q_d_config)
        except VisualizationError as exc:
            self.enabled = False
            log.warning("live view stopped at t = %.3f s: %s", float(t), exc)
            return
        self.frames_sent += 1
        self.last_t = float(t)
        self.last_q = np.array(q_config, dtype=float)

    def __repr__(self) -> str:
        return (f"LiveViewer({self.scene.robot.name!r}, rate={1.0 / self.period:g}/s, sent={self.frames_sent}, "
                f"skipped={self.frames_skipped}{'' if self.enabled else ', disabled'})")
