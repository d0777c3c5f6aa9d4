"""Base obstacle avoidance on the compiled loop: the same episodes as the Python reference.

The velocity dampers (MOCA's projection, Kairos's CLIK rows; controllers/wbc/avoidance.py)
run in the compiled kernels (controllers/wbc/kernels.hpp) on the obstacle points the env's
scanners hand each controller; these tests run each obstacle scenario on both loops, on a
shortened path, and compare the logs to 1e-9, with the dampers binding.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest

from cocarry_env.envs.parallel import CoCarryEnv
from cocarry_env.episodes.rollout import rollout
from cocarry_env.loop import compiled as fast_loop
from cocarry_env.paths.paper import PathConfig
from cocarry_env.scenarios import OBSTACLE_SCENARIOS, SCENARIO_PRESETS
from controllers.errors import ControllerInputError
from controllers.wbc.avoidance import (
    MAX_OBSTACLE_POINTS,
    AvoidanceConfig,
    AvoidanceLawParameters,
    ObstaclePoints,
)

needs_build = pytest.mark.skipif(not fast_loop.available(),
                                 reason=f"compiled loop not built: {fast_loop.IMPORT_ERROR}")

LOG_FIELDS = ("p_ee", "v_ee", "v_d", "v_adm", "alpha", "p_h", "v_h", "f_human", "p_obj")
FORCE_ATOL = 1e-8  # the wrist force's round-off through the stiff grip (tests/test_fast_loop.py)

# Each scenario with teams of one to three that put each robot type in a damper's way, on a
# path short and fast enough for a test that still walks the bases into the dampers'
# influence distance: (scenario, team, backwards [m], peak speed [m/s], max_cycles). The pillar
# presets place the pillar where a third robot or a lone one stands, so they take teams of two.
# The three-robot doorway stops before an arm reaches the wall (at ~4.2 s): that contact, not
# the avoidance, amplifies the loops' round-off past 1e-9 (the arms do not avoid).
CASES = [
    ("closet_pillar", "moca,kairos", 1.4, 0.4, 400),  # MOCA's projection in the pillar's way
    ("closet_pillar", "kairos,moca", 1.4, 0.4, 400),  # Kairos's damper rows
    ("straps_pillar", "kairos,moca", 1.4, 0.4, 400),
    ("closet_doorway", "moca", 3.0, 0.7, 560),  # within d_i, the damper not binding
    ("closet_doorway", "moca,kairos,moca", 3.0, 0.7, 410),  # both MOCAs bind
]


def _env(scenario: str, team: str, backwards: float, speed: float, max_cycles: int | None,
         backend: str) -> CoCarryEnv:
    cfg = SCENARIO_PRESETS[scenario](team)
    path = PathConfig(backwards=backwards, sideways=0.0, down=0.0, up=0.0, speed=speed,
                      start_delay=0.2, end_hold=0.0)
    human = dc.replace(cfg.scene.human, path=path)
    cfg = dc.replace(cfg, settle_time=0.5, backend=backend, max_cycles=max_cycles,
                     scene=dc.replace(cfg.scene, human=human))
    return CoCarryEnv(cfg)


def test_every_obstacle_scenario_is_covered():
    assert {case[0] for case in CASES} == set(OBSTACLE_SCENARIOS)


@needs_build
@pytest.mark.parametrize("case", CASES, ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_avoidance_episode_matches_python_loop(case):
    team = case[1]
    logs, envs = {}, {}
    for backend in ("python", "compiled"):
        env = _env(*case, backend)
        assert env.inner_loop.name == backend  # compiled takes it: no ConfigError, no fallback
        logs[backend], envs[backend] = rollout(env, {a: "aci" for a in env.possible_agents}, seed=1), env
    py, cc = logs["python"], logs["compiled"]
    np.testing.assert_array_equal(py.t, cc.t)
    for field in LOG_FIELDS:
        np.testing.assert_allclose(getattr(cc, field), getattr(py, field), rtol=0, atol=1e-9, err_msg=field)
    np.testing.assert_allclose(cc.f_ee, py.f_ee, rtol=0, atol=FORCE_ATOL)
    for key in ("obstacle_clearance", "base_pose"):
        np.testing.assert_allclose(cc.extras[key], py.extras[key], rtol=0, atol=1e-9, err_msg=key)
    # The dampers bound on the way (else the test would compare two obstacle-free episodes).
    dampers = AvoidanceConfig()
    clearance = np.asarray(py.extras["obstacle_clearance"])
    assert clearance.min() < dampers.influence_distance
    for py_ctrl, cc_ctrl in zip(envs["python"].controllers, envs["compiled"].controllers, strict=True):
        if hasattr(py_ctrl, "damper_ticks"):  # Kairos counts the ticks its dampers bound
            assert cc_ctrl.damper_ticks == py_ctrl.damper_ticks
            if team.startswith("kairos"):  # in the pillar's way
                assert cc_ctrl.damper_ticks > 0
            assert cc_ctrl.solver_failures == py_ctrl.solver_failures


@needs_build
def test_avoidance_parameters_reach_the_kernel_field_by_field():
    law = AvoidanceLawParameters.build(AvoidanceConfig(gain=0.7, footprint=(0.9, 0.5)))
    struct = fast_loop.kernel_parameters(law)
    assert set(struct.FIELDS) == {f.name for f in dc.fields(law)}
    assert struct.gain == 0.7 and list(struct.footprint) == [0.9, 0.5]
    assert struct.iterations == law.iterations


def test_obstacle_points_refuse_what_does_not_fit():
    pts = ObstaclePoints()
    pts.set(np.array([[1.0, 2.0], [3.0, 4.0]]))
    np.testing.assert_array_equal(pts.view, [[1.0, 2.0], [3.0, 4.0]])
    with pytest.raises(ControllerInputError, match=f"at most {MAX_OBSTACLE_POINTS}"):
        pts.set(np.zeros((MAX_OBSTACLE_POINTS + 1, 2)))
    with pytest.raises(ControllerInputError, match="finite"):
        pts.set(np.array([[np.nan, 0.0]]))
    pts.clear()
    assert len(pts) == 0 and pts.view.shape == (0, 2)


@needs_build
def test_batched_env_runs_the_single_envs_avoiding_episodes():
    """The batched env takes the obstacle scenarios (the dampers in its compiled loop, two C++
    threads, Kairos's damper QP in C++, the scans in its compiled bookkeeping):
    copy i is CoCarryEnv with the same seed and actions, to 1e-9, the robots driven backwards
    into the pillar's dampers."""
    from cocarry_env.envs.batched import BatchedCoCarryEnv
    from cocarry_env.envs.registry import make
    from cocarry_env.world.scene import HumanConfig

    path = PathConfig(backwards=1.4, sideways=0.0, down=0.0, up=0.0, speed=0.4, start_delay=0.2, end_hold=0.0)
    over = {"human": HumanConfig(path=path), "settle_time": 0.5, "max_cycles": 250}
    batch = BatchedCoCarryEnv("closet_pillar", 2, num_threads=2, team="kairos,moca", **over)
    assert batch.config.lidar is not None and batch.bookkeeping == "compiled"
    singles = [make("closet_pillar", team="kairos,moca", **over) for _ in range(2)]
    agents = batch.agents
    batch.reset(seed=[5, 6])
    for k, env in enumerate(singles):
        env.reset(seed=5 + k)
    rng = np.random.default_rng(0)
    for _ in range(250):
        a = np.array([-0.4, 0.0, 0.0]) + rng.normal(0.0, 0.05, (2, len(agents), 3))
        obs, rew, term, trunc, _ = batch.step(a)
        for k, env in enumerate(singles):
            o, r, te, tr, _ = env.step({ag: a[k, j] for j, ag in enumerate(agents)})
            np.testing.assert_allclose(obs[k], np.stack([o[ag] for ag in agents]), rtol=0, atol=FORCE_ATOL)
            np.testing.assert_allclose(rew[k], [r[ag] for ag in agents], rtol=0, atol=1e-9)
            assert (term[k], trunc[k]) == (te[agents[0]], tr[agents[0]])
    assert trunc.all()
    ticks = [env.controllers[0].damper_ticks for env in batch.envs]
    assert ticks == [env.controllers[0].damper_ticks for env in singles] and min(ticks) > 0


def _random_problem(rng):
    """A base pose and points around it: outside, near, inside the footprint, at its centre."""
    pose = rng.uniform([-2, -2, -np.pi], [2, 2, np.pi])
    k = int(rng.integers(0, 40))
    pts = pose[:2] + rng.uniform(-1.0, 1.0, (k, 2))
    if k > 2:
        pts[0] = pose[:2]  # the centre: no direction, left out
        pts[1] = pose[:2] + 0.1 * rng.normal(size=2)  # inside: pushes the base away
    return pose, pts


@needs_build
def test_compiled_damper_rows_and_projection_match_avoidance_py():
    """The kernels (kernels.hpp's Avoidance) against avoidance.py over random problems: points
    outside, within the influence distance, inside the footprint and at its centre; one to
    forty rows, infeasible ones included (the projection's least-squares compromise)."""
    from cocarry_env.loop import _fast_loop
    from controllers.wbc.avoidance import damper_rows, project_base_velocity

    rng = np.random.default_rng(4)
    for _ in range(300):
        config = AvoidanceConfig(influence_distance=rng.uniform(0.2, 0.8), safety_distance=0.1,
                                 gain=rng.uniform(0.1, 1.0), footprint=tuple(rng.uniform(0.3, 1.0, 2)))
        params = fast_loop.kernel_parameters(AvoidanceLawParameters.build(config))
        pose, pts = _random_problem(rng)
        A, b = damper_rows(pose, pts, config)
        A_c, b_c = _fast_loop.damper_rows(params, pose, pts.reshape(-1, 2))
        np.testing.assert_allclose(A_c, A, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b_c, b, rtol=0, atol=1e-12)
        v = rng.normal(0.0, 0.6, 3)
        np.testing.assert_allclose(_fast_loop.project_base_velocity(params, pose, pts.reshape(-1, 2), v),
                                   project_base_velocity(v, A, b), rtol=0, atol=1e-10)
