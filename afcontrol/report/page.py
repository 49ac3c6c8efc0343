"""Assemble one self-contained ``report.html``: the Meshcat scene, uPlot, the page's data and its script.

The scene comes from :func:`afcontrol.viz.export_html` (the viewer's own
standalone page, robot and ghost drawn once). Its drawing commands are
taken out of the page, the animation command dropped (the report's own time
cursor moves the arm, from :func:`afcontrol.report.data.frame_poses`), and
the rest packed into one gzip stream; the page's data (plots, statuses) is one
gzip-compressed JSON, the poses one gzip-compressed block of float32 numbers.
All three are base64 in ``<script type="application/octet-stream">``
elements, unpacked in the browser with ``DecompressionStream``: no request
of any kind, no server.

Size: 0.85 MB (Meshcat's viewer) + 0.05 MB (uPlot) + the gzip of the
meshes × 4/3 + the gzip of the data × 4/3 + the gzip of the poses × 4/3.
"""

from __future__ import annotations

import base64
import gzip
import html
import json
import logging
import re
import struct
import tempfile
from importlib import resources
from pathlib import Path

from afcontrol.errors import VisualizationError

#: The version of the uPlot files in ``vendor/`` (from the npm package ``uplot``).
UPLOT_VERSION = "1.6.32"

_COMMAND = re.compile(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"\)\s*'
                      r'\.then\(res => res\.arrayBuffer\(\)\)\s*'
                      r'\.then\(buffer => viewer\.handle_command_bytearray\(new Uint8Array\(buffer\)\)\);')
_PANE = re.compile(r'<div id="meshcat-pane">\s*</div>')


def asset(name: str) -> str:
    """Text of a file shipped in ``afcontrol/report/`` (``assets/...`` or ``vendor/...``)."""
    return resources.files("afcontrol.report").joinpath(name).read_text(encoding="utf-8")


def scene_page(result, robot) -> str:
    """The Meshcat standalone page of ``result`` on ``robot`` (robot + ghost), as text.

    When the robot's loader has already named its missing or refused meshes
    (``robot.mesh_report``), the scene's own warning about them is not repeated:
    a run says once which meshes are missing.
    """
    from afcontrol.viz import export_html

    told = logging.getLogger("afcontrol.viz")
    quiet = (lambda record: "mesh" not in record.getMessage()) if robot.mesh_report else None
    if quiet is not None:
        told.addFilter(quiet)
    try:
        with tempfile.TemporaryDirectory(prefix="afcontrol-report-") as tmp:
            path, _ = export_html(result, robot, Path(tmp) / "scene.html", fps=1.0, play=False)
            return path.read_text(encoding="utf-8")
    finally:
        if quiet is not None:
            told.removeFilter(quiet)


def split_commands(page: str) -> tuple[str, list[bytes]]:
    """The page without its drawing commands, and the commands (msgpack), the animation left out.

    Raises:
        VisualizationError: The page does not have Meshcat's layout (no commands, no scene pane).
    """
    import umsgpack

    commands = []
    for m in _COMMAND.finditer(page):
        raw = base64.b64decode(m.group(1))
        try:
            kind = umsgpack.unpackb(raw).get("type")
        except Exception:  # noqa: BLE001 - an unknown command is kept as it is
            kind = None
        if kind != "set_animation":
            commands.append(raw)
    if not commands or not _PANE.search(page):
        raise VisualizationError("unexpected Meshcat page layout (no drawing commands or no #meshcat-pane): "
                                 "cannot build the report's scene")
    return _COMMAND.sub("", page), commands


#: gzip level of the page's blocks: 9 takes 3x the time of 6 (0.26 s against 0.08 s for the paper's page) for
#: 0.1 % fewer bytes.
GZIP_LEVEL = 6


