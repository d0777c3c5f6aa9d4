"""Programmatic Pinocchio models of the two mobile manipulators, for the whole-body tests.

Until the robot MJCF files in ``assets/robots/`` exist, the controller tests build their
robots here: a planar omnidirectional base (``PrismaticX``, ``PrismaticY``, ``RevoluteZ``,
one joint per body, as ``RobotModel`` expects) carrying

* ``"moca"``: a 7-DoF arm with the Franka Panda's modified Denavit-Hartenberg kinematics,
  joint limits, speed limits and torque limits (Franka's published values), and
* ``"kairos"``: a 6-DoF arm with the UR16e's standard Denavit-Hartenberg kinematics and its
  published torque and speed limits.

Link masses and inertias are plausible round numbers, not the vendors' values: the tests
check the controllers against their equations, which hold for any positive-definite
inertia. Swap :func:`build_test_robot` for the asset loader once the MJCF files exist.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from controllers.robot_model import RobotModel, RobotState, make_state, update_state

BASE_HEIGHT = 0.45  # arm mount above the floor [m]
GRASP_OFFSET = 0.12  # grasp site beyond the flange, along the flange's z axis [m]

# Franka Panda, modified DH (Craig): T_i = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(q_i) TransZ(d_i)
_PANDA_A = (0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088)
_PANDA_D = (0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0)
_PANDA_ALPHA = (0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2)
_PANDA_FLANGE = 0.107
_PANDA_Q_MIN = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
_PANDA_Q_MAX = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
_PANDA_V_MAX = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
_PANDA_TAU_MAX = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
_PANDA_Q_HOME = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
_PANDA_MASS = (4.0, 4.0, 3.0, 3.0, 3.0, 1.5, 0.8)

# UR16e, standard DH: T_i = RotZ(q_i) TransZ(d_i) TransX(a_i) RotX(alpha_i)
_UR_D = (0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655)
_UR_A = (0.0, -0.4784, -0.36, 0.0, 0.0, 0.0)
_UR_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
_UR_Q_MIN = (-2 * np.pi, -2 * np.pi, -np.pi, -2 * np.pi, -2 * np.pi, -2 * np.pi)
_UR_Q_MAX = (2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi)
_UR_V_MAX = (2.094, 2.094, 3.142, 3.142, 3.142, 3.142)
_UR_TAU_MAX = (330.0, 330.0, 150.0, 56.0, 56.0, 56.0)
_UR_Q_HOME = (0.0, -1.2, 1.6, -1.97, -1.57, 0.0)
_UR_MASS = (7.4, 10.5, 4.3, 2.0, 2.0, 0.6)

BASE_V_MAX = (1.0, 1.0, 1.5)  # base speed limits [m/s, m/s, rad/s]


def _link_inertia(mass: float, com: np.ndarray) -> pin.Inertia:
    """A rod-like link of ``mass`` [kg] whose centre of mass sits at ``com`` [m]."""
    length = max(float(np.linalg.norm(com)) * 2.0, 0.1)
    radius = 0.05
    rot = np.diag([mass * (3 * radius**2 + length**2) / 12.0] * 2 + [mass * radius**2 / 2.0])
    return pin.Inertia(mass, com, rot)


def _add_base(model: pin.Model) -> int:
    """Planar base x, y, yaw (one joint per body); returns the yaw joint id."""
    inf = np.array([np.inf])
    big = np.array([1e3])
    jx = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "base_x", big, big, -inf, inf)
    jy = model.addJoint(jx, pin.JointModelPY(), pin.SE3.Identity(), "base_y", big, big, -inf, inf)
    jyaw = model.addJoint(
        jy, pin.JointModelRZ(), pin.SE3.Identity(), "base_yaw", big, big, -inf, inf
    )
    model.appendBodyToJoint(jx, pin.Inertia(1.0, np.zeros(3), np.eye(3) * 1e-3), pin.SE3.Identity())
    model.appendBodyToJoint(jy, pin.Inertia(1.0, np.zeros(3), np.eye(3) * 1e-3), pin.SE3.Identity())
    model.appendBodyToJoint(
        jyaw, pin.Inertia(60.0, np.array([0.0, 0.0, 0.2]), np.diag([3.0, 4.0, 5.0])),
        pin.SE3.Identity(),
    )
    return jyaw


def _rot_x(alpha: float) -> np.ndarray:
    return pin.utils.rotate("x", alpha)


def _build_panda(model: pin.Model, parent: int) -> int:
    mount = pin.SE3(np.eye(3), np.array([0.0, 0.0, BASE_HEIGHT]))
    joint = parent
    for i in range(7):
        local = pin.SE3(_rot_x(_PANDA_ALPHA[i]), np.zeros(3)) * pin.SE3(
            np.eye(3), np.array([_PANDA_A[i], 0.0, 0.0])
        ) * pin.SE3(np.eye(3), np.array([0.0, 0.0, _PANDA_D[i]]))
        placement = mount * local if i == 0 else local
        joint = model.addJoint(
            joint, pin.JointModelRZ(), placement, f"arm_{i + 1}",
            np.array([_PANDA_TAU_MAX[i]]), np.array([_PANDA_V_MAX[i]]),
            np.array([_PANDA_Q_MIN[i]]), np.array([_PANDA_Q_MAX[i]]),
        )
        nxt_d = _PANDA_D[i + 1] if i < 6 else _PANDA_FLANGE
        com = np.array([0.0, 0.0, 0.5 * nxt_d] if i % 2 == 0 else [0.0, -0.5 * nxt_d, 0.0])
        model.appendBodyToJoint(joint, _link_inertia(_PANDA_MASS[i], com), pin.SE3.Identity())
    return joint


def _build_ur16e(model: pin.Model, parent: int) -> int:
    joint = parent
    placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, BASE_HEIGHT]))
    for i in range(6):
        joint = model.addJoint(
            joint, pin.JointModelRZ(), placement, f"arm_{i + 1}",
            np.array([_UR_TAU_MAX[i]]), np.array([_UR_V_MAX[i]]),
            np.array([_UR_Q_MIN[i]]), np.array([_UR_Q_MAX[i]]),
        )
        # Placement of the next joint in this joint's frame (standard DH, after RotZ(q_i)).
        placement = pin.SE3(np.eye(3), np.array([_UR_A[i], 0.0, _UR_D[i]])) * pin.SE3(
            _rot_x(_UR_ALPHA[i]), np.zeros(3)
        )
        com = 0.5 * np.array([_UR_A[i], 0.0, _UR_D[i]])
        model.appendBodyToJoint(joint, _link_inertia(_UR_MASS[i], com), pin.SE3.Identity())
    return joint


def build_test_robot(robot_type: str) -> RobotModel:
    """A ``RobotModel``: ``"moca"`` (base + Panda-like 7-DoF) or ``"kairos"`` (UR16e-like 6-DoF)."""
    model = pin.Model()
    model.name = robot_type
    yaw = _add_base(model)
    if robot_type == "moca":
        last = _build_panda(model, yaw)
        flange = pin.SE3(np.eye(3), np.array([0.0, 0.0, _PANDA_FLANGE + GRASP_OFFSET]))
        q_min, q_max, v_max = _PANDA_Q_MIN, _PANDA_Q_MAX, _PANDA_V_MAX
        tau_max, q_home = _PANDA_TAU_MAX, _PANDA_Q_HOME
    elif robot_type == "kairos":
        last = _build_ur16e(model, yaw)
        flange = pin.SE3(np.eye(3), np.array([0.0, 0.0, GRASP_OFFSET]))
        q_min, q_max, v_max = _UR_Q_MIN, _UR_Q_MAX, _UR_V_MAX
        tau_max, q_home = _UR_TAU_MAX, _UR_Q_HOME
    else:
        raise ValueError(f"robot_type must be 'moca' or 'kairos', got {robot_type!r}")
    model.armature[3:] = 0.05
    ee = model.addFrame(pin.Frame("grasp_site", last, flange, pin.FrameType.OP_FRAME))
    n_arm = len(q_home)
    inf3 = (np.inf,) * 3
    return RobotModel(
        robot_type=robot_type,
        pin_model=model,
        ee_frame_id=ee,
        n_arm=n_arm,
        q_min=np.array((-np.inf,) * 3 + q_min),
        q_max=np.array(inf3 + q_max),
        v_max=np.array(BASE_V_MAX + v_max),
        tau_max=np.array(tau_max),
        q_home=np.array(q_home),
    )


def random_configuration(
    model: RobotModel, rng: np.random.Generator, spread: float = 0.6
) -> np.ndarray:
    """A configuration near ``q_home`` (arm within ``spread`` [rad], inside the limits)."""
    q = np.zeros(model.nv)
    q[:2] = rng.uniform(-2.0, 2.0, 2)
    q[2] = rng.uniform(-np.pi, np.pi)
    arm = model.q_home + rng.uniform(-spread, spread, model.n_arm)
    q[3:] = np.clip(arm, model.q_min[3:] + 0.05, model.q_max[3:] - 0.05)
    return q


def state_at(model: RobotModel, q: np.ndarray, v: np.ndarray | None = None) -> RobotState:
    """A freshly allocated, updated state at ``(q, v)``."""
    state = make_state(model)
    return update_state(model, state, q, np.zeros(model.nv) if v is None else v)
