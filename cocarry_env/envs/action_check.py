"""The env's action check: every live agent's action, real, finite and of its space's shape,
clipped to the space (a bad one raises ActionError and changes nothing)."""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from cocarry_env.errors import ActionError

__all__ = ["check_actions"]


def check_actions(actions: dict[str, np.ndarray], agents: list[str],
                  action_spaces: dict[str, spaces.Box]) -> list[tuple[np.ndarray, bool]]:
    """Every live agent's action clipped to its space, with whether it was clipped, in agent order.

    Raises:
        ActionError: not a dict, an unknown or missing agent, or an action that is not real,
            finite and of its space's shape.
    """
    if not isinstance(actions, dict):
        raise ActionError(f"actions must be a dict agent -> array, got {type(actions).__name__}")
    for agent in actions:
        if agent not in agents:
            raise ActionError(f"unknown agent {agent!r} in actions; agents: {', '.join(agents)}")
    checked: list[tuple[np.ndarray, bool]] = []
    for agent in agents:
        if agent not in actions:
            raise ActionError(f"action for agent {agent!r} is missing; every live agent needs one")
        space = action_spaces[agent]
        a = actions[agent]
        # The common case (a float64 array of the right shape, as policies return) skips
        # the conversions; everything else is converted and checked.
        if not (type(a) is np.ndarray and a.dtype == np.float64 and a.shape == space.shape):
            raw = np.asarray(a)
            if raw.dtype.kind not in "biuf":  # complex, strings, objects: no velocity
                raise ActionError(f"action for {agent!r} must be real numbers of shape {space.shape}, "
                                  f"got dtype {raw.dtype}")
            try:
                a = raw.astype(float)
            except (TypeError, ValueError, OverflowError):
                raise ActionError(
                    f"action for {agent!r} must be real numbers of shape {space.shape}") from None
            if a.shape != space.shape:
                raise ActionError(f"action for {agent!r} has shape {a.shape}, expected {space.shape}")
        # On the few entries of an action, Python's float checks cost less than numpy's calls
        # (this runs every policy step, for every robot).
        values = a.ravel().tolist()
        if not all(map(math.isfinite, values)):
            raise ActionError(f"action for {agent!r} is not finite: {a.tolist()} (shape {space.shape})")
        low, high = space.low, space.high
        bounds = zip(values, low.ravel().tolist(), high.ravel().tolist(), strict=True)
        if all(lo <= x <= hi for x, lo, hi in bounds):
            checked.append((a.copy(), False))
        else:
            checked.append((np.clip(a, low, high), True))
    return checked
