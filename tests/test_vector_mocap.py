"""The batched env's compiled bookkeeping with the whole motion-capture model (dropouts,
freezes, yaw-rate noise) and the ACI's angular extension (``action_mode="twist_angular"``),
against CoCarryEnv's episodes at 1e-9; and the fault windows it takes at the reset."""

from __future__ import annotations

import numpy as np
import pytest
from test_vector import COMPILED, _run_against, _stack

from cocarry_env.envs.actions import OMEGA_D_LIMIT, BatchedLearnerActions
from cocarry_env.envs.batched import BatchedCoCarryEnv
from cocarry_env.envs.book import episode_book as batched_book
from cocarry_env.envs.registry import make
from cocarry_env.errors import ActionError
from cocarry_env.loop import compiled as fast_loop
from cocarry_env.sensing.mocap import MocapConfig, MotionCapture
from controllers.observation import ANGULAR_OBS_SLICES, OBS_SLICES

pytestmark = pytest.mark.skipif(not fast_loop.available(),
                                reason=f"compiled loop not built: {fast_loop.IMPORT_ERROR}")

# Faults frequent and long enough to meet several of each in the 2.3 s episode.
DROPOUTS = MocapConfig(noise_std=0.01, dropout_rate=3.0, dropout_duration=(0.05, 0.3))
FREEZES = MocapConfig(noise_std=0.01, freeze_rate=3.0, freeze_duration=(0.05, 0.3))
BOTH = MocapConfig(noise_std=0.01, dropout_rate=2.0, freeze_rate=2.0, dropout_duration=(0.02, 0.2),
                   freeze_duration=(0.02, 0.2), latency=0.03, rate=60.0)
YAW_NOISE = MocapConfig(yaw_rate_noise_std=0.05, dropout_rate=1.0, freeze_rate=1.0)


def _angular_actions(rng, n_envs, n_agents):
    # Some beyond both bounds: the clip and its count cover omega_d too.
    v = rng.uniform(-0.6, 0.6, (n_envs, n_agents, 3)) * rng.uniform(0, 1, (n_envs, 1, 1)) ** 2
    w = rng.uniform(-1.3, 1.3, (n_envs, n_agents, 3)) * OMEGA_D_LIMIT * rng.uniform(0, 1, (n_envs, 1, 1)) ** 3
    return np.concatenate([v, w], axis=2)


def _check_episodes(scenario, team, over, *, actions=None, options=None, bookkeeping="compiled"):
    """Batch of 2 (the compiled bookkeeping, or the Python reference) vs single envs: the
    reset, an episode, the next-step autoreset through it, and a second episode."""
    batch = BatchedCoCarryEnv(scenario, 2, num_threads=2, team=team, bookkeeping=bookkeeping, **over)
    assert batch.bookkeeping == bookkeeping
    singles = [make(scenario, team=team, bookkeeping="python", **over) for _ in range(2)]
    obs, _ = batch.reset(seed=[5, 6], options=options)
    for k, env in enumerate(singles):
        o, _ = env.reset(seed=5 + k, options=options)
        np.testing.assert_allclose(obs[k], _stack(o, batch.agents), rtol=0, atol=1e-9)
    steps, _, trunc = _run_against(batch, singles, actions=actions)
    assert trunc.all() and steps > 10
    obs, rew, term, trunc, _ = batch.step(np.zeros((2, batch.n_agents, len(batch.action_bound))))
    assert not (term | trunc).any() and (rew == 0).all()
    for k, env in enumerate(singles):
        o, _ = env.reset(options=options)  # the batch's autoreset takes the copy's last options
        np.testing.assert_allclose(obs[k], _stack(o, batch.agents), rtol=0, atol=1e-9)
    _run_against(batch, singles, seed=1, actions=actions)
    return batch, singles


@pytest.mark.parametrize("mocap", [DROPOUTS, FREEZES, BOTH, YAW_NOISE],
                         ids=["dropouts", "freezes", "both", "yaw_rate_noise"])
def test_compiled_bookkeeping_runs_the_faulty_motion_capture(mocap):
    """Dropouts (nothing arrives, the age grows), freezes (the last measured sample repeats),
    both, and the yaw-rate channel's noise: CoCarryEnv's episodes at 1e-9, through an autoreset."""
    _check_episodes("straps", "moca", {**COMPILED, "mocap": mocap})


def test_dropouts_show_in_the_age_and_freezes_do_not():
    """The faults are really met in these episodes (so the parity above is not vacuous): a
    dropout lets the reported age grow past the latency; a freeze keeps it small."""
    age_at = OBS_SLICES["v_h_age"].start
    for mocap, grows in ((DROPOUTS, True), (FREEZES, False)):
        batch = BatchedCoCarryEnv("straps", 1, num_threads=1, team="moca", **{**COMPILED, "mocap": mocap})
        batch.reset(seed=5)
        ages = [batch.step(np.zeros((1, 1, 3)))[0][0, 0, age_at] for _ in range(150)]
        assert (max(ages) > mocap.latency + 0.04) == grows, max(ages)


