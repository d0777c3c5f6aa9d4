"""The compiled inner loop computes what the Python loop computes (to round-off)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from make_golden import GOLDEN_OVERRIDES

from cocarry_env.config.env import EnvConfig
from cocarry_env.envs.registry import ENV_IDS, make
from cocarry_env.episodes.rollout import rollout
from cocarry_env.errors import ActionError, ConfigError, SimulationError, UnknownNameError
from cocarry_env.loop import compiled as fast_loop
from cocarry_env.loop.reference import InnerLoop, PythonLoop
from cocarry_env.paths.paper import PathConfig
from cocarry_env.sensing.mocap import MocapConfig, MotionCapture
from controllers.observation import OBS_SLICES
from controllers.wbc.clik_law import SOLVER_SETTINGS, ClikConfig, ClikLawParameters
from controllers.wbc.clik_qp import ClikController
from controllers.wbc.impedance import ImpedanceConfig, ImpedanceController, ImpedanceLawParameters

needs_build = pytest.mark.skipif(not fast_loop.available(),
                                 reason=f"compiled loop not built: {fast_loop.IMPORT_ERROR}")

LOG_FIELDS = ("p_ee", "v_ee", "v_d", "v_adm", "alpha", "f_ee", "p_h", "v_h", "f_human", "p_obj")
# The wrist force [N] through the stiff grip amplifies round-off most: Kairos's servo velocity
# feed-forward hands the QP's round-off (Eigen vs LAPACK Cholesky, ~1e-14) to the servos at
# kv / kp = 50 ms where the integrated target took it at dt = 1 ms. Measured 1-6e-9 N between
# the loops (2-4e-10 without the feed-forward), positions still within 1e-12 m.
FORCE_ATOL = 1e-8


def _assert_obs_close(actual, desired, agent):
    force = np.zeros(len(desired), bool)
    force[OBS_SLICES["f_ee_world"]] = True
    np.testing.assert_allclose(actual[force], desired[force], rtol=0, atol=FORCE_ATOL, err_msg=agent)
    np.testing.assert_allclose(actual[~force], desired[~force], rtol=0, atol=1e-9, err_msg=agent)


def test_compiled_loop_is_built():
    # Deliberately not skipped: an install whose C++ build failed must show up here.
    assert fast_loop.available(), f"cocarry_env.loop._fast_loop did not build: {fast_loop.IMPORT_ERROR}"


def _assert_loops_agree(scenario: str, team: str, policy: str, hardware: str) -> None:
    """One episode in each loop (GOLDEN_OVERRIDES on ``hardware``): equal logs to 1e-9."""
    logs = {}
    for backend in ("python", "compiled"):
        env = make(scenario, team=team, backend=backend, hardware=hardware, **GOLDEN_OVERRIDES)
        assert env.backend == backend
        assert all((io.channels is not None) == (hardware != "ideal") for io in env.robots)
        logs[backend] = rollout(env, {a: policy for a in env.possible_agents}, seed=3)
    py, cc = logs["python"], logs["compiled"]
    np.testing.assert_array_equal(py.t, cc.t)
    for field in LOG_FIELDS:
        atol = FORCE_ATOL if field == "f_ee" else 1e-9
        np.testing.assert_allclose(getattr(cc, field), getattr(py, field), rtol=0, atol=atol, err_msg=field)


@needs_build
@pytest.mark.parametrize("scenario", ["straps", "closet"])
@pytest.mark.parametrize("policy", ["aci", "admittance"])
def test_episode_matches_python_loop(scenario, policy):
    """The ideal robots (the goldens' own profile): the laws and the physics alone."""
    _assert_loops_agree(scenario, "moca,kairos", policy, "ideal")


@needs_build
@pytest.mark.parametrize("scenario,team", [("straps", "moca,kairos,moca"), ("closet", "kairos,moca"),
                                           ("panel", "moca,kairos")])
def test_real_hardware_episode_matches_python_loop(scenario, team):
    """The command path (delay lines, holds, rate limits, lags, the wrist filter) runs the
    same in both loops, over a whole episode that resets it."""
    _assert_loops_agree(scenario, team, "aci", "real")


@needs_build
def test_hardware_channel_state_stays_in_the_python_objects():
    """The compiled loop steps the channels' own buffers: the same state as the Python loop."""
    (py, cc), _ = _stepped_pair("closet", "moca,kairos", 25, settle_time=0.3, hardware="real")
    for io_py, io_cc in zip(py.robots, cc.robots, strict=True):
        for name, ch in io_py.channels.channels().items():
            other = io_cc.channels.channels()[name]
            assert ch.primed and other.primed
            np.testing.assert_allclose(other.state, ch.state, rtol=0, atol=1e-8, err_msg=name)


def _stepped_pair(scenario: str, team: str, steps: int, **overrides):
    envs = [make(scenario, team=team, backend=b, **overrides) for b in ("python", "compiled")]
    rng = np.random.default_rng(0)
    for env in envs:
        env.reset(seed=5)
    for _ in range(steps):
        actions = {a: rng.uniform(-0.1, 0.1, 3) for a in envs[0].agents}
        outs = [env.step(actions) for env in envs]
    return envs, outs


@needs_build
def test_controller_state_stays_in_the_python_objects():
    """The compiled loop updates the controllers' own buffers: either path can take over."""
    (py, cc), _ = _stepped_pair("straps", "moca,kairos", 30, settle_time=0.3)
    for c_py, c_cc in zip(py.controllers, cc.controllers, strict=True):
        if hasattr(c_py, "base_velocity"):
            np.testing.assert_allclose(c_cc.base_velocity, c_py.base_velocity, atol=1e-10)
            np.testing.assert_allclose(c_cc.task_force, c_py.task_force, atol=1e-7)
        else:
            np.testing.assert_allclose(c_cc.arm_position_target, c_py.arm_position_target, atol=1e-12)
    np.testing.assert_allclose(cc.data.ctrl, py.data.ctrl, atol=1e-7)
    np.testing.assert_array_equal(cc.buffers.ctrl_saturated, py.buffers.ctrl_saturated)
    np.testing.assert_allclose(cc.data.qpos, py.data.qpos, atol=1e-10)
    for io_py, io_cc in zip(py.robots, cc.robots, strict=True):
        for name in ("q", "v", "p_world_ee", "R_world_ee", "twist_ee_world", "J_ee_world", "M", "nle", "g"):
            np.testing.assert_allclose(getattr(io_cc.state, name), getattr(io_py.state, name),
                                       atol=1e-9, err_msg=name)


@needs_build
@pytest.mark.parametrize("team", ["moca", "kairos,kairos", "moca,kairos,moca"])
def test_teams_and_joint_mode_match(team):
    (py, cc), (out_py, out_cc) = _stepped_pair("closet", team, 20, settle_time=0.3)
    for a in py.possible_agents:
        np.testing.assert_allclose(out_cc[0][a], out_py[0][a], atol=1e-9)
    cfg = {"settle_time": 0.3, "action_mode": "joint"}
    envs = [make("straps", team=team, backend=b, **cfg) for b in ("python", "compiled")]
    for env in envs:
        env.reset(seed=1)
    for _ in range(10):
        acts = {a: np.zeros(envs[0].action_space(a).shape) for a in envs[0].agents}
        obs = [env.step(acts)[0] for env in envs]
    for a in envs[0].possible_agents:
        np.testing.assert_allclose(obs[1][a], obs[0][a], atol=1e-9)


@needs_build
def test_path_change_at_reset_reaches_the_compiled_loop():
    short = PathConfig(backwards=0.1, sideways=0.05, down=0.02, up=0.02, start_delay=0.1)
    envs = [make("closet", team="moca,kairos", backend=b, settle_time=0.3) for b in ("python", "compiled")]
    for env in envs:
        env.reset(seed=0, options={"path": short})
        for _ in range(60):
            env.step({a: np.zeros(3) for a in env.agents})
    np.testing.assert_allclose(envs[1].human.torso_position(envs[1].data),
                               envs[0].human.torso_position(envs[0].data), atol=1e-12)


@needs_build
def test_pinocchio_copy_equals_the_python_model():
    env = make("straps", team="moca,kairos", backend="compiled", settle_time=0.2)
    env.reset(seed=0)
    env.step({a: np.full(3, 0.05) for a in env.agents})
    env.inner_loop.read_states()
    for io in env.robots:
        state = io.state
        ref = io.model.pin_model.createData()
        pin.computeAllTerms(io.model.pin_model, ref, state.q, state.v)
        np.testing.assert_allclose(state.M, ref.M, atol=1e-12)
        np.testing.assert_allclose(state.nle, ref.nle, atol=1e-12)
        pin.updateFramePlacement(io.model.pin_model, ref, io.model.ee_frame_id)
        np.testing.assert_allclose(state.p_world_ee, ref.oMf[io.model.ee_frame_id].translation, atol=1e-14)


@needs_build
def test_backend_choice_is_validated():
    with pytest.raises(UnknownNameError, match="backend"):
        EnvConfig(backend="gpu")
    env = make("straps", team="moca", backend="python", settle_time=0.2)
    assert env.backend == "python"


@needs_build
def test_compiled_backend_without_build_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(fast_loop, "_fast_loop", None)
    monkeypatch.setattr(fast_loop, "IMPORT_ERROR", "no compiler")
    with pytest.raises(ConfigError, match="not built"):
        make("straps", team="moca", backend="compiled", settle_time=0.2)
    with pytest.warns(UserWarning, match="Python loop"):
        env = make("straps", team="moca", backend="auto", settle_time=0.2)
    assert env.backend == "python"


def test_mocap_observe_ticks_equals_observe_each_tick():
    cfg = MocapConfig(rate=240.0, latency=0.02, noise_std=0.01, dropout_rate=2.0, freeze_rate=1.0)
    a, b = MotionCapture(cfg, physics_dt=1e-3), MotionCapture(cfg, physics_dt=1e-3)
    rng = np.random.default_rng(1)
    a.reset(np.random.default_rng(9), v0=np.ones(3))
    b.reset(np.random.default_rng(9), v0=np.ones(3))
    t = 0.0
    for _ in range(300):
        times = np.empty(10)
        for k in range(10):
            t += 1e-3
            times[k] = t
        v = rng.normal(size=(10, 3))
        for k in range(10):
            a.observe(times[k], v[k])
        b.observe_ticks(times, v)
        np.testing.assert_array_equal(b.reported_velocity, a.reported_velocity)
        assert b.age == a.age and b.fresh == a.fresh


@needs_build
@pytest.mark.parametrize("backend", ["python", "compiled"])
@pytest.mark.parametrize("robot", ["moca", "kairos"])
def test_non_finite_robot_state_ends_the_episode_in_both_loops(backend, robot):
    # Non-finite joints give non-finite commands; MuJoCo resets the state and the env ends the
    # episode as diverged. Both loops behave alike (no crash, no silent continuation).
    env = make("closet", team=robot, backend=backend, settle_time=0.2)
    env.reset(seed=0)
    io = env.robots[0]
    env.data.qpos[io.qpos_idx[0 if robot == "kairos" else 4]] = np.nan
    try:
        _, rewards, terms, _, infos = env.step({a: np.zeros(3) for a in env.agents})
    except SimulationError:
        pytest.fail("a non-finite state should end the episode, not raise")
    agent = env.possible_agents[0]
    assert terms[agent] and infos[agent]["termination_reason"] == "physics_diverged"
    assert rewards[agent] == 0.0 and env.agents == []



# Three boxes in contact and a 16 KiB arena: mj_step runs out of arena memory.
_TOY_XML = """<mujoco><size memory="16K"/><worldbody><geom type="plane" size="5 5 .1"/>
  <body pos="0 0 .05"><freejoint/><geom type="box" size=".1 .1 .1"/></body>
  <body pos="0.05 0 .25"><freejoint/><geom type="box" size=".1 .1 .1"/></body>
  <body pos="0 0.05 .45"><freejoint/><geom type="box" size=".1 .1 .1"/></body>
  <body><joint name="j0" type="slide"/><joint name="j1" type="slide" axis="0 1 0"/>
  <joint name="j2" type="slide" axis="0 0 1"/><geom size=".01" contype="0" conaffinity="0"/></body>
  </worldbody><actuator><motor joint="j0"/><motor joint="j1"/><motor joint="j2"/></actuator></mujoco>"""


@needs_build
def test_a_mujoco_error_in_the_loop_raises_instead_of_exiting():
    # MuJoCo's default error handler ends the process; this model's arena overflows in
    # mj_step (the bindings raise mujoco.FatalError for it).
    import mujoco

    m = mujoco.MjModel.from_xml_string(_TOY_XML)
    d = mujoco.MjData(m)
    with pytest.raises(mujoco.FatalError):  # what the bindings do with this model
        for _ in range(200):
            mujoco.mj_step(m, d)
    d = mujoco.MjData(m)
    step, slot = fast_loop._mujoco_addresses()
    loop = fast_loop._fast_loop.FastLoop(step, slot, m._address, d._address, d.qpos, d.qvel, d.ctrl,
                                         m.opt.timestep)
    loop.set_human([0, 1, 2], np.zeros(3), np.zeros(3), [0, 1, 2], np.ones(1))
    loop.set_path([0.0], [0.0], [False], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    times, v_h = np.zeros(200), np.zeros((200, 3))
    with pytest.raises(SimulationError, match="MuJoCo error in mj_step: mj_stackAlloc"):
        loop.run(200, 0.0, False, times, v_h)
    assert 0.0 <= loop.time_reached < 200 * m.opt.timestep  # stopped at the failing tick
    # MuJoCo's own handler is back: the bindings still raise their FatalError.
    with pytest.raises(mujoco.FatalError):
        for _ in range(200):
            mujoco.mj_step(m, d)


@needs_build
@pytest.mark.parametrize("bookkeeping", ["compiled", "python"])
def test_a_failed_step_ends_the_episode_and_reset_recovers(bookkeeping, monkeypatch):
    env = make("closet", team="moca,kairos", settle_time=0.2, bookkeeping=bookkeeping)
    first, _ = env.reset(seed=0)
    if bookkeeping == "python":  # the loop failing after 3 of its ticks
        real_run = env.inner_loop.run

        def failing_run(n, t, twist_mode):
            real_run(3, t, twist_mode)
            raise SimulationError("MuJoCo error in mj_step: (test)")

        monkeypatch.setattr(env.inner_loop, "run", failing_run)
    else:  # the one-copy runner's step failing after 3 ticks, as BatchRunner reports a copy's error
        real_step = fast_loop.BatchRunner.step

        def failing_step(self, n, times, *args, **kwargs):
            real_step(self, 3, times, *args, **kwargs)
            return {0: SimulationError("MuJoCo error in mj_step: (test)")}

        monkeypatch.setattr(fast_loop.BatchRunner, "step", failing_step)
    with pytest.raises(SimulationError, match="test"):
        env.step({a: np.zeros(3) for a in env.agents})
    assert env.agents == [] and env.time == pytest.approx(0.003)
    monkeypatch.undo()
    again, _ = env.reset(seed=0)
    for a in env.possible_agents:
        np.testing.assert_allclose(again[a], first[a], atol=1e-9)
    env.step({a: np.zeros(3) for a in env.agents})


@needs_build
def test_replaced_controllers_are_picked_up_at_reset():
    env = make("closet", team="moca,kairos", settle_time=0.2)
    env.reset(seed=0)
    old_loop = env.inner_loop
    stiff = ImpedanceController(env.robots[0].model, ImpedanceConfig(K_d=(400.0,) * 3 + (30.0,) * 3))
    env.controllers = (stiff, env.controllers[1])
    env.reset(seed=0)
    assert env.inner_loop is not old_loop and env.controllers[0] is stiff
    assert env.inner_loop.controllers == env.controllers
    for _ in range(5):
        env.step({a: np.array([0.1, 0.0, 0.0]) for a in env.agents})
    assert np.abs(stiff.task_force[:3]).max() > 0  # the new controller is the one running


def test_a_bad_action_changes_nothing():
    env = make("closet", team="moca,kairos", settle_time=0.2, backend="python")
    env.reset(seed=0)
    env.step({a: np.full(3, 0.05) for a in env.agents})
    before = env.buffers.v_d.copy()
    with pytest.raises(ActionError):
        env.step({"moca_0": np.full(3, 0.2), "kairos_1": np.array([np.nan, 0.0, 0.0])})
    np.testing.assert_array_equal(env.buffers.v_d, before)


def _slow_kairos(io, v_max=0.02, **config):
    """A CLIK on Kairos with tiny arm speed limits: moving, its bounds bind on most ticks."""
    model = dataclasses.replace(io.model, v_max=np.r_[io.model.v_max[:3], np.full(io.model.n_arm, v_max)])
    return ClikController(model, ClikConfig(**config))


@needs_build
def test_a_controller_failure_mid_step_reports_how_far_the_loop_got():
    # The ideal robot: the bounds bind on the first tick of the step (a delayed v_d would not).
    env = make("closet", team="kairos", settle_time=0.2, hardware="ideal")
    env.reset(seed=0)
    # Every tick binds, and ProxQP is called through Python, where this test makes it fail.
    ctrl = _slow_kairos(env.robots[0], v_max=1e-3, qp_solver="proxqp")
    calls = []
    solve = ctrl.solve_problem_in_buffers

    def failing_solver(damping, manipulability):
        if armed:
            calls.append(1)
            if len(calls) == 3:
                raise RuntimeError("solver failed (test)")
        return solve(damping, manipulability)

    armed = False  # not in the reset's settle (another solver setting: settled afresh)
    ctrl.solve_problem_in_buffers = failing_solver
    env.controllers = (ctrl,)
    env.reset(seed=0)  # rebuilds the loop over the new controller
    assert env.backend == "compiled" and not calls
    armed = True
    with pytest.raises(RuntimeError, match="solver failed"):
        env.step({a: np.full(3, 0.3) for a in env.agents})  # moving: the bounds bind at once
    assert env.agents == []
    assert env.time == pytest.approx(2 * env.physics_dt)  # two ticks done, the third failed


# ----------------------------------------------------------------- one source per law
SCENARIOS = sorted(set(ENV_IDS.values()))


@needs_build
@pytest.mark.parametrize("law_type", [ImpedanceLawParameters, ClikLawParameters])
def test_kernel_parameter_structs_have_the_python_laws_fields(law_type):
    assert fast_loop.kernel_struct(law_type).FIELDS == tuple(f.name for f in dataclasses.fields(law_type))


@needs_build
def test_a_parameter_only_one_loop_knows_is_refused():
    env = make("straps", team="moca", backend="python", settle_time=0.2)
    law = env.controllers[0].law_parameters(env.physics_dt)
    extended = dataclasses.make_dataclass("Extended", [("new_gain", float)], bases=(type(law),),
                                          frozen=True, kw_only=True, eq=False)
    values = {f.name: getattr(law, f.name) for f in dataclasses.fields(law)}
    with pytest.raises(ConfigError, match=r"only in Python \['new_gain'\]"):
        fast_loop.kernel_parameters(extended(**values, new_gain=1.0))
    with pytest.raises(ConfigError, match="not set"):  # no tick length yet
        fast_loop.kernel_parameters(ImpedanceLawParameters.build(ImpedanceConfig(), env.robots[0].model))
    with pytest.raises(ConfigError, match="no kernel for"):
        fast_loop.kernel_struct(dict)


# A value other than the default for every config field (D_d and D_b derive from
# damping_ratio and M_b when None, so each is changed on its own).
_IMPEDANCE_CHANGES = {
    "K_d": (300.0, 250.0, 350.0, 40.0, 35.0, 45.0), "D_d": (30.0,) * 6, "damping_ratio": 0.9,
    "M_b": (90.0, 120.0, 200.0), "D_b": (900.0, 1000.0, 2000.0), "H": (2.0, 2.0, 1.5) + (1.0,) * 7,
    "K_0": 20.0, "D_0": 5.0, "q_0_arm": (0.1,) * 7, "base_null_space_target": "reset",
    "gravity_compensation": False, "coriolis_compensation": False, "singular_damping": 1e-5,
    "load_feedforward": False, "base_velocity_feedforward": True,
}
_CLIK_CHANGES = {
    "K": (0.2, 0.15, 0.1, 0.02, 0.01, 0.015), "K_unit": "per_second", "W_1": (500.0,) * 6,
    "W_2": (5.0,) * 3 + (1.0,) * 6, "W_3": (0.0,) * 3 + (2.0,) * 6, "q_0_arm": (0.1,) * 6,
    "null_space_gain": 1.5, "damping_min": 0.2, "damping_max": 1.0, "manipulability_threshold": 0.05,
    "qp_solver": "proxqp", "eps_abs": 1e-8, "max_iter": 500, "qp_shortcut": False, "polish": False,
    "servo_velocity_feedforward": False,
}


def _law_values(law) -> dict:
    return {f.name: np.asarray(getattr(law, f.name)).tolist() for f in dataclasses.fields(law)}


@pytest.mark.parametrize(("robot", "config_type", "controller_type", "changes", "solver_only"), [
    ("moca", ImpedanceConfig, ImpedanceController, _IMPEDANCE_CHANGES, ()),
    ("kairos", ClikConfig, ClikController, _CLIK_CHANGES, SOLVER_SETTINGS),
])
def test_every_config_field_reaches_the_law_or_the_shared_solver(robot, config_type, controller_type,
                                                                  changes, solver_only):
    """A config field a loop could ignore fails here: each one changes the law's parameters
    (which both loops run on), or is a ProxQP setting (the one solver both loops call)."""
    assert set(changes) == {f.name for f in dataclasses.fields(config_type)}, "cover every field"
    env = make("straps", team=robot, backend="python", settle_time=0.2)
    model, dt = env.robots[0].model, env.physics_dt
    nominal = _law_values(controller_type(model).law_parameters(dt))
    for name, value in changes.items():
        changed = _law_values(controller_type(model, config_type(**{name: value})).law_parameters(dt))
        assert (changed == nominal) == (name in solver_only), name


def _team_controllers(env, impedance: dict | None = None, clik: dict | None = None,
                      slow_kairos: bool = False):
    controllers = []
    for io in env.robots:
        if io.drive == "torque":
            controllers.append(ImpedanceController(io.model, ImpedanceConfig(**(impedance or {}))))
        elif slow_kairos:
            controllers.append(_slow_kairos(io, **(clik or {})))
        else:
            controllers.append(ClikController(io.model, ClikConfig(**(clik or {}))))
    return tuple(controllers)


# Config variants the two loops must agree on (team, ImpedanceConfig, ClikConfig overrides).
VARIANTS = {
    "gains": ("moca,kairos", {"K_d": _IMPEDANCE_CHANGES["K_d"], "K_0": 20.0, "D_0": 5.0},
              {"K": _CLIK_CHANGES["K"], "null_space_gain": 1.5, "W_3": _CLIK_CHANGES["W_3"]}),
    "weighted_H": ("moca,kairos", {"H": _IMPEDANCE_CHANGES["H"]}, {}),
    "gravity_only": ("moca", {"coriolis_compensation": False}, {}),
    "coriolis_only": ("moca", {"gravity_compensation": False}, {}),
    "no_compensation": ("moca", {"gravity_compensation": False, "coriolis_compensation": False}, {}),
    "base_target_reset": ("moca", {"base_null_space_target": "reset", "M_b": (90.0, 120.0, 200.0)}, {}),
    "clik_per_second_no_shortcut": ("kairos", {}, {"K_unit": "per_second", "qp_shortcut": False}),
    "team_of_3": ("kairos,moca,kairos", {}, {"W_1": (500.0,) * 6, "damping_min": 0.2}),
    "team_of_4": ("moca,kairos,moca,kairos", {"D_d": (30.0,) * 6}, {"W_2": _CLIK_CHANGES["W_2"]}),
    "no_feedforwards": ("moca,kairos", {"load_feedforward": False},
                        {"servo_velocity_feedforward": False}),
    "base_velocity_feedforward": ("moca,kairos", {"base_velocity_feedforward": True}, {}),
}


def _run_pair(scenario, team, steps, controllers, seed=5, speed=0.1):
    envs = [make(scenario, team=team, backend=b, settle_time=0.3) for b in ("python", "compiled")]
    for env in envs:
        env.controllers = controllers(env)
        env.reset(seed=seed)
    assert [env.backend for env in envs] == ["python", "compiled"]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        actions = {a: rng.uniform(-speed, speed, 3) for a in envs[0].agents}
        outs = [env.step(actions) for env in envs]
        for a in envs[0].possible_agents:
            _assert_obs_close(outs[1][0][a], outs[0][0][a], a)
        if not envs[0].agents:
            break
    return envs


@needs_build
@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_config_variants_match_python_loop(scenario, variant):
    team, impedance, clik = VARIANTS[variant]
    py, cc = _run_pair(scenario, team, 25, lambda env: _team_controllers(env, impedance, clik))
    np.testing.assert_allclose(cc.data.qpos, py.data.qpos, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(cc.buffers.ctrl_saturated, py.buffers.ctrl_saturated)


@needs_build
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_posture_targets_and_singularity_damping_match_python_loop(scenario):
    # The fields the other variants leave at their defaults: the null-space targets, the
    # derived damping, and a manipulability threshold high enough that k varies every tick.
    def controllers(env):
        out = []
        for io in env.robots:
            q_0_arm = tuple(io.model.q_home + 0.1)
            if io.drive == "torque":
                out.append(ImpedanceController(io.model, ImpedanceConfig(q_0_arm=q_0_arm, damping_ratio=0.9)))
            else:
                cfg = ClikConfig(q_0_arm=q_0_arm, manipulability_threshold=1.0, damping_max=1.0)
                out.append(ClikController(io.model, cfg))
        return tuple(out)

    py, cc = _run_pair(scenario, "moca,kairos", 25, controllers)
    np.testing.assert_allclose(cc.data.qpos, py.data.qpos, rtol=0, atol=1e-9)


@needs_build
@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("solver", ["active_set", "proxqp"])
@pytest.mark.parametrize("shortcut", [True, False])
def test_binding_bounds_go_to_the_qp_in_both_loops(scenario, shortcut, solver):
    """Ticks where a CLIK bound binds go to the QP, in both loops: the exact one (the compiled
    loop's own copy, without the GIL), or the controller's ProxQP (through Python)."""
    clik = {"qp_shortcut": shortcut, "qp_solver": solver}
    py, cc = _run_pair(scenario, "moca,kairos", 15,
                       lambda env: _team_controllers(env, clik=clik, slow_kairos=True), speed=0.2)
    calls = [env.controllers[1].qp_calls for env in (py, cc)]
    assert calls[0] > 0 and calls[0] == calls[1]
    assert [env.controllers[1].solver_failures for env in (py, cc)] == [0, 0]
    np.testing.assert_allclose(cc.data.qpos, py.data.qpos, rtol=0, atol=1e-9)


@needs_build
def test_both_loops_follow_the_protocol_over_the_envs_buffers():
    for backend in ("python", "compiled"):
        env = make("straps", team="moca,kairos", backend=backend, settle_time=0.2)
        loop = env.inner_loop
        assert isinstance(loop, InnerLoop) and loop.name == backend == env.backend
        assert loop.buffers is env.buffers and loop.controllers == env.controllers
    assert isinstance(make("straps", team="moca", backend="python").inner_loop, PythonLoop)


def test_controller_config_is_read_only():
    env = make("straps", team="moca,kairos", backend="python", settle_time=0.2)
    for ctrl, config_type in zip(env.controllers, (ImpedanceConfig, ClikConfig), strict=True):
        assert isinstance(ctrl.config, config_type)
        with pytest.raises(AttributeError):
            ctrl.config = config_type()
