"""The env's per-agent step infos: what a step did beyond the observation and reward
(forces, the human's sensing, clip and limit counts, contacts, clearances, the safety
monitor, the wrist sensor's faults), read from the arrays the step already has."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from cocarry_env.loop.reference import LoopBuffers
from cocarry_env.sensing.safety import HumanSafetyMonitor
from cocarry_env.task.limits import LIMIT_KINDS, LimitCounter
from cocarry_env.task.rules import TaskRules
from cocarry_env.world.contacts import PAIRS as CONTACT_PAIRS
from cocarry_env.world.contacts import ContactCounter
from cocarry_env.world.human import Human
from cocarry_env.world.robot import RobotIO

__all__ = ["CLEARANCE_CAP", "StepInfos"]

CLEARANCE_CAP = 2.0  # [m] obstacle clearances are reported up to this distance
_FLOOR_PAIR = CONTACT_PAIRS.index("floor-object")


class StepInfos:
    """Builds one env's infos; the arrays and objects it reads are the env's own (shared, not
    copied), so it reports whatever the env's last reset or step left there.

    Args:
        model: the env's compiled scene.
        data: its state.
        layout: the scene's layout (its obstacles).
        robots: the robots, in agent order.
        human: the env's human (its path's labels).
        buffers: the buffers the env shares with its inner loop.
        task: the env's task rules (the observation clip counts).
        limits: the env's limit counter.
        safety: the env's safety monitor.
        actions_clipped: the env's per-robot action clip counts.
        admittance: each robot's Eq. 1 filter.
        wrist: each robot's wrist sensor (a list the env updates in place).
    """

    def __init__(self, *, model: mujoco.MjModel, data: mujoco.MjData, layout, robots: list[RobotIO],
                 human: Human, buffers: LoopBuffers, task: TaskRules, limits: LimitCounter,
                 safety: HumanSafetyMonitor, actions_clipped: np.ndarray, admittance: list,
                 wrist: list) -> None:
        self.model, self.data, self.robots, self.human, self.buffers = model, data, robots, human, buffers
        self.task, self.limits, self.safety = task, limits, safety
        self.actions_clipped, self.admittance, self.wrist = actions_clipped, admittance, wrist
        #: Contacts per pair class (cocarry_env.world.contacts), counted once per policy step.
        self.contacts = ContactCounter(model)
        self._obstacle_geoms = [model.geom(name).id for name in layout.obstacles]
        self._base_geoms = [[g for g in range(model.ngeom) if model.geom_contype[g]
                             and model.body(model.geom_bodyid[g]).name == io.prefix + "base_link"]
                            for io in robots]
        self._fromto = np.zeros(6)

    def step_infos(self, time: float, reason: str | None,
                   parts: dict[str, np.ndarray]) -> list[dict[str, Any]]:
        """Every robot's step info at ``time`` [s], with its reward parts and the termination reason."""
        label, peaks = self.human.path.label(time), self.safety.peaks
        return [self.agent_info(i, time, {**{k: float(v[i]) for k, v in parts.items()},
                                          "termination_reason": reason}, label, peaks)
                for i in range(len(self.robots))]

    def agent_info(self, i: int, time: float, extra: dict[str, Any], label: int | None = None,
                   peaks: dict[str, float] | None = None) -> dict[str, Any]:
        """Robot ``i``'s info, with ``extra`` added (``label`` and ``peaks``, the same for every
        agent, computed here when not given)."""
        b, io, wrist = self.buffers, self.robots[i], self.wrist[i]
        label = self.human.path.label(time) if label is None else label
        info = {
            "time": time,
            "v_adm": self.admittance[i].v_adm.copy(),  # Eq. 1 on this wrist force, whatever the policy
            "f_ee": b.f_ee[i].copy(),
            "f_human": b.f_human.copy(),  # the vector sum over regions (net push on the object)
            "f_human_regions": b.f_regions.copy(),  # ||f_r|| per region; their sum is the effort
            "p_ee": io.state.p_world_ee.copy(),
            "p_h": b.p_h.copy(),
            "v_h_true": b.v_h.copy(),
            "label": self.human.path.label_names[label],
            "label_index": label,
            "actions_clipped": int(self.actions_clipped[i]),
            "obs_clipped": int(self.task.obs_clipped[i]),
            "torque_saturated_ticks": int(b.ctrl_saturated[i]),
            "limit_violations": dict(zip(LIMIT_KINDS, self.limits.counts[i].tolist(), strict=True)),
            "f_human_regions_total": b.f_regions_total.copy(),
            "object_on_floor": bool(self.contacts.counts[_FLOOR_PAIR] > 0),
            "collisions": self.contacts.as_dict(),  # contacts per pair class now
            "base_pose": self.data.qpos[io.qpos_idx[:3]].copy(),  # x, y, yaw
            "obstacle_clearance": self.obstacle_clearance(i),
            "safety_peaks": self.safety.peaks if peaks is None else dict(peaks),
            "safety_events": len(self.safety.events),
            "wrist_saturated_samples": wrist.saturated_samples,
            "wrist_spikes": wrist.spikes,
            "wrist_drift": wrist.drift_magnitude,
        }
        info.update(extra)
        return info

    # ------------------------------------------------------------------ the compiled mirror
    def compiled_book(self, rows: dict[str, np.ndarray], dt: float) -> dict[str, Any]:
        """What the compiled bookkeeping (``book_safety.hpp``'s InfoBook) needs to write this
        env's infos into ``rows`` (one copy's rows of :class:`cocarry_env.envs.info_arrays.InfoArrays`,
        filled with this reset's infos): Eq. 1's coefficients at the policy step ``dt`` [s] and
        states, the limit tables, the bases' qpos addresses, the torque-clip counters, and the
        wrist sensors' saturated samples so far, and in a scene with obstacles each robot's
        (base geom, obstacle geom) pairs and the cap of :meth:`obstacle_clearance`."""
        ab = [f.coefficients(dt) for f in self.admittance]
        book = {**rows, **self.limits.compiled_book(),
                "adm_a": [x for a, _ in ab for x in a], "adm_b": [x for _, b in ab for x in b],
                "adm_deadband": [x for f in self.admittance for x in f.config.deadband],
                "adm_v": [x for f in self.admittance for x in f.v_adm.tolist()],
                "base_qpos": [int(q) for io in self.robots for q in io.qpos_idx[:3]],
                "ctrl_saturated": self.buffers.ctrl_saturated}
        if self._obstacle_geoms:  # obstacle_clearance's pairs (CompiledLoop.set_book adds mj_geomDistance)
            book["clearance_pairs"] = [[(g, o) for g in geoms for o in self._obstacle_geoms]
                                       for geoms in self._base_geoms]
            book["clearance_cap"] = CLEARANCE_CAP
            m = self.model
            book.update(geom_xpos=self.data.geom_xpos, geom_xmat=self.data.geom_xmat, geom_aabb=m.geom_aabb,
                        geom_bounded=(m.geom_type != mujoco.mjtGeom.mjGEOM_PLANE).astype(int).tolist())
        return book

    def measure_compiled(self, rows: dict[str, np.ndarray], time: float, sensed: bool) -> None:
        """After a compiled step (which wrote the rest of ``rows``, the obstacle clearances
        included): what reads MuJoCo's contact list or the human's path, as :meth:`agent_info`
        does (the contacts only where the step was ``sensed``, as ``CoCarryEnv.judge_step``
        counts them)."""
        if sensed:
            counts = self.contacts.count(self.data)
            rows["collisions"][:] = counts
            rows["object_on_floor"][:] = counts[_FLOOR_PAIR] > 0
        rows["label_index"][:] = self.human.path.label(time)

    def obstacle_clearance(self, i: int) -> float:
        """Robot ``i``'s base to the nearest obstacle [m] (negative: penetrating); ``CLEARANCE_CAP``
        when none is that close, or the scene has no obstacle."""
        best = CLEARANCE_CAP
        for g in self._base_geoms[i]:
            for o in self._obstacle_geoms:
                d = mujoco.mj_geomDistance(self.model, self.data, g, o, CLEARANCE_CAP, self._fromto)
                best = min(best, d)
        return float(best)
