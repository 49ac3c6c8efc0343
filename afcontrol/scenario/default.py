"""The default scenario of a robot alone: what ``afcontrol run ROBOT`` runs.

From a URDF path or an example-robot-data name this builds scenario data —
a start pose inside the limits, per-joint sines inside the position and
velocity limits, 20 % mass/inertia error, the URDF's friction, an
inertia-scaled disturbance and the tuned adaptive fuzzy controller with PD
gains α = β = 0.2/dt_control (:data:`GAIN_RATE`) — and
writes it as commented TOML (:mod:`afcontrol.scenario.toml_text`). The
scenario that runs is read back from that text by the normal loader, so the
``scenario.toml`` written next to the results is exactly what ran.
"""

from __future__ import annotations

import math
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from afcontrol.scenario.schema import Scenario, apply_overrides, scenario_from_dict
from afcontrol.scenario.toml_text import dumps

#: Controllers ``afcontrol compare ROBOT`` runs by default.
COMPARE_CONTROLLERS = ("adaptive_fuzzy", "robust", "computed_torque")
#: Largest sine amplitude: rad for revolute and continuous joints, m for prismatic ones.
MAX_AMPLITUDE = {"revolute": 0.25, "prismatic": 0.05}
#: Fraction of the distance to the nearer position limit a sine may use.
POSITION_SHARE = 0.5
#: Fraction of the velocity limit the sine's peak velocity may reach.
VELOCITY_SHARE = 0.5
#: A reference pose closer than this fraction of the range to a limit is replaced by mid-range.
POSE_MARGIN = 0.1
#: Phase of every joint's sine (rad): π/2, a cosine, so that the reference starts at rest.
START_PHASE = math.pi / 2
#: Control period of the default scenario (s); dt_sim is the same.
DT = 0.001
#: PD gains of eq. (9) for every controller: α = β = GAIN_RATE / dt_control (200 at 1 ms), the fastest error
#: dynamics the tuned preset's surface uses (λ ≤ surface_rate/dt = 0.2/dt); the paper's α = β = 100 capped its
#: λ at 0.9 α/(1 + p) = 75/s, too slow for a light joint with large URDF friction (xarm7's wrist: 3.8x instead
#: of 36x better than the baselines). The same gains for the baselines, so the comparison is of the laws.
GAIN_RATE = 0.2


def names_a_robot(argument: str) -> bool:
    """Whether a ``run``/``compare`` argument is a robot (URDF path or name) rather than a scenario file.

    A ``.urdf`` or ``.xml`` path is a robot; an existing file otherwise is a
    scenario; a missing ``.toml`` path is a (missing) scenario; anything else
    is a robot name.
    """
    from afcontrol.model import URDF_SUFFIXES

    suffix = Path(argument).suffix.lower()
    if suffix in URDF_SUFFIXES:
        return True
    return not os.path.isfile(argument) and suffix != ".toml"


def _floor(x: float, digits: int = 4) -> float:
    """x rounded down to ``digits`` decimals (so a bound computed from it still holds)."""
    return math.floor(x * 10 ** digits) / 10 ** digits


def start_pose(robot, has_reference: bool) -> np.ndarray:
    """Joint coordinates (nv,) to start from: the SRDF reference pose where there is one, else mid-range.

    With a reference (``has_reference``), a joint whose reference value lies
    within :data:`POSE_MARGIN` of its range from a limit (or outside the
    limits) starts at mid-range instead. Without one, every bounded joint
    starts at mid-range. Unbounded joints keep the reference value (0 without
    an SRDF).
    """
    ref = robot.coordinates(robot.q_ref)
    pose = ref.copy()
    for i, (lo, hi) in enumerate(zip(robot.lower, robot.upper)):
        if np.isfinite(lo) and np.isfinite(hi):
            margin = POSE_MARGIN * (hi - lo)
            if not (has_reference and lo + margin <= ref[i] <= hi - margin):
                pose[i] = 0.5 * (lo + hi)
    return pose


def sine_parameters(robot, pose) -> tuple[list, list, list]:
    """Amplitude, frequency (Hz) and phase (rad) per joint of sines around ``pose`` inside the limits.

    A_i = min(cap, 0.5 · distance to the nearer limit) (cap 0.25 rad, or
    0.05 m for a prismatic joint; continuous joints get the cap) and
    f_i = min(0.2 + 0.05 i, 0.5 · v_max / (2π A_i)), both rounded down, so
    that |q − pose| ≤ A_i and the peak speed 2π f_i A_i stays within half
    the velocity limit. φ_i = π/2 (:data:`START_PHASE`): q_d = pose + A cos(2π f t)
    starts at rest, so an arm at rest on q_d(0) starts with no error and no
    error rate (a reference moving at t = 0 kicks every controller with
    ė(0) = −q̇_d(0), a start-up transient that dominated the run's chattering).
    """
    amps, freqs, phases = [], [], []
    for i, j in enumerate(robot.joints):
        cap = MAX_AMPLITUDE["prismatic" if j.type.startswith("JointModelP") else "revolute"]
        room = min(pose[i] - robot.lower[i], robot.upper[i] - pose[i])
        a = _floor(min(cap, POSITION_SHARE * room))
        f = 0.2 + 0.05 * (i % 7)
        if a > 0 and np.isfinite(j.velocity):
            f = min(f, _floor(VELOCITY_SHARE * j.velocity / (2 * math.pi * a)))
        amps.append(a)
        freqs.append(round(f, 4))
        phases.append(START_PHASE)
    return amps, freqs, phases


def _files(name: str):
    from afcontrol.model import robot_files

    return robot_files(name)


