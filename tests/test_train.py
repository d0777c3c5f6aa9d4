"""cocarry-train: what SuperSuit still gets wrong, the shared-policy VecEnv, training in every
mode (single PPO, single SAC, shared PPO, residual) on tiny episodes, reloading as SB3Policy,
scoring through cocarry-bench, resuming from a checkpoint, and the learning curve.

The training runs assert the pipeline (files, counts, reloads), not a learning result.
"""

from __future__ import annotations

import csv
import functools
import json
import pickle
from pathlib import Path

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3", reason="cocarry-train needs the rl extra")

from benchmarks import cli, runs  # noqa: E402
from cocarry_env import scenarios as paths  # noqa: E402
from cocarry_env.envs.actions import V_D_LIMIT  # noqa: E402
from cocarry_env.errors import ConfigError, UnknownNameError  # noqa: E402
from controllers.observation import OBS_SLICES  # noqa: E402
from controllers.policies import ACIPolicy  # noqa: E402
from training import learning_curve, saved_models, train_config  # noqa: E402
from training import sb3 as train  # noqa: E402
from training.sb3_policy import SB3Policy  # noqa: E402
from training.vec_env import (  # noqa: E402
    BatchedSharedPolicyVecEnv,
    EnvSpec,
    EnvWorkerError,
    SharedPolicyVecEnv,
    TeamStepper,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# Tiny episodes (2.15 s simulated, 108 steps at 50 Hz) so every mode trains in seconds.
TINY = ["--tiny-path", "--policy-hz", "50", "--settle-time", "0.3", "--quiet", "--no-progress"]
PPO_SMALL = ["--n-steps", "128", "--batch-size", "64", "--n-epochs", "2", "--net-arch", "32", "32"]


def tiny_overrides() -> dict:
    return {**paths.smoke_overrides(), "policy_hz": 50.0}


def assert_png(path: Path) -> None:
    assert path.is_file(), path
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 5000, (path, len(data))


# ------------------------------------------------------------------ SuperSuit (reproduced)
# SUPERSUIT LIMITATION: these tests reproduce why training/vec_env.py exists beside
# supersuit.pettingzoo_env_to_vec_env_v1 + concat_vec_envs_v1 (SuperSuit 3.11, PettingZoo 1.28,
# Gymnasium 1.4, SB3 2.9). The env pickles now, so SuperSuit builds and trains
# (tests/test_user_api.py); these pass while its truncation and seeding still fail; if one
# starts failing, SuperSuit has changed and may serve after all.


def _toy_parallel_env():
    from gymnasium import spaces
    from pettingzoo import ParallelEnv

    class Toy(ParallelEnv):
        """Two agents; every episode ends by truncation after three steps (like the path)."""

        metadata = {"name": "toy"}
        possible_agents = ["a", "b"]
        render_mode = None

        def __init__(self):
            self._obs_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
            self._act_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

        def observation_space(self, agent):
            return self._obs_space

        def action_space(self, agent):
            return self._act_space

        def reset(self, seed=None, options=None):
            self.t = 0
            self.agents = list(self.possible_agents)
            return {a: np.zeros(2, np.float32) for a in self.agents}, {a: {} for a in self.agents}

        def step(self, actions):
            self.t += 1
            over = self.t >= 3
            out = ({a: np.full(2, 0.1 * self.t, np.float32) for a in self.agents},
                   {a: 1.0 for a in self.agents}, {a: False for a in self.agents},
                   {a: over for a in self.agents}, {a: {} for a in self.agents})
            if over:
                self.agents = []
            return out

    return Toy()


def test_supersuit_limitation_loses_truncation_and_seeding():
    ss = pytest.importorskip("supersuit")
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(_toy_parallel_env()), 2,
                                num_cpus=0, base_class="stable_baselines3")
    vec.reset()
    for _ in range(3):
        _, _, dones, infos = vec.step(np.zeros((vec.num_envs, 1), dtype=np.float32))
    assert dones.all()
    # A truncation arrives as a plain done: SB3 would not bootstrap the value at path ends.
    assert all("TimeLimit.truncated" not in info for info in infos)
    # Every SB3 model built with seed=... calls env.seed(): SuperSuit's vec env has none.
    with pytest.raises(AttributeError, match="seed"):
        sb3.PPO("MlpPolicy", vec, seed=0, n_steps=8, batch_size=8, device="cpu")


# ------------------------------------------------------------------ the shared-policy VecEnv


