"""The learner's adapter (:mod:`cocarry_env.envs.actions`): what a learned action means for
every front-end, the two implementations (one env, a batch) agreeing, and bad input refused."""

from __future__ import annotations

import numpy as np
import pytest

from cocarry_env import scenarios
from cocarry_env.envs.actions import (
    OMEGA_D_LIMIT,
    V_D_LIMIT,
    BatchedLearnerActions,
    LearnerActions,
    action_bounds,
    learner_spaces,
    scale_actions,
)
from cocarry_env.envs.registry import make
from cocarry_env.errors import ActionError, ConfigError, UnknownNameError
from cocarry_env.loop import compiled as fast_loop
from controllers.policies import ACIPolicy, make_policy


def test_scaling_clips_to_one_and_multiplies_by_the_envs_bounds():
    a = np.array([[0.5, -2.0, 1.0], [np.inf, -0.25, 0.0]])
    np.testing.assert_array_equal(scale_actions(a), [[0.25, -0.5, 0.5], [0.5, -0.125, 0.0]])
    assert V_D_LIMIT == 0.5 and OMEGA_D_LIMIT == 1.0
    np.testing.assert_array_equal(action_bounds(True), [0.5] * 3 + [1.0] * 3)
    np.testing.assert_array_equal(scale_actions(np.full(6, -3.0), angular=True), -action_bounds(True))
    np.testing.assert_array_equal(scale_actions([1.0, 0.5, 0.0], bound=0.2), [0.2, 0.1, 0.0])
    obs, act = learner_spaces(make("straps", max_cycles=1).observation_space("moca_0"), angular=True)
    assert obs.dtype == np.float32 and act.dtype == np.float32 and act.shape == (6,)
    assert act.low.min() == -1.0 and act.high.max() == 1.0


def test_a_learner_among_aci_robots_acts_on_its_own_aci_and_the_others_run_theirs():
    env = make("straps", max_cycles=4, **scenarios.smoke_overrides())
    team = LearnerActions(env, "kairos_1", residual=True)
    assert list(team.others) == ["moca_0"] and isinstance(team.others["moca_0"], ACIPolicy)
    team.reset(seed=3)
    own = make_policy("aci", env.dt, env.config.control_for("kairos_1"))
    other = make_policy("aci", env.dt, env.config.control_for("moca_0"))
    for a in ([0.2, -0.4, 1.5], [-1.0, 0.0, 0.3]):  # the second clipped, after a step
        obs = team.obs
        want_own = own.act(obs["kairos_1"]) + scale_actions(a)
        want_other = other.act(obs["moca_0"])
        actions = team.actions(np.array(a))
        np.testing.assert_array_equal(actions["kairos_1"], want_own)
        np.testing.assert_array_equal(actions["moca_0"], want_other)
        team.obs = env.step(actions)[0]


def test_bad_learners_and_actions_are_refused_with_the_valid_names():
    env = make("straps", max_cycles=2, **scenarios.smoke_overrides())
    with pytest.raises(UnknownNameError, match="learner 'ur_3' is not in the team; agents: moca_0, kairos_1"):
        LearnerActions(env, "ur_3")
    with pytest.raises(ConfigError, match="distinct agents"):
        LearnerActions(env, ["moca_0", "moca_0"])
    with pytest.raises(UnknownNameError, match=r"others given for \['moca_0'\]"):
        LearnerActions(env, "moca_0", others={"moca_0": ACIPolicy(env.dt)})
    team = LearnerActions(env)
    with pytest.raises(ActionError, match="call reset"):
        team.actions(np.zeros((2, 3)))
    team.reset(seed=0)
    with pytest.raises(ActionError, match=r"shape \(3,\), expected \(2, 3\)"):
        team.actions(np.zeros(3))
    with pytest.raises(ActionError, match=r"NaN at \[\[1, 2\]\]"):
        team.actions([[0.0, 0.0, 0.0], [0.0, 0.0, np.nan]])


def _check_against_singles(batch, batched, singles, *, steps, width, seed):
    """Copy k of ``batched`` reset with seed k acts as the one-env adapter ``singles[k]`` for
    the same random learned actions (to the compiled policies' 1e-12); the last actions."""
    batched.reset(seed=list(range(len(singles))))
    for k, team in enumerate(singles):
        team.reset(seed=k)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        learned = rng.uniform(-1.2, 1.2, (len(singles), width))
        u = batched.actions(learned)
        for k, team in enumerate(singles):
            want = team.actions(learned[k])
            np.testing.assert_allclose(u[k], [want[a] for a in batch.agents], rtol=0, atol=1e-12)
            team.obs = team.env.step(want)[0]
        batched.obs = batch.step(u)[0]
    return u


