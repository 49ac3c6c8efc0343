"""The paper's section 4 cases as scenario data (also shipped as scripts/scenarios/paper_*.toml)."""

from __future__ import annotations

import json
from pathlib import Path

#: Where the repository's two-link URDF is (the scenario files use a relative path).
REPO_URDF = Path(__file__).resolve().parents[2] / "urdf" / "two_link.urdf"


def paper_scenario(name: str, controller: str, p: float, gain: float, description: str) -> dict:
    """One case: the 2-link arm, mass/inertia error (1 + p), τ_d = [0.5 cos t, 0.5 sin t], 10 s, RK4 at 1 kHz."""
    return {
        "name": name,
        "description": description,
        "seed": 0,
        "robot": {"source": "../../urdf/two_link.urdf"},
        "plant": {"error": {"kind": "scale", "p": p}, "disturbance": [{"kind": "paper"}]},
        "controller": {"name": controller, "params": {"preset": "paper", "alpha": gain, "beta": gain}},
        "trajectory": {"kind": "paper"},
        "initial": {"q": [0.0, 0.0], "v": [0.0, 0.0]},
        "timing": {"duration": 10.0, "dt_sim": 0.001, "dt_control": 0.001, "integrator": "rk4"},
    }


#: The step loop of ``afcontrol paper``'s runs, "beyond the paper" included (:func:`afcontrol.simulation.simulate`'s
#: ``step``): the Python loop. Its eight cases take about 2 s on either loop, and from an empty numba cache the
#: compiled loop would first compile about 25 s of CPU (its step, leaves and laws) against about 10 s for these:
#: the command's cold start (≤ 10 s) is worth more than 1 s of its warm run. Every number is the Python loop's,
#: bit for bit as before (the loops agree to 1e-9, but the "with sensors" rows quantize the readings, and a
#: reading at a quantization step's edge turns a rounding difference into a different run).
PAPER_STEP = "python"

#: name -> (controller, p, alpha = beta, figure panel, description)
PAPER_CASES = {
    "paper_afc_20": ("adaptive_fuzzy", 0.2, 100.0, "Fig. 4(a,b)", "adaptive fuzzy, 20 % error, alpha = beta = 100"),
    "paper_afc_50": ("adaptive_fuzzy", 0.5, 100.0, "Fig. 4(c,d)", "adaptive fuzzy, 50 % error, alpha = beta = 100"),
    "paper_afc_50_a500": ("adaptive_fuzzy", 0.5, 500.0, "Fig. 4(e,f)", "adaptive fuzzy, 50 % error, alpha = beta = 500"),
    "paper_robust_20": ("robust", 0.2, 100.0, "Fig. 5(a,b)", "robust, 20 % error, alpha = beta = 100"),
    "paper_robust_50": ("robust", 0.5, 100.0, "Fig. 5(c,d)", "robust, 50 % error, alpha = beta = 100"),
    "paper_robust_50_a200": ("robust", 0.5, 200.0, "Fig. 5(e,f)", "robust, 50 % error, alpha = beta = 200"),
    "paper_ct_20": ("computed_torque", 0.2, 100.0, "reference", "computed torque, 20 % error, alpha = beta = 100"),
    "paper_ct_50": ("computed_torque", 0.5, 100.0, "reference", "computed torque, 50 % error, alpha = beta = 100"),
}


def paper_scenarios() -> dict[str, dict]:
    """All cases as scenario mappings (paths relative to scripts/scenarios/)."""
    return {name: paper_scenario(name, c, p, g, d) for name, (c, p, g, _, d) in PAPER_CASES.items()}


def case_scenario(data: dict):
    """The :class:`~afcontrol.scenario.Scenario` of one case's data, on the repository's two-link URDF."""
    from afcontrol.scenario import scenario_from_dict

    data = json.loads(json.dumps(data))
    if REPO_URDF.is_file():
        data["robot"]["source"] = str(REPO_URDF)
        return scenario_from_dict(data, path=None)
    raise FileNotFoundError(f"the two-link URDF is missing: {REPO_URDF}")