# The same contract from both implementations: worker processes over TeamSteppers, and the
# batched env's copies in this process (C++ threads).
ADAPTERS = ["processes", "batched"]


def _adapter(residual: bool, randomise: bool = False, kind: str = "processes"):
    spec = EnvSpec(scenario="straps", overrides=tiny_overrides(),
                   randomisation=runs.Randomisation() if randomise else None)
    if kind == "batched":
        return BatchedSharedPolicyVecEnv(spec, 1, residual=residual, num_threads=1)
    return SharedPolicyVecEnv([functools.partial(TeamStepper, spec, residual)])


@pytest.mark.parametrize("kind", ADAPTERS)
def test_adapter_autoresets_and_flags_truncation(kind):
    venv = _adapter(residual=False, kind=kind)
    assert venv.num_envs == 2 and venv.n_agents == 2  # one copy, two robots
    assert venv.action_space.shape == (3,) and venv.observation_space.shape == (16,)
    venv.seed(0)
    obs = venv.reset()
    off = OBS_SLICES["offset_ee_human"]
    assert obs.shape == (2, 16) and obs.dtype == np.float32
    np.testing.assert_array_equal(obs[:, off], 0.0)  # R(t) = 0 at the start by definition
    steps = 0
    while True:
        obs, rewards, dones, infos = venv.step(np.zeros((2, 3), dtype=np.float32))
        steps += 1
        assert np.isfinite(rewards).all() and (rewards < 0).all()
        if dones.any():
            break
        assert not any("terminal_observation" in info for info in infos)
        assert steps < 1000, "the tiny episode never ended"
    assert dones.all(), "the robots of one copy end together"
    assert steps == 108  # 2.15 s of path at 50 Hz (the last step ends past the path)
    for info, agent in zip(infos, ("moca_0", "kairos_1"), strict=True):
        assert info["agent"] == agent
        assert info["TimeLimit.truncated"] is True
        assert info["termination_reason"] is None
        term = info["terminal_observation"]
        assert term.shape == (16,) and np.abs(term[off]).max() > 0.01  # robots stood still
    np.testing.assert_array_equal(obs[:, off], 0.0)  # the returned obs start a new episode
    venv.close()


@pytest.mark.parametrize("kind", ADAPTERS)
def test_adapter_scales_actions_to_v_d(kind):
    venv = _adapter(residual=False, kind=kind)
    venv.reset()
    prev = OBS_SLICES["prev_action"]
    actions = np.array([[1.0, -0.5, 0.0], [3.0, -3.0, 0.2]], dtype=np.float32)  # 3 is clipped
    obs, *_ = venv.step(actions)
    np.testing.assert_allclose(obs[:, prev], np.clip(actions, -1, 1) * V_D_LIMIT, atol=1e-7)
    venv.close()


@pytest.mark.parametrize("kind", ADAPTERS)
def test_adapter_residual_with_zero_action_is_the_aci_team(kind):
    """Zero residual: every robot runs its own ACI, as a plain ACI rollout of the same seed."""
    from cocarry_env.envs.registry import make

    venv = _adapter(residual=True, kind=kind)
    venv.seed(3)
    obs_adapter = [venv.reset()]
    for _ in range(40):
        obs_adapter.append(venv.step(np.zeros((2, 3), dtype=np.float32))[0])
    venv.close()
    env = make("straps", **tiny_overrides())
    obs, _ = env.reset(seed=3)
    aci = {a: ACIPolicy(env.dt) for a in env.possible_agents}
    obs_env = [np.stack([obs[a] for a in env.possible_agents])]
    for _ in range(40):
        obs, *_ = env.step({a: aci[a].act(obs[a]) for a in env.possible_agents})
        obs_env.append(np.stack([obs[a] for a in env.possible_agents]))
    env.close()
    got, want = np.array(obs_adapter), np.array(obs_env, dtype=np.float32)
    assert np.abs(want[:, :, OBS_SLICES["prev_action"]]).max() > 1e-3  # ACI did move
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_adapter_randomises_every_episode_as_the_bench():
    spec = EnvSpec(scenario="straps", overrides=tiny_overrides())  # the bench's Randomisation
    stepper = TeamStepper(spec)
    stepper.reset(seed=0)
    first = dict(stepper.env.randomisation_params)
    stepper.reset()
    assert first["object_mass"] != stepper.env.randomisation_params["object_mass"]  # a new draw
    # A seeded episode draws what cocarry-bench's run of that seed draws.
    bench = runs.RunSpec(scenario="straps", controller="aci", seed=0)
    want, params = bench.randomisation.reset_options(0, stepper.env.config)
    assert first == params and set(want) == {"object_mass", "path", "mocap", "strap_slack"}
    stepper.close()


