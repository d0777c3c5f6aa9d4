"""Free paths: timed waypoints with heading (turns on the spot, arcs), and the sampled plan.

A :class:`WaypointPathConfig` is a timed sequence of :class:`Waypoint` poses of the human's
torso: planar offset ``x, y`` and height ``z`` from the start [m], heading ``yaw`` (world yaw
of the torso) [rad]. Between two waypoints the torso moves as one minimum-jerk segment (the
same phase ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` as the paper's path, so velocity and
acceleration are zero at every waypoint and the whole path is C2): along the straight chord,
or, with ``arc`` != 0, along the circular arc from the previous waypoint that sweeps that
signed angle (+ counter-clockwise); height and heading follow the same phase. A waypoint that
only changes the heading is a turn on the spot; one that changes nothing is a rest. Minimum
jerk per segment is the natural extension of the paper's path (Flash & Hogan 1985 for point
to point reaching, used by the paper for the human's intent); a smoothing spline through the
waypoints would not stop at them, which a co-carrying team asked to "stop here" should.

Labels. Each moving segment is a sub-movement and its own label, named by the waypoint's
``name`` or, without one, by its kind and index: ``walk_1``, ``turn_2``, ``arc_3``,
``lift_4`` (height only); every still phase is ``rest`` (label 0). Segments sharing a name
form one sub-movement (like the paper's down-up).

:class:`SampledPath` is how every path that is not the paper's exact schedule is followed:
the plan (position, heading and their rates, plus walking sway if asked for) sampled at the
physics step from t = 0, interpolated linearly between samples. The Python loop and the
compiled loop read the same samples with the same formula, so they agree to round-off; the
physics ticks fall on the samples, so the interpolation adds nothing there.

Example::

    cfg = WaypointPathConfig(waypoints=(
        Waypoint(t=0.0), Waypoint(t=4.0, x=-1.0, name="back"),
        Waypoint(t=6.0, x=-1.0, yaw=math.pi / 2, name="turn"),
        Waypoint(t=10.0, x=-1.6, y=0.6, yaw=math.pi / 2, arc=-math.pi / 2)))
    path = build_path(cfg, dt=0.001)
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

import numpy as np

from cocarry_env.config.checks import real_number
from cocarry_env.errors import ConfigError
from cocarry_env.paths.paper import (
    MAX_VERTICAL_SPEED,
    MAX_WALK_SPEED,
    NEGLIGIBLE_MOVE,
    REST,
    PathPlan,
    PlanTable,
    min_jerk_acceleration,
    min_jerk_phase,
    min_jerk_rate,
)

__all__ = ["Waypoint", "WaypointPathConfig", "WaypointPlan", "SampledPath", "build_path",
           "check_plan_speeds", "EvaluatedPlan", "PlanSource", "Offsets", "REST_LABEL",
           "MIN_WAYPOINT_STEP"]

REST_LABEL = "rest"
_TURN_EPS = 1e-12  # [rad] a heading change below this is no turn
_MAX_YAW_RATE = 2.0 * math.pi  # [rad/s] a full turn a second: beyond it, a units mistake
MIN_WAYPOINT_STEP = 1e-6
"""[s] The shortest time between two waypoints: a shorter step cannot be followed at any physics
step, and its minimum-jerk phase would divide by a vanishing duration."""


@dataclass(frozen=True, kw_only=True)
class Waypoint:
    """One timed pose of the human's torso, relative to the start.

    Attributes:
        t: time of arrival [s], >= 0, increasing along the path.
        x, y: planar offset from the start [m], world frame (the human starts facing +x).
        z: height offset of the torso (and so of the hands) [m].
        yaw: heading, the torso's world yaw [rad] (0: facing +x, pi/2: facing +y), taken as
            written, not wrapped: from 170 deg to -170 deg the human turns 340 deg clockwise;
            write 190 deg for the short way.
        arc: signed angle [rad] of the circular arc from the previous waypoint to this one
            (+: counter-clockwise seen from above); 0 (default) walks the straight chord.
        name: the segment's label and sub-movement name (default: kind and index).
    """

    t: float
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw: float = 0.0
    arc: float = 0.0
    name: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", real_number("Waypoint", "t", self.t, ">= 0"))
        for name in ("x", "y", "z", "yaw", "arc"):
            object.__setattr__(self, name, real_number("Waypoint", name, getattr(self, name)))
        if not abs(self.arc) < 2.0 * math.pi:
            raise ConfigError(f"Waypoint.arc must lie within (-2 pi, 2 pi) rad, got {self.arc!r}")
        if self.name is not None and (not isinstance(self.name, str) or not self.name.strip()
                                      or self.name == REST_LABEL):
            raise ConfigError(f"Waypoint.name must be a non-empty string other than {REST_LABEL!r}, "
                              f"got {self.name!r}")


@dataclass(frozen=True, kw_only=True)
class WaypointPathConfig:
    """A free path: timed waypoints joined by minimum-jerk segments (module docstring).

    Attributes:
        waypoints: at least two; the first is the start pose (its offsets and heading must be
            0: the scene places the human, facing +x) and its ``t`` the start delay.
        end_hold: rest after the last waypoint [s], >= 0.
    """

    waypoints: tuple[Waypoint, ...]
    end_hold: float = 1.0

    def __post_init__(self) -> None:
        wps = tuple(self.waypoints) if isinstance(self.waypoints, (tuple, list)) else None
        if wps is None or len(wps) < 2 or not all(isinstance(w, Waypoint) for w in wps):
            raise ConfigError("WaypointPathConfig.waypoints must be a sequence of at least two Waypoint, "
                              f"got {self.waypoints!r}")
        object.__setattr__(self, "waypoints", wps)
        object.__setattr__(self, "end_hold",
                           real_number("WaypointPathConfig", "end_hold", self.end_hold, ">= 0"))
        first = wps[0]
        if (first.x, first.y, first.z, first.yaw, first.arc) != (0.0, 0.0, 0.0, 0.0, 0.0):
            raise ConfigError("WaypointPathConfig: the first waypoint is the human's start and must have "
                              f"x = y = z = yaw = arc = 0 (offsets are from it), got {first}")
        for k, (a, b) in enumerate(zip(wps[:-1], wps[1:], strict=True), start=1):
            if not b.t - a.t >= MIN_WAYPOINT_STEP:
                raise ConfigError(f"WaypointPathConfig: waypoint {k} has t = {b.t:g} s, not at least "
                                  f"{MIN_WAYPOINT_STEP:g} s after waypoint {k - 1}'s {a.t:g} s "
                                  "(times must increase)")
            if b.arc != 0.0 and math.hypot(b.x - a.x, b.y - a.y) < NEGLIGIBLE_MOVE:
                raise ConfigError(f"WaypointPathConfig: waypoint {k} has an arc but the same x, y as "
                                  "the previous one (an arc needs a chord; a turn on the spot changes yaw)")
        check_plan_speeds(WaypointPlan(self), "WaypointPathConfig")

    @property
    def turns(self) -> bool:
        """Whether any waypoint's heading differs from the start's."""
        return any(abs(w.yaw) > _TURN_EPS for w in self.waypoints)

    @property
    def down(self) -> float:
        """The deepest the path lowers the hands below the start [m], >= 0 (floor checks)."""
        return max(0.0, -min(w.z for w in self.waypoints))

    def plan(self) -> WaypointPlan:
        return WaypointPlan(self)

    def paced(self, factor: float) -> WaypointPathConfig:
        """The same waypoints reached ``factor`` times as fast (every time divided by it)."""
        return replace(self, waypoints=tuple(replace(w, t=w.t / factor) for w in self.waypoints),
                       end_hold=self.end_hold / factor)

    def pace(self) -> dict[str, float]:
        """The path's peak planar speed [m/s] (what :meth:`paced` scales), for reports."""
        return {"speed": float(WaypointPlan(self).peak_planar_speed)}


