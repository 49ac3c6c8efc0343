"""A Meshcat server that listens on the loopback interface only.

The stock ``meshcat-server`` (and ``meshcat.Visualizer()`` without a
``zmq_url``) binds its ZMQ port to 127.0.0.1 but its HTTP/WebSocket port to
**all interfaces**, and it has no option to change that. :class:`LoopbackServer`
runs a small subclass of ``meshcat.servers.zmqserver.ZMQWebSocketBridge`` in a
child process (``python -m afcontrol.viz.server``) whose web app and ZMQ socket
both listen on 127.0.0.1, so nobody else on the network can reach the viewer.
It also answers only requests whose ``Host`` header is ``127.0.0.1``,
``localhost`` or ``[::1]`` with its port (403 otherwise), so that a web page
that re-points its own domain at 127.0.0.1 (DNS rebinding) cannot open the
WebSocket and read the scene.

Viewing a run on a remote machine: do not open the server to the network.
Start it on the remote host (it prints ``http://127.0.0.1:7000/static/``; the
port is the first free one from 7000), forward the port over SSH from your
own machine::

    ssh -L 7000:127.0.0.1:7000 user@remote-host

and open http://127.0.0.1:7000/static/ in your local browser. (If the server
took another port, say 7001, forward that one: ``-L 7001:127.0.0.1:7001``.)
Alternatively export a self-contained HTML file (:func:`afcontrol.viz.export_html`)
and copy it over.

Every request we send to the server has a time limit (:class:`VisualizationError`
when it expires), so a missing browser or a dead server never hangs a run.
``Visualizer.get_image()`` is refused: it blocks until a browser answers.

Lifetime: :meth:`LoopbackServer.stop` terminates the child (SIGTERM, then
SIGKILL after a timeout); it is also called at interpreter exit and by the
context manager (so on Ctrl-C). The child runs in its own session (a Ctrl-C
in the terminal reaches only the parent, which then stops it cleanly) and
exits by itself within half a second if its parent disappears (even after a
SIGKILL), so it never outlives the process that started it.
"""

from __future__ import annotations

import argparse
import atexit
import os
import selectors
import signal
import subprocess
import sys
import tempfile
import time

from afcontrol.errors import VisualizationError

#: The only address the server listens on.
LOOPBACK = "127.0.0.1"
#: First web (HTTP/WebSocket) port tried; the next free one is used.
DEFAULT_WEB_PORT = 7000
#: First ZMQ port tried.
DEFAULT_ZMQ_PORT = 6000
#: Seconds to wait for the child to print its URLs.
START_TIMEOUT = 30.0
#: Seconds to wait for the child to exit after SIGTERM (then SIGKILL).
STOP_TIMEOUT = 5.0
#: Seconds allowed for one ZMQ request (``get_scene`` gets at least 60 s: it builds the whole page).
REQUEST_TIMEOUT = 10.0
#: How often (s) the child checks that its parent is still alive.
PARENT_POLL = 0.5
#: Host names the web server answers to (with its own port); any other ``Host`` header gets 403.
ALLOWED_HOSTS = ("127.0.0.1", "localhost", "[::1]")


