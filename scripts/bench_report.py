"""Size of report.html pages and how soon they work in headless Chromium (the figures of README "Reading a report").

    python scripts/bench_report.py                 # writes the three pages below in a temporary folder, then times them
    python scripts/bench_report.py PAGE.html ...   # times these pages
    python scripts/bench_report.py --repeat 5 --side-by-side --long 60

The pages: `afcontrol run scripts/scenarios/paper_afc_20.toml` (2-link, 10 s), `afcontrol paper --no-beyond`
(8 cases of 10 s; budget 3 MB) and `afcontrol compare scripts/scenarios/panda.toml` with its 3 controllers
(10 s; budget 15 MB). Each page is loaded --repeat times in a fresh tab, offline (every request but the file
aborted), in /usr/bin/chromium (software WebGL). Printed per page: the size, then milliseconds from navigation
start (the page's own ``afReport.timings``): *parsed* (the HTML and Meshcat's viewer parsed, the report's script
starts), *data* (the plots' and poses' data unpacked), *interactive* (time bar and plots work), *scene* (the
meshes handed to Meshcat), *ready* (the arm drawn at the cursor's time); min–max over the loads, and the load
average per core. With --side-by-side also the time to place every arm of a comparison next to each other;
with --long also a panda comparison of that length.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import tempfile
import time
from pathlib import Path

from afcontrol.cli.main import main as afcontrol

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scripts" / "scenarios"
CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--enable-unsafe-swiftshader"]
STAGES = ("start", "data", "interactive", "scene", "ready")
LABELS = {"start": "parsed"}


def write_pages(folder: Path, long: float = 0.0) -> list[Path]:
    """The three pages of the README's table (and, with ``long`` > 0, the panda comparison of ``long`` seconds),
    written by the command line into ``folder``; its own output is not shown."""
    panda = ["compare", str(SCENARIOS / "panda.toml"), "--controllers", "adaptive_fuzzy", "robust", "computed_torque",
             "--no-plots"]
    runs = [(["run", str(SCENARIOS / "paper_afc_20.toml"), "--no-plots"], "run"), (["paper", "--no-beyond"], "paper"),
            (panda, "panda")]
    if long > 0:
        runs.append(([*panda, "--set", f"timing.duration={long}"], f"panda_{long:g}s"))
    pages = []
    for args, name in runs:
        out = folder / name
        print(f"writing afcontrol {' '.join(args)} ...", file=sys.stderr)
        with contextlib.redirect_stdout(io.StringIO()):
            code = afcontrol([*args, "--out", str(out)])
        if code not in (0, 1):
            raise SystemExit(f"afcontrol {' '.join(args)} failed (exit code {code})")
        pages.append(out / "report.html")
    return pages


def load(browser, path: Path, side_by_side: bool) -> dict:
    """One offline load of ``path``; returns the page's timings (ms from navigation start)."""
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    uri = path.resolve().as_uri()
    page.route("**/*", lambda route: route.continue_() if route.request.url == uri else route.abort())
    try:
        page.goto(uri, timeout=300_000)
        page.wait_for_function("() => window.afReport && (afReport.ready || afReport.errors.length > 0)",
                               timeout=300_000)
        errors = page.evaluate("() => afReport.errors")
        if errors:
            raise SystemExit(f"{path}: the page failed: {errors[0]}")
        timings = page.evaluate("() => afReport.timings")
        if side_by_side and page.evaluate("() => !!document.getElementById('af-layout')"):
            timings["side by side"] = page.evaluate("() => { const t = performance.now(); "
                                                    "afReport.setLayout('side'); return performance.now() - t; }")
        return timings
    finally:
        page.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pages", nargs="*", type=Path, help="report.html files (default: write the three pages)")
    ap.add_argument("--repeat", type=int, default=3, help="loads per page (default 3)")
    ap.add_argument("--side-by-side", action="store_true", help="also time the side-by-side layout of comparisons")
    ap.add_argument("--long", type=float, default=0.0, metavar="SECONDS",
                    help="also a panda comparison of this many seconds (60: the 1500-frame cap of every run)")
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix="bench-report-") as tmp:
        pages = args.pages or write_pages(Path(tmp), args.long)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS, timeout=120_000)
            try:
                for path in pages:
                    loads, loadavg = [], []
                    for _ in range(args.repeat):
                        loads.append(load(browser, path, args.side_by_side))
                        loadavg.append(os.getloadavg()[0] / (os.cpu_count() or 1))
                        time.sleep(0.5)
                    stages = [s for s in (*STAGES, "side by side") if all(s in t for t in loads)]
                    cells = ", ".join(f"{LABELS.get(s, s)} {min(t[s] for t in loads) / 1000:.2f}–"
                                      f"{max(t[s] for t in loads) / 1000:.2f} s" for s in stages)
                    print(f"{path}: {path.stat().st_size / 1e6:.2f} MB; {cells} (load per core "
                          f"{min(loadavg):.1f}–{max(loadavg):.1f}; {args.repeat} loads)")
            finally:
                browser.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
