"""The laser scanner in the batched env's compiled bookkeeping (``cocarry_env/loop/book_lidar.hpp``).

The C++ scan (``mj_multiRay`` called from the Book) against :meth:`LaserScanner.scan` on the
obstacle scenes, its points against what the controller gets from ``points_world``, and the
batch's episodes with a noisy scanner and base avoidance against ``make(...)`` single envs
(same seeds and actions, 1e-9) through a next-step autoreset.
"""

from __future__ import annotations

import numpy as np
import pytest

from cocarry_env.envs.batched import BatchedCoCarryEnv
from cocarry_env.envs.observations import obstacle_reach
from cocarry_env.envs.registry import make
from cocarry_env.loop import compiled as fast_loop
from cocarry_env.paths.paper import PathConfig
from cocarry_env.scenarios import OBSTACLE_SCENARIOS
from cocarry_env.sensing.lidar import LaserConfig, LaserScanner
from cocarry_env.sensing.mocap import MocapConfig
from cocarry_env.world.scene import HumanConfig
from controllers.observation import OBS_SLICES

pytestmark = pytest.mark.skipif(not fast_loop.available(),
                                reason=f"compiled loop not built: {fast_loop.IMPORT_ERROR}")

# Backwards into the obstacle's way, fast enough that the dampers bind within a short test.
BACKWARDS = {"human": HumanConfig(path=PathConfig(backwards=1.4, sideways=0.0, down=0.0, up=0.0, speed=0.4,
                                                  start_delay=0.2, end_hold=0.0)),
             "settle_time": 0.5, "mocap": MocapConfig()}
TEAM = "kairos,moca"  # Kairos's damper rows in the pillar's way, MOCA's projection behind


def _drive(rng, n_envs, n_agents):
    return np.array([-0.4, 0.0, 0.0]) + rng.normal(0.0, 0.05, (n_envs, n_agents, 3))


@pytest.mark.parametrize("scenario", OBSTACLE_SCENARIOS)
def test_compiled_scan_is_the_laser_scanners_scan(scenario):
    """Every scan the Book casts (ranges, origin, beam directions, the obstacle points handed
    to the controller) is what LaserScanner.scan and points_world give on the same state."""
    lidar = LaserConfig(noise_std=0.0, rate=50.0)
    batch = BatchedCoCarryEnv(scenario, 1, num_threads=1, team=TEAM, lidar=lidar, **BACKWARDS)
    assert batch.bookkeeping == "compiled"
    env = batch.envs[0]
    batch.reset(seed=0)
    reference = [LaserScanner(env.model, sc._body, sc._yaw, lidar) for sc in env.observation_writer.scanners]
    rng = np.random.default_rng(0)
    scans = hits = 0
    for _ in range(40):
        due = [float(sc._due[0]) for sc in env.observation_writer.scanners]
        obs, *_ = batch.step(_drive(rng, 1, batch.n_agents))
        for i, (sc, ref) in enumerate(zip(env.observation_writer.scanners, reference, strict=True)):
            np.testing.assert_array_equal(obs[0, i, env.task.lidar_start:], sc.ranges)
            if sc._due[0] == due[i]:
                continue  # no scan this step: the ranges are held
            scans += 1
            np.testing.assert_allclose(sc.ranges, ref.scan(env.model, env.data), rtol=0, atol=1e-9)
            np.testing.assert_allclose(sc._vec, ref._vec, rtol=0, atol=1e-12)
            np.testing.assert_array_equal(sc._origin, ref._origin)
            ctrl = env.controllers[i]
            want = ref.points_world(obstacle_reach(ctrl))
            np.testing.assert_allclose(ctrl._obstacles.view, want, rtol=0, atol=1e-9)
            hits += int((sc.ranges < lidar.range_max).sum())
    assert scans >= 2 * 18 and hits > 0  # 50 Hz over 0.4 s for two robots; the obstacle is seen


def test_batch_with_a_noisy_scanner_runs_the_single_envs_episodes():
    """The compiled bookkeeping with the default scanner (its range noise drawn from each
    scanner's own stream at the reset) and base avoidance binding gives CoCarryEnv's episodes
    to 1e-9, through a truncation, the next-step autoreset and the next episode."""
    over = {**BACKWARDS, "max_cycles": 250}
    batch = BatchedCoCarryEnv("closet_pillar", 2, num_threads=2, team=TEAM, **over)
    assert (batch.bookkeeping, batch.bookkeeping_reason) == ("compiled", None)
    assert batch.config.lidar.noise_std > 0
    singles = [make("closet_pillar", team=TEAM, bookkeeping="python", **over) for _ in range(2)]
    agents = batch.agents
    obs, _ = batch.reset(seed=[5, 6])
    for k, env in enumerate(singles):
        first = env.reset(seed=5 + k)[0]
        np.testing.assert_allclose(obs[k], np.stack([first[a] for a in agents]), rtol=0, atol=1e-9)
    rng = np.random.default_rng(0)
    for episode in range(2):
        for _ in range(over["max_cycles"] if episode == 0 else 20):
            a = _drive(rng, 2, len(agents))
            obs, rew, term, trunc, extra = batch.step(a)
            for k, env in enumerate(singles):
                o, r, te, tr, inf = env.step({ag: a[k, j] for j, ag in enumerate(agents)})
                np.testing.assert_allclose(obs[k], np.stack([o[ag] for ag in agents]), rtol=0, atol=1e-9)
                np.testing.assert_allclose(rew[k], [r[ag] for ag in agents], rtol=0, atol=1e-9)
                assert (term[k], trunc[k]) == (te[agents[0]], tr[agents[0]])
                for j, ag in enumerate(agents):
                    for key, part in extra["reward_parts"].items():
                        assert part[k, j] == pytest.approx(inf[ag][key], abs=1e-9), key
        if episode == 0:
            assert trunc.all()
            ticks = [env.controllers[0].damper_ticks for env in batch.envs]
            assert ticks == [env.controllers[0].damper_ticks for env in singles] and min(ticks) > 0
            obs, rew, term, trunc, _ = batch.step(np.zeros((2, len(agents), 3)))  # next-step autoreset
            assert not (term | trunc).any() and (rew == 0).all()
            for k, env in enumerate(singles):
                first = env.reset()[0]
                np.testing.assert_allclose(obs[k], np.stack([first[a] for a in agents]), rtol=0, atol=1e-9)


