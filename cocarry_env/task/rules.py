"""The task's rules of a policy step: observation, reward terms, termination and truncation.

One implementation, used by every front-end: :class:`~cocarry_env.envs.parallel.CoCarryEnv`
calls them in its ``step``, the batched env's Python bookkeeping calls the same through the
env, and the compiled bookkeeping (``_fast_loop.cpp``'s ``Book``) mirrors them function by
function under the same names, in the same order (``tests/test_vector.py`` checks the episodes
at 1e-9):

===========================================  =========================================
Python (:class:`TaskRules`)                   C++ (``FastLoop``, the ``Book`` part)
===========================================  =========================================
:meth:`TaskRules.remember_actions`            ``remember_actions``
:meth:`TaskRules.diverged`                    ``diverged``
:meth:`TaskRules.observation_row`             ``observation_row``
:meth:`TaskRules.clip_observations`           ``clip_observations``
:meth:`TaskRules.object_dropped`              ``object_dropped``
:meth:`TaskRules.episode_end`                 ``episode_end`` (as a code)
:meth:`TaskRules.reward_parts`                ``reward_parts``
===========================================  =========================================

The rules work on the arrays the env already has (the loop's buffers, MjData's views) and keep
the episode's own state (the start offsets, the object's start height, the warning counts at
the reset, last step's action, the clip counts) as public, documented attributes: what the
batched env hands the compiled bookkeeping (:meth:`TaskRules.compiled_book`).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from controllers.observation import ANGULAR_OBS_SIZE, ANGULAR_OBS_SLICES, OBS_SIZE, OBS_SLICES

__all__ = ["DIVERGENCE_INDEX", "MAX_AGE", "OBS_BOUND", "REWARD_TERMS", "TERMINATION_REASONS", "TaskRules"]

# Observation bounds (a documented envelope, not a physical guarantee: values are clipped to
# it and every clip is counted in infos["obs_clipped"]).
OBS_BOUND = {
    "f_ee_world": 1000.0,  # beyond the F/T sensor's 900 N range
    "v_h_world": 5.0,
    "offset_ee_human": 5.0,
    "v_ee_world": 5.0,  # (prev_action: the env's action bound, TaskRules' action_bound)
    "tau_ee_world": 300.0,  # [N m] beyond the sensor's torque range (Axia80: 20-40 N m)
    "omega_h_z": 5.0,  # [rad/s]
    "r_ee_human": 5.0,  # [m] as offset_ee_human
    "f_tare_world": 1000.0,  # [N] as f_ee_world
}
MAX_AGE = 1e3  # [s] cap on the motion-capture age entry
# MuJoCo's warnings that mean the state diverged (MuJoCo then resets it: the episode ends).
_W = mujoco.mjtWarning
DIVERGENCE_INDEX = np.array([int(w) for w in (_W.mjWARN_BADQPOS, _W.mjWARN_BADQVEL, _W.mjWARN_BADQACC)])
TERMINATION_REASONS = ("object_dropped", "physics_diverged", "protective_stop")
# The reward's terms, each logged under its name (infos, the batched env's reward_parts).
REWARD_TERMS = ("reward_alignment", "reward_force", "reward_smoothness")

_F_EE, _V_H, _OFFSET, _V_EE, _PREV_ACTION, _AGE = (
    OBS_SLICES[k] for k in ("f_ee_world", "v_h_world", "offset_ee_human", "v_ee_world", "prev_action",
                            "v_h_age"))
_TAU_EE, _OMEGA_H, _R_EE_H, _F_TARE = (
    ANGULAR_OBS_SLICES["tau_ee_world"], ANGULAR_OBS_SLICES["omega_h_z"].start,
    ANGULAR_OBS_SLICES["r_ee_human"], ANGULAR_OBS_SLICES["f_tare_world"])
# The standard layout's entry starts, in the compiled Book's order (after the row's size).
_LAYOUT = (_F_EE.start, _V_H.start, _OFFSET.start, _V_EE.start, _PREV_ACTION.start, _AGE.start)


class TaskRules:
    """The per-step rules of one env over ``n_robots`` robots.

    Args:
        n_robots: robots in the team.
        angular: the ACI's angular extension's entries follow the standard layout.
        n_beams: laser beams per robot after those (0: no scanner).
        range_max: the scanner's range [m] (the beams' upper bound).
        alignment_weight: ``w_a`` of the alignment term [1/m].
        force_weight: ``w_f`` of the human's effort [1/N].
        smoothness_weight: ``w_s`` of the smoothness term [s/m] (0: no such term).
        drop_height: how far below its planned height the object counts as dropped [m].
        action_bound: the bound of each ``v_d`` component [m/s] (the ``prev_action`` entries').

    Attributes:
        obs_low: the observation's lower bounds, (obs_size,).
        obs_high: its upper bounds, (obs_size,).
        lidar_start: where a robot's laser ranges start in its row.
        offset0: each robot's ee-to-human offset at the reset, (n_robots, 3) [m].
        obj_z0: the object's height at the reset [m].
        episode_len: the episode's length [s] (truncation).
        warning_base: MuJoCo's divergence warning counts at the reset.
        v_d_prev: last step's ``v_d``, (n_robots, 3) [m/s] (the smoothness term).
        obs_clipped: per robot, the steps whose observation row was clipped.
    """

    def __init__(self, *, n_robots: int, angular: bool, n_beams: int, range_max: float,
                 alignment_weight: float, force_weight: float, smoothness_weight: float,
                 drop_height: float, action_bound: float) -> None:
        self.angular = angular
        self.lidar_start = OBS_SIZE + (ANGULAR_OBS_SIZE if angular else 0)
        self.obs_size = self.lidar_start + n_beams
        self.obs_low, self.obs_high = self._bounds(n_beams, range_max, action_bound)
        self.weights = (float(alignment_weight), float(force_weight), float(smoothness_weight))
        self.drop_height = float(drop_height)
        self.reward_terms = REWARD_TERMS if smoothness_weight > 0.0 else REWARD_TERMS[:2]
        self.offset0 = np.zeros((n_robots, 3))
        self.obj_z0 = 0.0
        self.episode_len = 0.0
        self.warning_base = np.zeros(len(DIVERGENCE_INDEX), dtype=int)
        self.v_d_prev = np.zeros((n_robots, 3))
        self.obs_clipped = np.zeros(n_robots, dtype=int)
        self._clip_buf = np.zeros((n_robots, self.obs_size))

    def _bounds(self, n_beams: int, range_max: float, action_bound: float) -> tuple[np.ndarray, np.ndarray]:
        high = np.zeros(self.obs_size)
        slices = {**OBS_SLICES, **(ANGULAR_OBS_SLICES if self.angular else {})}
        for name, s in slices.items():
            if name in OBS_BOUND:
                high[s] = OBS_BOUND[name]
        high[_PREV_ACTION] = action_bound
        high[_AGE] = MAX_AGE
        low = -high
        low[_AGE] = 0.0
        if n_beams:  # ranges [m]
            low[self.lidar_start:] = 0.0
            high[self.lidar_start:] = range_max
        return low, high

    def start_episode(self, offset0: np.ndarray, obj_z0: float, warning_numbers: np.ndarray,
                      episode_len: float) -> None:
        """The episode's reference values, at the reset (after the settled state is restored)."""
        self.offset0[:] = offset0
        self.obj_z0 = float(obj_z0)
        self.warning_base[:] = warning_numbers[DIVERGENCE_INDEX]
        self.episode_len = float(episode_len)
        self.v_d_prev[:] = 0.0
        self.obs_clipped[:] = 0

    # ------------------------------------------------------------------ the rules, in step order
    def remember_actions(self, v_d: np.ndarray) -> None:
        """Keep this step's ``v_d`` before the new actions replace it (the smoothness term)."""
        self.v_d_prev[:] = v_d

    def diverged(self, warning_numbers: np.ndarray, qacc: np.ndarray) -> bool:
        """Whether the physics diverged in the step: a divergence warning counted since the
        reset (MuJoCo's counters are cumulative, so one check per step catches any tick), or a
        non-finite ``qacc``."""
        if not np.array_equal(warning_numbers[DIVERGENCE_INDEX], self.warning_base):
            return True
        return not np.logical_and.reduce(np.isfinite(qacc))

    def observation_row(self, o: np.ndarray, i: int, f_ee: np.ndarray, v_h: np.ndarray, p_ee: np.ndarray,
                        p_h: np.ndarray, v_ee: np.ndarray, v_d: np.ndarray, age: float,
                        offset0: np.ndarray | None = None) -> None:
        """Robot ``i``'s row of the standard layout (:mod:`controllers.observation`): its wrist
        force [N], the reported human velocity [m/s], its ee-to-human offset from the start
        (``offset0``, default the reset's) [m], its ee velocity [m/s], its action, and the
        motion capture's age [s] (capped at ``MAX_AGE``)."""
        o[_F_EE] = f_ee
        o[_V_H] = v_h
        np.subtract(p_ee, p_h, out=o[_OFFSET])
        o[_OFFSET] -= self.offset0[i] if offset0 is None else offset0
        o[_V_EE] = v_ee
        o[_PREV_ACTION] = v_d
        o[_AGE] = min(age, MAX_AGE)

    @staticmethod
    def angular_row(o: np.ndarray, tau_ee: np.ndarray, omega_h: float, p_ee: np.ndarray, p_h: np.ndarray,
                    f_tare: np.ndarray) -> None:
        """The angular extension's entries of a row: wrist torque [N m], the human's yaw rate
        [rad/s], the ee-to-human lever [m], the wrist's tare [N]."""
        o[_TAU_EE] = tau_ee
        o[_OMEGA_H] = omega_h
        np.subtract(p_ee, p_h, out=o[_R_EE_H])
        o[_F_TARE] = f_tare

    def clip_observations(self, obs: np.ndarray) -> None:
        """Clip every row to the bounds, in place; a robot's row counts once in
        :attr:`obs_clipped` if any of its entries was clipped."""
        clipped = np.clip(obs, self.obs_low, self.obs_high, out=self._clip_buf)
        changed = (clipped != obs).any(axis=1)
        if changed.any():
            self.obs_clipped += changed
            obs[:] = clipped

    def object_dropped(self, obj_z: float, plan_z: float) -> bool:
        """Judged against the path: the object is where the human's plan says it should be
        (``plan_z``, the plan's height offset [m]: a planned down move is not a drop) minus
        ``drop_height``."""
        return obj_z < self.obj_z0 + plan_z - self.drop_height

    def episode_end(self, reason: str | None, time: float) -> tuple[bool, bool]:
        """(terminated, truncated) for the step's termination reason and the time [s]."""
        terminated = reason is not None
        return terminated, (not terminated) and time >= self.episode_len - 1e-9

    def reward_parts(self, obs: np.ndarray, f_regions: np.ndarray, v_d: np.ndarray,
                     reason: str | None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Every robot's reward ``-w_a ||offset|| - w_f sum_r ||f_r||`` (the effort: region
        force magnitudes summed, so opposite pulls do not cancel), with ``w_s > 0`` also
        ``- w_s ||v_d - v_d_prev||``, and its parts by :data:`REWARD_TERMS` name, (n_robots,)
        each; the reward is 0 after a divergence (its parts are kept)."""
        w_align, w_force, w_smooth = self.weights
        offsets = obs[:, _OFFSET]
        align = np.sqrt(np.add.reduce(offsets * offsets, axis=1))
        f_h = float(np.add.reduce(f_regions))
        r_align = -w_align * align
        r_force = np.full(len(align), -w_force * f_h)
        parts = {"reward_alignment": r_align, "reward_force": r_force}
        reward = r_align + r_force
        if w_smooth > 0.0:
            dv = v_d - self.v_d_prev
            parts["reward_smoothness"] = r_smooth = -w_smooth * np.sqrt(np.add.reduce(dv * dv, axis=1))
            reward += r_smooth
        if reason == "physics_diverged":
            reward[:] = 0.0
        return reward, parts

    # ------------------------------------------------------------------ the compiled mirror
    def compiled_book(self, data: mujoco.MjData, obj_body: int, mocap_state: dict[str, Any],
                      wrist_saturation: np.ndarray) -> dict[str, Any]:
        """This episode's constants and state for the compiled bookkeeping
        (``CompiledLoop.set_book``): these rules' values, the object's body, MjData's views
        the rules read, the motion capture's state (``MotionCapture.ring_state`` with its
        ``draws``) and the wrist sensor's range [N]."""
        return {**mocap_state, "slices": [self.obs_size, *_LAYOUT], "low": self.obs_low.tolist(),
                "high": self.obs_high.tolist(), "offset0": self.offset0.ravel().tolist(),
                "saturation": list(wrist_saturation), "max_age": MAX_AGE, "obj_z0": self.obj_z0,
                "drop_height": self.drop_height, "episode_len": self.episode_len,
                "w_align": self.weights[0], "w_force": self.weights[1], "w_smooth": self.weights[2],
                "warnings": data.warning.number, "warning_index": DIVERGENCE_INDEX.tolist(),
                "warning_base": self.warning_base.tolist(), "qacc": data.qacc, "xpos": data.xpos,
                "obj_body": obj_body, "v_d_prev": self.v_d_prev, "obs_clipped": self.obs_clipped}