def check_plan_speeds(plan, owner: str, step: float = 0.01,
                      error: type[ConfigError] = ConfigError) -> None:
    """Refuse a plan asking for an impossible planar speed, yaw rate or vertical speed (a units
    or timing mistake), checked every ``step`` [s], with ``error`` (a ConfigError) naming where."""
    t = np.arange(0.0, plan.duration + step, step)
    v = plan.velocities(t)
    planar = np.hypot(v[:, 0], v[:, 1])
    for what, values, limit, unit in (("planar speed", planar, MAX_WALK_SPEED, "m/s"),
                                      ("vertical speed", np.abs(v[:, 2]), MAX_VERTICAL_SPEED, "m/s"),
                                      ("yaw rate", np.abs(plan.yaw_rates(t)), _MAX_YAW_RATE, "rad/s")):
        k = int(np.argmax(values))
        if not np.all(np.isfinite(values)):
            where = t[np.argmin(np.isfinite(values))]
            raise error(f"{owner}: the {what} is not finite near t = {where:.2f} s")
        if values[k] > limit:
            raise error(f"{owner}: the {what} reaches {values[k]:.3g} {unit} at t = {t[k]:.2f} s, "
                              f"more than a walking human's {limit:g} {unit} (check the times and units)")


MAX_SAMPLED_DURATION = 600.0
"""The longest path sampled at the physics step [s] (its table is held in memory per env)."""


