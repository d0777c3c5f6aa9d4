"""Motion capture of the human hand as a body-worn IMU suit (Xsens MVN) reports it.

The paper feeds the ACI with the human hand velocity ``v_h`` measured by an Xsens MVN suit
(Sec. III-C). This module turns the true velocity of the simulated hand body into what such
a system would deliver, in the order the signal meets each effect:

1. **Sampling** at ``rate`` on a fixed grid ``t0 + k / rate``: the first physics tick at or
   after each grid time takes a sample of the true value (sample-and-hold between samples).
   ``rate=None`` samples every physics tick.
2. **Noise**: band-limited, first-order low-pass filtered white noise (an Ornstein-Uhlenbeck
   process) with steady-state standard deviation ``noise_std`` per axis and cutoff
   ``noise_bandwidth``, i.e. autocorrelation ``exp(-|lag| * 2 pi f_c)``. It is advanced
   exactly between samples, so its statistics do not depend on the sampling or tick rate.
   White noise at the physics rate is *not* a good model: in a prototype it shook a rigid
   object and produced about 20 N of spurious wrist force (NOTES.md).
3. **Faults** at the measurement time: during a *dropout* no sample is taken (the link is
   lost), so the last delivered value is held and :attr:`MotionCapture.age` grows; during a
   *freeze* (a stuck sensor) samples keep arriving on time but all carry the last value
   measured before the freeze, so ``age`` does not grow: the stream looks healthy.
   Random faults start as Poisson processes (``dropout_rate``, ``freeze_rate``, counted over
   fault-free time) with durations uniform in the configured range; scripted ones come from
   :meth:`MotionCapture.schedule_dropout` and :meth:`MotionCapture.freeze`.
4. **Latency**: each sample is delivered ``latency`` after it was measured, at the first
   physics tick at or after that time (a ring buffer of samples in flight, O(1) per tick).

The ideal configuration (:meth:`MocapConfig.ideal`: ``rate=None``, ``latency=0``, no noise,
no faults) reports the true velocity exactly, bit for bit. Positions, when given, travel the
same path (sampling, faults, latency) without noise. The human's yaw rate ``omega_h`` (the
ACI's angular extension, ``action_mode="twist_angular"``), when given, travels in the same
samples (same rate, faults, latency and age) with its own noise level ``yaw_rate_noise_std``
(the same bandwidth).

Randomness comes only from the generator passed to :meth:`MotionCapture.reset`, split into
independent streams for noise, dropouts and freezes, so enabling one does not change the
others.

The batched env's compiled bookkeeping runs this model in C++ (``cocarry_env/loop/book_mocap.hpp``,
function by function), continuing from :meth:`MotionCapture.ring_state` with the episode's
randomness taken here at each reset: :meth:`MotionCapture.noise_draws`,
:meth:`MotionCapture.yaw_noise_draws` and :meth:`MotionCapture.fault_windows`.

Example::

    mocap = MotionCapture(MocapConfig(latency=0.02, noise_std=0.01), physics_dt=1e-3)
    mocap.reset(rng, t0=0.0, v0=np.zeros(3))
    for each physics tick:
        mocap.observe(data.time, v_hand_world)
        v_h = mocap.reported_velocity
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from cocarry_env.errors import ConfigError, SimulationError

__all__ = ["SEGMENTS", "MocapConfig", "MotionCapture"]

_WIDTH = 7  # one sample: velocity (3), position (3), yaw rate (1)

SEGMENTS: tuple[str, ...] = ("attachments", "torso")
"""The body parts whose velocity the motion capture can report as ``v_h``."""


def _real(owner: str, name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{owner}.{name} must be a real number, got {value!r}")
    return float(value)


def _nonneg(owner: str, name: str, value: object) -> float:
    v = _real(owner, name, value)
    if not (math.isfinite(v) and v >= 0.0):
        raise ConfigError(f"{owner}.{name} must be finite and >= 0, got {value!r}")
    return v


def _positive(owner: str, name: str, value: object, hint: str = "") -> float:
    v = _real(owner, name, value)
    if not (math.isfinite(v) and v > 0.0):
        raise ConfigError(f"{owner}.{name} must be finite and > 0{hint}, got {value!r}")
    return v


def _range(owner: str, name: str, value: object) -> tuple[float, float]:
    try:
        lo, hi = value  # type: ignore[misc]
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}.{name} must be a pair (min, max) [s], got {value!r}") from None
    lo, hi = _real(owner, name, lo), _real(owner, name, hi)
    if not (math.isfinite(hi) and 0.0 < lo <= hi):
        raise ConfigError(f"{owner}.{name} must satisfy 0 < min <= max < inf [s], got {value!r}")
    return lo, hi


@dataclass(frozen=True, kw_only=True)
class MocapConfig:
    """The motion-capture model's parameters.

    Attributes:
        rate: sample rate [Hz], > 0; MVN Link streams at 240 Hz, MVN Awinda at 60 Hz.
            None samples every physics tick.
        latency: delay from measurement to delivery [s], >= 0 (MVN real time: about
            20-30 ms).
        noise_std: steady-state standard deviation of the velocity noise, per axis [m/s], >= 0.
        noise_bandwidth: first-order cutoff of the noise [Hz], > 0 (correlation time
            ``1 / (2 pi f_c)``). None draws independent noise for every sample (white at the
            sample rate; not recommended at high rates, see the module docstring).
        dropout_rate: Poisson rate of random dropouts, per second of fault-free time [1/s],
            >= 0.
        dropout_duration: (min, max) of the uniform dropout duration [s], 0 < min <= max.
        freeze_rate: Poisson rate of random freezes (stuck sensor) [1/s], >= 0.
        freeze_duration: (min, max) of the uniform freeze duration [s], 0 < min <= max.
        segment: what the suit's ``v_h`` tracks, one of :data:`SEGMENTS`: ``"attachments"``
            (the mean of the hands, or of the shoulders under the straps) or ``"torso"`` (the
            body, without the arms' motion). Fixed when the env is built.
        yaw_rate_noise_std: steady-state standard deviation of the yaw-rate noise [rad/s],
            >= 0 (the angular extension's ``omega_h``; same bandwidth as the velocity's). When
            > 0 its stream is a fourth child of the reset's generator.
    """

    rate: float | None = 240.0
    latency: float = 0.02
    noise_std: float = 0.0
    noise_bandwidth: float | None = 10.0
    dropout_rate: float = 0.0
    dropout_duration: tuple[float, float] = (0.1, 0.5)
    freeze_rate: float = 0.0
    freeze_duration: tuple[float, float] = (0.1, 0.5)
    segment: str = "attachments"
    yaw_rate_noise_std: float = 0.0

    def __post_init__(self) -> None:
        own = "MocapConfig"
        if self.segment not in SEGMENTS:
            raise ConfigError(f"{own}.segment must be one of {list(SEGMENTS)}, got {self.segment!r}")
        hint = " (None samples every physics tick)"
        if self.rate is not None:
            object.__setattr__(self, "rate", _positive(own, "rate", self.rate, hint))
        if self.noise_bandwidth is not None:
            object.__setattr__(self, "noise_bandwidth",
                               _positive(own, "noise_bandwidth", self.noise_bandwidth,
                                         " (None draws independent noise per sample)"))
        for name in ("latency", "noise_std", "dropout_rate", "freeze_rate", "yaw_rate_noise_std"):
            object.__setattr__(self, name, _nonneg(own, name, getattr(self, name)))
        for name in ("dropout_duration", "freeze_duration"):
            object.__setattr__(self, name, _range(own, name, getattr(self, name)))

    @classmethod
    def ideal(cls) -> MocapConfig:
        """Every tick, no latency, no noise, no faults: reports the true velocity exactly."""
        return cls(rate=None, latency=0.0)

    @property
    def is_ideal(self) -> bool:
        """True when the reported velocity equals the true one at every tick."""
        return (self.rate is None and self.latency == 0.0 and self.noise_std == 0.0
                and self.yaw_rate_noise_std == 0.0 and self.dropout_rate == 0.0 and self.freeze_rate == 0.0)


class _Faults:
    """Windows of one fault kind: a lazily drawn Poisson process plus scripted windows."""

    __slots__ = ("rate", "lo", "hi", "tol", "rng", "start", "end", "scripted")

    def __init__(self, rate: float, duration: tuple[float, float], tol: float) -> None:
        self.rate, (self.lo, self.hi), self.tol = rate, duration, tol
        self.rng: np.random.Generator | None = None
        self.start = self.end = math.inf
        self.scripted: list[tuple[float, float]] = []

    def reset(self, rng: np.random.Generator, t0: float) -> None:
        self.rng, self.scripted = rng, []
        self.start = self.end = math.inf
        if self.rate > 0.0:
            self.end = t0
            self._draw()

    def _draw(self) -> None:
        # The next window starts an exponential gap after the current one ends.
        self.start = self.end + self.rng.exponential(1.0 / self.rate)
        self.end = self.start + self.rng.uniform(self.lo, self.hi)

    def add(self, t_start: float, t_end: float) -> None:
        self.scripted.append((t_start, t_end))

    def scripted_rows(self) -> np.ndarray:
        """The scripted windows, (k, 2) [s] (start, end)."""
        return np.array(self.scripted, dtype=float).reshape(-1, 2)

    def active(self, t: float) -> bool:
        # Compare against t + tol: tick times accumulate rounding, window edges are exact.
        tt = t + self.tol
        while tt >= self.end:
            self._draw()
        if tt >= self.start:
            return True
        if self.scripted:
            self.scripted = [w for w in self.scripted if tt < w[1]]  # times only increase
            return any(a <= tt for a, _ in self.scripted)
        return False


class MotionCapture:
    """Samples, delays, corrupts and drops the true hand velocity as a mocap suit would.

    Call :meth:`reset` at the start of each episode, then :meth:`observe` on every physics
    tick with non-decreasing times, and read :attr:`reported_velocity` (and :attr:`age`,
    :attr:`fresh`) after it.

    Args:
        config: the model's parameters; the defaults (240 Hz, 20 ms, no noise) if None.
        physics_dt: the physics time step [s], > 0; sets the time resolution of sampling
            and delivery.
    """

    #: Counts the faults scheduled on any MotionCapture (:meth:`schedule_dropout`, :meth:`freeze`):
    #: a batch on the compiled bookkeeping reads this one number each step and asks its copies'
    #: models for their schedules only when it moved.
    schedule_epoch = 0

    def __init__(self, config: MocapConfig | None = None, physics_dt: float = 1e-3) -> None:
        self.config = MocapConfig() if config is None else config
        self.physics_dt = _positive("MotionCapture", "physics_dt", physics_dt)
        cfg = self.config
        self._every_tick = cfg.rate is None
        self._period = self.physics_dt if cfg.rate is None else 1.0 / cfg.rate
        self._latency = cfg.latency
        self._tol = 1e-6 * self.physics_dt
        fc = cfg.noise_bandwidth
        self._tau = None if fc is None else 1.0 / (2.0 * math.pi * fc)  # correlation time [s]
        self._std = cfg.noise_std
        self._yaw_std = cfg.yaw_rate_noise_std

        # Samples in flight: at most one per tick and one per sample period (less one tick
        # of jitter) fit in the latency; the buffer still grows if observe() is called
        # with irregular times.
        spacing = max(self.physics_dt, self._period - self.physics_dt)
        cap = int(math.ceil(self._latency / spacing)) + 4
        self._buf_t = np.empty(cap)
        self._buf_x = np.empty((cap, _WIDTH))  # velocity, position, yaw rate
        self._head = 0
        self._count = 0

        self._last = np.zeros(_WIDTH)  # last measured sample: what a freeze keeps sending
        self._delivered = np.zeros(_WIDTH)
        self._t_delivered = 0.0
        self._p_true = np.full(3, np.nan)
        self._yaw_true = 0.0
        self._yaw_noise = 0.0
        self._yaw_rng: np.random.Generator | None = None
        self._noise = np.zeros(3)
        self._draw_buf = np.empty(3)
        self._t_noise = 0.0
        self._noise_rng: np.random.Generator | None = None
        self._dropouts = _Faults(cfg.dropout_rate, cfg.dropout_duration, self._tol)
        self._freezes = _Faults(cfg.freeze_rate, cfg.freeze_duration, self._tol)

        self._t0 = 0.0
        self._t = 0.0
        self._k_next = 0  # index on the sample grid t0 + k * period of the next sample
        self._fresh = False
        self._sent_now = False
        self._ready = False
        self._schedule_changes = 0  # counts scripted faults added (the compiled bookkeeping follows)

    # --------------------------------------------------------------------------- episode
    def reset(
        self,
        rng: np.random.Generator,
        t0: float = 0.0,
        v0: np.ndarray | None = None,
        p0: np.ndarray | None = None,
        yaw_rate0: float = 0.0,
    ) -> None:
        """Start an episode as if the hand had moved at ``v0`` for a long time before ``t0``.

        The samples that would be in flight at ``t0`` are filled in, so the delivered value
        is ``v0`` (plus noise) and :attr:`age` is already in steady state. Scripted faults
        are cleared: schedule them after reset.

        Args:
            rng: the only source of randomness; three independent child generators
                (noise, dropouts, freezes) are spawned from it, which advances its seed
                sequence but draws nothing from its stream.
            t0: the episode's start time [s].
            v0: the hand's velocity before ``t0`` [m/s], (3,); zero if None.
            p0: the hand's position before ``t0`` [m], (3,); positions are reported as NaN
                until one is given (here or to :meth:`observe`) if None.
            yaw_rate0: the human's yaw rate before ``t0`` [rad/s].
        """
        t0 = float(t0)
        noise_rng, drop_rng, freeze_rng = rng.spawn(3)
        self._noise_rng = noise_rng
        self._dropouts.reset(drop_rng, t0)
        self._freezes.reset(freeze_rng, t0)
        self._t0 = self._t = t0
        self._k_next = 0
        self._head = self._count = 0
        self._ready = self._sent_now = False  # the prefill below goes through the buffer
        self._p_true[:] = np.nan if p0 is None else p0
        self._yaw_true = float(yaw_rate0)
        self._yaw_noise = 0.0
        if self._yaw_std > 0.0:  # its own stream, so the velocity's draws do not change
            self._yaw_rng = rng.spawn(1)[0]
            self._yaw_noise = self._yaw_std * float(self._yaw_rng.standard_normal())
        v = np.zeros(3) if v0 is None else np.asarray(v0, dtype=float)

        # Virtual samples on the grid before t0: the newest one delivered by t0 (k_d) and
        # those still in flight (k_d + 1 .. -1).
        k_d = min(math.floor(-self._latency / self._period + 1e-9), -1)
        self._t_noise = t0 + k_d * self._period
        if self._std > 0.0:  # stationary start: the noise is in steady state from t0
            noise_rng.standard_normal(out=self._noise)
            self._noise *= self._std
        for k in range(k_d, 0):
            tk = t0 + k * self._period
            self._store(tk, v)
            if k == k_d:
                self._pop_into_delivered()
        self._fresh = False
        self._ready = True

    def schedule_dropout(self, t_start: float, duration: float) -> None:
        """Lose every sample measured in ``[t_start, t_start + duration)``.

        Args:
            t_start: start of the dropout [s].
            duration: its length [s], > 0.

        Raises:
            ConfigError: if ``duration`` is not finite and > 0.
        """
        t_start = _real("schedule_dropout", "t_start", t_start)
        duration = _positive("schedule_dropout", "duration", duration)
        self._dropouts.add(t_start, t_start + duration)
        self._schedule_changes += 1
        MotionCapture.schedule_epoch += 1

    def freeze(self, t_start: float, duration: float) -> None:
        """Stick the sensor: samples measured in ``[t_start, t_start + duration)`` arrive on
        time but repeat the last value measured before ``t_start``.

        Args:
            t_start: start of the freeze [s].
            duration: its length [s], > 0.

        Raises:
            ConfigError: if ``duration`` is not finite and > 0.
        """
        t_start = _real("freeze", "t_start", t_start)
        duration = _positive("freeze", "duration", duration)
        self._freezes.add(t_start, t_start + duration)
        self._schedule_changes += 1
        MotionCapture.schedule_epoch += 1

    @property
    def schedule_changes(self) -> int:
        """How many faults :meth:`schedule_dropout` and :meth:`freeze` have added to this model
        (an env on the compiled bookkeeping hands the new schedule over when it changes)."""
        return self._schedule_changes

    def scripted_windows(self) -> tuple[np.ndarray, np.ndarray]:
        """The scripted dropouts and freezes not yet over, (k, 2) [s] each (start, end)."""
        return tuple(f.scripted_rows()  # type: ignore[return-value]
                     for f in (self._dropouts, self._freezes))

    def adopt_readout(self, state: dict) -> None:
        """Take the compiled bookkeeping's readouts (``CompiledLoop.book_mocap_state``: its
        time, the delivered sample's time, velocity and yaw rate, whether it is fresh), so
        :attr:`reported_velocity`, :attr:`reported_yaw_rate`, :attr:`sample_time`, :attr:`age`
        and :attr:`fresh` say what the env's observations saw. The samples in flight and the
        noise states stay the bookkeeping's."""
        self._t = float(state["t"])
        self._t_delivered = float(state["t_delivered"])
        self._delivered[:3] = state["delivered"]
        self._delivered[6] = float(state["delivered_yaw"])
        self._fresh = bool(state["fresh"])

    # ------------------------------------------------------------------------------ tick
    def observe(self, t: float, v_true: np.ndarray, p_true: np.ndarray | None = None,
                yaw_rate: float | None = None) -> None:
        """Feed one physics tick's true hand state.

        Args:
            t: simulation time [s], non-decreasing between calls.
            v_true: true velocity of the hand body, world frame [m/s], (3,).
            p_true: true position of the hand body, world frame [m], (3,); the last one
                given is kept if None.
            yaw_rate: the human's true yaw rate [rad/s]; the last one given is kept if None.

        Raises:
            SimulationError: before :meth:`reset`, or if time went backwards.
        """
        if not self._ready:
            raise SimulationError("MotionCapture.observe() called before reset()")
        t = float(t)
        if t < self._t - self._tol:
            raise SimulationError(f"MotionCapture.observe(): time went backwards ({t} < {self._t})")
        self._t = t
        if p_true is not None:
            self._p_true[:] = p_true
        if yaw_rate is not None:
            self._yaw_true = float(yaw_rate)
        if self._every_tick:
            self._sample(t, v_true)
        elif t + self._tol >= self._t0 + self._k_next * self._period:
            # Several grid points can fall into one tick when rate > 1 / dt: one sample.
            self._k_next = math.floor((t + self._tol - self._t0) / self._period) + 1
            self._sample(t, v_true)
        # Deliver every sample whose latency has elapsed; the newest one is reported.
        fresh = self._sent_now  # zero latency: _send delivered it already
        self._sent_now = False
        deadline = t + self._tol - self._latency
        while self._count and self._buf_t[self._head] <= deadline:
            self._pop_into_delivered()
            fresh = True
        self._fresh = fresh

    def observe_ticks(self, times: np.ndarray, v_true: np.ndarray,
                      yaw_rates: np.ndarray | None = None) -> None:
        """:meth:`observe` for a run of physics ticks at ``times`` (n,) with velocities (n, 3)
        (and the human's yaw rates (n,), if given).

        The same result as calling :meth:`observe` tick by tick; ticks on which nothing is
        sampled or delivered are skipped, so a policy step costs a few samples, not n calls.
        """
        if not self._ready:
            raise SimulationError("MotionCapture.observe() called before reset()")
        n = len(times)
        if n == 0:
            return
        tol, period, t0, latency = self._tol, self._period, self._t0, self._latency
        observed_last = False
        for k in range(n):
            t = float(times[k])
            sample_due = self._every_tick or t + tol >= t0 + self._k_next * period
            delivery_due = self._count and self._buf_t[self._head] <= t + tol - latency
            observed_last = bool(sample_due or delivery_due or t < self._t - tol)
            if observed_last:
                self.observe(t, v_true[k], None, None if yaw_rates is None else yaw_rates[k])
        if not observed_last:  # what observe() leaves after a tick with nothing to do
            self._t = float(times[-1])
            if yaw_rates is not None:
                self._yaw_true = float(yaw_rates[-1])
            self._fresh = False
            self._sent_now = False

    def _sample(self, t: float, v_true: np.ndarray) -> None:
        if self._dropouts.active(t):
            return  # lost on the link: nothing arrives, the delivered value is held
        if self._freezes.active(t):
            self._send(t, self._last)  # stuck: the stream looks alive but repeats itself
            return
        self._store(t, v_true)

    def _store(self, t: float, v: np.ndarray) -> None:
        """Measure ``v`` (plus noise) at ``t`` into ``_last`` and send it."""
        last = self._last
        if self._std > 0.0 or self._yaw_std > 0.0:
            self._advance_noise(t)
        if self._std > 0.0:
            np.add(v, self._noise, out=last[:3])
        else:
            last[:3] = v  # a plain copy keeps the ideal model bit-exact
        last[3:6] = self._p_true
        last[6] = self._yaw_true + self._yaw_noise
        self._send(t, last)

    def _send(self, t: float, x: np.ndarray) -> None:
        if self._latency == 0.0 and self._ready:  # skip the ring buffer (the ideal hot path)
            self._delivered[:] = x
            self._t_delivered = t
            self._sent_now = True
        else:
            self._push(t, x)

    def _advance_noise(self, t: float) -> None:
        # Exact discretisation of the Ornstein-Uhlenbeck process over the gap since the
        # last sample (gaps vary with tick jitter and dropouts).
        dt = t - self._t_noise
        self._t_noise = t
        a = 0.0 if self._tau is None else math.exp(-dt / self._tau)
        self._noise_rng.standard_normal(out=self._draw_buf)
        self._noise *= a
        self._noise += (self._std * math.sqrt(1.0 - a * a)) * self._draw_buf
        if self._yaw_std > 0.0:
            self._yaw_noise = a * self._yaw_noise + (self._yaw_std * math.sqrt(1.0 - a * a)) * float(
                self._yaw_rng.standard_normal())

    def _push(self, t: float, x: np.ndarray) -> None:
        cap = self._buf_t.shape[0]
        if self._count == cap:  # only with irregular observe() times; amortised O(1)
            order = (self._head + np.arange(cap)) % cap
            self._buf_t = np.concatenate([self._buf_t[order], np.empty(cap)])
            self._buf_x = np.concatenate([self._buf_x[order], np.empty((cap, _WIDTH))])
            self._head, cap = 0, 2 * cap
        j = (self._head + self._count) % cap
        self._buf_t[j] = t
        self._buf_x[j] = x
        self._count += 1

    def _pop_into_delivered(self) -> None:
        h = self._head
        self._delivered[:] = self._buf_x[h]
        self._t_delivered = float(self._buf_t[h])
        self._head = (h + 1) % self._buf_t.shape[0]
        self._count -= 1

    def ring_state(self) -> dict:
        """The sampling and delivery state the batched env's compiled bookkeeping continues
        from (cocarry_env/envs/batched.py): the grid, the latency, the samples in flight (oldest
        first: velocity and yaw rate), the delivered one, the last measured one (what a freeze
        repeats), the true yaw rate, and the velocity and yaw-rate noises' states."""
        cap = self._buf_t.shape[0]
        order = (self._head + np.arange(self._count)) % cap
        return {"every_tick": self._every_tick, "sent_now": self._sent_now, "period": self._period,
                "latency": self._latency, "tol": self._tol, "t0": self._t0, "t": self._t,
                "t_delivered": self._t_delivered, "k_next": int(self._k_next), "capacity": int(cap),
                "ring_t": self._buf_t[order].tolist(), "ring_v": self._buf_x[order, :3].ravel().tolist(),
                "ring_yaw": self._buf_x[order, 6].tolist(), "delivered": self._delivered[:3].tolist(),
                "delivered_yaw": float(self._delivered[6]), "last": self._last[[0, 1, 2, 6]].tolist(),
                "yaw_true": self._yaw_true, "noise_std": self._std,
                "noise_tau": 0.0 if self._tau is None else self._tau, "t_noise": self._t_noise,
                "noise": self._noise.tolist(), "yaw_noise_std": self._yaw_std, "yaw_noise": self._yaw_noise}

    def _draw_rows(self, duration: float) -> int:
        # At most one sample per tick and per sample period, plus slack.
        return int(math.ceil(duration / max(self._period, self.physics_dt))) + 16

    def noise_draws(self, duration: float) -> np.ndarray:
        """The velocity noise's next standard normal draws, enough for every sample of the next
        ``duration`` [s] (n, 3), taken from its stream in the order :meth:`observe` would take
        them (the batched env's compiled bookkeeping consumes them; this model then draws no
        more). Empty without velocity noise."""
        if self._std == 0.0:
            return np.zeros((0, 3))
        return self._noise_rng.standard_normal((self._draw_rows(duration), 3))

    def yaw_noise_draws(self, duration: float) -> np.ndarray:
        """:meth:`noise_draws` for the yaw-rate noise's stream, (n,); empty without it."""
        if self._yaw_std == 0.0:
            return np.zeros(0)
        return self._yaw_rng.standard_normal(self._draw_rows(duration))

    def fault_windows(self, duration: float) -> dict[str, dict[str, np.ndarray | float]]:
        """The dropouts and freezes of the next ``duration`` [s] from now, as :meth:`observe`
        will meet them, for the batched env's compiled bookkeeping: per kind (``"dropouts"``,
        ``"freezes"``) the random windows ``random`` (m, 2) [s] (start, end; sorted, disjoint),
        drawn from copies of the kind's stream in the order the lazy draw takes them, until
        one starts after ``duration``; the time ``horizon`` [s] up to which they are complete
        (the last one's end; inf without random faults); and the scripted windows ``scripted``
        (k, 2) [s]. A sample measured at ``t`` meets a fault when ``t + tol`` lies in one of
        them (half-open, as :class:`_Faults` tests). Takes nothing from the streams: this
        model, stepped on, draws the same windows."""
        out = {}
        for name, f in (("dropouts", self._dropouts), ("freezes", self._freezes)):
            rows: list[tuple[float, float]] = []
            horizon = math.inf
            if f.rate > 0.0:
                rng, start, end = copy.deepcopy(f.rng), f.start, f.end
                until = self._t + float(duration)
                rows.append((start, end))
                while start <= until:  # _Faults._draw, on a copy of its stream
                    start = end + rng.exponential(1.0 / f.rate)
                    end = start + rng.uniform(f.lo, f.hi)
                    rows.append((start, end))
                horizon = end
            out[name] = {"random": np.array(rows, dtype=float).reshape(-1, 2), "horizon": horizon,
                         "scripted": f.scripted_rows()}
        return out

    # --------------------------------------------------------------------------- outputs
    @property
    def reported_velocity(self) -> np.ndarray:
        """The hand velocity as delivered [m/s], (3,), a fresh copy."""
        return self._delivered[:3].copy()

    @property
    def reported_position(self) -> np.ndarray:
        """The hand position as delivered [m], (3,), a fresh copy; NaN if none was given."""
        return self._delivered[3:6].copy()

    @property
    def reported_yaw_rate(self) -> float:
        """The human's yaw rate as delivered [rad/s] (0 unless yaw rates are given)."""
        return float(self._delivered[6])

    @property
    def sample_time(self) -> float:
        """When the delivered sample was measured [s]."""
        return self._t_delivered

    @property
    def age(self) -> float:
        """Seconds since the delivered sample was measured [s]: latency plus hold time.

        Grows during a dropout; stays small during a freeze.
        """
        return self._t - self._t_delivered

    @property
    def fresh(self) -> bool:
        """True if the last :meth:`observe` delivered a new sample."""
        return self._fresh
