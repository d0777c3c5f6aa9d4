"""Training environments for ``cocarry-train``: what one env copy is, and a shared-policy VecEnv.

* :class:`~training.env_spec.EnvSpec` (re-exported): everything that builds one copy of
  the world (picklable, so it can be sent to a worker process, where MuJoCo is built).
* Domain randomisation is the env's own (:mod:`cocarry_env.task.randomization`, the spec's
  ``randomisation`` passed to :func:`cocarry_env.make`): every training episode draws its
  human pace, object mass, strap slack and motion-capture noise as ``cocarry-bench`` draws
  one seed's, so a policy is trained on the distribution it is scored on.
* :func:`make_single_env`: the single-agent Gymnasium env (one robot learns, the others run
  ACI).
* :class:`TeamStepper` and :class:`SharedPolicyVecEnv`: parameter sharing. Every robot of
  every env copy is one sub-env of a stable-baselines3 ``VecEnv``; one policy acts for all of
  them (the twist action and the observation layout are the same for every robot type).
* :class:`BatchedSharedPolicyVecEnv`: the same slots from one
  :class:`~cocarry_env.envs.batched.BatchedCoCarryEnv` in this process (C++ threads instead of
  worker processes), wherever the compiled loop can batch the scenario (``cocarry-train``
  picks it then).

Why not SuperSuit (``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``, 3.11.0 with
PettingZoo 1.28, Gymnasium 1.4, SB3 2.9): since :class:`~cocarry_env.envs.parallel.CoCarryEnv` pickles
(by reconstruction), SuperSuit builds its copies and SB3 trains on them
(``tests/test_user_api.py``), but its SB3 wrapper reports a truncation (every episode here
ends by truncation: the human's path is over) as a plain ``done`` without
``TimeLimit.truncated``, so SB3 does not bootstrap the value there, and its ``seed()``
(called by every SB3 model built with ``seed=``) raises ``AttributeError``
(``tests/test_train.py``, ``test_supersuit_*``). This module keeps both right, and builds each
env copy inside its own worker process from an :class:`EnvSpec`.

What a learned action means is the env's learner adapter (:mod:`cocarry_env.envs.actions`):
[-1, 1]^3 scaled by ``V_D_LIMIT`` to ``v_d`` [m/s] (^6 with ``omega_d`` in
``action_mode="twist_angular"``, :class:`SharedPolicyVecEnv` only); with ``residual`` the
scaled action is added to the robot's own ACI's (each robot its own, fed its own observation,
as :class:`~training.sb3_policy.SB3Policy` does at scoring time). Observations are the env's
flat vector as float32.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper, VecEnvIndices

from cocarry_env.envs.actions import BatchedLearnerActions, LearnerActions
from cocarry_env.envs.batched import BatchedCoCarryEnv
from cocarry_env.errors import CocarryError, ConfigError
from training.env_spec import EnvSpec

# Which env info entries travel back from a worker: the reward parts and why an episode
# ended. The rest (positions, forces, labels) would only cost pipe bandwidth.
INFO_KEYS: tuple[str, ...] = ("reward_alignment", "reward_force", "reward_smoothness", "termination_reason",
                              "actions_clipped")
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class EnvWorkerError(CocarryError, RuntimeError):
    """An env worker process raised; the message carries its traceback."""


def make_single_env(spec: EnvSpec, learner: str = "moca_0", residual: bool = False) -> gymnasium.Env:
    """The single-agent env of ``spec`` (one learner, the others ACI), randomised per episode
    by the env itself when ``spec.randomisation`` is set.

    Built through the Gymnasium registry (``cocarry/Straps-single-v0`` ...).

    Args:
        spec: the world.
        learner: the learning agent, e.g. ``"moca_0"``.
        residual: add the learned action to the learner's ACI ``v_d``.
    """
    from cocarry_env import SINGLE_AGENT_IDS

    env_id = {scenario: env_id for env_id, scenario in SINGLE_AGENT_IDS.items()}[spec.scenario]
    return gymnasium.make(env_id, learner=learner, residual=residual, team=spec.team,
                          **spec.make_overrides())


class TeamStepper:
    """One env copy driven robot by robot: every robot is one sub-env with the learner's interface.

    ``step`` takes one action per robot in [-1, 1]^3 and returns per-robot arrays; when the
    episode ends (for every robot at once: the env ends all agents together) it stores the
    last observation under ``terminal_observation`` and resets, as SB3's VecEnvs do.

    Args:
        spec: the world.
        residual: add each robot's scaled action to its own ACI's ``v_d``.
    """

    def __init__(self, spec: EnvSpec, residual: bool = False) -> None:
        self.spec = spec
        self.env = spec.make()
        self.team_actions = LearnerActions(self.env, residual=residual)  # every robot learns
        self.agents = list(self.team_actions.learners)
        self.residual = bool(residual)
        self.observation_space = self.team_actions.observation_space
        self.action_space = self.team_actions.action_space

    @property
    def n_agents(self) -> int:
        return len(self.agents)

    def _stack(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.stack([obs[a] for a in self.agents]).astype(np.float32)

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """Start an episode; a seed restarts the env's noise and randomisation sequences.

        Returns:
            Observations (n_agents, obs_dim) float32 and one info dict per robot.
        """
        obs, _ = self.team_actions.reset(seed)
        return self._stack(obs), [{"agent": a} for a in self.agents]

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        """One policy step of every robot.

        Args:
            actions: (n_agents, k) in [-1, 1] (clipped), one row per robot in agent order
                (k = 3, or 6 with ``action_mode="twist_angular"``).

        Returns:
            Observations (n_agents, obs_dim) float32 (the next episode's first ones after an
            end), rewards (n_agents,), dones (n_agents,) and one info per robot
            (``TimeLimit.truncated``, ``terminal_observation`` at an end).
        """
        width = self.action_space.shape[0]
        obs, rewards, terms, truncs, infos = self.team_actions.step(
            np.asarray(actions, dtype=float).reshape(self.n_agents, width))
        terminated = any(terms.values())
        truncated = (not terminated) and any(truncs.values())
        done = terminated or truncated
        out_infos = []
        for agent in self.agents:
            info = {k: infos[agent][k] for k in INFO_KEYS if k in infos[agent]}
            info["agent"] = agent
            info["TimeLimit.truncated"] = truncated
            out_infos.append(info)
        rew = np.array([rewards[a] for a in self.agents], dtype=np.float32)
        stacked = self._stack(obs)
        if done:
            for i, info in enumerate(out_infos):
                info["terminal_observation"] = stacked[i]
            stacked, _ = self.reset()
        return stacked, rew, np.full(self.n_agents, done), out_infos

    def close(self) -> None:
        self.env.close()


def _dispatch(stepper: TeamStepper, cmd: str, data: Any) -> Any:
    if cmd == "step":
        return stepper.step(data)
    if cmd == "reset":
        return stepper.reset(data)
    if cmd == "spaces":
        return stepper.n_agents, stepper.observation_space, stepper.action_space
    if cmd == "getattr":
        return getattr(stepper, data)
    raise ConfigError(f"unknown worker command {cmd!r}")


def _worker_main(remote, parent_remote, fn_wrapper: CloudpickleWrapper) -> None:
    # Ctrl-C goes to the whole process group: let the trainer handle it (save, then close us).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent_remote.close()
    try:
        stepper = fn_wrapper.var()
    except Exception:  # report the build failure instead of dying silently
        remote.send((False, traceback.format_exc()))
        remote.close()
        return
    remote.send((True, None))
    while True:
        try:
            cmd, data = remote.recv()
        except EOFError:  # the parent went away
            break
        if cmd == "close":
            stepper.close()
            remote.close()
            break
        try:
            remote.send((True, _dispatch(stepper, cmd, data)))
        except Exception:  # a failing step must reach the trainer with its traceback
            remote.send((False, traceback.format_exc()))


class _LocalWorker:
    """An env copy in this process (one copy: no pipe, no second interpreter)."""

    def __init__(self, fn: Callable[[], TeamStepper]) -> None:
        self.stepper = fn()
        self._result: Any = None

    def send(self, cmd: str, data: Any = None) -> None:
        if cmd == "close":
            self.stepper.close()
            return
        self._result = _dispatch(self.stepper, cmd, data)

    def recv(self) -> Any:
        return self._result


class _ProcessWorker:
    """An env copy in its own process, driven over a pipe."""

    def __init__(self, fn: Callable[[], TeamStepper], context) -> None:
        self.remote, child = context.Pipe()
        self.process = context.Process(target=_worker_main, args=(child, self.remote,
                                                                  CloudpickleWrapper(fn)),
                                       daemon=True)
        self.process.start()
        child.close()

    def send(self, cmd: str, data: Any = None) -> None:
        self.remote.send((cmd, data))

    def recv(self) -> Any:
        try:
            ok, payload = self.remote.recv()
        except EOFError as exc:
            raise EnvWorkerError(f"env worker (pid {self.process.pid}) died") from exc
        if not ok:
            raise EnvWorkerError(f"env worker (pid {self.process.pid}) failed:\n{payload}")
        return payload


class TorchThreadsWarning(UserWarning):
    """PyTorch's threads and the env's compete for the cores (see :func:`warn_if_torch_competes`)."""


def warn_if_torch_competes(env_threads: int) -> bool:
    """Warn when PyTorch, already imported (stable-baselines3 imports it), runs so many threads
    that with the env's own they oversubscribe the cores.

    PyTorch's default is one thread per core. Beside an env that steps on its own threads or
    worker processes, each PPO update then fights the env for the cores: issue 26 measured
    2,048 PPO steps on :class:`BatchedSharedPolicyVecEnv` on a 2-core machine in 86.9 s with
    the default against 15.8 s after ``torch.set_num_threads(1)`` (``cocarry-train``'s
    default, ``--torch-threads``).

    Args:
        env_threads: the threads or worker processes stepping the env copies.

    Returns:
        Whether it warned.
    """
    torch = sys.modules.get("torch")
    if torch is None:
        return False
    cores, threads = os.cpu_count() or 1, torch.get_num_threads()
    if threads <= 1 or threads + env_threads <= cores:
        return False
    warnings.warn(f"PyTorch runs {threads} threads beside the env's {env_threads} on {cores} cores: "
                  "they compete and training slows several times over; call "
                  "torch.set_num_threads(1) before training (what cocarry-train does)",
                  TorchThreadsWarning, stacklevel=3)
    return True


class SharedPolicyVecEnv(VecEnv):
    """A stable-baselines3 VecEnv whose sub-envs are the robots of several env copies.

    Sub-env ``k * n_agents + i`` is robot ``i`` of copy ``k``. One copy runs in this process;
    several run one per worker process (``spawn``: MuJoCo and Pinocchio are built in the
    worker, never forked), stepping in parallel. Episodes reset automatically.

    Args:
        stepper_fns: one picklable factory per env copy, each returning a
            :class:`TeamStepper` (e.g. ``functools.partial(TeamStepper, spec, residual)``).
        use_subprocesses: run every copy in its own process; default: when there are several.
        start_method: multiprocessing start method for the workers.
    """

    def __init__(self, stepper_fns: Sequence[Callable[[], TeamStepper]], *,
                 use_subprocesses: bool | None = None, start_method: str = "spawn") -> None:
        if not stepper_fns:
            raise ConfigError("SharedPolicyVecEnv needs at least one env copy")
        if use_subprocesses is None:
            use_subprocesses = len(stepper_fns) > 1
        self._workers: list[_LocalWorker | _ProcessWorker] = []
        self.closed = False
        try:
            if use_subprocesses:
                # One BLAS/OpenMP thread per worker: the workers already fill the cores.
                for var in _THREAD_VARS:
                    os.environ.setdefault(var, "1")
                context = multiprocessing.get_context(start_method)
                warn_if_torch_competes(len(stepper_fns))
                self._workers = [_ProcessWorker(fn, context) for fn in stepper_fns]
                for worker in self._workers:  # the envs build in parallel; raise if one failed
                    worker.recv()
            else:
                self._workers = [_LocalWorker(fn) for fn in stepper_fns]
            answers = self._call_all("spaces")
        except BaseException:
            self.close()
            raise
        n_agents = {a[0] for a in answers}
        if len(n_agents) != 1:
            raise ConfigError(f"every env copy must have the same team size, got {sorted(n_agents)}")
        self.n_agents = n_agents.pop()
        self.n_copies = len(self._workers)
        self._waiting = False
        super().__init__(self.n_copies * self.n_agents, answers[0][1], answers[0][2])

    def _call_all(self, cmd: str, data: Sequence[Any] | None = None) -> list[Any]:
        for k, worker in enumerate(self._workers):
            worker.send(cmd, None if data is None else data[k])
        return [worker.recv() for worker in self._workers]

    def reset(self) -> np.ndarray:
        seeds = [self._seeds[k * self.n_agents] for k in range(self.n_copies)]
        results = self._call_all("reset", seeds)
        self._reset_seeds()
        self._reset_options()  # no SB3 reset options: the envs draw their own randomisation
        self.reset_infos = [info for _, infos in results for info in infos]
        return np.concatenate([obs for obs, _ in results])

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions).reshape(self.n_copies, self.n_agents, -1)
        for worker, a in zip(self._workers, actions, strict=True):
            worker.send("step", a)
        self._waiting = True

    def step_wait(self):
        results = [worker.recv() for worker in self._workers]
        self._waiting = False
        obs, rews, dones, infos = zip(*results, strict=True)
        return (np.concatenate(obs), np.concatenate(rews), np.concatenate(dones),
                [info for block in infos for info in block])

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if getattr(self, "_waiting", False):
            for worker in self._workers:
                try:
                    worker.recv()
                except EnvWorkerError:
                    pass
        for worker in self._workers:
            try:
                worker.send("close")
            except (BrokenPipeError, OSError):
                pass
        for worker in self._workers:
            if isinstance(worker, _ProcessWorker):
                worker.process.join(timeout=10)
                if worker.process.is_alive():
                    worker.process.terminate()

    # --------------------------------------------------------------- attribute access
    def _copies(self, indices: VecEnvIndices) -> list[int]:
        return [i // self.n_agents for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "render_mode":  # asked by VecEnv.__init__ before the workers answer
            return [None for _ in self._get_indices(indices)]
        values = {}
        for k in sorted(set(self._copies(indices))):
            self._workers[k].send("getattr", attr_name)
            values[k] = self._workers[k].recv()
        return [values[k] for k in self._copies(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"SharedPolicyVecEnv does not set attributes on its envs ({attr_name!r})")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        raise AttributeError(f"SharedPolicyVecEnv does not call methods on its envs ({method_name!r})")

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


class BatchedSharedPolicyVecEnv(VecEnv):
    """A stable-baselines3 VecEnv whose sub-envs are the robots of a
    :class:`~cocarry_env.envs.batched.BatchedCoCarryEnv`'s copies: the job of
    :class:`SharedPolicyVecEnv` in one process, the copies stepped by the compiled loop's
    C++ threads instead of worker processes.

    Sub-env ``k * n_agents + i`` is robot ``i`` of copy ``k``; with ``residual`` every robot's
    ACI is the compiled one (:class:`~cocarry_env.loop.builtin_policies.BuiltinPolicies`).
    Actions, observations, rewards, ``TimeLimit.truncated``, ``terminal_observation`` and the
    :data:`INFO_KEYS` entries are those :class:`TeamStepper` gives (the same episodes, copy by copy). Needs
    the compiled loop; otherwise use :class:`SharedPolicyVecEnv`.

    Args:
        spec: the world.
        n_envs: env copies.
        residual: add each robot's scaled action to its own ACI's ``v_d``.
        num_threads: C++ threads stepping the copies (default: one per core, at most n_envs).
    """

    def __init__(self, spec: EnvSpec, n_envs: int, *, residual: bool = False,
                 num_threads: int | None = None) -> None:
        self.env_spec = spec  # not "spec": SB3's VecMonitor reads venv.spec.id
        self.batch = batch = BatchedCoCarryEnv(spec.scenario, n_envs, num_threads=num_threads, team=spec.team,
                                               autoreset_mode="same_step", **spec.make_overrides())
        self.n_copies, self.n_agents = batch.n_envs, batch.n_agents
        warn_if_torch_competes(batch.num_threads)
        self.residual = bool(residual)
        # Every robot learns; with residual each one's compiled ACI is added to its action.
        self.team_actions = BatchedLearnerActions(batch, residual=residual)
        self._actions = np.zeros((self.n_copies, self.n_agents, self.team_actions.action_space.shape[0]))
        self.closed = False
        super().__init__(self.n_copies * self.n_agents, self.team_actions.observation_space,
                         self.team_actions.action_space)

    def _flat(self, obs: np.ndarray) -> np.ndarray:
        return obs.reshape(self.num_envs, -1).astype(np.float32)

    def reset(self) -> np.ndarray:
        seeds = [self._seeds[k * self.n_agents] for k in range(self.n_copies)]
        obs, _ = self.team_actions.reset(seed=seeds)
        self._reset_seeds()
        self._reset_options()  # no SB3 reset options: the envs draw their own randomisation
        self.reset_infos = [{"agent": a} for _ in range(self.n_copies) for a in self.batch.agents]
        return self._flat(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=float).reshape(self._actions.shape)  # 3 or 6 wide

    def step_wait(self):
        obs, rewards, terms, truncs, extra = self.team_actions.step(self._actions)
        done = terms | truncs
        infos = []
        for k in range(self.n_copies):
            for i, agent in enumerate(self.batch.agents):
                info = {key: float(value[k, i]) for key, value in extra["reward_parts"].items()}
                info["termination_reason"] = extra["termination_reason"][k]
                info["actions_clipped"] = int(extra["actions_clipped"][k, i])
                info["agent"] = agent
                info["TimeLimit.truncated"] = bool(truncs[k])
                if done[k]:
                    info["terminal_observation"] = extra["final_obs"][k, i].astype(np.float32)
                infos.append(info)
        return (self._flat(obs), rewards.reshape(-1).astype(np.float32), np.repeat(done, self.n_agents),
                infos)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.batch.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "render_mode":
            return [None for _ in self._get_indices(indices)]
        return [getattr(self.batch, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"BatchedSharedPolicyVecEnv does not set attributes on its envs ({attr_name!r})")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        raise AttributeError(f"BatchedSharedPolicyVecEnv does not call methods on its envs ({method_name!r})")

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


__all__ = [
    "BatchedSharedPolicyVecEnv",
    "EnvSpec",
    "EnvWorkerError",
    "INFO_KEYS",
    "SharedPolicyVecEnv",
    "TeamStepper",
    "make_single_env",
]
