"""The batched env's step infos as arrays: every key of :class:`cocarry_env.envs.infos.StepInfos`
as one ``(n_envs, n_agents, ...)`` array (as Gymnasium's vector envs return infos), filled in
place by the compiled bookkeeping (``_fast_loop.cpp``'s Book, ``book_safety.hpp``'s InfoBook)
and, for what reads MuJoCo's contact list or the human's path, by
:meth:`StepInfos.measure_compiled`; and the per-agent dicts made from them.

Array form (``BatchedCoCarryEnv(infos="arrays")``): keys and units as the dicts', with

- ``label`` as ``label_index`` only (the names: ``env.human.path.label_names``);
- ``limit_violations`` ``(..., 4)`` in :data:`cocarry_env.task.limits.LIMIT_KINDS` order,
  ``collisions`` ``(..., len(PAIRS))`` in :data:`cocarry_env.world.contacts.PAIRS` order,
  ``safety_peaks`` ``(..., n_regions)`` in ``human.region_names`` order;
- values the same for every agent (the human's forces and pose, the time, the safety
  monitor's) repeated along the agent axis.

The reward parts and ``termination_reason`` are in the step's extra dict already
(``reward_parts``, ``termination_reason``); the dict form adds them to each agent's dict.

The wrist sensors' ``wrist_saturated_samples``, ``wrist_spikes`` and ``wrist_drift`` are the
compiled bookkeeping's (``book_wrist.hpp``) or, on the Python reference bookkeeping, those of
the copies' own sensors (its arrays come from its dicts).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cocarry_env.task.limits import LIMIT_KINDS
from cocarry_env.world.contacts import PAIRS

__all__ = ["InfoArrays", "write_rows"]

# Keys written by the compiled step (the rest: StepInfos.measure_compiled, the batch's counts).
_FLOATS = ("time", "v_adm", "f_ee", "f_human", "f_human_regions", "p_ee", "p_h", "v_h_true",
           "f_human_regions_total", "base_pose", "obstacle_clearance", "safety_peaks", "wrist_drift")
_INTS = ("label_index", "actions_clipped", "obs_clipped", "torque_saturated_ticks", "limit_violations",
         "collisions", "safety_events", "wrist_saturated_samples", "wrist_spikes")


class InfoArrays:
    """One batch's info arrays and their conversions.

    Args:
        n_envs: copies.
        n_agents: robots per copy.
        region_names: the human's regions (``safety_peaks`` keys, ``f_human_regions`` order).
    """

    def __init__(self, n_envs: int, n_agents: int, region_names: tuple[str, ...]) -> None:
        self.region_names = tuple(region_names)
        r = len(self.region_names)
        trailing = {"v_adm": (3,), "f_ee": (3,), "f_human": (3,), "p_ee": (3,), "p_h": (3,), "v_h_true": (3,),
                    "base_pose": (3,), "f_human_regions": (r,), "f_human_regions_total": (r,),
                    "safety_peaks": (r,), "limit_violations": (len(LIMIT_KINDS),),
                    "collisions": (len(PAIRS),)}
        shape = (n_envs, n_agents)
        # The keys whose dicts are named entries: the names, in the arrays' last axis order.
        self._named = {"limit_violations": LIMIT_KINDS, "collisions": PAIRS,
                       "safety_peaks": self.region_names}
        #: key -> (n_envs, n_agents, ...) array, written in place at every step.
        self.arrays: dict[str, np.ndarray] = {
            **{k: np.zeros(shape + trailing.get(k, ())) for k in _FLOATS},
            **{k: np.zeros(shape + trailing.get(k, ()), dtype=np.int64) for k in _INTS},
            "object_on_floor": np.zeros(shape, dtype=bool)}
        self._plans: dict[int, list[tuple[str, int, np.ndarray, tuple[str, ...] | None]]] = {}

    def rows(self, i: int) -> dict[str, np.ndarray]:
        """Copy ``i``'s rows, (n_agents, ...) views of every array."""
        return {k: a[i] for k, a in self.arrays.items()}

    def _plan(self, i: int) -> list[tuple[str, int, np.ndarray, tuple[str, ...] | None]]:
        # Copy i's (key, kind, rows, names) in the arrays' order, made once (views: the arrays
        # never move); kind 0: one number per agent, 1: a vector per agent, 2: named entries.
        plan = self._plans.get(i)
        if plan is None:
            plan = self._plans[i] = []
            for key, v in self.rows(i).items():
                names = self._named.get(key)
                plan.append((key, 2 if names is not None else 1 if v.ndim > 1 else 0, v, names))
        return plan

    def write_dicts(self, i: int, infos: list[dict[str, Any]]) -> None:
        """Copy ``i``'s rows from its per-agent info dicts (a reset's, or the Python bookkeeping's)."""
        write_rows(self.rows(i), infos)

    def snapshot(self) -> dict[str, np.ndarray]:
        """A copy of every array (what a step returns)."""
        return {k: a.copy() for k, a in self.arrays.items()}

    def dicts(self, i: int, label_names: tuple[str, ...], extra: dict[str, Any]) -> list[dict[str, Any]]:
        """Copy ``i``'s per-agent dicts, the keys and types :meth:`StepInfos.agent_info` gives,
        with ``extra`` (its values: one per agent, as (n_agents,) arrays or lists, or one for all)
        added."""
        agents = range(self.arrays["time"].shape[1])
        columns: dict[str, list] = {}  # key -> one value per agent, few numpy calls per key
        for key, kind, v, names in self._plan(i):
            if kind == 0:
                columns[key] = v.tolist()
            elif kind == 1:
                columns[key] = [v[j].copy() for j in agents]  # each agent's own array
            else:
                columns[key] = [dict(zip(names, row, strict=True)) for row in v.tolist()]
        columns["label"] = [label_names[k] for k in columns["label_index"]]
        for key, value in extra.items():
            if isinstance(value, np.ndarray):
                value = value.tolist()
            columns[key] = value if isinstance(value, list) else [value] * len(agents)
        return [{key: col[j] for key, col in columns.items()} for j in agents]


def write_rows(rows: dict[str, np.ndarray], infos: list[dict[str, Any]]) -> None:
    """One copy's rows (:meth:`InfoArrays.rows`) from its per-agent info dicts."""
    for j, info in enumerate(infos):
        for key, a in rows.items():
            value = info[key]
            if isinstance(value, dict):
                value = list(value.values())
            a[j] = value