def test_a_mocap_reset_option_with_faults_runs_compiled():
    """A ``mocap`` reset option with faults and yaw-rate noise on a batch built fault-free:
    the compiled bookkeeping takes it (it refused it before)."""
    _check_episodes("straps", "moca", COMPILED, options={"mocap": BOTH})


@pytest.mark.parametrize(("scenario", "team", "mocap", "bookkeeping"), [
    ("closet", "moca,kairos", MocapConfig(), "compiled"),
    ("closet", "kairos", YAW_NOISE, "compiled"),
    ("straps_turn", "moca,kairos", YAW_NOISE, "compiled"),  # the torso turns: the angular ACI's case
    ("closet", "moca", YAW_NOISE, "python"),  # the reference takes it too
])
def test_the_batch_runs_the_angular_extension(scenario, team, mocap, bookkeeping):
    """``action_mode="twist_angular"``: actions [v_d, omega_d] clipped and counted, omega_d into
    the ticks, and the angular entries (wrist torque, reported yaw rate with its noise and
    faults, lever, tare) in the rows: CoCarryEnv's episodes at 1e-9, on a path that turns too."""
    over = {**COMPILED, "mocap": mocap, "action_mode": "twist_angular"}
    batch, singles = _check_episodes(scenario, team, over, actions=_angular_actions, bookkeeping=bookkeeping)
    assert batch.obs_dim == singles[0].obs_size and batch.single_action_space.shape == (6,)
    batch.reset(seed=5)
    rng = np.random.default_rng(2)
    tau = [batch.step(_angular_actions(rng, 2, batch.n_agents))[0][:, :, ANGULAR_OBS_SLICES["tau_ee_world"]]
           for _ in range(30)]
    assert np.abs(tau).max() > 1e-2  # the entries compared above are live, not zeros [N m]


def test_faults_scheduled_after_the_reset_reach_the_compiled_bookkeeping():
    """Scripted faults (MotionCapture.schedule_dropout, freeze) scheduled on a copy's motion
    capture after its reset, some after its first steps: the batch runs the Python reference's
    episode, and the copy's ``mocap`` then reads what the compiled one delivered."""
    over = {**COMPILED, "mocap": MocapConfig(latency=0.03, rate=60.0)}
    batch = BatchedCoCarryEnv("straps", 1, num_threads=1, team="moca", **over)
    single = make("straps", team="moca", bookkeeping="python", **over)
    batch.reset(seed=0)
    single.reset(seed=0)
    for m in (batch.envs[0].mocap, single.mocap):
        m.schedule_dropout(0.3, 0.25)
        m.freeze(0.8, 0.3)
    for _ in range(5):  # 50 ms in, then one more of each, overlapping
        batch.step(np.zeros((1, 1, 3)))
        single.step({single.agents[0]: np.zeros(3)})
    for m in (batch.envs[0].mocap, single.mocap):
        m.freeze(0.9, 0.5)
        m.schedule_dropout(1.5, 0.2)
    mocaps = []
    for k in range(150):
        obs, *_ = batch.step(np.zeros((1, 1, 3)))
        single_obs, *_ = single.step({single.agents[0]: np.zeros(3)})
        np.testing.assert_allclose(obs[0, 0], single_obs[single.possible_agents[0]], atol=1e-9)
        if k in (35, 95, 155 - 6):  # in the first dropout, the freezes, the second dropout
            mocaps.append([(m.age, m.sample_time, m.fresh, *m.reported_velocity)
                           for m in (batch.envs[0].mocap, single.mocap)])
    for compiled, python in mocaps:
        np.testing.assert_allclose(compiled, python, atol=1e-9)
    assert max(python[0] for _, python in mocaps) > 0.1  # a dropout's stale sample was read [s]


