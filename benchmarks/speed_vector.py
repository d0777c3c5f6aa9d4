"""The batched env's part of ``cocarry-bench speed`` (issue 17): ratios measured in one run.

* Ticks per second per core of :class:`~cocarry_env.envs.batched.BatchedCoCarryEnv` (MOCA + Kairos,
  ACI on every robot through the compiled :class:`~cocarry_env.loop.builtin_policies.BuiltinPolicies`)
  at ``policy_hz`` 100 and 1000, with 1 and 2 threads, and the tick (wall time per physics
  tick per thread) as a multiple of a raw ``mj_step`` of the same model: the stepping is cut in
  :data:`PIECES` pieces, each after a burst of raw steps, and the ratio is the median of the
  pieces' (ratios between two runs, e.g. 2 threads over 1, are taken on these).
* The same for the single env (:class:`~cocarry_env.envs.parallel.CoCarryEnv` with the Python ACI), in
  the same repeat.
* What the two cores give without threads, in the same repeat (:class:`ProcessPair`): two
  processes stepping half the copies each, over one alone. On a VM whose second core is shared
  with other tenants this is the ceiling the 2-over-1-thread figure is read against.
* PPO robot steps per second with the shared residual policy on the batched VecEnv
  (:class:`~training.vec_env.BatchedSharedPolicyVecEnv`) and on the worker-process one
  (:class:`~training.vec_env.SharedPolicyVecEnv`), same copies, same settings.
* Memory per copy: the RSS growth of building and running ``n`` copies, over ``n``, in a fresh
  process.
* The cost of infos (issue 25): the batched step of 8 straps copies with infos as arrays and
  as per-agent dicts, over the same step without infos.

Targets (issue 17): a batched tick <= 1.5x a raw mj_step per core; at policy 1 kHz within
1.3x of the 100 Hz tick; 2 threads >= 1.85x one; PPO >= 5,000 robot steps/s on 2 cores;
<= 20 MB per copy; infos (the array form) <= 1.1x the step without (issue 25).
"""

from __future__ import annotations

import importlib.util
import multiprocessing as mp
import os
import statistics
import time

import numpy as np

TEAM = "moca,kairos"


# The measured stepping is cut into this many pieces, each after a burst of raw mj_steps: the
# shared machine's speed drifts by 10-30 % between seconds, so each ratio's two sides are
# measured next to each other and the ratio is the median of the pieces'.
PIECES = 5


class RawStep:
    """A raw ``mj_step`` of an env's model from its (settled) state, on an MjData of its own."""

    def __init__(self, env) -> None:
        import mujoco

        self._mujoco = mujoco
        self._m, self._d = env.model, mujoco.MjData(env.model)
        self._state = _state(env)

    def us(self, n: int = 600) -> float:
        """The wall time of one raw step [us], over ``n`` from the state."""
        mujoco = self._mujoco
        mujoco.mj_setState(self._m, self._d, self._state, mujoco.mjtState.mjSTATE_INTEGRATION)
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(self._m, self._d)
        return (time.perf_counter() - t0) / n * 1e6