def packed(chunks: list[bytes]) -> str:
    """``chunks`` as one gzip stream of (uint32 little-endian length, bytes) records, base64."""
    body = b"".join(struct.pack("<I", len(c)) + c for c in chunks)
    return base64.b64encode(gzip.compress(body, compresslevel=GZIP_LEVEL, mtime=0)).decode("ascii")


def packed_bytes(raw: bytes) -> str:
    """``raw`` gzip-compressed, base64."""
    return base64.b64encode(gzip.compress(raw, compresslevel=GZIP_LEVEL, mtime=0)).decode("ascii")


def packed_json(data) -> str:
    """``data`` as compact JSON, gzip, base64 (NaN refused: the data must already be clean)."""
    text = json.dumps(data, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return base64.b64encode(gzip.compress(text.encode("utf-8"), compresslevel=GZIP_LEVEL, mtime=0)).decode("ascii")


def assemble(page: str, commands: list[bytes], data: dict, poses: bytes, *, title: str, header: str, body: str,
             runs: list[str]) -> str:
    """The report page: Meshcat's page with the header, controls, plots, ``body`` and the scripts added.

    Args:
        page: From :func:`split_commands`.
        commands: The scene's drawing commands.
        data: The page's JSON data (see :mod:`afcontrol.report.data`).
        poses: The animation's poses (float32, :func:`afcontrol.report.data.pose_blocks`).
        title: Page title (plain text).
        header: HTML under the title (already escaped).
        body: HTML sections under the plots (already escaped).
        runs: Labels of the runs (a selector when there are several).
    """
    page = re.sub(r"<title>.*?</title>", f"<title>{html.escape(title)}</title>", page, count=1, flags=re.S)
    style = f"<style>{asset('vendor/uPlot.min.css')}</style>\n<style>{asset('assets/report.css')}</style>"
    page = page.replace("</head>", style + "\n</head>", 1)
    selector = ""
    if len(runs) > 1:
        options = "".join(f'<option value="{i}">{html.escape(r)}</option>' for i, r in enumerate(runs))
        selector = (f'<label>arm: <select id="af-run">{options}</select></label>'
                    f'<label>show <select id="af-layout" disabled><option value="one">one arm</option>'
                    f'<option value="side">side by side</option></select></label>')
    top = (f'<div id="af-error"></div><div id="af-header"><h1>{html.escape(title)}</h1>{header}</div>'
           f'<div id="af-viewer">')
    controls = (f'</div><div id="af-controls"><button id="af-play" type="button">▶ play</button>'
                f'<input id="af-scrub" type="range" value="0" aria-label="time"><span id="af-time"></span>'
                f'<span id="af-frame"></span>{selector}'
                f'<label>speed <select id="af-speed"><option>0.25</option><option>0.5</option>'
                f'<option selected>1</option><option>2</option></select></label>'
                f'<span id="af-status" class="af-badge"></span></div>'
                f'<div id="af-plots"></div>{body}')
    page = _PANE.sub(lambda m: top + m.group(0) + controls, page, count=1)
    scripts = (f'<script id="af-scene" type="application/octet-stream">{packed(commands)}</script>\n'
               f'<script id="af-data" type="application/octet-stream">{packed_json(data)}</script>\n'
               f'<script id="af-poses" type="application/octet-stream">{packed_bytes(poses)}</script>\n'
               f'<script>/* uPlot {UPLOT_VERSION}, MIT licence (c) Leon Sorokin */\n{asset("vendor/uPlot.iife.min.js")}'
               f'</script>\n<script>{asset("assets/report.js")}</script>\n')
    return page.replace("</body>", scripts + "</body>", 1)


def write_atomic(path, text: str) -> tuple[Path, int]:
    """Write ``text`` to ``path`` through a temporary file in the same folder; returns (path, bytes)."""
    path = Path(path)
    if not path.parent.is_dir():
        raise VisualizationError(f"cannot write {str(path)!r}: folder {str(path.parent)!r} does not exist")
    from afcontrol.output import write_bytes_atomic

    return write_bytes_atomic(path, text.encode("utf-8"))
