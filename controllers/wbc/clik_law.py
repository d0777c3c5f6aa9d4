"""The parameters of Kairos's whole-body CLIK (:mod:`controllers.wbc.clik_qp`): its config,
the numbers the law computes with (shared field by field with the compiled kernel), the
task gain and the singularity-robust damping.

Gain ``K`` and its units. The paper's ``K = diag(0.1 x3, 0.01 x3)`` multiplies the pose error
inside a velocity, so read literally it is in 1/s, giving 10 s and 100 s time constants:
an offset (position-servo sag under load, a push through the object) would be corrected
over tens of seconds. We read it instead as the fraction of the pose error corrected per
control tick, the usual discrete CLIK form ``q_{k+1} = q_k + J^+ (xdot_d dt + K e_k)``, i.e.
``K_eff = K / dt`` = 100/s (position) and 10/s (orientation) at 1 kHz. With ``K`` < 1 per tick
the discrete error map ``e <- (1 - K) e`` is stable, and the error of a unit step halves in
about 7 ticks. In a kinematic closed-loop check with first-order servo lags (arm 5-50 ms,
base 20-100 ms) this reading tracked a 0.36 m/s reference within 0.4 mm and removed a 0.01 rad
joint offset within ~50 ms, without oscillation; read as 1/s the same numbers lagged by
5-29 mm and still held a few mm of offset seconds after the reference stopped.
``K_unit="per_second"`` uses the paper's numbers as 1/s instead.

Damping factor ``k`` from the arm's manipulability ``w = sqrt(det(J_a J_a^T))`` (Yoshikawa
1985; ``J_a`` = the arm's 6 columns of J) with the singularity-robust law of Nakamura and
Hanafusa (1986, "Inverse kinematic solutions with singularity robustness for robot
manipulator control", ASME J. Dyn. Syst. Meas. Control 108(3):163-171), the
manipulability-based variant also discussed by Chiaverini (1997, "Singularity-robust
task-priority redundancy resolution for real-time kinematic control of robot manipulators",
IEEE Trans. Robot. Autom. 13(3):398-410, who prefers the smallest singular value):

    k = k_min + k_0 (1 - w / w_0)^2   if w < w_0,     k = k_min   otherwise.

(Nakamura-Hanafusa put ``k_0 (1 - w/w_0)^2`` on the damping of ``J J^T + lambda I``; here that
shape is given to the paper's ``k``, whose square multiplies ``W_2``.) ``k_min > 0`` keeps the
QP strictly convex and well conditioned away from singularities (ProxSuite lost accuracy with
regularisation ~1e-3, see NOTES).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.linalg.lapack import dpotrf

from controllers.errors import ConfigError
from controllers.robot_model import N_BASE, RobotModel
from controllers.wbc.reference import ControllerInputError

__all__ = ["QP_SOLVERS", "SOLVER_SETTINGS", "ClikConfig", "ClikLawParameters", "damping_factor",
           "manipulability", "task_gain"]

QP_SOLVERS: tuple[str, ...] = ("active_set", "proxqp")
"""What may solve the CLIK's QP (:attr:`ClikConfig.qp_solver`)."""

_PAPER_K = (0.1, 0.1, 0.1, 0.01, 0.01, 0.01)
_PAPER_W_1 = tuple(100.0 * w for w in (10.0, 10.0, 10.0, 5.0, 5.0, 5.0))


def _tuple(name: str, value: object, length: int | None, positive: bool) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a sequence of floats, got {value!r}") from exc
    if length is not None and arr.shape != (length,):
        raise ConfigError(f"{name} must have {length} entries, got {arr.size}")
    ok = (arr > 0).all() if positive else (arr >= 0).all()
    if not (np.isfinite(arr).all() and ok):
        raise ConfigError(f"{name} must be finite and {'> 0' if positive else '>= 0'}, "
                          f"got {arr.tolist()}")
    return tuple(float(x) for x in arr)


