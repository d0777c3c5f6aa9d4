"""Obstacles, collisions per pair class, and each robot's laser scanner."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from cocarry_env.config.env import PathConfig
from cocarry_env.envs.registry import make
from cocarry_env.errors import ConfigError
from cocarry_env.sensing.lidar import LaserConfig, LaserScanner
from cocarry_env.world.contacts import PAIRS, ContactCounter
from cocarry_env.world.obstacles import BoxObstacle, Pillar, Wall, obstacle_geoms
from cocarry_env.world.scene import HumanConfig, SceneConfig

STILL = HumanConfig(path=PathConfig(backwards=0.0, sideways=0.0, down=0.0, up=0.0, start_delay=0.2,
                                    end_hold=0.2))


def test_wall_openings_leave_gaps_of_their_width():
    wall = Wall(start=(0.0, -2.0), end=(0.0, 2.0), openings=((2.0, 1.1),))
    left, right = wall.pieces()
    assert left.size[0] == pytest.approx(1.45) and right.size[0] == pytest.approx(1.45)
    gap = abs(right.center[1] - left.center[1]) - (left.size[0] + right.size[0]) / 2
    assert gap == pytest.approx(1.1)
    assert len(obstacle_geoms((wall, Pillar(center=(1, 1))))) == 3


@pytest.mark.parametrize("bad, match", [
    (lambda: Pillar(center=(0.0, math.nan)), "Pillar.center"),
    (lambda: Pillar(center=(0.0, 1.0), radius=-0.1), "radius"),
    (lambda: BoxObstacle(center=(0, 0), size=(1.0, math.inf, 1.0)), "size"),
    (lambda: Wall(start=(0, 0), end=(0, 0)), "must differ"),
    (lambda: Wall(start=(0, 0), end=(2, 0), openings=((1.9, 0.5),)), "within the wall"),
    (lambda: Wall(start=(0, 0), end=(3, 0), openings=((1.0, 0.8), (1.5, 0.8))), "not overlap"),
    (lambda: SceneConfig(obstacles=("pillar",)), "BoxObstacle, Pillar or Wall"),
    (lambda: LaserConfig(n_beams=2), "n_beams"),
    (lambda: LaserConfig(range_min=5.0, range_max=2.0), "range_min"),
])
def test_bad_obstacle_and_scanner_configs_are_refused(bad, match):
    with pytest.raises(ConfigError, match=match):
        bad()


def test_an_obstacle_on_a_start_pose_is_refused_with_both_names():
    with pytest.raises(ConfigError, match="overlaps moca_0's base at the start"):
        make("straps", team="moca,kairos", obstacles=(Pillar(center=(1.3, -0.6), radius=0.3),))
    with pytest.raises(ConfigError, match="overlaps the person"):
        make("closet", team="moca", obstacles=(BoxObstacle(center=(-0.5, 0.0), size=(0.3, 0.3, 1.0)),))


def test_scanner_sees_a_known_pillar_at_its_range():
    env = make("straps", team="moca", settle_time=0.0, human=STILL,
               obstacles=(Pillar(center=(0.0, -3.0), radius=0.2),))
    env.reset(seed=0)
    m, d, io = env.model, env.data, env.robots[0]
    base = m.body(io.prefix + "base_link").id
    cfg = LaserConfig(n_beams=360, noise_std=0.0)
    scanner = LaserScanner(m, base, int(io.qpos_idx[2]), cfg)
    ranges = scanner.scan(m, d)
    # The beam towards the pillar's axis, from the scanner's origin, hits its surface.
    origin = d.xpos[base, :2]
    to_pillar = np.array([0.0, -3.0]) - origin
    bearing = math.atan2(to_pillar[1], to_pillar[0]) - d.qpos[io.qpos_idx[2]]
    k = int(round((bearing % (2 * math.pi)) / (2 * math.pi) * cfg.n_beams)) % cfg.n_beams
    assert ranges[k] == pytest.approx(np.linalg.norm(to_pillar) - 0.2, abs=0.02)
    # Beams that miss everything read the maximum range; none read less than the minimum.
    assert (ranges == cfg.range_max).sum() > cfg.n_beams // 2 and ranges.min() >= cfg.range_min


def test_scan_reaches_only_its_robots_observation_at_the_scanner_rate():
    env = make("straps", team="moca,kairos", settle_time=0.0, human=STILL, lidar=LaserConfig(rate=20.0),
               obstacles=(Pillar(center=(2.4, -1.2), radius=0.2),))
    obs, _ = env.reset(seed=0)
    n = env.config.lidar.n_beams
    assert env.observation_space("moca_0").shape == (16 + n,)
    assert obs["moca_0"][16:].min() < obs["kairos_1"][16:].min()  # the pillar is behind moca_0
    first = obs["moca_0"][16:].copy()
    scans = []
    for _ in range(10):  # 0.1 s at 100 Hz: two scans at 20 Hz
        obs, *_ = env.step({a: np.zeros(3) for a in env.agents})
        scans.append(obs["moca_0"][16:].copy())
    changes = sum(not np.array_equal(a, b) for a, b in zip([first, *scans[:-1]], scans, strict=True))
    assert changes == 2


def test_scanner_keeps_its_rate_when_it_does_not_divide_the_policy_rate():
    # 40 Hz at a 100 Hz policy: scans at the first step after each 25 ms due time, 40 a second.
    env = make("straps", team="moca", settle_time=0.0, human=STILL, lidar=LaserConfig(),
               obstacles=(Pillar(center=(2.4, -1.2), radius=0.2),))
    env.reset(seed=0)
    scans = []
    sc = LaserScanner(env.model, env.model.body("moca_0/base_link").id, int(env.robots[0].qpos_idx[2]),
                      LaserConfig(rate=40.0))
    for k in range(100):  # one second of 10 ms steps
        scans.append(sc.update(env.model, env.data, k * 0.01))
    assert sum(scans) == 40
    assert max(len(gap) for gap in "".join("x" if s else "." for s in scans).split("x")) <= 2


def test_collisions_are_counted_per_pair_class():
    env = make("closet", team="moca", settle_time=0.0, human=STILL,
               obstacles=(BoxObstacle(center=(0.9, -0.75), size=(0.4, 0.4, 1.0)),))
    env.reset(seed=0)
    counter = ContactCounter(env.model)
    io = env.robots[0]
    d = env.data  # drive the base sideways into the box
    seen = np.zeros(len(PAIRS), dtype=int)
    for _ in range(2000):
        d.ctrl[io.ctrl_base_idx] = [0.0, -0.5, 0.0]
        mujoco.mj_step(env.model, d)
        seen = np.maximum(seen, counter.count(d))
    counts = dict(zip(PAIRS, seen.tolist(), strict=True))
    assert set(counter.as_dict()) == set(PAIRS)
    assert counts["base-obstacle"] > 0 and counts["base-base"] == 0 and counts["person-obstacle"] == 0


def test_contact_classes_leave_the_paper_scenes_untouched():
    """With no obstacle, nothing but the object-floor pair can touch in the paper's scenes."""
    env = make("straps", team="moca,kairos", settle_time=0.3)
    _, infos = env.reset(seed=0)
    assert all(v == 0 for v in infos["moca_0"]["collisions"].values())
    m = env.model
    arm_geoms = [g for g in range(m.ngeom) if "/arm/" in m.body(m.geom_bodyid[g]).name]
    base_geoms = [g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name.endswith("base_link")]
    assert len(arm_geoms) > 20 and len(base_geoms) >= 2 * 8
    assert all(m.geom_contype[g] == 0 for g in arm_geoms)  # arms collide only with obstacles
    assert all(m.geom_contype[g] != 0 for g in base_geoms)


