"""A scenario's [sensing] and [actuation] as a :class:`~afcontrol.simulation.sensing.Sensing` (or None: ideal)."""

from __future__ import annotations

import math

import numpy as np

from afcontrol.errors import ConfigError
from afcontrol.model import RobotModel
from afcontrol.scenario.parts import joint_vector
from afcontrol.scenario.schema import Scenario, _describe
from afcontrol.simulation.sensing import MAX_BITS, Sensing


def _resolution(sc: Scenario, robot: RobotModel) -> np.ndarray:
    """Δ_q per joint (n,) from sensing.encoder_bits (revolute joints: 2π / 2^bits) or sensing.position_resolution."""
    s, n, o = sc.sensing, robot.nv, sc.origin
    if s.encoder_bits is not None and s.position_resolution is not None:
        raise ConfigError(f"{o}: sensing.encoder_bits and sensing.position_resolution both set the encoder "
                          f"resolution; give one")
    if s.position_resolution is not None:
        return joint_vector(s.position_resolution, n, o, "sensing.position_resolution")
    if s.encoder_bits is None:
        return np.zeros(n)
    bits = s.encoder_bits if isinstance(s.encoder_bits, list) else [s.encoder_bits] * n
    if len(bits) != n or not all(isinstance(b, int) and not isinstance(b, bool) and 1 <= b <= MAX_BITS
                                 for b in bits):
        raise ConfigError(f"{o}: sensing.encoder_bits must be a whole number of bits from 1 to {MAX_BITS}, or a "
                          f"list of {n} (one per joint), got {_describe(s.encoder_bits)}")
    prismatic = [j.name for j in robot.joints if j.type.startswith("JointModelP")]
    if prismatic:
        raise ConfigError(f"{o}: sensing.encoder_bits gives 2π / 2^bits rad, for revolute joints; "
                          f"{prismatic[0]!r} is prismatic: give sensing.position_resolution (m) instead")
    return np.array([2.0 * math.pi / 2.0 ** b for b in bits])


def sensing_seed(seed: int) -> int:
    """The noise seed of a scenario seed: the third stream of ``SeedSequence(seed)`` (the plant has the first two)."""
    return int(np.random.SeedSequence(seed).spawn(3)[2].generate_state(1)[0])


def build_sensing(sc: Scenario, robot: RobotModel, dt_control: float) -> Sensing | None:
    """The measurement and actuation model of [sensing] and [actuation]; None when every key is at its default.

    Raises:
        ConfigError: A bad value, with the file and the key.
    """
    s, a, o = sc.sensing, sc.actuation, sc.origin
    delay = s.delay
    if isinstance(delay, float):
        raise ConfigError(f"{o}: sensing.delay must be a whole number of control periods (0, 1, 2, ...), "
                          f"got {delay!r}")
    resolution = _resolution(sc, robot)
    try:
        sensing = Sensing(robot.nv, position_resolution=resolution, position_noise=s.position_noise,
                          velocity=s.velocity, velocity_cutoff=s.velocity_cutoff, velocity_noise=s.velocity_noise,
                          delay=delay, bandwidth=a.bandwidth, torque_resolution=a.torque_resolution,
                          seed=sensing_seed(sc.seed))
        sensing.check(dt_control)
    except ConfigError as exc:
        raise ConfigError(f"{o}: {exc}") from None
    return None if sensing.is_ideal else sensing


def difference_lag(T: float, cutoff: float) -> float:
    """Lag of the backward-difference velocity through its low-pass, s: T/2 + a T/(1 − a), a = exp(−2π f_c T).

    A ramp q = t²/2 (q̇ = t) reads z_k = t_k − this exactly in steady state; f_c = 0 (no filter): T/2.
    """
    if cutoff <= 0:
        return 0.5 * T
    a = math.exp(-2.0 * math.pi * cutoff * T)
    return 0.5 * T + a * T / (1.0 - a)


def measurement_lag(sc: Scenario) -> float:
    """How late the controller sees the state and its torque acts, s, as [sensing] and [actuation] state it.

    τ_m = d T + τ_v + 1/(2π f_b) (the actuator's lag), T = dt_control; 0 with the defaults. τ_v, the lag of a
    difference velocity: T/2 (the mean velocity of the last period) + a T/(1 − a), a = exp(−2π f_c T), the lag
    of its low-pass (exact for the sampled filter driven by that mean; a = 0 without a filter). It is not
    T/2 + 1/(2π f_c): the filter's time constant already spans the half period over which it integrates the
    held difference (a T/(1 − a) = 1/(2π f_c) − T/2 + O(T²)); at f_c = 200 Hz, T = 1 ms, τ_v = 0.90 ms,
    not 1.30 ms. Plain values for the tuned preset (:func:`~afcontrol.controllers.tuning.tuned_params`); the
    values are checked when the run is built.
    """
    s, a, tm = sc.sensing, sc.actuation, sc.timing
    T = float(tm.dt_control if tm.dt_control is not None else tm.dt_sim)
    lag = 0.0
    if isinstance(s.delay, int) and s.delay > 0:
        lag += s.delay * T
    if s.velocity == "difference":
        lag += difference_lag(T, s.velocity_cutoff)
    if a.bandwidth > 0:
        lag += 1.0 / (2.0 * math.pi * a.bandwidth)
    return lag