def _positive(name: str, value: float, allow_zero: bool = False) -> None:
    if not (np.isfinite(value) and (value >= 0 if allow_zero else value > 0)):
        raise ConfigError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class ClikConfig:
    """Parameters of the Kairos whole-body CLIK (defaults: paper Sec. IV-B).

    Diagonal matrices are given by their diagonals; the ``n_b + n_a`` sized ones default to
    the paper's pattern for the robot they are used with.

    Attributes:
        K: pose-error gain, (6,), paper's numbers; units set by ``K_unit``.
        K_unit: ``"per_tick"`` (default: ``K_eff = K / dt`` [1/s]) or ``"per_second"``
            (``K_eff = K`` [1/s]).
        W_1: task weights (6,) [-].
        W_2: damping weights (n_b + n_a,); None: ``(10 x n_b, 0.5 x n_a)``.
        W_3: posture weights (n_b + n_a,), >= 0; None: ``(0 x n_b, 1 x n_a)``.
        q_0_arm: posture target of the arm [rad], (n_a,); None: the model's ``q_home``.
        null_space_gain: gain on ``-grad L_2 = 2 W_3 (q_0 - q)`` [1/s].
        damping_min: ``k_min`` [-], > 0.
        damping_max: ``k_0``, the extra damping reached at w = 0 [-], >= 0.
        manipulability_threshold: ``w_0`` [m^3-like units of sqrt(det(J_a J_a^T))], > 0.
        qp_solver: what solves the first task's QP on ticks where a bound binds:
            ``"active_set"`` (default: :func:`controllers.wbc.dual_qp.solve_dual_qp`, an exact
            dual active-set method, the same answer to round-off in both loops, run in C++
            without the GIL by the compiled loop) or ``"proxqp"`` (ProxSuite's dense ProxQP,
            warm-started, with ``eps_abs`` and ``polish``; the compiled loop calls it through
            Python).
        eps_abs: ProxQP absolute tolerance (``qp_solver="proxqp"``).
        max_iter: ProxQP's iteration cap, or the active-set method's step cap.
        qp_shortcut: if True, ``solve_qp`` first computes the unconstrained minimiser
            ``P^-1 (-g)`` (one Cholesky of P, which the null-space step needs anyway) and calls
            ProxQP only when that point violates a bound; a feasible unconstrained minimiser of
            a strictly convex QP is its solution, so the answers agree to the solver's tolerance.
            On by default: besides halving the cost, it makes episodes reproducible. ProxQP's
            answers differ by ~1e-13 between runs (they depend on the process's allocation
            history), and the closed loop amplified that to 1e-7 within a 7 s episode; the
            closed form is deterministic and exact. ProxQP (warm-started from its last
            solution) still solves every tick where a bound binds.
        polish: (``qp_solver="proxqp"``) if True, ProxQP's answer is refined by one exact
            solve on the active set it found (the free joints solve
            ``H_FF x_F = -(g_F + H_FA x_A)``), kept only if it passes the KKT checks. This
            makes the answer exact to round-off and deterministic: ProxQP 0.8.0's own results
            differ by ~1e-13 between QP objects fed the same data, which would break bitwise
            seed reproducibility of episodes.
        servo_velocity_feedforward: send the arm's commanded joint velocities to the UR's
            position servos with the target (``ClikCommand.arm_velocity``; the env adds
            ``kv / kp`` times it to the set point, as UR's servoj takes a target with its
            velocity), so the servos' damping pulls toward the commanded speed, not toward
            zero. On by default (the hardware's way); off, the servos lag the target by
            ``kv / kp`` (50 ms) times the joint speed.
    """

    K: tuple[float, ...] = _PAPER_K
    K_unit: Literal["per_tick", "per_second"] = "per_tick"
    W_1: tuple[float, ...] = _PAPER_W_1
    W_2: tuple[float, ...] | None = None
    W_3: tuple[float, ...] | None = None
    q_0_arm: tuple[float, ...] | None = None
    null_space_gain: float = 0.5
    damping_min: float = 0.1
    damping_max: float = 2.0
    manipulability_threshold: float = 0.02
    qp_solver: Literal["active_set", "proxqp"] = "active_set"
    eps_abs: float = 1e-9
    max_iter: int = 1000
    qp_shortcut: bool = True
    polish: bool = True
    servo_velocity_feedforward: bool = True

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "K", _tuple("K", self.K, 6, positive=True))
        if self.K_unit not in ("per_tick", "per_second"):
            raise ConfigError(f"K_unit must be 'per_tick' or 'per_second', got {self.K_unit!r}")
        s(self, "W_1", _tuple("W_1", self.W_1, 6, positive=True))
        if self.W_2 is not None:
            s(self, "W_2", _tuple("W_2", self.W_2, None, positive=True))
        if self.W_3 is not None:
            s(self, "W_3", _tuple("W_3", self.W_3, None, positive=False))
        if self.q_0_arm is not None:
            arr = np.asarray(self.q_0_arm, dtype=float).reshape(-1)
            if not np.isfinite(arr).all():
                raise ConfigError(f"q_0_arm must be finite, got {arr.tolist()}")
            s(self, "q_0_arm", tuple(float(x) for x in arr))
        _positive("null_space_gain", self.null_space_gain, allow_zero=True)
        _positive("damping_min", self.damping_min)
        _positive("damping_max", self.damping_max, allow_zero=True)
        _positive("manipulability_threshold", self.manipulability_threshold)
        if self.qp_solver not in QP_SOLVERS:
            raise ConfigError(f"qp_solver must be one of {list(QP_SOLVERS)}, got {self.qp_solver!r}")
        _positive("eps_abs", self.eps_abs)
        if not (isinstance(self.max_iter, int) and self.max_iter > 0):
            raise ConfigError(f"max_iter must be a positive int, got {self.max_iter!r}")


