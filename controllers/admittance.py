"""The admittance controller of the ACI, Eq. 1: V_adm(s) = F_H(s) / (M_adm s + D_adm), per axis.

Each axis is the first-order system ``M dv/dt + D v = f`` with time constant ``tau = M / D``
and steady-state gain ``1 / D``. It is discretised exactly under a zero-order hold on the force
(the force measured at step k is held until step k + 1)::

    v[k+1] = a v[k] + (1 - a) f[k] / D,    a = exp(-D dt / M)

so a constant force gives the analytic step response at every sample for any ``dt`` (no
Euler error, no instability at large ``dt``). The coefficients are cached per ``dt``.

Sign convention (the env's, see ``controllers.observation``): ``f`` is the force the object
exerts on the robot's hand, tared at grasp, in the world frame. A human pulling the object
away from the robot pulls the hand toward the human, and ``v_adm`` moves the robot with the
pull.

An optional per-axis force deadband shrinks ``|f|`` by the deadband with the sign kept
(continuous: no jump at the edge of the band), so sensor noise and tare error below it do not
make the robot creep.

Non-finite forces raise :class:`ControllerInputError` before the state is touched: a NaN would
otherwise stay in ``v`` forever (``a * NaN``) and reach the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.errors import ConfigError, ControllerInputError

Vec3 = tuple[float, float, float]


def _as_vec3(name: str, value: float | tuple[float, ...], *, low: float, strict: bool) -> Vec3:
    """Normalise a scalar or 3-sequence config field to a 3-tuple of floats and range-check it.

    Args:
        name: field name, for the error message.
        value: a scalar (used on all three axes) or three values (x, y, z).
        low: lower bound of the allowed range.
        strict: whether ``low`` itself is excluded.
    """
    if np.ndim(value) == 0:
        value = (value, value, value)
    try:
        vals = tuple(float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number or three numbers, got {value!r}") from None
    if len(vals) != 3:
        raise ConfigError(f"{name} must have 3 entries (x, y, z), got {len(vals)}: {value!r}")
    bound = f"({low}, inf)" if strict else f"[{low}, inf)"
    for v in vals:
        if not math.isfinite(v) or v < low or (strict and v == low):
            raise ConfigError(f"{name} entries must be finite and in {bound}, got {value!r}")
    return vals  # type: ignore[return-value]


def check_dt(dt: float, name: str = "dt") -> float:
    """Return ``dt`` as a float if it is a finite positive time step [s], else raise ConfigError."""
    try:
        dt_f = float(dt)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number of seconds, got {dt!r}") from None
    if not (math.isfinite(dt_f) and dt_f > 0.0):
        raise ConfigError(f"{name} must be finite and in (0, inf) [s], got {dt!r}")
    return dt_f


@dataclass(frozen=True, kw_only=True)
class AdmittanceConfig:
    """Parameters of Eq. 1 (paper defaults, Section IV-B).

    Scalars are accepted for any field and used on all three axes; every field is stored as a
    3-tuple (x, y, z).

    Attributes:
        mass: desired mass, the diagonal of M_adm [kg], each in (0, inf).
        damping: desired damping, the diagonal of D_adm [N s/m], each in (0, inf).
        deadband: force deadband per axis [N], each in [0, inf); 0 turns it off.
    """

    mass: Vec3 = (4.0, 4.0, 4.0)
    damping: Vec3 = (45.0, 45.0, 45.0)
    deadband: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        # frozen: normalise through object.__setattr__ so every instance holds 3-tuples of floats
        object.__setattr__(self, "mass", _as_vec3("mass", self.mass, low=0.0, strict=True))
        object.__setattr__(self, "damping", _as_vec3("damping", self.damping, low=0.0, strict=True))
        object.__setattr__(
            self, "deadband", _as_vec3("deadband", self.deadband, low=0.0, strict=False)
        )

    @property
    def time_constant(self) -> Vec3:
        """Per-axis time constant tau = M / D [s]."""
        return tuple(m / d for m, d in zip(self.mass, self.damping, strict=True))  # type: ignore[return-value]


class AdmittanceFilter:
    """Eq. 1, discretised exactly (zero-order hold), one independent filter per axis.

    Args:
        config: the mass, damping and deadband.

    Attributes:
        config: the configuration this filter was built with.
    """

    def __init__(self, config: AdmittanceConfig | None = None) -> None:
        self.config = AdmittanceConfig() if config is None else config
        self._mass = np.array(self.config.mass, dtype=float)
        self._damping = np.array(self.config.damping, dtype=float)
        self._deadband = np.array(self.config.deadband, dtype=float)
        self._use_deadband = bool(np.any(self._deadband > 0.0))
        self._v = np.zeros(3)
        self._share_views()
        self._dt_cached: float | None = None
        # exp(-D dt / M) and (1 - a) / D per axis, as Python floats (set for each new dt)
        self._a_f = self._b_f = (0.0, 0.0, 0.0)
        self._deadband_f = tuple(self._deadband.tolist())
        self._v_f = (0.0, 0.0, 0.0)  # the state as Python floats (self._v mirrors it)

    def _share_views(self) -> None:
        # One read-only view handed out forever: callers see the state without copying it.
        self._v_out = self._v.view()
        self._v_out.flags.writeable = False

    def __getstate__(self) -> dict:
        # A copied view would be a separate array, no longer the state's: rebuilt on load.
        return {k: v for k, v in self.__dict__.items() if k != "_v_out"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._share_views()

    @property
    def v_adm(self) -> np.ndarray:
        """The current admittance velocity [m/s], (3,), read-only view overwritten by update."""
        return self._v_out

    def reset(self, v0: np.ndarray | None = None) -> None:
        """Set the filter state.

        Args:
            v0: initial velocity [m/s], (3,); None for rest.
        """
        if v0 is None:
            self._v.fill(0.0)
            self._v_f = (0.0, 0.0, 0.0)
            return
        v0 = np.asarray(v0, dtype=float)
        if v0.shape != (3,) or not np.all(np.isfinite(v0)):
            raise ControllerInputError(f"v0 must be a finite (3,) velocity [m/s], got {v0!r}")
        self._v[:] = v0
        self._v_f = tuple(self._v.tolist())

    def coefficients(self, dt: float) -> tuple[Vec3, Vec3]:
        """The exact discretisation at sample time ``dt`` [s]: per axis ``a = exp(-D dt / M)``
        [-] and ``b = (1 - a) / D`` [m/(N s)] (what a compiled copy of the filter runs)."""
        if dt != self._dt_cached:
            self._coefficients(dt)
        return self._a_f, self._b_f

    def _coefficients(self, dt: float) -> None:
        dt = check_dt(dt)
        a = np.exp(-self._damping * dt / self._mass)
        b = (1.0 - a) / self._damping
        self._a_f, self._b_f = tuple(a.tolist()), tuple(b.tolist())
        self._dt_cached = dt

    def update(self, f: np.ndarray, dt: float) -> np.ndarray:
        """Advance the filter by one sample.

        Args:
            f: force on the hand from the object, tared, world frame [N], (3,); held over dt.
            dt: sample time [s], > 0.

        Returns:
            v_adm at the end of the sample [m/s], (3,): a read-only view of the filter state,
            overwritten by the next update (copy it to keep it).

        Raises:
            ControllerInputError: ``f`` is not a finite (3,) vector (the state is unchanged).
            ConfigError: ``dt`` is not a finite positive number.
        """
        if np.shape(f) != (3,):
            raise ControllerInputError(f"force f must have shape (3,), got {np.shape(f)}")
        f0, f1, f2 = float(f[0]), float(f[1]), float(f[2])
        if not (math.isfinite(f0) and math.isfinite(f1) and math.isfinite(f2)):
            raise ControllerInputError(f"force f must be finite [N], got {np.asarray(f)!r}")
        if dt != self._dt_cached:
            self._coefficients(dt)
        # Per axis v <- a v + b f (with the deadband: b sign(f) max(|f| - deadband, 0)), in
        # scalars: three numbers are cheaper as Python floats than as numpy calls, and the
        # operations are the same IEEE ones in the same order.
        a, b, v = self._a_f, self._b_f, self._v
        if self._use_deadband:
            db = self._deadband_f
            w0 = math.copysign(max(abs(f0) - db[0], 0.0), f0) * b[0]
            w1 = math.copysign(max(abs(f1) - db[1], 0.0), f1) * b[1]
            w2 = math.copysign(max(abs(f2) - db[2], 0.0), f2) * b[2]
        else:
            w0, w1, w2 = b[0] * f0, b[1] * f1, b[2] * f2
        v0, v1, v2 = self._v_f
        self._v_f = (v0 * a[0] + w0, v1 * a[1] + w1, v2 * a[2] + w2)
        v[:] = self._v_f
        return self._v_out
