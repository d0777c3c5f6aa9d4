"""``aci_robust``: an adaptive index that survives motion-capture noise, rate, latency and eps.

The paper's Reference Generator (:mod:`controllers.aci`, kept unchanged as ``aci``)::

    alpha = 1 - int ||v_adm|| dt / (int ||v_h|| dt + eps)          (Eq. 2)
    v_d   = v_adm + alpha v_h                                      (Eq. 3)

Why Eq. 2 drifts on a rigid object. Model the object, in steady motion, by its transmission
``c`` in [0, 1]: the share of the human's motion that reaches the robot as force. A robot that
already feeds ``alpha v_h`` forward is dragged only by the rest, so its admittance velocity is

    v_adm = c (1 - alpha) v_h                                       (1)

(rigid closet: ``c = 1``, the robot's reference must keep up with the object; slack strap:
``c = 0``). Put (1) into Eq. 2: ``alpha' = 1 - c (1 - alpha)``. For ``c < 1`` this contracts to
alpha = 1; for the rigid object (``c = 1``) it is ``alpha' = alpha``: *every* alpha is an
equilibrium, the index has no restoring force and is set by transients (it falls at each start
only because the force leads the delayed hand velocity). Any bias of the ratio then ratchets
alpha upwards: with ``b`` the relative excess of the denominator, ``alpha' = alpha + b (1 -
alpha)``. Noise makes ``b > 0`` (``E||v + n|| > ||v||``: path length grows with noise while the
admittance velocity, filtered by the object and Eq. 1, stays smooth), and so does a large eps.
Hence closet alpha 0.08 -> 0.44 at 3 cm/s noise and 0.64 at eps = 1e-2 (issue 15).

The robust index. Three changes, each removing one of those causes:

1. *Divide out the known feedforward.* The robot knows the ``alpha w v_h`` it commanded (``w``
   the motion-capture confidence below). Solve (1) for the transmission and estimate it over
   the window W::

       c_hat = ||D_adm|| / ||D_free||,    alpha = 1 - c_hat, clipped to [0, alpha_max]

   with ``D_adm = int v_adm dt`` and ``D_free = int (1 - alpha w) v_h dt``, the human
   displacement *not* fed forward (each sample weighted by the alpha and weight applied
   before it, the ones its ``v_adm`` reflects). Under (1), ``c_hat = c`` whatever alpha was:
   the map ``alpha' = 1 - c`` has one fixed point, reached within a window, so a rigid
   object is pulled back to alpha = 0 instead of drifting. ``alpha_max < 1`` keeps
   ``D_free`` measurable: it is floored at ``(1 - alpha_max) ||D_h||`` (``D_h = int v_h dt``),
   which only acts when the human turned back within the window.
2. *Displacement, not path length.* Integrating the vectors before taking norms averages the
   noise out instead of accumulating it: band-limited noise of std ``s`` per axis and
   correlation time ``tau`` adds about ``s sqrt(2 tau W)`` per axis to ``D_h`` (3 cm/s at
   10 Hz: 3.8 mm over 0.5 s, against 6-12 cm of a 0.25 m/s walk), while its path length
   adds ``1.6 s W`` (2.4 cm) to every window even at rest. (Projecting ``D_adm`` on the
   human's direction was tried and dropped: a rigid object also transmits motion across that
   direction, the closet's tilt, and discarding it raised MOCA's closet alpha to 0.23.)
3. *A gate instead of eps.* While the human's window displacement ``||D_h||`` is below
   ``rest_distance`` (default 2 cm, about 3x the noise displacement above) the ratio is noise
   over noise, so alpha is held (``alpha_init`` after a reset). eps keeps its paper meaning,
   a guard against division by zero, which the gate already provides: the gate is
   ``max(rest_distance, eps)``, so eps has no effect at all up to ``rest_distance`` (the
   issue's 1e-2 m included) and beyond that only raises the gate.

Gain. ``alpha = k (1 - c_hat)``, clipped, with ``k = gain`` (default 1: alpha is the share of
the motion the object does not transmit). Eq. 2's closed loop is the limit ``k -> inf`` (every
``c < 1`` ends at alpha = 1, ``c = 1`` is neutral); a finite ``k > 1`` counts partial
transmission as more deformable while keeping alpha = 0 at ``c = 1``, and multiplies the
estimate's error by ``k``. On the modelled straps ``c_hat`` is 0.85-1 (the straps pull the
robots along the backwards walk: there ``v_adm`` equals ``v_h`` under admittance, as on the
closet), so a truthful index is low on the straps. Measured with ``cocarry-bench robustness``
(5 seeds, 9 sensing conditions): alpha while moving, closet 0.03-0.08 with ``k = 1`` and
0.06-0.17 with ``k = 2.5`` (Eq. 2: 0.07-0.64); straps 0.17-0.18 and 0.26-0.28 (Eq. 2:
0.58-0.79), where the human's force is about twice Eq. 2's (peak 24 N against 11 N).

Sample-and-hold at a lower motion-capture rate and latency leave (1) unchanged in steady state:
the sums integrate what the policy sees, and the feedforward term uses the same samples.

Rate limit. ``|d alpha / dt| <= alpha_rate_limit`` (default 4/s): the gate and the clip make
the raw index jump, and the prototype needed 4/s to avoid 34-68 N strap force spikes.

Motion-capture confidence. As in the ACI (same parameters and behaviour): while the sample's
age is at most ``vh_timeout`` the human term has weight ``w = 1``; beyond it ``w`` falls to 0
over ``vh_fade`` and comes back at the same rate. ``w`` multiplies the feedforward, and
therefore enters ``D_free`` too (a faded human term leaves the motion to the force).

Precedence: gate (hold) -> estimate -> clip -> rate limit -> alpha; then ``w`` in Eq. 3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.aci import (
    ReferenceIntegrator,
    SlidingWindowSum,
    _check_float,
    _norm3,
    check_same_dt,
    human_term_weight,
    rate_limited,
)
from controllers.admittance import ControllerInputError, check_dt
from controllers.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class RobustACIConfig:
    """Parameters of the robust Reference Generator; see the module docstring.

    Attributes:
        window: sliding window length W [s], in (0, inf); the paper's 0.5.
        eps: division guard [m], in (0, inf); the gate is max(rest_distance, eps) (module doc).
        rest_distance: human window displacement under which alpha is held [m], in (0, inf).
        alpha_max: largest alpha [-], in (0, 1); keeps the free motion measurable.
        alpha_init: alpha after a reset [-], in [0, 1]; 0 follows the force until the human
            has moved.
        alpha_rate_limit: largest |d alpha / dt| [1/s], in (0, inf); None turns it off.
        gain: k in ``alpha = k (1 - c_hat)`` [-], in [1, inf) (module doc, "Gain").
        compensate_feedforward: divide out the commanded ``alpha w v_h`` (step 1 of the
            module doc); False leaves the projected displacement ratio of steps 2-3 only.
        vh_timeout: motion-capture age beyond which the human term fades out [s], in
            [0, inf); None turns the fallback off.
        vh_fade: duration of that fade (and of the fade back in) [s], in [0, inf).
    """

    window: float = 0.5
    eps: float = 1e-6
    rest_distance: float = 0.02
    alpha_max: float = 0.95
    alpha_init: float = 0.0
    alpha_rate_limit: float | None = 4.0
    gain: float = 1.0
    compensate_feedforward: bool = True
    vh_timeout: float | None = 0.2
    vh_fade: float = 0.2

    def __post_init__(self) -> None:
        _check_float("window", self.window, 0.0, strict=True, unit=" [s]")
        _check_float("eps", self.eps, 0.0, strict=True, unit=" [m]")
        _check_float("rest_distance", self.rest_distance, 0.0, strict=True, unit=" [m]")
        _check_float("alpha_max", self.alpha_max, 0.0, strict=True, high=1.0)
        if self.alpha_max >= 1.0:
            raise ConfigError(f"alpha_max must be below 1 (module doc), got {self.alpha_max!r}")
        _check_float("alpha_init", self.alpha_init, 0.0, strict=False, high=1.0)
        if self.alpha_rate_limit is not None:
            _check_float(
                "alpha_rate_limit", self.alpha_rate_limit, 0.0, strict=True, unit=" [1/s] or None"
            )
        _check_float("gain", self.gain, 1.0, strict=False)
        if not isinstance(self.compensate_feedforward, bool):
            raise ConfigError(
                f"compensate_feedforward must be True or False, got {self.compensate_feedforward!r}"
            )
        if self.vh_timeout is not None:
            _check_float("vh_timeout", self.vh_timeout, 0.0, strict=False, unit=" [s] or None")
        _check_float("vh_fade", self.vh_fade, 0.0, strict=False, unit=" [s]")


class _WindowVector:
    """Three :class:`SlidingWindowSum`, one per axis: the window integral of a vector."""

    def __init__(self, n: int) -> None:
        self.axes = (SlidingWindowSum(n), SlidingWindowSum(n), SlidingWindowSum(n))
        self.n = n

    def clear(self) -> None:
        for s in self.axes:
            s.clear()

    def push(self, x0: float, x1: float, x2: float) -> None:
        a = self.axes
        a[0].push(x0)
        a[1].push(x1)
        a[2].push(x2)

    def totals(self) -> tuple[float, float, float]:
        a = self.axes
        return a[0].total, a[1].total, a[2].total


class RobustReferenceGenerator:
    """The robust adaptive index (module docstring), v_d (Eq. 3), x_d and xdot_d of one robot.

    Same interface as :class:`controllers.aci.ReferenceGenerator`.

    Args:
        config: the parameters.
        dt: sample time [s] to fix now; None fixes it at the first update after each reset.
    """

    def __init__(self, config: RobustACIConfig | None = None, dt: float | None = None) -> None:
        self.config = RobustACIConfig() if config is None else config
        self._fixed_dt = None if dt is None else check_dt(dt)
        self._dt: float | None = None
        self._win_adm: _WindowVector | None = None
        self._win_h: _WindowVector | None = None
        self._win_free: _WindowVector | None = None
        self._ref = ReferenceIntegrator()
        self.reset()

    def reset(self, x0: np.ndarray | None = None) -> None:
        """Empty the windows, set alpha to ``alpha_init`` and x_d to ``x0`` [m] (None: zeros)."""
        self._ref.reset(x0)
        self._alpha = self._alpha_raw = float(self.config.alpha_init)
        self._transmission = math.nan
        self._vh_weight = 1.0
        self._d_h = 0.0
        self._dt = None
        for win in (self._win_adm, self._win_h, self._win_free):
            if win is not None:
                win.clear()
        if self._fixed_dt is not None:
            self._set_dt(self._fixed_dt)

    def _set_dt(self, dt: float) -> None:
        n = max(1, round(self.config.window / dt))
        if self._win_adm is None or self._win_adm.n != n:
            self._win_adm, self._win_h, self._win_free = (
                _WindowVector(n), _WindowVector(n), _WindowVector(n))
        self._dt = dt

    @property
    def alpha(self) -> float:
        """The adaptive index used in Eq. 3 [-], in [0, alpha_max] (after gate and rate limit)."""
        return self._alpha

    @property
    def alpha_raw(self) -> float:
        """``1 - c_hat`` clipped, before the rate limit (the held value below the gate) [-]."""
        return self._alpha_raw

    @property
    def transmission(self) -> float:
        """The latest estimate c_hat of the object's transmission [-]; NaN below the gate."""
        return self._transmission

    @property
    def human_displacement(self) -> float:
        """||int v_h dt|| over the window [m]."""
        return self._d_h

    @property
    def vh_weight(self) -> float:
        """Weight of the human term from the motion-capture age [-], in [0, 1]."""
        return self._vh_weight

    @property
    def v_d(self) -> np.ndarray:
        """Desired end-effector linear velocity, Eq. 3 [m/s], (3,); read-only view."""
        return self._ref.v_d

    @property
    def xdot_d(self) -> np.ndarray:
        """Desired twist ``[v_d, 0, 0, 0]`` [m/s, rad/s], (6,); read-only view."""
        return self._ref.xdot_d

    @property
    def x_d(self) -> np.ndarray:
        """Desired end-effector position, the integral of v_d [m], (3,); read-only view."""
        return self._ref.x_d

    @property
    def dt(self) -> float | None:
        """The fixed sample time [s], or None before the first update."""
        return self._dt

    @property
    def n_samples(self) -> int | None:
        """Samples in each window, round(window / dt), or None before dt is known."""
        return None if self._dt is None else self._win_adm.n  # type: ignore[union-attr]

    def update(
        self, v_adm: np.ndarray, v_h: np.ndarray, dt: float, v_h_age: float = 0.0
    ) -> np.ndarray:
        """Advance by one sample: the robust alpha, then Eq. 3 for v_d, then x_d += v_d dt.

        Args:
            v_adm: admittance velocity from Eq. 1 [m/s], (3,).
            v_h: human velocity from motion capture, world frame [m/s], (3,).
            dt: sample time [s]; must equal the first update's.
            v_h_age: age of the motion-capture sample behind ``v_h`` [s], >= 0 (inf allowed).

        Returns:
            v_d [m/s], (3,): a read-only view overwritten by the next update (copy to keep).

        Raises:
            ControllerInputError: a velocity is not a finite (3,) vector, or ``v_h_age`` is NaN
                or negative (nothing is updated).
            ConfigError: ``dt`` is invalid or differs from the fixed sample time.
        """
        if self._dt is None:
            self._set_dt(check_dt(dt))
        else:
            check_same_dt(self._dt, dt)
        dt = self._dt
        cfg = self.config
        _norm3("v_adm", v_adm)
        _norm3("v_h", v_h)
        if not v_h_age >= 0.0:  # also catches NaN
            raise ControllerInputError(f"v_h_age must be >= 0 [s], got {v_h_age!r}")
        a0, a1, a2 = float(v_adm[0]), float(v_adm[1]), float(v_adm[2])
        h0, h1, h2 = float(v_h[0]), float(v_h[1]), float(v_h[2])

        # The windows (sums of samples; dt factored out, it cancels in the ratio). The free
        # motion uses the feedforward applied before this sample, the one v_adm reflects.
        keep = 1.0 - self._alpha * self._vh_weight if cfg.compensate_feedforward else 1.0
        self._win_adm.push(a0, a1, a2)  # type: ignore[union-attr]
        self._win_h.push(h0, h1, h2)  # type: ignore[union-attr]
        self._win_free.push(keep * h0, keep * h1, keep * h2)  # type: ignore[union-attr]
        dh0, dh1, dh2 = self._win_h.totals()  # type: ignore[union-attr]
        d_h = math.hypot(dh0, dh1, dh2) * dt
        self._d_h = d_h

        alpha = self._alpha  # held below the gate
        if d_h >= max(cfg.rest_distance, cfg.eps):
            da0, da1, da2 = self._win_adm.totals()  # type: ignore[union-attr]
            df0, df1, df2 = self._win_free.totals()  # type: ignore[union-attr]
            # The feedforward never covers more than alpha_max of the motion: the floor only
            # acts when the human turned back within the window.
            d_free = max(math.hypot(df0, df1, df2) * dt, (1.0 - cfg.alpha_max) * d_h)
            c_hat = math.hypot(da0, da1, da2) * dt / d_free
            self._transmission = c_hat
            alpha = min(max(cfg.gain * (1.0 - c_hat), 0.0), cfg.alpha_max)
        else:
            self._transmission = math.nan
        self._alpha_raw = alpha
        self._alpha = alpha = rate_limited(alpha, self._alpha, cfg.alpha_rate_limit, dt)
        # motion-capture confidence: fade the human term out with age, back in at the same rate
        self._vh_weight = w = human_term_weight(v_h_age, self._vh_weight, cfg.vh_timeout,
                                                cfg.vh_fade, dt)
        return self._ref.advance(v_adm, v_h, alpha * w, dt)  # Eq. 3, then x_d integrates it
