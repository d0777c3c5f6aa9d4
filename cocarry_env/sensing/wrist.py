"""Wrist force/torque sensor faults: what a real F/T sensor does to the tared wrist force.

:class:`WristSensor` takes the true, tared, world-frame force on the robot's hand once per
policy step and returns what the sensor chain would report. Effects are applied in the order
the signal meets them:

1. **Bias drift** (``bias_drift_rate``): a random walk added to every axis, standard
   deviation ``bias_drift_rate * sqrt(t)`` after ``t`` seconds (strain-gauge thermal drift).
   It is **not compensated**: only a re-tare removes it (:meth:`WristSensor.retare`, which a
   controller may call while the robot stands still and unloaded). Its size is exposed as
   :attr:`WristSensor.drift_magnitude` (and its episode maximum, :attr:`max_drift_magnitude`)
   so experiments can report how far the tare had gone.
2. **Noise** (``noise_std``): white Gaussian noise per axis at the policy rate (the same model
   as ``WristSensorConfig.noise_std``).
3. **Spikes** (``spike_rate``, ``spike_magnitude``): single-sample outliers (EMI, cable
   knocks) arriving as a Poisson process; each adds ``spike_magnitude`` along a uniformly
   random direction to one sample. Every injected spike is counted in :attr:`spikes`.
4. **Saturation** (``saturation``): each axis is clipped to ``+-saturation[axis]``, as the
   sensor's ADC does (the ATI Axia80-M20, calibration SI-500-20: 500, 500, 900 N). A sample
   with at least one axis clipped is counted in :attr:`saturated_samples` (and each clipped
   axis in :attr:`saturated_axis_samples`). Clipping is per axis, so a saturated reading is
   also wrong in direction, not only in magnitude; nothing downstream can undo it.
5. **Spike filter** (``spike_filter``): ``"none"`` passes the (saturated) sample through;
   ``"median3"`` outputs, per axis, the median of the last three samples. This rejects any
   single-sample spike completely (an outlier is never the middle of three values unless two
   of the three are outliers in the same direction), at a cost of **one sample of latency**
   on every signal (on a ramp the output is the previous sample; a step appears one sample
   late). Two spikes in consecutive samples pass. The filter's history starts filled with
   the first sample, so the first outputs equal it.

Simplification, stated: saturation is applied to the tared force in the frame the force is
given in (the env: world frame), about the tare point. The real sensor clips the raw reading
in its own frame, offset by the tare (the hand's weight and the static load), so with the
arm rotated or a large tare its real limits differ by up to the tare's size. With every fault
off (the defaults but ``saturation``) :meth:`WristSensor.measure` returns exactly
``np.clip(f_true, -saturation, saturation)``, bit for bit: the env's current sensor model.

Randomness comes only from the generator passed to :meth:`WristSensor.reset`: three
independent child generators (drift, noise, spikes) are spawned from it, which advances its
seed sequence but draws nothing from its stream, so enabling one fault does not change the
others' draws (the same convention as :class:`cocarry_env.sensing.mocap.MotionCapture`).
The batched env's compiled bookkeeping runs :meth:`WristSensor.measure`'s arithmetic in C++
(``cocarry_env/loop/book_wrist.hpp``) on an episode's draws taken at the reset from the same
streams in the same order (:meth:`WristSensor.compiled_state`). :meth:`WristSensor.retare` has
no caller in the env or the controllers (a user's model may call it); the batched env's copies
keep no Python sensor to call it on, so the compiled one has no re-tare.

Example::

    sensor = WristSensor(WristFaults(noise_std=0.5, spike_rate=1.0, spike_magnitude=80.0,
                                     spike_filter="median3"))
    sensor.reset(rng)
    f_meas = np.zeros(3)
    every policy step:
        sensor.measure(f_true, dt, out=f_meas)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cocarry_env.config.checks import non_negative, positive_triple
from cocarry_env.errors import ConfigError, SimulationError

__all__ = ["SPIKE_FILTERS", "WRIST_COUNTS", "WRIST_MAGNITUDES", "WristFaults", "WristSensor",
           "WristSensorConfig"]

SPIKE_FILTERS: tuple[str, ...] = ("none", "median3")
# WristSensor's episode counts and drift norms [N], by attribute name (an env's wrist_state()).
WRIST_COUNTS: tuple[str, ...] = ("samples", "saturated_samples", "saturated_axis_samples", "spikes")
WRIST_MAGNITUDES: tuple[str, ...] = ("drift_magnitude", "max_drift_magnitude")


@dataclass(frozen=True, kw_only=True)
class WristSensorConfig:
    """The wrist force/torque sensor (ATI Axia80-M20 calibration SI-500-20, ROBOT_DATA.md).

    Attributes:
        force_range: saturation per axis (x, y, z) in the sensor frame [N]: 500, 500, 900.
        noise_std: white noise per axis at the policy rate [N].
    """

    force_range: tuple[float, float, float] = (500.0, 500.0, 900.0)
    noise_std: float = 0.0

    def __post_init__(self) -> None:
        positive_triple("WristSensorConfig", "force_range", self.force_range)
        non_negative("WristSensorConfig", "noise_std", self.noise_std)


_AXIS_RANGE = WristSensorConfig().force_range  # Axia80-M20: 500, 500, 900 N


def _nonneg(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"WristFaults.{name} must be a real number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise ConfigError(f"WristFaults.{name} must be finite and >= 0, got {value!r}")
    return v


@dataclass(frozen=True, kw_only=True)
class WristFaults:
    """Fault model of the wrist F/T sensor (a superset of :class:`WristSensorConfig`).

    Attributes:
        noise_std: white noise per axis at the policy rate [N], >= 0.
        bias_drift_rate: random-walk bias, standard deviation per sqrt(second) per axis
            [N/sqrt(s)] (written [N/s] in the brief), >= 0; not compensated (re-tare).
        saturation: clipping level per axis (x, y, z) [N], each > 0.
        spike_rate: Poisson rate of single-sample spikes [1/s], >= 0.
        spike_magnitude: norm of each spike [N], >= 0.
        spike_filter: ``"none"`` or ``"median3"`` (3-sample median per axis, one sample of
            latency).
    """

    noise_std: float = 0.0
    bias_drift_rate: float = 0.0
    saturation: tuple[float, float, float] = _AXIS_RANGE
    spike_rate: float = 0.0
    spike_magnitude: float = 0.0
    spike_filter: str = "none"

    def __post_init__(self) -> None:
        for name in ("noise_std", "bias_drift_rate", "spike_rate", "spike_magnitude"):
            object.__setattr__(self, name, _nonneg(name, getattr(self, name)))
        try:
            sat = tuple(self.saturation)
        except TypeError:
            raise ConfigError(
                f"WristFaults.saturation must be 3 numbers (x, y, z) [N], got {self.saturation!r}"
            ) from None
        if len(sat) != 3:
            raise ConfigError(f"WristFaults.saturation must have 3 entries (x, y, z), got {sat!r}")
        sat = tuple(_nonneg("saturation", s) for s in sat)
        if min(sat) <= 0.0:
            raise ConfigError(f"WristFaults.saturation entries must be > 0 [N], got {sat!r}")
        object.__setattr__(self, "saturation", sat)
        if self.spike_filter not in SPIKE_FILTERS:
            raise ConfigError(
                f"WristFaults.spike_filter {self.spike_filter!r} is unknown; "
                f"valid: {', '.join(SPIKE_FILTERS)}"
            )

    @classmethod
    def from_sensor_config(cls, config: WristSensorConfig, **faults: object) -> WristFaults:
        """The faults matching an env's :class:`WristSensorConfig` (range and noise); fault
        fields given as keywords are added (or override those two)."""
        fields: dict[str, object] = {"saturation": tuple(config.force_range), "noise_std": config.noise_std}
        fields.update(faults)
        return cls(**fields)

    @classmethod
    def resolve(cls, faults: WristFaults | None, sensor: WristSensorConfig) -> WristFaults:
        """The faults an env runs: ``faults`` (``EnvConfig.wrist_faults``) when given, else
        those of its ``sensor`` config (``EnvConfig.wrist_sensor``)."""
        return faults if faults is not None else cls.from_sensor_config(sensor)

    @property
    def is_ideal(self) -> bool:
        """True when :meth:`WristSensor.measure` only clips (no drift, noise, spikes or filter)."""
        return (self.noise_std == 0.0 and self.bias_drift_rate == 0.0
                and (self.spike_rate == 0.0 or self.spike_magnitude == 0.0)
                and self.spike_filter == "none")


class WristSensor:
    """Applies :class:`WristFaults` to the tared world-frame wrist force, one policy step at a time.

    Call :meth:`reset` at the start of each episode, then :meth:`measure` once per policy
    step. :meth:`measure` allocates no arrays of its own (numpy's call machinery aside) and
    keeps nothing per call.

    Args:
        config: the faults; a :class:`WristSensorConfig` is converted with
            :meth:`WristFaults.from_sensor_config`; ideal (clip only) if None.

    Attributes (counters, cleared by :meth:`reset`):
        samples: calls to :meth:`measure`.
        saturated_samples: samples with at least one axis clipped.
        saturated_axis_samples: clipped axes, summed over samples.
        spikes: spikes injected.
    """

    def __init__(self, config: WristFaults | WristSensorConfig | None = None) -> None:
        if config is None:
            config = WristFaults()
        elif isinstance(config, WristSensorConfig):
            config = WristFaults.from_sensor_config(config)
        elif not isinstance(config, WristFaults):
            raise ConfigError(
                f"WristSensor config must be WristFaults or WristSensorConfig, got {type(config).__name__}"
            )
        self.config = config
        self._sat_t = tuple(float(v) for v in config.saturation)
        self._median = config.spike_filter == "median3"
        self._spiky = config.spike_rate > 0.0 and config.spike_magnitude > 0.0
        self._bias = np.zeros(3)
        self._draw = np.zeros(3)
        self._raw = np.zeros(3)
        self._hist = np.zeros((3, 3))  # median filter: the last three samples, oldest first
        self._lo = np.zeros(3)
        self._hi = np.zeros(3)
        self._drift_rng: np.random.Generator | None = None
        self._noise_rng: np.random.Generator | None = None
        self._spike_rng: np.random.Generator | None = None
        self._n_hist = 0
        self.samples = 0
        self.saturated_samples = 0
        self.saturated_axis_samples = 0
        self.spikes = 0
        self.max_drift_magnitude = 0.0
        self._ready = False

    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode: zero bias (freshly tared), empty filter, counters cleared.

        Args:
            rng: the only source of randomness; three child generators are spawned from it
                (its stream is not drawn from).
        """
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"WristSensor.reset needs a numpy Generator, got {type(rng).__name__}")
        self._drift_rng, self._noise_rng, self._spike_rng = rng.spawn(3)
        self._bias[:] = 0.0
        self._n_hist = 0
        self.samples = self.saturated_samples = self.saturated_axis_samples = self.spikes = 0
        self.max_drift_magnitude = 0.0
        self._ready = True

    def retare(self) -> None:
        """Zero the drifted bias, as a re-tare at rest would (the fault counters stay)."""
        self._bias[:] = 0.0

    @property
    def bias(self) -> np.ndarray:
        """The current (uncompensated) bias per axis [N], a copy."""
        return self._bias.copy()

    @property
    def drift_magnitude(self) -> float:
        """Norm of the current bias [N]: how far the tare has drifted."""
        b = self._bias
        return math.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])

    def compiled_state(self, n_samples: int, dt: float) -> dict[str, Any]:
        """This sensor's state now and the randomness of its next ``n_samples`` samples, for the
        batched env's compiled bookkeeping (``cocarry_env/loop/book_wrist.hpp``, which then runs
        :meth:`measure`'s arithmetic; this model draws no more in the episode).

        Each stream is drawn in the order :meth:`measure` draws it, sample by sample at the
        fixed period ``dt``: the drift's and the noise's normal draws already scaled (as
        :meth:`measure` scales them), and the spikes' decisions simulated (a uniform per sample,
        three normals after each hit), kept as the samples that get one and their vectors.

        Args:
            n_samples: samples to draw for, >= 0 (more than the episode takes is harmless).
            dt: the sample period [s], > 0.

        Returns:
            ``bias`` (3,) [N], ``hist`` (9,) the filter's last three samples [N] and
            ``n_hist``, the counters (``samples``, ``saturated_samples``,
            ``saturated_axis_samples``, ``spikes``, ``max_drift``), ``horizon``
            (``n_samples``; 0 for a sensor that draws nothing), ``drift`` and ``noise``
            (n_samples, 3) [N] (empty when off),
            ``spike_at`` (m,) int64 sample indices from the next one and ``spike`` (m, 3) [N].
        """
        if not self._ready:
            raise SimulationError("WristSensor.compiled_state() called before reset()")
        cfg, n = self.config, int(n_samples)
        empty = np.zeros((0, 3))
        drift = noise = empty
        if cfg.bias_drift_rate > 0.0:
            drift = self._drift_rng.standard_normal((n, 3))
            drift *= cfg.bias_drift_rate * math.sqrt(dt)
        if cfg.noise_std > 0.0:
            noise = self._noise_rng.standard_normal((n, 3))
            noise *= cfg.noise_std
        spike_at, spikes = self._spike_draws(n, dt) if self._spiky else ([], [])
        random = cfg.bias_drift_rate > 0.0 or cfg.noise_std > 0.0 or self._spiky
        return {"bias": self._bias.tolist(), "hist": self._hist.ravel().tolist(), "n_hist": self._n_hist,
                "samples": self.samples, "saturated_samples": self.saturated_samples,
                "saturated_axis_samples": self.saturated_axis_samples, "spikes": self.spikes,
                "max_drift": self.max_drift_magnitude, "horizon": n if random else 0, "drift": drift,
                "noise": noise,
                "spike_at": np.array(spike_at, dtype=np.int64),
                "spike": np.array(spikes, dtype=float).reshape(-1, 3)}

    def _spike_draws(self, n: int, dt: float) -> tuple[list[int], list[np.ndarray]]:
        """The next ``n`` samples' spikes as :meth:`measure` would draw them: which samples get
        one and its vector [N]. The uniforms come in blocks; at a hit the stream is rewound to
        the block's start and replayed up to the hit, so the normals after it are the ones
        :meth:`measure` would draw."""
        cfg, rng = self.config, self._spike_rng
        p = -math.expm1(-cfg.spike_rate * dt)
        at: list[int] = []
        vectors: list[np.ndarray] = []
        k = 0
        while k < n:
            start = rng.bit_generator.state
            u = rng.random(min(n - k, 1024))
            hits = np.flatnonzero(u < p)
            if not hits.size:
                k += len(u)
                continue
            j = int(hits[0])
            rng.bit_generator.state = start
            rng.random(j + 1)
            d = rng.standard_normal(3)
            norm = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            if norm > 0.0:
                d *= cfg.spike_magnitude / norm
                at.append(k + j)
                vectors.append(d)
            k += j + 1
        return at, vectors

    def measure(self, f_true: np.ndarray, dt: float, out: np.ndarray) -> np.ndarray:
        """One policy step: the sensor's reading of the true force.

        Args:
            f_true: the true tared force [N], (3,); not modified (unless it is ``out``).
            dt: time since the previous sample [s], > 0 (the policy period).
            out: where the reading goes, a float64 array of shape (3,); may be ``f_true``.

        Returns:
            ``out``.

        Raises:
            SimulationError: before :meth:`reset`, or if ``f_true`` is not finite.
            ConfigError: if ``dt`` is not finite and > 0, or ``out`` has the wrong shape.
        """
        if not self._ready:
            raise SimulationError("WristSensor.measure() called before reset()")
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0.0):
            raise ConfigError(f"WristSensor.measure: dt must be finite and > 0 [s], got {dt!r}")
        if out.shape != (3,) or out.dtype != np.float64:
            raise ConfigError(f"WristSensor.measure: out must be float64 (3,), got {out.dtype} {out.shape}")
        f0, f1, f2 = float(f_true[0]), float(f_true[1]), float(f_true[2])
        if not (math.isfinite(f0) and math.isfinite(f1) and math.isfinite(f2)):
            raise SimulationError(f"WristSensor.measure: the true force is not finite: {[f0, f1, f2]}")
        cfg = self.config
        raw = self._raw
        raw[0], raw[1], raw[2] = f0, f1, f2  # copy first: f_true may be out
        if cfg.bias_drift_rate > 0.0:
            self._drift_rng.standard_normal(out=self._draw)
            self._draw *= cfg.bias_drift_rate * math.sqrt(dt)
            self._bias += self._draw
            raw += self._bias
            self.max_drift_magnitude = max(self.max_drift_magnitude, self.drift_magnitude)
        if cfg.noise_std > 0.0:
            self._noise_rng.standard_normal(out=self._draw)
            self._draw *= cfg.noise_std
            raw += self._draw
        if self._spiky:
            p = -math.expm1(-cfg.spike_rate * dt)  # P(at least one arrival in dt)
            if self._spike_rng.random() < p:
                d = self._draw
                self._spike_rng.standard_normal(out=d)
                norm = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
                if norm > 0.0:  # probability zero otherwise
                    d *= cfg.spike_magnitude / norm
                    raw += d
                    self.spikes += 1
        # Saturation, per axis, counted (scalar code: three axes are cheaper than ufunc calls).
        n_clip = 0
        for i, lim in enumerate(self._sat_t):
            v = raw[i]
            if v > lim:
                raw[i] = lim
                n_clip += 1
            elif v < -lim:
                raw[i] = -lim
                n_clip += 1
        if n_clip:
            self.saturated_samples += 1
            self.saturated_axis_samples += n_clip
        self.samples += 1
        if not self._median:
            out[:] = raw
            return out
        h = self._hist
        if self._n_hist == 0:
            h[:] = raw  # history starts filled with the first sample
            self._n_hist = 3
        else:
            h[0] = h[1]
            h[1] = h[2]
            h[2] = raw
        # median(a, b, c) = max(min(a, b), min(max(a, b), c)), per axis.
        np.minimum(h[0], h[1], out=self._lo)
        np.maximum(h[0], h[1], out=self._hi)
        np.minimum(self._hi, h[2], out=self._hi)
        np.maximum(self._lo, self._hi, out=out)
        return out
