"""The targets of issue 12 (what the controller sees), measured: pass/fail for each.

1. 2-link, 50 % error, 16-bit encoders, velocity by difference filtered at 100 Hz, one period of delay:
   tuned AFC >= 100x better than the better of robust and computed torque on both joints (RMS e over
   [25, 30] s), chattering <= 1.5x computed torque's under the same sensing.
2. Every shipped larger arm (panda, ur5, kinova, z1, talos_arm), 18-bit encoders, difference velocity at
   200 Hz, one period of delay: tuned >= 10x better than the better baseline on every joint, nothing diverges.
3. The per-step cost of the measurement model with every option on is <= 10 % of a control step (the
   2-link tuned preset, 3 s, single run and a batch of 64): the whole run's CPU time per control step with every
   option on against the ideal run's, the two run in turn, the extra taken pair by pair and its median quoted (a
   shared machine's speed drifts: a pair runs at about one speed).
4. Start-up (scripts/scenarios/two_link_startup.toml: tuned, 50 %, q̇(0) = [2, 2.5] rad/s, torque limits
   100 / 40 N·m, 100 Hz actuator, 30 s): it converges without ringing (at most one start-up overshoot per
   joint, afcontrol.metrics) and tracks (RMS e over [25, 30] s within 2x the tuned preset's own under the same
   actuator from its usual start); the start-up peak torque against the window's is printed, and the same run
   without the anti-windup for contrast.

Usage: ``python scripts/sensing_targets.py [--quick]`` (``--quick``: the cost only).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from afcontrol.metrics import compute_metrics
from afcontrol.reproduce.beyond import run_arm, run_two_link
from afcontrol.scenario import build, load_scenario, run_setup

HERE = Path(__file__).resolve().parent
TWO_LINK = {"sensing.encoder_bits": 16, "sensing.velocity": "difference", "sensing.velocity_cutoff": 100.0,
            "sensing.delay": 1}
ARMS = {"sensing.encoder_bits": 18, "sensing.velocity": "difference", "sensing.velocity_cutoff": 200.0,
        "sensing.delay": 1}
ARM_FILES = ("panda", "ur5", "kinova", "z1", "talos_arm")
EVERYTHING = {"sensing.encoder_bits": 16, "sensing.position_noise": 1e-5, "sensing.velocity": "difference",
              "sensing.velocity_cutoff": 100.0, "sensing.velocity_noise": 1e-3, "sensing.delay": 1,
              "actuation.bandwidth": 100.0, "actuation.torque_resolution": 0.01}


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def fmt(xs) -> str:
    return "[" + ", ".join("–" if x is None else f"{x:.3g}" for x in xs) + "]"


def two_link_target() -> bool:
    runs = run_two_link(0.5, echo=None, labels=("tuned AFC", "robust", "computed torque"), overrides=TWO_LINK)
    tu, rb, ct = (runs[k].numbers for k in ("tuned AFC", "robust", "computed torque"))
    ok_all = True
    for name, nb in (("tuned AFC", tu), ("robust", rb), ("computed torque", ct)):
        print(f"  {name:16s} RMS e [25, 30] s {fmt(nb['rms_late'])} rad, chattering {fmt(nb['chattering'])} N·m/step, "
              f"RMS (measured − true) q {fmt(nb['measurement_error_q'])} rad, {nb['status']}")
    if any(x is None for x in tu["rms_late"] + rb["rms_late"] + ct["rms_late"]):
        print(f"  {verdict(False)}: a run diverged")
        return False
    ratio = [min(b, c) / a for a, b, c in zip(tu["rms_late"], rb["rms_late"], ct["rms_late"])]
    ok = all(r >= 100 for r in ratio)
    ok_all &= ok
    print(f"  {verdict(ok)}: tuned >= 100x better than the better baseline: {fmt(ratio)} x")
    chat = [a / c for a, c in zip(tu["chattering"], ct["chattering"])]
    ok = all(r <= 1.5 for r in chat)
    ok_all &= ok
    print(f"  {verdict(ok)}: chattering <= 1.5x computed torque's: {fmt(chat)} x")
    return ok_all


def arm_targets() -> bool:
    ok_all = True
    for name in ARM_FILES:
        runs = run_arm(HERE / "scenarios" / f"{name}.toml", echo=None, labels=("tuned AFC", "computed torque", "robust"),
                       overrides=ARMS)
        tu, ct, rb = (runs[k].numbers for k in ("tuned AFC", "computed torque", "robust"))
        diverged = [k for k, r in runs.items() if not r.numbers["success"]]
        if diverged or None in tu["rms_second_half"]:
            print(f"  {verdict(False)}: {name}: diverged: {', '.join(diverged) or 'tuned AFC'}")
            ok_all = False
            continue
        ratio = [min(b, c) / a for a, b, c in zip(tu["rms_second_half"], ct["rms_second_half"], rb["rms_second_half"])]
        ok = all(r >= 10 for r in ratio)
        ok_all &= ok
        print(f"  {verdict(ok)}: {name}: tuned / better baseline RMS e [T/2, T] per joint {fmt(ratio)} x "
              f"(min {min(ratio):.3g}); tuned max {max(tu['rms_second_half']):.2e} rad; {tu['status']}")
    return ok_all


def _paired(fa, fb, repeats):
    """CPU times (s) of ``fa`` and ``fb``, run in turn ``repeats`` times each (a b, b a, a b, ...: a drift of the
    machine's speed slows both alike); returns (times of a, times of b).

    The process's CPU time, not the wall clock: on a shared machine a run's wall time also counts the time other
    processes held its core.
    """
    ta, tb = [], []
    for i in range(repeats):
        for fn, out in ((fa, ta), (fb, tb)) if i % 2 == 0 else ((fb, tb), (fa, ta)):
            t0 = time.process_time()
            fn()
            out.append(time.process_time() - t0)
    return np.array(ta), np.array(tb)


def cost_target(repeats: int = 31) -> bool:
    """CPU time per control step of the whole run, ideal and with every option on, single and batched (64)."""
    from afcontrol.batch import run_setups_batched

    path = HERE / "scenarios" / "tuned_two_link_50.toml"
    ideal = load_scenario(path, overrides={"timing.duration": 3.0})
    full = ideal.with_overrides(EVERYTHING)
    steps = round(3.0 / 0.001)
    s_ideal, s_full = build(ideal), build(full)
    batches = [[build(sc.with_overrides({"seed": k})) for k in range(64)] for sc in (ideal, full)]
    runs = (("single run", steps, lambda: run_setup(s_ideal, progress=False), lambda: run_setup(s_full, progress=False)),
            ("batch of 64", steps * 64, lambda: run_setups_batched(batches[0], progress=False),
             lambda: run_setups_batched(batches[1], progress=False)))
    ok_all = True
    for what, per, fa, fb in runs:
        fa(), fb()  # compile / load the caches, first-call costs
        ta, tb = _paired(fa, fb, repeats if what == "single run" else 9)
        a, b = 1e6 * np.median(ta) / per, 1e6 * np.median(tb) / per
        extra = np.median(tb / ta) - 1.0  # pair by pair: each pair ran at about the same machine speed
        ok = extra <= 0.10
        ok_all &= ok
        print(f"  {verdict(ok)}: {what}: {a:.2f} µs (CPU) per control step (per member) ideal, {b:.2f} µs with "
              f"every option on: {100 * extra:+.1f} % (<= 10 %; medians of {ta.size} interleaved pairs, the pairs' "
              f"extra {100 * (np.min(tb / ta) - 1):+.1f} to {100 * (np.max(tb / ta) - 1):+.1f} %)")
    return ok_all


def startup_target() -> bool:
    sc = load_scenario(HERE / "scenarios" / "two_link_startup.toml")
    usual = load_scenario(HERE / "scenarios" / "tuned_two_link_50.toml", overrides={"actuation.bandwidth": 100.0})
    runs = {"start-up scenario": sc,
            "without the anti-windup": sc.with_overrides({"controller.params.anti_windup": False}),
            "usual start, same actuator": usual}
    m = {k: compute_metrics(run_setup(build(s), progress=False), window=(25.0, 30.0),
                            startup=s.outputs.startup_window) for k, s in runs.items()}
    for name, mk in m.items():
        print(f"  {name:27s} {mk.startup_line() if mk.success else 'diverged'}; RMS e [25, 30] s "
              f"{fmt(mk.rms_error_window if mk.success else [None])} rad; {mk.summary_line()}")
    su, ref = m["start-up scenario"], m["usual start, same actuator"]
    if not (su.success and ref.success):
        print(f"  {verdict(False)}: a run diverged")
        return False
    ok_ring = bool(su.startup_overshoots.max() <= 1)
    print(f"  {verdict(ok_ring)}: at most one start-up overshoot per joint: {fmt(su.startup_overshoots)} "
          f"(band {fmt(su.ringing_band)} rad)")
    ratio = su.rms_error_window / ref.rms_error_window
    ok_track = bool(ratio.max() <= 2.0) and su.not_tracking == ()
    print(f"  {verdict(ok_track)}: RMS e [25, 30] s {fmt(su.rms_error_window)} rad, {fmt(ratio)}x the usual "
          f"start's (<= 2x)")
    print(f"  start-up peak τ {fmt(su.startup_peak_torque)} N·m (before the limits 100, 40 N·m) against "
          f"{fmt(su.steady_peak_torque)} N·m over [25, 30] s: {fmt(su.startup_torque_ratio)}x")
    return ok_ring and ok_track


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    results = []
    if "--quick" not in argv:
        print("2-link, 50 %, 16-bit, difference at 100 Hz, 1 period of delay:")
        results.append(two_link_target())
        print("larger arms, 18-bit, difference at 200 Hz, 1 period of delay:")
        results.append(arm_targets())
        print("start-up from q̇(0) = [2, 2.5] rad/s, torque limits 100 / 40 N·m, 100 Hz actuator:")
        results.append(startup_target())
    print("cost of the measurement model (tuned 2-link, 3 s):")
    results.append(cost_target())
    print(f"{sum(results)} of {len(results)} target groups pass")
    return 0 if all(results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
