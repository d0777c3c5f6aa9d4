"""Kairos's weighted whole-body CLIK (paper Sec. III-B, L_1 and L_2) against its equations.

L_1 = ||xdot_d + K e - J qdot||^2_W1 + ||k qdot||^2_W2 under velocity bounds (ProxQP);
closed form without active bounds: (J^T W1 J + k^2 W2)^-1 J^T W1 (xdot_d + K e).
L_2 = ||q_0 - q||^2_W3: its negative gradient projected with N = I - J^+ J.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import lsq_linear
from wbc_models import build_test_robot, random_configuration, state_at

from cocarry_env.errors import ConfigError
from controllers.wbc.clik_law import QP_SOLVERS
from controllers.wbc.clik_qp import (
    ClikCommand,
    ClikConfig,
    ClikController,
    damping_factor,
    manipulability,
)
from controllers.wbc.reference import (
    CartesianReference,
    ControllerInputError,
    ControllerNotResetError,
)

DT = 1e-3


@pytest.fixture(scope="module", params=["kairos", "moca"])
def robot(request):
    return build_test_robot(request.param)


@pytest.fixture(scope="module")
def kairos():
    return build_test_robot("kairos")


def _case(model, rng, pos_err=2e-4, rot_err=1e-3, speed=0.1):
    state = state_at(model, random_configuration(model, rng))
    ref = CartesianReference(
        p_world_d=state.p_world_ee + rng.uniform(-pos_err, pos_err, 3),
        R_world_d=state.R_world_ee @ pin.exp3(rng.uniform(-rot_err, rot_err, 3)),
        twist_d=np.r_[rng.uniform(-speed, speed, 3), np.zeros(3)],
    )
    return state, ref


def _weights(ctrl):
    law = ctrl.law_parameters(DT)  # ns_gain = 2 null_space_gain W_3
    return np.diag(law.w_1), np.diag(law.w_2), np.diag(law.ns_gain / (2.0 * ctrl.config.null_space_gain))


def _task_velocity(state, ref, K_eff):
    e = np.r_[ref.p_world_d - state.p_world_ee, pin.log3(ref.R_world_d @ state.R_world_ee.T)]
    return ref.twist_d + K_eff * e


def _closed_form(ctrl, state, ref, k):
    W1, W2, _ = _weights(ctrl)
    J = state.J_ee_world
    u = _task_velocity(state, ref, np.array(ctrl.config.K) / DT)
    return np.linalg.solve(J.T @ W1 @ J + k * k * W2, J.T @ W1 @ u)


# ----------------------------------------------------------------------------- first task
def test_qp_equals_weighted_damped_least_squares(robot):
    rng = np.random.default_rng(1)
    for _ in range(15):
        ctrl = ClikController(robot)
        state, ref = _case(robot, rng)
        ctrl.reset(state)
        problem = ctrl.build_qp(state, ref, DT)
        x = ctrl.solve_qp(problem)
        expected = _closed_form(ctrl, state, ref, problem.damping)
        assert np.all(expected > problem.lb) and np.all(expected < problem.ub)  # inactive
        np.testing.assert_allclose(x, expected, rtol=0, atol=1e-6)
        assert ctrl.solver_failures == 0


def test_qp_matrices_are_the_gradient_of_half_L1(kairos):
    """Central finite differences of L_1 / 2 give H x + g; H is symmetric."""
    rng = np.random.default_rng(2)
    ctrl = ClikController(kairos)
    state, ref = _case(kairos, rng)
    ctrl.reset(state)
    p = ctrl.build_qp(state, ref, DT)
    W1, W2, _ = _weights(ctrl)
    J, k = state.J_ee_world, p.damping
    u = _task_velocity(state, ref, np.array(ctrl.config.K) / DT)

    def half_L1(qd):
        r = u - J @ qd
        return 0.5 * (r @ W1 @ r + (k * qd) @ W2 @ (k * qd))

    x = rng.normal(0.0, 0.3, kairos.nv)
    h = 1e-6
    grad = np.array([(half_L1(x + h * d) - half_L1(x - h * d)) / (2 * h)
                     for d in np.eye(kairos.nv)])
    np.testing.assert_allclose(p.H @ x + p.g, grad, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(p.H, p.H.T, atol=1e-12)


def test_bounds_respected_when_active(kairos):
    """A fast reference saturates joints: the QP (exact, and ProxQP's) meets its bounds and equals
    a bounded LSQ."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        ctrl = ClikController(kairos)
        state, ref = _case(kairos, rng, speed=3.0)
        ctrl.reset(state)
        p = ctrl.build_qp(state, ref, DT)
        x = ctrl.solve_qp(p)
        unconstrained = _closed_form(ctrl, state, ref, p.damping)
        assert np.any(unconstrained > p.ub) or np.any(unconstrained < p.lb)
        assert np.all(x >= p.lb - 1e-8) and np.all(x <= p.ub + 1e-8)
        assert np.any(np.isclose(x, p.ub, atol=1e-7) | np.isclose(x, p.lb, atol=1e-7))
        W1, W2, _ = _weights(ctrl)
        J = state.J_ee_world
        u = _task_velocity(state, ref, np.array(ctrl.config.K) / DT)
        A = np.vstack([np.sqrt(W1) @ J, p.damping * np.sqrt(W2)])
        b = np.r_[np.sqrt(W1) @ u, np.zeros(kairos.nv)]
        ref_x = lsq_linear(A, b, bounds=(p.lb, p.ub), tol=1e-14, method="bvls").x
        np.testing.assert_allclose(x, ref_x, atol=1e-6)
        raw = ClikController(kairos, ClikConfig(qp_solver="proxqp", polish=False))
        raw.reset(state)
        raw_x = raw.solve_qp(raw.build_qp(state, ref, DT))
        np.testing.assert_allclose(raw_x, ref_x, atol=1e-6)
        # Polished: exact KKT point (free joints stationary, multipliers of the right sign).
        grad = p.H @ x + p.g
        free = (x > p.lb + 1e-7) & (x < p.ub - 1e-7)
        assert np.abs(grad[free]).max(initial=0.0) <= 1e-9 * np.abs(p.g).max()
        assert np.all(grad[np.isclose(x, p.ub, rtol=0, atol=1e-12)] <= 1e-9)
        assert np.all(grad[np.isclose(x, p.lb, rtol=0, atol=1e-12)] >= -1e-9)


def test_polish_rejects_a_wrong_active_set(kairos):
    """The polish trusts ProxQP's active set only if the KKT signs agree: a joint wrongly put
    on its upper bound (multiplier of the wrong sign) leaves the input untouched."""
    rng = np.random.default_rng(13)
    ctrl = ClikController(kairos, ClikConfig(qp_solver="proxqp"))
    state, ref = _case(kairos, rng)
    ctrl.reset(state)
    p = ctrl.build_qp(state, ref, DT)
    x = ctrl.solve_qp(p)
    assert np.all(x < p.ub - 1e-3)  # nothing active
    guess = x.copy()
    guess[4] = p.ub[4]
    np.testing.assert_array_equal(ctrl._polish(p, guess), guess)
    np.testing.assert_allclose(ctrl._polish(p, x + 1e-8), x, atol=1e-12)  # refines otherwise


def test_position_limits_bound_the_velocity_and_the_target(kairos):
    """Near q_max the bound is (q_max - q)/dt; pushing into the limit never crosses it."""
    q = np.r_[0.0, 0.0, 0.0, kairos.q_home]
    joint = 3 + 2  # the elbow, limited to [-pi, pi]
    q[joint] = kairos.q_max[joint] - 2e-4
    state = state_at(kairos, q)
    ctrl = ClikController(kairos)
    ctrl.reset(state)
    p = ctrl.build_qp(state, CartesianReference.holding(state.p_world_ee, state.R_world_ee), DT)
    assert p.ub[joint] == pytest.approx(2e-4 / DT)
    assert p.ub[joint] < kairos.v_max[joint]
    np.testing.assert_allclose(p.lb[:3], -kairos.v_max[:3])  # unlimited base: speed only
    # Drive the elbow hard into its limit through the posture task.
    q_0 = kairos.q_home.copy()
    q_0[joint - 3] = kairos.q_max[joint] + 1.0
    push = ClikController(kairos, ClikConfig(q_0_arm=tuple(q_0), null_space_gain=50.0))
    push.reset(state)
    for _ in range(20):
        ref = CartesianReference.holding(state.p_world_ee, state.R_world_ee)
        cmd = push.compute(state, ref, DT)
        assert np.all(np.abs(cmd.joint_velocity) <= kairos.v_max + 1e-12)
        assert np.all(cmd.arm_position_target <= kairos.q_max[3:] + 1e-12)
    assert cmd.arm_position_target[joint - 3] == pytest.approx(kairos.q_max[joint], abs=1e-9)


def test_out_of_range_start_is_clipped_and_recovers(kairos):
    q = np.r_[0.0, 0.0, 0.0, kairos.q_home]
    q[5] = kairos.q_max[5] + 0.1
    state = state_at(kairos, q)
    ctrl = ClikController(kairos)
    ctrl.reset(state)
    assert ctrl.arm_position_target[2] == kairos.q_max[5]
    p = ctrl.build_qp(state, CartesianReference.holding(state.p_world_ee, state.R_world_ee), DT)
    assert np.all(p.lb <= p.ub)


# ---------------------------------------------------------------------------- null space
def test_null_space_step_does_not_move_the_end_effector(robot):
    rng = np.random.default_rng(4)
    for _ in range(10):
        state = state_at(robot, random_configuration(robot, rng))
        ref = CartesianReference.holding(state.p_world_ee, state.R_world_ee)
        ctrl = ClikController(robot)
        ctrl.reset(state)
        ctrl.build_qp(state, ref, DT)
        dq = ctrl.null_space_velocity(state)
        _, _, W3 = _weights(ctrl)
        qdot_0 = ctrl.config.null_space_gain * 2 * W3 @ (np.r_[0, 0, 0, robot.q_home] - state.q)
        J = state.J_ee_world
        assert np.linalg.norm(J @ dq) <= 1e-3 * np.linalg.norm(J @ qdot_0)
        assert (np.r_[0, 0, 0, robot.q_home] - state.q) @ W3 @ dq > 0  # L_2 decreases
        # Exact projector: N = I - J^+ J, J^+ = (J^T W1 J + k^2 W2)^-1 J^T W1.
        W1, W2, _ = _weights(ctrl)
        k = ctrl._k
        J_pinv = np.linalg.solve(J.T @ W1 @ J + k * k * W2, J.T @ W1)
        np.testing.assert_allclose(dq, (np.eye(robot.nv) - J_pinv @ J) @ qdot_0, atol=1e-10)
        # With (almost) no damping the projection is exact to round-off.
        exact = ClikController(robot, ClikConfig(damping_min=1e-6, damping_max=0.0))
        exact.reset(state)
        exact.build_qp(state, ref, DT)
        assert np.linalg.norm(J @ exact.null_space_velocity(state)) <= 1e-9


def test_posture_task_moves_the_base_not_the_grasp(kairos):
    """With the arm away from q_0 and the task at rest, the base moves and the grasp stays."""
    q = np.r_[0.0, 0.0, 0.0, kairos.q_home + np.array([0.3, 0.2, -0.2, 0.1, 0.0, 0.0])]
    state = state_at(kairos, q)
    ref = CartesianReference.holding(state.p_world_ee, state.R_world_ee)
    ctrl = ClikController(kairos)
    ctrl.reset(state)
    cmd = ctrl.compute(state, ref, DT)
    assert np.linalg.norm(cmd.base_velocity) > 1e-3
    assert np.linalg.norm(state.J_ee_world @ cmd.joint_velocity) <= 1e-4


# ---------------------------------------------------------------------------- warm start
def test_warm_start_repeat_same_answer(kairos):
    rng = np.random.default_rng(5)
    ctrl = ClikController(kairos, ClikConfig(qp_shortcut=False, qp_solver="proxqp"))  # ProxQP every call
    state, ref = _case(kairos, rng)
    ctrl.reset(state)
    p = ctrl.build_qp(state, ref, DT)
    first = ctrl.solve_qp(p)
    for _ in range(100):
        np.testing.assert_allclose(ctrl.solve_qp(p), first, atol=1e-9)
    assert ctrl.qp_calls == 101 and ctrl.solver_failures == 0


def test_warm_started_sequence_matches_cold_solves(kairos):
    """100 ticks along a smooth motion: warm answers equal fresh (cold) controllers' answers."""
    rng = np.random.default_rng(6)
    q = random_configuration(kairos, rng)
    warm = ClikController(kairos, ClikConfig(qp_shortcut=False, qp_solver="proxqp"))
    warm.reset(state_at(kairos, q))
    state0 = state_at(kairos, q)
    p_d, R_d = state0.p_world_ee.copy(), state0.R_world_ee.copy()
    for i in range(100):
        speed = 3.0 if 40 <= i < 60 else 0.2  # bounds active for a while in the middle
        q = q + np.r_[1e-4, -1e-4, 2e-4, rng.normal(0.0, 1e-4, kairos.n_arm)]
        state = state_at(kairos, q)
        p_d = p_d + DT * np.array([speed, 0.1, 0.0])
        ref = CartesianReference.holding(p_d, R_d, [speed, 0.1, 0.0])
        # The warm controller's loop closes on its own integrated arm target (see the module
        # docstring), so the cold controller solves that same problem from scratch.
        problem = warm.build_qp(state, ref, DT)
        frozen = type(problem)(*(np.copy(f) if isinstance(f, np.ndarray) else f for f in problem))
        x_warm = warm.solve_qp(problem)
        cold = ClikController(kairos, ClikConfig(qp_shortcut=False, qp_solver="proxqp"))
        cold.reset(state)
        x_cold = cold.solve_qp(frozen)
        np.testing.assert_allclose(x_warm, x_cold, atol=1e-6)
    assert warm.solver_failures == 0


def test_qp_shortcut_gives_the_same_commands(kairos):
    rng = np.random.default_rng(7)
    q = random_configuration(kairos, rng)
    a = ClikController(kairos, ClikConfig(qp_shortcut=False))
    b = ClikController(kairos, ClikConfig(qp_shortcut=True))
    s0 = state_at(kairos, q)
    a.reset(s0)
    b.reset(s0)
    p_d, R_d = s0.p_world_ee.copy(), s0.R_world_ee.copy()
    for i in range(60):
        speed = 3.0 if 20 <= i < 30 else 0.2
        p_d = p_d + DT * np.array([0.0, speed, 0.0])
        state = state_at(kairos, q)
        ref = CartesianReference.holding(p_d, R_d, [0.0, speed, 0.0])
        ca, cb = a.compute(state, ref, DT), b.compute(state, ref, DT)
        np.testing.assert_allclose(cb.joint_velocity, ca.joint_velocity, atol=1e-6)
        q = np.r_[q[:3] + ca.base_velocity * DT, ca.arm_position_target]
    assert 0 < b.qp_calls < a.qp_calls == 60


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_reset_makes_episodes_deterministic(kairos, solver):
    """Bitwise: ProxQP alone differs by ~1e-13 between QP objects, the polish removes that; the
    exact active set has no state to differ in."""
    rng = np.random.default_rng(8)
    ctrl = ClikController(kairos, ClikConfig(qp_solver=solver))
    runs = []
    for _ in range(3):
        q = np.r_[0.1, 0.2, 0.3, kairos.q_home]
        state = state_at(kairos, q)
        ctrl.reset(state)
        p_d = state.p_world_ee.copy()
        out = []
        for i in range(30):
            speed = 3.0 if i >= 15 else 0.3  # bounds active in the second half
            p_d = p_d + DT * np.array([speed, 0.0, 0.0])
            ref = CartesianReference.holding(p_d, state.R_world_ee, [speed, 0.0, 0.0])
            out.append(ctrl.compute(state, ref, DT).joint_velocity)
        runs.append(np.array(out))
        rng.normal()  # unrelated work between episodes
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0], runs[2])
    other = ClikController(kairos, ClikConfig(qp_solver=solver))  # a second controller (another env) too
    state = state_at(kairos, np.r_[0.1, 0.2, 0.3, kairos.q_home])
    other.reset(state)
    p_d = state.p_world_ee.copy()
    for i in range(30):
        speed = 3.0 if i >= 15 else 0.3
        p_d = p_d + DT * np.array([speed, 0.0, 0.0])
        ref = CartesianReference.holding(p_d, state.R_world_ee, [speed, 0.0, 0.0])
        np.testing.assert_array_equal(other.compute(state, ref, DT).joint_velocity, runs[0][i])


