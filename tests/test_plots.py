"""Tests of afcontrol.plots: every function writes a valid, non-blank, small PNG; messages; no eager matplotlib."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.image import imread  # noqa: E402

from afcontrol import plots  # noqa: E402
from afcontrol.errors import ConfigError, DimensionError  # noqa: E402
from afcontrol.simulation import Result  # noqa: E402

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
MAX_BYTES = 200_000
H = 1e-3  # s
K = 5000  # rows: more than plots.MAX_POINTS, so the envelope is exercised


def synthetic(n: int = 2, adaptive: bool = True, rows: int = K, controller: str | None = None) -> Result:
    """A tracking run with sines, a chattering torque, and (adaptive) f̂ converging to f."""
    t = np.arange(rows) * H
    j = np.arange(1, n + 1)
    q_d = np.sin(np.outer(t, j))
    e = 0.05 * np.exp(-3 * t)[:, None] * np.cos(np.outer(t, 5 * j))
    tau = 10 * np.cos(np.outer(t, j)) + 0.5 * np.where(np.arange(rows) % 2 == 0, 1.0, -1.0)[:, None]
    f = 2 * np.sin(np.outer(t, 3 * j))
    diags = {"e": e, "de": np.zeros_like(e), "u": np.zeros_like(e)}
    if adaptive:
        diags.update(fhat=f * (1 - np.exp(-2 * t))[:, None], theta1_norm=1 - np.exp(-t), theta2_norm=0.5 * t)
    name = controller or ("adaptive_fuzzy" if adaptive else "computed_torque")
    zeros = np.zeros_like(e)
    return Result(t=t, q=q_d + e, v=zeros, a=zeros, q_d=q_d, v_d=zeros, a_d=zeros, tau=tau, tau_d=zeros, f=f,
                  diagnostics=diags, joint_names=tuple(f"joint{k}" for k in j),
                  metadata={"controller": {"name": name}, "timing": {"dt_control": H, "log_every": 1}})


def check_png(path: Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """Assert that path is a small, valid, non-blank PNG (of ``size`` = (width, height) px); return its pixels."""
    path = Path(path)
    assert path.is_file()
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    assert 0 < path.stat().st_size < MAX_BYTES
    pixels = imread(path)
    assert pixels.ndim == 3 and pixels.shape[2] in (3, 4)
    if size is not None:
        assert pixels.shape[:2] == (size[1], size[0])
    assert float(pixels[..., :3].var()) > 0.0
    assert not list(path.parent.glob("*.part"))  # written atomically
    return pixels


@pytest.fixture(scope="module")
def adaptive():
    return synthetic()


@pytest.fixture(scope="module")
def pd_run():
    return synthetic(adaptive=False)


def test_plot_tracking(tmp_path, adaptive):
    out = plots.plot_tracking(adaptive, tmp_path / "tracking.png")
    assert out == tmp_path / "tracking.png"
    # Two joint panels: 6.4 in wide, 1 + 2 · 1.45 in tall, at 100 dpi.
    check_png(out, (640, 390))


def test_plot_error(tmp_path, adaptive):
    check_png(plots.plot_error(adaptive, tmp_path / "error.png"), (640, 390))


def test_plot_error_with_exact_zeros_uses_the_floor(tmp_path, adaptive):
    zero = dataclasses.replace(adaptive, diagnostics={**adaptive.diagnostics, "e": np.zeros((K, 2))})
    check_png(plots.plot_error(zero, tmp_path / "zero.png"), (640, 390))


def test_plot_torques(tmp_path, pd_run):
    check_png(plots.plot_torques(pd_run, tmp_path / "torques.png"), (640, 390))


def test_plot_estimate(tmp_path, adaptive):
    # Two joint panels and the ‖θ‖ panel.
    check_png(plots.plot_estimate(adaptive, tmp_path / "estimate.png"), (640, 535))


def test_plot_estimate_without_fhat_raises_exact_message(tmp_path, pd_run):
    with pytest.raises(ConfigError) as err:
        plots.plot_estimate(pd_run, tmp_path / "estimate.png")
    assert str(err.value) == ("plot_estimate needs diagnostics['fhat'] (adaptive_fuzzy controller); "
                              "the computed_torque result has diagnostics: de, e, u")
    assert not (tmp_path / "estimate.png").exists()


@pytest.mark.parametrize("quantity", plots.COMPARE_QUANTITIES)
def test_plot_compare(tmp_path, adaptive, pd_run, quantity):
    out = plots.plot_compare({"adaptive": adaptive, "pd": pd_run}, tmp_path / f"{quantity}.png", quantity=quantity)
    check_png(out, (640, 390))


def test_plot_compare_messages(tmp_path, adaptive):
    with pytest.raises(ConfigError) as err:
        plots.plot_compare({"a": adaptive}, tmp_path / "x.png", quantity="speed")
    assert str(err.value) == "quantity must be one of error, tracking, torque, got 'speed'"
    with pytest.raises(ConfigError) as err:
        plots.plot_compare({}, tmp_path / "x.png")
    assert str(err.value) == "plot_compare expects a non-empty dict {label: Result}"
    with pytest.raises(DimensionError) as err:
        plots.plot_compare({"two": adaptive, "three": synthetic(n=3, rows=100)}, tmp_path / "x.png")
    assert str(err.value) == "plot_compare: run 'three' has 3 joints, run 'two' has 2"


def test_plot_paper_case(tmp_path, adaptive):
    out = plots.plot_paper_case(adaptive, tmp_path / "fig4ab.png", "Adaptive fuzzy, 20 % uncertainty (Fig. 4a-b)")
    pixels = check_png(out, (1000, 400))
    # Two panels side by side: both halves carry drawing.
    assert pixels[:, :500, :3].var() > 0 and pixels[:, 500:, :3].var() > 0


def test_seven_joints_fit_one_column_and_more_wrap(tmp_path):
    check_png(plots.plot_tracking(synthetic(n=7, rows=500), tmp_path / "seven.png"), (640, 1115))
    # 7 joints + the ‖θ‖ panel: two columns of 4 panels, 12.8 in wide.
    check_png(plots.plot_estimate(synthetic(n=7, rows=500), tmp_path / "seven_est.png"), (1280, 680))


def test_save_run_plots(tmp_path, adaptive, pd_run):
    paths = plots.save_run_plots(adaptive, tmp_path / "af" / "run")  # directory created
    assert [p.name for p in paths] == ["tracking.png", "error.png", "torques.png", "estimate.png"]
    for p in paths:
        check_png(p)
    paths = plots.save_run_plots(pd_run, tmp_path / "pd")
    assert [p.name for p in paths] == ["tracking.png", "error.png", "torques.png"]
    assert sorted(p.name for p in (tmp_path / "pd").iterdir()) == ["error.png", "torques.png", "tracking.png"]


def test_failed_run_is_plotted(tmp_path, adaptive):
    failed = dataclasses.replace(adaptive, success=False, message="simulation diverged at t = 4.0000 s: " + "x" * 80)
    check_png(plots.plot_tracking(failed, tmp_path / "failed.png"))


def test_bad_paths_and_empty_results_raise(tmp_path, adaptive):
    with pytest.raises(ConfigError) as err:
        plots.plot_tracking(adaptive, tmp_path / "tracking.jpg")
    assert str(err.value) == f"plot files end in .png, got {str(tmp_path / 'tracking.jpg')!r}"
    empty = synthetic(rows=0, adaptive=False)
    with pytest.raises(ConfigError) as err:
        plots.plot_torques(empty, tmp_path / "empty.png")
    assert str(err.value) == "the result is empty (no logged rows)"


def test_envelope_keeps_every_bucket_extreme():
    rng = np.random.default_rng(0)
    t = np.arange(100_003) * H
    y = rng.standard_normal(t.size)
    tt, yy = plots._envelope(t, y, max_points=1000)
    assert yy.size <= 1000 + 2 + 200  # two per bucket, plus the ends and the unbucketed tail
    assert np.all(np.diff(tt) > 0)  # time order
    assert yy.max() == y.max() and yy.min() == y.min()
    b = int(np.ceil(t.size / 500))
    blocks = y[: (t.size // b) * b].reshape(-1, b)
    assert np.isin(blocks.max(axis=1), yy).all() and np.isin(blocks.min(axis=1), yy).all()
    short_t, short_y = plots._envelope(t[:50], y[:50])
    assert short_y is y[:50] or np.array_equal(short_y, y[:50])


def test_simulated_adaptive_run_plots(tmp_path):
    import afcontrol
    from afcontrol.controllers import make_controller
    from afcontrol.plant import PaperDisturbance, Plant, ScaleError
    from afcontrol.simulation import Timing, simulate
    from afcontrol.trajectories import PaperTrajectory

    robot = afcontrol.load_robot("urdf/two_link.urdf")
    plant = Plant(robot, error=ScaleError(0.2), disturbance=PaperDisturbance())
    res = simulate(robot, plant, make_controller("adaptive_fuzzy", robot, 1e-3), PaperTrajectory(),
                   Timing(1.0, 1e-3), progress=False)
    paths = plots.save_run_plots(res, tmp_path)
    paths.append(plots.plot_paper_case(res, tmp_path / "paper.png", "Fig. 4(a)-(b)"))
    assert len(paths) == 5
    for p in paths:
        check_png(p)


def test_importing_plots_loads_no_matplotlib():
    code = "import sys, afcontrol.plots; print(any(m.split('.')[0] == 'matplotlib' for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_plotting_does_not_touch_pyplot():
    code = ("import sys, tempfile, pathlib, numpy as np; sys.path.insert(0, 'tests'); "
            "from test_plots import synthetic; from afcontrol import plots; "
            "d = pathlib.Path(tempfile.mkdtemp()); plots.plot_tracking(synthetic(rows=50), d / 'a.png'); "
            "print('matplotlib.pyplot' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1])
    assert out.stdout.strip() == "False"
