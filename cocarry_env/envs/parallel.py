"""``CoCarryEnv``: the co-carrying world as a native PettingZoo ``ParallelEnv``.

One agent per robot (``moca_0``, ``kairos_1``, ...). In ``action_mode="twist"`` (default) an
action is the desired end-effector linear velocity ``v_d`` [m/s], world frame, bounded by
``V_D_LIMIT`` per axis (finite values beyond it are clipped and counted in infos). The env
integrates ``x_d`` and runs each robot's whole-body controller every physics tick (1 kHz):
MOCA's weighted Cartesian impedance controller, Kairos's weighted CLIK QP, orientation held
(``xdot_d = [v_d, 0]``, as in the paper). ``action_mode="joint"`` passes actuator commands
straight through (base velocities, then arm torques for MOCA or arm position targets for
Kairos), clipped to the actuators' ranges. ``action_mode="twist_angular"`` (opt-in, the ACI's
angular extension, :mod:`controllers.aci_rotation`) takes ``[v_d, omega_d]`` (``omega_d``
bounded by ``OMEGA_D_LIMIT`` [rad/s] per axis), integrates the orientation reference with
``omega_d`` and appends the wrist torque and the human's yaw rate to the observation.

Observations follow :mod:`controllers.observation` (the same layout for every robot, and
nothing of the other robots). The default policy of every agent is ACI
(:func:`cocarry_env.envs.agents.default_policies`); :func:`cocarry_env.episodes.rollout.rollout` runs any mix.

The task's rules (:mod:`cocarry_env.task.rules`): rewards ``-w_a ||R(t)|| - w_f sum_r ||f_r||``
per agent (Eq. 5's deviation and the human's effort), with ``RewardConfig.smoothness_weight``
> 0 also ``-w_s ||v_d(t) - v_d(t - dt)||``, each term in infos (``reward_alignment``,
``reward_force``, ``reward_smoothness``); termination: the object dropped, the physics diverged
or the protective stop (``termination_reason`` in infos); truncation: the human's path is over.
The reset and its options (:mod:`~cocarry_env.envs.reset_options`), the settled start
(:mod:`~cocarry_env.envs.settling`), the infos (:mod:`~cocarry_env.envs.infos`) and pickling
(:mod:`~cocarry_env.envs.pickling`) each have their own module.

A step's bookkeeping (``EnvConfig.bookkeeping``): on the compiled loop it runs in C++ with the
ticks, one call per step (``_fast_loop.cpp``'s Book through a one-copy
:class:`~cocarry_env.loop.compiled.BatchRunner`, what every copy of the batched env runs; its
episode inputs from :func:`cocarry_env.envs.book.episode_book`); the Python code of this module
(``take_actions``, ``finish_ticks``, ``judge_step``, the sensor models' own updates) is the
reference it is tested against (``bookkeeping="python"``, and the Python loop's). ``mocap``,
``safety``, :meth:`CoCarryEnv.wrist_state` and ``robots[i].state`` read the same on both.
"""

from __future__ import annotations

import functools
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from cocarry_env.config.env import EnvConfig
from cocarry_env.envs.action_check import check_actions
from cocarry_env.envs.actions import OMEGA_D_LIMIT, V_D_LIMIT
from cocarry_env.envs.book import BookClock, episode_book
from cocarry_env.envs.info_arrays import InfoArrays, write_rows
from cocarry_env.envs.infos import StepInfos
from cocarry_env.envs.observations import ObservationWriter
from cocarry_env.envs.pickling import rebuild_env, reset_inputs
from cocarry_env.envs.render import LiveView
from cocarry_env.envs.reset_options import (
    FOREIGN_RESET_OPTIONS,
    RESET_OPTIONS,
    draw_options,
    nominal_values,
    read_options,
)
from cocarry_env.envs.settling import SettledStates, reset_controller
from cocarry_env.envs.whole_body import make_controller
from cocarry_env.errors import ActionError, ConfigError, SimulationError
from cocarry_env.loop.compiled import STEP_REASONS, BatchRunner, make_inner_loop
from cocarry_env.loop.reference import InnerLoop, LoopBuffers, LoopParts
from cocarry_env.sensing.mocap import MotionCapture
from cocarry_env.sensing.safety import HumanSafetyMonitor
from cocarry_env.sensing.wrist import WRIST_COUNTS, WRIST_MAGNITUDES, WristFaults, WristSensor
from cocarry_env.task.limits import LimitCounter
from cocarry_env.task.rules import TERMINATION_REASONS, TaskRules
from cocarry_env.world.frames import OBJECT_PREFIX, rotate_z
from cocarry_env.world.human import Human
from cocarry_env.world.objects import rig_of
from cocarry_env.world.robot import RobotIO
from cocarry_env.world.scene import build_scene, check_start_clearance, initial_state, render_image
from controllers.admittance import AdmittanceFilter