def test_the_scanners_noise_has_its_own_stream():
    """The scans' noise shifts no other model's draws: with the scanner noisy or noise-free, the
    env's generator and the motion capture's noise (its velocity entries) are the same; the
    noise itself differs per seed and repeats per seed."""
    still = {"settle_time": 0.3, "mocap": MocapConfig(noise_std=0.01), "max_cycles": 20,
             "human": HumanConfig(path=PathConfig(backwards=0.1, sideways=0.0, down=0.0, up=0.0))}
    envs = {std: make("closet_pillar", team=TEAM, lidar=LaserConfig(noise_std=std), **still)
            for std in (0.0, 0.05)}
    runs = {}
    for std, env in envs.items():
        rows = []
        for seed in (1, 1, 2):
            obs, _ = env.reset(seed=seed)
            rows.append((np.stack([obs[a] for a in env.possible_agents]), env.np_random.bit_generator.state))
        runs[std] = rows
    start, vh = envs[0.0].task.lidar_start, OBS_SLICES["v_h_world"]
    for (quiet, q_state), (noisy, n_state) in zip(runs[0.0], runs[0.05], strict=True):
        np.testing.assert_array_equal(noisy[:, vh], quiet[:, vh])
        assert n_state == q_state
        assert np.abs(noisy[:, start:] - quiet[:, start:]).max() > 0.0
    (a, _), (b, _), (c, _) = runs[0.05]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[:, start:], c[:, start:])


def test_scanners_on_robots_that_do_not_avoid_run_the_single_envs_episodes():
    """Scanners whose returns only reach the rows (no avoidance), at a rate that does not divide
    the policy's, with noise: the compiled bookkeeping's episodes are CoCarryEnv's to 1e-9
    (observations, rewards, flags, reasons, reward parts, clip counts), through the next-step
    autoreset."""
    from test_vector import COMPILED, _run_against, _stack

    over = {**COMPILED, "lidar": LaserConfig(rate=30.0, noise_std=0.05, n_beams=36), "max_cycles": 80}
    batch = BatchedCoCarryEnv("straps", 2, num_threads=2, team="moca,kairos", **over)
    assert batch.bookkeeping == "compiled" and all(c.avoidance is None for c in batch.envs[0].controllers)
    singles = [make("straps", team="moca,kairos", bookkeeping="python", **over) for _ in range(2)]
    obs, _ = batch.reset(seed=[3, 4])
    for k, env in enumerate(singles):
        np.testing.assert_allclose(obs[k], _stack(env.reset(seed=3 + k)[0], batch.agents), rtol=0, atol=1e-9)
    start = batch.envs[0].task.lidar_start
    assert (obs[:, :, start:] < over["lidar"].range_max).any()  # the team and the load are in sight
    steps, _, trunc = _run_against(batch, singles)
    assert trunc.all() and steps == over["max_cycles"]
    obs, *_ = batch.step(np.zeros((2, batch.n_agents, 3)))  # next-step autoreset
    for k, env in enumerate(singles):
        np.testing.assert_allclose(obs[k], _stack(env.reset()[0], batch.agents), rtol=0, atol=1e-9)
    _run_against(batch, singles, seed=1)


@pytest.mark.parametrize("rate", [30.0, 40.0, 1000.0])
def test_an_episodes_noise_draws_cover_its_scans_and_no_more(rate):
    """One row per scan the schedule can take in the episode (at most one per update, at least a
    period apart), plus two: a 1 kHz scanner at a 100 Hz policy draws per step, not per ms."""
    env = make("straps", team="moca", settle_time=0.0, lidar=LaserConfig(rate=rate))
    env.reset(seed=0)
    sc = LaserScanner(env.model, env.model.body("moca_0/base_link").id, int(env.robots[0].qpos_idx[2]),
                      LaserConfig(rate=rate))
    sc.reset(np.random.default_rng(0))
    duration, dt = 3.0, env.dt
    sc.update(env.model, env.data, 0.0)  # the reset's scan
    rows = len(sc.noise_draws(duration, dt))
    scans = sum(sc.update(env.model, env.data, k * dt) for k in range(1, round(duration / dt) + 1))
    assert scans <= rows <= scans + 3