class _Segment:
    """One minimum-jerk segment between two waypoints: a chord or an arc, height and heading."""

    def __init__(self, a: Waypoint, b: Waypoint) -> None:
        self.t0, self.T = a.t, b.t - a.t
        self.p0 = np.array([a.x, a.y, a.z])
        self.dp = np.array([b.x - a.x, b.y - a.y, b.z - a.z])
        self.yaw0, self.dyaw = a.yaw, b.yaw - a.yaw
        self.arc = b.arc
        if self.arc != 0.0:
            # The arc in the start tangent's frame: p = p0 + k (sin(th)/arc t0 + (1 - cos(th))/arc n0),
            # th = s arc, k = L (arc/2) / sin(arc/2) (the arc's length). No centre or radius: those
            # cancel catastrophically as arc -> 0, where this tends to the chord.
            chord = self.dp[:2]
            length = float(np.hypot(*chord))
            half = 0.5 * self.arc
            c, sn = math.cos(-half), math.sin(-half)  # the start tangent: the chord turned by -arc/2
            self.t0_dir = np.array([c * chord[0] - sn * chord[1], sn * chord[0] + c * chord[1]]) / length
            self.n0_dir = np.array([-self.t0_dir[1], self.t0_dir[0]])  # its left
            self.arc_length = length * half / math.sin(half)
        # A displacement under NEGLIGIBLE_MOVE (or a heading change under _TURN_EPS) is none:
        # the segment rests at its start (the next one starts within a nanometre of it).
        planar = float(np.hypot(*self.dp[:2]))
        if planar >= NEGLIGIBLE_MOVE:
            self.kind = "arc" if self.arc != 0.0 else "walk"
        elif abs(self.dyaw) > _TURN_EPS:
            self.kind = "turn"
        elif abs(self.dp[2]) >= NEGLIGIBLE_MOVE:
            self.kind = "lift"
        else:
            self.kind = REST_LABEL
        if planar < NEGLIGIBLE_MOVE:
            self.dp[:2] = 0.0
        if abs(self.dp[2]) < NEGLIGIBLE_MOVE:
            self.dp[2] = 0.0
        if abs(self.dyaw) <= _TURN_EPS:
            self.dyaw = 0.0

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """Position (n, 3), velocity (n, 3), acceleration (n, 3), heading (n,), yaw rate (n,)."""
        tau = np.clip((t - self.t0) / self.T, 0.0, 1.0)
        s = min_jerk_phase(tau)
        ds = min_jerk_rate(tau, self.T)
        dds = min_jerk_acceleration(tau, self.T)
        p = self.p0 + s[:, None] * self.dp
        v = ds[:, None] * self.dp
        a = dds[:, None] * self.dp
        if self.arc != 0.0:
            th = s * self.arc
            k, t0, n0 = self.arc_length, self.t0_dir, self.n0_dir
            # sin(th)/arc = s sinc(th), (1 - cos th)/arc = s sin(th/2) sinc(th/2): finite as arc -> 0
            along = k * s * np.sinc(th / np.pi)
            side = k * s * np.sin(0.5 * th) * np.sinc(0.5 * th / np.pi)
            p[:, 0] = self.p0[0] + along * t0[0] + side * n0[0]
            p[:, 1] = self.p0[1] + along * t0[1] + side * n0[1]
            c, sn = np.cos(th), np.sin(th)
            tx, ty = c * t0[0] + sn * n0[0], c * t0[1] + sn * n0[1]  # the tangent at th
            nx, ny = -ty, tx
            speed, curv_acc = k * ds, k * ds * ds * self.arc  # along the arc; centripetal
            v[:, 0], v[:, 1] = speed * tx, speed * ty
            a[:, 0] = k * dds * tx + curv_acc * nx
            a[:, 1] = k * dds * ty + curv_acc * ny
        return p, v, a, self.yaw0 + s * self.dyaw, ds * self.dyaw