_DRAW_STREAM = 0x5EED  # mixed into a seed for the stream of unseeded resets' draw seeds
RENDER_MODES = ("rgb_array", "human")
# Offscreen frame quality. On a CPU OpenGL (Mesa llvmpipe, what MUJOCO_GL=egl gives without a
# GPU) MuJoCo's defaults cost 0.45-0.65 s a frame at any size: the two lights' 4096 px shadow
# maps and 4x multisampling. "fast" renders neither (about 20-25 ms a 640x480 frame there).
RENDER_QUALITIES = ("fast", "full")


class CoCarryEnv(ParallelEnv):
    """The human-multi-robot co-carrying env.

    Args:
        config: the env configuration (scene, sensing, rates, rewards).
        render_mode: ``None``, ``"rgb_array"`` (headless; set ``MUJOCO_GL=egl``) or
            ``"human"`` (MuJoCo's passive viewer, :mod:`cocarry_env.envs.render`; needs a display).
        render_size: (width, height) of rendered frames [px].
        render_quality: ``"fast"`` (offscreen frames without shadows or multisampling) or
            ``"full"`` (MuJoCo's shadows and 4x multisampling; 20-30x slower on a CPU OpenGL).
    """

    metadata = {"name": "cocarry_v0", "render_modes": list(RENDER_MODES), "is_parallelizable": True}

    def __init__(self, config: EnvConfig | None = None, render_mode: str | None = None,
                 render_size: tuple[int, int] = (640, 480), render_quality: str = "fast") -> None:
        self.config = config if config is not None else EnvConfig()
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ConfigError(f"render_mode must be None, 'rgb_array' or 'human', got {render_mode!r}")
        self.render_mode = render_mode
        self.render_size = render_size
        if render_quality not in RENDER_QUALITIES:
            raise ConfigError(f"render_quality must be one of {', '.join(RENDER_QUALITIES)}, "
                              f"got {render_quality!r}")
        self.render_quality = render_quality
        scene_cfg = self.config.scene
        self.rig = rig_of(scene_cfg.object)
        self.reset_options: tuple[str, ...] = RESET_OPTIONS + self.rig.reset_options
        self.spec, self.layout = build_scene(scene_cfg, self.config.hardware)
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        self.possible_agents = list(scene_cfg.agent_names)
        self.agents: list[str] = []
        self.dt = 1.0 / self.config.policy_hz
        self.physics_dt = scene_cfg.timestep
        self._n_sub = self.config.substeps
        self.robots = [RobotIO(self.model, p.prefix, p.robot_type) for p in self.layout.robots]
        for io, agent in zip(self.robots, scene_cfg.agent_names, strict=True):
            io.set_hardware(self.config.hardware.for_robot(io.robot_type), self.physics_dt, agent)
        # A tuple: the inner loop is built over these controllers (replace one by building
        # a new env, or after assigning env.controllers, call reset(): it rebuilds the loop).
        hardware = self.config.hardware
        self.controllers = tuple(
            make_controller(io, self.config.control_for(agent), hardware.for_robot(io.robot_type).clik_K_unit)
            for io, agent in zip(self.robots, self.possible_agents, strict=True))
        self.human = Human(self.model, self.layout, scene_cfg.human,
                           v_h_segment=self.config.mocap.segment)
        # The ACI's angular extension (action_mode="twist_angular").
        self.angular = self.config.action_mode == "twist_angular"
        if self.angular and len(self.human.effectors) < 2:
            raise ConfigError("action_mode='twist_angular' needs the human's yaw rate, measured on the line "
                              f"between two attachment points; this scene has {len(self.human.effectors)}")
        self.default_policy = "aci_rot" if self.angular else "aci"
        self._mocap = MotionCapture(self.config.mocap, physics_dt=self.physics_dt)
        self._obj_body = self.model.body(self.layout.object_body).id
        # Every body of the object (one, or a chain's segments): the mass option scales them all.
        self._obj_parts = np.array([b for b in range(self.model.nbody)
                                    if self.model.body(b).name.startswith(OBJECT_PREFIX)])
        obj_joint = self.model.body_jntadr[self._obj_body]
        self._obj_p0 = self.layout.object_pos.copy()  # the settled start, set by reset()
        self._obj_dof = slice(self.model.jnt_dofadr[obj_joint], self.model.jnt_dofadr[obj_joint] + 6)
        self._nominal = nominal_values(self.model, self._obj_parts)  # what the options return to
        n = len(self.robots)
        # Each robot's laser scan (EnvConfig.lidar) follows the standard layout in its observation.
        lidar = self.config.lidar
        reward = self.config.reward
        #: The task's per-step rules (:mod:`cocarry_env.task.rules`) and their episode state.
        self.task = TaskRules(n_robots=n, angular=self.angular, n_beams=0 if lidar is None else lidar.n_beams,
                              range_max=0.0 if lidar is None else lidar.range_max,
                              alignment_weight=reward.alignment_weight, force_weight=reward.force_weight,
                              smoothness_weight=reward.smoothness_weight, drop_height=self.config.drop_height,
                              action_bound=V_D_LIMIT)
        self.obs_size = self.task.obs_size
        self._obs = np.zeros((n, self.obs_size))
        # The buffers the env shares with its inner loop (short names for the env's own use).
        self._buffers = b = LoopBuffers.allocate(n, len(self.layout.effectors), self._n_sub)
        self._v_d, self._x_d, self._omega_d, self._p_h, self._v_h = b.v_d, b.x_d, b.omega_d, b.p_h, b.v_h
        self._f_regions, self._f_regions_total = b.f_regions, b.f_regions_total
        self._ctrl_saturated = b.ctrl_saturated
        # Eq. 1 on every wrist, whatever the policy (infos["v_adm"]), with each robot's parameters.
        self._adm = [AdmittanceFilter(self.config.control_for(a).admittance) for a in self.possible_agents]
        self._wrist_faults = self._nominal_faults = WristFaults.resolve(self.config.wrist_faults,
                                                                        self.config.wrist_sensor)
        self._wrist = [WristSensor(self._wrist_faults) for _ in range(n)]
        self._sensing = ObservationWriter(model=self.model, data=self.data, robots=self.robots,
                                          human=self.human, buffers=b, task=self.task, angular=self.angular,
                                          dt=self.dt, admittance=self._adm, wrist=self._wrist, lidar=lidar)
        self._safety = HumanSafetyMonitor(self.human.region_names, self.config.safety_limits,
                                          protective_stop=self.config.protective_stop)
        self._act_idx = [np.concatenate([io.ctrl_base_idx, io.ctrl_arm_idx]) for io in self.robots]
        # One space per agent (each has its own sampling stream, as Gymnasium's spaces do).
        self._obs_spaces = {a: spaces.Box(self.task.obs_low, self.task.obs_high, dtype=np.float64)
                            for a in self.possible_agents}
        self._act_spaces = {a: self._action_space_for(i) for i, a in enumerate(self.possible_agents)}
        if self.layout.obstacles:
            initial_state(self.model, self.data, self.layout)
            check_start_clearance(self.model, self.data, self.layout)
        self._plan_offset = np.zeros(3)
        # physics parameters -> (MuJoCo state, wrist tares, human hold, x_d, R_d) once settled
        self._settled = SettledStates(
            model=self.model, data=self.data, layout=self.layout, robots=self.robots, human=self.human,
            buffers=self._buffers, physics_dt=self.physics_dt, settle_time=self.config.settle_time,
            obj_dof=self._obj_dof, obj_parts=self._obj_parts, nominal_damping=self._nominal["dof_damping"])
        self._renderer: mujoco.Renderer | None = None
        self._viewer: LiveView | None = None
        self.np_random, _ = seeding.np_random(None)
        self._draw_rng = np.random.default_rng()  # draw seeds of unseeded randomised resets
        self._episode_inputs: dict[str, Any] | None = None  # what rebuilds the episode (pickling)
        self.randomisation_params: dict[str, float] = {}  # this episode's draw (randomisation on)
        self.time = 0.0
        self._episode_len = self.human.path.duration + self.config.end_hold
        self._params: dict[str, Any] = {}
        self._clipped = np.zeros(n, dtype=int)
        self._limits = LimitCounter(self.model, self.robots, self._act_idx)  # infos["limit_violations"]
        self._infos = StepInfos(model=self.model, data=self.data, layout=self.layout, robots=self.robots,
                                human=self.human, buffers=b, task=self.task, limits=self._limits,
                                safety=self._safety, actions_clipped=self._clipped, admittance=self._adm,
                                wrist=self._wrist)
        self._contacts = self._infos.contacts
        # Views into MjData read every policy step (MjData's arrays never move).
        self._warning_numbers = self.data.warning.number
        self._qacc = self.data.qacc
        self._needs_full_reset = False
        # The compiled bookkeeping's step (a batch of one): its arrays, this env's info rows
        # (a batch binds its own: bind_book_rows), and what the Python models lag behind.
        width = len(self._act_spaces[self.possible_agents[0]].low) if self.angular else 3
        self._book_infos: InfoArrays | None = InfoArrays(1, n, self.human.region_names)
        self._book_index = 0  # this env's copy in _book_infos
        self._book_rows: dict[str, np.ndarray] | None = self._book_infos.rows(0)
        self._book_arrays = (np.zeros(1), np.ones(1, dtype=bool), np.zeros((1, n, width)),
                             self._obs.reshape(1, n, self.obs_size), np.zeros((1, n)), np.zeros((1, 3, n)),
                             np.zeros(1, dtype=np.int32))
        self._book_faults = 0  # the motion capture's schedule_changes the Book has
        # The Book's steps (a batch's copies share the batch's clock) and the step whose state
        # mocap and safety last took from it.
        self._book_clock = BookClock()
        self._mocap_seen = self._safety_seen = 0
        self._runner: BatchRunner | None = None
        self._loop = self._make_loop()

    def _make_loop(self) -> InnerLoop:
        """The inner loop ``config.backend`` asks for, over this env's current parts (and
        :attr:`bookkeeping` for it)."""
        parts = LoopParts(self.model, self.data, self.physics_dt, tuple(self.robots), tuple(self.controllers),
                          tuple(self.possible_agents), self.human, self._buffers, self.angular)
        loop = make_inner_loop(self.config.backend, parts)
        asked = self.config.bookkeeping
        if asked == "compiled" and loop.name != "compiled":
            raise ConfigError(f"EnvConfig.bookkeeping='compiled' needs the compiled inner loop; this env "
                              f"runs the {loop.name} one (backend={self.config.backend!r})")
        #: ``"compiled"`` (the step's bookkeeping in C++, ``_fast_loop.cpp``'s Book: the production
        #: path) or ``"python"`` (this module's code, the reference): ``EnvConfig.bookkeeping``.
        self.bookkeeping = "compiled" if loop.name == "compiled" and asked != "python" else "python"
        self._runner = None
        return loop

    def _sync_loop(self) -> None:
        """Rebuild the inner loop if its controllers were replaced; give it a new human path."""
        current, running = tuple(self.controllers), self._loop.controllers
        replaced = len(current) != len(running) or any(
            a is not b for a, b in zip(current, running, strict=False))
        if replaced:
            self.controllers = current
            self._loop = self._make_loop()
        elif self.human.path is not self._loop.path:
            self._loop.set_path(self.human.path)

    @property
    def backend(self) -> str:
        """``"compiled"`` or ``"python"``: who runs the inner loop of this env."""
        return self._loop.name

    @property
    def buffers(self) -> LoopBuffers:
        """The arrays this env shares with its inner loop (references, sensing, tick times)."""
        return self._buffers

    @property
    def info_builder(self) -> StepInfos:
        """What builds this env's step infos (:class:`cocarry_env.envs.infos.StepInfos`)."""
        return self._infos

    @property
    def inner_loop(self) -> InnerLoop:
        """The inner loop running this env's physics ticks (see :mod:`cocarry_env.loop.reference`)."""
        return self._loop

    # ------------------------------------------------------------------ spaces
    def _action_space_for(self, i: int) -> spaces.Box:
        if self.config.action_mode == "twist":
            return spaces.Box(-V_D_LIMIT, V_D_LIMIT, shape=(3,), dtype=np.float64)
        if self.angular:
            high = np.array([V_D_LIMIT] * 3 + [OMEGA_D_LIMIT] * 3)
            return spaces.Box(-high, high, dtype=np.float64)
        rng = self.model.actuator_ctrlrange[self._act_idx[i]]
        return spaces.Box(rng[:, 0].copy(), rng[:, 1].copy(), dtype=np.float64)

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_spaces[self._check_agent(agent)]

    def _check_agent(self, agent: str) -> str:
        if agent not in self._act_spaces:
            raise ActionError(f"unknown agent {agent!r}; agents: {', '.join(self.possible_agents)}")
        return agent

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode from the settled, grasped, tared scene.

        Args:
            seed: seeds the sensor-noise streams (motion-capture noise, dropouts and freezes;
                wrist-sensor noise, drift and spikes) and, with ``config.randomisation``, the
                episode's draw (:mod:`cocarry_env.task.randomization`). With the default config
                (noise-free sensors, no randomisation) every seed gives the same episode.
            options: this reset's overrides (each absent or None key is nominal):
                ``object_mass`` [kg] (> 0), ``strap_slack`` [m] (straps; >= 0 and leaving
                room for the down move), ``mocap`` (a MocapConfig), ``path`` (any path config:
                PathConfig, WaypointPathConfig, RecordedPathConfig; a turning one needs an env
                built with the torso's yaw joint),
                ``wrist_noise_std`` [N] (>= 0). They override the randomisation's draw key by
                key. An unknown key raises ConfigError (``"options"``, which PettingZoo's API
                tests pass, is ignored).

        The observations and the infos come back per agent, as ``(observations, infos)``.
        """
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ConfigError(f"seed must be a non-negative integer or None, got {seed!r}")
            self.np_random, _ = seeding.np_random(int(seed))
            self._draw_rng = np.random.default_rng((int(seed), _DRAW_STREAM))
        self._episode_inputs = None
        self._mocap_seen = self._safety_seen = self._book_clock.steps  # the models start afresh
        inputs = reset_inputs(seed, options, self.np_random, self._draw_rng)
        merged, self.randomisation_params = draw_options(self.config, seed, self._draw_rng,
                                                         {} if options is None else options)
        self._apply_options(merged)
        self._sync_loop()
        if self._needs_full_reset:  # a MuJoCo error may have left its stack in use
            mujoco.mj_resetData(self.model, self.data)
            self._needs_full_reset = False
        self._settled.restore(self._params, self.controllers, self._loop)
        self.agents = list(self.possible_agents)
        self.time = 0.0
        self._clipped[:] = 0
        self._ctrl_saturated[:] = 0
        self._limits.reset()
        self._v_d[:] = 0.0
        self._omega_d[:] = 0.0
        for i, (io, ctrl) in enumerate(zip(self.robots, self.controllers, strict=True)):
            if io.channels is not None:  # delay lines and holds start afresh every episode
                io.channels.reset()
                if io.channels.reference is not None:  # the robot had v_d = 0 before the episode
                    io.channels.reference.prime(self._v_d[i])
            reset_controller(io, ctrl, self.data, from_servo_targets=True)
            self._adm[i].reset()
        self._loop.read_sensors()
        self.human.attachment_line(self.data, self._buffers.yaw_line)  # the yaw rate starts from here
        self._mocap.reset(self.np_random, t0=0.0, v0=self._v_h)  # the settled human does not turn
        for sensor in self._wrist:
            sensor.reset(self.np_random)
        self._safety.reset()
        self._sensing.start_episode(self.np_random)
        self._obj_p0 = self.data.xpos[self._obj_body].copy()
        self.task.start_episode([io.state.p_world_ee - self._p_h for io in self.robots], self._obj_p0[2],
                                self.data.warning.number, self._episode_len)
        self._loop.read_sensors()
        self._loop.read_states()
        self._write_observations()
        self._episode_inputs = inputs
        infos = {a: self._infos.agent_info(i, self.time, {}) for i, a in enumerate(self.agents)}
        if self.bookkeeping == "compiled":  # the Book continues from here, its infos from these
            if self._book_rows is not None:
                write_rows(self._book_rows, list(infos.values()))
            self._loop.set_book(episode_book(self, self._book_rows))
            self._book_faults = self._mocap.schedule_changes
        return self._observations(), infos

    def _apply_options(self, options: dict[str, Any]) -> None:
        """Apply this reset's overrides (:mod:`cocarry_env.envs.reset_options`); every option
        not given returns to its nominal value."""
        opts = read_options(options, config=self.config, rig=self.rig, valid=self.reset_options,
                            model=self.model, data=self.data, nominal=self._nominal,
                            obj_parts=self._obj_parts, nominal_noise=self._nominal_faults.noise_std)
        if opts.mocap is not self._mocap.config:
            self._mocap = MotionCapture(opts.mocap, physics_dt=self.physics_dt)
        # A plan is kept while its config is; a led plan (written as the episode runs) is new
        # every episode.
        if opts.path is not self.human.path.config or getattr(self.human.path, "written_online", False):
            self.human.path = self.human.make_path(opts.path)  # refuses a turn without the yaw joint
        self._episode_len = self.human.path.duration + self.config.end_hold
        if self.config.max_cycles is not None:
            self._episode_len = min(self._episode_len, self.config.max_cycles * self.dt)
        if opts.wrist_noise_std != self._wrist_faults.noise_std:
            self._wrist_faults = replace(self._nominal_faults, noise_std=opts.wrist_noise_std)
            self._wrist[:] = [WristSensor(self._wrist_faults) for _ in self.robots]  # StepInfos reads it
        self._params = opts.params

    # ------------------------------------------------------------------ step
    def step(self, actions: dict[str, np.ndarray]):
        if not self.agents:
            raise ActionError("step() called on a finished episode; call reset() first")
        checked = check_actions(actions, self.agents, self._act_spaces)
        if self.bookkeeping == "compiled":
            return self._step_compiled(checked)
        self.take_actions(checked)
        try:
            time = self._loop.run(self._n_sub, self.time, self.config.action_mode != "joint")
        except BaseException as exc:
            self.fail_step(exc, self._loop.time_reached)
        reason = self.finish_ticks(time)
        if reason is None:
            self._loop.read_sensors()  # the human's sensing and every robot's tared wrist force
            self._loop.read_states()  # every robot's io.state, one Pinocchio pass each
            reason = self.judge_step()
        terminated, truncated = self.task.episode_end(reason, self.time)
        obs = self._observations()
        rewards, infos = self._rewards_and_infos(reason)
        terms = {a: terminated for a in self.agents}
        truncs = {a: truncated for a in self.agents}
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def _step_compiled(self, checked: list[tuple[np.ndarray, bool]]):
        """:meth:`step` on the compiled bookkeeping: the ticks and the whole bookkeeping in one
        C++ call (``BatchRunner.step`` over this env alone), then the infos' contacts and path
        label (:meth:`StepInfos.measure_compiled`)."""
        rows = self._book_rows
        if rows is None:
            raise ActionError("this env is a copy of a BatchedCoCarryEnv without infos: the batch steps it")
        self._record_actions(checked)
        time, active, actions, obs, rewards, parts, codes = self._book_arrays
        twist = self.config.action_mode != "joint"
        for i, (clipped, _) in enumerate(checked):
            if twist:
                actions[0, i] = clipped
            else:  # the actuator commands go straight to MuJoCo; v_d is 0
                io = self.robots[i]
                io.set_base_velocity(self.data, clipped[:3])
                io.set_arm_command(self.data, clipped[3:])
        self.prepare_book_step()
        self._book_clock.steps += 1
        if self._runner is None:
            self._runner = BatchRunner([self._loop], 1)
        time[0] = self.time
        # full_states: the robots' dynamics terms too, which a single env's states keep
        errors = self._runner.step(self._n_sub, time, active, actions, obs, rewards, parts, codes, twist,
                                   full_states=True)
        if errors:
            self.fail_step(errors[0], float(time[0]))
        self.time = float(time[0])
        code = int(codes[0])
        reason = STEP_REASONS[code]
        rows["actions_clipped"][:] = self._clipped
        self._infos.measure_compiled(rows, self.time, sensed=code != 3)
        # The reward terms (the first of parts' rows) as one list per term, one float per agent.
        names = self.task.reward_terms
        extra: dict[str, Any] = dict(zip(names, parts[0, :len(names)].tolist(), strict=True))
        extra["termination_reason"] = reason
        infos = self._book_infos.dicts(self._book_index, self.human.path.label_names, extra)
        agents = self.agents
        out_rewards = dict(zip(agents, rewards[0].tolist(), strict=True))
        out_infos = dict(zip(agents, infos, strict=True))
        done = code != 0
        terms = dict.fromkeys(agents, code >= 2)
        truncs = dict.fromkeys(agents, code == 1)
        obs_out = self._observations()
        if done:
            self.agents = []
        return obs_out, out_rewards, terms, truncs, out_infos

    def prepare_book_step(self) -> None:
        """Before a step on the compiled bookkeeping (this env's, or its batch's, which calls it
        only when some motion capture's schedule changed: ``MotionCapture.schedule_epoch``): hand
        the Book the motion capture's scripted faults if some were scheduled since
        (:meth:`MotionCapture.schedule_dropout`, :meth:`MotionCapture.freeze` after the reset)."""
        if self._mocap.schedule_changes != self._book_faults:
            self._loop.set_book_scripted_faults(*self._mocap.scripted_windows())
            self._book_faults = self._mocap.schedule_changes

    def bind_book_rows(self, infos: InfoArrays | None, index: int = 0,
                       clock: BookClock | None = None) -> None:
        """The info arrays the compiled bookkeeping writes this env's infos into from the next
        reset on: a batch's, copy ``index``'s rows (None: no infos, for a batch without them,
        whose copies are then stepped only by the batch), and the batch's ``clock`` (its steps:
        ``mocap`` and ``safety`` take the Book's state when read after one)."""
        self._book_infos, self._book_index = infos, index
        self._book_rows = None if infos is None else infos.rows(index)
        if clock is not None:
            self._book_clock = clock
            self._mocap_seen = self._safety_seen = clock.steps

    # The step in parts (what step() runs, public for the batched env's Python bookkeeping,
    # which runs the ticks and the loop's sensing of many copies itself).
    def _record_actions(self, checked: list[tuple[np.ndarray, bool]]) -> None:
        if self._episode_inputs is not None:
            self._episode_inputs["actions"].append([c for c, _ in checked])
        for i, (_, was_clipped) in enumerate(checked):
            self._clipped[i] += was_clipped

    def take_actions(self, checked: list[tuple[np.ndarray, bool]]) -> None:
        """Take valid, clipped actions (one per robot, with whether each was clipped;
        :func:`cocarry_env.envs.action_check.check_actions` makes them)."""
        self._record_actions(checked)
        self.task.remember_actions(self._v_d)
        for i, (clipped, _) in enumerate(checked):
            if self.config.action_mode == "twist":
                self._v_d[i] = clipped
            elif self.angular:
                self._v_d[i] = clipped[:3]
                self._omega_d[i] = clipped[3:]
            else:
                io = self.robots[i]
                io.set_base_velocity(self.data, clipped[:3])
                io.set_arm_command(self.data, clipped[3:])
                self._v_d[i] = 0.0

    def fail_step(self, exc: BaseException, time_reached: float) -> None:
        """Whatever stopped the ticks (a MuJoCo error, a failing controller, Ctrl-C), the
        episode cannot go on from a half-done step: it is over, and reset() starts anew.
        Raises ``exc`` (a MuJoCo error as SimulationError)."""
        self.time = time_reached
        self.abandon_episode()
        if isinstance(exc, mujoco.FatalError):
            raise SimulationError(f"MuJoCo error in mj_step: {exc}") from None
        raise exc

    def abandon_episode(self) -> None:
        """End the episode as it stands; the next reset() starts from a cleared MjData (a
        MuJoCo error may have left its stack in use)."""
        self.agents = []
        self._needs_full_reset = True

    def finish_ticks(self, time: float) -> str | None:
        """After a policy step's ticks, which reached ``time`` [s]: the motion capture sees
        them, and ``"physics_diverged"`` if the physics diverged (else None)."""
        self.time = time
        self._mocap.observe_ticks(self._buffers.tick_times, self._buffers.tick_v_h,
                                 self._buffers.tick_yaw_rate if self.angular else None)
        return "physics_diverged" if self.task.diverged(self._warning_numbers, self._qacc) else None

    def judge_step(self, infos: bool = True) -> str | None:
        """After the loop's sensing of a step that did not diverge: the observations, the
        limit counts, and whether the object dropped or the safety monitor stopped.

        ``infos=False`` (the batched env without infos) skips what only the infos report: the
        contact and limit counts, and the safety monitor unless it can stop the episode."""
        self._write_observations(count_contacts=infos)
        if infos:
            self._limits.count(self.data, self._ctrl_saturated)
        plan_z = self.human.path.position(self.time, out=self._plan_offset)[2]
        if self.task.object_dropped(self.data.xpos[self._obj_body, 2], plan_z):
            return "object_dropped"
        if ((infos or self._safety.protective_stop)
                and self._safety.update(self.time, self._f_regions_total).stop_requested):
            self._v_d[:] = 0.0  # robots commanded to hold still
            self._omega_d[:] = 0.0
            return "protective_stop"
        return None

    def reward_parts(self, reason: str | None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """This step's rewards and their parts, (n_robots,) each (:meth:`TaskRules.reward_parts`)."""
        return self.task.reward_parts(self._obs, self._f_regions, self._v_d, reason)

    def step_infos(self, reason: str | None, parts: dict[str, np.ndarray]) -> list[dict[str, Any]]:
        """Every robot's step info, with its reward parts and the termination reason
        (:class:`cocarry_env.envs.infos.StepInfos`)."""
        return self._infos.step_infos(self.time, reason, parts)

    def _rewards_and_infos(self, reason: str | None) -> tuple[dict[str, float], dict[str, dict]]:
        reward, parts = self.reward_parts(reason)
        infos = self.step_infos(reason, parts)
        rewards = {agent: float(reward[i]) for i, agent in enumerate(self.agents)}
        return rewards, {agent: infos[i] for i, agent in enumerate(self.agents)}

    # ------------------------------------------------------------------ sensing
    def _write_observations(self, count_contacts: bool = True) -> None:
        """The observations from the loop's sensing (``read_sensors``, ``read_states``: the
        caller runs them first; :class:`cocarry_env.envs.observations.ObservationWriter`); and
        (``count_contacts``) the contacts per pair class the infos report."""
        self._sensing.write(self._obs, self._mocap, self.time, self.controllers)
        if count_contacts:
            self._contacts.count(self.data)

    def _observations(self) -> dict[str, np.ndarray]:
        return {a: self._obs[i].copy() for i, a in enumerate(self.possible_agents) if a in self.agents}

    # ------------------------------------------------------------------ pickling
    def __reduce__(self):
        """Pickle (and ``copy.deepcopy``) by reconstruction, as Gymnasium's MuJoCo envs do.

        The copy is built from the config and render settings; an episode under way is
        replayed (same reset inputs and generator states, same actions), so the copy continues
        it exactly, at the cost of re-running it (about 2,000 steps/s). Controllers or a path
        assigned to the env's attributes are not carried: the copy has the config's.
        """
        replay = None
        if self._episode_inputs is not None:
            replay = {**self._episode_inputs, "actions_clipped": self._clipped.copy(),
                      "np_random_now": self.np_random.bit_generator.state,
                      "draw_rng_now": self._draw_rng.bit_generator.state}
        return rebuild_env, (type(self), self.config, self.render_mode, self.render_size, self.render_quality,
                              replay)

    def _replay(self, replay: dict[str, Any]) -> None:
        """Re-run a pickled env's episode (:meth:`__reduce__`)."""
        self.np_random.bit_generator.state = replay["np_random"]
        self._draw_rng.bit_generator.state = replay["draw_rng"]
        self.reset(seed=replay["seed"], options=replay["options"])
        for actions in replay["actions"]:
            if not self.agents:
                break
            self.step(dict(zip(self.agents, actions, strict=True)))
        self._clipped[:] = replay["actions_clipped"]  # replayed actions were clipped already
        self.np_random.bit_generator.state = replay["np_random_now"]
        self._draw_rng.bit_generator.state = replay["draw_rng_now"]

    # ------------------------------------------------------------------ extras
    def state(self) -> np.ndarray:
        """Global state: all agents' observations then the object's position and quaternion."""
        obj = np.concatenate([self.data.xpos[self._obj_body], self.data.xquat[self._obj_body]])
        return np.concatenate([self._obs.ravel(), obj])

    @functools.cached_property
    def state_space(self) -> spaces.Box:
        """The space of :meth:`state`: every agent's observation bounds, then the object's
        position [m] (unbounded) and unit quaternion (entries in [-1, 1])."""
        n = len(self.possible_agents)
        low = np.concatenate([np.tile(self.task.obs_low, n), np.full(3, -np.inf), -np.ones(4)])
        high = np.concatenate([np.tile(self.task.obs_high, n), np.full(3, np.inf), np.ones(4)])
        return spaces.Box(low, high, dtype=np.float64)

    def object_position(self) -> np.ndarray:
        return self.data.xpos[self._obj_body].copy()

    def object_quaternion(self) -> np.ndarray:
        """The object's orientation, a unit quaternion ``(w, x, y, z)`` in the world frame, (4,)."""
        return self.data.xquat[self._obj_body].copy()

    def object_goal(self) -> np.ndarray:
        """Where the object should be when the path ends: its settled start moved by the path,
        and, where the path turns the human, turned with the human about the torso's axis."""
        path = self.human.path
        yaw = path.heading(path.duration)
        if yaw == 0.0:  # no net turn: the start moved by the path's offset
            return self._obj_p0 + path.end_offset
        turned = rotate_z(self._obj_p0 - self.human.torso0, yaw)  # about the torso's axis
        return self.human.torso0 + path.end_offset + turned

    def human_position(self) -> np.ndarray:
        """The human's coupling point (mean of hands or shoulders) at the last step [m]."""
        return self._p_h.copy()

    @property
    def object_weight(self) -> float:
        """The object's weight at this reset (its randomised mass included) [N]."""
        return float(self.model.body_mass[self._obj_parts].sum() * np.linalg.norm(self.model.opt.gravity))

    def desired_positions(self) -> np.ndarray:
        """Every robot's desired end-effector position ``x_d``, (n_robots, 3) [m]."""
        return self._x_d.copy()

    @property
    def observation_rows(self) -> np.ndarray:
        """Every robot's observation at the last reset or step, (n_robots, obs_size), the env's
        own array (it changes at the next step: copy what you keep)."""
        return self._obs

    @property
    def actions_clipped(self) -> np.ndarray:
        """Per robot, this episode's actions clipped to the action space, (n_robots,) int."""
        return self._clipped

    @property
    def substeps(self) -> int:
        """Physics ticks per policy step."""
        return self._n_sub

    @property
    def mocap(self) -> MotionCapture:
        """The motion capture model of this episode: schedule its faults here
        (:meth:`MotionCapture.schedule_dropout`, :meth:`MotionCapture.freeze`, also after the
        reset). On the compiled bookkeeping its readouts (``reported_velocity``, ``age``,
        ``fresh``, ...) are the bookkeeping's, taken when this property is read."""
        if self._mocap_seen != self._book_clock.steps:
            self._mocap.adopt_readout(self._loop.book_mocap_state())
            self._mocap_seen = self._book_clock.steps
        return self._mocap

    @property
    def safety(self) -> HumanSafetyMonitor:
        """The human-safety monitor of this env (:class:`cocarry_env.sensing.safety.HumanSafetyMonitor`:
        peaks, events, the stop request since the reset). On the compiled bookkeeping its state
        is the bookkeeping's, taken when this property is read (its ``status`` is then None)."""
        if self._safety_seen != self._book_clock.steps:
            self._safety.adopt_book_state(self._loop.book_safety_state())
            self._safety_seen = self._book_clock.steps
        return self._safety

    def wrist_state(self) -> dict[str, np.ndarray]:
        """Every robot's wrist sensor counts in this episode, (n_robots,) each: ``samples``,
        ``saturated_samples``, ``saturated_axis_samples``, ``spikes`` (int64) and
        ``drift_magnitude``, ``max_drift_magnitude`` [N]
        (:class:`cocarry_env.sensing.wrist.WristSensor`'s attributes of the same names), from
        the compiled bookkeeping's sensors (``CompiledLoop.book_wrist_state``) or the Python ones."""
        if self.bookkeeping == "compiled" and self._episode_inputs is not None:
            state = self._loop.book_wrist_state()
        else:
            state = {k: [getattr(w, k) for w in self._wrist] for k in (*WRIST_COUNTS, *WRIST_MAGNITUDES)}
        return {k: np.array(state[k], dtype=np.int64 if k in WRIST_COUNTS else float)
                for k in (*WRIST_COUNTS, *WRIST_MAGNITUDES)}

    @property
    def wrist_faults(self) -> WristFaults:
        """The wrist sensors' model in this episode (``EnvConfig.wrist_faults`` or
        ``wrist_sensor``'s, with a ``wrist_noise_std`` reset option applied)."""
        return self._wrist_faults

    @property
    def observation_writer(self) -> ObservationWriter:
        """The writer of this env's observation rows from the loop's sensing (its wrist sensors,
        the torso's heading at the reset, each robot's laser scanner in its ``scanners``). On the
        compiled bookkeeping its wrist sensors hold the reset's state only: the episode's counts
        are :meth:`wrist_state`'s."""
        return self._sensing

    @property
    def object_body(self) -> int:
        """The object's (first) MuJoCo body id."""
        return self._obj_body

    @property
    def viewer(self) -> LiveView | None:
        """The live window of ``render_mode="human"`` once rendered, else None."""
        return self._viewer

    @property
    def episode_id(self) -> int:
        """Changes at every reset (the live viewer redraws the path then)."""
        return id(self._episode_inputs)

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the overview camera's frame (H x W x 3 uint8; one renderer kept for
        the env's life). ``human``: shows the state in MuJoCo's viewer (opened at the first
        call) and returns None. None: nothing."""
        if self.render_mode == "human":
            if self._viewer is None:
                self._viewer = LiveView(self)
            self._viewer.sync()
            return None
        if self.render_mode != "rgb_array":
            return None
        w, h = self.render_size
        fast = self.render_quality == "fast"
        if self._renderer is None:
            if fast:  # read when the offscreen buffer is made
                self.model.vis.quality.offsamples = 0
            self._renderer = mujoco.Renderer(self.model, height=h, width=w)
        self._renderer.update_scene(self.data, camera="overview")
        if fast:
            self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        return self._renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


__all__ = ["CoCarryEnv", "FOREIGN_RESET_OPTIONS", "RESET_OPTIONS", "TERMINATION_REASONS", "make_controller",
           "render_image"]