class LoopbackServer:
    """A Meshcat server in a child process, listening on 127.0.0.1 only.

    Use as a context manager::

        with LoopbackServer() as server:
            vis = server.visualizer()
            ...
            print(server.web_url)   # http://127.0.0.1:7000/static/

    Args:
        port: Web port; default: the first free port from 7000.
        zmq_port: ZMQ port; default: the first free port from 6000.
        start_timeout: Seconds to wait for the server to come up.
        request_timeout: Default time limit (s) of each request made by
            :meth:`visualizer` clients.

    Attributes:
        web_url: ``http://127.0.0.1:PORT/static/`` (``None`` until started).
        zmq_url: ``tcp://127.0.0.1:PORT`` (``None`` until started).
        pid: Process id of the server (``None`` until started).
    """

    def __init__(self, port: int | None = None, zmq_port: int | None = None, *,
                 start_timeout: float = START_TIMEOUT, request_timeout: float = REQUEST_TIMEOUT):
        for name, value in (("port", port), ("zmq_port", zmq_port)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or not 0 < value < 65536):
                raise VisualizationError(f"{name} must be an integer in 1..65535, got {value!r}")
        self.port = port
        self.zmq_port = zmq_port
        self.start_timeout = float(start_timeout)
        self.request_timeout = float(request_timeout)
        self.web_url: str | None = None
        self.zmq_url: str | None = None
        self._proc: subprocess.Popen | None = None
        self._log_fd: int | None = None  # the child's stderr: an unlinked temporary file
        self._clients: list = []

    # -- lifetime ---------------------------------------------------------------------------
    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    @property
    def running(self) -> bool:
        """Whether the server process is alive."""
        return self._proc is not None and self._proc.poll() is None

    def start(self) -> LoopbackServer:
        """Start the child process and wait (at most ``start_timeout``) for its URLs."""
        if self.running:
            return self
        args = [sys.executable, "-u", "-m", "afcontrol.viz.server", "--parent-pid", str(os.getpid())]
        if self.port is not None:
            args += ["--port", str(self.port)]
        if self.zmq_port is not None:
            args += ["--zmq-port", str(self.zmq_port)]
        fd, log_path = tempfile.mkstemp(prefix="afcontrol-meshcat-", suffix=".log")
        os.unlink(log_path)  # nothing is left behind, whatever happens to either process
        self._log_fd = fd
        try:
            self._proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=fd,
                                          start_new_session=True, close_fds=True)
        except OSError as exc:
            self._close_log()
            raise VisualizationError(f"cannot start the Meshcat server ({' '.join(args)}): {exc}") from None
        atexit.register(self.stop)
        try:
            lines = self._read_urls()
        except BaseException:
            self.stop()
            raise
        self.zmq_url, self.web_url = lines["zmq_url"], lines["web_url"]
        return self

    def _read_urls(self) -> dict:
        assert self._proc is not None and self._proc.stdout is not None
        out = self._proc.stdout
        found: dict[str, str] = {}
        buf = b""
        deadline = time.monotonic() + self.start_timeout
        with selectors.DefaultSelector() as sel:
            sel.register(out, selectors.EVENT_READ)
            while len(found) < 2:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise VisualizationError(f"the Meshcat server did not start within {self.start_timeout:g} s"
                                             f"{self._log_tail()}")
                if not sel.select(timeout=min(left, 0.5)):
                    if self._proc.poll() is not None:
                        break
                    continue
                chunk = os.read(out.fileno(), 4096)
                if not chunk:
                    break
                buf += chunk
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    key, sep, value = line.decode("utf-8", "replace").strip().partition("=")
                    if sep and key in ("zmq_url", "web_url"):
                        found[key] = value
        out.close()
        if len(found) < 2:
            self._proc.wait(timeout=STOP_TIMEOUT)
            raise VisualizationError(f"the Meshcat server exited during start-up with code {self._proc.returncode}"
                                     f"{self._log_tail()}")
        return found

    def stop(self, timeout: float = STOP_TIMEOUT) -> None:
        """Terminate the server (SIGTERM; SIGKILL after ``timeout`` s) and wait for it. Idempotent."""
        atexit.unregister(self.stop)
        for client in self._clients:
            try:
                client.close()
            except Exception:  # noqa: BLE001 - best effort while shutting down
                pass
        self._clients.clear()
        proc, self._proc = self._proc, None
        if proc is not None:
            if proc.poll() is None:
                try:
                    proc.terminate()
                    proc.wait(timeout=timeout)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(timeout=timeout)
            if proc.stdout is not None and not proc.stdout.closed:
                proc.stdout.close()
        self._close_log()

    def __enter__(self) -> LoopbackServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def __del__(self):  # last resort; stop() is the normal path
        try:
            if self._proc is not None:
                self.stop(timeout=1.0)
        except Exception:  # noqa: BLE001
            pass

    def _close_log(self) -> None:
        if self._log_fd is not None:
            os.close(self._log_fd)
            self._log_fd = None

    def _log_tail(self) -> str:
        if self._log_fd is None:
            return ""
        try:
            size = os.fstat(self._log_fd).st_size
            tail = os.pread(self._log_fd, 2000, max(0, size - 2000)).decode("utf-8", "replace").strip()
        except OSError:
            return ""
        return f"; its output was:\n{tail}" if tail else ""

    # -- clients ----------------------------------------------------------------------------
    def visualizer(self, timeout: float | None = None):
        """A ``meshcat.Visualizer`` connected to this server whose every request has a time limit.

        Args:
            timeout: Seconds per request (default ``request_timeout``).

        Raises:
            VisualizationError: the server is not running.
        """
        if not self.running:
            raise VisualizationError("the Meshcat server is not running: call start() first (or use `with`)")
        vis = connect(self.zmq_url, self.web_url, timeout=self.request_timeout if timeout is None else timeout)
        self._clients.append(vis.window)
        return vis

    def listening_sockets(self) -> list[tuple[str, int]]:
        """``(address, port)`` of every listening TCP socket of the server process (Linux, from /proc)."""
        if self.pid is None:
            return []
        return listening_sockets(self.pid)

    def __repr__(self) -> str:
        state = f"running, pid {self.pid}, {self.web_url}" if self.running else "stopped"
        return f"LoopbackServer({state})"