@pytest.mark.parametrize("action_mode", ["twist", "twist_angular"])
def test_batched_adapter_gives_the_process_adapters_episodes_and_trains(action_mode):
    """Two copies, randomised: the batched VecEnv's slots are the worker processes' slots
    (same seeds, same actions), through an episode end; SB3's PPO trains on it. With the
    angular extension too (6-wide actions, the ACIs' aci_rot compiled)."""
    spec = EnvSpec(scenario="straps", overrides={**tiny_overrides(), "action_mode": action_mode})
    width = 6 if action_mode == "twist_angular" else 3
    fns = [functools.partial(TeamStepper, spec, True)] * 2
    venvs = [SharedPolicyVecEnv(fns, use_subprocesses=False),
             BatchedSharedPolicyVecEnv(spec, 2, residual=True)]
    rng = np.random.default_rng(1)
    for venv in venvs:
        venv.seed(7)
        venv.reset()
    ends = 0
    for _ in range(112):  # past the tiny episode's end (108 steps)
        a = rng.uniform(-1, 1, (4, width)).astype(np.float32)
        (o0, r0, d0, i0), (o1, r1, d1, i1) = (venv.step(a) for venv in venvs)
        np.testing.assert_allclose(o1, o0, rtol=0, atol=1e-6)
        np.testing.assert_allclose(r1, r0, rtol=0, atol=1e-5)
        np.testing.assert_array_equal(d1, d0)
        ends += int(d0.sum())
        for a0, a1 in zip(i0, i1, strict=True):
            assert a1.keys() == a0.keys()
            if "terminal_observation" in a0:
                np.testing.assert_allclose(a1["terminal_observation"], a0["terminal_observation"], atol=1e-6)
            assert {k: v for k, v in a1.items() if k != "terminal_observation"} == pytest.approx(
                {k: v for k, v in a0.items() if k != "terminal_observation"}, abs=1e-5)
    assert ends == 4  # both copies' robots ended once (by truncation) and went on
    for venv in venvs:
        venv.close()
    venv = BatchedSharedPolicyVecEnv(spec, 2, residual=True)
    model = sb3.PPO("MlpPolicy", venv, seed=0, n_steps=16, batch_size=32, n_epochs=1, device="cpu")
    model.learn(64)
    assert model.num_timesteps == 64
    venv.close()


def _failing_stepper():
    raise ConfigError("this env cannot be built")


def test_adapter_reports_a_worker_failure():
    with pytest.raises(EnvWorkerError, match="this env cannot be built"):
        SharedPolicyVecEnv([_failing_stepper], use_subprocesses=True)


# ------------------------------------------------------------------ configuration


def test_train_config_validates_fields():
    with pytest.raises(UnknownNameError, match="algo"):
        train.TrainConfig(algo="DQN")
    with pytest.raises(UnknownNameError, match="moca_0, kairos_1"):
        train.TrainConfig(mode="single", learner="kairos_0")
    with pytest.raises(ConfigError, match="n_envs"):
        train.TrainConfig(n_envs=0)
    with pytest.raises(UnknownNameError, match="path"):
        train.TrainConfig(path="long")
    with pytest.raises(ConfigError, match="smoothness_weight"):
        train.TrainConfig(smoothness_weight=-0.1)
    assert train.TrainConfig(smoothness_weight=0.5).env_overrides()["reward"].smoothness_weight == 0.5
    assert "reward" not in train.TrainConfig().env_overrides()  # the paper's reward by default
    assert train.TrainConfig().learner == "moca_0"
    assert train.TrainConfig(mode="shared").learner is None
    assert train.TrainConfig(residual=True).hyperparameters()["policy_kwargs"]["log_std_init"] == -2.0
    with pytest.raises(SystemExit):
        train.main(["--mode", "shared", "--learner", "moca_0", "--out", "x"])


def test_path_presets():
    from cocarry_env.paths.paper import HumanPath

    assert paths.path_config("full") is None
    assert HumanPath(paths.path_config("short")).duration == pytest.approx(9.15)
    assert HumanPath(paths.path_config("tiny")).duration == pytest.approx(2.15)
    assert train_config.FULL_EPISODE_S == pytest.approx(HumanPath().duration)


# ------------------------------------------------------------------ training, every mode

