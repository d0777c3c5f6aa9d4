"""The env's sensing turned into observation rows: each robot's wrist sensor (its faults) and
Eq. 1 on its wrist, the task's layout (:meth:`cocarry_env.task.rules.TaskRules.observation_row`),
the angular extension's entries, the laser scans, and the clip."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from cocarry_env.loop.reference import LoopBuffers
from cocarry_env.sensing.lidar import LaserScanner
from cocarry_env.sensing.mocap import MotionCapture
from cocarry_env.task.rules import TaskRules
from cocarry_env.world.frames import rotate_z
from cocarry_env.world.human import Human
from cocarry_env.world.robot import RobotIO

__all__ = ["ObservationWriter", "obstacle_reach"]

# How far beyond the dampers' influence distance a scan's returns still go to the controller [m].
_REACH_MARGIN = 0.5


def obstacle_reach(controller) -> float | None:
    """The range [m] within which a robot's scan returns become its controller's obstacle
    points (its dampers' influence distance plus a margin), or None if it does not avoid."""
    avoidance = controller.avoidance
    return None if avoidance is None else avoidance.influence_distance + _REACH_MARGIN


class ObservationWriter:
    """Writes one env's observation rows from its loop's sensing.

    Args:
        model: the env's compiled scene.
        data: its state.
        robots: the robots, in agent order.
        human: the env's human (the torso's heading, in scenes that turn).
        buffers: the buffers the env shares with its inner loop (``f_ee``, ``p_h``, ``v_d``).
        task: the env's task rules (layout, start offsets, clip).
        angular: append the angular extension's entries.
        dt: the policy step [s] (the wrist sensor's and Eq. 1's sample time).
        admittance: each robot's Eq. 1 filter.
        wrist: each robot's wrist sensor (a list the env updates in place).
        lidar: the laser scanner's config (``EnvConfig.lidar``), or None.
    """

    def __init__(self, *, model: mujoco.MjModel, data: mujoco.MjData, robots: list[RobotIO], human: Human,
                 buffers: LoopBuffers, task: TaskRules, angular: bool, dt: float, admittance: list,
                 wrist: list, lidar=None) -> None:
        self.model, self.data, self.robots, self.human, self.buffers = model, data, robots, human, buffers
        self.task, self.angular, self.dt, self.admittance, self.wrist = task, angular, dt, admittance, wrist
        #: Each robot's laser scanner on its base (empty without ``lidar``).
        self.scanners = [] if lidar is None else [
            LaserScanner(model, model.body(io.prefix + "base_link").id, int(io.qpos_idx[2]), lidar)
            for io in robots]
        self.heading0 = 0.0  # the torso's heading at the reset [rad]
        n = len(robots)
        self._tau_ee = np.zeros((n, 3))
        self._offset_turned = np.zeros((n, 3))

    def start_episode(self, rng: np.random.Generator) -> None:
        """At the reset: the scanners start afresh, each on its own noise stream spawned from
        ``rng`` (the env's; spawning draws nothing from it, and without scanners nothing is
        spawned, so the other models' streams stay as they were); the torso's heading is the
        reference."""
        streams = rng.spawn(len(self.scanners)) if self.scanners else []
        for scanner, stream in zip(self.scanners, streams, strict=True):
            scanner.reset(stream)
        self.heading0 = self.human.torso_heading(self.data)

    def write(self, obs: np.ndarray, mocap: MotionCapture, time: float, controllers: tuple) -> None:
        """Every robot's row of ``obs`` (n_robots, obs_size) from the loop's sensing (its
        ``read_sensors`` and ``read_states`` run first); ``time`` [s] drives the scanners,
        whose points go to a controller that avoids obstacles."""
        b, task, v_h_rep, age = self.buffers, self.task, mocap.reported_velocity, mocap.age
        turned = self.turned_offsets()
        for i, io in enumerate(self.robots):
            state, f = io.state, b.f_ee[i]
            self.wrist[i].measure(f, self.dt, out=f)  # saturation, noise, drift, spikes
            self.admittance[i].update(f, self.dt)
            task.observation_row(obs[i], i, f, v_h_rep, state.p_world_ee, b.p_h, state.twist_ee_world[:3],
                                 b.v_d[i], age, None if turned is None else turned[i])
            if self.angular:
                task.angular_row(obs[i], io.wrist_torque(self.data, self._tau_ee[i]), mocap.reported_yaw_rate,
                                 state.p_world_ee, b.p_h, io.f_tare_world)
        for i, scanner in enumerate(self.scanners):
            if scanner.update(self.model, self.data, time):
                reach = obstacle_reach(controllers[i])
                if reach is not None:  # the robot avoids what its own scanner sees
                    controllers[i].set_obstacles(scanner.points_world(reach))
            obs[i, task.lidar_start:] = scanner.ranges
        task.clip_observations(obs)

    def compiled_book(self, episode_len: float) -> dict[str, Any]:
        """What the batched env's compiled bookkeeping needs of this writer after the reset
        (``book_wrist.hpp``): each wrist sensor's state and its randomness for an episode of
        ``episode_len`` [s] (:meth:`WristSensor.compiled_state`; the sensors then draw no
        more), the spike filter, and whether the offsets turn with the torso (``turns``) from
        its heading at the reset (``heading0`` [rad])."""
        n_samples = int(math.ceil(episode_len / self.dt)) + 16  # a step's sample each, with margin
        return {"wrist_median": self.wrist[0].config.spike_filter == "median3",
                "wrist": [sensor.compiled_state(n_samples, self.dt) for sensor in self.wrist],
                "turns": self.human.has_yaw, "heading0": self.heading0}

    def compiled_lidar(self, controllers: tuple, duration: float) -> dict | None:
        """The scanners for the compiled bookkeeping's next ``duration`` [s] (``book_lidar.hpp``,
        what :meth:`write` does with them): each one's :meth:`LaserScanner.compiled_state`,
        its reach (:func:`obstacle_reach`, -1 where the robot does not avoid) and its
        controller's obstacle buffers; None without scanners."""
        if not self.scanners:
            return None
        robots = []
        for scanner, ctrl in zip(self.scanners, controllers, strict=True):
            reach = obstacle_reach(ctrl)
            entry = {**scanner.compiled_state(duration, self.dt), "reach": -1.0 if reach is None else reach}
            if reach is not None:
                buffers = ctrl.state_buffers()
                entry["obstacles"], entry["n_obstacles"] = buffers["obstacles"], buffers["n_obstacles"]
            robots.append(entry)
        return {"start": self.task.lidar_start, "scanners": robots}

    def turned_offsets(self) -> np.ndarray | None:
        """The initial ee-to-human offsets turned with the human's torso since the reset, (n, 3)
        [m], or None in scenes without the torso's yaw joint (the offsets as they are). A team
        that turns rigidly with the human then keeps ``offset_ee_human`` (and the reward's
        alignment term) at zero; the robots see the torso's yaw as motion capture reports the
        torso, without its latency (a stated simplification)."""
        if not self.human.has_yaw:
            return None
        yaw = self.human.torso_heading(self.data) - self.heading0
        return rotate_z(self.task.offset0, yaw, out=self._offset_turned)
