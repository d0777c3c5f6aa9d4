"""``cocarry-bench learn``: the learning benchmark, a fixed protocol.

For every method and seed, one policy is trained per object (``straps``, ``closet``,
``panel``: randomised per episode as the bench randomises its seeds) for the same budget of
robot steps, then scored by the bench, deterministic, on its own scenario and on scenarios
it never trained on: the straps policy on ``straps_turn`` (a 45 degree turn on the spot), the
closet policy on ``closet_pillar`` (a pillar in the way, base avoidance on). Methods:

* ``mappo``: RLlib PPO, one policy per robot type, the critic on the global state;
* ``ippo``: RLlib PPO, one policy per robot type, each critic on its robot's observation;
* ``sb3``: stable-baselines3 PPO, one policy shared by every robot;
* ``aci``: the paper's controller, untrained (the reference).

All learners are residual on ACI by default (``--no-residual``: from scratch) and use the
same hyperparameters (cocarry-train's defaults, ``--n-envs`` copies). The table gives, per
method and scored scenario, mean ± SE over seeds of D_AM (along- and cross-track, whole
path, robots' mean), the human's effort, the robots' wrist force and the success rate, and
beside it the training cost: robot steps, wall time and steps/s of the training runs.

Resumable: a rerun with the same ``--out`` continues each training run to the budget (or
skips it when there) and skips the scoring runs already stored. ``--smoke`` shrinks it all
(tiny paths, 1 seed, 400 steps) to check the pipeline in minutes.

Layout::

    out/train/<method>/<object>/seed<k>/   each training run (cocarry-train's folder)
    out/eval/                              the scoring runs (cocarry-bench's runs/ and logs/)
    out/learn.json, out/learn.csv, out/learn.txt   the table
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import options
from benchmarks.runs import RunSpec
from cocarry_env import metrics
from cocarry_env.errors import CocarryError, UnknownNameError
from cocarry_env.scenarios import scenario_config, smoke_overrides
from cocarry_env.storage import atomic_write_text, json_dumps

METHODS: tuple[str, ...] = ("mappo", "ippo", "sb3", "aci")
TRAINED: tuple[str, ...] = ("straps", "closet", "panel")
HELD_OUT_SCENARIOS: tuple[str, ...] = ("straps_turn", "closet_pillar")
"""The scenarios never trained on; each object's policy is scored on those carrying its object."""


def held_out(trained: str) -> tuple[str, ...]:
    """The held-out scenarios that carry the object of the ``trained`` scenario."""
    carried = scenario_config(trained).scene.object_name
    return tuple(h for h in HELD_OUT_SCENARIOS if scenario_config(h).scene.object_name == carried)
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("D_AM along [m]", "d_am_path_mean/along", ".3f"),
    ("D_AM cross [m]", "d_am_path_mean/cross", ".3f"),
    ("effort [N]", "f_human_mean", ".1f"),
    ("wrist |f| [N]", "wrist_force_mean", ".1f"),
    ("success", "success", ".2f"),
)


