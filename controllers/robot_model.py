"""What a whole-body controller knows about its robot: a Pinocchio model and the limits.

MuJoCo-free on purpose (DESIGN.md): the env builds these from the MJCF in ``assets/`` and
hands them over; on a real robot they would be built from the same files.

Joint order (both in Pinocchio and in the robot's slice of MuJoCo's state):
``[base_x, base_y, base_yaw, arm_1, ..., arm_n]``. The base joints are the planar pose of an
omnidirectional base in the world frame, so ``q[:3] = (x [m], y [m], yaw [rad])``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

N_BASE = 3  # planar x, y, yaw of the omnidirectional base


@dataclass(frozen=True, kw_only=True)
class RobotModel:
    """Kinematic and dynamic description of one mobile manipulator.

    Attributes:
        robot_type: ``"moca"`` or ``"kairos"``.
        pin_model: Pinocchio model, base joints first then the arm.
        ee_frame_id: Pinocchio frame id of the grasp site (the controlled point).
        n_arm: number of arm joints (7 for MOCA, 6 for Kairos).
        q_min, q_max: joint position limits [m or rad], shape (nv,); base entries are +-inf.
        v_max: joint speed limits [m/s or rad/s], shape (nv,).
        tau_max: arm torque limits [N m], shape (n_arm,).
        q_home: the arm's default configuration q_0 used by null-space tasks [rad], (n_arm,).
    """

    robot_type: str
    pin_model: pin.Model
    ee_frame_id: int
    n_arm: int
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    tau_max: np.ndarray
    q_home: np.ndarray

    @property
    def n_base(self) -> int:
        return N_BASE

    @property
    def nv(self) -> int:
        return N_BASE + self.n_arm


@dataclass(eq=False, kw_only=True)
class RobotState:
    """One robot's state and the kinematic/dynamic terms computed from it in a single pass.

    All arrays are owned by the state and overwritten in place by :func:`update_state`, so
    a controller must copy anything it wants to keep across ticks.

    Attributes:
        q: joint positions, (nv,).
        v: joint velocities, (nv,).
        p_world_ee: end-effector (grasp site) position in the world [m], (3,).
        R_world_ee: end-effector orientation, (3, 3).
        twist_ee_world: end-effector [linear; angular] velocity, world axes [m/s, rad/s], (6,).
        J_ee_world: end-effector Jacobian, world axes at the grasp point (6, nv).
        M: joint-space inertia matrix of the rigid-body model (armature included), (nv, nv).
        nle: Coriolis, centrifugal and gravity torques C(q, v) v + g(q), (nv,).
        g: gravity torques g(q), (nv,).
    """

    q: np.ndarray
    v: np.ndarray
    p_world_ee: np.ndarray
    R_world_ee: np.ndarray
    twist_ee_world: np.ndarray
    J_ee_world: np.ndarray
    M: np.ndarray
    nle: np.ndarray
    g: np.ndarray
    pin_data: pin.Data = field(repr=False)


def make_state(model: RobotModel) -> RobotState:
    """Allocate a state (zeros) whose arrays :func:`update_state` fills in place."""
    nv = model.nv
    data = model.pin_model.createData()
    # M, nle and g are views of Pinocchio's own buffers (fixed-size, never reallocated), so
    # the per-tick update copies nothing for them.
    return RobotState(
        q=np.zeros(nv),
        v=np.zeros(nv),
        p_world_ee=np.zeros(3),
        R_world_ee=np.eye(3),
        twist_ee_world=np.zeros(6),
        J_ee_world=np.zeros((6, nv)),
        M=data.M,
        nle=data.nle,
        g=data.g,
        pin_data=data,
    )


def update_state(model: RobotModel, state: RobotState, q: np.ndarray, v: np.ndarray) -> RobotState:
    """Fill ``state`` from joint positions and velocities with one Pinocchio pass.

    ``computeAllTerms`` gives M, nle, g and all joint Jacobians together; the frame quantities
    are then read from the same data without another kinematics pass. This runs every physics
    tick for every robot, so it only copies into the state's preallocated arrays.
    """
    pm, pd, fid = model.pin_model, state.pin_data, model.ee_frame_id
    state.q[:] = q
    state.v[:] = v
    pin.computeAllTerms(pm, pd, state.q, state.v)
    pin.updateFramePlacement(pm, pd, fid)
    frame = pd.oMf[fid]
    state.p_world_ee[:] = frame.translation
    state.R_world_ee[:] = frame.rotation
    J = state.J_ee_world
    J[:] = pin.getFrameJacobian(pm, pd, fid, _LWA)
    np.matmul(J, state.v, out=state.twist_ee_world)
    # M, nle, g are views of pd, filled by computeAllTerms; Pinocchio 4 fills the whole
    # symmetric M (checked against MuJoCo's full mass matrix in tests/test_robot.py).
    return state


_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def update_kinematics(model: RobotModel, state: RobotState, q: np.ndarray) -> RobotState:
    """Fill only the kinematic part of ``state`` (pose, Jacobian) at ``q``; v, twist, M stale.

    For controllers that close their loop on a commanded configuration (Kairos's CLIK).
    """
    pm, pd, fid = model.pin_model, state.pin_data, model.ee_frame_id
    state.q[:] = q
    pin.computeJointJacobians(pm, pd, state.q)  # runs forward kinematics too
    pin.updateFramePlacement(pm, pd, fid)
    frame = pd.oMf[fid]
    state.p_world_ee[:] = frame.translation
    state.R_world_ee[:] = frame.rotation
    state.J_ee_world[:] = pin.getFrameJacobian(pm, pd, fid, _LWA)
    return state


def read_joints(state: RobotState, q: np.ndarray, v: np.ndarray) -> RobotState:
    """Refresh only q and v (no Pinocchio pass) for controllers that need nothing else."""
    state.q[:] = q
    state.v[:] = v
    return state
