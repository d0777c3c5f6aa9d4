"""The env's action bounds and the learner's adapter: what a learned action means, once.

The env's action is the desired end-effector twist: ``v_d`` [m/s], each component bounded by
:data:`V_D_LIMIT` (finite values beyond it are clipped and counted), and with
``action_mode="twist_angular"`` also ``omega_d`` [rad/s], bounded by :data:`OMEGA_D_LIMIT`.
A learner acts in [-1, 1]^k, float32 (k = 3, or 6 with ``twist_angular``), mapped to the
env's action by

    u = bound * clip(a, -1, 1)                  (plain)
    u = u_ACI(obs) + bound * clip(a, -1, 1)     (residual: each learning robot's own ACI,
                                                 fed its own observation)

with ``bound`` from :func:`action_bounds`; the robots that do not learn run their own policy
(ACI by default). Every learner front-end goes through this module: the single-agent
Gymnasium env and its batched twin, the stable-baselines3 VecEnvs, the RLlib envs, and
:class:`training.sb3_policy.SB3Policy`, which scores a trained model with the same mapping.

* :func:`learner_spaces`, :func:`scale_actions`: the spaces and the plain mapping.
* :class:`LearnerActions`: the learners of one :class:`~cocarry_env.envs.parallel.CoCarryEnv`
  (Python policies: any scenario, any action mode but ``joint``).
* :class:`BatchedLearnerActions`: the learners of every copy of a
  :class:`~cocarry_env.envs.batched.BatchedCoCarryEnv`, every default policy (``aci``, or
  ``aci_rot``) compiled (:class:`~cocarry_env.loop.builtin_policies.BuiltinPolicies`) and run
  in one call per step.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from cocarry_env.envs.agents import default_policy
from cocarry_env.errors import ActionError, ConfigError, UnknownNameError
from cocarry_env.loop.builtin_policies import BuiltinPolicies
from controllers.policies import OMEGA_D_LIMIT, Policy

# The envs are not imported, not even for type hints: they import this module (their bounds).

__all__ = ["OMEGA_D_LIMIT", "V_D_LIMIT", "BatchedLearnerActions", "LearnerActions", "action_bounds",
           "learner_spaces", "scale_actions"]

V_D_LIMIT: float = 0.5
"""The env's bound on each component of the action ``v_d`` [m/s]."""

# OMEGA_D_LIMIT, the bound on each component of omega_d [rad/s], is defined beside the control
# law that integrates its own yaw under it (controllers.policies.ACIRotationPolicy: the law
# must not import the env); it is the env's bound all the same, re-exported here.


def action_bounds(angular: bool = False) -> np.ndarray:
    """The env's per-component action bound: ``[V_D_LIMIT] * 3`` [m/s], with ``angular`` then
    ``[OMEGA_D_LIMIT] * 3`` [rad/s]; a new float64 array."""
    return np.array([V_D_LIMIT] * 3 + ([OMEGA_D_LIMIT] * 3 if angular else []))


def learner_spaces(obs_space: spaces.Box, angular: bool = False) -> tuple[spaces.Box, spaces.Box]:
    """A learner's (observation space as float32, action space [-1, 1]^3, or ^6 with
    ``angular``, float32)."""
    obs = spaces.Box(obs_space.low.astype(np.float32), obs_space.high.astype(np.float32), dtype=np.float32)
    return obs, spaces.Box(-1.0, 1.0, shape=(6 if angular else 3,), dtype=np.float32)


def scale_actions(actions: np.ndarray, angular: bool = False, *,
                  bound: float | np.ndarray | None = None) -> np.ndarray:
    """``bound * clip(a, -1, 1)`` [m/s, rad/s] as a new float64 array of the same shape.

    Args:
        actions: learned actions, any leading shape; the last axis 3, or 6 with ``angular``.
        angular: the actions carry ``omega_d`` after ``v_d``.
        bound: per-unit scale; None: the env's :func:`action_bounds` (a policy scored with
            another scale passes its own).
    """
    scale = action_bounds(angular) if bound is None else bound
    return np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0) * scale


def _learner_names(agents: Sequence[str], learners: Sequence[str] | str | None) -> tuple[str, ...]:
    if learners is None:
        learners = agents
    names = (learners,) if isinstance(learners, str) else tuple(learners)
    unknown = [a for a in names if a not in agents]
    if unknown:
        raise UnknownNameError(f"learner {unknown[0]!r} is not in the team; agents: {', '.join(agents)}")
    if not names or len(set(names)) != len(names):
        raise ConfigError(f"learners must be distinct agents of the team, at least one; got {list(names)}")
    return names


