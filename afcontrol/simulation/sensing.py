"""What the controller sees and what the plant receives: encoders, a velocity estimate, delay and the actuator.

Without a :class:`Sensing` (or with every option at its default) the
controller is handed the plant's exact (q, q̇) at each control instant and its
torque is applied exactly: the simulators then take their ideal path,
unchanged. With one, each control step k (t_k = k T, T = dt_control) runs

1. **Measurement** at t_k, per joint, from the true state (q_k, q̇_k):

       y_k = Δ_q · round((q_k + σ_q w_k) / Δ_q)        (Δ_q = 0: y_k = q_k + σ_q w_k)

   an encoder of resolution Δ_q (2π / 2^bits for a revolute joint) reading a
   position perturbed by white noise of std σ_q (w_k standard normal, drawn
   from the run's own seed); the reading is always on the encoder's grid.
2. **Velocity**: ``"true"``: v_k = q̇_k + σ_v w'_k. ``"difference"``: the
   backward difference of the readings, d_k = (y_k − y_{k−1}) / T, through a
   first-order low-pass of cutoff f_c (Hz), discretised exactly for an input
   held over each period (the difference is the mean velocity over
   [t_{k−1}, t_k]):

       z_k = a z_{k−1} + (1 − a) d_k,   a = exp(−2π f_c T)    (f_c = 0: a = 0, z_k = d_k)

   so its step response is 1 − exp(−2π f_c t_k) exactly at the samples;
   v_k = z_k + σ_v w'_k. z starts at the run's initial velocity q̇(0)
   (z_0 = q̇_0, as an estimator that has been running at rest gives 0).
   ``velocity_cutoff`` must lie below the Nyquist frequency 1 / (2T). A
   continuous joint's reading is its angle in (−π, π], its difference wrapped
   to (−π, π].
3. The **controller** gets (t_k, y_k, v_k, reference at t_k) and returns τ_c,k.
4. **Command**: quantized to the actuator's resolution Δ_τ,
   τ_q = Δ_τ · round(τ_c / Δ_τ), then delayed by d whole periods: the
   command that reaches the actuator at t_k is τ_q,k−d (zero for k < d: no
   command has arrived yet). The measurement and the reference the
   controller used are of one instant; its torque acts d periods later.
5. **Actuator**: a first-order lag of bandwidth f_b (Hz) on the held
   command u = τ_q,k−d, integrated exactly over the period,

       τ_a(t) = u + (τ_a(t_k) − u) · exp(−2π f_b (t − t_k)),   t ∈ [t_k, t_{k+1}]

   evaluated at the integrator's stage times (f_b = 0: τ_a = u); it starts
   at τ_a(0) = 0. The plant's torque limits apply to τ_a: the plant
   integrates sat(τ_a) + τ_d − τ_f(q̇).

The noise is drawn from ``numpy.random.default_rng(seed)`` in blocks of
control steps, (steps, 2, n) standard normals at a time (position, velocity),
sequentially: the single and the batched simulators draw the same numbers
(no draw at all when both noises are zero).

The arithmetic of each step is written once, as a numba function of one
member (:func:`measure_into`, :func:`actuate_into`, :func:`lag_into`); the
single simulator's kernels (:func:`afcontrol.simulation.kernels.measure`,
:func:`~afcontrol.simulation.kernels.actuate` and its stage kernels, which
apply the lag) call it for its run, and the batch's compiled step for each
member. A member's sensor state is one float array X (:data:`N_FIXED` + d rows,
n columns; row names below).
"""

from __future__ import annotations

import math
import numbers

import numba
import numpy as np

from afcontrol.errors import ConfigError

#: Velocity sources.
VELOCITIES = ("true", "difference")
#: Largest delay, in control periods.
MAX_DELAY = 1000
#: Largest number of encoder bits (2π / 2^62 is far below a float's resolution at π).
MAX_BITS = 62

#: Rows of a member's sensor state X (n columns): per joint, the position resolution Δ_q, the position and
#: velocity noise std, the torque resolution Δ_τ, the previous reading y_{k−1}, the filter state z, the held
#: command u at the actuator, the actuator torque τ_a at the period's start, 1.0 for a continuous joint (its
#: difference is wrapped to (−π, π]); then scalars (in column 0): T,
#: the integration step h, the filter factor a, 1.0 for "difference" velocity, ω_b = 2π f_b (rad/s), the
#: delay d, the FIFO's next slot; then the delay FIFO, d rows of quantized commands.
(RES, QSTD, VSTD, TRES, YPREV, Z, HELD, TA0, WRAP, DT, H, A, DIFF, OMEGA, DELAY, HEAD) = range(16)
N_FIXED = 16