@dataclass(frozen=True, kw_only=True, eq=False)
class ClikLawParameters:
    """Every number the CLIK's closed-form path uses, derived from a :class:`ClikConfig` and
    the robot in one place (:meth:`build`). The Python controller computes with these fields,
    and the compiled kernel gets exactly these fields (``controllers/wbc/kernels.hpp``'s
    ``ClikParams``, copied field by field by ``cocarry_env.loop.compiled``). ProxQP's settings
    (``eps_abs``, ``polish``: :data:`SOLVER_SETTINGS`) stay with the controller's ProxQP,
    which both loops call on ticks where a bound binds when ``qp_solver="proxqp"``.

    Attributes:
        dt: the tick length the gains and bounds are for [s]; None until known (the fields
            that depend on it are then None).
        neg_K_eff: ``-K_eff`` [1/s] for ``dt``, (6,).
        w_1: task weights, (6,); ``w_2``: damping weights, (nv,).
        ns_gain: ``2 null_space_gain W_3`` [1/s], (nv,); ``ns_active``: any of it > 0.
        qp_shortcut: the closed form on ticks where no bound binds.
        v_max: joint speed limits, (nv,).
        q_min_dt, q_max_dt: the joint limits over ``dt``, (nv,); ``inv_dt``: ``1 / dt``.
        guard_bounds: the base is position-limited, so ``q`` may lie outside its limits.
        damping_min, damping_max, manipulability_threshold: ``k_min``, ``k_0``, ``w_0``.
        q_0: posture target, (nv,) (the base rows count only where ``W_3``'s do).
        servo_feedforward: the command carries the arm velocity to the servos (else zeros).
        exact_qp: ``qp_solver == "active_set"``: the law solves its QP itself (both loops).
        qp_max_steps: the active-set method's step cap (``max_iter``).
    """

    dt: float | None
    neg_K_eff: np.ndarray | None
    w_1: np.ndarray
    w_2: np.ndarray
    ns_gain: np.ndarray
    ns_active: bool
    qp_shortcut: bool
    v_max: np.ndarray
    q_min_dt: np.ndarray | None
    q_max_dt: np.ndarray | None
    inv_dt: float | None
    guard_bounds: bool
    damping_min: float
    damping_max: float
    manipulability_threshold: float
    q_0: np.ndarray
    servo_feedforward: bool
    exact_qp: bool
    qp_max_steps: int

    @classmethod
    def build(cls, config: ClikConfig, model: RobotModel, dt: float | None = None) -> ClikLawParameters:
        """The law's parameters for this config on this robot and ticks of ``dt`` [s] (None:
        not known yet).

        Raises:
            ConfigError: ``W_2``, ``W_3`` or ``q_0_arm`` sized for another robot, or a model
                without valid speed limits.
            ControllerInputError: ``dt`` not > 0.
        """
        nv, na = model.nv, model.n_arm
        w_2 = config.W_2 if config.W_2 is not None else (10.0,) * N_BASE + (0.5,) * na
        w_3 = config.W_3 if config.W_3 is not None else (0.0,) * N_BASE + (1.0,) * na
        if len(w_2) != nv:
            raise ConfigError(f"W_2 must have n_b + n_a = {nv} entries, got {len(w_2)}")
        if len(w_3) != nv:
            raise ConfigError(f"W_3 must have n_b + n_a = {nv} entries, got {len(w_3)}")
        q_0_arm = model.q_home if config.q_0_arm is None else np.array(config.q_0_arm)
        if q_0_arm.shape != (na,):
            raise ConfigError(f"q_0_arm must have n_a = {na} entries, got {q_0_arm.size}")
        q_0 = np.zeros(nv)
        q_0[N_BASE:] = q_0_arm
        v_max = np.array(model.v_max, dtype=float)
        if v_max.shape != (nv,) or not (np.isfinite(v_max).all() and (v_max > 0).all()):
            raise ConfigError(f"model.v_max must be finite, > 0 and of shape ({nv},)")
        q_min = np.array(model.q_min, dtype=float)
        q_max = np.array(model.q_max, dtype=float)
        ns_gain = (2.0 * config.null_space_gain) * np.array(w_3)
        neg_K_eff = q_min_dt = q_max_dt = inv_dt = None
        if dt is not None:
            if not dt > 0:
                raise ControllerInputError(f"dt must be > 0, got {dt!r}")
            inv_dt = 1.0 / dt
            neg_K_eff = -task_gain(config, dt)
            q_min_dt = q_min * inv_dt
            q_max_dt = q_max * inv_dt
        return cls(
            dt=dt, neg_K_eff=neg_K_eff, w_1=np.array(config.W_1), w_2=np.array(w_2),
            ns_gain=ns_gain, ns_active=bool((ns_gain > 0).any()), qp_shortcut=config.qp_shortcut,
            v_max=v_max, q_min_dt=q_min_dt, q_max_dt=q_max_dt, inv_dt=inv_dt,
            # The cheap bounds assume q inside its limits: true for the arm target (clipped at
            # reset, then kept inside by the bounds) and for an unlimited base.
            guard_bounds=bool(np.isfinite(q_min[:N_BASE]).any() or np.isfinite(q_max[:N_BASE]).any()),
            damping_min=config.damping_min, damping_max=config.damping_max,
            manipulability_threshold=config.manipulability_threshold, q_0=q_0,
            servo_feedforward=bool(config.servo_velocity_feedforward),
            exact_qp=config.qp_solver == "active_set", qp_max_steps=int(config.max_iter),
        )


