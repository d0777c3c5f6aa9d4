"""Human safety monitor: the human's interaction force per body region against ISO/TS 15066.

Limits. ISO/TS 15066:2016 *Robots and robotic devices -- Collaborative robots*, Annex A
(Table A.2, biomechanical limits for power and force limiting), as commonly cited:
maximum permissible quasi-static contact force per body region, and transient contact
limits twice those. The table below holds only the regions the human model touches the
object with, plus the arm and chest regions next to them. **Verify these figures against the
standard before relying on them**: they are copied from secondary sources (NOTES.md), not
from the standard's text.

=================  ======================  =================
ISO body region    quasi-static [N]        transient [N]
=================  ======================  =================
hand (fingers)     140                     280
lower_arm (wrist)  160                     320
upper_arm (elbow)  150                     300
back_shoulders     210                     420
chest              140                     280
=================  ======================  =================

Caveats, stated: ISO/TS 15066 sets limits for contacts between a collaborative robot and a
person (power and force limiting). In co-carrying the force reaches the person through the
object and the person pushes back on purpose, so this monitor applies the contact limits as
a conservative proxy for "the robots make the human carry too much", not as a compliance
claim. The monitor checks each region's force magnitude on its own, never a sum over regions
(nor the vector sum, which cancels opposite forces). Which force to check is the caller's
choice: the env's ``f_human_regions`` is the human's effort *beyond* holding the static load
(tared); the env itself checks ``f_human_regions_total``, the region's whole force with its
share of the static load.

Classification, per region, at each :meth:`HumanSafetyMonitor.update` with force ``F``:

* ``F`` above the **transient** limit: a ``"transient"`` violation, whatever its duration.
* ``F`` above the **quasi-static** limit for ``transient_duration`` (0.5 s) or longer, counted
  continuously: a ``"quasi_static"`` violation. Shorter excursions between the two limits are
  transient contacts and allowed.
* a non-finite ``F``: an ``"invalid"`` violation (fail safe: a broken reading stops).

Time above the quasi-static limit is counted with a backward rectangle rule: a sample above
the limit adds the time since the previous update (the force is assumed to have been above
since just after the previous sample; conservative by up to one sample period). The first
update after :meth:`HumanSafetyMonitor.reset` adds nothing. A force equal to a limit is
within it.

Protective stop. With ``protective_stop=True`` the first violation latches
``stop_requested`` until :meth:`HumanSafetyMonitor.reset` (a protective stop needs a
deliberate restart). The env is then expected to hold the robots still (``v_d = 0``) and end
the episode with ``termination_reason = "protective_stop"``. Integration sketch (env side)::

    monitor = HumanSafetyMonitor(env.human.region_names, protective_stop=True)
    monitor.reset()                                   # in reset()
    status = monitor.update(self.time, self._f_regions)   # after each policy step's sensing
    if status.stop_requested: self._v_d[:] = 0.0; reason = "protective_stop"

Env region names (``left_hand``, ``right_hand``, ``left_shoulder``, ``right_shoulder``) map
to ISO regions through :data:`ENV_REGION_MAP`; a region already named after an ISO region
maps to itself.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from cocarry_env.errors import CocarryError, ConfigError, SimulationError, UnknownNameError

__all__ = [
    "ENV_REGION_MAP",
    "ISO_TS_15066_LIMITS",
    "VIOLATION_KINDS",
    "HumanSafetyMonitor",
    "RegionStatus",
    "SafetyInputError",
    "SafetyLimits",
    "SafetyStatus",
    "ViolationEvent",
]

# ISO/TS 15066:2016 Annex A, Table A.2, as commonly cited (verify against the standard):
# ISO body region -> (quasi-static limit, transient limit) [N]; transient = 2 x quasi-static.
ISO_TS_15066_LIMITS: Mapping[str, tuple[float, float]] = MappingProxyType({
    "hand": (140.0, 280.0),
    "lower_arm": (160.0, 320.0),
    "upper_arm": (150.0, 300.0),
    "back_shoulders": (210.0, 420.0),
    "chest": (140.0, 280.0),
})

ENV_REGION_MAP: Mapping[str, str] = MappingProxyType({
    "left_hand": "hand",
    "right_hand": "hand",
    "left_shoulder": "back_shoulders",
    "right_shoulder": "back_shoulders",
})
"""The env's human attachment names -> ISO/TS 15066 body regions."""

VIOLATION_KINDS: tuple[str, ...] = ("transient", "quasi_static", "invalid")