def _real(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _per_joint(value, n: int, key: str, what: str) -> np.ndarray:
    """(n,) floats >= 0 from a number or a list of n numbers; one-line errors naming ``key``."""
    items = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
    if not all(_real(x) for x in items) or len(items) not in (1, n):
        raise ConfigError(f"{key} must be a number or a list of {n} numbers (one per joint), {what}; got {value!r}")
    a = np.array([float(x) for x in items]) * np.ones(n) if len(items) == 1 else np.array(items, dtype=float)
    if not (np.all(np.isfinite(a)) and np.all(a >= 0)):
        raise ConfigError(f"{key} must be {what}, got {value!r}")
    return a


class Sensing:
    """The measurement and actuation model of a run (plain values; see the module docstring).

    Args:
        n: Joint count.
        position_resolution: Δ_q per joint (n,) or one number, rad or m; 0 = exact.
        position_noise: σ_q, rad or m (std of white noise on the reading).
        velocity: "true" or "difference".
        velocity_cutoff: f_c of the low-pass on the difference, Hz; 0 = none ("difference" only).
        velocity_noise: σ_v, rad/s or m/s.
        delay: d, whole control periods from measurement to torque (0, 1, 2, ...).
        bandwidth: f_b of the actuator's first-order lag, Hz; 0 = ideal.
        torque_resolution: Δ_τ per joint, N·m or N; 0 = none.
        seed: Seed of the noise generator (integer >= 0).

    Raises:
        ConfigError: One line naming the key and what is allowed.
    """

    def __init__(self, n: int, *, position_resolution=0.0, position_noise=0.0, velocity: str = "true",
                 velocity_cutoff=0.0, velocity_noise=0.0, delay=0, bandwidth=0.0, torque_resolution=0.0,
                 seed: int = 0):
        self.n = int(n)
        self.position_resolution = _per_joint(position_resolution, n, "sensing.position_resolution",
                                              "a resolution >= 0 (rad or m; 0 = exact)")
        self.position_noise = _per_joint(position_noise, n, "sensing.position_noise", "a standard deviation >= 0")
        if velocity not in VELOCITIES:
            raise ConfigError(f"sensing.velocity must be one of {', '.join(map(repr, VELOCITIES))}, got {velocity!r}")
        self.velocity = velocity
        if not (_real(velocity_cutoff) and math.isfinite(velocity_cutoff) and velocity_cutoff >= 0):
            raise ConfigError(f"sensing.velocity_cutoff must be a frequency >= 0 Hz (0 = no filter), "
                              f"got {velocity_cutoff!r}")
        if velocity_cutoff > 0 and velocity != "difference":
            raise ConfigError(f"sensing.velocity_cutoff filters the difference velocity: it needs "
                              f"velocity = 'difference', not {velocity!r}")
        self.velocity_cutoff = float(velocity_cutoff)
        self.velocity_noise = _per_joint(velocity_noise, n, "sensing.velocity_noise", "a standard deviation >= 0")
        if not (isinstance(delay, (int, np.integer)) and not isinstance(delay, bool) and 0 <= delay <= MAX_DELAY):
            raise ConfigError(f"sensing.delay must be a whole number of control periods from 0 to {MAX_DELAY}, "
                              f"got {delay!r}")
        self.delay = int(delay)
        if not (_real(bandwidth) and math.isfinite(bandwidth) and bandwidth >= 0):
            raise ConfigError(f"actuation.bandwidth must be a frequency >= 0 Hz (0 = ideal actuator), got {bandwidth!r}")
        self.bandwidth = float(bandwidth)
        self.torque_resolution = _per_joint(torque_resolution, n, "actuation.torque_resolution",
                                            "a resolution >= 0 (N·m or N; 0 = none)")
        if not (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
            raise ConfigError(f"sensing seed must be an integer >= 0, got {seed!r}")
        self.seed = int(seed)

    @property
    def is_ideal(self) -> bool:
        """True when every option is at its default: the controller sees the plant's state, τ is applied exactly."""
        return (not self.position_resolution.any() and not self.position_noise.any() and self.velocity == "true"
                and not self.velocity_noise.any() and self.delay == 0 and self.bandwidth == 0.0
                and not self.torque_resolution.any())

    @property
    def noisy(self) -> bool:
        """True when a noise is drawn (σ_q or σ_v nonzero on some joint)."""
        return bool(self.position_noise.any() or self.velocity_noise.any())

    def check(self, dt_control: float) -> None:
        """Refuse a cutoff at or above the Nyquist frequency 1 / (2 dt_control) of the control rate."""
        nyquist = 0.5 / dt_control
        if self.velocity_cutoff >= nyquist:
            raise ConfigError(f"sensing.velocity_cutoff = {self.velocity_cutoff:g} Hz must be below the Nyquist "
                              f"frequency {nyquist:g} Hz of the control rate (dt_control = {dt_control:g} s)")

    def state(self, dt_control: float, dt_sim: float, v0, rows: int | None = None, continuous=None) -> np.ndarray:
        """A fresh sensor state X (rows >= N_FIXED + delay, n), the filter at v0 (n,), actuator and FIFO at 0.

        ``continuous``: (n,) booleans, the joints whose coordinate is an angle in (−π, π] (unbounded joints).
        """
        self.check(dt_control)
        rows = N_FIXED + self.delay if rows is None else rows
        X = np.zeros((rows, self.n))
        X[RES], X[QSTD], X[VSTD], X[TRES] = (self.position_resolution, self.position_noise, self.velocity_noise,
                                             self.torque_resolution)
        X[Z] = np.asarray(v0, dtype=float)
        if continuous is not None:
            X[WRAP] = np.asarray(continuous, dtype=bool)
        X[DT], X[H] = dt_control, dt_sim
        X[A] = math.exp(-2.0 * math.pi * self.velocity_cutoff * dt_control) if self.velocity_cutoff > 0 else 0.0
        X[DIFF] = 1.0 if self.velocity == "difference" else 0.0
        X[OMEGA] = 2.0 * math.pi * self.bandwidth
        X[DELAY] = self.delay
        return X

    def noise(self) -> "Noise":
        """The run's noise source (a fresh generator from ``seed``)."""
        return Noise(self)

    def to_dict(self) -> dict:
        """JSON-able parameters (for a result's metadata)."""
        return {"position_resolution": self.position_resolution.tolist(), "position_noise": self.position_noise.tolist(),
                "velocity": self.velocity, "velocity_cutoff": self.velocity_cutoff,
                "velocity_noise": self.velocity_noise.tolist(), "delay": self.delay, "bandwidth": self.bandwidth,
                "torque_resolution": self.torque_resolution.tolist(), "seed": self.seed}

    def __repr__(self) -> str:
        return f"Sensing({', '.join(f'{k}={v!r}' for k, v in self.to_dict().items())})"


class Noise:
    """Standard normal draws of one run, in blocks: (steps, 2, n), [k, 0] for the position, [k, 1] the velocity."""

    def __init__(self, sensing: Sensing):
        self.n = sensing.n
        self.rng = np.random.default_rng(sensing.seed) if sensing.noisy else None

    def block(self, steps: int, out: np.ndarray | None = None) -> np.ndarray:
        """The next ``steps`` control steps' draws (zeros without noise), written into ``out`` if given."""
        shape = (steps, 2, self.n)
        if out is None:
            out = np.zeros(shape)
        if self.rng is not None:
            out[:steps] = self.rng.standard_normal(shape)
        return out


# ------------------------------------------------------------------------------------ one member's step


@numba.njit(cache=True, nogil=True, inline="always")
def measure_into(k, kk, q, v, W, X, qm, vm):  # pragma: no cover - compiled
    """The reading qm and the velocity estimate vm (n,) at control step k from the true (q, v); W[kk] its noise."""
    diff = X[DIFF, 0] != 0.0
    a, dt = X[A, 0], X[DT, 0]
    for i in range(q.shape[0]):
        y = q[i] + X[QSTD, i] * W[kk, 0, i]
        r = X[RES, i]
        if r > 0.0:
            y = r * np.rint(y / r)
        qm[i] = y
        if diff:
            if k > 0:
                dy = y - X[YPREV, i]
                if X[WRAP, i] != 0.0:  # a continuous joint's reading jumps by 2π across ±π
                    dy -= 2.0 * np.pi * np.rint(dy / (2.0 * np.pi))
                X[Z, i] = a * X[Z, i] + (1.0 - a) * (dy / dt)
            X[YPREV, i] = y
            vm[i] = X[Z, i] + X[VSTD, i] * W[kk, 1, i]
        else:
            vm[i] = v[i] + X[VSTD, i] * W[kk, 1, i]


@numba.njit(cache=True, nogil=True, inline="always")
def lag_into(X, half_steps, out):  # pragma: no cover - compiled
    """out = τ_a at t_k + (half_steps / 2) h: u + (τ_a(t_k) − u) exp(−ω_b t) (out = u without a lag).

    ``half_steps``: a whole number (an int, or a float of one: the single simulator's stage clock).
    """
    w = X[OMEGA, 0]
    if w == 0.0:
        for i in range(out.shape[0]):
            out[i] = X[HELD, i]
        return
    e = math.exp(-w * (0.5 * half_steps) * X[H, 0])
    for i in range(out.shape[0]):
        out[i] = X[HELD, i] + (X[TA0, i] - X[HELD, i]) * e


@numba.njit(cache=True, nogil=True, inline="always")
def actuate_into(tau, X, n_sub, tc, ta):  # pragma: no cover - compiled
    """The command τ_c (finite, n) of step k: tc = τ_c (logged); quantized, through the delay, to the actuator.

    The actuator's torque at the period's start, τ_a(t_k), goes to ``ta``.
    """
    n = tau.shape[0]
    d = int(X[DELAY, 0])
    head = int(X[HEAD, 0])
    if X[OMEGA, 0] != 0.0:  # τ_a(t_k): the previous period's lag over its whole length n_sub h
        lag_into(X, 2 * n_sub, X[TA0])
    for i in range(n):
        c = tau[i]
        tc[i] = c
        r = X[TRES, i]
        if r > 0.0:
            c = r * np.rint(c / r)
        if d > 0:
            slot = N_FIXED + head
            u = X[slot, i]
            X[slot, i] = c
            c = u
        X[HELD, i] = c
    if d > 0:
        X[HEAD, 0] = (head + 1) % d
    if X[OMEGA, 0] != 0.0:
        for i in range(n):
            ta[i] = X[TA0, i]
    else:
        for i in range(n):
            ta[i] = X[HELD, i]


# ------------------------------------------------------------------------------------ the batch's members


@numba.njit(cache=True, nogil=True, no_cpython_wrapper=True, _nrt=False)
def measure_rows(k, kk, Q, V, W, X, QM, VM, active):  # pragma: no cover - compiled
    """:func:`measure_into` for every active member b (W (B, steps, 2, n), X (B, rows, n))."""
    for b in range(Q.shape[0]):
        if active[b]:
            measure_into(k, kk, Q[b], V[b], W[b], X[b], QM[b], VM[b])


@numba.njit(cache=True, nogil=True, no_cpython_wrapper=True, _nrt=False)
def actuate_rows(TAU, X, n_sub, TC, TA, active):  # pragma: no cover - compiled
    """:func:`actuate_into` for every active member (their torques were checked finite)."""
    for b in range(TAU.shape[0]):
        if active[b]:
            actuate_into(TAU[b], X[b], n_sub, TC[b], TA[b])


@numba.njit(cache=True, nogil=True, no_cpython_wrapper=True, _nrt=False)
def lag_rows(X, half_steps, TA):  # pragma: no cover - compiled
    """:func:`lag_into` for every member."""
    for b in range(TA.shape[0]):
        lag_into(X[b], half_steps, TA[b])


@numba.njit(cache=True, nogil=True, no_cpython_wrapper=True, _nrt=False)
def log_sensing_rows(row, QM, VM, TC, LQM, LVM, LTC):  # pragma: no cover - compiled
    """Log row ``row`` of every member's reading, velocity estimate and command (logs (B, K, n))."""
    for b in range(QM.shape[0]):
        for i in range(QM.shape[1]):
            LQM[b, row, i] = QM[b, i]
            LVM[b, row, i] = VM[b, i]
            LTC[b, row, i] = TC[b, i]