def connect(zmq_url: str, web_url: str | None = None, timeout: float = REQUEST_TIMEOUT):
    """A ``meshcat.Visualizer`` talking to the server at ``zmq_url``, each request limited to ``timeout`` s.

    Raises:
        VisualizationError: ``zmq_url`` is not on 127.0.0.1 (or ``ipc://``), or
            the server does not answer.
    """
    if not (zmq_url.startswith(f"tcp://{LOOPBACK}:") or zmq_url.startswith("ipc://")):
        raise VisualizationError(f"expected a ZMQ url on the loopback interface (tcp://{LOOPBACK}:PORT), "
                                 f"got {zmq_url!r}")
    import meshcat

    window = _timed_window_class()(zmq_url, web_url, timeout)
    return meshcat.Visualizer(window=window)


_WINDOW_CLASS = None


def _timed_window_class():
    """``meshcat.visualizer.ViewerWindow`` whose REQ socket never blocks longer than its timeout."""
    global _WINDOW_CLASS  # a cache of a class built on first use (meshcat is imported lazily)
    if _WINDOW_CLASS is not None:
        return _WINDOW_CLASS
    import umsgpack
    import zmq
    from meshcat.visualizer import ViewerWindow

    class TimedViewerWindow(ViewerWindow):
        """A ViewerWindow with LINGER=0, SNDTIMEO and a polled receive on every request."""

        def __init__(self, zmq_url, web_url, timeout):  # noqa: D107 - no server start, no print
            self.server_proc = None
            self.zmq_url = zmq_url
            self.timeout = float(timeout)
            self.zmq_socket = None
            self.connect_zmq()
            self.web_url = web_url if web_url is not None else self.request_web_url()

        def connect_zmq(self):
            if self.zmq_socket is not None:
                self.zmq_socket.close(linger=0)
            sock = self.context.socket(zmq.REQ)
            ms = max(1, int(self.timeout * 1000))
            sock.setsockopt(zmq.LINGER, 0)
            sock.setsockopt(zmq.SNDTIMEO, ms)
            sock.setsockopt(zmq.RCVTIMEO, ms)
            sock.connect(self.zmq_url)
            self.zmq_socket = sock

        def request(self, frames, what, timeout=None):
            t = self.timeout if timeout is None else float(timeout)
            if self.zmq_socket is None:
                raise VisualizationError(f"the connection to the Meshcat server at {self.zmq_url} is closed")
            try:
                self.zmq_socket.send_multipart(frames)
                if not self.zmq_socket.poll(max(1, int(t * 1000)), zmq.POLLIN):
                    raise zmq.Again()
                return self.zmq_socket.recv()
            except zmq.Again:
                self.connect_zmq()  # a REQ socket that missed its reply is stuck: replace it
                raise VisualizationError(f"the Meshcat server at {self.zmq_url} did not answer {what!r} "
                                         f"within {t:g} s") from None

        def send(self, command):
            data = command.lower()
            self.request([data["type"].encode("utf-8"), data["path"].encode("utf-8"), umsgpack.packb(data)],
                         data["type"])

        def request_web_url(self):
            return self.request([b"url"], "url").decode("utf-8")

        def get_scene(self):
            return self.request([b"get_scene"], "get_scene", timeout=max(self.timeout, 60.0)).decode("utf-8")

        def wait(self):
            return self.request([b"wait"], "wait (for a browser to connect)").decode("utf-8")

        def get_image(self):
            raise VisualizationError("get_image() needs a connected browser and blocks the server until one answers; "
                                     "take screenshots with a headless browser instead")

        def close(self):
            if self.zmq_socket is not None:
                self.zmq_socket.close(linger=0)
                self.zmq_socket = None

    _WINDOW_CLASS = TimedViewerWindow
    return TimedViewerWindow