def test_a_fault_scheduled_on_one_copy_reaches_that_copys_bookkeeping_only():
    """A dropout scheduled mid-episode on copy 1's motion capture, while every copy runs: copy 1
    then runs its Python reference's episode with the dropout, copy 0 its own without."""
    over = {**COMPILED, "mocap": MocapConfig(latency=0.03, rate=60.0)}
    batch = BatchedCoCarryEnv("straps", 2, num_threads=1, team="moca", **over)
    singles = [make("straps", team="moca", bookkeeping="python", **over) for _ in range(2)]
    batch.reset(seed=0)
    for k, env in enumerate(singles):
        env.reset(seed=k)
    ages = []
    for step in range(90):
        if step == 20:
            for m in (batch.envs[1].mocap, singles[1].mocap):
                m.schedule_dropout(0.3, 0.3)
        obs, *_ = batch.step(np.zeros((2, 1, 3)))
        for k, env in enumerate(singles):
            o, *_ = env.step({"moca_0": np.zeros(3)})
            np.testing.assert_allclose(obs[k, 0], o["moca_0"], atol=1e-9, err_msg=f"step {step} copy {k}")
        ages.append([batch.envs[k].mocap.age for k in range(2)])
    ages = np.array(ages)
    # copy 1's samples went stale, copy 0's did not [s]
    assert ages[:, 1].max() > 0.25 > 0.05 > ages[:, 0].max()


def test_the_angular_batch_refuses_translational_actions_and_learners():
    batch = BatchedCoCarryEnv("closet", 1, num_threads=1, team="moca",
                              **{**COMPILED, "action_mode": "twist_angular"})
    batch.reset(seed=0)
    with pytest.raises(ActionError, match=r"expected \(1, 1, 6\) \(n_envs, n_agents, 6: v_d, omega_d\)"):
        batch.step(np.zeros((1, 1, 3)))
    learners = BatchedLearnerActions(batch)  # the others' and the residuals' ACIs: compiled aci_rot
    assert learners.action_space.shape == (6,)


@pytest.mark.parametrize("config", [BOTH, YAW_NOISE])
def test_the_fault_windows_are_the_ones_the_model_meets(config):
    """MotionCapture.fault_windows at the reset lists the windows the lazily drawing model then
    meets sample by sample, and takes nothing from its streams (a model that lists them
    delivers what one that did not delivers)."""
    dt, duration = 1e-3, 6.0
    listed, plain, probe = (MotionCapture(config, dt) for _ in range(3))
    for m in (listed, plain, probe):
        m.reset(np.random.default_rng(7), t0=0.0, v0=np.zeros(3))
    windows = listed.fault_windows(duration)
    again = listed.fault_windows(duration)
    for kind, faults in (("dropouts", probe._dropouts), ("freezes", probe._freezes)):
        w = windows[kind]
        np.testing.assert_array_equal(w["random"], again[kind]["random"])
        assert len(w["random"]) > 3 and w["horizon"] > duration and len(w["scripted"]) == 0
        assert (np.diff(w["random"].ravel()) >= 0).all()  # sorted and disjoint
        times = np.arange(1, int(duration / dt)) * dt
        inside = ((w["random"][:, 0] <= times[:, None] + faults.tol)
                  & (times[:, None] + faults.tol < w["random"][:, 1])).any(axis=1)
        met = np.array([faults.active(t) for t in times])  # the model's own, lazy draws
        np.testing.assert_array_equal(met, inside)
        assert 0.05 < inside.mean() < 0.95
    rng = np.random.default_rng(3)
    for k in range(1, 3000):
        v = rng.normal(size=3)
        for m in (listed, plain):
            m.observe(k * dt, v, yaw_rate=float(v[0]))
        np.testing.assert_array_equal(listed.reported_velocity, plain.reported_velocity)
        assert listed.reported_yaw_rate == plain.reported_yaw_rate and listed.age == plain.age


def test_angular_training_is_batched_too():
    """Shared-mode training batches both twist modes (the learner adapter runs compiled aci_rot);
    joint actuator commands are not batchable."""
    from training.env_spec import EnvSpec

    assert EnvSpec(scenario="closet").batchable()
    assert EnvSpec(scenario="closet", overrides={"action_mode": "twist_angular"}).batchable()
    assert not EnvSpec(scenario="closet", overrides={"action_mode": "joint"}).batchable()


def test_a_book_whose_fault_windows_run_out_raises_instead_of_running_on():
    """The compiled model never guesses windows it was not given: a book drawn for less than
    the episode raises (a bug, not the physics: the batch needs reset()), naming the cause."""
    batch = BatchedCoCarryEnv("straps", 1, num_threads=1, team="moca",
                              **{**COMPILED, "mocap": MocapConfig(dropout_rate=1.0)})
    batch.reset(seed=0)
    env = batch.envs[0]
    book = batched_book(env)
    book["faults"]["dropouts"]["horizon"] = 0.05  # [s] as if drawn for the first 50 ms only
    env.inner_loop.set_book(book)
    batch.step(np.zeros((1, 1, 3)))  # 0.01 s
    with pytest.raises(RuntimeError, match="the episode's fault windows are used up"):
        for _ in range(10):
            batch.step(np.zeros((1, 1, 3)))
    with pytest.raises(ActionError, match="call reset"):
        batch.step(np.zeros((1, 1, 3)))
