"""Kairos's weighted whole-body closed-loop inverse kinematics (paper Section III-B, L_1, L_2).

First task (paper's L_1), a dense QP in the joint velocities ``qdot`` (n_b + n_a):

    L_1 = ||xdot_d + K (x_d - x) - J qdot||^2_{W_1} + ||k qdot||^2_{W_2}
    min_qdot 1/2 qdot^T P qdot + g^T qdot,   lb <= qdot <= ub,
    P = J^T W_1 J + k^2 W_2,    g = -J^T W_1 u,    u = xdot_d + K_eff (x_d - x).

(L_1 / 2 expanded; the constant is dropped.) Without active bounds the minimiser is the
weighted damped least-squares solution ``qdot = J^+ u`` with

    J^+ = (J^T W_1 J + k^2 W_2)^-1 J^T W_1 = W_2^-1 J^T (J W_2^-1 J^T + k^2 W_1^-1)^-1

(push-through identity), which the tests check the QP against.

Bounds: per joint ``lb = max(-v_max, (q_min - q)/dt)``, ``ub = min(v_max, (q_max - q)/dt)``
(kept ordered if ``q`` is already outside its range), with ``q`` the configuration being
commanded: the measured base pose and the arm's integrated position target.

The gain ``K`` (read per tick), the damping factor ``k`` and every other number of the law come
from :mod:`controllers.wbc.clik_law` (:class:`~controllers.wbc.clik_law.ClikConfig`,
:class:`~controllers.wbc.clik_law.ClikLawParameters`); this
module builds and solves the QP with them and runs the controller.

Second task (paper's L_2 = ||q_0 - q||^2_{W_3}): its negative gradient, scaled by a gain,
``qdot_0 = gain * 2 W_3 (q_0 - q)`` [rad/s], is projected onto the null space of the first
task with ``N = I - J^+ J`` (``J^+`` the same weighted damped pseudo-inverse as the QP's, so
``J N`` is of order ``k^2`` and vanishes as ``k -> 0``), added to the QP solution, and the sum is
clipped to the same bounds (a clipped joint may then leak a little into the task; the QP
solution itself always respects them). ``q_0`` of the arm is the model's ``q_home``; the base
rows of ``W_3`` are 0 in the paper, so the base is left free and moves to let the arm return
home.

Solver (``ClikConfig.qp_solver``): by default the exact dual active-set method of
:mod:`controllers.wbc.dual_qp` on ticks where a bound binds (a strictly convex QP of 9
variables: it ends in a few steps at the exact minimiser, needs no warm start, and the compiled
loop runs the same method in C++ without the GIL). With ``qp_solver="proxqp"``: one
``proxsuite.proxqp.dense.QP`` (n = n_b + n_a, box constraints only) per episode,
created at ``reset``, ``init`` on the first tick and ``update(H, g, l_box, u_box)`` afterwards,
warm-started from the previous tick (``WARM_START_WITH_PREVIOUS_RESULT``, set before ``init``:
in 0.8.0 setting it between ``init`` and the first ``solve`` segfaults), ``eps_abs = 1e-9``,
``eps_rel = 0``. The cost is not rescaled: dividing it by max(W_1) made the absolute
tolerance loose and cost accuracy. By default the answer is then polished on its active set
(exact and deterministic); ``qp_shortcut`` skips ProxQP on ticks where no bound binds.

Kinematics at the commanded configuration. As in the classic CLIK scheme (Siciliano 1990,
"A closed-loop inverse kinematic scheme for on-line joint-based robot control", Robotica 8),
the loop is closed on the configuration being commanded, ``q = [measured base pose,
integrated arm target]``: ``x``, ``J`` and the bounds are evaluated there, and the UR's own
position servos track the arm target, with the commanded velocity as their damping reference
(``servo_velocity_feedforward``) and the arm's gravity compensated by the servo, as the UR
controller does (``assets/robots/ur16e_arm.xml``). Closing it on the *measured* arm joints instead puts
the servos' lag inside a 100/s loop; in the simulated Kairos holding still that oscillated
with 2.6 cm of error, against 5 mm (the servo's gravity sag) this way. The base has no
position servo, so its measured pose is used and K corrects its drift.

Outputs: joint velocities; the base gets velocity commands, the arm (UR position servos) gets
an internally integrated position target ``q_a <- q_a + qdot_a dt`` (started at ``reset`` from
the measured arm joints, kept inside the joint limits) plus the velocity as feed-forward.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from proxsuite import proxqp
from scipy.linalg.lapack import dpotrf, dpotrs

from controllers.errors import ConfigError, SimulationError
from controllers.robot_model import N_BASE, RobotModel, RobotState, make_state, update_kinematics
from controllers.wbc.avoidance import (
    MAX_OBSTACLE_POINTS,
    AvoidanceConfig,
    AvoidanceLawParameters,
    ObstaclePoints,
    damper_rows,
    project_base_velocity,
)
from controllers.wbc.clik_law import (
    QP_SOLVERS,
    SOLVER_SETTINGS,
    ClikConfig,
    ClikLawParameters,
    damping_factor,
    manipulability,
    task_gain,
)
from controllers.wbc.dual_qp import SOLVED, solve_dual_qp
from controllers.wbc.reference import (
    CartesianReference,
    ControllerNotResetError,
    pose_error,
)

# The law's names are re-exported: this was their module, and `from controllers.wbc.clik_qp
# import ClikConfig` is how the stack and users reach them.
__all__ = [
    "QP_SOLVERS",
    "SOLVER_SETTINGS",
    "ClikCommand",
    "ClikConfig",
    "ClikController",
    "ClikLawParameters",
    "ClikQP",
    "damping_factor",
    "manipulability",
    "task_gain",
]

_ACTIVE_TOL = 1e-7  # a bound counts as active within this [m/s, rad/s] when polishing; also
# the largest change the polish may make when no bound is active
_FEAS_TOL = 1e-9  # bound violation accepted from the polished solve [m/s, rad/s]
_DUAL_TOL = 1e-7  # relative sign tolerance on the bound multipliers


class ClikQP(NamedTuple):
    """The first task's QP ``min 1/2 x^T H x + g^T x, lb <= x <= ub`` (x = qdot [m/s, rad/s]).

    The arrays are the controller's buffers: valid until its next ``build_qp``.
    """

    H: np.ndarray
    g: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    damping: float
    manipulability: float


class ClikCommand(NamedTuple):
    """One tick's command to Kairos (fresh arrays, safe to keep).

    Attributes:
        joint_velocity: whole-body joint velocities ``qdot_d`` [m/s, rad/s], (nv,).
        base_velocity: base velocity command ``[vx, vy, yaw rate]``, world, (3,).
        arm_position_target: integrated arm joint targets [rad], (n_a,).
        arm_velocity: the servos' velocity feed-forward [rad/s], (n_a,): the commanded arm
            joint velocities (zeros when ``servo_velocity_feedforward`` is off).
    """

    joint_velocity: np.ndarray
    base_velocity: np.ndarray
    arm_position_target: np.ndarray
    arm_velocity: np.ndarray


class ClikController:
    """Weighted whole-body CLIK of Kairos: a QP first task (exact active set, or warm-started
    ProxQP) plus a null-space posture task (paper Sec. III-B).

    Protocol: ``reset(state)`` once per episode (creates the QP and the arm's position target),
    then ``compute(state, reference, dt)`` every physics tick. ``build_qp`` / ``solve_qp`` /
    ``null_space_velocity`` expose the three steps for testing.

    Args:
        model: the robot (base joints first, then the arm).
        config: parameters; None uses the paper's values.
        avoidance: base obstacle avoidance (:mod:`controllers.wbc.avoidance`): on ticks where
            the first task's answer breaks a velocity damper of the points given to
            :meth:`set_obstacles`, the QP is solved again with the dampers as inequality rows
            on the base columns (so the arm takes over what the base may not do) and the
            null-space posture term is left out that tick; None: off (the paper's CLIK).
    """

    def __init__(self, model: RobotModel, config: ClikConfig | None = None,
                 avoidance: AvoidanceConfig | None = None) -> None:
        self.model = model
        self.avoidance = avoidance
        self._obstacles = ObstaclePoints()
        self._damper_A = np.zeros((MAX_OBSTACLE_POINTS, N_BASE))  # the compiled loop's damper rows
        self._damper_b = np.zeros(MAX_OBSTACLE_POINTS)
        self._avoid_qp: dict[int, proxqp.dense.QP] = {}  # by number of damper rows
        # qp_calls, solver_failures, damper_ticks: an array, so the compiled loop counts here too
        self._counters = np.zeros(3, dtype=np.int64)
        self._config = config if config is not None else ClikConfig()
        self._law = law = ClikLawParameters.build(self._config, model)
        nv = model.nv
        # Buffers.
        self._e = np.zeros(6)
        self._H = np.zeros((nv, nv))
        self._H_diag = np.einsum("ii->i", self._H)  # writable view of diag(H)
        self._g = np.zeros(nv)
        self._lb = np.zeros(nv)
        self._ub = np.zeros(nv)
        self._qs = np.zeros(nv)
        self._q_cmd = np.zeros(nv)  # [measured base pose, integrated arm target]
        self._kin = make_state(model)  # kinematics at _q_cmd (the loop closes there)
        self._w1J = np.zeros((6, nv))
        self._w_1_col = law.w_1[:, None].copy()
        self._v_max_neg = -law.v_max
        self._k = law.damping_min
        self._P_chol: np.ndarray | None = None  # Cholesky factor of this tick's P, lazily
        self._qp: proxqp.dense.QP | None = None
        self._qp_initialised = False

    @property
    def qp_calls(self) -> int:
        """Ticks that solved the QP (all of them unless ``qp_shortcut``), since the reset."""
        return int(self._counters[0])

    @qp_calls.setter
    def qp_calls(self, value: int) -> None:
        self._counters[0] = value

    @property
    def solver_failures(self) -> int:
        """Solves that did not succeed (the closed form, clipped or projected, was used)."""
        return int(self._counters[1])

    @solver_failures.setter
    def solver_failures(self, value: int) -> None:
        self._counters[1] = value

    @property
    def damper_ticks(self) -> int:
        """Ticks on which a velocity damper bound the base."""
        return int(self._counters[2])

    @damper_ticks.setter
    def damper_ticks(self, value: int) -> None:
        self._counters[2] = value

    @property
    def config(self) -> ClikConfig:
        """The controller's parameters (read-only: build a new controller for others)."""
        return self._config

    # ----------------------------------------------------------------------------- protocol
    def reset(self, state: RobotState, arm_target: np.ndarray | None = None) -> None:
        """Start an episode: new QP (cold, deterministic), arm target = the measured arm joints
        or, when given, ``arm_target`` (the servos' current set point: a servo holding a load
        sits off its target, and restarting from the measured angles would drop the load);
        clipped into the joint limits."""
        model = self.model
        np.clip(state.q, model.q_min, model.q_max, out=self._q_cmd)
        if arm_target is not None:
            target = np.asarray(arm_target, dtype=float)
            if target.shape != (self.model.n_arm,):
                raise ConfigError(
                    f"arm_target must have n_a = {self.model.n_arm} entries, got {target.shape}")
            np.clip(target, model.q_min[N_BASE:], model.q_max[N_BASE:], out=self._q_cmd[N_BASE:])
        self._q_cmd[:N_BASE] = state.q[:N_BASE]
        qp = proxqp.dense.QP(self.model.nv, 0, 0, True)
        st = qp.settings
        st.eps_abs = self._config.eps_abs
        st.eps_rel = 0.0
        st.max_iter = self._config.max_iter
        st.verbose = False
        # proxsuite 0.8.0 segfaults if this is set after init() but before the first solve();
        # set it before init(), which is safe.
        st.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._qp = qp
        self._qp_initialised = False
        self._counters[:] = 0
        self._obstacles.clear()

    @property
    def arm_position_target(self) -> np.ndarray:
        """The integrated arm joint target [rad], (n_a,) (a copy)."""
        return self._q_cmd[N_BASE:].copy()

    def task_gain(self, dt: float) -> np.ndarray:
        """``K_eff`` [1/s], (6,): ``K / dt`` for ``K_unit="per_tick"``, else ``K``."""
        return task_gain(self._config, dt)

    def _set_dt(self, dt: float) -> None:
        self._law = ClikLawParameters.build(self._config, self.model, dt)

    def law_parameters(self, dt: float) -> ClikLawParameters:
        """The law's parameters for ticks of ``dt`` [s] (what the compiled kernel runs on)."""
        if dt != self._law.dt:
            self._set_dt(dt)
        return self._law

    def state_buffers(self) -> dict[str, np.ndarray]:
        """The controller's state, as arrays updated in place by whichever loop runs it: the
        commanded configuration ``q_cmd``, the QP of the tick (``H``, ``g``, ``lb``, ``ub``:
        the compiled loop writes them before calling :meth:`solve_problem_in_buffers`), the
        obstacle points (``obstacles``, ``n_obstacles``) and the damper rows the compiled loop
        writes before :meth:`solve_dampers_in_buffers` (``damper_A``, ``damper_b``), and the
        counters behind ``qp_calls``, ``solver_failures`` and ``damper_ticks`` (``counters``)."""
        return {"q_cmd": self._q_cmd, "H": self._H, "g": self._g, "lb": self._lb, "ub": self._ub,
                "obstacles": self._obstacles.points, "n_obstacles": self._obstacles.count,
                "damper_A": self._damper_A, "damper_b": self._damper_b, "counters": self._counters}

    def solve_problem_in_buffers(self, damping: float, manipulability: float) -> np.ndarray:
        """:meth:`solve_qp` on the problem the compiled loop wrote into this controller's
        H, g, lb, ub buffers (same answer as the Python path: shortcut, ProxQP, polish)."""
        self._k = damping
        self._P_chol = None
        return self.solve_qp(ClikQP(self._H, self._g, self._lb, self._ub, damping, manipulability))

    def solve_dampers_in_buffers(self, damping: float, manipulability: float, m: int) -> np.ndarray:
        """:meth:`solve_with_dampers` on the problem and the first ``m`` damper rows the
        compiled loop wrote into this controller's buffers (the Python path's answer)."""
        self._k = damping
        self._P_chol = None
        problem = ClikQP(self._H, self._g, self._lb, self._ub, damping, manipulability)
        return self.solve_with_dampers(problem, self._damper_A[:m], self._damper_b[:m])

    def build_qp(self, state: RobotState, reference: CartesianReference, dt: float) -> ClikQP:
        """Matrices of the first task's QP for this tick (see the module docstring)."""
        if self._qp is None:
            raise ControllerNotResetError("call reset(state) before compute()")
        if dt != self._law.dt:
            self._set_dt(dt)
        law = self._law
        q = self._q_cmd
        q[:N_BASE] = state.q[:N_BASE]
        kin = update_kinematics(self.model, self._kin, q)
        J = kin.J_ee_world
        # -u = -(xdot_d + K_eff (x_d - x))
        nu = pose_error(reference.p_world_d, reference.R_world_d, kin.p_world_ee,
                        kin.R_world_ee, self._e)
        nu *= law.neg_K_eff
        nu -= reference.twist_d
        # Damping factor from the arm's manipulability.
        w = manipulability(J[:, N_BASE:])
        k = damping_factor(w, law.damping_min, law.damping_max, law.manipulability_threshold)
        self._k = k
        # P = J^T W_1 J + k^2 W_2,  g = -J^T W_1 u
        w1J = self._w1J
        np.multiply(self._w_1_col, J, out=w1J)
        np.matmul(J.T, w1J, out=self._H)
        self._H_diag += (k * k) * law.w_2
        np.matmul(nu, w1J, out=self._g)
        # Velocity bounds, aware of the position limits.
        lb, ub, qs = self._lb, self._ub, self._qs
        np.multiply(q, law.inv_dt, out=qs)
        np.subtract(law.q_min_dt, qs, out=lb)
        np.maximum(lb, self._v_max_neg, out=lb)
        np.subtract(law.q_max_dt, qs, out=ub)
        np.minimum(ub, law.v_max, out=ub)
        if law.guard_bounds:  # q may be outside its range: keep lb <= ub, |bounds| <= v_max
            np.minimum(lb, law.v_max, out=lb)
            np.maximum(ub, self._v_max_neg, out=ub)
        self._P_chol = None
        return ClikQP(self._H, self._g, lb, ub, k, w)

    def _factor(self) -> np.ndarray:
        if self._P_chol is None:
            c, info = dpotrf(self._H, lower=0, clean=0)
            if info != 0:  # k_min > 0 makes P > 0; only non-finite input gets here
                raise SimulationError("CLIK Hessian is not positive definite (non-finite state?)")
            self._P_chol = c
        return self._P_chol

    def solve_qp(self, problem: ClikQP) -> np.ndarray:
        """Solve the first task's QP: exactly (``qp_solver="active_set"``), or with ProxQP
        warm-started from the previous tick.

        Returns:
            ``qdot`` (nv,) (a new array). If the solver does not succeed, the closed form
            ``P^-1 (-g)`` clipped to the bounds is returned and ``solver_failures`` is
            incremented.
        """
        qp = self._qp
        if qp is None:
            raise ControllerNotResetError("call reset(state) before compute()")
        if self._law.qp_shortcut and problem.H is self._H:
            x = dpotrs(self._factor(), problem.g, lower=0)[0]
            np.negative(x, out=x)
            if (x >= problem.lb).all() and (x <= problem.ub).all():
                return x
        self.qp_calls += 1
        if self._law.exact_qp:
            result = solve_dual_qp(problem.H, problem.g, problem.lb, problem.ub,
                                   max_steps=self._law.qp_max_steps)
            if result.status == SOLVED:
                return result.x
            return self._clipped_closed_form(problem)
        if self._qp_initialised:
            qp.update(H=problem.H, g=problem.g, l_box=problem.lb, u_box=problem.ub)
        else:
            qp.init(problem.H, problem.g, None, None, None, None, None, problem.lb, problem.ub)
            self._qp_initialised = True
        qp.solve()
        if qp.results.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED:
            x = qp.results.x.copy()
            return self._polish(problem, x) if self._config.polish else x
        return self._clipped_closed_form(problem)

    def _clipped_closed_form(self, problem: ClikQP) -> np.ndarray:
        """A failed solve's answer: ``P^-1 (-g)`` clipped to the bounds (counted)."""
        self.solver_failures += 1
        c, _ = dpotrf(problem.H, lower=0, clean=0)
        x = dpotrs(c, problem.g, lower=0)[0]
        np.negative(x, out=x)
        np.minimum(x, problem.ub, out=x)
        np.maximum(x, problem.lb, out=x)
        return x

    def _polish(self, problem: ClikQP, x: np.ndarray) -> np.ndarray:
        """Exact solution on the active set of ``x``, if it satisfies the KKT conditions."""
        H, g, lb, ub = problem.H, problem.g, problem.lb, problem.ub
        lo, hi = x - lb, ub - x
        if lo.min() > _ACTIVE_TOL and hi.min() > _ACTIVE_TOL:  # nothing active: closed form
            y = dpotrs(self._factor(), g, lower=0)[0] if H is self._H else np.linalg.solve(H, g)
            np.negative(y, out=y)
            return y if np.abs(y - x).max() < _ACTIVE_TOL else x  # so y is inside too
        at_ub = hi <= _ACTIVE_TOL
        at_lb = lo <= _ACTIVE_TOL
        y = np.where(at_ub, ub, np.where(at_lb, lb, 0.0))
        free = ~(at_ub | at_lb)
        if free.any():
            y[free] = np.linalg.solve(H[np.ix_(free, free)], -(g[free] + H[free] @ y))
            if not ((y[free] >= lb[free] - _FEAS_TOL).all()
                    and (y[free] <= ub[free] + _FEAS_TOL).all()):
                return x
        grad = H @ y + g  # = -z_ub on upper-active joints, +z_lb on lower-active ones
        tol = _DUAL_TOL * (1.0 + np.abs(g).max())
        if (grad[at_ub] > tol).any() or (grad[at_lb] < -tol).any():
            return x
        return y

    def set_obstacles(self, points_world: np.ndarray) -> None:
        """The obstacle points the base must keep clear of (world x, y) [m], (k, 2), as this
        robot's own sensor last saw them; used while ``avoidance`` is set (``reset`` clears
        them: an episode starts with none until its first scan)."""
        self._obstacles.set(points_world)

    def solve_with_dampers(self, problem: ClikQP, A: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The first task's QP with the base's velocity dampers ``A qdot_base >= b`` added
        (exactly, or by ProxQP warm-started per number of rows); if it fails, the
        unconstrained answer's base part projected on the dampers."""
        self.damper_ticks += 1
        nv, m = self.model.nv, len(b)
        C = np.zeros((m, nv))
        C[:, :N_BASE] = A
        if self._law.exact_qp:
            result = solve_dual_qp(problem.H, problem.g, problem.lb, problem.ub, C, b,
                                   max_steps=self._law.qp_max_steps)
            if result.status == SOLVED:
                return result.x
            return self._projected_closed_form(problem, A, b)
        upper = np.full(m, 1e20)
        qp = self._avoid_qp.get(m)
        if qp is None:
            qp = proxqp.dense.QP(nv, 0, m, True)
            qp.settings.eps_abs = self._config.eps_abs
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = self._config.max_iter
            qp.init(problem.H, problem.g, None, None, C, b, upper, problem.lb, problem.ub)
            self._avoid_qp[m] = qp
        else:
            qp.update(H=problem.H, g=problem.g, C=C, l=b, u=upper, l_box=problem.lb, u_box=problem.ub)
        qp.solve()
        if qp.results.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED:
            return qp.results.x.copy()
        return self._projected_closed_form(problem, A, b)

    def _projected_closed_form(self, problem: ClikQP, A: np.ndarray, b: np.ndarray) -> np.ndarray:
        """A failed damper solve's answer: the closed form with its base part projected on the
        dampers (the avoidance's own projection), clipped to the bounds (counted)."""
        self.solver_failures += 1
        x = dpotrs(self._factor(), problem.g, lower=0)[0] if problem.H is self._H else np.linalg.solve(
            problem.H, problem.g)
        np.negative(x, out=x)
        law = AvoidanceLawParameters.build(self.avoidance)
        x[:N_BASE] = project_base_velocity(x[:N_BASE], A, b, tuple(law.weights), law.iterations)
        np.minimum(x, problem.ub, out=x)
        np.maximum(x, problem.lb, out=x)
        return x

    def null_space_velocity(self, state: RobotState) -> np.ndarray:
        """``N qdot_0``, ``qdot_0 = gain 2 W_3 (q_0 - q)``, ``N = I - J^+ J`` [rad/s], (nv,).

        ``J^+ = P^-1 J^T W_1`` is the first task's weighted damped pseudo-inverse with this
        tick's P (call after ``build_qp``); ``q`` is the commanded configuration. New array.
        """
        qdot_0 = np.subtract(self._law.q_0, self._q_cmd)
        qdot_0 *= self._law.ns_gain
        r = self._kin.J_ee_world.dot(qdot_0).dot(self._w1J)  # J^T W_1 J qdot_0
        qdot_0 -= dpotrs(self._factor(), r, lower=0)[0]
        return qdot_0

    def compute(self, state: RobotState, reference: CartesianReference, dt: float) -> ClikCommand:
        """One control tick: QP first task, null-space posture task, clip, integrate the arm.

        Args:
            state: the robot's updated state.
            reference: desired pose and twist of the grasp site.
            dt: tick length [s] (bounds, ``K_eff`` for ``"per_tick"``, arm integration).
        """
        problem = self.build_qp(state, reference, dt)
        qdot = self.solve_qp(problem)
        if self._law.ns_active:
            qdot += self.null_space_velocity(state)
        np.minimum(qdot, problem.ub, out=qdot)
        np.maximum(qdot, problem.lb, out=qdot)
        if self.avoidance is not None and len(self._obstacles):
            A, b = damper_rows(self._q_cmd[:N_BASE], self._obstacles.view, self.avoidance)
            if len(b) and (A @ qdot[:N_BASE] < b - 1e-9).any():
                qdot = self.solve_with_dampers(problem, A, b)
        # The bounds keep q_arm + qdot_arm dt inside the joint limits (up to round-off).
        q_arm = self._q_cmd[N_BASE:]
        q_arm += qdot[N_BASE:] * dt
        arm_velocity = qdot[N_BASE:].copy() if self._law.servo_feedforward else np.zeros(len(q_arm))
        return ClikCommand(qdot, qdot[:N_BASE].copy(), q_arm.copy(), arm_velocity)
