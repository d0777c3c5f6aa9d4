"""The single env on the compiled bookkeeping (``EnvConfig.bookkeeping``, the default with the
compiled loop: a batch of one) runs the Python reference bookkeeping's episodes, step by step,
every returned value and every info key to 1e-9, over the scenarios and features; and what a
user reads from the env between steps (its motion capture, safety monitor, wrist counts, robot
states) says the same on both."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from make_golden import GOLDEN_OVERRIDES

from cocarry_env.config.env import EnvConfig
from cocarry_env.envs.batched import BatchedCoCarryEnv
from cocarry_env.envs.parallel import CoCarryEnv
from cocarry_env.envs.registry import make
from cocarry_env.errors import ConfigError, UnknownNameError
from cocarry_env.loop import compiled as fast_loop
from cocarry_env.paths.paper import PathConfig
from cocarry_env.sensing.lidar import LaserConfig
from cocarry_env.sensing.mocap import MocapConfig
from cocarry_env.sensing.safety import SafetyLimits
from cocarry_env.sensing.wrist import WristFaults
from cocarry_env.world.scene import HumanConfig

pytestmark = pytest.mark.skipif(not fast_loop.available(),
                                reason=f"compiled loop not built: {fast_loop.IMPORT_ERROR}")

SHORT = {**GOLDEN_OVERRIDES, "settle_time": 0.3}
BACKWARDS = {"human": HumanConfig(path=PathConfig(backwards=1.2, sideways=0.0, down=0.0, up=0.0, speed=0.4,
                                                  start_delay=0.2, end_hold=0.0)), "settle_time": 0.5}
FAULTY = {"mocap": MocapConfig(noise_std=0.01, dropout_rate=2.0, freeze_rate=2.0, latency=0.03, rate=60.0,
                               dropout_duration=(0.02, 0.2), freeze_duration=(0.02, 0.2)),
          "wrist_faults": WristFaults(noise_std=0.5, bias_drift_rate=0.5, spike_rate=3.0,
                                      spike_magnitude=40.0, saturation=(60.0, 60.0, 60.0))}
# Limits low enough that the human's forces in these episodes cross them.
LOW_LIMITS = SafetyLimits(regions={"back_shoulders": (20.0, 60.0), "hand": (20.0, 60.0)},
                          transient_duration=0.05)


def _pair(scenario, team, **over):
    return (make(scenario, team=team, **over), make(scenario, team=team, bookkeeping="python", **over))


def _same(a, b, key):
    if isinstance(b, dict):
        assert a.keys() == b.keys(), key
        for k in b:
            _same(a[k], b[k], f"{key}.{k}")
    elif isinstance(b, tuple) and not isinstance(b[0], (int, float)):  # a step's returns
        for j, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{key}[{j}]")
    elif isinstance(b, str) or b is None or isinstance(b, bool):
        assert a == b, key
    else:
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=key)


def _actions(env, rng, k):
    out = {}
    for a in env.agents:
        space = env.action_space(a)
        if env.config.action_mode == "joint":  # hold the settled commands, a little moved
            out[a] = np.clip(rng.normal(0.0, 0.05, space.shape), space.low, space.high)
        else:  # some beyond the bounds: the clip and its count are part of the contract
            out[a] = rng.uniform(-1.3, 1.3, space.shape) * space.high * min(1.0, k / 40.0)
    return out


def _run(compiled, reference, seed=0, max_steps=10_000, options=None):
    """Step both with the same actions until the episode ends; returns the steps and the last infos."""
    assert (compiled.bookkeeping, reference.bookkeeping) == ("compiled", "python")
    rng = np.random.default_rng(seed)
    oc, ic = compiled.reset(seed=seed, options=options)
    orf, irf = reference.reset(seed=seed, options=options)
    _same(oc, orf, "reset obs")
    _same(ic, irf, "reset infos")
    k = 0
    while reference.agents and k < max_steps:
        acts = _actions(reference, rng, k)
        out_c = compiled.step(acts)
        out_r = reference.step(acts)
        names = ("obs", "rewards", "terminations", "truncations", "infos")
        for name, c, r in zip(names, out_c, out_r, strict=True):
            _same(c, r, f"step {k} {name}")
        k += 1
    assert compiled.agents == reference.agents
    return k, out_r[4]


@pytest.mark.parametrize(("scenario", "team", "over"), [
    ("straps", "moca,kairos", SHORT),
    ("closet", "kairos,moca", {**SHORT, "max_cycles": 120}),
    ("panel", "moca,kairos", {**SHORT, "max_cycles": 80}),
    ("straps", "moca,kairos", {**SHORT, **FAULTY}),
    ("straps", "moca,kairos", {**SHORT, "action_mode": "twist_angular"}),
    ("straps", "moca", {**SHORT, "action_mode": "joint", "max_cycles": 60}),
    ("straps_turn", "moca,kairos", {"settle_time": 0.3, "max_cycles": 120}),
    ("closet_pillar", "kairos,moca", {**BACKWARDS, "lidar": LaserConfig(noise_std=0.01), "max_cycles": 150}),
    ("straps", "moca,kairos", {**SHORT, "safety_limits": LOW_LIMITS, "protective_stop": True}),
    ("straps", "moca,kairos", {**SHORT, "hardware": "ideal"}),
])
def test_the_compiled_bookkeeping_runs_the_references_episode(scenario, team, over):
    compiled, reference = _pair(scenario, team, **over)
    steps, last = _run(compiled, reference)
    if over.get("protective_stop"):  # the stop ended it, on both, after violations
        assert last[reference.possible_agents[0]]["termination_reason"] == "protective_stop"
        assert reference.safety.events
    else:
        assert steps > 10
    # What a user reads between steps says the same on both.
    for c, r in ((compiled.safety, reference.safety), (compiled.mocap, reference.mocap)):
        for name in ("peaks", "events", "stop_requested") if c is compiled.safety else (
                "age", "sample_time", "fresh", "reported_velocity", "reported_yaw_rate"):
            value, expected = getattr(c, name), getattr(r, name)
            if name == "events":
                assert [(e.region, e.kind) for e in value] == [(e.region, e.kind) for e in expected]
                np.testing.assert_allclose([(e.t, e.force) for e in value],
                                           [(e.t, e.force) for e in expected], atol=1e-9)
            else:
                _same(value, expected, name)
    _same(compiled.wrist_state(), reference.wrist_state(), "wrist_state")
    for io_c, io_r in zip(compiled.robots, reference.robots, strict=True):
        for name in ("q", "v", "p_world_ee", "R_world_ee", "twist_ee_world", "J_ee_world", "M", "nle", "g"):
            _same(getattr(io_c.state, name), getattr(io_r.state, name), name)


def test_a_second_episode_and_faults_scheduled_after_the_reset():
    """Episodes in a row (seeded and not), with dropouts and freezes scheduled on ``env.mocap``
    after the reset and after the first steps, which the compiled bookkeeping takes at the
    next step."""
    compiled, reference = _pair("straps", "moca,kairos", **SHORT)
    _run(compiled, reference, seed=3)
    rng = np.random.default_rng(0)
    for env in (compiled, reference):
        env.reset()
        env.mocap.schedule_dropout(0.3, 0.3)
    for k in range(60):
        acts = _actions(reference, rng, k)
        if k == 20:
            for env in (compiled, reference):
                env.mocap.freeze(0.5, 0.3)
        _same(compiled.step(acts), reference.step(acts), f"step {k}")
    assert reference.mocap.age > 0.05  # the freeze's stale velocity is read


def test_a_pickled_env_goes_on_with_its_episode():
    compiled, reference = _pair("straps", "moca,kairos", **{**SHORT, **FAULTY})
    rng = np.random.default_rng(1)
    for env in (compiled, reference):
        env.reset(seed=2)
    for k in range(30):
        acts = _actions(reference, rng, k)
        compiled.step(acts)
        reference.step(acts)
    copy = pickle.loads(pickle.dumps(compiled))
    assert copy.bookkeeping == "compiled"
    for k in range(30):
        acts = _actions(reference, rng, k)
        _same(copy.step(acts), reference.step(acts), f"step {k}")


def test_the_reference_is_asked_for_and_the_compiled_one_needs_its_loop():
    assert make("straps", team="moca", settle_time=0.0).bookkeeping == "compiled"
    assert make("straps", team="moca", settle_time=0.0, backend="python").bookkeeping == "python"
    with pytest.raises(ConfigError, match="bookkeeping='compiled'.*backend='python'"):
        EnvConfig(bookkeeping="compiled", backend="python")
    with pytest.raises(UnknownNameError, match="bookkeeping .numba. is unknown"):
        EnvConfig(bookkeeping="numba")
    env = CoCarryEnv(EnvConfig(bookkeeping="python", settle_time=0.0))
    assert env.bookkeeping == "python"
    # A batch takes its copies' bookkeeping from the config unless told, and hands it on.
    batch = BatchedCoCarryEnv(EnvConfig(bookkeeping="python", settle_time=0.0), 1)
    assert batch.bookkeeping == "python" and batch.envs[0].bookkeeping == "python"
    batch = BatchedCoCarryEnv(EnvConfig(settle_time=0.0), 1)
    assert batch.bookkeeping == "compiled" and batch.envs[0].bookkeeping == "compiled"


def test_a_base_inside_an_obstacle_reports_its_deepest_penetration():
    """The compiled clearance (book_safety.hpp: pairs in the order of their bounding boxes' gap)
    is the reference's minimum also when several base geoms penetrate the pillar at once
    (overlapping boxes bound nothing then): robot 0's base put at the pillar's centre, offset
    over a grid, and stepped once."""
    import mujoco

    env = make("closet_pillar", team="moca,kairos", settle_time=0.3)
    builder, m, d = env.info_builder, env.model, env.data
    pillar = m.geom("obstacle/0").id
    base = env.robots[0].qpos_idx[:2]
    penetrating = 0
    for dx in np.linspace(-0.5, 0.5, 5):
        for dy in np.linspace(-0.5, 0.5, 5):
            env.reset(seed=0)
            d.qpos[base] = d.geom_xpos[pillar][:2] + (dx, dy)
            mujoco.mj_forward(m, d)
            *_, infos = env.step({a: np.zeros(3) for a in env.agents})
            expected = builder.obstacle_clearance(0)  # the reference, on the same MjData
            assert infos[env.possible_agents[0]]["obstacle_clearance"] == pytest.approx(expected, abs=1e-12)
            penetrating += expected < 0
    assert penetrating > 5  # the grid puts the base inside the pillar, not only near it


def test_a_copy_of_a_batch_stepped_on_its_own_reports_its_infos():
    """A batch's copy writes its infos into the batch's arrays; stepped directly, its returned
    infos are that copy's rows (not an unwritten buffer)."""
    batch = BatchedCoCarryEnv("straps", 2, infos=True, team="moca,kairos", **SHORT)
    reference = make("straps", team="moca,kairos", bookkeeping="python", **SHORT)
    batch.reset(seed=0)
    reference.reset(seed=0)
    env = batch.envs[1]
    env.reset(seed=0)
    for _ in range(3):
        acts = {a: np.full(3, 0.05) for a in env.agents}
        _same(env.step(acts), reference.step(acts), "step")