def _pieces(steps: int) -> list[int]:
    """``steps`` cut into at most PIECES near-equal pieces."""
    k = max(1, min(PIECES, steps))
    return [steps // k + (1 if j < steps % k else 0) for j in range(k)]


def _state(env) -> np.ndarray:
    import mujoco

    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.zeros(mujoco.mj_stateSize(env.model, spec))
    mujoco.mj_getState(env.model, env.data, state, spec)
    return state


def _aci_batch(scenario: str, n_envs: int, threads: int, policy_hz: float, team: str = TEAM, **overrides):
    """A reset batched env and the compiled default policy (aci; aci_rot with twist_angular)
    of every robot of every copy."""
    from cocarry_env.envs.agents import default_policy
    from cocarry_env.envs.batched import BatchedCoCarryEnv
    from cocarry_env.loop.builtin_policies import BuiltinPolicies

    batch = BatchedCoCarryEnv(scenario, n_envs, num_threads=threads, team=team, policy_hz=policy_hz,
                              **overrides)
    obs, _ = batch.reset(seed=0)
    aci = BuiltinPolicies.from_policies([default_policy(batch.envs[0], a) for a in batch.agents] * n_envs)
    return batch, aci, obs


def _step_with_aci(batch, aci, obs: np.ndarray, steps: int) -> tuple[float, np.ndarray]:
    """``steps`` policy steps of ``batch`` with ``aci`` acting on every robot; the wall time
    [s] and the last observations."""
    rows = batch.n_envs * batch.n_agents
    shape = (batch.n_envs, batch.n_agents, aci.width)
    every_row = np.ones(rows, dtype=bool)
    t0 = time.perf_counter()
    for _ in range(steps):
        acting = every_row
        ended = batch.resetting
        if ended.any():  # the copies the step resets: their policies start afresh, their actions unused
            resetting = np.repeat(ended, batch.n_agents)
            aci.reset(resetting)
            acting = ~resetting
        v_d = aci.act(obs.reshape(rows, -1), acting).reshape(shape)
        obs, *_ = batch.step(v_d)
    return time.perf_counter() - t0, obs


def batched_ticks(scenario: str, n_envs: int, threads: int, policy_hz: float, seconds: float,
                  team: str = TEAM, **overrides) -> dict:
    """Ticks/s per thread of the batched env with the compiled ACI on every robot, and the
    tick over a raw ``mj_step`` of the same (settled) model, measured in :data:`PIECES` pieces
    each after a burst of raw steps (the median of the pieces' ratios; ``overrides``:
    :func:`cocarry_env.make`'s, e.g. sensing faults)."""
    batch, aci, obs = _aci_batch(scenario, n_envs, threads, policy_hz, team, **overrides)
    raw_step = RawStep(batch.envs[0])
    steps = int(round(seconds * policy_hz))
    # The C++ share: the runner's threaded calls (ticks, sensing and, with the compiled
    # bookkeeping, the whole step in one call).
    in_cpp = {"t": 0.0}
    runner = batch._runner
    for name in ("run", "sense", "step"):
        setattr(runner, name, _timed(in_cpp, getattr(runner, name)))
    wall, raws, ratios, cpp_ratios = 0.0, [], [], []
    for piece in _pieces(steps):
        raws.append(raw_step.us())
        cpp_before = in_cpp["t"]
        spent, obs = _step_with_aci(batch, aci, obs, piece)
        wall += spent
        ticks = piece * n_envs * batch.config.substeps
        ratios.append(spent / ticks * 1e6 * threads / raws[-1])
        cpp_ratios.append((in_cpp["t"] - cpp_before) / ticks * 1e6 * threads / raws[-1])
    ticks = steps * n_envs * batch.config.substeps
    tick_us = wall / ticks * 1e6 * threads  # per core
    batch.close()
    cpp_us = in_cpp["t"] / ticks * 1e6 * threads
    return {"ticks_per_s_per_core": 1e6 / tick_us, "tick_us_per_core": tick_us,
            "raw_mj_step_us": statistics.median(raws), "tick_over_mj_step": statistics.median(ratios),
            "policy_steps_per_s": steps * n_envs / wall,
            "cpp_tick_us_per_core": cpp_us, "cpp_tick_over_mj_step": statistics.median(cpp_ratios),
            "python_share": 1.0 - in_cpp["t"] / wall,
            "bookkeeping": batch.bookkeeping}


def _ticks_worker(conn, scenario: str, n_envs: int) -> None:
    """A process holding one 1-thread batch: each message, a wall time [s], steps it for that
    long and answers the tick [us]; None ends it."""
    batch, aci, obs = _aci_batch(scenario, n_envs, 1, 100.0)
    _, obs = _step_with_aci(batch, aci, obs, 20)  # warm
    conn.send("ready")
    while (window := conn.recv()) is not None:
        wall = steps = 0
        while wall < window:  # a fixed wall time, not a fixed step count: two runs overlap whole
            spent, obs = _step_with_aci(batch, aci, obs, 10)
            wall, steps = wall + spent, steps + 10
        conn.send(wall / (steps * n_envs * batch.config.substeps) * 1e6)
    batch.close()


class ProcessPair:
    """What the machine's two cores give without threads: two processes, each stepping half the
    copies on one thread, measured alone and both at once (:meth:`scaling`). The reference the
    threaded batch's 2-over-1 figure is read against on a machine whose second core may be
    shared with other tenants. Use it as a context manager (its processes end on exit)."""

    def __init__(self, scenario: str, n_envs: int, window: float) -> None:
        ctx = mp.get_context("spawn")
        self.window = float(window)
        self._conns, self._procs = [], []
        for _ in range(2):
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_ticks_worker, args=(child, scenario, max(1, n_envs // 2)), daemon=True)
            proc.start()
            self._conns.append(parent)
            self._procs.append(proc)
        for conn in self._conns:
            conn.recv()

    def scaling(self) -> float:
        """Two processes' ticks per second over one's, measured now: one alone, then both, each
        for the same wall time ``window``."""
        self._conns[0].send(self.window)
        alone = self._conns[0].recv()
        for conn in self._conns:
            conn.send(self.window)
        both = [conn.recv() for conn in self._conns]
        return sum(alone / tick for tick in both)  # the two rates over the one

    def close(self) -> None:
        for conn in self._conns:
            conn.send(None)
        for proc in self._procs:
            proc.join()

    def __enter__(self) -> ProcessPair:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _timed(acc: dict[str, float], fn):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            acc["t"] += time.perf_counter() - t0

    return wrapper


def infos_cost(scenario: str, n_envs: int, threads: int, steps: int) -> dict:
    """Wall time of a batched step with infos, as arrays and as dicts, over one without: three
    batches (zero actions) stepped in turn, one step each, so the machine's load drifts alike
    for all three."""
    from cocarry_env.envs.batched import BatchedCoCarryEnv

    forms = (False, "arrays", True)
    batches = [BatchedCoCarryEnv(scenario, n_envs, num_threads=threads, team=TEAM, infos=f) for f in forms]
    a = np.zeros((n_envs, batches[0].n_agents, 3))
    spent = [0.0] * len(forms)
    for b in batches:
        b.reset(seed=0)
        for _ in range(5):
            b.step(a)
    for _ in range(steps):
        for k, b in enumerate(batches):
            t0 = time.perf_counter()
            b.step(a)
            spent[k] += time.perf_counter() - t0
    for b in batches:
        b.close()
    return {"arrays_over_none": spent[1] / spent[0], "dicts_over_none": spent[2] / spent[0],
            "none_copy_steps_per_s": n_envs * steps / spent[0]}


def single_ticks(scenario: str, policy_hz: float, seconds: float, team: str = TEAM, **overrides) -> dict:
    """The same for one :class:`CoCarryEnv` with the Python ACI (``env.step`` per step): the
    tick with the policy, and the env's own (``env.step`` alone, ``env_tick_*``)."""
    from cocarry_env.envs.agents import resolve_policies
    from cocarry_env.envs.registry import make

    env = make(scenario, team=team, policy_hz=policy_hz, **overrides)
    obs, _ = env.reset(seed=0)
    policies = resolve_policies(env, None)
    raw_step = RawStep(env)
    steps = int(round(seconds * policy_hz))
    wall = in_step = 0.0
    raws, ratios, env_ratios = [], [], []
    for piece in _pieces(steps):
        raws.append(raw_step.us())
        piece_in_step = 0.0
        t0 = time.perf_counter()
        for _ in range(piece):
            if not env.agents:
                obs, _ = env.reset()
            actions = {a: policies[a].act(obs[a]) for a in env.agents}
            t1 = time.perf_counter()
            obs, *_ = env.step(actions)
            piece_in_step += time.perf_counter() - t1
        spent = time.perf_counter() - t0
        wall, in_step = wall + spent, in_step + piece_in_step
        ticks = piece * env.config.substeps
        ratios.append(spent / ticks * 1e6 / raws[-1])
        env_ratios.append(piece_in_step / ticks * 1e6 / raws[-1])
    tick_us = wall / (steps * env.config.substeps) * 1e6
    return {"ticks_per_s_per_core": 1e6 / tick_us, "tick_us_per_core": tick_us,
            "raw_mj_step_us": statistics.median(raws), "tick_over_mj_step": statistics.median(ratios),
            "env_tick_over_mj_step": statistics.median(env_ratios), "bookkeeping": env.bookkeeping}


def ppo_rate(kind: str, n_envs: int, threads: int, timesteps: int) -> float:
    """Robot steps per second of PPO (shared residual policy, the tiny path, 100 Hz) on the
    batched VecEnv (``kind="batched"``) or the worker-process one (``"processes"``)."""
    import functools

    import stable_baselines3 as sb3
    import torch

    from cocarry_env import scenarios as paths
    from training.vec_env import BatchedSharedPolicyVecEnv, EnvSpec, SharedPolicyVecEnv, TeamStepper

    torch.set_num_threads(1)
    spec = EnvSpec(scenario="straps", overrides=paths.smoke_overrides())
    if kind == "batched":
        venv = BatchedSharedPolicyVecEnv(spec, n_envs, residual=True, num_threads=threads)
    else:
        venv = SharedPolicyVecEnv([functools.partial(TeamStepper, spec, True)] * n_envs)
    n_steps = 256
    model = sb3.PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=256, n_epochs=2, seed=0, device="cpu",
                    policy_kwargs={"net_arch": [64, 64]})
    model.learn(venv.num_envs * n_steps)  # warm-up: one rollout and update
    t0 = time.perf_counter()
    model.learn(timesteps, reset_num_timesteps=False)
    rate = timesteps / (time.perf_counter() - t0)
    venv.close()
    return rate


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _memory_probe(scenario: str, n_envs: int, conn) -> None:
    import cocarry_env.envs.batched  # noqa: F401  the libraries first: the figure is the copies'

    one = cocarry_env.envs.batched.BatchedCoCarryEnv(scenario, 1, num_threads=1, team=TEAM)
    one.reset(seed=0)
    before = _rss_mb()
    batch = cocarry_env.envs.batched.BatchedCoCarryEnv(scenario, n_envs, num_threads=1, team=TEAM)
    batch.reset(seed=0)
    a = np.zeros((n_envs, batch.n_agents, 3))
    for _ in range(100):
        batch.step(a)
    conn.send((_rss_mb() - before) / n_envs)


def memory_per_copy(scenario: str, n_envs: int = 8) -> float:
    """RSS growth per copy [MB] of building, resetting and stepping ``n_envs`` copies (after
    one copy was built, so the libraries and the compiled scene's caches are counted out)."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_memory_probe, args=(scenario, n_envs, child))
    proc.start()
    result = parent.recv()
    proc.join()
    return result


def measure(repeats: int = 3, seconds: float = 5.0, n_envs: int = 4, ppo_timesteps: int = 8192,
            ppo_copies: int = 2) -> dict:
    """Every figure, ``repeats`` times interleaved (median, min, max); ratios within a repeat."""
    runs: dict[str, list[dict]] = {}
    processes: list[float] = []
    # About as long as a 2-thread run of the same copies (4 copies, 20 s simulated: ~1 s).
    with ProcessPair("straps", n_envs, window=max(0.2, seconds / 20)) as pair:
        for _ in range(repeats):
            processes.append(pair.scaling())
            for hz in (100.0, 1000.0):
                secs = seconds if hz == 100.0 else seconds / 5
                runs.setdefault(f"single_{hz:g}hz", []).append(single_ticks("straps", hz, secs))
                for threads in (1, 2):
                    runs.setdefault(f"batched_{hz:g}hz_{threads}t", []).append(
                        batched_ticks("straps", n_envs, threads, hz, secs))
            runs.setdefault("infos_8_copies_1t", []).append(infos_cost("straps", 8, 1, int(seconds * 20)))
    out: dict = {"n_envs": n_envs, "seconds_simulated_per_copy": seconds, "runs": {}}
    for key, values in runs.items():
        out["runs"][key] = {k: _stats([v[k] for v in values]) for k, x in values[0].items()
                            if isinstance(x, float)}
    b1, b2, b1k = (runs[k] for k in ("batched_100hz_1t", "batched_100hz_2t", "batched_1000hz_1t"))
    # Each run's tick over its own raw steps: the machine's drift between the runs cancels.
    out["threads_2_over_1"] = _stats([2 * one["tick_over_mj_step"] / two["tick_over_mj_step"]
                                      for one, two in zip(b1, b2, strict=True)])
    out["processes_2_over_1"] = _stats(processes)
    out["threads_2_over_1_cpp_part"] = _stats([2 * one["cpp_tick_over_mj_step"] / two["cpp_tick_over_mj_step"]
                                               for one, two in zip(b1, b2, strict=True)])
    out["policy_1khz_over_100hz_tick"] = _stats([k["tick_over_mj_step"] / h["tick_over_mj_step"]
                                                 for h, k in zip(b1, b1k, strict=True)])
    out["batched_over_single_tick"] = _stats([s["tick_over_mj_step"] / b["tick_over_mj_step"]
                                              for s, b in zip(runs["single_100hz"], b1, strict=True)])
    ppo = {"batched": [], "processes": []}
    if importlib.util.find_spec("stable_baselines3") is not None:  # the rl extra
        for _ in range(max(1, repeats // 2)):
            for kind in ppo:
                ppo[kind].append(ppo_rate(kind, ppo_copies, 2, ppo_timesteps))
        out["ppo_robot_steps_per_s"] = {k: _stats(v) for k, v in ppo.items()}
        out["ppo_copies"] = ppo_copies
    else:  # said, not a NaN that reads like a failed measurement
        out["ppo_robot_steps_per_s"] = None
    out["memory_per_copy_mb"] = memory_per_copy("straps")
    infos = out["runs"].pop("infos_8_copies_1t")
    out["infos_over_none"] = {"arrays": infos["arrays_over_none"], "dicts": infos["dicts_over_none"]}
    tick = out["runs"]["batched_100hz_1t"]["tick_over_mj_step"]["median"]
    mem = out["memory_per_copy_mb"]
    out["targets"] = {
        "batched_tick_le_1.5x_mj_step": {"value": tick, "met": tick <= 1.5},
        "policy_1khz_within_1.3x": {"value": out["policy_1khz_over_100hz_tick"]["median"],
                                    "met": out["policy_1khz_over_100hz_tick"]["median"] <= 1.3},
        "two_threads_ge_1.85x": {"value": out["threads_2_over_1"]["median"],
                                 "met": out["threads_2_over_1"]["median"] >= 1.85},
        "ppo_ge_5000_robot_steps_per_s": _ppo_target(out["ppo_robot_steps_per_s"]),
        "memory_le_20mb_per_copy": {"value": mem, "met": mem <= 20},
        "infos_arrays_le_1.1x": {"value": infos["arrays_over_none"]["median"],
                                 "met": infos["arrays_over_none"]["median"] <= 1.1},
    }
    return out


PPO_NOT_MEASURED = "not measured: PPO needs the rl extra (pip install -e '.[rl]')"


def _ppo_target(ppo: dict | None) -> dict:
    if ppo is None:
        return {"value": None, "met": None, "why": PPO_NOT_MEASURED}
    value = ppo["batched"]["median"]
    return {"value": value, "met": value >= 5000}


def _stats(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "n": len(values)}


def print_report(out: dict) -> None:
    print(f"\n== batched env (straps, moca + kairos, ACI; {out['n_envs']} copies) ==")
    for key, r in out["runs"].items():
        cpp = (f", C++ part {r['cpp_tick_over_mj_step']['median']:4.2f}x, Python "
               f"{100 * r['python_share']['median']:.0f}% of the wall time") if "python_share" in r else ""
        print(f"{key:20s} {r['ticks_per_s_per_core']['median']:9.0f} ticks/s per core, tick "
              f"{r['tick_over_mj_step']['median']:5.2f}x raw mj_step "
              f"({r['raw_mj_step_us']['median']:.1f} us){cpp}")
    print(f"2 threads / 1 thread          {out['threads_2_over_1']['median']:.2f}x "
          f"(the C++ part alone {out['threads_2_over_1_cpp_part']['median']:.2f}x; two processes of "
          f"half the copies over one: {out['processes_2_over_1']['median']:.2f}x)")
    print(f"policy 1 kHz / 100 Hz tick    {out['policy_1khz_over_100hz_tick']['median']:.2f}x")
    print(f"single tick / batched tick    {out['batched_over_single_tick']['median']:.2f}x")
    if out["ppo_robot_steps_per_s"] is None:
        print(f"PPO, shared residual          {PPO_NOT_MEASURED}")
    else:
        for kind, r in out["ppo_robot_steps_per_s"].items():
            print(f"PPO, shared residual, {kind:9s} {r['median']:7.0f} robot steps/s "
                  f"({out['ppo_copies']} copies of 2 robots)")
    print(f"memory per copy               {out['memory_per_copy_mb']:.1f} MB")
    print(f"infos / none (8 copies)       arrays {out['infos_over_none']['arrays']['median']:.2f}x, "
          f"dicts {out['infos_over_none']['dicts']['median']:.2f}x")
    print("targets:")
    for k, v in out["targets"].items():
        if v["met"] is None:
            print(f"  {k:32s} {v['why']}")
        else:
            print(f"  {k:32s} {v['value']:9.2f}  {'met' if v['met'] else 'NOT met'}")
