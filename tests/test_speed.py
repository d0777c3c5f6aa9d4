"""`cocarry-bench speed`: one run reports every figure and target of issue 7."""

from __future__ import annotations


def test_speed_benchmark_reports_every_target(tmp_path):
    import json

    from benchmarks.cli import main

    out = tmp_path / "speed.json"
    assert main(["speed", "--repeats", "1", "--seconds", "0.2", "--worker-seconds", "0.3",
                 "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert set(doc["targets"]) == {
        "rtf_1khz_physics_wbc_ge_20", "tick_le_4x_mj_step", "rtf_policy_1khz_too_ge_20",
        "tick_le_4x_mj_step_policy_1khz", "reset_le_20ms", "two_workers_ge_1.8x", "memory_le_150mb"}
    for scenario in ("straps", "closet"):
        parts = doc["scenarios"][scenario]["tick_us"]
        expected = {"physics", "aci", "mocap", "observation", "reward_and_infos", "total"}
        assert expected <= set(parts) and any(k.startswith("wbc_") for k in parts)
        assert all(v["median"] >= 0 for k, v in parts.items() if k != "step_rest")
        assert doc["scenarios"][scenario]["env_100hz"]["rtf"]["median"] > 0