def _checked(learned: Any, shape: tuple[int, ...], single: tuple[int, ...] | None) -> np.ndarray:
    # Refused before any ACI updates: a step the env then refuses must not move their state.
    a = np.asarray(learned, dtype=np.float64)
    if single is not None and a.shape == single:
        a = a.reshape(shape)
    if a.shape != shape:
        raise ActionError(f"learned actions have shape {a.shape}, expected {shape}"
                          + (f" or {single}" if single is not None else ""))
    if np.isnan(a).any():  # +-inf clips to the bound; NaN has no meaning
        raise ActionError(f"learned actions contain NaN at {np.argwhere(np.isnan(a)).tolist()}")
    return a


class LearnerActions:
    """The learners of one env: their actions in [-1, 1]^k to the env's, the others' policies run.

    Holds the latest observations (the residual ACIs and the other robots answer them), so
    the front-end resets and steps the env through :meth:`reset` and :meth:`step`.

    Args:
        env: the :class:`~cocarry_env.envs.parallel.CoCarryEnv` (``action_mode`` ``"twist"``
            or ``"twist_angular"``).
        learners: the learning agents (default: every robot), in the order of the rows of
            the learned actions.
        residual: add each learner's scaled action to its own ACI's (the env's default
            policy: ``aci``, or ``aci_rot`` with ``twist_angular``).
        others: agent -> policy object for robots that do not learn (those not given: the
            env's default policy; :func:`cocarry_env.envs.agents.resolve_policies` turns
            names into objects).

    Raises:
        ConfigError: ``action_mode="joint"`` (actuator commands are not a twist), or no learner.
        UnknownNameError: a learner not in the team, or ``others`` for an agent that is not
            one of the robots that do not learn.
    """

    def __init__(self, env: Any, learners: Sequence[str] | str | None = None, *,
                 residual: bool = False, others: Mapping[str, Policy] | None = None) -> None:
        if env.config.action_mode == "joint":
            raise ConfigError("EnvConfig.action_mode: a learner acts in 'twist' or 'twist_angular' "
                              "(v_d, or [v_d, omega_d]); 'joint' actuator commands are not supported")
        self.env = env
        self.learners = _learner_names(env.possible_agents, learners)
        self.angular = bool(env.angular)
        self.residual = bool(residual)
        self._base = {a: default_policy(env, a) for a in self.learners} if self.residual else {}
        given = dict(others or {})
        rest = [a for a in env.possible_agents if a not in self.learners]
        stray = sorted(set(given) - set(rest))
        if stray:
            raise UnknownNameError(f"others given for {stray}, which are not robots that do not learn: "
                                   f"{', '.join(rest) or 'none'}")
        self.others = {a: given[a] if a in given else default_policy(env, a) for a in rest}
        self.observation_space, self.action_space = learner_spaces(
            env.observation_space(self.learners[0]), self.angular)
        self.obs: dict[str, np.ndarray] = {}

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the env, the residual ACIs and the other robots' policies (the ``i``-th other
        robot with ``seed + 1 + i``); returns the env's ``(obs, infos)``."""
        obs, infos = self.env.reset(seed=seed, options=options)
        for policy in self._base.values():
            policy.reset(seed)
        for i, policy in enumerate(self.others.values()):
            policy.reset(None if seed is None else seed + 1 + i)
        self.obs = obs
        return obs, infos

    def actions(self, learned: np.ndarray) -> dict[str, np.ndarray]:
        """The env's action of every robot for the learners' actions at the latest observations.

        Args:
            learned: (n_learners, k) in [-1, 1] (clipped), rows in :attr:`learners` order;
                (k,) when there is one learner.

        Raises:
            ActionError: before :meth:`reset`, a shape other than those, or a NaN.
        """
        if not self.obs:
            raise ActionError("no observation to act on yet: call reset() first")
        k = self.action_space.shape[0]
        single = (k,) if len(self.learners) == 1 else None
        a = _checked(learned, (len(self.learners), k), single)
        u = scale_actions(a, self.angular)
        for i, agent in enumerate(self._base):
            u[i] += self._base[agent].act(self.obs[agent])
        actions = {agent: u[i] for i, agent in enumerate(self.learners)}
        for agent, policy in self.others.items():
            actions[agent] = policy.act(self.obs[agent])
        return actions

    def step(self, learned: np.ndarray):
        """Step the env with :meth:`actions`; returns the env's step tuple."""
        out = self.env.step(self.actions(learned))
        self.obs = out[0]
        return out