def _train_config(obj: str, seed: int, args: argparse.Namespace):
    from training.train_config import TrainConfig

    return TrainConfig(mode="shared", scenario=obj, team=args.team, residual=not args.no_residual,
                       path="tiny" if args.smoke else args.path, settle_time=0.3 if args.smoke else None,
                       seed=seed, n_envs=args.n_envs, threads=args.threads, timesteps=args.timesteps,
                       checkpoint_every=max(args.timesteps // 4, 1), n_steps=args.n_steps,
                       batch_size=args.batch_size, time_limit=args.time_limit)


def train_one(method: str, obj: str, seed: int, args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    """Train (or continue) one run; returns its bench controller name and training cost."""
    folder = args.out / "train" / method / obj / f"seed{seed}"
    config = _train_config(obj, seed, args)
    if method == "sb3":
        from training.sb3 import train

        model = folder / "model.zip"
        result = train(config, folder, resume=model if model.is_file() else None, progress=False,
                       verbose=False, reference=False)
        doc = json.loads((folder / "train_config.json").read_text())
        controller = f"sb3:PPO:{model}"
    else:
        from training.rllib.train import RLlibConfig, train

        rl = RLlibConfig(train=config, critic="state" if method == "mappo" else "local",
                         num_cpus=args.num_cpus, ray_address=args.ray_address)
        resume = folder if (folder / "checkpoint").is_dir() else None
        result = train(rl, folder, resume=resume, progress=False, reference=False)
        doc = json.loads((folder / "train_config.json").read_text())
        controller = f"rllib:{folder}"
    segments = doc["segments"]
    wall = sum(s["wall_s"] for s in segments)
    return controller, {"robot_steps": int(result.num_timesteps), "wall_s": wall,
                        "steps_per_s": result.num_timesteps / wall if wall > 0 else math.nan}


def _overrides(args: argparse.Namespace) -> tuple[tuple[str, Any], ...]:
    if args.smoke:
        return tuple(sorted(smoke_overrides().items()))
    from cocarry_env.scenarios import path_config
    from cocarry_env.world.scene import HumanConfig

    path = path_config(args.path)
    return () if path is None else (("human", HumanConfig(path=path)),)


def _eval_specs(controller: str, obj: str, args: argparse.Namespace) -> list[RunSpec]:
    scenarios = (obj, *held_out(obj))
    seeds = range(args.eval_seeds)
    specs = []
    for sc in scenarios:
        # A held-out scenario keeps its own (turning, or obstacle) path; --smoke only shortens
        # its settling and cuts it after 3 s.
        own = sc == obj
        overrides = _overrides(args) if own else ((("settle_time", 0.3),) if args.smoke else ())
        specs += [RunSpec(scenario=sc, controller=controller, team=args.team, seed=1000 + s,
                          overrides=overrides, max_steps=None if own or not args.smoke else 300)
                  for s in seeds]
    return specs


def _wrist(summary: dict[str, float]) -> float:
    values = [v for k, v in summary.items() if k.startswith("f_ee_mean/") and math.isfinite(v)]
    return float(np.mean(values)) if values else math.nan


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Train, score and tabulate; returns the JSON-ready table."""
    from benchmarks import parallel

    cells: dict[tuple[str, str], list[dict[str, float]]] = {}
    costs: dict[str, list[dict[str, Any]]] = {}
    for method in args.methods:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            for obj in args.objects:
                if method == "aci":
                    controller = "aci"
                else:
                    controller, cost = train_one(method, obj, seed, args)
                    costs.setdefault(method, []).append(cost)
                specs = _eval_specs(controller, obj, args)
                batch = parallel.run_all(specs, args.out / "eval", workers=1, progress=False)
                for result in batch.results:
                    summary = dict(result.summary)
                    summary["wrist_force_mean"] = _wrist(summary)
                    cells.setdefault((method, result.spec["scenario"]), []).append(summary)
    rows = []
    for (method, scenario), summaries in cells.items():
        keys = [k for _, k, _ in COLUMNS]
        agg = metrics.aggregate([{k: s[k] for k in keys} for s in summaries])
        cost = costs.get(method, [])
        rows.append({"method": method, "scenario": scenario, "held_out": scenario not in TRAINED,
                     "n": len(summaries), **{k: [agg[k].mean, agg[k].se] for k in keys},
                     "robot_steps": sum(c["robot_steps"] for c in cost),
                     "train_wall_s": sum(c["wall_s"] for c in cost),
                     "steps_per_s": (sum(c["robot_steps"] for c in cost) / sum(c["wall_s"] for c in cost))
                     if cost else math.nan})
    return {"protocol": {"methods": list(args.methods), "objects": list(args.objects), "seeds": args.seeds,
                         "eval_seeds": args.eval_seeds, "timesteps": args.timesteps, "path": args.path,
                         "residual": not args.no_residual, "smoke": args.smoke, "n_envs": args.n_envs,
                         "held_out": {k: list(held_out(k)) for k in args.objects}},
            "rows": rows}


def table(doc: dict[str, Any]) -> str:
    """The table as aligned text."""
    head = ["method", "scenario", *[c for c, _, _ in COLUMNS], "robot steps", "train wall [s]", "steps/s"]
    lines = [head]
    for r in doc["rows"]:
        cells = [r["method"], r["scenario"] + (" (held out)" if r["held_out"] else "")]
        for _, key, fmt in COLUMNS:
            mean, se = r[key]
            cells.append(f"{mean:{fmt}} ± {se:{fmt}}" if mean is not None and math.isfinite(mean) else "n/a")
        trained = r["method"] != "aci"
        cells += [str(r["robot_steps"]) if trained else "-", f"{r['train_wall_s']:.0f}" if trained else "-",
                  f"{r['steps_per_s']:.0f}" if trained else "-"]
        lines.append(cells)
    widths = [max(len(row[i]) for row in lines) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in lines)


def throughput(args: argparse.Namespace) -> dict[str, Any]:
    """End-to-end robot steps/s of SB3 shared PPO and RLlib MAPPO per type at the same settings
    (``--n-envs`` copies in one batched env, rollout ``--n-steps`` per copy, minibatch
    ``--batch-size``, 10 epochs, 64x64 networks, residual), in one run, and the env alone.

    Where the time goes: the env's share is its own stepping rate (the batched env with the
    residual ACIs, zero learned actions) times the steps; RLlib's runner also times its
    sampling and env steps; the rest is inference, framework and learning.
    """
    import time

    from cocarry_env.envs.actions import BatchedLearnerActions
    from cocarry_env.envs.batched import BatchedCoCarryEnv
    from training.rllib.train import RLlibConfig
    from training.rllib.train import train as rllib_train
    from training.sb3 import train as sb3_train

    config = _train_config(args.objects[0], args.first_seed, args)
    spec = config.env_spec()
    batch = BatchedCoCarryEnv(spec.scenario, config.n_envs, num_threads=config.threads, team=spec.team,
                              autoreset_mode="next_step", **spec.make_overrides())
    try:
        team = BatchedLearnerActions(batch, residual=True)  # every robot's ACI, as in training
        team.reset(seed=0)
        n = max(1, args.timesteps // (batch.n_envs * batch.n_agents))
        zeros = np.zeros((batch.n_envs, batch.n_agents, team.action_space.shape[0]))
        t0 = time.perf_counter()
        for _ in range(n):
            team.step(zeros)
        env_rate = n * batch.n_envs * batch.n_agents / (time.perf_counter() - t0)
    finally:
        batch.close()
    out: dict[str, Any] = {"settings": {"scenario": config.scenario, "path": config.path,
                                        "n_envs": config.n_envs, "n_steps": config.n_steps,
                                        "batch_size": config.batch_size, "timesteps": config.timesteps},
                           "env_steps_per_s": env_rate}
    folder = args.out / "throughput"
    sb3 = sb3_train(config, folder / "sb3", progress=False, verbose=False, reference=False)
    rl = rllib_train(RLlibConfig(train=config, num_cpus=args.num_cpus, ray_address=args.ray_address),
                     folder / "rllib", progress=False, reference=False)
    for name, result in (("sb3_shared_ppo", sb3), ("rllib_mappo_per_type", rl)):
        steps = result.num_timesteps - result.start_timesteps
        row = {"robot_steps": steps, "wall_s": result.wall_s, "steps_per_s": result.steps_per_s,
               "env_s_at_env_rate": steps / env_rate}
        if name.startswith("rllib"):
            row.update(sample_s=result.sample_s, env_s=result.env_s, learn_s=result.learn_s)
        out[name] = row
    return out


COMMAND = "learn"


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``learn`` and its options to ``cocarry-bench``'s subcommands."""
    paragraphs = (__doc__ or "").split("\n\n")
    p = subparsers.add_parser(COMMAND, help="the learning benchmark: train, then score on held-out scenarios",
                              description="\n\n".join(paragraphs[:2]),
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS),
                   help="methods to train and score (default: %(default)s)")
    p.add_argument("--objects", nargs="+", choices=TRAINED, default=list(TRAINED),
                   help="objects trained on (default: %(default)s)")
    options.add_seeds(p, 5, help="training seeds per method, from --first-seed (default: %(default)s)")
    p.add_argument("--eval-seeds", type=int, default=5, help="scoring episodes per policy and scenario "
                   "(default: %(default)s)")
    p.add_argument("--timesteps", type=int, default=200_000,
                   help="the budget: robot steps per training run (default: %(default)s)")
    p.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                   help="also stop each training run after this much wall time")
    p.add_argument("--path", choices=("full", "short", "tiny"), default="short",
                   help="the human path of training and scoring on the trained objects "
                        "(default: %(default)s)")
    options.add_team(p)
    p.add_argument("--n-envs", type=int, default=4,
                   help="env copies per training run, as cocarry-train --n-envs (default: %(default)s)")
    p.add_argument("--n-steps", type=int, default=256, help="PPO rollout per env copy (default: %(default)s)")
    p.add_argument("--batch-size", type=int, default=256, help="PPO minibatch (default: %(default)s)")
    p.add_argument("--threads", type=int, default=None,
                   help="threads of the batched env, as cocarry-train --threads (default: its own)")
    p.add_argument("--no-residual", action="store_true", help="learners start from scratch, not on ACI")
    p.add_argument("--num-cpus", type=int, default=None, help="local Ray instance's CPUs")
    options.add_ray_address(p, "a Ray cluster for the RLlib runs")
    p.add_argument("--smoke", action="store_true",
                   help="tiny paths, 1 seed, 1 scoring episode, 400 robot steps per run: the pipeline only")
    p.add_argument("--throughput", action="store_true",
                   help="instead: robot steps/s of SB3 shared PPO and RLlib MAPPO at the same settings "
                        "(--timesteps each, on the first of --objects), and the env alone")
    options.add_out(p, Path("results/learn"), "output folder (default: %(default)s)")
    p.set_defaults(run=run_command)
    return p


