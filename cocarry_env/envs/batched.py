"""``BatchedCoCarryEnv``: ``n_envs`` copies of one configuration stepped together, arrays in and out.

Every copy is a :class:`~cocarry_env.envs.parallel.CoCarryEnv` (its construction, settling and settled
cache, controllers, sensors, rewards and terminations: one implementation), run on the compiled
inner loop, so copy ``i`` reset with seed ``s`` runs the episode a ``CoCarryEnv`` runs with seed
``s`` and the same actions, to round-off (``tests/test_vector.py``). A policy step of the batch
runs in C++ with the GIL released, over ``num_threads`` worker threads
(:class:`cocarry_env.loop.compiled.BatchRunner`), in one of two ways (:attr:`BatchedCoCarryEnv.bookkeeping`):

- ``"compiled"`` (the default, and every configuration the batch takes runs on it: nothing
  falls back to Python): each copy's ticks, a kinematics-only sensing pass and
  the env's per-step bookkeeping (the whole motion capture: sampling, velocity and yaw-rate
  noise, dropouts and freezes, latency (``book_mocap.hpp``); the wrist sensor with its faults:
  bias drift, noise, spikes, saturation and its counts, the ``median3`` filter
  (``book_wrist.hpp``); each robot's laser scan with its noise and its points for the base
  avoidance (``book_lidar.hpp``); the randomness of all three drawn at each reset from the
  sensors' own streams; the observation rows with the angular extension's entries and the
  offsets turned with the torso's yaw joint on turning paths, the divergence check, the drop
  test, the human safety monitor and its protective stop, the truncation, the reward and its
  parts, and with infos on the infos' arrays: Eq. 1 on each wrist, the limit counts, the
  sensing buffers, the obstacle clearances (``book_safety.hpp``)) in one dispatch,
  ``_fast_loop.cpp``'s Book, checked against the Python code it mirrors; then, in Python, the
  infos' contacts and path labels (:meth:`StepInfos.measure_compiled`). This is what a single
  :class:`CoCarryEnv` runs (``EnvConfig.bookkeeping``: a single env is a batch of one), so each
  copy's ``mocap`` and ``safety`` give the Book's state when read, its robots' ``state`` the
  step's kinematics, and the wrist counts are the Book's (:meth:`BatchedCoCarryEnv.wrist_state`);
  only the copies' ``observation_rows`` are not kept (the batch's arrays are).
- ``"python"`` (asked for with ``bookkeeping="python"``: the reference the compiled one is
  tested against): the ticks, then the loop's sensing, in C++; then in Python, per copy, the
  bookkeeping :meth:`CoCarryEnv.step` runs (the same code, through the env's public step
  parts: ``take_actions``, ``finish_ticks``, ``judge_step``, ``reward_parts``, ``step_infos``).

Both run the task's rules of :class:`cocarry_env.task.rules.TaskRules` (the compiled one its
C++ mirror). :meth:`BatchedCoCarryEnv.step` before the first :meth:`BatchedCoCarryEnv.reset`
raises ActionError.
Arrays: actions ``(n_envs, n_agents, 3)`` (the twist ``v_d`` [m/s], clipped to ``V_D_LIMIT`` and
counted as the env counts clips; with ``action_mode="twist_angular"`` ``(n_envs, n_agents, 6)``:
``[v_d, omega_d]``, ``omega_d`` [rad/s] clipped to ``OMEGA_D_LIMIT``), observations ``(n_envs,
n_agents, obs_dim)`` float64, rewards ``(n_envs, n_agents)``, terminations and truncations
``(n_envs,)`` (a copy's agents end together). Infos only when asked for: ``infos=True`` (or
``"dicts"``), one list per copy of the env's per-agent info dicts (the same keys and values as
:class:`CoCarryEnv`'s); ``infos="arrays"``, one ``(n_envs, n_agents, ...)`` array per key
(:mod:`cocarry_env.envs.info_arrays`), the cheap form to leave on in training. Without infos
the copies skip what only the infos report (contact and limit counts, Eq. 1 on the wrists,
and the safety monitor unless ``protective_stop`` is on).

Autoreset (Gymnasium 1.x's modes, :class:`gymnasium.vector.AutoresetMode`):

- ``"next_step"`` (Gymnasium's default): a copy that ended is reset at the next ``step``, whose
  action for it is ignored; that step returns its first observation with reward 0 and neither
  flag set.
- ``"same_step"``: a copy that ended is reset within the same ``step``; the returned
  observation is the new episode's first, and the last one is kept in ``final_obs`` (and its
  info, when infos are on, in ``final_info``) of the step's extra dict.
- ``"disabled"``: once any copy has ended, :meth:`step` raises until :meth:`reset` resets
  every copy (there is no partial reset: Gymnasium's ``reset(options={"reset_mask": ...})``
  is not supported; use ``"next_step"`` or ``"same_step"`` to keep the others running).

Autoresets are unseeded (each copy's noise and randomisation streams go on from its last seeded
reset, as a ``CoCarryEnv`` reset without a seed does) and take the options of the copy's last
:meth:`reset`.

A copy whose ticks raise a MuJoCo error (``SimulationError``) ends its episode terminated with
``termination_reason = "physics_diverged"`` and reward 0, the error kept in
:attr:`BatchedCoCarryEnv.last_errors` (a ``CoCarryEnv`` raises it instead); any other error
is raised.

Not supported (refused at construction with a ConfigError naming the field): ``action_mode
= "joint"`` (actions differ in size per robot), ``backend = "python"`` (the batch steps the
compiled loop), and rendering. Base obstacle avoidance runs in the compiled loop, its scanner
(``EnvConfig.lidar``) in the compiled bookkeeping. A
batch with the compiled bookkeeping refuses (ConfigError at the reset) reset options that bring
what it does not model: none today (a ``mocap`` option, faults and noise included, and
``wrist_noise_std`` are taken). Faults scheduled on a copy's ``mocap`` after its reset
(``schedule_dropout``, ``freeze``) reach the compiled bookkeeping at the next step
(:meth:`CoCarryEnv.prepare_book_step`).
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from cocarry_env.config.env import EnvConfig
from cocarry_env.envs.actions import BatchedLearnerActions, action_bounds
from cocarry_env.envs.book import BookClock
from cocarry_env.envs.info_arrays import InfoArrays
from cocarry_env.envs.parallel import CoCarryEnv
from cocarry_env.errors import ActionError, ConfigError, SimulationError
from cocarry_env.loop.compiled import STEP_REASONS, BatchRunner
from cocarry_env.scenarios import build_config
from cocarry_env.sensing.mocap import MotionCapture

__all__ = ["AUTORESET_MODES", "BOOKKEEPINGS", "BatchedCoCarryEnv", "SingleAgentVectorEnv"]

AUTORESET_MODES: tuple[str, ...] = ("next_step", "same_step", "disabled")


INFO_FORMS: tuple[object, ...] = (False, True, "dicts", "arrays")
BOOKKEEPINGS: tuple[str, ...] = ("compiled", "python")


def _default_threads(n_envs: int) -> int:
    return max(1, min(n_envs, len(os.sched_getaffinity(0))))


class BatchedCoCarryEnv:
    """``n_envs`` copies of one co-carrying configuration, stepped together in C++.

    Args:
        config: an :class:`~cocarry_env.config.env.EnvConfig`, or a scenario name (``"straps"``)
            built with ``team`` and ``overrides`` as :func:`cocarry_env.make` builds it.
        n_envs: number of copies, >= 1.
        num_threads: C++ worker threads stepping the copies (the calling thread is one);
            default: one per available core, at most ``n_envs``.
        team: robot types, with a scenario name.
        autoreset_mode: ``"next_step"``, ``"same_step"`` or ``"disabled"`` (module doc).
        infos: ``False``; ``True`` (or ``"dicts"``): one list of per-agent info dicts per copy,
            as :class:`CoCarryEnv` gives; ``"arrays"``: one ``(n_envs, n_agents, ...)`` array
            per key (:mod:`cocarry_env.envs.info_arrays`; the cheap form, for training).
        bookkeeping: ``"compiled"`` (C++, the production path) or ``"python"`` (the copies'
            CoCarryEnv code: the reference, for parity checks and measurements); None (the
            default): the config's ``EnvConfig.bookkeeping`` (``"python"`` there, else
            compiled). Either way the copies' config carries it.
        **overrides: :func:`cocarry_env.make` overrides, with a scenario name.

    Raises:
        ConfigError: a bad count or mode, overrides with an EnvConfig, or a feature the batch
            does not support (the module docstring lists them).
    """

    def __init__(self, config: EnvConfig | str = "straps", n_envs: int = 1, *, num_threads: int | None = None,
                 team: str | tuple[str, ...] = ("moca", "kairos"), autoreset_mode: str = "next_step",
                 infos: bool | str = False, bookkeeping: str | None = None, **overrides: Any) -> None:
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ConfigError(f"n_envs must be an integer >= 1, got {n_envs!r}")
        if autoreset_mode not in AUTORESET_MODES:
            raise ConfigError(f"autoreset_mode must be one of {', '.join(AUTORESET_MODES)}, "
                              f"got {autoreset_mode!r}")
        if isinstance(config, str):
            config = build_config(config, team, **overrides)
        elif overrides:
            raise ConfigError(f"overrides {sorted(overrides)} go with a scenario name, not an EnvConfig")
        if not isinstance(config, EnvConfig):
            raise ConfigError(f"config must be an EnvConfig or a scenario name, got {type(config).__name__}")
        if config.action_mode == "joint":
            raise ConfigError("EnvConfig.action_mode: the batched env takes 'twist' or 'twist_angular' "
                              f"actions (got {config.action_mode!r})")
        if config.backend == "python":
            raise ConfigError("EnvConfig.backend: the batched env steps the compiled loop, got 'python'")
        if bookkeeping is None:
            bookkeeping = "python" if config.bookkeeping == "python" else "compiled"
        if bookkeeping not in BOOKKEEPINGS:
            raise ConfigError(f"bookkeeping must be one of {list(BOOKKEEPINGS)}, got {bookkeeping!r}")
        self.config = config = dataclasses.replace(config, backend="compiled", bookkeeping=bookkeeping)
        self.n_envs = int(n_envs)
        self.envs = [CoCarryEnv(config) for _ in range(self.n_envs)]
        first = self.envs[0]
        self.agents: tuple[str, ...] = tuple(first.possible_agents)
        self.n_agents = len(self.agents)
        self.obs_dim = first.obs_size
        self.dt = first.dt
        self.autoreset_mode = autoreset_mode
        if not (isinstance(infos, bool) or (isinstance(infos, str) and infos in INFO_FORMS)):
            raise ConfigError(f"infos must be False, True, 'dicts' or 'arrays', got {infos!r}")
        self.return_infos = infos is not False
        #: ``"dicts"``, ``"arrays"`` or None (no infos).
        self.info_form = None if infos is False else "arrays" if infos == "arrays" else "dicts"
        self.single_observation_space = first.observation_space(self.agents[0])
        #: Each robot's action bound, (3,) [m/s], or (6,) [m/s, rad/s] with ``twist_angular``.
        self.action_bound = action_bounds(first.angular)
        self.single_action_space = spaces.Box(-self.action_bound, self.action_bound, dtype=np.float64)
        self._action_shape = (self.n_envs, self.n_agents, len(self.action_bound))
        self._actions = np.zeros(self._action_shape)  # the step's clipped actions
        self._no_copy = np.zeros(self.n_envs, dtype=bool)  # (read-only use: no copy ended)
        self._all_copies = np.ones(self.n_envs, dtype=bool)  # (read-only use: every copy steps)
        self._steady = False  # every copy ran the last step and none ended: the next steps all
        self.num_threads = _default_threads(self.n_envs) if num_threads is None else num_threads
        self._runner = BatchRunner([env.inner_loop for env in self.envs], self.num_threads)
        self._obs = np.zeros((self.n_envs, self.n_agents, self.obs_dim))
        self._times = np.zeros(self.n_envs)
        self._running = np.zeros(self.n_envs, dtype=bool)  # in an episode
        self._was_reset = False  # step() refuses until the first reset()
        self._broken: str | None = None  # why no copy can step until reset() (a copy's error)
        self._ended = np.zeros(self.n_envs, dtype=bool)  # ended at the last step (next_step mode)
        self._options: list[dict[str, Any] | None] = [None] * self.n_envs
        self.last_errors: dict[int, BaseException] = {}
        #: ``"compiled"``: the copies' per-step bookkeeping runs in C++ in the threaded pass (one
        #: dispatch per step); ``"python"``: each copy's CoCarryEnv code, the reference.
        self.bookkeeping = bookkeeping
        self._clip_counts = np.zeros((self.n_envs, self.n_agents), dtype=np.int64)
        self._rewards = np.zeros((self.n_envs, self.n_agents))
        self._parts = np.zeros((self.n_envs, 3, self.n_agents))
        self._codes = np.zeros(self.n_envs, dtype=np.int32)
        self._part_keys = first.task.reward_terms
        self._info = (InfoArrays(self.n_envs, self.n_agents, first.human.region_names) if self.return_infos
                      else None)
        # Each copy's Book writes its infos into the batch's rows and counts the batch's steps.
        self._book_clock = BookClock()
        self._faults_epoch = MotionCapture.schedule_epoch  # (a copy's reset takes its schedule whole)
        for i, env in enumerate(self.envs):
            env.bind_book_rows(self._info, i, self._book_clock)

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | Sequence[dict[str, Any] | None] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every copy.

        Args:
            seed: None, an int (copy ``i`` gets ``seed + i``, as Gymnasium's vector envs do) or
                one seed (or None) per copy.
            options: one dict for every copy, or one dict (or None) per copy:
                :meth:`CoCarryEnv.reset`'s options (domain randomisation overrides).

        Returns:
            Observations (n_envs, n_agents, obs_dim) and an info dict (``"infos"``: one list
            of per-agent dicts per copy, when infos are on).
        """
        seeds = self._per_copy(seed, "seed", int)
        opts = self._per_copy(options, "options", dict)
        infos = [self._reset_copy(i, seeds[i], opts[i]) for i in range(self.n_envs)]
        self._ended[:] = False
        self._broken = None
        self._was_reset = True
        self._steady = True
        return self._obs.copy(), ({"infos": self._infos_out(infos)} if self.return_infos else {})

    def _per_copy(self, value: Any, name: str, one: type) -> list[Any]:
        if value is None:
            return [None] * self.n_envs
        if isinstance(value, one) or (one is int and isinstance(value, np.integer)):
            if one is int:
                if isinstance(value, bool) or value < 0:
                    raise ConfigError(f"seed must be a non-negative integer or None, got {value!r}")
                return [int(value) + i for i in range(self.n_envs)]
            return [value] * self.n_envs
        values = list(value)
        if len(values) != self.n_envs:
            raise ConfigError(f"{name}: one per copy ({self.n_envs}), got {len(values)}")
        return values

    def _reset_copy(self, i: int, seed: int | None, options: dict[str, Any] | None) -> list[dict] | None:
        env = self.envs[i]
        loop_before = env.inner_loop
        obs, infos = env.reset(seed=seed, options=options)
        if env.inner_loop is not loop_before:  # the env rebuilt its loop (replaced controllers)
            self._runner = BatchRunner([e.inner_loop for e in self.envs], self.num_threads)
        self._options[i] = options
        self._obs[i] = env.observation_rows
        self._clip_counts[i] = 0
        if self._info is not None and self.bookkeeping == "python":  # (a compiled copy writes its own)
            self._info.write_dicts(i, [infos[a] for a in self.agents])
        self._times[i] = env.time
        self._running[i] = True
        return [infos[a] for a in self.agents] if self.return_infos else None

    def _infos_out(self, infos: list[list[dict] | None]) -> list[list[dict] | None] | dict[str, np.ndarray]:
        """A step's infos in the batch's form: the per-copy dict lists, or the arrays (the copies
        whose dicts are given written into them first)."""
        if self.info_form == "dicts":
            return list(infos)
        for i, copy_infos in enumerate(infos):
            if copy_infos is not None:
                self._info.write_dicts(i, copy_infos)
        return self._info.snapshot()

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One policy step of every copy.

        Args:
            actions: (n_envs, n_agents, 3) ``v_d`` [m/s], or (n_envs, n_agents, 6) ``[v_d,
                omega_d]`` [m/s, rad/s] with ``twist_angular``; finite (a non-finite or misshapen
                array raises ActionError and changes nothing).

        Returns:
            Observations (n_envs, n_agents, obs_dim), rewards (n_envs, n_agents),
            terminations and truncations (n_envs,) and a dict of extras: the
            ``termination_reason`` of every copy (None while running), ``reward_parts``
            (the env's reward terms, each (n_envs, n_agents)) and ``actions_clipped``
            (each agent's clip count in the episode, (n_envs, n_agents)); with
            ``same_step`` autoreset ``final_obs`` (n_envs, n_agents, obs_dim; the ended
            copies' rows hold their last observation) and ``final_mask``; with infos on
            ``infos`` (and ``final_info``).

        Raises:
            ActionError: before the first :meth:`reset`; bad actions; with ``"disabled"``
                autoreset, a copy has ended; a copy's error broke the batch.
        """
        if not self._was_reset:
            raise ActionError("step() called before the first reset(); call reset() to start every copy")
        if self._broken:
            raise ActionError(f"{self._broken}: every copy's episode is over; call reset()")
        if self.bookkeeping == "compiled":  # (it checks the actions' values in its C++ clipping)
            return self._step_compiled(self._as_actions(actions))
        a = self._as_actions(actions)
        if not np.isfinite(a).all():
            raise self._not_finite(a)
        n = self.n_envs
        rewards = np.zeros((n, self.n_agents))
        terms = np.zeros(n, dtype=bool)
        truncs = np.zeros(n, dtype=bool)
        reasons: list[str | None] = [None] * n
        infos: list[list[dict] | None] = [None] * n
        reward_parts: dict[str, np.ndarray] = {}
        clip_counts = np.zeros((n, self.n_agents), dtype=np.int64)
        if self.autoreset_mode == "next_step":
            for i in np.flatnonzero(self._ended):
                infos[i] = self._reset_copy(int(i), None, self._options[i])
        if not self._running.all() and self.autoreset_mode == "disabled":
            raise ActionError(f"copies {np.flatnonzero(~self._running).tolist()} have ended; call reset()")
        active = self._running & ~self._ended
        clipped = np.clip(a, -self.action_bound, self.action_bound)
        was_clipped = (clipped != a).any(axis=2)
        for i in np.flatnonzero(active):
            self.envs[i].take_actions(list(zip(clipped[i], was_clipped[i], strict=True)))
        self.last_errors = errors = self._runner.run(self.envs[0].substeps, self._times, active, True)
        for i, exc in errors.items():
            reasons[i] = self._end_failed(i, exc)
        sensing = active.copy()
        for i in np.flatnonzero(active):
            if i in errors:
                sensing[i] = False
                continue
            reasons[i] = self.envs[i].finish_ticks(float(self._times[i]))
            sensing[i] = reasons[i] is None
        for exc in self._runner.sense(sensing).values():
            raise exc  # the loop's sensing cannot fail on a finite state; a bug if it does
        for i in np.flatnonzero(active):
            env = self.envs[i]
            if sensing[i]:
                reasons[i] = env.judge_step(infos=self.return_infos)
            terminated, truncated = env.task.episode_end(reasons[i], env.time)
            reward, parts = env.reward_parts(reasons[i])
            rewards[i] = reward
            for key, value in parts.items():
                reward_parts.setdefault(key, np.zeros((n, self.n_agents)))[i] = value
            clip_counts[i] = env.actions_clipped
            terms[i], truncs[i] = terminated, truncated
            self._obs[i] = env.observation_rows
            if self.return_infos:
                infos[i] = env.step_infos(reasons[i], parts)
            if terminated or truncated:
                env.agents = []
                self._running[i] = False
        done = terms | truncs
        extra: dict[str, Any] = {"termination_reason": reasons, "reward_parts": reward_parts,
                                 "actions_clipped": clip_counts}
        if self.autoreset_mode == "next_step":
            self._ended = done
        elif self.autoreset_mode == "same_step" and done.any():
            extra["final_obs"] = self._obs.copy()
            extra["final_mask"] = done
            if self.return_infos:
                extra["final_info"] = self._infos_out(infos)
            for i in np.flatnonzero(done):
                infos[i] = self._reset_copy(int(i), None, self._options[i])
        if self.return_infos:
            extra["infos"] = self._infos_out(infos)
        return self._obs.copy(), rewards, terms, truncs, extra

    def _end_failed(self, i: int, exc: BaseException) -> str:
        """Copy ``i``'s ticks raised ``exc``: a MuJoCo error ends its episode (the reason); any
        other error (a bug, not the physics) propagates from ``CoCarryEnv.fail_step``."""
        try:
            self.envs[i].fail_step(exc, float(self._times[i]))
        except SimulationError:
            warnings.warn(f"copy {i}: {exc}; its episode ends (termination_reason 'physics_diverged')",
                          stacklevel=4)
        except BaseException:
            # A bug, not the physics: the other copies ran this step's ticks but were never
            # judged, so no copy can go on from here; every one needs reset().
            for env in self.envs:
                env.abandon_episode()
            self._running[:] = False
            self._ended[:] = False
            self._steady = False
            self._broken = f"copy {i} raised {type(exc).__name__} in the last step"
            raise
        return "physics_diverged"

    def _step_compiled(self, a: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """:meth:`step` with the bookkeeping in C++: ticks, sensing and bookkeeping of every
        copy in one threaded dispatch (:meth:`BatchRunner.step`)."""
        n = self.n_envs
        # The common step (every copy running the last step and none ended: _steady) takes the
        # fewest numpy calls: at a 1 kHz policy this Python is paid every tick.
        every_copy = self._steady
        if every_copy:
            active = self._all_copies
        else:
            if self.autoreset_mode == "disabled" and not self._running.all():
                ended = np.flatnonzero(~self._running).tolist()
                raise ActionError(f"copies {ended} have ended; call reset()")
            active = self._running & ~self._ended  # (a copy reset below sits this step out)
            every_copy = bool(active.all())
        # Clipped, and counted per active copy, in C++; a non-finite action refuses the step
        # before anything changed.
        counts_before = None if every_copy else self._clip_counts.copy()
        if self._runner.clip_actions(a, self.action_bound, active, self._actions, self._clip_counts) >= 0:
            raise self._not_finite(a)
        self._book_clock.steps += 1  # (before the resets: a copy reset now has seen its Book)
        infos: list[list[dict] | None] = [None] * n
        if not every_copy and self.autoreset_mode == "next_step":
            try:
                for i in np.flatnonzero(self._ended):
                    infos[i] = self._reset_copy(int(i), None, self._options[i])
            except BaseException:  # no step ran: the clips just counted are taken back
                self._clip_counts[active] = counts_before[active]
                raise
        if self._faults_epoch != MotionCapture.schedule_epoch:  # a fault scheduled on some mocap
            for env in self.envs:
                env.prepare_book_step()
            self._faults_epoch = MotionCapture.schedule_epoch
        rewards, parts, codes = self._rewards, self._parts, self._codes
        if not every_copy:  # the step writes every active copy's entries
            rewards.fill(0.0)
            parts.fill(0.0)
            codes.fill(0)
        self.last_errors = errors = self._runner.step(self.envs[0].substeps, self._times, active,
                                                      self._actions, self._obs, rewards, parts, codes)
        reasons: list[str | None] = [None] * n
        if errors or codes.any():
            terms = codes >= 2
            for i in np.flatnonzero(terms):
                reasons[i] = STEP_REASONS[codes[i]]
            for i, exc in errors.items():
                reasons[i] = self._end_failed(i, exc)
                rewards[i] = 0.0
                parts[i] = 0.0
                terms[i] = True
            truncs = (codes == 1) & ~terms
            done = terms | truncs
            any_done = bool(done.any())
        else:
            terms, truncs = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
            done, any_done = self._no_copy, False
        self._steady = every_copy and not any_done
        part_copies = parts.copy()
        extra: dict[str, Any] = {
            "termination_reason": reasons, "actions_clipped": self._clip_counts.copy(),
            "reward_parts": {k: part_copies[:, j] for j, k in enumerate(self._part_keys)}}
        if self.return_infos:
            self._compiled_infos(active, errors, codes, reasons, extra["reward_parts"], infos)
        if any_done:
            self._running &= ~done
            if self.autoreset_mode == "same_step":
                extra["final_obs"] = self._obs.copy()
                extra["final_mask"] = done
                if self.return_infos:
                    extra["final_info"] = self._infos_out(infos)
                for i in np.flatnonzero(done):
                    infos[i] = self._reset_copy(int(i), None, self._options[i])
        if self.return_infos:
            extra["infos"] = self._infos_out(infos) if self.info_form == "dicts" or any_done else \
                self._info.snapshot()
        if self.autoreset_mode == "next_step":
            self._ended = done  # (self._no_copy when none ended: only ever cleared in place)
        return self._obs.copy(), rewards.copy(), terms, truncs, extra

    def _compiled_infos(self, active: np.ndarray, errors: dict, codes: np.ndarray, reasons: list,
                        parts: dict[str, np.ndarray], infos: list) -> None:
        """After a compiled step: the infos' parts the step does not write (contacts, the path's
        label, the clip counts; :meth:`StepInfos.measure_compiled`) and, in the dict
        form, each stepped copy's dicts into ``infos``."""
        arrays = self._info.arrays
        arrays["actions_clipped"][:] = self._clip_counts
        for i in np.flatnonzero(active):
            env = self.envs[i]
            if i not in errors:  # a copy whose ticks raised reports what its rows last held
                env.info_builder.measure_compiled(self._info.rows(i), float(self._times[i]),
                                                  sensed=codes[i] != 3)
            if self.info_form == "dicts":
                extra = {k: v[i] for k, v in parts.items()}
                extra["termination_reason"] = reasons[i]
                infos[i] = self._info.dicts(int(i), env.human.path.label_names, extra)

    def _as_actions(self, actions: Any) -> np.ndarray:
        """The actions as float64 of the batch's shape (ActionError otherwise); their values are
        checked by the step (:meth:`_not_finite`)."""
        raw, shape = np.asarray(actions), self._action_shape
        if raw.dtype.kind not in "biuf":
            raise ActionError(f"actions must be real numbers of shape {shape}, got dtype {raw.dtype}")
        a = raw.astype(np.float64, copy=False)
        if a.shape != shape:
            raise ActionError(f"actions have shape {a.shape}, expected {shape} (n_envs, n_agents, "
                              f"{'6: v_d, omega_d' if shape[2] == 6 else '3: v_d'})")
        return a

    def _not_finite(self, a: np.ndarray) -> ActionError:
        """The error for actions ``a`` of which some entry is not finite, naming the first copy
        and agent."""
        k, j = np.argwhere(~np.isfinite(a).all(axis=2))[0]
        return ActionError(f"action of copy {k}, agent {self.agents[j]!r} is not finite: {a[k, j].tolist()}")

    # ------------------------------------------------------------------ extras
    @property
    def bookkeeping_reason(self) -> str | None:
        """Why the bookkeeping is Python's (``"asked for"``: no configuration falls back), or None."""
        return "asked for" if self.bookkeeping == "python" else None

    @property
    def resetting(self) -> np.ndarray:
        """The copies the next :meth:`step` resets (``next_step`` autoreset), (n_envs,) bool."""
        return self._ended.copy()

    def wrist_state(self) -> dict[str, np.ndarray]:
        """Every copy's wrist sensor counts in its episode, (n_envs, n_agents) each: ``samples``,
        ``saturated_samples``, ``saturated_axis_samples``, ``spikes`` and ``drift_magnitude``,
        ``max_drift_magnitude`` [N] (:class:`cocarry_env.sensing.wrist.WristSensor`'s
        attributes of the same names), from the compiled bookkeeping's sensors
        (``CompiledLoop.book_wrist_state``) or, with the Python bookkeeping, the copies' own.

        Raises:
            ActionError: before the first :meth:`reset`.
        """
        if not self._was_reset:
            raise ActionError("wrist_state() called before the first reset()")
        states = [env.wrist_state() for env in self.envs]
        return {k: np.stack([s[k] for s in states]) for k in states[0]}

    @property
    def times(self) -> np.ndarray:
        """Every copy's simulated time in its episode [s], (n_envs,)."""
        return self._times.copy()

    def close(self) -> None:
        for env in self.envs:
            env.close()


class SingleAgentVectorEnv(gymnasium.vector.VectorEnv):
    """Gymnasium's ``VectorEnv`` of the single-agent task over a :class:`BatchedCoCarryEnv`:
    in every copy one robot learns and the others run ACI, as
    :class:`cocarry_env.envs.single_agent.SingleAgentEnv` does (the same episodes, copy by copy); the
    ACIs are the compiled ones (:class:`cocarry_env.loop.builtin_policies.BuiltinPolicies`), all in
    one call per step.

    Actions ``(n_envs, 3)`` in [-1, 1] mapped to the learner's ``v_d`` [m/s] by
    :class:`~cocarry_env.envs.actions.BatchedLearnerActions` (scaled by ``V_D_LIMIT``, with
    ``residual`` added to its own ACI's); observations ``(n_envs,
    obs_dim)`` float32; next-step autoreset (Gymnasium's default,
    ``metadata["autoreset_mode"]``). Infos are empty dicts.

    Args:
        scenario: a scenario name.
        n_envs: copies.
        learner: the learning agent (default: the team's first).
        residual: add the learned action to the learner's ACI ``v_d``.
        num_threads: C++ threads (:class:`BatchedCoCarryEnv`).
        team: robot types.
        **overrides: :func:`cocarry_env.make` overrides.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, scenario: str = "straps", n_envs: int = 1, *, learner: str | None = None,
                 residual: bool = False, num_threads: int | None = None,
                 team: str | tuple[str, ...] = ("moca", "kairos"), **overrides: Any) -> None:
        self.batch = BatchedCoCarryEnv(scenario, n_envs, num_threads=num_threads, team=team,
                                       autoreset_mode="next_step", **overrides)
        learner = self.batch.agents[0] if learner is None else learner
        self.team_actions = BatchedLearnerActions(self.batch, learner, residual=residual)
        self.learner = learner
        self._j = self.batch.agents.index(learner)
        self.residual = bool(residual)
        self.num_envs = self.batch.n_envs
        self.single_observation_space = self.team_actions.observation_space
        self.single_action_space = self.team_actions.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed if seed is None or isinstance(seed, (int, np.integer)) else None)
        obs, _ = self.team_actions.reset(seed=seed, options=options)
        return obs[:, self._j].astype(np.float32), {}

    def step(self, actions: np.ndarray):
        obs, rewards, terms, truncs, _ = self.team_actions.step(actions)
        return obs[:, self._j].astype(np.float32), rewards[:, self._j].copy(), terms, truncs, {}

    def close_extras(self, **kwargs: Any) -> None:
        self.batch.close()
