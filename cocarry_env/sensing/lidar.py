"""Each robot's planar laser scanner: MuJoCo ray casts from its base, at a scanner's rate,
range and noise.

The SUMMIT-XL STEEL base carries planar scanners at two opposite corners (Hokuyo UST-class:
270 deg each, 0.06-10 m, +-40 mm accuracy, 25 ms scan, 40 Hz). Their fused scan is modelled as
one 360 deg ring of ``n_beams`` rays from the base centre at ``height`` above the floor, cast
with ``mj_multiRay`` against every geom except the robot's own base body, on a fixed
schedule of ``1 / rate`` s, at the first env step at or after each due time (sample and hold
between scans), ranges clipped to ``[range_min, range_max]``
(no return reads ``range_max``) with Gaussian noise ``noise_std``, drawn from the scanner's own
stream (a child generator the env spawns for each scanner at every reset, after the motion
capture's and the wrist sensors', so the scans' draws do not shift any other model's and a
batch can draw a whole episode's noise at the reset: :meth:`LaserScanner.noise_draws`).
72 beams (5 deg) stand for the real scanners' 0.25-0.36 deg: enough to see a pillar, a wall's
edge and a doorway; raise it for finer work (the cost is linear in it).

Beam ``k`` points at ``yaw + 2 pi k / n_beams`` in the world (``yaw`` the base's heading):
beam 0 straight ahead. Only this robot's own scan reaches its observation (no shared map).

The batched env's compiled bookkeeping casts the same scan from C++
(``cocarry_env/loop/book_lidar.hpp``) on this scanner's buffers
(:meth:`LaserScanner.compiled_state`), checked against :meth:`LaserScanner.scan` in
``tests/test_vector_lidar.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from cocarry_env.config.checks import non_negative, positive
from cocarry_env.errors import ConfigError

__all__ = ["LaserConfig", "LaserScanner"]


@dataclass(frozen=True, kw_only=True)
class LaserConfig:
    """A planar scanner on every robot's base (defaults: Hokuyo UST-10LX-like, fused to 360 deg).

    Attributes:
        n_beams: rays per scan, >= 4.
        range_min, range_max: the measurable range [m].
        noise_std: Gaussian range noise [m] (+-40 mm accuracy ~ 0.02 m std).
        rate: scans per second [Hz].
        height: height of the scan plane above the floor [m].
    """

    n_beams: int = 72
    range_min: float = 0.06
    range_max: float = 10.0
    noise_std: float = 0.02
    rate: float = 40.0
    height: float = 0.20

    def __post_init__(self) -> None:
        n = self.n_beams
        if isinstance(n, bool) or not isinstance(n, int) or not 4 <= n <= 4096:
            raise ConfigError(f"LaserConfig.n_beams must be an integer in [4, 4096], got {self.n_beams!r}")
        non_negative("LaserConfig", "range_min", self.range_min)
        positive("LaserConfig", "range_max", self.range_max)
        if self.range_min >= self.range_max:
            raise ConfigError(
                f"LaserConfig: range_min {self.range_min} must be below range_max {self.range_max}")
        non_negative("LaserConfig", "noise_std", self.noise_std)
        positive("LaserConfig", "rate", self.rate)
        positive("LaserConfig", "height", self.height)

    @property
    def angles(self) -> np.ndarray:
        """Beam angles relative to the base's heading [rad], (n_beams,)."""
        return 2.0 * math.pi * np.arange(self.n_beams) / self.n_beams