class EvaluatedPlan:
    """The vectorised queries of an analytic plan, from its ``evaluate(times)`` (position,
    velocity, acceleration (n, 3), heading, yaw rate (n,) at 1-D times), and its sub-movements
    from its ``labels(times)``: every label but rest is its own sub-movement."""

    def sub_movements(self, times) -> np.ndarray:
        """Index into ``sub_movement_names`` at ``times``, -1 for rest."""
        table = _sub_movement_index(self.label_names, self.sub_movement_names)
        return table[self.labels(times)]

    def positions(self, times):
        return self.evaluate(times)[0].reshape(np.shape(times) + (3,))

    def velocities(self, times):
        return self.evaluate(times)[1].reshape(np.shape(times) + (3,))

    def accelerations(self, times):
        return self.evaluate(times)[2].reshape(np.shape(times) + (3,))

    def headings(self, times):
        return self.evaluate(times)[3].reshape(np.shape(times))

    def yaw_rates(self, times):
        return self.evaluate(times)[4].reshape(np.shape(times))


class WaypointPlan(EvaluatedPlan):
    """The analytic plan of a :class:`WaypointPathConfig` (vectorised queries; the human
    follows it through :class:`SampledPath`, see :func:`build_path`)."""

    def __init__(self, config: WaypointPathConfig) -> None:
        self.config = config
        wps = config.waypoints
        self._segs = [_Segment(a, b) for a, b in zip(wps[:-1], wps[1:], strict=True)]
        self.start_delay = wps[0].t
        self.duration = wps[-1].t + config.end_hold
        self._t0 = np.array([s.t0 for s in self._segs])
        names = []
        for k, (seg, wp) in enumerate(zip(self._segs, wps[1:], strict=True), start=1):
            names.append(REST_LABEL if seg.kind == REST_LABEL else (wp.name or f"{seg.kind}_{k}"))
        self._names = names
        self.sub_movement_names = tuple(dict.fromkeys(n for n in names if n != REST_LABEL))
        self.label_names = (REST_LABEL, *self.sub_movement_names)
        self._seg_label = np.array([self.label_names.index(n) for n in names], dtype=np.int64)
        # The same tables as Python numbers, for label(t), which the env asks every policy step.
        self._t0_list, self._seg_label_list = self._t0.tolist(), self._seg_label.tolist()
        self.turns = config.turns

    @property
    def peak_planar_speed(self) -> float:
        """The fastest planar speed of the plan [m/s] (checked on a 10 ms grid)."""
        v = self.velocities(np.arange(0.0, self.duration + 0.01, 0.01))
        return float(np.max(np.hypot(v[:, 0], v[:, 1])))

    def _segment_of(self, t: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self._t0, t, side="right") - 1, 0, len(self._segs) - 1)

    def evaluate(self, times: np.ndarray) -> tuple[np.ndarray, ...]:
        """Position, velocity, acceleration (n, 3) and heading, yaw rate (n,) at ``times`` (1-D)."""
        t = np.asarray(times, dtype=float).ravel()
        idx = self._segment_of(t)
        out = [np.zeros((t.size, 3)), np.zeros((t.size, 3)), np.zeros((t.size, 3)),
               np.zeros(t.size), np.zeros(t.size)]
        for k, seg in enumerate(self._segs):
            mask = idx == k
            if np.any(mask):
                for o, part in zip(out, seg.evaluate(t[mask]), strict=True):
                    o[mask] = part
        return tuple(out)

    def labels(self, times) -> np.ndarray:
        t = np.asarray(times, dtype=float)
        inside = (t >= self.start_delay) & (t < self.config.waypoints[-1].t)
        return np.where(inside, self._seg_label[self._segment_of(t)], REST)

    def label(self, t: float) -> int:
        """:meth:`labels` at one time, on Python numbers (the segment by bisection, as
        ``searchsorted``)."""
        if not self.start_delay <= t < self.config.waypoints[-1].t:
            return REST
        k = min(max(bisect.bisect_right(self._t0_list, t) - 1, 0), len(self._segs) - 1)
        return self._seg_label_list[k]

    @property
    def end_offset(self) -> np.ndarray:
        w = self.config.waypoints[-1]
        return np.array([w.x, w.y, w.z])