class BatchedLearnerActions:
    """The learners of every copy of a batch, with every ACI compiled and run in one call.

    In every copy the same robots learn; the others run the env's default policy (ACI, or
    ``aci_rot`` with ``action_mode="twist_angular"``: :func:`~cocarry_env.envs.agents.default_policy`,
    compiled by :meth:`~cocarry_env.loop.builtin_policies.BuiltinPolicies.from_policies`), and
    with ``residual`` the learners' actions are added to their own. A copy's ACIs are brought
    to rest when a new episode starts in it (at the step that resets it, under either
    autoreset mode), and a copy reset by a ``next_step`` step neither reads its actions nor
    updates its ACIs, as the batch ignores them. Actions are 3 wide (``v_d``), or 6 (``[v_d,
    omega_d]``) with ``twist_angular``.

    Args:
        batch: the :class:`~cocarry_env.envs.batched.BatchedCoCarryEnv`.
        learners: the learning agents (default: every robot), in the order of the columns
            of the learned actions.
        residual: add each learner's scaled action to its own ACI's.

    Raises:
        ConfigError: the compiled policies are not built (when some robot runs ACI).
        UnknownNameError: a learner not in the team.
    """

    def __init__(self, batch: Any, learners: Sequence[str] | str | None = None, *,
                 residual: bool = False) -> None:
        self.batch = batch
        self.learners = _learner_names(batch.agents, learners)
        self.residual = bool(residual)
        self._cols = [batch.agents.index(a) for a in self.learners]
        # One compiled ACI per robot that runs one: the others, and the learners with residual.
        rows = [(k, j) for k in range(batch.n_envs) for j in range(batch.n_agents)
                if self.residual or j not in self._cols]
        self._copy_of = np.array([k for k, _ in rows], dtype=int)
        self._agent_of = np.array([j for _, j in rows], dtype=int)
        first = batch.envs[0]  # every copy runs one config: its default policy is theirs
        self.angular = bool(first.angular)
        self._width = 6 if self.angular else 3
        policies = {j: default_policy(first, batch.agents[j]) for j in set(self._agent_of.tolist())}
        self._aci = BuiltinPolicies.from_policies([policies[j] for _, j in rows]) if rows else None
        self.observation_space, self.action_space = learner_spaces(batch.single_observation_space,
                                                                   self.angular)
        self.obs = np.zeros((batch.n_envs, batch.n_agents, batch.obs_dim))

    def reset(self, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset every copy and bring every ACI to rest; returns the batch's ``(obs, infos)``."""
        self.obs, infos = self.batch.reset(seed=seed, options=options)
        if self._aci is not None:
            self._aci.reset()
        return self.obs, infos

    def actions(self, learned: np.ndarray) -> np.ndarray:
        """The batch's actions (n_envs, n_agents, k) [m/s, rad/s] for the learners' at the
        latest observations (k = 3, or 6 with ``twist_angular``); updates the ACIs of the
        copies the next step does not reset.

        Args:
            learned: (n_envs, n_learners, k) in [-1, 1] (clipped); (n_envs, k) when there is
                one learner.

        Raises:
            ActionError: a shape other than those, or a NaN.
        """
        n, k = self.batch.n_envs, self._width
        single = (n, k) if len(self.learners) == 1 else None
        a = _checked(learned, (n, len(self.learners), k), single)
        v_d = np.zeros((n, self.batch.n_agents, k))
        v_d[:, self._cols] = scale_actions(a, self.angular)
        if self._aci is not None:
            live = ~self.batch.resetting[self._copy_of]
            slots = (self._copy_of, self._agent_of)
            v_d[slots] += self._aci.act(self.obs[slots], live)
        return v_d

    def step(self, learned: np.ndarray):
        """Step the batch with :meth:`actions`; returns the batch's step tuple."""
        resetting = self.batch.resetting
        out = self.batch.step(self.actions(learned))
        self.obs = out[0]
        if self._aci is not None:
            mode = self.batch.autoreset_mode
            started = (resetting if mode == "next_step" else
                       (out[2] | out[3]) if mode == "same_step" else np.zeros_like(resetting))
            if started.any():
                self._aci.reset(started[self._copy_of])
        return out