# ---------------------------------------------------------------------------- avoidance in the env


def fast_loop_available() -> bool:
    from cocarry_env.loop.compiled import available

    return available()


def _pillar_env(avoid: bool, **kw):
    import dataclasses as dc

    from cocarry_env.scenarios import SCENARIO_PRESETS

    cfg = SCENARIO_PRESETS["closet_pillar"]("moca,kairos")
    path = PathConfig(backwards=1.0, sideways=0.0, down=0.0, up=0.0, start_delay=0.2, end_hold=0.2)
    cfg = dc.replace(cfg, settle_time=1.0, scene=dc.replace(cfg.scene, human=HumanConfig(path=path)))
    if not avoid:
        cfg = dc.replace(cfg, controllers=())
    from cocarry_env.envs.parallel import CoCarryEnv

    return CoCarryEnv(dc.replace(cfg, **kw))


def test_avoidance_keeps_the_base_off_the_pillar_that_it_hits_without():
    from cocarry_env.episodes.rollout import rollout

    avoiding = _pillar_env(True)
    assert avoiding.inner_loop.name == ("compiled" if fast_loop_available() else "python")
    log_on = rollout(avoiding, seed=0)
    log_off = rollout(_pillar_env(False), seed=0)
    k = PAIRS.index("base-obstacle")
    assert (log_off.extras["collisions"][:, k] > 0).any()  # the pillar is in the way
    assert not (log_on.extras["collisions"][:, k] > 0).any()
    assert log_on.termination_reason is None and log_on.truncated
    assert avoiding.controllers[0].avoidance is not None


def test_compiled_backend_takes_avoidance():
    if not fast_loop_available():
        pytest.skip("compiled loop not built")
    assert _pillar_env(True, backend="compiled").inner_loop.name == "compiled"


def test_avoidance_needs_the_robots_own_scanner():
    from controllers.stack import ControlConfig
    from controllers.wbc.avoidance import AvoidanceConfig

    with pytest.raises(ConfigError, match="moca_0 avoid obstacles, which needs each robot's own scanner"):
        make("straps", team="moca", controllers={"moca": ControlConfig(avoidance=AvoidanceConfig())})


def test_kairos_qp_holds_the_damper_at_its_bound():
    """The CLIK's QP with a damper row: the base's approach speed is exactly the bound."""
    from cocarry_env.scenarios import SCENARIO_PRESETS
    from controllers.wbc.avoidance import damper_rows
    from controllers.wbc.reference import ReferenceView

    cfg = SCENARIO_PRESETS["closet_pillar"]("kairos")
    env = make("closet", team="kairos", settle_time=0.0, human=STILL)
    env.reset(seed=0)
    io, ctrl = env.robots[0], type(env.controllers[0])(env.robots[0].model,
                                                     avoidance=cfg.control_for("kairos_0").avoidance)
    state = io.read_joints(env.data)
    ctrl.reset(state)
    base = state.q[:3].copy()
    # A point 0.2 m behind the base's rear face, and a reference pulling the hand backwards.
    heading = np.array([math.cos(base[2]), math.sin(base[2])])
    point = base[:2] - heading * (0.843 / 2 + 0.2)
    ctrl.set_obstacles(point[None])
    p = io.read_state(env.data).p_world_ee.copy()
    R = io.read_state(env.data).R_world_ee.copy()
    twist = np.zeros(6)
    twist[:2] = -heading * 0.4
    cmd = ctrl.compute(state, ReferenceView(p, R, twist), env.physics_dt)
    A, b = damper_rows(base, point[None], ctrl.avoidance)
    assert ctrl.damper_ticks == 1
    assert float(A[0] @ cmd.base_velocity) == pytest.approx(b[0], abs=1e-6)
