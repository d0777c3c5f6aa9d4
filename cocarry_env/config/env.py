"""Frozen configuration dataclasses for the co-carrying world.

Every class checks itself in ``__post_init__`` and raises :class:`ConfigError` naming the
field and the allowed values: nothing is silently clamped. Variants are made with
``dataclasses.replace``; presets live in :mod:`cocarry_env.scenarios`.

Frames: world z up; the human stands at -x of the object facing +x, the robots at +x facing
-x. "Backwards" for the human is -x, "sideways" +y, "down-up" z.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from cocarry_env.config.checks import check_type, non_negative, positive
from cocarry_env.config.files import from_mapping
from cocarry_env.errors import ConfigError, UnknownNameError
from cocarry_env.paths.paper import PathConfig
from cocarry_env.sensing.lidar import LaserConfig
from cocarry_env.sensing.mocap import MocapConfig
from cocarry_env.sensing.safety import SafetyLimits
from cocarry_env.sensing.wrist import WristFaults, WristSensorConfig
from cocarry_env.task.randomization import Randomisation
from cocarry_env.task.randomization import from_mapping as randomisation_from
from cocarry_env.world.hardware import DEFAULT_PROFILE, HardwareProfile, hardware_profile
from cocarry_env.world.human import HumanConfig
from cocarry_env.world.objects import BoxConfig, ClosetConfig
from cocarry_env.world.scene import ROBOT_TYPES, SceneConfig, parse_team
from cocarry_env.world.softhand import GraspConfig
from cocarry_env.world.traction import BaseConfig
from controllers.stack import ControlConfig

__all__ = ["ACTION_MODES", "BACKENDS", "BOOKKEEPINGS", "ROBOT_TYPES", "BaseConfig", "BoxConfig",
           "ClosetConfig", "ControlConfig", "EnvConfig", "GraspConfig", "HumanConfig", "MocapConfig",
           "PathConfig", "Randomisation", "RewardConfig",
           "SceneConfig", "WristSensorConfig", "parse_team"]

ACTION_MODES: tuple[str, ...] = ("twist", "joint", "twist_angular")
BACKENDS: tuple[str, ...] = ("auto", "compiled", "python")
BOOKKEEPINGS: tuple[str, ...] = ("auto", "compiled", "python")


@dataclass(frozen=True, kw_only=True)
class RewardConfig:
    """Per-agent reward ``-alignment_weight ||R(t)|| - force_weight sum_r ||f_r||`` (Eq. 5)
    ``- smoothness_weight ||v_d(t) - v_d(t - dt)||``; ``sum_r ||f_r||`` is the human's effort,
    the force magnitudes of the body regions summed (opposite pulls do not cancel).

    Attributes:
        alignment_weight: [1/m] weight of the alignment deviation.
        force_weight: [1/N] weight of the human's effort (shared by all agents).
        smoothness_weight: [s/m] weight of the change of the agent's action ``v_d`` since the
            previous policy step (0 by default: the paper's terms only). A learned policy
            that is not asked to be smooth may chatter (seen with PPO: +-0.15 m/s ripple).
    """

    alignment_weight: float = 1.0
    force_weight: float = 0.01
    smoothness_weight: float = 0.0

    def __post_init__(self) -> None:
        non_negative("RewardConfig", "alignment_weight", self.alignment_weight)
        non_negative("RewardConfig", "force_weight", self.force_weight)
        non_negative("RewardConfig", "smoothness_weight", self.smoothness_weight)


def _control_entries(owner: EnvConfig) -> tuple[tuple[str, ControlConfig], ...]:
    """EnvConfig.controllers as sorted (key, ControlConfig) pairs, each key checked."""
    value = owner.controllers
    if isinstance(value, Mapping):
        value = tuple(value.items())
    try:
        pairs = [(k, v) for k, v in value]
    except (TypeError, ValueError):
        raise ConfigError("EnvConfig.controllers must map robot types or agent names to control configs, "
                          f"e.g. {{'moca': ImpedanceConfig(...)}}, got {owner.controllers!r}") from None
    valid = (*ROBOT_TYPES, *owner.scene.agent_names)
    entries = {}
    for key, part in pairs:
        if key not in valid:
            raise UnknownNameError(f"EnvConfig.controllers: {key!r} is neither a robot type nor an agent of "
                                   f"this team; valid: {', '.join(valid)}")
        if isinstance(part, Mapping):
            part = from_mapping(ControlConfig, part, f"EnvConfig.controllers[{key!r}]")
        entries[key] = part if isinstance(part, ControlConfig) else ControlConfig.with_part(part)
    return tuple(sorted(entries.items()))


@dataclass(frozen=True, kw_only=True)
class EnvConfig:
    """Everything an env needs: the scene and the sensing, rates and rewards around it.

    Attributes:
        scene: the physical scene.
        mocap: the motion-capture model that reports ``v_h``.
        wrist_sensor: the wrist F/T sensor model.
        reward: reward weights.
        policy_hz: policy (``env.step``) rate [Hz]; the physics and whole-body controllers
            run at ``1 / scene.timestep`` (1 kHz by default); must divide it.
        action_mode: ``"twist"`` (desired end-effector linear velocity v_d [m/s]),
            ``"joint"`` (actuator commands straight through) or ``"twist_angular"`` (the ACI's
            angular extension, :mod:`controllers.aci_rotation`: ``[v_d, omega_d]`` [m/s,
            rad/s], the orientation reference integrating omega_d, and the observation's
            angular fields; default policy ``aci_rot``; needs two attachment points).
        settle_time: physics time run at reset, before the episode, so the hanging box
            stops swinging and the sensors are tared on the static load [s]. Soft grasps
            (``SceneConfig.grasp``) settle slower than welds: 1 s left the closet 8 cm off its
            rest on a 0.3 m down move. The default 8 s lets the load learners (the human's
            hold, MOCA's tare) converge for every team: with 4 s a lone MOCA's did not
            (on the straps its base is drawn 17 cm toward the box, time constant ~1.3 s).
        drop_height: the object counts as dropped once it is this far below where the human's
            path puts it (its start height plus the path's vertical offset at that time) [m].
        end_hold: how long the episode goes on after the human's path has ended [s].
        wrist_faults: a :class:`cocarry_env.sensing.wrist.WristFaults` (drift, spikes, filter ...)
            replacing ``wrist_sensor``'s range and noise; None derives it from ``wrist_sensor``.
        safety_limits: a :class:`cocarry_env.sensing.safety.SafetyLimits` table for the human-safety
            monitor; None uses ISO/TS 15066 as commonly cited.
        protective_stop: end the episode (``termination_reason = "protective_stop"``, robots
            commanded to hold still) when the human's force breaks a safety limit.
        controllers: control parameters per robot type (``"moca"``) or agent (``"kairos_1"``):
            a :class:`~controllers.stack.ControlConfig`, one of its parts (an
            ``ImpedanceConfig``, ``ClikConfig``, ``ACIConfig``, ``AdmittanceConfig``: the
            paper's values for the others) or a mapping of its fields; an agent's entry
            replaces its type's. Stored as sorted (key, ControlConfig) pairs. The env builds
            the whole-body controllers and the default (ACI) policies from them.
        lidar: each robot's planar laser scanner (:class:`cocarry_env.sensing.lidar.LaserConfig`), its
            ranges appended to the robot's observation after the standard layout; None: none.
        backend: who runs the 1 kHz inner loop (human targets, whole-body controllers,
            ``mj_step``): ``"compiled"`` (C++, :mod:`cocarry_env.loop.compiled`), ``"python"``
            (the readable reference; same numbers to round-off, ~5x slower) or ``"auto"``
            (compiled when it was built at install, else Python with a warning).
        bookkeeping: who runs a policy step's bookkeeping after the ticks (the sensor models,
            observations, reward, termination, infos): ``"compiled"`` (C++, ``_fast_loop.cpp``'s
            Book, in the same call as the ticks: the production path; needs the compiled
            loop), ``"python"`` (the env's Python code: the reference the compiled one is
            tested against, at 1e-9) or ``"auto"`` (compiled on the compiled loop, else Python).
        randomisation: a :class:`cocarry_env.task.randomization.Randomisation` that every reset
            draws from its seed (pace, mass, slack, motion-capture noise); a dict of its
            fields or True (the default spread) are accepted; None (default) runs the
            nominal scenario, so a seed then varies only the sensor-noise streams.
        max_cycles: truncate the episode after this many policy steps (PettingZoo's
            ``max_cycles``); None (default) when the human's path is over.
        hardware: the robots' command path and wrist sensor chain
            (:mod:`cocarry_env.world.hardware`): a profile name (``"real"``, the default: the
            hardware's rates, latencies, limits and filters; ``"ideal"``: the ideal robots of
            earlier releases, every channel a pass-through) or a
            :class:`~cocarry_env.world.hardware.HardwareProfile`; stored as the profile.
    """

    scene: SceneConfig = field(default_factory=SceneConfig)
    mocap: MocapConfig = field(default_factory=MocapConfig)
    wrist_sensor: WristSensorConfig = field(default_factory=WristSensorConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    policy_hz: float = 100.0
    action_mode: str = "twist"
    settle_time: float = 8.0
    drop_height: float = 0.3
    end_hold: float = 0.0
    wrist_faults: WristFaults | None = None
    safety_limits: SafetyLimits | None = None
    protective_stop: bool = False
    controllers: tuple[tuple[str, ControlConfig], ...] = ()
    lidar: LaserConfig | None = None
    backend: str = "auto"
    bookkeeping: str = "auto"
    randomisation: Randomisation | None = None
    max_cycles: int | None = None
    hardware: str | HardwareProfile = DEFAULT_PROFILE

    def __post_init__(self) -> None:
        object.__setattr__(self, "randomisation", randomisation_from(self.randomisation))
        object.__setattr__(self, "hardware", hardware_profile(self.hardware))
        for name, kind in (("scene", SceneConfig), ("mocap", MocapConfig),
                           ("wrist_sensor", WristSensorConfig), ("reward", RewardConfig)):
            check_type("EnvConfig", name, getattr(self, name), kind)
        positive("EnvConfig", "policy_hz", self.policy_hz)
        physics_hz = 1.0 / self.scene.timestep
        ratio = physics_hz / self.policy_hz
        if self.policy_hz > physics_hz or abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(
                f"EnvConfig.policy_hz must divide the physics rate {physics_hz:g} Hz "
                f"(e.g. 10, 50, 100, 200, 500, 1000), got {self.policy_hz!r}"
            )
        if self.action_mode not in ACTION_MODES:
            raise UnknownNameError(
                f"EnvConfig.action_mode {self.action_mode!r} is unknown; valid: {', '.join(ACTION_MODES)}"
            )
        if self.backend not in BACKENDS:
            raise UnknownNameError(
                f"EnvConfig.backend {self.backend!r} is unknown; valid: {', '.join(BACKENDS)}")
        if self.bookkeeping not in BOOKKEEPINGS:
            raise UnknownNameError(f"EnvConfig.bookkeeping {self.bookkeeping!r} is unknown; valid: "
                                   f"{', '.join(BOOKKEEPINGS)}")
        if self.bookkeeping == "compiled" and self.backend == "python":
            raise ConfigError("EnvConfig.bookkeeping='compiled' runs in the compiled loop, "
                              "which backend='python' does not use")
        non_negative("EnvConfig", "settle_time", self.settle_time)
        positive("EnvConfig", "drop_height", self.drop_height)
        non_negative("EnvConfig", "end_hold", self.end_hold)
        if self.max_cycles is not None and (isinstance(self.max_cycles, bool) or not isinstance(
                self.max_cycles, int) or self.max_cycles < 1):
            raise ConfigError(f"EnvConfig.max_cycles must be an int >= 1 or None, got {self.max_cycles!r}")
        object.__setattr__(self, "controllers", _control_entries(self))
        if self.lidar is not None and not isinstance(self.lidar, LaserConfig):
            raise ConfigError(f"EnvConfig.lidar must be a LaserConfig or None, got {self.lidar!r}")
        avoiding = [a for a in self.scene.agent_names if self.control_for(a).avoidance is not None]
        if avoiding and self.lidar is None:
            raise ConfigError(f"EnvConfig.controllers: {', '.join(avoiding)} avoid obstacles, which needs "
                              "each robot's own scanner: set EnvConfig.lidar (e.g. LaserConfig())")
        if self.wrist_faults is not None and not isinstance(self.wrist_faults, WristFaults):
            raise ConfigError(
                f"EnvConfig.wrist_faults must be WristFaults or None, got {self.wrist_faults!r}")
        if self.safety_limits is not None and not isinstance(self.safety_limits, SafetyLimits):
            raise ConfigError(
                f"EnvConfig.safety_limits must be SafetyLimits or None, got {self.safety_limits!r}")

    def control_for(self, agent: str) -> ControlConfig:
        """The control config of ``agent`` (``"moca_0"``): its own entry, else its robot type's,
        else the paper's."""
        entries = dict(self.controllers)
        return entries.get(agent) or entries.get(agent.rsplit("_", 1)[0]) or ControlConfig()

    @property
    def substeps(self) -> int:
        """Physics ticks per policy step."""
        return int(round(1.0 / (self.scene.timestep * self.policy_hz)))
