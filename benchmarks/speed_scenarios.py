"""The per-scenario part of ``cocarry-bench speed`` (issue 25): every scenario, with the laser
scanner and sensing faults on, in the batched env and the single env, as ratios to a raw
``mj_step`` of the same model measured in bursts between the pieces of the same call
(:func:`benchmarks.speed_vector.batched_ticks`).

For each scenario of :data:`cocarry_env.scenarios.SCENARIO_NAMES` (MOCA + Kairos, ACI on every
robot: compiled built-ins in the batch, the Python policies with the single env), twice: as
configured, and with :data:`SENSING` (a 72-beam scanner, motion-capture noise, dropouts and
freezes, yaw-rate noise, a noisy, drifting, spiking wrist sensor). Each row says which
bookkeeping the batch and the single env ran (``compiled`` on both: a row on ``python`` would
be a feature off the compiled path; there is none).

Targets (issue 25): batched tick <= 1.5x a raw ``mj_step`` per core on every scenario with the
sensing on; single env tick (``env.step`` alone) <= 2x. The single env's tick with its Python
ACI policies is beside it.
"""

from __future__ import annotations

from benchmarks import speed_vector
from cocarry_env.scenarios import SCENARIO_NAMES
from cocarry_env.sensing.lidar import LaserConfig
from cocarry_env.sensing.mocap import MocapConfig
from cocarry_env.sensing.wrist import WristFaults

# Every sensing model's fault paths switched on, for their cost (not a calibrated lab: the
# scanner is LaserConfig's Hokuyo-class default, the rest assumed levels): a dropout and a
# freeze about every 10 s, velocity and yaw-rate noise, a wrist sensor with noise, drift and
# spikes.
SENSING = {
    "lidar": LaserConfig(),
    "mocap": MocapConfig(noise_std=0.01, dropout_rate=0.1, freeze_rate=0.1, yaw_rate_noise_std=0.01),
    "wrist_faults": WristFaults(noise_std=0.5, bias_drift_rate=0.05, spike_rate=0.2, spike_magnitude=15.0),
}

BATCHED_TARGET, SINGLE_TARGET = 1.5, 2.0


def measure(seconds: float = 2.0, n_envs: int = 4, scenarios: tuple[str, ...] = SCENARIO_NAMES) -> dict:
    """One row per scenario and sensing variant: the batched tick (1 thread, ``n_envs``
    copies) and the single env tick, each over a raw ``mj_step`` of its model, ``seconds``
    simulated per copy at the policy's 100 Hz."""
    rows = []
    for scenario in scenarios:
        for variant, over in (("as configured", {}), ("sensing on", SENSING)):
            batched = speed_vector.batched_ticks(scenario, n_envs, 1, 100.0, seconds, **over)
            single = speed_vector.single_ticks(scenario, 100.0, seconds, **over)
            rows.append({"scenario": scenario, "variant": variant,
                         "batched_tick_over_mj_step": batched["tick_over_mj_step"],
                         "single_tick_over_mj_step": single["env_tick_over_mj_step"],
                         "single_with_python_aci_over_mj_step": single["tick_over_mj_step"],
                         "raw_mj_step_us": batched["raw_mj_step_us"],
                         "batched_bookkeeping": batched["bookkeeping"],
                         "single_bookkeeping": single["bookkeeping"]})
    worst_b = max(r["batched_tick_over_mj_step"] for r in rows)
    worst_s = max(r["single_tick_over_mj_step"] for r in rows)
    return {"seconds_simulated_per_copy": seconds, "n_envs": n_envs, "rows": rows, "targets": {
        f"every_scenario_batched_le_{BATCHED_TARGET}x": {"value": worst_b, "met": worst_b <= BATCHED_TARGET},
        f"every_scenario_single_le_{SINGLE_TARGET}x": {"value": worst_s, "met": worst_s <= SINGLE_TARGET}}}


def print_report(out: dict) -> None:
    print(f"\n== every scenario (moca + kairos, ACI; batched: {out['n_envs']} copies, 1 thread) ==")
    print(f"{'scenario':16s} {'variant':14s} {'batched':>8s} {'single':>8s} {'+py ACI':>8s} {'mj_step':>8s}"
          "  bookkeeping (batched, single)")
    for r in out["rows"]:
        print(f"{r['scenario']:16s} {r['variant']:14s} {r['batched_tick_over_mj_step']:7.2f}x "
              f"{r['single_tick_over_mj_step']:7.2f}x {r['single_with_python_aci_over_mj_step']:7.2f}x "
              f"{r['raw_mj_step_us']:6.1f}us  {r['batched_bookkeeping']}, {r['single_bookkeeping']}")
    for k, v in out["targets"].items():
        print(f"  {k:32s} {v['value']:9.2f}  {'met' if v['met'] else 'NOT met'}")