# ClikConfig fields that set ProxQP, not the law: the controller's ProxQP reads them, and
# both loops call it (the compiled one through solve_problem_in_buffers) with qp_solver="proxqp".
SOLVER_SETTINGS = ("eps_abs", "polish")


def task_gain(config: ClikConfig, dt: float) -> np.ndarray:
    """``K_eff`` [1/s], (6,): ``K / dt`` for ``K_unit="per_tick"``, else ``K``."""
    K = np.array(config.K)
    return K / dt if config.K_unit == "per_tick" else K


def manipulability(J_arm: np.ndarray) -> float:
    """Yoshikawa's manipulability ``sqrt(det(J_a J_a^T))`` of a 6 x n_a Jacobian (0 if singular)."""
    c, info = dpotrf(J_arm.dot(J_arm.T), lower=0, clean=0)
    if info != 0:
        return 0.0
    w = 1.0  # det(U^T U) = prod(diag(U))^2
    for i in range(c.shape[0]):
        w *= c[i, i]
    return abs(float(w))


def damping_factor(w: float, k_min: float, k_0: float, w_0: float) -> float:
    """Nakamura-Hanafusa (1986) law with a floor: ``k_min + k_0 (1 - w/w_0)^2`` if w < w_0.

    Args:
        w: manipulability of the arm (see :func:`manipulability`).
        k_min: floor of the damping factor (> 0 keeps the QP well conditioned).
        k_0: extra damping reached at w = 0.
        w_0: manipulability below which the extra damping starts.

    Returns:
        the damping factor ``k`` [-] (the paper's k; ``k^2`` multiplies ``W_2``).
    """
    if w >= w_0:
        return k_min
    r = 1.0 - w / w_0
    return k_min + k_0 * r * r
