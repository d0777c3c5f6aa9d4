"""The batched env runs CoCarryEnv's episodes, copy by copy, over C++ threads."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from make_golden import GOLDEN_OVERRIDES
from test_fast_loop import _TOY_XML

from cocarry_env.config.env import RewardConfig
from cocarry_env.envs.batched import BatchedCoCarryEnv
from cocarry_env.envs.registry import make
from cocarry_env.errors import ActionError, ConfigError, SimulationError
from cocarry_env.loop import compiled as fast_loop
from cocarry_env.paths.paper import PathConfig
from cocarry_env.paths.waypoints import Waypoint, WaypointPathConfig
from cocarry_env.scenarios import build_config
from cocarry_env.sensing.lidar import LaserConfig
from cocarry_env.sensing.mocap import MocapConfig
from cocarry_env.sensing.wrist import WristSensorConfig
from cocarry_env.task.randomization import Randomisation
from cocarry_env.world.scene import HumanConfig

pytestmark = pytest.mark.skipif(not fast_loop.available(),
                                reason=f"compiled loop not built: {fast_loop.IMPORT_ERROR}")

# A short path (2.3 s with its end hold) whose episodes end by truncation within the test.
SHORT = {**GOLDEN_OVERRIDES, "settle_time": 0.3}
INFO_KEYS = ("f_ee", "p_ee", "p_h", "v_adm", "reward_alignment", "reward_force", "limit_violations",
             "termination_reason", "actions_clipped")


def _actions(rng, n_envs, n_agents):
    # Some beyond V_D_LIMIT: the clip and its count are part of the contract.
    return rng.uniform(-0.6, 0.6, (n_envs, n_agents, 3)) * rng.uniform(0, 1, (n_envs, 1, 1)) ** 2


def _stack(obs, agents):
    return np.stack([obs[a] for a in agents])


def _assert_info_close(batch_info, info):
    for key in INFO_KEYS:
        b, s = batch_info[key], info[key]
        if isinstance(s, (dict, str)) or s is None:
            assert b == s, key
        else:
            np.testing.assert_allclose(b, s, rtol=0, atol=1e-9, err_msg=key)


def _run_against(batch, singles, seed=0, actions=None):
    """Step the batch and the single envs with the same random actions until every copy's
    episode ends, asserting the same observations, rewards, flags, reasons, reward parts and
    clip counts (and infos, when the batch has them), to 1e-9; ``actions(rng, n_envs,
    n_agents)`` draws them (default: twist actions). Returns the steps, the last termination
    and truncation flags."""
    agents = batch.agents
    rng = np.random.default_rng(seed)
    ended = np.zeros(len(singles), bool)
    steps = 0
    while not ended.all():
        a = (actions or _actions)(rng, len(singles), len(agents))
        obs, rew, term, trunc, extra = batch.step(a)
        steps += 1
        for k, env in enumerate(singles):
            if ended[k]:
                continue
            o, r, te, tr, inf = env.step({ag: a[k, j] for j, ag in enumerate(agents)})
            np.testing.assert_allclose(obs[k], _stack(o, agents), rtol=0, atol=1e-9)
            np.testing.assert_allclose(rew[k], [r[ag] for ag in agents], rtol=0, atol=1e-9)
            assert (term[k], trunc[k]) == (te[agents[0]], tr[agents[0]])
            assert extra["termination_reason"][k] == inf[agents[0]]["termination_reason"]
            for j, ag in enumerate(agents):
                assert extra["actions_clipped"][k, j] == inf[ag]["actions_clipped"]
                for key, part in extra["reward_parts"].items():
                    assert part[k, j] == pytest.approx(inf[ag][key], abs=1e-9), key
                if batch.return_infos:
                    _assert_info_close(extra["infos"][k][j], inf[ag])
            ended[k] = te[agents[0]] or tr[agents[0]]
    return steps, term, trunc


@pytest.mark.parametrize("num_threads", [1, 2])
def test_copies_run_the_single_envs_episodes(num_threads):
    """Copy i with seed s and the same actions is CoCarryEnv with seed s, to 1e-9, both robot
    types, randomised per copy (mass, slack, mocap noise), until and past the episode's end
    (next-step autoreset)."""
    # Every draw but the pace (so both copies end on the same step).
    over = {**SHORT, "randomisation": Randomisation(speed_rel=0.0)}
    n = 2
    batch = BatchedCoCarryEnv("straps", n, num_threads=num_threads, team="moca,kairos", infos=True, **over)
    singles = [make("straps", team="moca,kairos", bookkeeping="python", **over) for _ in range(n)]
    agents = batch.agents
    obs, info = batch.reset(seed=[11, 12])
    for k, env in enumerate(singles):
        o, _ = env.reset(seed=11 + k)
        np.testing.assert_allclose(obs[k], _stack(o, agents), rtol=0, atol=1e-9)
        assert batch.envs[k].randomisation_params == env.randomisation_params
    assert singles[0].randomisation_params != singles[1].randomisation_params  # a draw per copy
    steps, _, trunc = _run_against(batch, singles)
    assert trunc.all() and steps > 100  # the short path's end, by truncation
    # next_step: the following step resets the ended copies and ignores their actions.
    obs, rew, term, trunc, _ = batch.step(np.full((n, len(agents), 3), 0.3))
    assert not (term | trunc).any() and (rew == 0).all()
    for k, env in enumerate(singles):
        o, _ = env.reset()  # unseeded: its streams go on, as the batch's autoreset does
        np.testing.assert_allclose(obs[k], _stack(o, agents), rtol=0, atol=1e-9)
    assert batch.times.tolist() == [0.0, 0.0]


@pytest.mark.parametrize("bookkeeping", ["python", "compiled"])
def test_same_step_autoreset_keeps_the_final_observation(bookkeeping):
    over = {**SHORT, "max_cycles": 5, "wrist_sensor": WristSensorConfig(noise_std=0.5)}
    batch = BatchedCoCarryEnv("straps", 2, num_threads=1, team="moca", autoreset_mode="same_step",
                              infos=True, bookkeeping=bookkeeping, **over)
    assert batch.bookkeeping == bookkeeping
    single = make("straps", team="moca", bookkeeping="python", **over)
    batch.reset(seed=4)
    single.reset(seed=4)
    a = np.full((2, 1, 3), 0.05)
    for _ in range(4):
        batch.step(a)
        single.step({"moca_0": a[0, 0]})
    obs, _, term, trunc, extra = batch.step(a)
    o, *_ = single.step({"moca_0": a[0, 0]})
    assert trunc.all() and not term.any() and extra["final_mask"].all()
    np.testing.assert_allclose(extra["final_obs"][0, 0], o["moca_0"], rtol=0, atol=1e-9)
    o, _ = single.reset()
    np.testing.assert_allclose(obs[0, 0], o["moca_0"], rtol=0, atol=1e-9)  # already the next episode
    assert batch.times.tolist() == [0.0, 0.0]
    batch.step(a)  # and it goes on
    assert batch.times.tolist() == pytest.approx([0.01, 0.01])


def test_disabled_autoreset_refuses_a_step_on_an_ended_copy():
    batch = BatchedCoCarryEnv("straps", 1, num_threads=1, team="moca", autoreset_mode="disabled",
                              **{**SHORT, "max_cycles": 2})
    batch.reset()
    a = np.zeros((1, 1, 3))
    batch.step(a)
    assert batch.step(a)[3].all()
    with pytest.raises(ActionError, match=r"copies \[0\] have ended; call reset"):
        batch.step(a)


def test_bad_actions_are_refused_and_change_nothing():
    batch = BatchedCoCarryEnv("straps", 2, num_threads=1, team="moca", **SHORT)
    batch.reset(seed=1)
    before = batch.times
    with pytest.raises(ActionError, match=r"shape \(2, 3\), expected \(2, 1, 3\)"):
        batch.step(np.zeros((2, 3)))
    bad = np.zeros((2, 1, 3))
    bad[1, 0, 2] = np.nan
    with pytest.raises(ActionError, match="copy 1, agent 'moca_0' is not finite"):
        batch.step(bad)
    with pytest.raises(ActionError, match="real numbers"):
        batch.step(np.full((2, 1, 3), "x"))
    assert batch.times.tolist() == before.tolist()
    assert (batch.envs[0]._v_d == 0).all()


def test_the_compiled_action_clip_is_the_bound_and_counts_active_copies_only():
    """BatchRunner.clip_actions: numpy's clip to [-bound, bound], a count per robot whose action
    it moved in the active copies only, and a non-finite entry refused by its flat index with
    nothing written."""
    batch = BatchedCoCarryEnv("straps", 3, num_threads=1, team="moca,kairos", **SHORT)
    runner = fast_loop.BatchRunner([env.inner_loop for env in batch.envs], 1)
    bound = batch.action_bound
    rng = np.random.default_rng(5)
    active = np.array([True, False, True])
    counts = np.zeros((3, 2), dtype=np.int64)
    expected = counts.copy()
    out = np.zeros((3, 2, 3))
    for _ in range(20):
        raw = rng.uniform(-1.5, 1.5, (3, 2, 3)) * bound
        assert runner.clip_actions(raw, bound, active, out, counts) == -1
        np.testing.assert_array_equal(out, np.clip(raw, -bound, bound))
        expected += (np.abs(raw) > bound).any(axis=2) & active[:, None]
        np.testing.assert_array_equal(counts, expected)
    assert expected[0].min() > 0 and expected[1].max() == 0
    raw[2, 1, 0] = np.nan
    before = out.copy()
    assert runner.clip_actions(raw, bound, active, out, counts) == (2 * 2 + 1) * 3
    np.testing.assert_array_equal(out, before)
    np.testing.assert_array_equal(counts, expected)
    # arrays written in place are refused, not converted (a converted copy would drop the writes)
    with pytest.raises(TypeError):
        runner.clip_actions(raw, bound, active, out.astype(np.float32), counts)
    with pytest.raises(TypeError):
        runner.clip_actions(raw, bound, active, out, counts.astype(np.int32))
    batch.reset(seed=0)
    with pytest.raises(TypeError):
        runner.run(1, np.zeros(3, dtype=np.float32), active, True)


@pytest.mark.parametrize("bookkeeping", ["python", "compiled"])
def test_copies_ending_at_different_steps_begin_again_as_their_single_envs(bookkeeping):
    """Next-step autoreset with copy 0's path shorter: the copies' episodes end, and begin again,
    at different steps, and every copy runs its single env's episodes. A non-finite action while
    copy 0 waits for its reset is refused and changes nothing: the copy still waits."""
    quick = PathConfig(backwards=0.05, sideways=0.0, down=0.0, up=0.0, start_delay=0.1, pause=0.0,
                       end_hold=0.0)
    options = [{"path": quick}, None]
    batch = BatchedCoCarryEnv("straps", 2, num_threads=1, team="moca", bookkeeping=bookkeeping, **SHORT)
    singles = [make("straps", team="moca", bookkeeping="python", **SHORT) for _ in range(2)]
    batch.reset(seed=2, options=options)
    for k, env in enumerate(singles):
        env.reset(seed=2 + k, options=options[k])
    rng = np.random.default_rng(0)
    ended, refused = [0, 0], False
    for step in range(400):
        resetting = batch.resetting
        if resetting.any() and not refused:
            # copy 1, running, beyond the bound (a clip were it stepped); copy 0, waiting, not finite
            bad = np.zeros((2, 1, 3))
            bad[1, 0, 0] = 10.0
            bad[0, 0, 1] = np.inf
            times = batch.times
            with pytest.raises(ActionError, match="copy 0, agent 'moca_0' is not finite"):
                batch.step(bad)
            assert batch.resetting.tolist() == resetting.tolist() and batch.times.tolist() == times.tolist()
            refused = True  # (the clip counts: the next steps' against the single envs')
        a = _actions(rng, 2, 1)
        obs, rew, term, trunc, extra = batch.step(a)
        for k, env in enumerate(singles):
            if resetting[k]:  # this step began the copy's next episode (its action unused)
                o, _ = env.reset(options=options[k])
                np.testing.assert_allclose(obs[k, 0], o["moca_0"], rtol=0, atol=1e-9)
                continue
            o, r, te, tr, inf = env.step({"moca_0": a[k, 0]})
            np.testing.assert_allclose(obs[k, 0], o["moca_0"], rtol=0, atol=1e-9, err_msg=f"step {step}")
            assert rew[k, 0] == pytest.approx(r["moca_0"], abs=1e-9)
            assert (term[k], trunc[k]) == (te["moca_0"], tr["moca_0"])
            assert extra["actions_clipped"][k, 0] == inf["moca_0"]["actions_clipped"]
            ended[k] += bool(te["moca_0"] or tr["moca_0"])
    assert refused and ended[0] >= 3 and ended[1] >= 1 and ended[0] > ended[1]


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"n_envs": 0}, "n_envs must be an integer >= 1"),
    ({"num_threads": 0}, "num_threads must be an integer >= 1"),
    ({"autoreset_mode": "later"}, "autoreset_mode must be one of"),
    ({"action_mode": "joint"}, "EnvConfig.action_mode: the batched env takes 'twist' or 'twist_angular'"),
    ({"backend": "python"}, "EnvConfig.backend: the batched env steps the compiled loop"),
])
def test_unsupported_settings_are_refused(kwargs, match):
    kwargs = {"n_envs": 1, "team": "moca", **SHORT, **kwargs}
    with pytest.raises(ConfigError, match=match):
        BatchedCoCarryEnv("straps", **kwargs)


def test_overrides_need_a_scenario_name():
    with pytest.raises(ConfigError, match="go with a scenario name"):
        BatchedCoCarryEnv(build_config("straps", "moca"), 1, settle_time=0.3)


def test_seeds_and_options_per_copy():
    batch = BatchedCoCarryEnv("straps", 2, num_threads=1, team="moca", **SHORT)
    batch.reset(options=[{"object_mass": 3.0}, None])
    masses = [env.object_weight / 9.81 for env in batch.envs]
    assert masses[0] == pytest.approx(3.0, rel=1e-3) and masses[1] != pytest.approx(3.0, rel=1e-3)
    with pytest.raises(ConfigError, match=r"seed: one per copy \(2\), got 3"):
        batch.reset(seed=[1, 2, 3])


def test_a_mujoco_error_in_one_copy_raises_in_the_batch_runner_only():
    """BatchStepper: a copy's MuJoCo error is that copy's exception (the other copy ran), and
    MuJoCo's own error handler is back afterwards."""
    m = mujoco.MjModel.from_xml_string(_TOY_XML)
    datas = [mujoco.MjData(m) for _ in range(2)]
    step, slot = fast_loop._mujoco_addresses()
    loops, times, v_h = [], [], []
    for d in datas:
        loop = fast_loop._fast_loop.FastLoop(step, slot, m._address, d._address, d.qpos, d.qvel, d.ctrl,
                                             m.opt.timestep)
        loop.set_human([0, 1, 2], np.zeros(3), np.zeros(3), [0, 1, 2], np.ones(1))
        loop.set_path([0.0], [0.0], [False], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        loops.append(loop)
        times.append(np.zeros(200))
        v_h.append(np.zeros((200, 3)))
    stepper = fast_loop._fast_loop.BatchStepper(loops, times, v_h, 2)
    t = np.zeros(2)
    failed = stepper.run(200, t, np.array([True, False]), False)
    assert failed == [0] and t[1] == 0.0 and 0.0 <= t[0] < 200 * m.opt.timestep
    with pytest.raises(SimulationError, match="MuJoCo error in mj_step: mj_stackAlloc"):
        stepper.rethrow(0)
    with pytest.raises(mujoco.FatalError):
        for _ in range(200):
            mujoco.mj_step(m, datas[1])


def test_single_agent_vector_env_runs_the_single_agent_envs_episodes():
    """Gymnasium's VectorEnv of the single-agent task (residual learner, the other robot ACI):
    copy k is SingleAgentEnv with seed 5 + k, through its episode's end and the next-step
    autoreset; Gymnasium's vector wrappers take it."""
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    from cocarry_env.envs.batched import SingleAgentVectorEnv
    from cocarry_env.envs.single_agent import SingleAgentEnv

    over = {**SHORT, "max_cycles": 30}
    venv = RecordEpisodeStatistics(SingleAgentVectorEnv("straps", 2, learner="kairos_1", residual=True,
                                                        num_threads=2, **over))
    singles = [SingleAgentEnv("straps", learner="kairos_1", residual=True, **over) for _ in range(2)]
    assert venv.metadata["autoreset_mode"].value == "NextStep"
    obs, _ = venv.reset(seed=5)
    assert obs.shape == (2, venv.unwrapped.single_observation_space.shape[0]) and obs.dtype == np.float32
    assert venv.observation_space.contains(obs)
    want = [env.reset(seed=5 + k)[0] for k, env in enumerate(singles)]
    np.testing.assert_allclose(obs, want, rtol=0, atol=1e-6)
    rng = np.random.default_rng(2)
    for step in range(31):
        a = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(a)
        if step < 30:
            outs = [env.step(a[k]) for k, env in enumerate(singles)]
            np.testing.assert_allclose(obs, [o[0] for o in outs], rtol=0, atol=1e-6)
            np.testing.assert_allclose(rew, [o[1] for o in outs], rtol=0, atol=1e-9)
            assert trunc.tolist() == [o[3] for o in outs]
        else:  # the autoreset step: the next episodes' first observations
            assert not (term | trunc).any()
            np.testing.assert_allclose(obs, [env.reset()[0] for env in singles], rtol=0, atol=1e-6)
    assert trunc.tolist() == [False, False] and venv.episode_count == 2
    venv.close()


@pytest.mark.parametrize("protective_stop", [False, True])
def test_without_infos_the_episodes_are_the_same(protective_stop):
    """infos=False skips only what the infos report; a protective stop still ends the episode."""
    from cocarry_env.sensing.safety import SafetyLimits

    # A 5 N shoulder limit, far below ISO's, so the first pull on the straps trips it.
    limits = SafetyLimits(regions={"back_shoulders": (5.0, 10.0), "hand": (5.0, 10.0)},
                          transient_duration=0.1)
    over = {**SHORT, "safety_limits": limits, "protective_stop": protective_stop, "max_cycles": 250}
    batches = [BatchedCoCarryEnv("straps", 1, num_threads=1, team="moca,kairos", infos=infos,
                                 autoreset_mode="disabled", **over) for infos in (True, False)]
    for batch in batches:
        batch.reset(seed=2)
    reasons = []
    for _ in range(300):
        outs = [batch.step(np.full((1, 2, 3), 0.02)) for batch in batches]
        (o0, r0, te0, tr0, x0), (o1, r1, te1, tr1, x1) = outs
        np.testing.assert_array_equal(o1, o0)
        np.testing.assert_array_equal(r1, r0)
        assert (te1, tr1, x1["termination_reason"]) == (te0, tr0, x0["termination_reason"])
        if te0[0] or tr0[0]:
            reasons = x0["termination_reason"]
            break
    assert reasons == (["protective_stop"] if protective_stop else [None])
    # Both in C++ (the monitor's state is the compiled bookkeeping's, not the copies' Python one).
    assert [b.bookkeeping for b in batches] == ["compiled", "compiled"]


# Noise-free sensing, no infos: the batch's bookkeeping runs in C++ (Book in _fast_loop.cpp).
COMPILED = {**SHORT, "mocap": MocapConfig()}


@pytest.mark.parametrize(("team", "over"), [
    ("moca,kairos", {"randomisation": Randomisation(speed_rel=0.0)}),  # mocap noise drawn per copy
    ("moca", {"mocap": MocapConfig(noise_std=0.01, noise_bandwidth=None, latency=0.0, rate=None)}),
    ("moca", {"policy_hz": 1000, "reward": RewardConfig(smoothness_weight=0.5)}),
    ("kairos", {"human": HumanConfig(path=WaypointPathConfig(waypoints=(
        Waypoint(t=0.0), Waypoint(t=0.8, x=0.1, z=-0.05), Waypoint(t=1.6))))}),
    ("moca", {"drop_height": 0.004}),  # the object sags below the plan: dropped
    ("moca,kairos", {"hardware": "real"}),  # the command path and the wrist filter in every copy
])
def test_compiled_bookkeeping_runs_the_single_envs_episodes(team, over):
    """The C++ bookkeeping (240 Hz motion capture with 20 ms latency, its noise, wrist range, layout and
    clip, drop test against the plan, segment and sampled paths, truncation, reward parts,
    kinematics-only sensing, one dispatch per step) gives CoCarryEnv's episodes to 1e-9."""
    batch, singles = start_compiled_against(team, over)
    steps, term, trunc = _run_against(batch, singles)
    if "drop_height" in over:
        assert term.all() and steps > 1
    else:
        assert trunc.all() and steps > 10
    autoreset_against(batch, singles)
    _run_against(batch, singles, seed=1)  # the compiled state restarts with the episode


def start_compiled_against(team, over):
    """A batch of two copies with the compiled bookkeeping and two single envs of ``COMPILED``
    with ``over``, reset with seeds 3 and 4, their first observations the same to 1e-9."""
    over = {**COMPILED, **over}
    batch = BatchedCoCarryEnv("straps", 2, num_threads=2, team=team, **over)
    assert (batch.bookkeeping, batch.bookkeeping_reason) == ("compiled", None)
    singles = [make("straps", team=team, bookkeeping="python", **over) for _ in range(2)]
    obs, _ = batch.reset(seed=[3, 4])
    for k, env in enumerate(singles):
        np.testing.assert_allclose(obs[k], _stack(env.reset(seed=3 + k)[0], batch.agents), rtol=0, atol=1e-9)
    return batch, singles


def autoreset_against(batch, singles):
    """After every copy ended: the batch's next step resets each copy (next-step autoreset: reward
    0, no flag), to the first observation of the single env's unseeded reset, to 1e-9."""
    obs, rew, term, trunc, _ = batch.step(np.zeros((len(singles), batch.n_agents, 3)))
    assert not (term | trunc).any() and (rew == 0).all()
    for k, env in enumerate(singles):
        np.testing.assert_allclose(obs[k], _stack(env.reset()[0], batch.agents), rtol=0, atol=1e-9)


@pytest.mark.parametrize(("scenario", "over"), [
    ("straps", {"mocap": MocapConfig(dropout_rate=1.0, yaw_rate_noise_std=0.1),
                "action_mode": "twist_angular"}),
    ("straps", {"wrist_sensor": WristSensorConfig(noise_std=0.5)}),
    ("straps", {"protective_stop": True, "lidar": LaserConfig()}),
    ("straps_turn", {}),
    ("closet_pillar", {"team": "moca,kairos"}),  # the dampers' QP in C++ too
])
@pytest.mark.parametrize("infos", [False, True, "arrays"])
def test_nothing_the_batch_takes_leaves_the_compiled_bookkeeping(scenario, over, infos):
    """Every feature runs in C++ (issue 25); the Python bookkeeping is the reference, asked for
    by name, and an unknown one is refused."""
    kw = {"num_threads": 1, "team": "moca", "infos": infos, **COMPILED, **over}
    batch = BatchedCoCarryEnv(scenario, 1, **kw)
    assert (batch.bookkeeping, batch.bookkeeping_reason) == ("compiled", None)
    reference = BatchedCoCarryEnv(scenario, 1, bookkeeping="python", **kw)
    assert (reference.bookkeeping, reference.bookkeeping_reason) == ("python", "asked for")
    with pytest.raises(ConfigError, match=r"bookkeeping must be one of \['compiled', 'python'\]"):
        BatchedCoCarryEnv(scenario, 1, bookkeeping="numba", **kw)


def test_a_failing_controller_in_one_copy_ends_the_whole_batch():
    """A controller bug in one copy (not the physics) is raised, and since the other copies ran
    their ticks unjudged, no copy steps again until reset() (which then works)."""
    from test_fast_loop import _slow_kairos

    # The ideal robot: at rest its bounds do not bind, so the failure comes in the step.
    batch = BatchedCoCarryEnv("closet", 3, num_threads=2, team="kairos", settle_time=0.2, hardware="ideal")
    batch.reset(seed=0)
    # Every tick calls its ProxQP, through Python, where this test makes it fail.
    ctrl = _slow_kairos(batch.envs[1].robots[0], v_max=1e-3, qp_solver="proxqp")

    solve = ctrl.solve_problem_in_buffers

    def broken(*args):
        if armed:
            raise RuntimeError("boom in copy 1")
        return solve(*args)

    armed = False  # not in the reset's settle (another solver setting: settled afresh)
    ctrl.solve_problem_in_buffers = broken
    batch.envs[1].controllers = (ctrl,)
    batch.reset(seed=[5, 6, 7])
    armed = True
    with pytest.raises(RuntimeError, match="boom in copy 1"):
        batch.step(np.full((3, 1, 3), 0.1))
    with pytest.raises(ActionError, match="copy 1 raised RuntimeError .* call reset"):
        batch.step(np.full((3, 1, 3), 0.1))
    batch.envs[1].controllers = (_slow_kairos(batch.envs[1].robots[0], v_max=1e-3),)
    batch.reset(seed=[5, 6, 7])
    obs, *_ = batch.step(np.full((3, 1, 3), 0.1))
    assert np.isfinite(obs).all()


def test_single_agent_vector_env_takes_one_seed_per_copy():
    from cocarry_env.envs.batched import SingleAgentVectorEnv

    venv = SingleAgentVectorEnv("straps", 2, learner="kairos_1", settle_time=0.2)
    obs_list, _ = venv.reset(seed=[3, 4])
    obs_int, _ = venv.reset(seed=3)  # copy k gets 3 + k: the same two episodes
    np.testing.assert_array_equal(obs_list, obs_int)