class SafetyInputError(CocarryError, ValueError):
    """A force given to the safety monitor has the wrong shape, names or sign."""


class _LimitTable(Mapping):
    """A read-only, hashable mapping ISO region -> (quasi_static, transient) [N], so that
    :class:`SafetyLimits` can sit in frozen, hashable configs."""

    __slots__ = ("_items",)

    def __init__(self, table: dict[str, tuple[float, float]]) -> None:
        self._items = tuple(table.items())

    def __getitem__(self, key: str) -> tuple[float, float]:
        for k, v in self._items:
            if k == key:
                return v
        raise KeyError(key)

    def __iter__(self):
        return (k for k, _ in self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(frozenset(self._items))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Mapping) and dict(self._items) == dict(other)

    def __repr__(self) -> str:
        return repr(dict(self._items))


def _limit(owner: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{owner} must be a real number [N], got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ConfigError(f"{owner} must be finite and > 0 [N], got {value!r}")
    return v


@dataclass(frozen=True, kw_only=True)
class SafetyLimits:
    """Force limits per ISO body region.

    Attributes:
        regions: ISO region -> (quasi_static, transient) limits [N], with
            0 < quasi_static <= transient; ISO/TS 15066 Annex A as commonly cited by default
            (:data:`ISO_TS_15066_LIMITS`). Stored read-only and hashable.
        transient_duration: an excursion above the quasi-static limit shorter than this is a
            transient contact; this long or longer, a quasi-static violation [s], > 0.
    """

    regions: Mapping[str, tuple[float, float]] = field(default_factory=lambda: dict(ISO_TS_15066_LIMITS))
    transient_duration: float = 0.5

    def __post_init__(self) -> None:
        if not isinstance(self.regions, Mapping) or not self.regions:
            raise ConfigError(f"SafetyLimits.regions must be a non-empty mapping, got {self.regions!r}")
        table = {}
        for name, pair in self.regions.items():
            if not isinstance(name, str):
                raise ConfigError(f"SafetyLimits.regions: region names must be strings, got {name!r}")
            try:
                qs, tr = pair
            except (TypeError, ValueError):
                raise ConfigError(
                    f"SafetyLimits.regions[{name!r}] must be (quasi_static, transient) [N], got {pair!r}"
                ) from None
            qs = _limit(f"SafetyLimits.regions[{name!r}] quasi_static", qs)
            tr = _limit(f"SafetyLimits.regions[{name!r}] transient", tr)
            if tr < qs:
                raise ConfigError(
                    f"SafetyLimits.regions[{name!r}]: transient limit {tr} N is below the "
                    f"quasi-static limit {qs} N"
                )
            table[name] = (qs, tr)
        object.__setattr__(self, "regions", _LimitTable(table))
        d = self.transient_duration
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not (math.isfinite(d) and d > 0):
            raise ConfigError(f"SafetyLimits.transient_duration must be finite and > 0 [s], got {d!r}")
        object.__setattr__(self, "transient_duration", float(d))

    def quasi_static(self, region: str) -> float:
        return self.regions[region][0]

    def transient(self, region: str) -> float:
        return self.regions[region][1]


@dataclass(frozen=True)
class RegionStatus:
    """One monitored region after an update.

    Attributes:
        region: the env's region name; iso_region: the ISO body region it is checked as.
        force: this update's force [N]; peak: the largest since reset [N] (NaN-free).
        time_above: length of the current excursion above the quasi-static limit [s]
            (0 when below); total_time_above: summed over the episode [s].
        violation: this update's violation kind (one of :data:`VIOLATION_KINDS`) or None.
    """

    region: str
    iso_region: str
    force: float
    peak: float
    time_above: float
    total_time_above: float
    violation: str | None


@dataclass(frozen=True)
class ViolationEvent:
    """The start of a violation: a region entering a violation kind it was not in."""

    t: float
    region: str
    iso_region: str
    kind: str
    force: float


@dataclass(frozen=True)
class SafetyStatus:
    """The monitor after an update.

    Attributes:
        t: the update's time [s].
        regions: region name -> :class:`RegionStatus`.
        violation: True if any region violates a limit at this update.
        stop_requested: True once a violation has occurred with ``protective_stop`` on
            (latched until reset).
        new_events: violations that started at this update.
    """

    t: float
    regions: Mapping[str, RegionStatus]
    violation: bool
    stop_requested: bool
    new_events: tuple[ViolationEvent, ...]


class HumanSafetyMonitor:
    """Checks the human's interaction force per body region against :class:`SafetyLimits`.

    Args:
        region_names: the regions in the order arrays given to :meth:`update` use (the env's
            ``human.region_names``).
        limits: the limit table; ISO/TS 15066 as commonly cited if None.
        protective_stop: request a (latched) protective stop on the first violation.
        region_map: region name -> ISO region; :data:`ENV_REGION_MAP` if None. A name that
            is itself a region of ``limits`` maps to itself.

    Raises:
        UnknownNameError: a region with no ISO region in ``limits``.
    """

    def __init__(self, region_names: Sequence[str], limits: SafetyLimits | None = None,
                 protective_stop: bool = False, region_map: Mapping[str, str] | None = None) -> None:
        self.limits = SafetyLimits() if limits is None else limits
        if not isinstance(self.limits, SafetyLimits):
            raise ConfigError(f"limits must be SafetyLimits, got {type(self.limits).__name__}")
        if isinstance(region_names, str):
            region_names = (region_names,)
        self.region_names: tuple[str, ...] = tuple(region_names)
        if not self.region_names:
            raise ConfigError("HumanSafetyMonitor needs at least one region name")
        if len(set(self.region_names)) != len(self.region_names):
            raise ConfigError(f"HumanSafetyMonitor: duplicate region names in {self.region_names}")
        rmap = ENV_REGION_MAP if region_map is None else region_map
        iso = []
        for name in self.region_names:
            target = rmap.get(name, name)
            if target not in self.limits.regions:
                raise UnknownNameError(
                    f"region {name!r} maps to no ISO region of the limits table (mapped to "
                    f"{target!r}); ISO regions: {', '.join(self.limits.regions)}"
                )
            iso.append(target)
        self.iso_regions: tuple[str, ...] = tuple(iso)
        self.protective_stop = bool(protective_stop)
        self._index = {n: i for i, n in enumerate(self.region_names)}
        n = len(self.region_names)
        self._qs = np.array([self.limits.quasi_static(r) for r in iso])
        self._tr = np.array([self.limits.transient(r) for r in iso])
        self._force = np.zeros(n)
        self.reset()

    # ------------------------------------------------------------------ episode
    def reset(self) -> None:
        """Clear peaks, timers, events and the protective stop."""
        n = len(self.region_names)
        self._t: float | None = None
        self._peak = np.zeros(n)
        self._above = np.zeros(n)
        self._total_above = np.zeros(n)
        self._kind: list[str | None] = [None] * n
        self.stop_requested = False
        self.events: list[ViolationEvent] = []
        self.status: SafetyStatus | None = None

    @property
    def peaks(self) -> dict[str, float]:
        """Peak force per region since reset [N]."""
        return {n: float(p) for n, p in zip(self.region_names, self._peak, strict=True)}

    @property
    def violated(self) -> bool:
        """True if any violation occurred since reset."""
        return bool(self.events)

    def compiled_book(self, on: bool) -> dict[str, object]:
        """The monitor's constants for the batched env's compiled bookkeeping (``_fast_loop.cpp``'s
        Book, ``book_safety.hpp``'s SafetyBook, which runs :meth:`update` on the regions' total
        forces after each step's drop test; ``on``: update at every step). Its state starts
        as :meth:`reset` leaves it."""
        return {"on": bool(on), "protective_stop": self.protective_stop,
                "transient_duration": self.limits.transient_duration,
                "tol": 1e-9 * max(1.0, self.limits.transient_duration),
                "quasi_static": self._qs.tolist(), "transient": self._tr.tolist()}

    def adopt_book_state(self, state: Mapping[str, object]) -> None:
        """Take the compiled bookkeeping's monitor (``CompiledLoop.book_safety_state``, which ran
        :meth:`update` in C++): the last update's time, the peaks, the times above the
        quasi-static limits, the violation kinds, the events and the stop request. Its
        :attr:`status` (the last update's per-region report) is not kept: None."""
        t = float(state["t"])
        self._t = None if math.isnan(t) else t
        self._peak[:] = state["peak"]
        self._above[:] = state["above"]
        self._total_above[:] = state["total_above"]
        self._kind = [None if k == 0 else VIOLATION_KINDS[k - 1] for k in state["kind"]]
        events = zip(state["event_t"], state["event_region"], state["event_kind"], state["event_force"],
                     strict=True)
        self.events = [ViolationEvent(t=float(et), region=self.region_names[r],
                                      iso_region=self.iso_regions[r], kind=VIOLATION_KINDS[k - 1],
                                      force=float(f)) for et, r, k, f in events]
        self.stop_requested = bool(state["stop"])
        self.status = None

    # ------------------------------------------------------------------ update
    def _read(self, forces: Mapping[str, object] | np.ndarray | Sequence[float]) -> np.ndarray:
        f = self._force
        if isinstance(forces, Mapping):
            unknown = set(forces) - set(self._index)
            if unknown:
                raise UnknownNameError(
                    f"forces for unknown regions {sorted(map(str, unknown))}; regions: "
                    f"{', '.join(self.region_names)}"
                )
            missing = set(self._index) - set(forces)
            if missing:
                raise SafetyInputError(f"forces missing for regions {sorted(missing)}; give every region")
            for name, value in forces.items():
                v = np.asarray(value, dtype=float)
                if v.shape == ():
                    f[self._index[name]] = float(v)
                elif v.shape == (3,):
                    f[self._index[name]] = float(np.linalg.norm(v))
                else:
                    raise SafetyInputError(
                        f"force for region {name!r} must be a magnitude or a 3-vector [N], "
                        f"got shape {v.shape}"
                    )
        else:
            try:
                a = np.asarray(forces, dtype=float)
            except (TypeError, ValueError):
                raise SafetyInputError(f"forces must be numbers [N], got {forces!r}") from None
            n = len(self.region_names)
            if a.shape == (n,):
                f[:] = a
            elif a.shape == (n, 3):
                f[:] = np.linalg.norm(a, axis=1)
            else:
                raise SafetyInputError(
                    f"forces must have shape ({n},) (magnitudes) or ({n}, 3) (vectors) in the order "
                    f"{self.region_names}, got {a.shape}"
                )
        if (f < 0).any():  # NaN compares False: handled as "invalid" below
            raise SafetyInputError(f"force magnitudes must be >= 0 [N], got {f.tolist()}")
        return f

    def update(self, t: float, forces_by_region: Mapping[str, object] | np.ndarray | Sequence[float]
               ) -> SafetyStatus:
        """Check one sample of the human's force per region.

        Args:
            t: time [s], non-decreasing between updates (since reset).
            forces_by_region: region name -> force magnitude [N] (or 3-vector), or an array of
                magnitudes (R,) or vectors (R, 3) in :attr:`region_names` order.

        Returns:
            The status (also kept in :attr:`status`); new violations are appended to
            :attr:`events`.

        Raises:
            SimulationError: ``t`` not finite or going backwards.
            SafetyInputError, UnknownNameError: malformed forces.
        """
        t = float(t)
        if not math.isfinite(t):
            raise SimulationError(f"HumanSafetyMonitor.update: time must be finite, got {t!r}")
        if self._t is not None and t < self._t:
            raise SimulationError(f"HumanSafetyMonitor.update: time went backwards ({t} < {self._t})")
        f = self._read(forces_by_region)
        dt = 0.0 if self._t is None else t - self._t
        self._t = t
        tol = 1e-9 * max(1.0, self.limits.transient_duration)  # compiled_book hands over the same
        regions: dict[str, RegionStatus] = {}
        new_events: list[ViolationEvent] = []
        any_violation = False
        for i, name in enumerate(self.region_names):
            fi = float(f[i])
            kind: str | None = None
            if not math.isfinite(fi):
                kind = "invalid"
                self._above[i] += dt  # fail safe: an unknown force counts as above
                self._total_above[i] += dt
            else:
                self._peak[i] = max(self._peak[i], fi)
                if fi > self._qs[i]:
                    self._above[i] += dt
                    self._total_above[i] += dt
                else:
                    self._above[i] = 0.0
                if fi > self._tr[i]:
                    kind = "transient"
                elif fi > self._qs[i] and self._above[i] >= self.limits.transient_duration - tol:
                    kind = "quasi_static"
            if kind is not None:
                any_violation = True
                if kind != self._kind[i]:
                    ev = ViolationEvent(t=t, region=name, iso_region=self.iso_regions[i], kind=kind, force=fi)
                    new_events.append(ev)
            self._kind[i] = kind
            regions[name] = RegionStatus(
                region=name, iso_region=self.iso_regions[i], force=fi, peak=float(self._peak[i]),
                time_above=float(self._above[i]), total_time_above=float(self._total_above[i]),
                violation=kind,
            )
        self.events.extend(new_events)
        if any_violation and self.protective_stop:
            self.stop_requested = True
        self.status = SafetyStatus(t=t, regions=MappingProxyType(regions), violation=any_violation,
                                   stop_requested=self.stop_requested, new_events=tuple(new_events))
        return self.status
