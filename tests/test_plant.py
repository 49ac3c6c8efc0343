"""The true plant: parameter errors, friction, saturation, payloads, disturbances.

Mathematics checked: ScaleError(p) gives exactly M = (1 + p) M0 and
h = (1 + p) h0 (so ΔM = p M0, Δh = p h0 in eq. 3); random errors stay
physical (m > 0, inertia PSD with the triangle inequality); the forward
dynamics is q̈ = M⁻¹(sat(τ) + τ_d − h − b q̇ − c sgn q̇) (eq. 1 with friction);
a payload at the tip of link 2 equals the closed-form arm with m2 + payload;
the paper's disturbance is τ_d = [0.5 cos t, 0.5 sin t]; band-limited noise
has no power above its cutoff. And building a plant never changes the
nominal model.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import closed_form as cf
from afcontrol.errors import DimensionError, PhysicsError, UnknownNameError
from afcontrol.model.urdf_source import inertia_problem
from afcontrol.plant import (BandLimitedNoise, Constant, Friction, PaperDisturbance, Payload, Plant, RandomError,
                             ScaleError, Scaled, Sinusoidal, Step, Sum, Zero)
from conftest import raises_exactly, random_state

REL = 1e-10


def snapshot(robot):
    """Everything about the nominal model a plant could corrupt."""
    m = robot.model
    inertias = [(float(m.inertias[i].mass), m.inertias[i].lever.copy(), m.inertias[i].inertia.copy())
                for i in range(m.njoints)]
    q, v = robot.q_ref, np.linspace(-1.0, 1.0, robot.nv)
    return inertias, robot.mass_matrix(q), robot.bias(q, v), m.gravity.linear.copy()


def assert_same_snapshot(a, b):
    (ia, Ma, ha, ga), (ib, Mb, hb, gb) = a, b
    assert len(ia) == len(ib)
    for (ma, ca, Ia), (mb, cb, Ib) in zip(ia, ib):
        assert ma == mb
        np.testing.assert_array_equal(ca, cb)
        np.testing.assert_array_equal(Ia, Ib)
    np.testing.assert_array_equal(Ma, Mb)
    np.testing.assert_array_equal(ha, hb)
    np.testing.assert_array_equal(ga, gb)


def moving_inertias(model):
    return [model.inertias[i] for i in range(1, model.njoints)]


# -- parameter errors -------------------------------------------------------------------------
@pytest.mark.parametrize("p", [0.2, 0.5, -0.3])
def test_scale_error_scales_mass_matrix_and_bias(robot, p):
    plant = Plant(robot, error=ScaleError(p))
    rng = np.random.default_rng(11)
    for _ in range(25):
        q, v = random_state(robot, rng, spread=1.5)
        M0, h0 = robot.mass_matrix(q), robot.bias(q, v)
        np.testing.assert_allclose(plant.mass_matrix(q), (1 + p) * M0, rtol=REL, atol=REL * np.abs(M0).max())
        np.testing.assert_allclose(plant.bias(q, v), (1 + p) * h0, rtol=REL, atol=REL * np.abs(h0).max())
        # and therefore the gravity part too (v = 0)
        np.testing.assert_allclose(plant.bias(q, 0 * v), (1 + p) * robot.gravity(q), rtol=REL,
                                   atol=REL * np.abs(h0).max())


def test_scale_error_on_two_link_equals_closed_form_with_scaled_masses(two_link):
    plant = Plant(two_link, error=ScaleError(0.5))
    q, v = np.array([0.3, -1.1]), np.array([0.7, -0.4])
    np.testing.assert_allclose(plant.mass_matrix(q), cf.mass_matrix(q, m1=1.5, m2=1.5), rtol=1e-12)
    np.testing.assert_allclose(plant.bias(q, v), cf.bias(q, v, m1=1.5, m2=1.5), rtol=1e-12, atol=1e-12)


def _error_kinds(robot):
    tip = "link2" if robot.nv == 2 else "panda_hand_tcp"
    return [
        dict(),
        dict(error=ScaleError(0.5)),
        dict(error=ScaleError(-0.5)),
        dict(error=RandomError(mass=0.9, com=0.05, inertia=0.9), rng=np.random.default_rng(3)),
        dict(payloads=[Payload(tip, 2.0, offset=(0.1, 0.0, 0.0), radius=0.05)]),
        dict(error=ScaleError(0.2), payloads=[Payload(tip, 2.0, t_on=0.5)],
             friction=Friction(np.ones(robot.nv), np.ones(robot.nv)), disturbance=Constant(np.ones(robot.nv))),
    ]


def test_building_a_plant_never_changes_the_nominal_model(robot):
    before = snapshot(robot)
    for kwargs in _error_kinds(robot):
        plant = Plant(robot, **kwargs)
        assert plant.model is not robot.model
        # use the plant hard: events, dynamics, reset
        q, v = robot.q_ref, np.ones(robot.nv)
        plant.acceleration(q, v, np.zeros(robot.nv))
        plant.apply_events(10.0)
        plant.mass_matrix(q)
        plant.reset()
        assert_same_snapshot(before, snapshot(robot))


def test_exact_plant_equals_the_nominal_model(robot):
    plant = Plant(robot)
    rng = np.random.default_rng(5)
    for _ in range(10):
        q, v = random_state(robot, rng)
        np.testing.assert_array_equal(plant.mass_matrix(q), robot.mass_matrix(q))
        np.testing.assert_array_equal(plant.bias(q, v), robot.bias(q, v))


def _inertia_arrays(model):
    return [(I.mass, I.lever.copy(), I.inertia.copy()) for I in moving_inertias(model)]


def test_random_error_is_reproducible_from_the_seed(panda):
    err = RandomError(mass=0.3, com=0.02, inertia=0.3)
    a = Plant(panda, error=err, rng=np.random.default_rng(7))
    b = Plant(panda, error=err, rng=np.random.default_rng(7))
    c = Plant(panda, error=err, rng=np.random.default_rng(8))
    for (ma, la, Ia), (mb, lb, Ib) in zip(_inertia_arrays(a.model), _inertia_arrays(b.model)):
        assert ma == mb
        np.testing.assert_array_equal(la, lb)
        np.testing.assert_array_equal(Ia, Ib)
    q = panda.q_ref
    np.testing.assert_array_equal(a.mass_matrix(q), b.mass_matrix(q))
    assert not np.allclose(a.mass_matrix(q), c.mass_matrix(q), rtol=1e-6)
    masses_a = [m for m, _, _ in _inertia_arrays(a.model)]
    masses_c = [m for m, _, _ in _inertia_arrays(c.model)]
    assert masses_a != masses_c
    # and it really differs from the nominal model
    assert not np.allclose(a.mass_matrix(q), panda.mass_matrix(q), rtol=1e-3)


def test_random_error_stays_physical_with_large_bounds(panda):
    err = RandomError(mass=0.9, com=0.1, inertia=0.9)
    nominal = _inertia_arrays(panda.model)
    ratios = []
    for seed in range(150):
        model = err.apply(panda.model, np.random.default_rng(seed))
        for (m0, c0, I0), I in zip(nominal, moving_inertias(model)):
            assert np.isfinite(I.mass) and I.mass > 0
            ratios.append(I.mass / m0)
            assert np.all(np.abs(I.lever - c0) <= 0.1 + 1e-15)
            np.testing.assert_array_equal(I.inertia, I.inertia.T)
            ev = np.linalg.eigvalsh(I.inertia)
            tol = 1e-12 * max(ev[-1], 1e-300)
            assert ev[0] >= -tol, ev
            assert ev[0] + ev[1] >= ev[2] - tol, ev
            assert inertia_problem(I.inertia) == ""
    ratios = np.array(ratios)
    # mass × (1 + U(-0.9, 0.9)): inside the bounds and spread over most of them
    assert ratios.min() >= 0.1 and ratios.max() <= 1.9
    assert ratios.min() < 0.2 and ratios.max() > 1.8
    # the Plant accepts every one of them (check_physical) and its M is SPD
    plant = Plant(panda, error=err, rng=np.random.default_rng(149))
    assert np.linalg.eigvalsh(plant.mass_matrix(panda.q_ref))[0] > 0


def test_random_error_perturbs_the_inertia_eigenvalues_within_bounds(panda):
    """I' = tr(Σ')·1 − Σ' with Σ' = R diag(w (1 + U(−b, b))) Rᵀ, then scaled with the mass."""
    b = 0.5
    err = RandomError(mass=0.4, com=0.0, inertia=b)
    model = err.apply(panda.model, np.random.default_rng(2))
    for I0, I in zip(moving_inertias(panda.model), moving_inertias(model)):
        fm = I.mass / I0.mass
        np.testing.assert_array_equal(I.lever, I0.lever)  # com = 0: no offset
        sig0 = np.sort(np.linalg.eigvalsh(0.5 * np.trace(I0.inertia) * np.eye(3) - I0.inertia))
        sig = np.sort(np.linalg.eigvalsh(0.5 * np.trace(I.inertia / fm) * np.eye(3) - I.inertia / fm))
        assert np.all(sig >= (1 - b) * sig0 - 1e-12) and np.all(sig <= (1 + b) * sig0 + 1e-12)


def test_random_error_needs_an_explicit_generator(two_link):
    with raises_exactly(TypeError, "RandomError.apply needs an explicit numpy Generator rng "
                                   "(np.random.default_rng(seed))"):
        Plant(two_link, error=RandomError())


@pytest.mark.parametrize("kwargs, message", [
    (dict(mass=1.0), "random mass error bound must be in [0, 1) so that it stays physical, got 1.0"),
    (dict(inertia=1.5), "random inertia error bound must be in [0, 1) so that it stays physical, got 1.5"),
    (dict(mass=-0.1), "random mass error bound must be in [0, 1) so that it stays physical, got -0.1"),
    (dict(com=-0.01), "random com error bound must be finite and >= 0 (m), got -0.01"),
])
def test_random_error_rejects_bad_bounds(kwargs, message):
    with raises_exactly(PhysicsError, message):
        RandomError(**kwargs)


def test_scale_error_rejects_non_physical_p():
    with raises_exactly(PhysicsError, "parameter error p = -1.5 would make every mass non-positive "
                                      "(1 + p = -0.5); p must be > -1"):
        ScaleError(-1.5)
    with raises_exactly(PhysicsError, "parameter error p = -1 would make every mass non-positive "
                                      "(1 + p = 0); p must be > -1"):
        ScaleError(-1.0)
    with raises_exactly(PhysicsError, "parameter error p must be finite, got nan"):
        ScaleError(float("nan"))


# -- forward dynamics -------------------------------------------------------------------------
def test_aba_inverts_the_plants_inverse_dynamics(robot):
    plant = Plant(robot, error=ScaleError(0.3))
    rng = np.random.default_rng(21)
    for _ in range(20):
        q, v = random_state(robot, rng, spread=1.0)
        a = rng.uniform(-5, 5, robot.nv)
        tau = plant.inverse_dynamics(q, v, a)
        np.testing.assert_allclose(plant.acceleration(q, v, tau), a, rtol=1e-9, atol=1e-8)
        # and the plant's inverse dynamics is M a + h
        np.testing.assert_allclose(tau, plant.mass_matrix(q) @ a + plant.bias(q, v), rtol=1e-10,
                                   atol=1e-10 * np.abs(tau).max())


@pytest.mark.parametrize("smoothing", [0.0, 0.2])
def test_acceleration_with_friction_and_disturbance_by_hand(robot, smoothing):
    n = robot.nv
    rng = np.random.default_rng(4)
    b, c = rng.uniform(0.1, 2.0, n), rng.uniform(0.1, 3.0, n)
    plant = Plant(robot, error=ScaleError(-0.2), friction=Friction(b, c, smoothing))
    for k in range(15):
        q, v = random_state(robot, rng)
        if k == 0:
            v[0] = 0.0  # sgn(0) = 0: no Coulomb torque on a joint at rest
        tau, tau_d = rng.uniform(-10, 10, n), rng.uniform(-3, 3, n)
        s = np.sign(v) if smoothing == 0 else np.tanh(v / smoothing)
        rhs = tau + tau_d - plant.bias(q, v) - b * v - c * s
        expected = np.linalg.solve(plant.mass_matrix(q), rhs)
        np.testing.assert_allclose(plant.acceleration(q, v, tau, tau_d), expected, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(plant.friction.torque(v), b * v + c * s, rtol=1e-15)


def test_friction_from_urdf_and_validation(two_link):
    f = Friction.from_urdf(two_link)
    np.testing.assert_array_equal(f.viscous, [0.0, 0.0])
    with raises_exactly(DimensionError, "friction: viscous has shape (2,) but coulomb has shape (3,)"):
        Friction([1.0, 1.0], [1.0, 1.0, 1.0])
    with raises_exactly(PhysicsError, "friction: coulomb coefficients must be finite and >= 0, got [1.0, -1.0]"):
        Friction([1.0, 1.0], [1.0, -1.0])
    with raises_exactly(DimensionError, "friction has 3 joints, the robot has 2"):
        Plant(two_link, friction=Friction.none(3))


def test_torque_limits_saturate(robot):
    n = robot.nv
    limit = np.linspace(2.0, 8.0, n)
    plant = Plant(robot, torque_limit=limit)
    assert plant.has_torque_limit
    inside = 0.5 * limit * np.where(np.arange(n) % 2, 1, -1)
    np.testing.assert_array_equal(plant.applied_torque(inside), inside)
    big = 1e6 * np.where(np.arange(n) % 2, 1, -1)
    np.testing.assert_array_equal(plant.applied_torque(big), limit * np.sign(big))
    q, v = robot.q_ref, np.full(n, 0.3)
    np.testing.assert_array_equal(plant.acceleration(q, v, big), plant.acceleration(q, v, limit * np.sign(big)))
    np.testing.assert_allclose(plant.acceleration(q, v, inside),
                               np.linalg.solve(plant.mass_matrix(q), inside - plant.bias(q, v)), rtol=1e-9, atol=1e-9)
    # no limit: nothing is clipped
    free = Plant(robot)
    assert not free.has_torque_limit
    np.testing.assert_array_equal(free.applied_torque(big), big)
    assert not np.allclose(free.acceleration(q, v, big), plant.acceleration(q, v, big))


def test_torque_limit_from_urdf_and_validation(two_link):
    np.testing.assert_array_equal(Plant(two_link, torque_limit="urdf").torque_limit, [1000.0, 1000.0])
    with raises_exactly(DimensionError, "torque_limit has shape (3,), expected (2,)"):
        Plant(two_link, torque_limit=[1.0, 2.0, 3.0])
    with raises_exactly(PhysicsError, "torque limits must be positive and finite (N·m), got [1.0, 0.0]"):
        Plant(two_link, torque_limit=[1.0, 0.0])
    with raises_exactly(PhysicsError, "torque_limit must be 'urdf', a list of 2 positive numbers or none, "
                                      "got 'URDF'"):
        Plant(two_link, torque_limit="URDF")


# -- payloads ---------------------------------------------------------------------------------
def test_payload_is_attached_at_t_on_and_removed_by_reset(two_link):
    plant = Plant(two_link, payloads=[Payload("link2", 0.5, offset=(1.0, 0.0, 0.0), t_on=1.0)])
    q, v = np.array([0.4, -0.8]), np.array([0.3, 1.2])

    def total_mass():
        return sum(I.mass for I in moving_inertias(plant.model))

    def unchanged():
        assert total_mass() == pytest.approx(2.0, abs=1e-15)
        np.testing.assert_array_equal(plant.mass_matrix(q), two_link.mass_matrix(q))
        np.testing.assert_array_equal(plant.bias(q, v), two_link.bias(q, v))
        assert plant.next_event_time == 1.0

    assert plant.event_times == (1.0,)
    unchanged()
    assert plant.apply_events(0.999) == []
    unchanged()
    assert plant.apply_events(1.0) == ["payload of 0.5 kg attached to 'link2' at t = 1.000 s"]
    assert total_mass() == pytest.approx(2.5, abs=1e-15)
    assert plant.next_event_time == np.inf
    # a point mass at link 2's tip: the closed-form arm with m2 = 1.5 kg
    M = plant.mass_matrix(q)
    assert not np.allclose(M, two_link.mass_matrix(q))
    np.testing.assert_allclose(M, cf.mass_matrix(q, m2=1.5), rtol=1e-12)
    np.testing.assert_allclose(plant.bias(q, v), cf.bias(q, v, m2=1.5), rtol=1e-12, atol=1e-12)
    assert plant.apply_events(5.0) == []  # attached once only
    assert total_mass() == pytest.approx(2.5, abs=1e-15)
    plant.reset()
    unchanged()
    assert two_link.total_mass == 2.0


def test_payload_from_the_start_on_a_frame_and_with_a_scale_error(two_link):
    # the "tool" frame sits at link 2's tip; t_on = 0 attaches at construction (and again after reset)
    plant = Plant(two_link, error=ScaleError(0.2), payloads=[Payload("tool", 0.3, radius=0.1)])
    assert plant.event_times == ()
    q = np.array([-0.2, 0.9])
    I_sphere = 0.4 * 0.3 * 0.1 ** 2  # a solid sphere about its centre, one axis
    expected = cf.mass_matrix(q, m1=1.2, m2=1.5) + I_sphere * np.ones((2, 2))
    np.testing.assert_allclose(plant.mass_matrix(q), expected, rtol=1e-12)
    plant.reset()
    np.testing.assert_allclose(plant.mass_matrix(q), expected, rtol=1e-12)


def test_payload_on_panda_adds_its_mass(panda):
    plant = Plant(panda, payloads=[Payload("panda_hand_tcp", 1.5, t_on=0.2)])
    m0 = sum(I.mass for I in moving_inertias(plant.model))
    M0 = plant.mass_matrix(panda.q_ref)
    plant.apply_events(0.2)
    assert sum(I.mass for I in moving_inertias(plant.model)) == pytest.approx(m0 + 1.5, rel=1e-14)
    assert np.abs(plant.mass_matrix(panda.q_ref) - M0).max() > 1e-2
    plant.reset()
    np.testing.assert_array_equal(plant.mass_matrix(panda.q_ref), M0)


def test_payload_errors(two_link):
    with raises_exactly(UnknownNameError, "payload link 'lnk2' does not exist (did you mean 'link2', 'link1'?)"):
        Plant(two_link, payloads=[Payload("lnk2", 1.0)])
    with raises_exactly(UnknownNameError, "payload link 'gripper' does not exist"):
        Plant(two_link, payloads=[Payload("gripper", 1.0)])
    with raises_exactly(PhysicsError, "payload link 'base_link' is fixed to the world; attach it to a moving link"):
        Plant(two_link, payloads=[Payload("base_link", 1.0)])
    with raises_exactly(PhysicsError, "payload mass must be positive and finite (kg), got 0.0"):
        Payload("link2", 0.0)
    with raises_exactly(PhysicsError, "payload t_on must be finite and >= 0 (s), got -1.0"):
        Payload("link2", 1.0, t_on=-1.0)


# -- disturbances -----------------------------------------------------------------------------
def test_paper_disturbance():
    t = np.linspace(0.0, 20.0, 101)
    d = PaperDisturbance().sample(t)
    assert d.shape == (101, 2)
    np.testing.assert_array_equal(d, np.stack([0.5 * np.cos(t), 0.5 * np.sin(t)], axis=1))
    np.testing.assert_array_equal(PaperDisturbance().sample(0.0), [[0.5, 0.0]])


def test_step_constant_zero_sinusoidal_sum():
    step = Step([1.0, -2.0], t_on=0.5)
    np.testing.assert_array_equal(step.sample([0.0, 0.4999, 0.5, 3.0]),
                                  [[0.0, 0.0], [0.0, 0.0], [1.0, -2.0], [1.0, -2.0]])
    np.testing.assert_array_equal(Zero(3).sample(np.arange(4.0)), np.zeros((4, 3)))
    np.testing.assert_array_equal(Constant([1.0, 2.0]).sample([0.0, 7.0]), [[1.0, 2.0], [1.0, 2.0]])
    t = np.linspace(0, 3, 31)
    s = Sinusoidal([1.0, 2.0], [0.5, 2.0], [0.0, 0.3])
    np.testing.assert_allclose(s.sample(t), np.stack([np.sin(np.pi * t), 2 * np.sin(4 * np.pi * t + 0.3)], axis=1),
                               rtol=1e-14, atol=1e-14)
    total = PaperDisturbance() + Constant([1.0, 2.0]) + step
    assert isinstance(total, Sum) and len(total.parts) == 3
    np.testing.assert_allclose(total.sample(t), PaperDisturbance().sample(t) + [1.0, 2.0] + step.sample(t),
                               rtol=0, atol=1e-15)


def test_scaled_multiplies_per_joint():
    t = np.linspace(0.0, 5.0, 51)
    base = PaperDisturbance()
    np.testing.assert_array_equal(Scaled(base, [2.0, -3.0]).sample(t), base.sample(t) * [2.0, -3.0])
    np.testing.assert_array_equal(Scaled(base, 4.0).sample(t), 4.0 * base.sample(t))  # a scalar applies to all


def test_band_limited_noise():
    kw = dict(std=[0.3, 1.0], cutoff=5.0)
    dt = 0.02  # Nyquist 25 Hz, five times the cutoff
    t = np.arange(0.0, 500.0, dt)
    x = BandLimitedNoise(**kw, seed=3).sample(t)
    assert x.shape == (t.size, 2)
    np.testing.assert_array_equal(x, BandLimitedNoise(**kw, seed=3).sample(t))  # reproducible
    assert np.abs(x - BandLimitedNoise(**kw, seed=4).sample(t)).max() > 0.1
    # zero mean, the requested standard deviation
    np.testing.assert_allclose(x.mean(axis=0), 0.0, atol=0.02 * 1.0)
    np.testing.assert_allclose(x.std(axis=0), [0.3, 1.0], rtol=0.05)
    # no power above the cutoff (Hann window against leakage), most of it spread below
    power = np.abs(np.fft.rfft(x * np.hanning(t.size)[:, None], axis=0)) ** 2
    f = np.fft.rfftfreq(t.size, dt)
    above = power[f > 1.02 * kw["cutoff"]].sum(axis=0) / power.sum(axis=0)
    assert np.all(above < 1e-10), above
    upper_half = power[(f > 2.5) & (f <= 5.0)].sum(axis=0) / power.sum(axis=0)
    assert np.all(upper_half > 0.3), upper_half
    # evaluated at any time, in any order
    np.testing.assert_allclose(BandLimitedNoise(**kw, seed=3).sample(t[::-1][:10]), x[::-1][:10], rtol=1e-12,
                               atol=1e-12)


def test_disturbance_sizes_are_checked(two_link):
    with raises_exactly(DimensionError, "disturbance scale has 3 entries, expected 2 (one per joint)"):
        Scaled(PaperDisturbance(), [1.0, 2.0, 3.0])
    with raises_exactly(DimensionError, "sinusoidal disturbance frequency has 3 entries, expected 2 (one per joint)"):
        Sinusoidal([1.0, 2.0], [1.0, 2.0, 3.0])
    with raises_exactly(DimensionError, "constant disturbance value must be a vector, got shape (2, 2)"):
        Constant(np.ones((2, 2)))
    with raises_exactly(DimensionError, "disturbances to add act on different joint counts: [2, 3]"):
        PaperDisturbance() + Zero(3)
    with raises_exactly(DimensionError, "disturbance acts on 3 joints, the robot has 2"):
        Plant(two_link, disturbance=Constant([1.0, 2.0, 3.0]))
    with raises_exactly(PhysicsError, "noise cutoff must be positive and finite (Hz), got 0.0"):
        BandLimitedNoise([1.0], 0.0, seed=1)
    with raises_exactly(PhysicsError, "step disturbance t_on must be finite and >= 0 (s), got -0.5"):
        Step([1.0], t_on=-0.5)


def test_plant_to_dict_and_repr(two_link):
    plant = Plant(two_link, error=ScaleError(0.2), disturbance=PaperDisturbance(),
                  payloads=[Payload("link2", 0.5, t_on=1.0)])
    import json

    d = json.loads(json.dumps(plant.to_dict()))
    assert d["error"] == {"kind": "ScaleError", "p": 0.2}
    assert d["disturbance"] == {"kind": "paper"}
    assert d["payloads"][0]["link"] == "link2" and d["payloads"][0]["t_on"] == 1.0
    assert "Plant('two_link'" in repr(plant)


def test_plant_has_its_own_data(two_link):
    plant = Plant(two_link)
    assert plant.data is not two_link.data
    # evaluating the plant does not disturb the nominal data's results
    q = np.array([0.1, 0.2])
    M0 = two_link.mass_matrix(q)
    plant.mass_matrix(np.array([1.0, -1.0]))
    np.testing.assert_array_equal(two_link.data.M, pin.crba(two_link.model, two_link.model.createData(), q))
    np.testing.assert_array_equal(M0, two_link.mass_matrix(q))