@runtime_checkable
class PlanSource(Protocol):
    """What :class:`SampledPath` samples: an analytic plan's vectorised queries and its labels
    (:class:`WaypointPlan`, :class:`cocarry_env.paths.recorded.RecordedPlan`, or
    :class:`~cocarry_env.paths.paper.HumanPath` when walking sway is added to the paper's path)."""

    duration: float
    label_names: tuple[str, ...]
    sub_movement_names: tuple[str, ...]
    turns: bool

    def positions(self, times: np.ndarray) -> np.ndarray: ...
    def velocities(self, times: np.ndarray) -> np.ndarray: ...
    def accelerations(self, times: np.ndarray) -> np.ndarray: ...
    def headings(self, times: np.ndarray) -> np.ndarray: ...
    def yaw_rates(self, times: np.ndarray) -> np.ndarray: ...
    def labels(self, times: np.ndarray) -> np.ndarray: ...
    def sub_movements(self, times: np.ndarray) -> np.ndarray: ...
    @property
    def end_offset(self) -> np.ndarray: ...


Offsets = Callable[[np.ndarray, PlanSource], tuple[np.ndarray, np.ndarray]]
"""Extra motion added to a sampled plan (walking sway):
``(times, source) -> (offsets (n, 3) [m], their velocities (n, 3) [m/s])``."""


def _sub_movement_index(label_names: tuple[str, ...], sub_names: tuple[str, ...]) -> np.ndarray:
    """Label index -> sub-movement index (-1 for rest): each non-rest label is one sub-movement."""
    return np.array([sub_names.index(n) if n in sub_names else -1 for n in label_names], dtype=np.int64)


