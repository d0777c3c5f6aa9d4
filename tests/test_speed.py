"""`cocarry-bench speed`: one run reports every figure and target of issue 7."""

from __future__ import annotations


def test_speed_benchmark_reports_every_target(tmp_path):
    import json

    from benchmarks.cli import main

    out = tmp_path / "speed.json"
    assert main(["speed", "--repeats", "1", "--seconds", "0.2", "--worker-seconds", "0.3",
                 "--batched-envs", "2", "--batched-seconds", "0.2", "--ppo-timesteps", "256",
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
    from cocarry_env.loop import compiled as fast_loop

    if fast_loop.available():  # the batched env's figures (issue 17)
        batched = doc["batched"]
        assert set(batched["targets"]) == {
            "batched_tick_le_1.5x_mj_step", "policy_1khz_within_1.3x", "two_threads_ge_1.85x",
            "ppo_ge_5000_robot_steps_per_s", "memory_le_20mb_per_copy", "infos_arrays_le_1.1x"}
        assert all(batched["infos_over_none"][form]["median"] > 0 for form in ("arrays", "dicts"))
        kinds = (("single", ""), ("batched", "_1t"), ("batched", "_2t"))
        assert set(batched["runs"]) == {f"{env}_{hz}hz{t}" for hz in (100, 1000) for env, t in kinds}
        assert all(r["tick_over_mj_step"]["median"] > 0 for r in batched["runs"].values())
        assert batched["memory_per_copy_mb"] > 0
        import importlib.util

        if importlib.util.find_spec("stable_baselines3") is None:  # said, not measured
            assert batched["ppo_robot_steps_per_s"] is None
            assert "rl extra" in batched["targets"]["ppo_ge_5000_robot_steps_per_s"]["why"]
        else:
            assert batched["ppo_robot_steps_per_s"]["batched"]["median"] > 0
