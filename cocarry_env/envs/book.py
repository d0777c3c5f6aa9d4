"""What an env hands its compiled bookkeeping at every reset (``CompiledLoop.set_book``,
``_fast_loop.cpp``'s Book): the episode's constants and starting state, gathered from the
env's parts, each of which describes its own share (:meth:`TaskRules.compiled_book`,
:meth:`ObservationWriter.compiled_book` and ``compiled_lidar``, the motion capture's ring,
draws and fault windows, :meth:`HumanSafetyMonitor.compiled_book`, :meth:`StepInfos.compiled_book`).

The single env (:class:`cocarry_env.envs.parallel.CoCarryEnv`) and each copy of the batched
env call it alike: a single env is a batch of one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["BookClock", "episode_book"]


class BookClock:
    """The policy steps a compiled bookkeeping has taken, one counter per env or per batch (its
    copies share it): an env's ``mocap`` and ``safety`` take the Book's state when read after a
    step they have not seen. A counter, so the batch's step advances every copy at once."""

    __slots__ = ("steps",)

    def __init__(self) -> None:
        self.steps = 0


def episode_book(env: Any, info_rows: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
    """The compiled bookkeeping's constants and episode state for ``env``, a
    :class:`~cocarry_env.envs.parallel.CoCarryEnv` (which imports this module), after its
    reset; with ``info_rows`` (its rows of an :class:`~cocarry_env.envs.info_arrays.InfoArrays`,
    holding the reset's infos) also its step infos, written there at every step."""
    m, duration = env.mocap, env.task.episode_len
    mocap = {**m.ring_state(), "draws": m.noise_draws(duration), "yaw_draws": m.yaw_noise_draws(duration),
             "faults": m.fault_windows(duration)}
    torque = ([{"row": i, **io.wrist_torque_constants()} for i, io in enumerate(env.robots)]
              if env.angular else None)
    writer = env.observation_writer
    book = {**env.task.compiled_book(env.data, env.object_body, mocap, env.wrist_faults.saturation, torque),
            **writer.compiled_book(duration)}
    lidar = writer.compiled_lidar(env.controllers, duration - env.time)
    if lidar is not None:  # the scanners (book_lidar.hpp), on their own buffers and noise draws
        book["lidar"] = lidar
    monitor = env.safety
    book["safety"] = monitor.compiled_book(on=info_rows is not None or monitor.protective_stop)
    if info_rows is not None:
        book["infos"] = env.info_builder.compiled_book(info_rows, env.dt)
    return book
