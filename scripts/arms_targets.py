"""Run every arm of `afcontrol robots` through the one-command path and check the tuned preset's two targets.

For each arm: the default scenario of `afcontrol compare ROBOT` (afcontrol/scenario/default.py: dt_sim = 1 ms,
20 % error, URDF friction, inertia-scaled disturbance) under the tuned adaptive fuzzy controller, robust and
computed torque; per controller the largest and the mean over joints of the RMS error over the window (the
second half), the mean chattering index and the status; then the two targets:

* precision: on every joint, tuned RMS e x 10 <= min(robust's, computed torque's) RMS e on that joint;
* chattering: tuned mean chattering <= 1.5 x computed torque's.

A target is "fail" when a run it needs did not complete (no window metrics). Prints one Markdown table:

    python scripts/arms_targets.py [ARM ...]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from afcontrol.metrics import compute_metrics
from afcontrol.model.robots import ARMS
from afcontrol.scenario import build, run_setup
from afcontrol.scenario.default import COMPARE_CONTROLLERS, default_scenario

#: tuned RMS e must be this many times smaller than the better baseline's, on every joint.
PRECISION_RATIO = 10.0
#: tuned mean chattering may be at most this many times computed torque's.
CHATTERING_RATIO = 1.5
LABELS = {"adaptive_fuzzy": "tuned adaptive fuzzy", "robust": "robust", "computed_torque": "computed torque"}


def arm_metrics(arm: str, overrides: dict | None = None) -> dict:
    """{controller: Metrics} of the default scenario of ``arm`` (with ``--set``-style ``overrides``) under
    COMPARE_CONTROLLERS."""
    generated = default_scenario(arm, overrides=overrides)
    sc = generated.scenario(Path(tempfile.gettempdir()) / "scenario.toml")
    return {name: compute_metrics(run_setup(build(sc, controller=name), progress=False),
                                  window=sc.outputs.window) for name in COMPARE_CONTROLLERS}


def targets(metrics: dict) -> tuple[str, str]:
    """("pass"/"fail" with the evidence, for precision, then chattering) of one arm's metrics."""
    tuned, robust, ct = (metrics[k] for k in COMPARE_CONTROLLERS)
    if any(m.rms_error_window is None for m in (tuned, robust, ct)):
        failed = ", ".join(LABELS[k] for k, m in metrics.items() if m.rms_error_window is None)
        return f"fail ({failed} diverged)", "fail" if tuned.rms_error_window is None or ct.rms_error_window is None \
            else _chattering(tuned, ct)
    better = np.minimum(robust.rms_error_window, ct.rms_error_window)
    ratio = better / np.maximum(tuned.rms_error_window, 1e-300)
    j = int(np.argmin(ratio))
    verdict = "pass" if ratio[j] >= PRECISION_RATIO else "fail"
    precision = f"{verdict} ({ratio[j]:.3g}x, {tuned.joint_names[j]})"
    return precision, _chattering(tuned, ct)


def _chattering(tuned, ct) -> str:
    r = float(np.mean(tuned.chattering) / np.mean(ct.chattering))
    return f"{'pass' if r <= CHATTERING_RATIO else 'fail'} ({r:.3g}x)"


def rows(arm: str, metrics: dict) -> list[str]:
    """The table rows of one arm: one per controller, the targets on the first."""
    precision, chattering = targets(metrics)
    out = []
    for i, (name, m) in enumerate(metrics.items()):
        n = m.n
        if m.rms_error_window is None:
            nums = "– | – | –"
        else:
            rms = np.asarray(m.rms_error_window)
            nums = f"{rms.max():.2e} | {rms.mean():.2e} | {np.mean(m.chattering):.3g}"
        tail = f"{precision} | {chattering}" if i == 0 else " | "
        out.append(f"| {arm if i == 0 else ''} | {n if i == 0 else ''} | {LABELS[name]} | {nums} | {m.label} | {tail} |")
    return out


HEADER = ("| arm | n | controller | max RMS e (rad) | mean RMS e (rad) | chattering (N·m/step) | status | "
          f"tuned ≥ {PRECISION_RATIO:g}× better on every joint | chattering ≤ {CHATTERING_RATIO:g}× CT |\n"
          "|---|---:|---|---:|---:|---:|---|---|---|")


def main(argv=None) -> int:
    arms = list(argv if argv is not None else sys.argv[1:]) or list(ARMS)
    print(HEADER)
    for arm in arms:
        print("\n".join(rows(arm, arm_metrics(arm))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
