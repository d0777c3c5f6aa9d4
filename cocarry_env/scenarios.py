"""Scenario presets: functions returning configs (variants via ``dataclasses.replace``)."""

from __future__ import annotations

from collections.abc import Callable

from cocarry_env.config import EnvConfig, SceneConfig, parse_team
from cocarry_env.errors import UnknownNameError


def straps(team: str | tuple[str, ...] = ("moca", "kairos")) -> EnvConfig:
    """The paper's first scenario: the 12 kg box on crisscross forklift straps."""
    return EnvConfig(scene=SceneConfig(scenario="straps", team=parse_team(team)))


def closet(team: str | tuple[str, ...] = ("moca", "kairos")) -> EnvConfig:
    """The paper's second scenario: the 6 kg rigid closet grasped directly."""
    return EnvConfig(scene=SceneConfig(scenario="closet", team=parse_team(team)))


SCENARIO_PRESETS: dict[str, Callable[..., EnvConfig]] = {"straps": straps, "closet": closet}


def scenario_config(name: str, team: str | tuple[str, ...] = ("moca", "kairos")) -> EnvConfig:
    try:
        preset = SCENARIO_PRESETS[name]
    except KeyError:
        raise UnknownNameError(
            f"scenario {name!r} is unknown; valid: {', '.join(SCENARIO_PRESETS)}"
        ) from None
    return preset(team)
