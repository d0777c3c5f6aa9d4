"""``cocarry-bench speed``: how fast the full stack runs, as ratios measured in one run.

Prints a table and writes JSON with: raw ``mj_step`` on the same compiled scene; the full env
(both scenarios, MOCA + Kairos, ACI on every robot) at ``policy_hz`` 100 and 1000 as
real-time factor and policy steps per second; the cost per physics tick split into physics,
each whole-body controller, ACI, the step's compiled bookkeeping and the rest; the ratio of a
full tick to a raw ``mj_step``; ``reset()`` time (first, which settles the scene, and
repeated, which restores the settled state); steps per second with 1 and 2 worker processes;
peak memory per env. Each figure is the median over ``--repeats`` runs, with min and max.
The batched env's figures (issue 17: ticks per core, 1 vs 2 threads, policy 100 Hz vs 1 kHz,
PPO robot steps per second, memory per copy) come from :mod:`benchmarks.speed_vector`.

Targets (issue 7): full two-robot stack at 1 kHz >= 20x real time on one core, i.e. a tick
<= 4x a raw ``mj_step``; ``reset()`` <= 20 ms; 2 workers >= 1.8x the steps/s of 1; <= 150 MB
per env. "1 kHz physics and control" is read as the physics and both whole-body controllers
at 1 kHz with the ACI policy at its default 100 Hz (as on the paper's robots); the same
figures with the policy (``env.step``) at 1 kHz too are reported beside them. The JSON says,
for each, the measured figure and whether it was met. The env's compiled inner loop is
compared with its Python loop in the same run.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import resource
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

from benchmarks import options, speed_scenarios, speed_vector
from cocarry_env.storage import atomic_write_text

SCENARIOS = ("straps", "closet")
TEAM = "moca,kairos"


def _stats(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "n": len(values)}


def _timed(store: dict[str, float], key: str, fn: Callable) -> Callable:
    """Wrap ``fn`` so its wall time accumulates into ``store[key]``."""
    clock = time.perf_counter

    def wrapper(*args, **kwargs):
        t0 = clock()
        try:
            return fn(*args, **kwargs)
        finally:
            store[key] += clock() - t0

    return wrapper


def raw_step_us(scenario: str, n: int = 5000) -> float:
    """Microseconds per bare ``mj_step`` of the settled scene (no control, same model;
    :class:`benchmarks.speed_vector.RawStep`)."""
    from cocarry_env.envs.registry import make

    env = make(scenario, team=TEAM)
    env.reset(seed=0)
    return speed_vector.RawStep(env).us(n)


def run_env(scenario: str, policy_hz: float, seconds: float, backend: str = "auto") -> dict[str, float]:
    """Real-time factor and policy steps/s of the env with ACI on every robot."""
    from cocarry_env.envs.agents import resolve_policies
    from cocarry_env.envs.registry import make

    env = make(scenario, team=TEAM, policy_hz=policy_hz, backend=backend)
    obs, _ = env.reset(seed=0)
    policies = resolve_policies(env, None)
    steps = int(round(seconds * policy_hz))
    t0 = time.perf_counter()
    done = 0
    while done < steps:
        if not env.agents:
            obs, _ = env.reset(seed=done)
        obs, *_ = env.step({a: policies[a].act(obs[a]) for a in env.agents})
        done += 1
    wall = time.perf_counter() - t0
    return {"rtf": done / policy_hz / wall, "steps_per_s": done / wall}


def tick_breakdown(scenario: str, seconds: float = 2.0, policy_hz: float = 100.0,
                   bookkeeping: str = "auto") -> dict[str, float]:
    """Microseconds per physics tick spent in each part of the stack.

    Compiled loop: physics, each whole-body controller (with its Pinocchio pass), the human's
    targets and the loop's own per-tick work are timed inside the C++ loop, and with the
    compiled bookkeeping (the default) the step's ``bookkeeping`` too (motion capture, wrist
    sensor, observation, safety, reward, the infos' arrays); the ACI and the rest of ``step``
    (action checks, the Python step with the infos' contacts and dicts) in Python. With the
    Python bookkeeping (``bookkeeping="python"``) its parts are timed in Python instead: motion
    capture, observation (sensing, Pinocchio state for the observation, wrist sensor model,
    admittance), rewards with infos. Per policy step costs are spread over its physics ticks.
    """
    from cocarry_env.envs.agents import resolve_policies
    from cocarry_env.envs.registry import make

    env = make(scenario, team=TEAM, policy_hz=policy_hz, bookkeeping=bookkeeping)
    obs, _ = env.reset(seed=0)
    policies = resolve_policies(env, None)
    acc: dict[str, float] = defaultdict(float)
    loop = env.inner_loop
    compiled = loop.name == "compiled"
    python_book = env.bookkeeping == "python"
    if python_book:
        env.mocap.observe_ticks = _timed(acc, "mocap", env.mocap.observe_ticks)
    if not compiled:  # the Python loop: wrap its parts
        import mujoco

        for i, (io, ctrl) in enumerate(zip(env.robots, env.controllers, strict=True)):
            name = f"wbc_{env.possible_agents[i]}"
            # The controller's share includes reading its state (the one Pinocchio pass).
            io.read_state = _timed(acc, name, io.read_state)
            io.read_joints = _timed(acc, name, io.read_joints)
            ctrl.compute = _timed(acc, name, ctrl.compute)
        env.human.before_substep = _timed(acc, "human", env.human.before_substep)
        original_step = mujoco.mj_step
        mujoco.mj_step = _timed(acc, "physics", original_step)
    else:
        loop.set_profiling(True)
        loop.timings()  # zero the counters
    if python_book:
        env._write_observations = _timed(acc, "observation", env._write_observations)
        env._rewards_and_infos = _timed(acc, "reward_and_infos", env._rewards_and_infos)
    try:
        steps = int(seconds * env.config.policy_hz)
        t0 = time.perf_counter()
        for _ in range(steps):
            if not env.agents:
                obs, _ = env.reset(seed=1)
            t_act = time.perf_counter()
            actions = {a: policies[a].act(obs[a]) for a in env.agents}
            acc["aci"] += time.perf_counter() - t_act
            obs, *_ = env.step(actions)
        total = time.perf_counter() - t0
    finally:
        if not compiled:
            mujoco.mj_step = original_step
    if compiled:
        t = loop.timings()
        loop.set_profiling(False)
        acc["physics"] += t["physics"]
        acc["human"] += t["human"]
        acc["loop_other"] += t["loop_other"]
        if not python_book:
            acc["bookkeeping"] += t["bookkeeping"]
        for name, seconds_in_wbc in t["wbc"].items():
            acc[f"wbc_{name}"] += seconds_in_wbc
    ticks = steps * env.config.substeps
    out = {k: v / ticks * 1e6 for k, v in acc.items()}
    out["step_rest"] = total / ticks * 1e6 - sum(out.values())
    out["total"] = total / ticks * 1e6
    return out


def reset_times(scenario: str, repeats: int = 20) -> dict[str, float]:
    from cocarry_env.envs.registry import make

    env = make(scenario, team=TEAM)
    t0 = time.perf_counter()
    env.reset(seed=0)
    first = time.perf_counter() - t0
    again = []
    for k in range(repeats):
        t0 = time.perf_counter()
        env.reset(seed=k)
        again.append(time.perf_counter() - t0)
    return {"first_ms": first * 1e3, "repeat_ms": statistics.median(again) * 1e3}


def _scaling_worker(scenario: str, steps: int, barrier, queue) -> None:
    """One worker of :func:`worker_scaling`: build, settle, wait for the others, then step."""
    from cocarry_env.envs.agents import resolve_policies
    from cocarry_env.envs.registry import make

    env = make(scenario, team=TEAM)
    obs, _ = env.reset(seed=0)
    policies = resolve_policies(env, None)
    barrier.wait()  # every worker is built: the timed part runs concurrently
    t0 = time.perf_counter()
    for k in range(steps):
        if not env.agents:
            obs, _ = env.reset(seed=k)
        obs, *_ = env.step({a: policies[a].act(obs[a]) for a in env.agents})
    queue.put((t0, time.perf_counter(), steps))


def worker_scaling(scenario: str, seconds: float, repeats: int = 3) -> dict:
    """Aggregate policy steps/s with 1 and 2 worker processes (one env each, policy 100 Hz).

    Each worker builds and settles its env first and all start stepping together (a barrier),
    so the figure is the stepping throughput: all workers' steps over the span from the first
    start to the last finish (perf_counter is system-wide on Linux).
    """
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")  # one thread per worker, inherited by the children
    ctx = mp.get_context("spawn")
    steps = int(round(seconds * 100.0))
    rates: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(repeats):  # interleaved, so slow phases of a shared machine hit both
        for workers in (1, 2):
            barrier, queue = ctx.Barrier(workers), ctx.Queue()
            procs = [ctx.Process(target=_scaling_worker, args=(scenario, steps, barrier, queue))
                     for _ in range(workers)]
            for proc in procs:
                proc.start()
            results = [queue.get() for _ in procs]
            for proc in procs:
                proc.join()
            span = max(r[1] for r in results) - min(r[0] for r in results)
            rates[workers].append(sum(r[2] for r in results) / span)
    ratios = [two / one for one, two in zip(rates[1], rates[2], strict=True)]
    return {"steps_per_s_1": statistics.median(rates[1]), "steps_per_s_2": statistics.median(rates[2]),
            "speedup_2_vs_1": statistics.median(ratios), "speedup_runs": _stats(ratios)}


def _memory_probe(scenario: str, conn) -> None:
    before = _rss_mb()
    run_env(scenario, 100.0, 2.0)
    conn.send({"rss_before_mb": before, "rss_after_mb": _rss_mb(),
               "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024})


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def memory_per_env(scenario: str) -> dict[str, float]:
    """Memory of one env in a fresh process: RSS growth from creating and running it."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_memory_probe_entry, args=(scenario, child))
    proc.start()
    result = parent.recv()
    proc.join()
    result["env_mb"] = result["rss_after_mb"] - result["rss_before_mb"]
    return result


def _memory_probe_entry(scenario: str, conn) -> None:
    # Import the stack first so that the figure is the env's, not the libraries'.
    import cocarry_env.envs.registry  # noqa: F401
    import controllers.policies  # noqa: F401

    _memory_probe(scenario, conn)


def collision_costs(n: int = 4000, repeats: int = 3) -> dict[str, float]:
    """What collisions and sensing cost, from one straps scene (MOCA + Kairos), interleaved.

    Raw ``mj_step`` [us] with the contact classes as built (bases, person), with every robot and
    person geom collision-free (the scene before obstacles came), and with a pillar in the scene
    (the arms collide too); and one laser scan of both robots (72 beams each) [us], with its share
    of a physics tick at 40 Hz.
    """
    import mujoco

    from cocarry_env.envs.registry import make
    from cocarry_env.sensing.lidar import LaserConfig, LaserScanner
    from cocarry_env.world.contacts import BITS
    from cocarry_env.world.obstacles import Pillar

    def raw(env) -> float:
        m, d = env.model, env.data
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(m, d)
        return (time.perf_counter() - t0) / n * 1e6

    plain, pillar = make("straps", team=TEAM), make("straps", team=TEAM,
                                                    obstacles=(Pillar(center=(2.4, -1.4), radius=0.2),))
    bare = make("straps", team=TEAM)
    robot_bits = BITS["base"] | BITS["person"]
    off = (bare.model.geom_contype & robot_bits) != 0
    bare.model.geom_contype[off] = 0
    bare.model.geom_conaffinity[off] = 0
    for env in (plain, pillar, bare):
        env.reset(seed=0)
    cfg = LaserConfig()
    scanners = [LaserScanner(plain.model, plain.model.body(io.prefix + "base_link").id,
                             int(io.qpos_idx[2]), cfg) for io in plain.robots]
    runs: dict[str, list[float]] = defaultdict(list)
    for _ in range(repeats):
        runs["mj_step_no_robot_collisions_us"].append(raw(bare))
        runs["mj_step_contacts_as_built_us"].append(raw(plain))
        runs["mj_step_with_pillar_arms_collide_us"].append(raw(pillar))
        t0 = time.perf_counter()
        for _ in range(200):
            for sc in scanners:
                sc.scan(plain.model, plain.data)
        runs["scan_both_robots_us"].append((time.perf_counter() - t0) / 200 * 1e6)
    out = {k: statistics.median(v) for k, v in runs.items()}
    out["scan_share_of_tick_us_at_40hz"] = out["scan_both_robots_us"] * cfg.rate / 1000.0
    out["contacts_over_bare"] = statistics.median(
        a / b for a, b in zip(runs["mj_step_contacts_as_built_us"], runs["mj_step_no_robot_collisions_us"],
                              strict=True))
    return out


def _tick_ratios(runs: list[dict[str, float]], raw: list[float]) -> list[float]:
    """Full tick (wall time per physics tick, everything included) / raw mj_step, per repeat."""
    return [1e6 / (e["rtf"] * 1000.0) / r for e, r in zip(runs, raw, strict=True)]


def measure(repeats: int = 3, seconds: float = 26.0, worker_seconds: float = 15.0,
            batched: dict | None = None) -> dict:
    """Every figure; ``batched``: :func:`benchmarks.speed_vector.measure`'s keyword arguments
    (the batched env's figures, when the compiled loop is built; None skips them)."""
    from cocarry_env.loop import compiled as fast_loop

    result: dict = {"python": sys.version.split()[0], "cpu_count": os.cpu_count(),
                    "compiled_loop": fast_loop.available(), "scenarios": {}}
    for scenario in SCENARIOS:
        # Each repeat measures everything back to back, and the ratios are taken within a
        # repeat: on a shared machine the absolute speed drifts by tens of percent between
        # minutes, the ratios much less.
        raw, env100, env1000, python100, breakdown = [], [], [], [], []
        for _ in range(repeats):
            raw.append(raw_step_us(scenario))
            env100.append(run_env(scenario, 100.0, seconds))
            env1000.append(run_env(scenario, 1000.0, min(seconds, 5.0)))
            python100.append(run_env(scenario, 100.0, seconds, backend="python"))
            breakdown.append(tick_breakdown(scenario, seconds))
        parts = {k: _stats([b[k] for b in breakdown]) for k in breakdown[0]}


        result["scenarios"][scenario] = {
            "seconds_simulated": seconds,
            "raw_mj_step_us": _stats(raw),
            "env_100hz": {k: _stats([e[k] for e in env100]) for k in env100[0]},
            "env_1000hz": {k: _stats([e[k] for e in env1000]) for k in env1000[0]},
            "env_100hz_python_loop": {k: _stats([e[k] for e in python100]) for k in python100[0]},
            "compiled_over_python_loop": statistics.median(
                c["rtf"] / p["rtf"] for c, p in zip(env100, python100, strict=True)),
            "tick_us": parts,
            "tick_over_mj_step_100hz": statistics.median(_tick_ratios(env100, raw)),
            "tick_over_mj_step_1000hz": statistics.median(_tick_ratios(env1000, raw)),
            "reset": reset_times(scenario),
        }
    result["collisions_and_sensing"] = collision_costs(repeats=repeats)
    result["workers"] = worker_scaling("straps", worker_seconds, repeats)
    result["memory"] = memory_per_env("straps")
    if batched is not None and fast_loop.available():
        result["batched"] = speed_vector.measure(repeats=repeats, **batched)
    s = result["scenarios"]["straps"]
    rtf100, rtf1k = s["env_100hz"]["rtf"]["median"], s["env_1000hz"]["rtf"]["median"]
    # The targets read "1 kHz physics and control" as physics and both whole-body controllers
    # at 1 kHz with the ACI policy at its default 100 Hz (the paper's setup); a policy
    # (env.step) at 1 kHz as well is reported beside it.
    result["targets"] = {
        "rtf_1khz_physics_wbc_ge_20": {"value": rtf100, "met": rtf100 >= 20.0},
        "tick_le_4x_mj_step": {"value": s["tick_over_mj_step_100hz"],
                               "met": s["tick_over_mj_step_100hz"] <= 4.0},
        "rtf_policy_1khz_too_ge_20": {"value": rtf1k, "met": rtf1k >= 20.0},
        "tick_le_4x_mj_step_policy_1khz": {"value": s["tick_over_mj_step_1000hz"],
                                           "met": s["tick_over_mj_step_1000hz"] <= 4.0},
        "reset_le_20ms": {"value": s["reset"]["repeat_ms"], "met": s["reset"]["repeat_ms"] <= 20.0},
        "two_workers_ge_1.8x": {"value": result["workers"]["speedup_2_vs_1"],
                                "met": result["workers"]["speedup_2_vs_1"] >= 1.8},
        "memory_le_150mb": {"value": result["memory"]["env_mb"], "met": result["memory"]["env_mb"] <= 150.0},
    }
    return result


def print_report(result: dict) -> None:
    for scenario, s in result["scenarios"].items():
        print(f"\n== {scenario} (moca + kairos, ACI) ==")
        print(f"raw mj_step            {s['raw_mj_step_us']['median']:8.1f} us")
        for key, label in (("env_100hz", "policy 100 Hz"), ("env_1000hz", "policy 1 kHz"),
                           ("env_100hz_python_loop", "100 Hz, Python loop")):
            e = s[key]
            print(f"env, {label:20s} {e['rtf']['median']:8.2f} x real time, "
                  f"{e['steps_per_s']['median']:8.0f} policy steps/s")
        print(f"compiled loop / Python loop: {s['compiled_over_python_loop']:.2f}x")
        print("per physics tick (physics and WBCs at 1 kHz, policy 100 Hz):")
        for k, v in s["tick_us"].items():
            print(f"  {k:22s} {v['median']:8.1f} us  (min {v['min']:.1f}, max {v['max']:.1f})")
        print(f"full tick / raw mj_step {s['tick_over_mj_step_100hz']:7.1f} (policy 100 Hz), "
              f"{s['tick_over_mj_step_1000hz']:.1f} (policy 1 kHz)")
        r = s["reset"]
        print(f"reset: first {r['first_ms']:.0f} ms (settles), then {r['repeat_ms']:.1f} ms")
    c = result["collisions_and_sensing"]
    print("\ncollisions and sensing (straps, raw mj_step):")
    for k, v in c.items():
        print(f"  {k:40s} {v:8.2f}")
    w = result["workers"]
    runs = w["speedup_runs"]
    print(f"\nworkers: 1 -> {w['steps_per_s_1']:.0f} steps/s, 2 -> {w['steps_per_s_2']:.0f} steps/s "
          f"({w['speedup_2_vs_1']:.2f}x; runs {runs['min']:.2f}-{runs['max']:.2f}x)")
    mem = result["memory"]
    print(f"memory per env: {mem['env_mb']:.0f} MB (process peak {mem['peak_rss_mb']:.0f} MB)")
    print("\ntargets:")
    for k, v in result["targets"].items():
        print(f"  {k:22s} {v['value']:8.2f}  {'met' if v['met'] else 'NOT met'}")
    if "batched" in result:
        speed_vector.print_report(result["batched"])
    if "every_scenario" in result:
        speed_scenarios.print_report(result["every_scenario"])


COMMAND = "speed"


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``speed`` and its options to ``cocarry-bench``'s subcommands."""
    parser = subparsers.add_parser(COMMAND, help="the env's speed figures and targets",
                                   description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3, help="runs per figure (median, min, max)")
    parser.add_argument("--seconds", type=float, default=26.0,
                        help="simulated seconds per env run (default: about one full path; the "
                             "policy-at-1-kHz runs take at most 5 s)")
    parser.add_argument("--worker-seconds", type=float, default=15.0,
                        help="simulated seconds per worker in the 1-vs-2 worker runs")
    parser.add_argument("--batched-envs", type=int, default=4,
                        help="copies of the batched env in its figures (0 skips them)")
    parser.add_argument("--batched-seconds", type=float, default=5.0,
                        help="simulated seconds per copy in the batched env's runs at 100 Hz "
                             "(a fifth of it at 1 kHz)")
    parser.add_argument("--ppo-timesteps", type=int, default=8192,
                        help="timed PPO robot steps on each shared VecEnv (after a warm-up rollout)")
    parser.add_argument("--ppo-copies", type=int, default=2,
                        help="env copies (of 2 robots each) in the PPO runs (default: %(default)s)")
    parser.add_argument("--scenario-seconds", type=float, default=2.0,
                        help="simulated seconds per copy in the every-scenario table (batched and "
                             "single env, with and without the sensing faults; 0 skips it)")
    options.add_scenarios(parser, speed_scenarios.SCENARIO_NAMES,
                          help="the every-scenario table's scenarios (default: every one)")
    parser.add_argument("--scenarios-only", action="store_true",
                        help="measure only the every-scenario table (benchmarks/speed_scenarios.py)")
    options.add_out(parser, Path("results/speed.json"), "JSON output path (default: %(default)s)")
    parser.set_defaults(run=run_command)
    return parser


def run_command(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """Measure every figure of ``args``, print the report and write it as JSON."""
    from cocarry_env.loop import compiled as fast_loop

    every = (args.scenario_seconds > 0 or args.scenarios_only) and fast_loop.available()
    names = tuple(args.scenario)
    if args.scenarios_only:
        if not every:
            parser.error("--scenarios-only needs the compiled loop (the batched env runs on it)")
        result = {"every_scenario": speed_scenarios.measure(args.scenario_seconds or 2.0,
                                                             max(1, args.batched_envs), names)}
        speed_scenarios.print_report(result["every_scenario"])
    else:
        batched = None if args.batched_envs < 1 else {
            "seconds": args.batched_seconds, "n_envs": args.batched_envs, "ppo_timesteps": args.ppo_timesteps,
            "ppo_copies": args.ppo_copies}
        result = measure(args.repeats, args.seconds, args.worker_seconds, batched)
        if every:
            result["every_scenario"] = speed_scenarios.measure(
                args.scenario_seconds, max(1, args.batched_envs), names)
        print_report(result)
    atomic_write_text(args.out, json.dumps(result, indent=2))  # a kill leaves the old file whole
    print(f"\nwrote {args.out}")
    return 0
