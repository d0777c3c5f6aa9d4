"""One mobile manipulator: its MJCF parts, its Pinocchio model and its slice of MuJoCo's state.

A robot is a base (``assets/robots/summit_base.xml``) with an arm file attached at the
base's ``arm_mount`` site. MuJoCo composes the two with ``MjSpec.attach``; Pinocchio reads
the same two files and joins them with ``pin.appendModel`` at the same site, so both
simulators see one source of truth (a test checks they agree to 1e-9).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin

from assets import ASSETS_DIR
from cocarry_env.errors import ConfigError, SimulationError, UnknownNameError
from cocarry_env.world.hardware import RobotChannels, RobotHardware
from controllers.robot_model import (
    N_BASE,
    RobotModel,
    RobotState,
    make_state,
    read_joints,
    update_state,
)

ROBOTS_DIR = ASSETS_DIR / "robots"
BASE_FILE = ROBOTS_DIR / "summit_base.xml"


@dataclass(frozen=True)
class RobotType:
    """What differs between robot types: the arm file and how its joints are driven.

    Attributes:
        arm_file: MJCF of the arm.
        arm_drive: ``"torque"`` (motor actuators, MOCA's Panda) or ``"position"`` (servos,
            Kairos's UR16e).
        base_speed: base speed limits (x [m/s], y [m/s], yaw [rad/s]); the base's velocity
            actuators' ctrlrange.
    """

    arm_file: str
    arm_drive: str


ROBOT_TYPES: dict[str, RobotType] = {
    "moca": RobotType(arm_file="panda_arm.xml", arm_drive="torque"),
    "kairos": RobotType(arm_file="ur16e_arm.xml", arm_drive="position"),
}

BASE_JOINTS = ("base_x", "base_y", "base_yaw")
ARM_PREFIX = "arm/"  # MuJoCo names of the arm's elements inside a robot: "arm/joint1"
FT_FORCE_SENSOR = "ft_force"
FT_TORQUE_SENSOR = "ft_torque"
HAND_BODY = "hand"
GRASP_SITE = "grasp"


def robot_type(name: str) -> RobotType:
    try:
        return ROBOT_TYPES[name]
    except KeyError:
        raise UnknownNameError(
            f"robot type {name!r} is unknown; valid: {', '.join(ROBOT_TYPES)}"
        ) from None


def _arm_path(name: str):
    return ROBOTS_DIR / robot_type(name).arm_file


def robot_spec(name: str) -> mujoco.MjSpec:
    """The robot as one MjSpec: the base with the arm attached at ``arm_mount``."""
    base = mujoco.MjSpec.from_file(str(BASE_FILE))
    arm = mujoco.MjSpec.from_file(str(_arm_path(name)))
    base.attach(arm, prefix=ARM_PREFIX, site=base.site("arm_mount"))
    return base


def _custom_numeric(spec: mujoco.MjSpec, name: str) -> np.ndarray:
    for numeric in spec.numerics:
        if numeric.name == name:
            return np.asarray(numeric.data, dtype=float)
    raise SimulationError(f"{spec.modelname}: MJCF custom numeric {name!r} is missing")


@functools.cache
def _robot_limits(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(v_max (nv,), tau_max (n_arm,), q_home (n_arm,), q_min/q_max) read from the MJCF files."""
    arm = mujoco.MjSpec.from_file(str(_arm_path(name)))
    base = mujoco.MjSpec.from_file(str(BASE_FILE))
    model = robot_spec(name).compile()
    n_arm = model.nv - N_BASE
    base_speed = np.array([base.actuator(j).ctrlrange[1] for j in BASE_JOINTS])
    v_max = np.concatenate([base_speed, _custom_numeric(arm, "v_max")])
    tau_max = np.array(model.jnt_actfrcrange[N_BASE:, 1])
    q_home = _custom_numeric(arm, "q_home")
    if q_home.shape != (n_arm,) or v_max.shape != (N_BASE + n_arm,):
        raise SimulationError(f"{name}: q_home or v_max has the wrong length in the arm MJCF")
    return v_max, tau_max, q_home, np.array(model.jnt_range)


@functools.cache
def load_robot_model(name: str) -> RobotModel:
    """The Pinocchio model of a robot type, built from the same MJCF files MuJoCo uses."""
    base = pin.buildModelFromMJCF(str(BASE_FILE))
    arm = pin.buildModelFromMJCF(str(_arm_path(name)))
    mount = base.getFrameId("arm_mount")
    model = pin.appendModel(base, arm, mount, pin.SE3.Identity())
    # appendModel drops the rotor inertias; MuJoCo's mass matrix includes them.
    model.armature = np.concatenate([base.armature, arm.armature])
    v_max, tau_max, q_home, _ = _robot_limits(name)
    n_arm = model.nv - N_BASE
    q_min = np.array(model.lowerPositionLimit, dtype=float)
    q_max = np.array(model.upperPositionLimit, dtype=float)
    q_min[:N_BASE], q_max[:N_BASE] = -np.inf, np.inf  # the floor is unbounded
    if model.nq != model.nv:
        raise SimulationError(f"{name}: expected one scalar joint per body (nq == nv)")
    return RobotModel(
        robot_type=name,
        pin_model=model,
        ee_frame_id=model.getFrameId(GRASP_SITE),
        n_arm=n_arm,
        q_min=q_min,
        q_max=q_max,
        v_max=v_max,
        tau_max=tau_max,
        q_home=q_home,
    )


def robot_mass(name: str) -> float:
    """Everything a robot's wheels carry: base, arm and hand, from its MJCF files [kg]."""
    return float(pin.computeTotalMass(load_robot_model(name).pin_model))


def grasp_pose_in_base(name: str, q_arm: np.ndarray) -> pin.SE3:
    """Pose of the grasp site in the base frame (base at the origin) for arm joints ``q_arm``."""
    model = load_robot_model(name)
    data = model.pin_model.createData()
    q = np.concatenate([np.zeros(N_BASE), q_arm])
    pin.framesForwardKinematics(model.pin_model, data, q)
    return data.oMf[model.ee_frame_id].copy()


def solve_arm_ik(
    name: str, target: pin.SE3, q_start: np.ndarray | None = None, iters: int = 200
) -> np.ndarray:
    """Arm joints that put the grasp site at ``target`` (base frame, base at the origin).

    Damped least squares on the 6-D pose error with a small pull to ``q_home``; used once per
    scene to place each robot at its grasp point, so clarity beats speed here.

    Raises:
        SimulationError: the target is out of the arm's reach (residual > 1 mm or 1e-2 rad).
    """
    model = load_robot_model(name)
    pm, pd = model.pin_model, model.pin_model.createData()
    q = np.concatenate([np.zeros(N_BASE), model.q_home if q_start is None else q_start])
    for _ in range(iters):
        pin.framesForwardKinematics(pm, pd, q)
        err = pin.log6(pd.oMf[model.ee_frame_id].actInv(target)).vector
        if np.linalg.norm(err[:3]) < 1e-6 and np.linalg.norm(err[3:]) < 1e-6:
            break
        pin.computeJointJacobians(pm, pd, q)
        J = pin.getFrameJacobian(pm, pd, model.ee_frame_id, pin.ReferenceFrame.LOCAL)[:, N_BASE:]
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), err)
        q[N_BASE:] += dq
        q[N_BASE:] = np.clip(q[N_BASE:], model.q_min[N_BASE:] + 1e-3, model.q_max[N_BASE:] - 1e-3)
    pin.framesForwardKinematics(pm, pd, q)
    err = pin.log6(pd.oMf[model.ee_frame_id].actInv(target)).vector
    if np.linalg.norm(err[:3]) > 1e-3 or np.linalg.norm(err[3:]) > 1e-2:
        raise SimulationError(
            f"{name}: grasp target {np.round(target.translation, 3).tolist()} (base frame) is out "
            f"of the arm's reach (residual {np.linalg.norm(err[:3]):.3f} m); move the grasp point"
        )
    return q[N_BASE:].copy()