def run_command(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """Train and score (or measure throughput) as ``args`` ask and write the table."""
    if args.smoke:
        args.seeds, args.eval_seeds, args.timesteps, args.n_steps, args.batch_size = 1, 1, 400, 50, 100
    try:
        if args.seeds < 1 or args.eval_seeds < 1 or args.timesteps < 1:
            raise UnknownNameError("--seeds, --eval-seeds and --timesteps must be >= 1")
        args.team = tuple(t.strip() for t in args.team.split(",") if t.strip())
        if args.throughput:
            doc = throughput(args)
            args.out.mkdir(parents=True, exist_ok=True)
            atomic_write_text(args.out / "throughput.json", json_dumps(doc))
            print(json.dumps(doc, indent=2))
            return 0
        doc = run(args)
    except CocarryError as exc:
        print(f"cocarry-bench learn: error: {exc}", file=sys.stderr)
        return 2
    text = table(doc)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "learn.json", json_dumps(doc))
    atomic_write_text(args.out / "learn.txt", text + "\n")
    import csv
    import io

    buf = io.StringIO()
    writer = csv.writer(buf)
    keys = [k for _, k, _ in COLUMNS]
    writer.writerow(["method", "scenario", "held_out", "n", *[f"{k}{s}" for k in keys for s in ("", "_se")],
                     "robot_steps", "train_wall_s", "steps_per_s"])
    for r in doc["rows"]:
        writer.writerow([r["method"], r["scenario"], r["held_out"], r["n"], *[v for k in keys for v in r[k]],
                         r["robot_steps"], r["train_wall_s"], r["steps_per_s"]])
    atomic_write_text(args.out / "learn.csv", buf.getvalue())
    print(text)
    print(f"\n{args.out}/learn.txt, learn.csv, learn.json")
    return 0


__all__ = ["COMMAND", "HELD_OUT_SCENARIOS", "METHODS", "TRAINED", "add_parser", "held_out", "run",
           "run_command", "table"]