def listening_sockets(pid: int) -> list[tuple[str, int]]:
    """``(address, port)`` of the listening TCP sockets (IPv4 and IPv6) owned by process ``pid``.

    Reads ``/proc/PID/fd`` for socket inodes and ``/proc/net/tcp{,6}`` for
    their state (Linux only).

    Raises:
        VisualizationError: /proc is not readable (not Linux, or the process is gone).
    """
    try:
        inodes = set()
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    except OSError as exc:
        raise VisualizationError(f"cannot list the sockets of process {pid}: {exc}") from None
    found = []
    for table, v6 in (("/proc/net/tcp", False), ("/proc/net/tcp6", True)):
        try:
            with open(table, encoding="ascii") as f:
                rows = f.read().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            cols = row.split()
            if len(cols) < 10 or cols[3] != "0A" or cols[9] not in inodes:  # 0A = TCP_LISTEN
                continue
            addr_hex, port_hex = cols[1].split(":")
            found.append((_proc_address(addr_hex, v6), int(port_hex, 16)))
    return found


def _proc_address(hexaddr: str, v6: bool) -> str:
    import ipaddress

    raw = bytes.fromhex(hexaddr)
    if not v6:
        return str(ipaddress.IPv4Address(raw[::-1]))
    # /proc/net/tcp6 stores four host-order 32-bit words
    words = b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
    return str(ipaddress.IPv6Address(words))


# -- the child process ----------------------------------------------------------------------
def host_allowed(host: str | None, port: int) -> bool:
    """Whether an HTTP ``Host`` header names this server: ``127.0.0.1``, ``localhost`` or ``[::1]`` with ``port``.

    A page on another site that re-points its own name at 127.0.0.1 (DNS
    rebinding) sends its own name as ``Host`` (and as ``Origin``, so an Origin
    check alone lets it in): it is refused.
    """
    if not host:
        return False
    return host.strip().lower() in {f"{name}:{port}" for name in ALLOWED_HOSTS}


def _bridge_class():
    import tornado.web
    from meshcat.servers import zmqserver

    class HostCheck:
        """Answer 403 to a request whose ``Host`` header is not this server (:func:`host_allowed`)."""

        def prepare(self):
            port = self.request.connection.stream.socket.getsockname()[1]
            if not host_allowed(self.request.headers.get("Host"), port):
                raise tornado.web.HTTPError(403, "Host %r is not this server", self.request.headers.get("Host"))
            return super().prepare()

    class StaticHandler(HostCheck, zmqserver.StaticFileHandlerNoCache):
        pass

    class WebSocketHandler(HostCheck, zmqserver.WebSocketHandler):
        pass

    class LoopbackApplication(tornado.web.Application):
        """A tornado app whose ``listen`` binds 127.0.0.1 whatever address is asked for."""

        def listen(self, port, address=None, **kwargs):  # noqa: ARG002 - the address is forced
            return super().listen(port, address=LOOPBACK, **kwargs)

    class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
        """meshcat's ZMQ/WebSocket bridge, HTTP/WebSocket and ZMQ on 127.0.0.1 only, checking ``Host``."""

        def __init__(self, zmq_url=None, port=None):
            super().__init__(zmq_url=zmq_url, host=LOOPBACK, port=port)

        def make_app(self):
            return LoopbackApplication([
                (r"/static/(.*)", StaticHandler,
                 {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}),
                (r"/", WebSocketHandler, {"bridge": self}),
            ])

    return LoopbackBridge


def _parent_alive(pid: int) -> bool:
    if os.getppid() != pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def main(argv=None) -> int:
    """Run the server (``python -m afcontrol.viz.server``); prints ``zmq_url=...`` and ``web_url=...``."""
    parser = argparse.ArgumentParser(prog="python -m afcontrol.viz.server",
                                     description="Meshcat server listening on 127.0.0.1 only")
    parser.add_argument("--port", type=int, default=None,
                        help=f"web port (default: first free from {DEFAULT_WEB_PORT})")
    parser.add_argument("--zmq-port", type=int, default=None,
                        help=f"ZMQ port (default: first free from {DEFAULT_ZMQ_PORT})")
    parser.add_argument("--parent-pid", type=int, default=None, help="exit when this process is gone")
    args = parser.parse_args(argv)

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    import tornado.ioloop

    zmq_url = None if args.zmq_port is None else f"tcp://{LOOPBACK}:{args.zmq_port}"
    bridge = _bridge_class()(zmq_url=zmq_url, port=args.port)
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}")
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # nothing else goes to the parent's pipe
    if args.parent_pid is not None:
        parent = args.parent_pid

        def check_parent():
            if not _parent_alive(parent):
                os._exit(0)

        tornado.ioloop.PeriodicCallback(check_parent, PARENT_POLL * 1000).start()
    try:
        bridge.run()
    except (KeyboardInterrupt, SystemExit):
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