def mujoco_joint_names(name: str, prefix: str = "") -> list[str]:
    """MuJoCo joint (and actuator) names of a robot, in Pinocchio's joint order."""
    pm = load_robot_model(name).pin_model
    names = [pm.names[i] for i in range(1, pm.njoints)]
    return [prefix + (n if n in BASE_JOINTS else ARM_PREFIX + n) for n in names]


def servo_lead(model: mujoco.MjModel, actuator_ids: np.ndarray) -> np.ndarray:
    """``kv / kp`` [s] of each position servo: the set-point lead that turns a velocity into
    the servo's damping reference (:meth:`RobotIO.set_arm_command`).

    Raises:
        SimulationError: an actuator that is not a MuJoCo position servo (gain kp > 0, bias
            ``-kp q - kv qdot``).
    """
    ids = np.asarray(actuator_ids)
    kp = model.actuator_gainprm[ids, 0]
    bias = model.actuator_biasprm[ids, :3]
    if not ((kp > 0).all() and np.array_equal(bias[:, 1], -kp) and (bias[:, 0] == 0).all()):
        raise SimulationError("servo_lead: the arm's actuators are not position servos")
    return -bias[:, 2] / kp


class RobotIO:
    """One robot's window into a compiled scene: index maps, state read-out, commands, F/T.

    Args:
        model: the compiled scene.
        prefix: this robot's name prefix in the scene, e.g. ``"moca_0/"``.
        name: the robot type.
    """

    def __init__(self, model: mujoco.MjModel, prefix: str, name: str) -> None:
        self.prefix = prefix
        self.robot_type = name
        self.drive = robot_type(name).arm_drive
        self.model = load_robot_model(name)
        nv = self.model.nv
        joint_names = mujoco_joint_names(name, prefix)
        joint_ids = [model.joint(jn).id for jn in joint_names]
        self.qpos_idx = np.array([model.jnt_qposadr[j] for j in joint_ids])
        self.qvel_idx = np.array([model.jnt_dofadr[j] for j in joint_ids])
        act_ids = [model.actuator(jn).id for jn in joint_names]
        self.ctrl_base_idx = np.array(act_ids[:N_BASE])
        self.ctrl_arm_idx = np.array(act_ids[N_BASE:])
        self.servo_lead = servo_lead(model, self.ctrl_arm_idx) if self.drive == "position" else None
        if len(self.qpos_idx) != nv:
            raise SimulationError(f"{prefix}: joint count mismatch between MuJoCo and Pinocchio")
        sensor = model.sensor(prefix + ARM_PREFIX + FT_FORCE_SENSOR)
        self.ft_adr = slice(sensor.adr[0], sensor.adr[0] + 3)
        self.ft_site_id = int(sensor.objid[0])
        torque = model.sensor(prefix + ARM_PREFIX + FT_TORQUE_SENSOR)
        self.ft_torque_adr = slice(torque.adr[0], torque.adr[0] + 3)
        self.hand_body_id = model.body(prefix + ARM_PREFIX + HAND_BODY).id
        self.grasp_site_id = model.site(prefix + ARM_PREFIX + GRASP_SITE).id
        self.hand_weight_world = -model.body_subtreemass[self.hand_body_id] * np.asarray(model.opt.gravity)
        self.state: RobotState = make_state(self.model)
        self.f_tare_world = np.zeros(3)
        self.tau_tare_world = np.zeros(3)
        # The command path and wrist sensor chain (cocarry_env.world.hardware); None: ideal robot.
        self.channels: RobotChannels | None = None
        self._tau = np.zeros(3)
        self._q = np.zeros(nv)
        self._v = np.zeros(nv)
        self._f = np.zeros(3)

    def read_state(self, data: mujoco.MjData) -> RobotState:
        """Read q, qdot from MuJoCo and fill the state with one Pinocchio pass."""
        np.take(data.qpos, self.qpos_idx, out=self._q)
        np.take(data.qvel, self.qvel_idx, out=self._v)
        return update_state(self.model, self.state, self._q, self._v)

    def read_joints(self, data: mujoco.MjData) -> RobotState:
        """Refresh only q and qdot of the state (for controllers that compute their own terms)."""
        np.take(data.qpos, self.qpos_idx, out=self._q)
        np.take(data.qvel, self.qvel_idx, out=self._v)
        return read_joints(self.state, self._q, self._v)

    def raw_wrist_force(self, data: mujoco.MjData) -> np.ndarray:
        """Force the object exerts on the hand, world frame, hand weight removed [N].

        MuJoCo's force sensor reports, in the site frame, the force the hand's subtree
        transmits to the flange: minus the external force plus the hand's weight. Dynamic
        (inertial) forces of the hand remain, as on a real sensor.
        """
        R = data.site_xmat[self.ft_site_id].reshape(3, 3)
        np.matmul(R, data.sensordata[self.ft_adr], out=self._f)
        np.subtract(self.hand_weight_world, self._f, out=self._f)
        return self._f

    def raw_wrist_torque(self, data: mujoco.MjData) -> np.ndarray:
        """Torque the object exerts on the hand about the grasp point, world axes [N m].

        MuJoCo's torque sensor reports, in the site frame, the torque the hand's subtree
        transmits to the flange about the sensor site: minus the external torque plus the
        moment of the hand's weight (its vertical component is 0: a vertical force has no
        moment about a vertical axis). Moved to the grasp point with the untared wrist force
        (``tau_grasp = tau_site + (p_site - p_grasp) x f``), so a push through the grasp does
        not read as a turn about it.
        """
        R = data.site_xmat[self.ft_site_id].reshape(3, 3)
        p_site = data.site_xpos[self.ft_site_id]
        lever_weight = np.cross(data.subtree_com[self.hand_body_id] - p_site, self.hand_weight_world)
        np.subtract(lever_weight, R @ data.sensordata[self.ft_torque_adr], out=self._tau)
        self._tau += np.cross(p_site - data.site_xpos[self.grasp_site_id], self.raw_wrist_force(data))
        return self._tau

    def wrist_torque(self, data: mujoco.MjData, out: np.ndarray) -> np.ndarray:
        """Tared wrist torque on the hand from the object about the grasp point, world [N m]."""
        np.subtract(self.raw_wrist_torque(data), self.tau_tare_world, out=out)
        return out

    def wrist_torque_constants(self) -> dict:
        """What :meth:`wrist_torque` reads besides MjData, for its compiled mirror (the batched
        env's bookkeeping, ``book_mocap.hpp``'s AngularBook): the F/T site and its force and
        torque sensordata addresses, the hand's body and grasp site, the hand's weight [N] and
        the tares [N], [N m] (values: taken again at every reset)."""
        return {"ft_site": self.ft_site_id, "force_adr": self.ft_adr.start,
                "torque_adr": self.ft_torque_adr.start, "hand_body": self.hand_body_id,
                "grasp_site": self.grasp_site_id,
                "hand_weight": self.hand_weight_world.tolist(), "tau_tare": self.tau_tare_world.tolist(),
                "f_tare": self.f_tare_world.tolist()}

    def tare(self, data: mujoco.MjData) -> None:
        """Zero the wrist sensor (force and torque) on the current (static) load, as done at
        grasp time: the object's weight through the grasp's lever would otherwise read as a
        push or a turn."""
        self.f_tare_world[:] = self.raw_wrist_force(data)
        self.tau_tare_world[:] = self.raw_wrist_torque(data)

    def wrist_force(self, data: mujoco.MjData, out: np.ndarray) -> np.ndarray:
        """Tared wrist force on the hand from the object, world frame [N]: through the
        sensor chain's filter when the hardware has one (:meth:`sense_tick` feeds it)."""
        raw = self.raw_wrist_force(data)
        wrist = None if self.channels is None else self.channels.wrist
        if wrist is not None:
            if not wrist.primed:  # read before the first tick of the episode
                wrist.prime(raw)
            raw = wrist.out
        np.subtract(raw, self.f_tare_world, out=out)
        return out

    def set_hardware(self, hardware: RobotHardware, dt: float, where: str) -> None:
        """Give the robot its command path (:mod:`cocarry_env.world.hardware`) at physics tick ``dt``
        [s]; an ideal one leaves :attr:`channels` None."""
        channels = RobotChannels(hardware, dt, N_BASE, self.model.n_arm, where)
        self.channels = channels if channels.channels() else None

    def sense_tick(self, data: mujoco.MjData) -> None:
        """After a physics tick: the wrist sensor chain takes its sample."""
        if self.channels is not None and self.channels.wrist is not None:
            self.channels.wrist.step(self.raw_wrist_force(data))

    def set_base_velocity(self, data: mujoco.MjData, v_base: np.ndarray) -> None:
        data.ctrl[self.ctrl_base_idx] = v_base

    def set_arm_command(self, data: mujoco.MjData, command: np.ndarray,
                        velocity: np.ndarray | None = None) -> None:
        """Torques [N m] for a torque-driven arm, position targets [rad] for servos.

        ``velocity`` [rad/s] (servos only) is the target's velocity, sent as the hardware's
        servo does (UR servoj's target with velocity): the set point becomes
        ``command + servo_lead * velocity``, so the servo torque
        ``kp (set point - q) - kv qdot`` is ``kp (command - q) + kv (velocity - qdot)`` and a
        moving target is tracked without the ``kv / kp`` lag.
        """
        if velocity is None:
            data.ctrl[self.ctrl_arm_idx] = command
        else:
            if self.servo_lead is None:
                raise ConfigError(f"{self.robot_type}: a torque-driven arm takes no velocity feed-forward")
            data.ctrl[self.ctrl_arm_idx] = command + self.servo_lead * velocity

    def set_configuration(self, data: mujoco.MjData, q: np.ndarray) -> None:
        data.qpos[self.qpos_idx] = q
        data.qvel[self.qvel_idx] = 0.0