class LaserScanner:
    """One robot's scanner.

    Args:
        model: the compiled scene.
        base_body: the body the scanner is fixed to (it is not seen by its own rays).
        yaw_qpos: qpos index of the base's yaw joint.
        config: the scanner.
    """

    def __init__(self, model: mujoco.MjModel, base_body: int, yaw_qpos: int, config: LaserConfig) -> None:
        self.config = config
        self._body = int(base_body)
        self._yaw = int(yaw_qpos)
        self._angles = config.angles
        n = config.n_beams
        self._vec = np.zeros((n, 3))
        self._geom = np.zeros(n, dtype=np.int32)
        self._dist = np.zeros(n)
        self._origin = np.zeros(3)
        self.ranges = np.full(n, config.range_max)
        self._due = np.zeros(1)  # the next scan's due time [s] (an array: the C++ scan writes it)
        self._rng: np.random.Generator | None = None

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Start an episode: the schedule from t = 0, every range at ``range_max``.

        Args:
            rng: the scanner's own noise stream (the env spawns one per scanner); None: no noise.
        """
        self._due[0] = 0.0
        self.ranges[:] = self.config.range_max
        self._rng = rng

    def update(self, model: mujoco.MjModel, data: mujoco.MjData, t: float) -> bool:
        """Scan if one is due at time ``t`` [s]; returns whether it scanned."""
        if t + 1e-12 < self._due[0]:
            return False
        # A fixed schedule (not "one period after the last scan"): scans happen at the first
        # update at or after each due time, so the mean rate is the configured one even when it
        # does not divide the caller's rate; a long gap does not cause a burst of catch-up scans.
        period = 1.0 / self.config.rate
        self._due[0] += period
        if self._due[0] <= t:
            self._due[0] = t + period
        self.scan(model, data)
        return True

    def scan(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """Cast the rays now; the ranges [m], (n_beams,) (also in :attr:`ranges`), with noise
        from the stream :meth:`reset` was given."""
        cfg = self.config
        self._origin[:2] = data.xpos[self._body, :2]
        self._origin[2] = cfg.height
        heading = self._angles + data.qpos[self._yaw]
        self._vec[:, 0] = np.cos(heading)
        self._vec[:, 1] = np.sin(heading)
        mujoco.mj_multiRay(model, data, self._origin, self._vec.reshape(-1), None, True, self._body,
                           self._geom, self._dist, None, cfg.n_beams, cfg.range_max)
        r = np.where(self._geom >= 0, self._dist, cfg.range_max)
        if self._rng is not None and cfg.noise_std > 0:
            r += cfg.noise_std * self._rng.standard_normal(cfg.n_beams)
        np.clip(r, cfg.range_min, cfg.range_max, out=self.ranges)
        return self.ranges

    def noise_draws(self, duration: float, update_dt: float) -> np.ndarray:
        """The range noise's next standard normal draws, one row per scan, enough for every scan
        of the next ``duration`` [s] with :meth:`update` called every ``update_dt`` [s]
        ((k, n_beams)), taken from the scanner's stream in the order :meth:`scan` would take
        them (the batched env's compiled bookkeeping consumes them; this model then draws no
        more). Empty without noise."""
        if self._rng is None or self.config.noise_std == 0.0:
            return np.zeros((0, self.config.n_beams))
        # Scans are at least one period apart (the schedule above) and one update at most: one
        # per period or update, plus the ends.
        gap = max(1.0 / self.config.rate, update_dt)
        rows = int(math.ceil(max(duration, 0.0) / gap)) + 2
        return self._rng.standard_normal((rows, self.config.n_beams))

    def compiled_state(self, duration: float, update_dt: float) -> dict:
        """What the compiled scan (``book_lidar.hpp``) runs on for the next ``duration`` [s],
        updated every ``update_dt`` [s]: the config, the body and yaw joint, this scanner's own
        buffers (the C++ scan writes :attr:`ranges`, the origin, the beam directions and the
        due time in place, so :meth:`points_world` still reads the last scan) and the
        episode's noise draws."""
        cfg = self.config
        return {"n_beams": cfg.n_beams, "range_min": cfg.range_min, "range_max": cfg.range_max,
                "noise_std": cfg.noise_std, "rate": cfg.rate, "height": cfg.height,
                "angles": self._angles, "body": self._body, "yaw_qpos": self._yaw, "due": self._due,
                "ranges": self.ranges, "origin": self._origin, "vec": self._vec,
                "draws": self.noise_draws(duration, update_dt)}

    def points_world(self, below: float) -> np.ndarray:
        """The last scan's returns closer than ``below`` [m] to the scanner, as world (x, y)
        [m], (k, 2) (from the pose the scan was taken at)."""
        near = self.ranges < min(below, self.config.range_max - 1e-9)
        r = self.ranges[near]
        return self._origin[:2] + np.stack([r * self._vec[near, 0], r * self._vec[near, 1]], axis=1)