# ------------------------------------------------------------------------- damping factor
def test_damping_factor_law_values():
    k_min, k_0, w_0 = 0.1, 2.0, 0.02
    assert damping_factor(0.0, k_min, k_0, w_0) == pytest.approx(k_min + k_0)
    assert damping_factor(w_0 / 2, k_min, k_0, w_0) == pytest.approx(k_min + k_0 / 4)
    assert damping_factor(0.75 * w_0, k_min, k_0, w_0) == pytest.approx(k_min + k_0 / 16)
    assert damping_factor(w_0, k_min, k_0, w_0) == k_min
    assert damping_factor(10 * w_0, k_min, k_0, w_0) == k_min
    ws = np.linspace(0.0, 2 * w_0, 50)
    ks = [damping_factor(w, k_min, k_0, w_0) for w in ws]
    assert np.all(np.diff(ks) <= 0) and min(ks) == k_min


def test_manipulability_is_sqrt_det_JJT(robot):
    rng = np.random.default_rng(9)
    for _ in range(10):
        state = state_at(robot, random_configuration(robot, rng, spread=1.5))
        J_a = state.J_ee_world[:, 3:]
        assert manipulability(J_a) == pytest.approx(math.sqrt(np.linalg.det(J_a @ J_a.T)),
                                                    rel=1e-9)
    singular = np.zeros((6, robot.n_arm))
    singular[:, 0] = 1.0
    assert manipulability(singular) == 0.0


