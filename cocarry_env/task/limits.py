"""Limit counts at the policy rate (``infos["limit_violations"]``): joints beyond their
published position or speed limits, actuators at their force limit (or MOCA's torque clip),
the end effector above Franka's Cartesian 1.7 m/s."""

from __future__ import annotations

import mujoco
import numpy as np

from cocarry_env.world.robot import RobotIO

__all__ = ["EE_SPEED_LIMIT", "LIMIT_KINDS", "LimitCounter"]

LIMIT_KINDS = ("joint_position", "joint_velocity", "actuator_force", "ee_speed")
EE_SPEED_LIMIT = 1.7  # [m/s] Franka's Cartesian velocity limit, applied to every robot


class LimitCounter:
    """Every robot's limit counts in an episode, (n_robots, len(LIMIT_KINDS)) in :attr:`counts`.

    Args:
        model: the compiled scene.
        robots: the robots, in agent order.
        act_idx: each robot's actuator indices (base, then arm).
    """

    def __init__(self, model: mujoco.MjModel, robots: list[RobotIO], act_idx: list[np.ndarray]) -> None:
        self.robots = robots
        n = len(robots)
        self.counts = np.zeros((n, len(LIMIT_KINDS)), dtype=int)
        self._sat_seen = np.zeros(n, dtype=int)
        self._ee_twists = np.zeros((n, 3))
        # All robots' limits side by side (fixed for the model), with the robot of each entry.
        limited = [acts[model.actuator_forcelimited[acts].astype(bool)] for acts in act_idx]
        self._qpos = np.concatenate([io.qpos_idx for io in robots])
        self._qvel = np.concatenate([io.qvel_idx for io in robots])
        self._q_lo = np.concatenate([io.model.q_min - 1e-6 for io in robots])
        self._q_hi = np.concatenate([io.model.q_max + 1e-6 for io in robots])
        self._v_hi = np.concatenate([io.model.v_max * (1 + 1e-6) for io in robots])
        self._joint_robot = np.concatenate([np.full(len(io.qpos_idx), i) for i, io in enumerate(robots)])
        self._act = np.concatenate(limited)
        self._f_hi = np.concatenate([model.actuator_forcerange[acts, 1] * (1 - 1e-9) for acts in limited])
        self._act_robot = np.concatenate([np.full(len(acts), i) for i, acts in enumerate(limited)])

    def reset(self) -> None:
        self.counts[:] = 0
        self._sat_seen[:] = 0

    def compiled_book(self) -> dict[str, list]:
        """The tables :meth:`count` checks against, per robot (the batched env's compiled
        bookkeeping, ``book_safety.hpp``'s InfoBook.count_limits, counts the same): joint
        bounds ``q_lo``, ``q_hi`` [rad or m], speed bounds ``v_hi``, the force-limited
        actuators ``act`` and their bounds ``f_hi`` [N or N m], the Cartesian speed limit [m/s],
        and the torque-clip counts already seen ``sat_seen``."""
        def per_robot(values: np.ndarray, robot: np.ndarray) -> list:
            return [values[robot == i].tolist() for i in range(len(self.robots))]
        joints, acts = self._joint_robot, self._act_robot
        return {"q_lo": per_robot(self._q_lo, joints), "q_hi": per_robot(self._q_hi, joints),
                "v_hi": per_robot(self._v_hi, joints), "act": per_robot(self._act, acts),
                "f_hi": per_robot(self._f_hi, acts), "ee_speed_limit": EE_SPEED_LIMIT,
                "sat_seen": self._sat_seen.tolist()}

    def count(self, data: mujoco.MjData, ctrl_saturated: np.ndarray) -> None:
        """Count this policy step's limits (``ctrl_saturated``: MOCA's torque-clip ticks so far
        this episode, per robot; the robots' ``io.state`` read at this step)."""
        # Every robot at once: a handful of numpy calls per step, not a handful per robot.
        n = len(self.robots)
        q, v = data.qpos[self._qpos], data.qvel[self._qvel]

        def per_robot(flags: np.ndarray, robot: np.ndarray) -> np.ndarray:  # any() per robot
            return np.bincount(robot, weights=flags, minlength=n) > 0

        over_q = per_robot((q < self._q_lo) | (q > self._q_hi), self._joint_robot)
        over_v = per_robot(np.abs(v) > self._v_hi, self._joint_robot)
        at_force = per_robot(np.abs(data.actuator_force[self._act]) >= self._f_hi, self._act_robot)
        torque_clipped = ctrl_saturated != self._sat_seen  # MOCA's clip to tau_max
        self._sat_seen[:] = ctrl_saturated
        tw = self._ee_twists
        for i, io in enumerate(self.robots):
            tw[i] = io.state.twist_ee_world[:3]
        fast = np.add.reduce(tw * tw, axis=1) > EE_SPEED_LIMIT * EE_SPEED_LIMIT
        counts = self.counts
        counts[:, 0] += over_q
        counts[:, 1] += over_v
        counts[:, 2] += at_force | torque_clipped
        counts[:, 3] += fast
