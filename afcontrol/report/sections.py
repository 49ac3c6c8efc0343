"""HTML sections of a report page (every text escaped): status, metrics, scenario, versions, paper, sweep."""

from __future__ import annotations

import base64
import math
from html import escape
from pathlib import Path

#: Metric columns of the page's table, in order (names of :data:`afcontrol.metrics.TABLE_COLUMNS`).
TABLE_FIELDS = ("rms_error_window", "max_error_window", "rms_error", "max_error", "rms_torque", "peak_torque",
                "chattering", "r2_window")


def _cell(x, spec: str) -> str:
    if x is None or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
        return "n/a"
    return format(float(x), spec)


def badge(status: dict, label: str = "") -> str:
    """A coloured status label (ok / warn / failed)."""
    text = f"{label}: {status['text']}" if label else status["text"]
    return f'<span class="af-badge af-{escape(status["kind"])}">{escape(text)}</span>'


def header_html(entries, robot_name: str) -> str:
    """Robot, and one status label per run."""
    badges = " ".join(badge(e["status"], e["label"]) for e in entries)
    return f"<div>robot <b>{escape(robot_name)}</b> · {badges}</div>"


def metrics_html(entries) -> str:
    """One table: a line per (run, joint); failed, saturated or non-tracking runs coloured and labelled."""
    from afcontrol.metrics import TABLE_COLUMNS

    head = "".join(f"<th>{escape(TABLE_COLUMNS[f][0])}</th>" for f in TABLE_FIELDS)
    rows = []
    for e in entries:
        m = e["metrics"] or {}
        names = m.get("joint_names") or list(e["result"].joint_names)
        for j, joint in enumerate(names):
            cells = []
            for f in TABLE_FIELDS:
                col = m.get(f)
                value = col[j] if isinstance(col, list) and j < len(col) else None
                cells.append(f"<td>{_cell(value, TABLE_COLUMNS[f][1])}</td>")
            status = f'<td class="af-text">{escape(e["status"]["text"])}</td>' if j == 0 else '<td></td>'
            rows.append(f'<tr class="af-{escape(e["status"]["kind"])}" data-run="{e["index"]}-metrics">'
                        f'<td>{escape(e["label"])}</td><td class="af-text">{escape(str(joint))}</td>'
                        f'{"".join(cells)}{status}</tr>')
    window = next((e["metrics"].get("window") for e in entries if e["metrics"] and e["metrics"].get("window")), None)
    note = (f"<p>window metrics over t in [{_cell(window[0], 'g')}, {_cell(window[1], 'g')}] s.</p>"
            if window else "")
    return (f'<section class="af-section" id="af-metrics"><h2>Metrics</h2>{note}<table class="af-table">'
            f'<tr><th>run</th><th>joint</th>{head}<th>status</th></tr>{"".join(rows)}</table></section>')


def scenario_html(scenarios) -> str:
    """Each distinct scenario as TOML (the first one open, the others folded), and the software versions.

    Args:
        scenarios: (run label, Result, TOML text or None) triples.
    """
    parts = ['<section class="af-section" id="af-scenario"><h2>Scenario</h2>']
    for i, (label, result, toml) in enumerate(scenarios):
        meta = result.metadata or {}
        sc = meta.get("scenario") or {}
        title = f"{sc.get('name') or label}: {sc.get('description') or ''}".strip(": ")
        timing = meta.get("timing") or {}
        inner = (f'<pre class="af-toml">{escape(toml)}</pre>' if toml else "<p>(the result holds no scenario)</p>")
        if timing:
            inner += "<p>" + escape(", ".join(f"{k} = {v}" for k, v in timing.items())) + "</p>"
        parts.append(f'<details{" open" if i == 0 else ""}><summary>{escape(title)} (run {escape(label)})</summary>'
                     f"{inner}</details>")
    versions = (scenarios[0][1].metadata or {}).get("versions") or {}
    if versions:
        cells = "".join(f"<tr><td>{escape(str(k))}</td><td>{escape(str(v))}</td></tr>" for k, v in versions.items())
        parts.append(f'<h2>Software</h2><table class="af-table" id="af-versions">{cells}</table>')
    parts.append("</section>")
    return "".join(parts)


def figure_html(path: Path, caption: str) -> str:
    """A PNG embedded in the page (data URI)."""
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return (f'<figure class="af-figure"><img alt="{escape(caption)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{escape(caption)}</figcaption></figure>")


def paper_html(report: dict, figures, case_runs: dict) -> str:
    """The paper's claims with their verdicts, the figures, and each case one click from its replay.

    Args:
        report: The dict of :func:`afcontrol.reproduce.paper.reproduce` (``claims``, ``cases``, ``window``).
        figures: (PNG path, caption) pairs.
        case_runs: case name -> index of its run on the page.
    """
    rows = []
    for c in report["claims"]:
        kind = "ok" if c["holds"] else "failed"
        rows.append(f'<tr class="af-{kind}"><td class="af-text">{escape(c["claim"])}</td>'
                    f'<td class="af-text"><span class="af-badge af-{kind}">'
                    f'{"holds" if c["holds"] else "DOES NOT HOLD"}</span></td>'
                    f'<td class="af-text">{escape(c["evidence"])}</td></tr>')
    cases = []
    for name, info in report["cases"].items():
        if name in case_runs:
            cases.append(f'<li><a href="#af-viewer" data-run="{case_runs[name]}">▶ {escape(name)}</a>: '
                         f'{escape(info["panel"])}, {escape(info["description"])}</li>')
    figs = "".join(figure_html(p, cap) for p, cap in figures)
    w = report.get("window") or ["?", "?"]
    held = sum(bool(c["holds"]) for c in report["claims"])
    return (f'<section class="af-section" id="af-claims"><h2>Claims of the paper: {held} of '
            f'{len(report["claims"])} hold</h2>'
            f"<p>Errors measured over t in [{escape(str(w[0]))}, {escape(str(w[1]))}] s.</p>"
            f'<table class="af-table"><tr><th>claim</th><th>verdict</th><th>measured</th></tr>{"".join(rows)}</table>'
            f'</section><section class="af-section" id="af-cases"><h2>Cases (click to replay)</h2><ul>'
            f'{"".join(cases)}</ul></section><section class="af-section" id="af-figures"><h2>Figures</h2>{figs}'
            f"</section>")


def sweep_html(summary_markdown_rows: list[list[str]], header: list[str]) -> str:
    """The sweep's summary table, the error-vs-parameter plots' place, and the clicked member's details."""
    head = "".join(f"<th>{escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{escape(c)}</td>" for c in row) + "</tr>" for row in summary_markdown_rows)
    return (f'<section class="af-section" id="af-sweep"><h2>Sweep summary</h2><table class="af-table">'
            f"<tr>{head}</tr>{body}</table><h2>Error against each parameter (one point per member; click one)</h2>"
            f'<div id="af-member"></div><div id="af-sweep-plots"></div></section>')