RUNS = {
    # name: (argv, total timesteps)
    "single_ppo": (["--algo", "PPO", "--mode", "single", "--learner", "moca_0", "--n-envs", "2",
                    "--timesteps", "1024", "--checkpoint-every", "512", *PPO_SMALL], 1024),
    "single_sac": (["--algo", "SAC", "--mode", "single", "--n-envs", "1", "--timesteps", "300",
                    "--checkpoint-every", "150", "--learning-starts", "100", "--batch-size", "32",
                    "--buffer-size", "2000", "--net-arch", "32", "32", "--no-reference"], 300),
    "shared_ppo": (["--algo", "PPO", "--mode", "shared", "--n-envs", "2", "--timesteps", "1024",
                    "--checkpoint-every", "512", "--no-reference", *PPO_SMALL], 1024),
    "residual": (["--algo", "PPO", "--mode", "shared", "--residual", "--n-envs", "1",
                  "--timesteps", "512", "--checkpoint-every", "256", "--no-reference",
                  *PPO_SMALL], 512),
}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """Every mode trained once on tiny episodes: name -> output folder."""
    root = tmp_path_factory.mktemp("train")
    outs = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(root)  # MuJoCo's log file, if any, lands here
        for name, (argv, _) in RUNS.items():
            out = root / name
            assert train.main([*argv, *TINY, "--seed", "1", "--out", str(out)]) == 0, name
            outs[name] = out
    return outs


