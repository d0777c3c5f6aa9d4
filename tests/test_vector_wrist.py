"""The batched env's compiled bookkeeping runs the wrist sensor's faults and turning paths as
CoCarryEnv does (``cocarry_env/loop/book_wrist.hpp``), copy by copy, to 1e-9."""

from __future__ import annotations

import numpy as np
import pytest
from test_vector import COMPILED, _run_against, _stack, autoreset_against, start_compiled_against

from cocarry_env.envs.batched import BatchedCoCarryEnv
from cocarry_env.envs.registry import make
from cocarry_env.loop import compiled as fast_loop
from cocarry_env.paths.waypoints import Waypoint, WaypointPathConfig
from cocarry_env.sensing.wrist import WristFaults, WristSensor
from cocarry_env.world.scene import HumanConfig

pytestmark = pytest.mark.skipif(not fast_loop.available(),
                                reason=f"compiled loop not built: {fast_loop.IMPORT_ERROR}")

# Every fault at once, strong enough to act within a 2.3 s episode: a low x/y range so the
# carrying force clips, spikes about every fifth step, drift of a few newtons.
ALL_FAULTS = WristFaults(noise_std=0.5, bias_drift_rate=2.0, saturation=(6.0, 6.0, 900.0), spike_rate=20.0,
                         spike_magnitude=80.0, spike_filter="median3")
# A short path with a 0.3 rad turn on the spot (the torso gets its yaw joint).
TURN = HumanConfig(path=WaypointPathConfig(waypoints=(
    Waypoint(t=0.0), Waypoint(t=0.6, x=-0.08), Waypoint(t=1.4, x=-0.08, yaw=0.3),
    Waypoint(t=1.9, x=-0.14, yaw=0.3))))

WRIST_KEYS = ("samples", "saturated_samples", "saturated_axis_samples", "spikes", "drift_magnitude",
              "max_drift_magnitude")


def _assert_wrist_state(batch, singles):
    state = batch.wrist_state()
    for k, env in enumerate(singles):
        for j, sensor in enumerate(env.observation_writer.wrist):
            for key in WRIST_KEYS:
                assert state[key][k, j] == pytest.approx(getattr(sensor, key), abs=1e-9), key
    return state


@pytest.mark.parametrize(("team", "over"), [
    ("moca,kairos", {"wrist_faults": ALL_FAULTS}),
    ("moca", {"wrist_faults": WristFaults(spike_rate=30.0, spike_magnitude=50.0,
                                          saturation=(20.0, 20.0, 40.0))}),
    ("kairos", {"wrist_faults": WristFaults(bias_drift_rate=3.0, spike_filter="median3")}),
    ("moca,kairos", {"human": TURN}),
    ("moca", {"human": TURN, "wrist_faults": ALL_FAULTS, "policy_hz": 200}),
])
def test_compiled_wrist_faults_and_turns_run_the_single_envs_episodes(team, over):
    """Drift, noise, spikes, saturation and its counts, the median3 filter, and the offsets turned
    with the torso: the batch's compiled bookkeeping gives CoCarryEnv's episodes and sensor
    counts to 1e-9, through a next-step autoreset."""
    batch, singles = start_compiled_against(team, over)
    steps, term, trunc = _run_against(batch, singles)
    assert trunc.all() and steps > 10
    state = _assert_wrist_state(batch, singles)
    assert (state["samples"] == steps + 1).all()  # one sample a step, and the reset's
    faults = batch.envs[0].wrist_faults
    if faults.spike_rate > 0:  # the faults acted (the comparison above is not vacuous)
        assert (state["spikes"] > 0).all() and (state["saturated_samples"] > 0).all()
    if faults.bias_drift_rate > 0:
        assert (state["max_drift_magnitude"] > 0.1).all()
    if batch.envs[0].human.has_yaw:
        assert abs(batch.envs[0].human.torso_heading(batch.envs[0].data)) > 0.2  # it turned
    autoreset_against(batch, singles)  # the draws are taken again at the reset
    _run_against(batch, singles, seed=1)
    _assert_wrist_state(batch, singles)


def test_the_wrist_noise_reset_option_runs_compiled():
    """``wrist_noise_std`` as a reset option (once refused by the compiled bookkeeping)."""
    batch = BatchedCoCarryEnv("straps", 1, num_threads=1, team="moca", **COMPILED)
    single = make("straps", team="moca", bookkeeping="python", **COMPILED)
    obs, _ = batch.reset(seed=5, options={"wrist_noise_std": 2.0})
    np.testing.assert_allclose(obs[0], _stack(single.reset(seed=5, options={"wrist_noise_std": 2.0})[0],
                                              batch.agents), rtol=0, atol=1e-9)
    assert batch.bookkeeping == "compiled" and batch.envs[0].wrist_faults.noise_std == 2.0
    _run_against(batch, [single])


def test_compiled_state_replays_what_measure_draws():
    """WristSensor.compiled_state draws, from the same streams, what measure would: its drift
    increments sum to measure's bias, its spikes fall on the samples measure spikes."""
    faults = WristFaults(noise_std=0.3, bias_drift_rate=1.5, spike_rate=40.0, spike_magnitude=30.0)
    dt, n = 0.01, 400
    live, drawn = WristSensor(faults), WristSensor(faults)
    live.reset(np.random.default_rng(11))
    drawn.reset(np.random.default_rng(11))
    book = drawn.compiled_state(n, dt)
    f, spiked = np.zeros(3), []
    for _ in range(n):
        before = live.spikes
        live.measure(np.zeros(3), dt, out=f)
        spiked.append(live.spikes > before)
    np.testing.assert_array_equal(book["spike_at"], np.flatnonzero(spiked))
    assert len(book["spike_at"]) > 50
    np.testing.assert_allclose(np.sum(book["drift"], axis=0), live.bias, rtol=0, atol=1e-9)
    assert book["noise"].shape == (n, 3) and book["horizon"] == n
    np.testing.assert_allclose(np.linalg.norm(book["spike"], axis=1), 30.0, rtol=1e-12)
    ideal = WristSensor(WristFaults())
    ideal.reset(np.random.default_rng(0))
    assert ideal.compiled_state(n, dt)["horizon"] == 0  # draws nothing: no horizon to run out of


def test_the_wrist_counts_and_the_turn_refuse_what_cannot_be():
    """wrist_state() before the first reset refuses; a book that turns the offsets in a scene
    without the torso's yaw joint is refused by the loop, naming it."""
    from cocarry_env.envs.book import episode_book
    from cocarry_env.errors import ActionError

    batch = BatchedCoCarryEnv("straps", 1, num_threads=1, team="moca", **COMPILED)
    with pytest.raises(ActionError, match="before the first reset"):
        batch.wrist_state()
    batch.reset(seed=0)
    assert batch.wrist_state()["samples"].tolist() == [[1]]  # the reset's sample
    env = batch.envs[0]
    with pytest.raises(ValueError, match="turns without the torso's yaw joint"):
        env.inner_loop.set_book({**episode_book(env), "turns": True})
