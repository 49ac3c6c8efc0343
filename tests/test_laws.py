"""Each controller law written once: a batch equals single runs for every registered controller and parameter.

The test walks the registry: every registered controller, every constructor
parameter set to a value that is not its default (from :data:`NON_DEFAULT`,
which must name every parameter: a new one fails here until it is given a
value), batched (:func:`afcontrol.batch.simulate_batch`, the compiled step)
against single runs on the Python loop (:func:`afcontrol.simulation.simulate` with ``step="python"``, the
controller's ``compute``) to 1e-9 on every logged array and diagnostic. A parameter the
batch did not carry would make them differ.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from afcontrol.batch import simulate_batch
from afcontrol.simulation.members import check_controllers
from afcontrol.controllers import REGISTRY, make_controller
from afcontrol.controllers.base import DiagLayout
from afcontrol.controllers.laws import LAWS, law_code
from afcontrol.errors import SimulationError
from afcontrol.fuzzy import GaussianSets
from afcontrol.plant import Friction, PaperDisturbance, Plant, ScaleError
from afcontrol.simulation import JOINT_FIELDS, Timing, simulate
from afcontrol.trajectories import PaperTrajectory
from conftest import raises_exactly

DT = 0.001
_SETS = GaussianSets(np.linspace(-0.6, 0.6, 5), 0.15)

#: For each registered controller and constructor parameter: keyword arguments that set it to a non-default value
#: (with what that value needs, e.g. a boundary layer for a smooth switching function).
NON_DEFAULT = {
    "adaptive_fuzzy": {
        "alpha": {"alpha": [80.0, 120.0]}, "beta": {"beta": 60.0}, "Q": {"Q": 3.0}, "sigma1": {"sigma1": 0.3},
        "sigma2": {"sigma2": 2.0}, "d0": {"d0": 0.1}, "k_sl": {"k_sl": [1.5, 3.0]}, "eta1": {"eta1": 2.0},
        "eta2": {"eta2": 1.0}, "layout": {"layout": "per_joint"}, "q_sets": {"q_sets": _SETS},
        "qd_sets": {"qd_sets": [_SETS, GaussianSets.paper()]}, "qdd_sets": {"qdd_sets": _SETS},
        "switching": {"switching": "sat", "mu": 0.05}, "mu": {"switching": "tanh", "mu": [0.02, 0.1]},
        "qdd_source": {"qdd_source": "backward_difference"}, "adapt": {"adapt": False},
        "max_rules": {"max_rules": 1000}, "qd_source": {"qd_source": "reference"},
        # a layer thin enough that δ leaves it at start-up (q0s have an error): both zones of the test run
        "adapt_zone": {"adapt_zone": "layer", "switching": "sat", "mu": 0.002},
    },
    "robust": {"alpha": {"alpha": 70.0}, "beta": {"beta": [80.0, 150.0]}, "Q": {"Q": 0.5}, "rho": {"rho": 4.0},
               "gamma": {"gamma": 0.05}},
    "computed_torque": {"alpha": {"alpha": [60.0, 90.0]}, "beta": {"beta": 150.0}},
    "pd_gravity": {"kp": {"kp": [300.0, 80.0]}, "kd": {"kd": [20.0, 5.0]}},
    # Λ = 10 and a small Γ: the derived ones are tuned for no initial error (q0s have one)
    "slotine_li": {"lam": {"lam": [8.0, 12.0]}, "kd": {"kd": [30.0, 10.0], "lam": 10.0, "gamma": 0.5},
                   "gamma": {"gamma": 0.5, "lam": 10.0}, "viscous": {"viscous": True, "lam": 10.0, "gamma": 0.5},
                   "coulomb": {"coulomb": True, "lam": 10.0, "gamma": 0.5},
                   "coulomb_smoothing": {"coulomb": True, "coulomb_smoothing": 0.05, "lam": 10.0, "gamma": 0.5},
                   "projection": {"projection": True, "lam": 10.0, "gamma": 5.0},  # it clips θ̂ here
                   "adapt": {"adapt": False, "lam": 10.0}},
}


def _cases():
    for name, cls in sorted(REGISTRY.items()):
        if law_code(cls) < 0:
            continue
        params = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "robot", "dt")]
        for p in params:
            yield name, p


def test_every_registered_parameter_has_a_non_default_value():
    for name, cls in REGISTRY.items():
        if law_code(cls) < 0:
            continue
        sig = inspect.signature(cls.__init__).parameters
        params = {p for p in sig if p not in ("self", "robot", "dt")}
        assert set(NON_DEFAULT.get(name, {})) == params, f"{name}: give NON_DEFAULT a value for each parameter"
        for p, kwargs in NON_DEFAULT[name].items():
            assert kwargs[p] is not sig[p].default and kwargs[p] != sig[p].default


def _max_diff(a, b) -> float:
    def d(x, y):
        assert x.shape == y.shape
        return float((np.abs(x - y) / np.maximum(1.0, np.abs(y))).max()) if x.size else 0.0

    worst = d(a.t, b.t)
    for field in JOINT_FIELDS:
        worst = max(worst, d(getattr(a, field), getattr(b, field)))
    assert set(a.diagnostics) == set(b.diagnostics)
    for key in a.diagnostics:
        worst = max(worst, d(a.diagnostics[key], b.diagnostics[key]))
    return worst


@pytest.mark.parametrize("name, param", list(_cases()))
def test_batch_equals_single_runs_for_every_parameter(two_link, name, param):
    kwargs = NON_DEFAULT[name][param]
    traj, timing = PaperTrajectory(), Timing(0.25, DT)
    plants = [Plant(two_link, error=ScaleError(p), disturbance=PaperDisturbance(),
                    friction=Friction(np.full(2, 0.1), np.full(2, 0.05), 0.05)) for p in (0.2, 0.5)]
    q0s = [[0.05, -0.02], [-0.03, 0.04]]
    controllers = [make_controller(name, two_link, DT, **kwargs) for _ in plants]
    batched = simulate_batch(two_link, plants, controllers, traj, timing, q0s=q0s, progress=False)
    for b, (plant, rb) in enumerate(zip(plants, batched)):
        single = make_controller(name, two_link, DT, **kwargs)
        rs = simulate(two_link, plant, single, traj, timing, q0=q0s[b], progress=False, step="python")
        assert rb.success and rs.success
        assert rb.metadata["controller"] == rs.metadata["controller"]
        assert _max_diff(rb, rs) < 1e-9
        assert np.abs(controllers[b].diag - single.diag).max() < 1e-9  # the final controller state too
        assert np.abs(rs.tau).max() > 0


def test_batch_equals_single_runs_for_the_coupled_layout(two_link):
    """The coupled layout (n(2n − 1) groups of two inputs, :func:`afcontrol.fuzzy.rulebase.layout_groups`) runs the
    one compiled law: batched = single to 1e-9, and it learns (θ moves on every group)."""
    kwargs = {"layout": "coupled", "q_sets": _SETS, "qd_sets": [_SETS, GaussianSets.paper()], "eta1": 5.0,
              "eta2": 5.0, "switching": "sat", "mu": 0.05}
    traj, timing = PaperTrajectory(), Timing(0.25, DT)
    plants = [Plant(two_link, error=ScaleError(p), disturbance=PaperDisturbance()) for p in (0.2, 0.5)]
    q0s = [[0.05, -0.02], [-0.03, 0.04]]
    controllers = [make_controller("adaptive_fuzzy", two_link, DT, **kwargs) for _ in plants]
    assert controllers[0].theta1.shape == (6, 25, 1) and controllers[0].rules2.n_active_rules == 150
    batched = simulate_batch(two_link, plants, controllers, traj, timing, q0s=q0s, progress=False)
    for b, (plant, rb) in enumerate(zip(plants, batched)):
        single = make_controller("adaptive_fuzzy", two_link, DT, **kwargs)
        rs = simulate(two_link, plant, single, traj, timing, q0=q0s[b], progress=False, step="python")
        assert rb.success and rs.success
        assert _max_diff(rb, rs) < 1e-9
        assert np.abs(controllers[b].diag - single.diag).max() < 1e-9
        assert np.all(np.abs(single.theta1).sum(axis=(1, 2)) > 0)


def test_every_compiled_law_is_a_registered_controllers():
    assert sorted(law_code(cls) for cls in REGISTRY.values() if law_code(cls) >= 0) == list(range(len(LAWS)))


def test_diag_layout_is_the_declared_one(two_link):
    for name, cls in REGISTRY.items():
        c = make_controller(name, two_link, DT)
        assert c.diag_layout == {k: (cls.DIAG.offset(k)[0] * 2 + cls.DIAG.offset(k)[1], shape)
                                 for k, shape in cls.DIAG.entries(2).items()}
        assert c.diag.size == cls.DIAG.size(2)


def test_diag_layout_offsets():
    lay = DiagLayout(("e", "de"), ("norm",))
    assert (lay.offset("e"), lay.offset("de"), lay.offset("norm"), lay.size(3)) == ((0, 0), (1, 0), (2, 0), 7)
    assert lay.entries(3) == {"e": (3,), "de": (3,), "norm": ()}


def test_a_controller_without_compiled_law_is_refused_by_the_batch(two_link):
    class PythonLaw(type(make_controller("computed_torque", two_link, DT))):
        law = None

    with raises_exactly(SimulationError, "batched simulation does not support PythonLaw; supported: "
                                         "AdaptiveFuzzyController, ComputedTorque, PDGravity, RobustController, SlotineLi"):
        check_controllers([PythonLaw(two_link, DT)], two_link)
