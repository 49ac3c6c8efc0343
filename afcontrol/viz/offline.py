"""A Meshcat visualizer with no server: meshcat's own scene handler, run in this process.

:func:`afcontrol.viz.export_html` only needs the page Meshcat's server builds
from the commands it received (``Visualizer.static_html()``). Starting a
server for that (a child process, sockets, about a second) is not needed:
:class:`OfflineWindow` hands each command to meshcat's own handler,
``ZMQWebSocketBridge.handle_zmq``, called in this process on a scene tree
of its own, and returns the reply that handler would have sent over ZMQ. The
page is therefore the one the server builds, byte for byte; nothing listens
on any port and nothing is forwarded (no browser can connect).
"""

from __future__ import annotations

import umsgpack
from meshcat.servers.tree import SceneTree
from meshcat.servers.zmqserver import ZMQWebSocketBridge

from afcontrol.errors import VisualizationError


class _Reply:
    """Stands for the bridge's ZMQ socket: keeps the handler's last answer."""

    def __init__(self):
        self.data: bytes | None = None

    def send(self, data: bytes) -> None:
        self.data = data


class OfflineWindow:
    """A ``meshcat.Visualizer`` window (``send``, ``get_scene``) backed by meshcat's scene handler in-process.

    Attributes:
        tree: The scene tree (meshcat's ``SceneTree``), as the server would hold it.
        web_url: None: there is no server to open.
    """

    web_url = None

    def __init__(self):
        self.tree = SceneTree()
        self.websocket_pool: set = set()  # no browser: commands are kept in the tree, forwarded to nobody
        self.zmq_socket = _Reply()

    def forward_to_websockets(self, frames) -> None:  # called by meshcat's handler; nobody is connected
        pass

    def _request(self, frames: list[bytes]) -> bytes:
        self.zmq_socket.data = None
        ZMQWebSocketBridge.handle_zmq(self, frames)
        reply = self.zmq_socket.data
        if reply is None or reply.startswith(b"error"):
            raise VisualizationError(f"meshcat's scene handler refused {frames[0].decode()!r}: {reply!r}")
        return reply

    def send(self, command) -> None:
        """Apply one drawing command (``SetObject``, ``SetTransform``, ``Delete``, ...) to the tree."""
        data = command.lower()
        self._request([data["type"].encode("utf-8"), data["path"].encode("utf-8"), umsgpack.packb(data)])

    def get_scene(self) -> str:
        """The standalone HTML page of the scene (Meshcat's viewer with every command inlined)."""
        return self._request([b"get_scene"]).decode("utf-8")

    def get_image(self):
        raise VisualizationError("an offline Meshcat window has no browser to take an image from")


def offline_visualizer():
    """A ``meshcat.Visualizer`` on a fresh :class:`OfflineWindow` (for :meth:`static_html` pages)."""
    import meshcat

    return meshcat.Visualizer(window=OfflineWindow())