def test_damping_grows_near_a_singularity(kairos):
    """The UR wrist aligned (q_5 = 0) is singular: w -> 0 and k -> k_min + k_0."""
    q = np.r_[0.0, 0.0, 0.0, kairos.q_home]
    q[3 + 4] = 0.0
    state = state_at(kairos, q)
    ctrl = ClikController(kairos)
    ctrl.reset(state)
    p = ctrl.build_qp(state, CartesianReference.holding(state.p_world_ee, state.R_world_ee), DT)
    cfg = ctrl.config
    assert p.manipulability < 1e-9
    assert p.damping == pytest.approx(cfg.damping_min + cfg.damping_max)
    home = state_at(kairos, np.r_[0.0, 0.0, 0.0, kairos.q_home])
    ctrl.reset(home)  # the CLIK evaluates J at its commanded configuration, set by reset
    regular = ctrl.build_qp(home, CartesianReference.holding(state.p_world_ee, state.R_world_ee), DT)
    assert regular.damping == cfg.damping_min


# ---------------------------------------------------------------------- gains and outputs
def test_gain_units(kairos):
    rng = np.random.default_rng(10)
    state, ref = _case(kairos, rng)
    for unit, K_eff in [("per_tick", np.array(ClikConfig().K) / DT),
                        ("per_second", np.array(ClikConfig().K))]:
        ctrl = ClikController(kairos, ClikConfig(K_unit=unit))
        ctrl.reset(state)
        p = ctrl.build_qp(state, ref, DT)
        W1, _, _ = _weights(ctrl)
        u = _task_velocity(state, ref, K_eff)
        np.testing.assert_allclose(p.g, -state.J_ee_world.T @ W1 @ u, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(ctrl.task_gain(DT), K_eff)


def test_arm_target_integrates_the_velocities(kairos):
    rng = np.random.default_rng(11)
    state, ref = _case(kairos, rng)
    ctrl = ClikController(kairos)
    ctrl.reset(state)
    np.testing.assert_array_equal(ctrl.arm_position_target, state.q[3:])
    total = np.zeros(kairos.n_arm)
    for _ in range(25):
        cmd = ctrl.compute(state, ref, DT)
        total += cmd.arm_velocity * DT
        np.testing.assert_array_equal(cmd.base_velocity, cmd.joint_velocity[:3])
        np.testing.assert_array_equal(cmd.arm_velocity, cmd.joint_velocity[3:])
    np.testing.assert_allclose(cmd.arm_position_target, state.q[3:] + total, atol=1e-12)
    assert isinstance(cmd, ClikCommand)
    other = ctrl.compute(state, ref, DT)
    for x, y in zip(cmd, other, strict=True):
        assert not np.shares_memory(x, y)


def test_closed_loop_tracks_a_moving_reference(kairos):
    """Kinematic plant (perfect servos): the grasp follows a 0.3 m/s reference within 1 mm."""
    q = np.r_[0.0, 0.0, 0.0, kairos.q_home]
    state = state_at(kairos, q)
    ctrl = ClikController(kairos)
    ctrl.reset(state)
    p_d, R_d = state.p_world_ee.copy(), state.R_world_ee.copy()
    v_d = np.array([0.3, -0.2, 0.05])
    for _ in range(300):
        p_d = p_d + v_d * DT
        cmd = ctrl.compute(state, CartesianReference.holding(p_d, R_d, v_d), DT)
        q = np.r_[q[:3] + cmd.base_velocity * DT, cmd.arm_position_target]
        state = state_at(kairos, q, cmd.joint_velocity)
    assert np.linalg.norm(p_d - state.p_world_ee) < 1e-3
    assert np.linalg.norm(pin.log3(R_d @ state.R_world_ee.T)) < 1e-2


def test_defaults_are_the_papers(kairos):
    cfg = ClikConfig()
    assert cfg.K == (0.1, 0.1, 0.1, 0.01, 0.01, 0.01)
    np.testing.assert_allclose(cfg.W_1, 100 * np.array([10, 10, 10, 5, 5, 5]))
    ctrl = ClikController(kairos, cfg)
    law = ctrl.law_parameters(1e-3)
    np.testing.assert_array_equal(law.w_2, [10, 10, 10] + [0.5] * 6)
    np.testing.assert_array_equal(law.ns_gain, 2 * cfg.null_space_gain * np.array([0, 0, 0] + [1.0] * 6))


@pytest.mark.parametrize("kwargs", [
    {"K": (0.1,) * 5},
    {"K": (0.1, 0.1, 0.1, 0.0, 0.01, 0.01)},
    {"K_unit": "per_minute"},
    {"W_1": (1.0,) * 5 + (-1.0,)},
    {"W_2": (1.0, 0.0)},
    {"W_3": (-1.0,)},
    {"null_space_gain": -1.0},
    {"damping_min": 0.0},
    {"damping_max": -0.1},
    {"manipulability_threshold": 0.0},
    {"eps_abs": math.nan},
    {"max_iter": 0},
    {"qp_solver": "osqp"},
    {"q_0_arm": (math.inf,)},
])
def test_config_validation(kwargs):
    with pytest.raises(ConfigError):
        ClikConfig(**kwargs)


@pytest.mark.parametrize("kwargs", [{"W_2": (1.0,) * 10}, {"W_3": (1.0,) * 8},
                                    {"q_0_arm": (0.0,) * 7}])
def test_config_checked_against_the_robot(kairos, kwargs):
    with pytest.raises(ConfigError):
        ClikController(kairos, ClikConfig(**kwargs))


def test_compute_needs_reset_and_positive_dt(kairos):
    state = state_at(kairos, np.r_[0.0, 0.0, 0.0, kairos.q_home])
    ref = CartesianReference.holding(state.p_world_ee, state.R_world_ee)
    ctrl = ClikController(kairos)
    with pytest.raises(ControllerNotResetError):
        ctrl.compute(state, ref, DT)
    ctrl.reset(state)
    with pytest.raises(ControllerInputError):
        ctrl.compute(state, ref, -DT)