@pytest.mark.parametrize("name", list(RUNS))
def test_training_saves_model_statistics_config_and_curve(trained, name):
    out = trained[name]
    argv, total = RUNS[name]
    doc = json.loads((out / "train_config.json").read_text())
    assert doc["format"] == saved_models.FORMAT
    cfg = doc["config"]
    assert cfg["algo"] == argv[argv.index("--algo") + 1]
    assert cfg["mode"] == argv[argv.index("--mode") + 1]
    assert cfg["residual"] is ("--residual" in argv)
    assert cfg["path"] == "tiny" and cfg["policy_hz"] == 50.0 and cfg["seed"] == 1
    assert doc["num_timesteps"] >= total
    assert doc["segments"][-1]["start"] == 0 and doc["segments"][-1]["steps_per_s"] > 0
    assert doc["score"]["controller"] == f"sb3:{cfg['algo']}:{out / 'model.zip'}"
    model = getattr(sb3, cfg["algo"]).load(out / "model.zip", device="cpu")
    assert model.num_timesteps == doc["num_timesteps"]
    with open(out / "vecnormalize.pkl", "rb") as fh:
        vecnorm = pickle.load(fh)
    assert vecnorm.obs_rms.count > total // 2 and vecnorm.obs_rms.mean.shape == (16,)
    checkpoints = sorted((out / "checkpoints").glob("model_*_steps.zip"))
    assert checkpoints, "no checkpoint written"
    for ckpt in checkpoints:
        side = saved_models.sidecar_paths(ckpt)
        assert side["vecnormalize"] is not None and side["config"] == out / "train_config.json"
        assert (side["replay_buffer"] is not None) is (cfg["algo"] == "SAC")
    steps, returns = learning_curve.learning_curve(out)
    assert steps.size >= 1 and np.all(np.diff(steps) >= 0) and steps[-1] <= doc["num_timesteps"]
    assert np.isfinite(returns).all() and (returns < 0).all()
    assert_png(out / "learning_curve.png")
    segment = out / "logs" / "segment_000000000"
    with open(segment / "progress.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and int(rows[-1]["time/total_timesteps"]) <= doc["num_timesteps"]
    assert list(segment.glob("events.out.tfevents.*")), "no TensorBoard events"
    if name == "single_ppo":
        assert doc["aci_episode_return"] < 0  # the reference line was computed


@pytest.mark.parametrize("name", list(RUNS))
def test_trained_model_loads_as_sb3policy_with_its_statistics(trained, name, tmp_path):
    out = trained[name]
    cfg = json.loads((out / "train_config.json").read_text())["config"]
    kwargs = saved_models.policy_load_kwargs(out / "model.zip")
    assert kwargs["algo"] == cfg["algo"] and kwargs["residual"] is cfg["residual"]
    assert kwargs["vec_normalize_path"] == out / "vecnormalize.pkl"
    policy = saved_models.load_policy(out / "model.zip", dt=1 / 50)
    assert isinstance(policy, SB3Policy) and policy.residual is cfg["residual"]
    assert policy.vec_normalize is not None and not policy.vec_normalize.training
    rng = np.random.default_rng(0)
    obs = rng.normal(0.0, [20.0] * 3 + [0.1] * 12 + [0.01])
    obs[15] = abs(obs[15])
    got = policy.act(obs)
    # The model sees the normalised observation; the residual adds a fresh ACI's v_d.
    action, _ = policy.model.predict(policy.vec_normalize.normalize_obs(obs), deterministic=True)
    want = np.clip(action, -1, 1) * V_D_LIMIT
    if cfg["residual"]:
        want = want + ACIPolicy(1 / 50).act(obs)
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert saved_models.policy_load_kwargs(tmp_path / "plain.zip") == {}  # a plain SB3 zip: no sidecars


def test_cocarry_bench_scores_the_trained_models(trained, tmp_path):
    # SAC without ALGO: the bench takes the algorithm from train_config.json.
    models = {name: f"sb3:{'' if name == 'single_sac' else 'PPO:'}{out / 'model.zip'}"
              for name, out in trained.items()}
    out = tmp_path / "bench"
    argv = ["--scenario", "straps", "--controllers", "aci", "admittance", *models.values(),
            "--seeds", "1", "--smoke", "--workers", "1", "--no-progress", "--out", str(out)]
    assert cli.main(argv) == 0
    doc = json.loads((out / "results.json").read_text())
    scored = {r["spec"]["controller"]: r["summary"] for r in doc["runs"]}
    assert set(scored) == {"aci", "admittance", *models.values()}
    for controller, summary in scored.items():
        assert np.isfinite(summary["d_am_paper_mean/x"]), controller
    table = (out / "table.txt").read_text()
    assert "straps/aci" in table
    for name, out_dir in trained.items():  # each model.zip is labelled by its folder: no clash
        assert f"straps/sb3:{out_dir.name}-model" in table, name
        assert_png(out / f"fig3_straps_sb3-{out_dir.name}-model.png")
    assert_png(out / "fig4_straps.png")


@pytest.mark.parametrize("name", ["residual", "single_sac"])
def test_cocarry_bench_applies_the_training_sidecars(trained, name):
    """The bench loads through saved_models.load_policy: statistics, residual flag and algorithm."""
    model = trained[name] / "model.zip"
    spec = runs.RunSpec(scenario="straps", controller=f"sb3:{model}")  # no ALGO: from the config
    policies = runs.make_policies(spec, ["moca_0", "kairos_1"], 1 / 50)
    assert policies["moca_0"] is not policies["kairos_1"]  # one policy object per robot
    for policy in policies.values():
        assert policy.vec_normalize is not None
        assert policy.residual is (name == "residual")
        assert type(policy.model).__name__ == ("SAC" if name == "single_sac" else "PPO")


# ------------------------------------------------------------------ resume


def test_resume_from_a_checkpoint_continues_the_step_count(trained, tmp_path):
    first = trained["single_ppo"]
    ckpt = first / "checkpoints" / "model_512_steps.zip"
    with open(first / "checkpoints" / "model_vecnormalize_512_steps.pkl", "rb") as fh:
        count_at_checkpoint = pickle.load(fh).obs_rms.count
    out = tmp_path / "resumed"
    argv, _ = RUNS["single_ppo"]
    # Other hyperparameters on the command line are ignored: the model keeps its own.
    argv = [*argv, *TINY, "--seed", "1", "--n-envs", "1", "--n-steps", "999", "--no-reference",
            "--resume", str(ckpt), "--out", str(out)]
    assert train.main(argv) == 0
    doc = json.loads((out / "train_config.json").read_text())
    assert doc["num_timesteps"] == 1024
    assert doc["config"]["n_steps"] == 128  # recorded as the model really has it
    seg = doc["segments"][-1]
    assert seg["start"] == 512 and seg["end"] == 1024 and seg["resumed_from"] == str(ckpt)
    assert doc["segments"][0] == {**doc["segments"][0], "start": 0, "end": 512}
    assert sb3.PPO.load(out / "model.zip", device="cpu").num_timesteps == 1024
    with open(out / "logs" / "segment_000000512" / "progress.csv", newline="") as fh:
        logged = [int(r["time/total_timesteps"]) for r in csv.DictReader(fh)]
    assert logged and 512 < logged[0] <= logged[-1] <= 1024  # counted on from 512
    with open(out / "vecnormalize.pkl", "rb") as fh:
        assert pickle.load(fh).obs_rms.count > count_at_checkpoint  # statistics carried on
    steps, _ = learning_curve.learning_curve(out)
    assert steps.size and steps.min() > 512


def test_resume_refuses_a_different_run(trained, tmp_path, capsys):
    ckpt = trained["single_ppo"] / "checkpoints" / "model_512_steps.zip"
    base = [*TINY, "--timesteps", "1024", "--out", str(tmp_path / "x"), "--resume"]
    assert train.main(["--mode", "shared", *base, str(ckpt)]) == 2
    assert "mode='single'" in capsys.readouterr().err
    assert train.main([*base, str(tmp_path / "missing.zip")]) == 2
    assert "no such model file" in capsys.readouterr().err


def test_time_limit_stops_and_saves(tmp_path):
    out = tmp_path / "limited"
    argv = ["--mode", "shared", "--n-envs", "1", "--timesteps", "100000", "--time-limit", "0",
            "--no-reference", *PPO_SMALL, *TINY, "--out", str(out)]
    assert train.main(argv) == 0
    doc = json.loads((out / "train_config.json").read_text())
    assert doc["segments"][-1]["time_limited"] is True
    assert 0 < doc["num_timesteps"] < 100000
    assert (out / "model.zip").is_file() and (out / "vecnormalize.pkl").is_file()
    assert_png(out / "learning_curve.png")  # says no episode finished yet


# ------------------------------------------------------------------ learning curve


def test_learning_curve_keeps_episodes_up_to_the_resume_point(tmp_path):
    path = tmp_path / "episodes.csv"
    learning_curve.prepare_episode_csv(path, 0)
    with open(path, "a", newline="") as fh:
        csv.writer(fh).writerows([[300, -5.0, 100, 1.0, 0], [100, -9.0, 100, 0.5, 1],
                                  [700, -2.0, 100, 2.0, 0]])
    steps, returns = learning_curve.learning_curve(tmp_path)
    np.testing.assert_array_equal(steps, [100, 300, 700])
    np.testing.assert_array_equal(returns, [-9.0, -5.0, -2.0])
    learning_curve.prepare_episode_csv(path, 500)  # resumed at 500: the episode at 700 is gone
    np.testing.assert_array_equal(learning_curve.learning_curve(tmp_path)[0], [100, 300])
    png = learning_curve.plot_learning_curve(tmp_path, reference=-4.0, title="test")
    assert png == tmp_path / "learning_curve.png"
    assert_png(png)


def test_every_training_and_bench_flag_has_help_text():
    for p in (train.parser(), cli.compare_parser()):
        bare = [a.option_strings for a in p._actions if a.option_strings and not a.help]
        assert not bare, f"{p.prog}: flags without help text: {bare}"


def test_the_closing_hint_scores_the_model_where_it_was_trained(tmp_path):
    config = train.TrainConfig(scenario="closet", team="moca", path="tiny")
    command = train.score_command(config, tmp_path / "model.zip")
    assert "--scenario closet --team moca --path tiny" in command
    assert command.endswith(f"sb3:PPO:{tmp_path / 'model.zip'}")
    args = cli.compare_parser().parse_args(command.split()[1:])  # the bench takes it as is
    assert args.path == paths.path_config("tiny") and args.scenario == ["closet"]


def test_a_missing_model_is_a_clear_error(tmp_path):
    with pytest.raises(saved_models.ModelNotFoundError, match=r"no saved model at .*nope.*model\.zip.*"
                                                              r"does not exist.*cocarry-train --out"):
        saved_models.load_policy(tmp_path / "nope" / "model.zip", 0.01)
    (tmp_path / "run").mkdir()
    with pytest.raises(FileNotFoundError, match="has no .zip"):  # still a FileNotFoundError
        saved_models.load_policy(tmp_path / "run" / "model.zip", 0.01)
    (tmp_path / "run" / "model.zip").write_bytes(b"")
    assert saved_models.model_file(tmp_path / "run") == tmp_path / "run" / "model.zip"
    assert saved_models.model_file(tmp_path / "run" / "model") == tmp_path / "run" / "model.zip"


def test_torch_threads_beside_the_envs_are_warned_about(monkeypatch):
    import torch

    from training import vec_env

    before = torch.get_num_threads()
    monkeypatch.setattr(vec_env.os, "cpu_count", lambda: 2)
    try:
        torch.set_num_threads(2)
        with pytest.warns(vec_env.TorchThreadsWarning, match=r"torch.set_num_threads\(1\)"):
            assert vec_env.warn_if_torch_competes(2)
        torch.set_num_threads(1)
        assert not vec_env.warn_if_torch_competes(2)
    finally:
        torch.set_num_threads(before)