class SampledPath:
    """A plan sampled at the physics step (:class:`~cocarry_env.paths.paper.PathPlan`): what the human
    follows for every path but the paper's exact schedule, in both loops.

    Args:
        source: the analytic plan (vectorised ``positions``, ``velocities``,
            ``accelerations``, ``headings``, ``yaw_rates``, ``labels``; ``duration``,
            ``label_names``, ``sub_movement_names``, ``end_offset``, ``turns``).
        dt: sample step [s], the physics step.
        offsets: optional extra motion added to the samples (walking sway): a callable
            ``(times, source) -> (position offsets (n, 3), their velocities (n, 3))``.
    """

    def __init__(self, source: PlanSource, dt: float, offsets: Offsets | None = None) -> None:
        if not (isinstance(dt, (int, float)) and dt > 0.0 and math.isfinite(dt)):
            raise ConfigError(f"SampledPath: dt must be a positive number of seconds, got {dt!r}")
        self.source = source
        self.config = getattr(source, "config", None)
        self.duration = float(source.duration)
        if self.duration > MAX_SAMPLED_DURATION:  # about 0.6 kB per sample: 10 min is 350 MB at 1 kHz
            raise ConfigError(f"SampledPath: the path lasts {self.duration:.4g} s, more than "
                              f"{MAX_SAMPLED_DURATION:g} s (times in ms? split a long recording into "
                              "episodes)")
        self.sample_dt = float(dt)
        self.label_names = tuple(source.label_names)
        self.sub_movement_names = tuple(source.sub_movement_names)
        self.turns = bool(source.turns)
        n = max(2, int(math.ceil(self.duration / dt - 1e-9)) + 1)
        t = np.arange(n) * dt
        p, v = source.positions(t), source.velocities(t)
        if offsets is not None:
            dp, dv = offsets(t, source)
            p, v = p + dp, v + dv
        self._samples = np.ascontiguousarray(np.column_stack(
            [p, source.headings(t), v, source.yaw_rates(t)]))
        self._acc = source.accelerations(t)
        # python lists of the rows for the scalar queries (every physics tick)
        self._rows = self._samples.tolist()
        self._n = n

    # ------------------------------------------------------------------ the sampled plan
    def _locate(self, t: float) -> tuple[int, float]:
        """Sample index k and weight w in [0, 1]: value = row[k] + w (row[k + 1] - row[k]).
        The compiled loop's formula (``_fast_loop.cpp``, human_targets) is the same."""
        u = t / self.sample_dt
        if not u > 0.0:
            return 0, 0.0
        k = math.floor(u)
        if k >= self._n - 1:
            return self._n - 2, 1.0
        return k, u - k

    def _value(self, t: float, col: int) -> float:
        k, w = self._locate(float(t))
        a, b = self._rows[k][col], self._rows[k + 1][col]
        return a + w * (b - a)

    def position(self, t: float, out: np.ndarray | None = None) -> np.ndarray:
        out = np.empty(3) if out is None else out
        k, w = self._locate(float(t))
        a, b = self._rows[k], self._rows[k + 1]
        for i in range(3):
            out[i] = a[i] + w * (b[i] - a[i])
        return out

    def velocity(self, t: float, out: np.ndarray | None = None) -> np.ndarray:
        out = np.empty(3) if out is None else out
        k, w = self._locate(float(t))
        a, b = self._rows[k], self._rows[k + 1]
        for i in range(3):
            out[i] = a[4 + i] + w * (b[4 + i] - a[4 + i])
        return out

    def heading(self, t: float) -> float:
        """The torso's planned world yaw at ``t`` [rad]."""
        return self._value(t, 3)

    def yaw_rate(self, t: float) -> float:
        """The planned yaw rate at ``t`` [rad/s]."""
        return self._value(t, 7)

    def _interp(self, times, cols) -> np.ndarray:
        t = np.asarray(times, dtype=float)
        u = np.clip(t / self.sample_dt, 0.0, self._n - 1)
        k = np.minimum(np.floor(u).astype(np.int64), self._n - 2)
        w = (u - k)[..., None]
        a, b = self._samples[k][..., cols], self._samples[k + 1][..., cols]
        return a + w * (b - a)

    def positions(self, times) -> np.ndarray:
        return self._interp(times, slice(0, 3))

    def velocities(self, times) -> np.ndarray:
        return self._interp(times, slice(4, 7))

    def accelerations(self, times) -> np.ndarray:
        """The source's acceleration (without sway) at the nearest earlier sample [m/s^2]."""
        t = np.asarray(times, dtype=float)
        k = np.clip(np.floor(t / self.sample_dt).astype(np.int64), 0, self._n - 1)
        return self._acc[k]

    def headings(self, times) -> np.ndarray:
        return self._interp(times, slice(3, 4))[..., 0]

    def yaw_rates(self, times) -> np.ndarray:
        return self._interp(times, slice(7, 8))[..., 0]

    def plan_table(self) -> PlanTable:
        return PlanTable(segments=None, samples=self._samples, sample_dt=self.sample_dt)

    # ------------------------------------------------------------------------- labels
    def label(self, t: float) -> int:
        t = float(t)
        if not 0.0 <= t < self.duration:
            return REST
        if isinstance(self.source, WaypointPlan):  # its scalar label: no arrays for one time
            return self.source.label(t)
        return int(self.labels(np.array([t]))[0])

    def labels(self, times) -> np.ndarray:
        t = np.asarray(times, dtype=float)
        return np.where((t >= 0.0) & (t < self.duration), self.source.labels(t), REST)

    def sub_movement(self, t: float) -> str | None:
        k = int(self.sub_movements(np.array([float(t)]))[0])
        return None if k < 0 else self.sub_movement_names[k]

    def sub_movements(self, times) -> np.ndarray:
        """The source's sub-movement index at ``times`` (-1: none), -1 outside the plan."""
        t = np.asarray(times, dtype=float)
        return np.where((t >= 0.0) & (t < self.duration), self.source.sub_movements(t), -1)

    @property
    def sub_movement_spans(self) -> dict[str, tuple[float, float]]:
        """``{sub-movement: (t_start, t_end)}`` [s] from the labels on the sample grid."""
        t = np.arange(self._n) * self.sample_dt
        subs = self.sub_movements(t)
        spans = {}
        for k, name in enumerate(self.sub_movement_names):
            (hits,) = np.nonzero(subs == k)
            if hits.size:
                spans[name] = (float(t[hits[0]]), float(t[hits[-1]] + self.sample_dt))
        return spans

    @property
    def end_offset(self) -> np.ndarray:
        return np.asarray(self.source.end_offset, dtype=float).copy()

    def __repr__(self) -> str:
        return f"SampledPath({type(self.source).__name__}, duration={self.duration:.3f} s, n={self._n})"


def build_path(config, dt: float, offsets: Offsets | None = None) -> PathPlan:
    """The path the human follows for ``config`` (any path config: ``PathConfig``,
    ``WaypointPathConfig``, ``RecordedPathConfig``).

    The paper's path without extra motion keeps its exact minimum-jerk schedule
    (:class:`~cocarry_env.paths.paper.HumanPath`: the golden episodes are computed on it); every
    other plan, or any plan with ``offsets`` (walking sway), is sampled at ``dt``.
    """
    plan = config.plan()
    if offsets is None and isinstance(plan, PathPlan):  # a plan the loops can follow as it is
        return plan
    return SampledPath(plan, dt, offsets)
