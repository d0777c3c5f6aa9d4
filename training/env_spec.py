"""What builds one copy of the training world, for every training front-end (SB3 and RLlib).

:class:`EnvSpec` is picklable, so it can be sent to a worker process or a Ray env runner,
where MuJoCo is built. What a learned action means is the env's own
(:mod:`cocarry_env.envs.actions`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from cocarry_env.errors import ConfigError, UnknownNameError
from cocarry_env.scenarios import SCENARIO_PRESETS
from cocarry_env.task.randomization import Randomisation


@dataclass(frozen=True, kw_only=True)
class EnvSpec:
    """What builds one copy of the training world.

    Attributes:
        scenario: a scenario name (``"straps"``, ``"closet"``, ...).
        team: robot types, e.g. ``("moca", "kairos")``.
        overrides: :func:`cocarry_env.make` overrides (EnvConfig/SceneConfig fields) as
            (name, value) pairs; values must be picklable (the frozen config classes are).
        randomisation: what every episode draws (the bench's per-seed variation); None
            trains on the nominal scenario only.
    """

    scenario: str = "straps"
    team: tuple[str, ...] = ("moca", "kairos")
    overrides: tuple[tuple[str, Any], ...] = ()
    randomisation: Randomisation | None = field(default_factory=Randomisation)

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIO_PRESETS:
            raise UnknownNameError(
                f"EnvSpec.scenario {self.scenario!r} is unknown; valid: {', '.join(SCENARIO_PRESETS)}"
            )
        if isinstance(self.team, str):
            object.__setattr__(self, "team", tuple(t.strip() for t in self.team.split(",") if t.strip()))
        object.__setattr__(self, "team", tuple(self.team))
        if not self.team:
            raise ConfigError("EnvSpec.team is empty; give robot types, e.g. ('moca', 'kairos')")
        if isinstance(self.overrides, dict):
            object.__setattr__(self, "overrides", tuple(sorted(self.overrides.items())))
        object.__setattr__(self, "overrides", tuple(tuple(p) for p in self.overrides))

    def make(self):
        """A fresh :class:`~cocarry_env.envs.parallel.CoCarryEnv` (compiles the scene: about 0.7 s)."""
        from cocarry_env.envs.registry import make

        return make(self.scenario, team=self.team, **self.make_overrides())

    def make_overrides(self) -> dict[str, Any]:
        """The ``make`` overrides: the spec's own and its randomisation."""
        return {**dict(self.overrides), "randomisation": self.randomisation}

    def batchable(self) -> bool:
        """Whether :class:`~cocarry_env.envs.batched.BatchedCoCarryEnv` can run this world for the
        learners: the compiled loop is built (it runs every controller, base obstacle avoidance
        included) and the actions are twists, with or without the angular extension (its
        learner adapter, :class:`~cocarry_env.envs.actions.BatchedLearnerActions`, runs the
        other robots' ``aci`` or ``aci_rot`` compiled)."""
        from cocarry_env.loop import compiled as fast_loop

        mode = dict(self.overrides).get("action_mode", "twist")
        return fast_loop.available() and mode in ("twist", "twist_angular")