def _srdf_has_rotors(name: str) -> bool:
    """Whether an example-robot-data robot's SRDF gives rotor parameters (then the armature is read from it)."""
    srdf = _files(name).srdf
    return bool(srdf) and "rotor_params" in Path(srdf).read_text(encoding="utf-8", errors="replace")


@dataclass(frozen=True)
class DefaultScenario:
    """Scenario data for a robot alone, and its commented TOML text.

    Attributes:
        data: The scenario as a mapping (what ``tomllib`` reads from :attr:`text`).
        text: The commented TOML.
    """

    data: dict
    text: str

    @property
    def name(self) -> str:
        return self.data["name"]

    def scenario(self, path) -> Scenario:
        """The scenario read back from :attr:`text`, as if loaded from ``path`` (where it will be written)."""
        return scenario_from_dict(tomllib.loads(self.text), path=str(path))


_COMMENTS = {
    "name": "Results go to results/<name> unless --out is given.",
    "robot": "source: a URDF path (written absolute) or an example-robot-data name.",
    "robot.armature": "Rotor inertia from the SRDF's rotor parameters (inertia x gear ratio^2),\n"
                      "in the model and the plant.",
    "robot.pose": "Pose (rad or m): the SRDF's reference pose where there is one and it lies inside the\n"
                  "limits, else the middle of the joint's range. The sines below oscillate around it.",
    "plant": "The true robot: the nominal model with 20 % more mass and inertia, the URDF's joint friction\n"
             "(<dynamics damping friction>, zero where the URDF gives none), and a sinusoidal disturbance\n"
             "scaled per joint by diag M0(q_ref), i.e. about 0.5 rad/s^2 on every joint.",
    "controller": "The tuned adaptive fuzzy controller (its settings are derived from this scenario), with the\n"
                  "PD gains alpha = beta = 0.2/dt_control of eq. (9) (the paper's 100 is too slow for light joints\n"
                  "with large friction).",
    "controller.baselines": "Used by `afcontrol compare` (and --controller): the paper's parameters with the\n"
                            "same PD gains as the tuned controller.",
    "trajectory": "One sine per joint around the pose: amplitude = min(0.25 rad (0.05 m prismatic),\n"
                  "half the distance to the nearer limit); 2*pi*frequency*amplitude <= half the velocity limit;\n"
                  "phase pi/2 (a cosine): the reference starts at rest, at pose + amplitude.",
    "initial": "Start on the reference, at rest: q(0) = q_d(0), zero velocity (= dq_d(0)).",
    "timing": "Seconds.",
}


def default_scenario(source: str, *, overrides: dict | None = None, robot=None, package_dirs=(),
                     missing_meshes: str | None = None) -> DefaultScenario:
    """The default scenario of a robot (see the module docstring).

    Args:
        source: A URDF path (written absolute) or an example-robot-data name.
        overrides: Dotted keys set in the data before it is written
            (``--set``), so the text holds them too.
        robot: The loaded :class:`~afcontrol.model.RobotModel` of ``source``
            (loaded here when not given).
        package_dirs: Extra ``package://`` folders (``--package-dir``), written
            absolute as ``robot.package_dirs``.
        missing_meshes: ``robot.missing_meshes`` to write (``--missing-meshes``);
            default the scenario key's default, ``"warn"``.
    """
    from afcontrol.model import is_robot_path, load_robot

    is_path = is_robot_path(source)
    src = str(Path(source).resolve()) if is_path else source
    dirs = [str(Path(d).resolve()) for d in package_dirs]
    if robot is None:
        robot = load_robot(src, package_dirs=dirs, missing_meshes=missing_meshes or "warn")
    pose = start_pose(robot, has_reference=not is_path and bool(_files(src).posture))
    amps, freqs, phases = sine_parameters(robot, pose)
    stem = Path(source).stem if is_path else source
    name = re.sub(r"[^A-Za-z0-9_.-]", "_", stem).strip(".") or "robot"
    gains = {"alpha": round(GAIN_RATE / DT, 6), "beta": round(GAIN_RATE / DT, 6)}
    data = {
        "name": name,
        "description": f"default scenario of {stem}: tuned adaptive fuzzy, 20 % error, URDF friction, "
                       f"inertia-scaled disturbance, sines inside the limits",
        "seed": 0,
        "robot": {"source": src, "pose": {j: round(float(v), 6) for j, v in zip(robot.joint_names, pose)}},
        "plant": {"disturbance_scale": "inertia",
                  "error": {"kind": "scale", "p": 0.2},
                  "friction": {"source": "urdf"},
                  "disturbance": [{"kind": "sinusoidal", "amplitude": 0.5, "frequency": 0.5, "phase": 1.0}]},
        "controller": {"name": "adaptive_fuzzy", "params": {"preset": "tuned", **gains},
                       "baselines": {"robust": {"preset": "paper", **gains},
                                     "computed_torque": {"preset": "paper", **gains}}},
        "trajectory": {"kind": "sinusoid", "amplitude": amps, "frequency": freqs, "phase": phases,
                       "offset": "pose"},
        "initial": {"q": "reference"},
        "timing": {"duration": 10.0, "dt_sim": DT, "dt_control": DT},
    }
    if dirs:
        data["robot"]["package_dirs"] = dirs
    if missing_meshes is not None:
        data["robot"]["missing_meshes"] = missing_meshes
    if not is_path and _srdf_has_rotors(src):
        data["robot"]["armature"] = "srdf"
    if overrides:
        data = apply_overrides(data, overrides, "--set")
    header = (f"afcontrol scenario generated for {stem} ({robot.nv} joints: {', '.join(robot.joint_names)}).\n"
              f"Rerun it as is with `afcontrol run <this file>`; edit it to make it yours\n"
              f"(every key is described in the README's scenario key table).")
    return DefaultScenario(data, dumps(data, _COMMENTS, header))