@pytest.mark.skipif(not fast_loop.available(), reason="the compiled loop is not built")
def test_the_batched_adapter_gives_the_one_env_adapters_actions():
    """Copy k of a batch, its ACIs compiled, acts as one env reset with seed k through the
    Python ACIs (to the compiled policies' 1e-12), residual learner and ACI robot alike."""
    from cocarry_env.envs.batched import BatchedCoCarryEnv

    over = {**scenarios.smoke_overrides(), "max_cycles": 6}
    batch = BatchedCoCarryEnv("straps", 2, num_threads=1, autoreset_mode="next_step", **over)
    batched = BatchedLearnerActions(batch, "moca_0", residual=True)
    singles = [LearnerActions(make("straps", **over), "moca_0", residual=True) for _ in range(2)]
    _check_against_singles(batch, batched, singles, steps=5, width=3, seed=1)
    with pytest.raises(ActionError, match=r"shape \(2, 2, 3\), expected \(2, 1, 3\) or \(2, 3\)"):
        batched.actions(np.zeros((2, 2, 3)))
    batch.close()


def test_the_sb3_team_stepper_learns_in_the_angular_mode_on_aci_rot():
    """TeamStepper (SharedPolicyVecEnv's copies) with twist_angular: 6-D actions, and a zero
    residual is every robot on aci_rot, as the plain env runs it."""
    pytest.importorskip("stable_baselines3")
    from cocarry_env.envs.agents import resolve_policies
    from training.env_spec import EnvSpec
    from training.vec_env import TeamStepper

    over = (("action_mode", "twist_angular"), ("max_cycles", 5))
    stepper = TeamStepper(EnvSpec(scenario="closet", overrides=over, randomisation=None), residual=True)
    assert stepper.action_space.shape == (6,)
    obs, _ = stepper.reset(seed=2)
    env = make("closet", **dict(over))
    policies = resolve_policies(env, None)
    ref, _ = env.reset(seed=2)
    for _ in range(4):
        np.testing.assert_array_equal(obs, np.stack([ref[a] for a in env.possible_agents]).astype(np.float32))
        obs, *_ = stepper.step(np.zeros((2, 6)))
        ref, *_ = env.step({a: p.act(ref[a]) for a, p in policies.items()})
    stepper.close()


class _StackedEnvs:
    """A stand-in for a twist_angular BatchedCoCarryEnv (which another change brings): n
    CoCarryEnvs stepped one by one behind the batch's attributes, no autoreset."""

    autoreset_mode = "disabled"

    def __init__(self, envs):
        self.envs = envs
        first = envs[0]
        self.agents, self.config, self.dt = list(first.possible_agents), first.config, first.dt
        self.n_envs, self.n_agents, self.obs_dim = len(envs), len(self.agents), first.obs_size
        self.single_observation_space = first.observation_space(self.agents[0])
        self.resetting = np.zeros(self.n_envs, dtype=bool)

    def _stack(self, obs):
        return np.stack([[o[a] for a in self.agents] for o in obs])

    def reset(self, seed, options=None):
        return self._stack([e.reset(seed=s)[0] for e, s in zip(self.envs, seed, strict=True)]), {}

    def step(self, actions):
        out = [e.step(dict(zip(self.agents, u, strict=True)))
               for e, u in zip(self.envs, actions, strict=True)]
        ended = np.array([bool(o[2][self.agents[0]]) for o in out])
        return self._stack([o[0] for o in out]), None, ended, ended, {}


@pytest.mark.skipif(not fast_loop.available(), reason="the compiled loop is not built")
@pytest.mark.parametrize("real_batch", [False, True])
def test_the_batched_adapter_runs_compiled_aci_rot_in_the_angular_mode(real_batch):
    """With twist_angular the batched adapter's other robots and residuals are compiled
    aci_rot slots, its actions 6 wide: the one-env adapter's (Python aci_rot), to 1e-12, over
    single envs stacked and over the batched env (its compiled bookkeeping)."""
    from cocarry_env.envs.batched import BatchedCoCarryEnv

    over = {"action_mode": "twist_angular", "max_cycles": 8}
    batch = (BatchedCoCarryEnv("closet", 2, num_threads=1, **over) if real_batch
             else _StackedEnvs([make("closet", **over) for _ in range(2)]))
    batched = BatchedLearnerActions(batch, "moca_0", residual=True)
    assert batched.action_space.shape == (6,) and batched._aci.names == ("aci_rot",) * 4
    singles = [LearnerActions(make("closet", **over), "moca_0", residual=True) for _ in range(2)]
    u = _check_against_singles(batch, batched, singles, steps=6, width=6, seed=2)
    assert u.shape == (2, 2, 6) and np.abs(u[:, :, 5]).max() > 0  # omega_d did move
