"""`cocarry-bench speed`: one run reports every figure and target of issue 7."""

from __future__ import annotations


def test_speed_benchmark_reports_every_target(tmp_path):
    import json

    from benchmarks.cli import main

    out = tmp_path / "speed.json"
    assert main(["speed", "--repeats", "1", "--seconds", "0.2", "--worker-seconds", "0.3",
                 "--batched-envs", "2", "--batched-seconds", "0.2", "--ppo-timesteps", "256",
                 "--scenario-seconds", "0", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert "every_scenario" not in doc  # --scenario-seconds 0 skips the table
    assert set(doc["targets"]) == {
        "rtf_1khz_physics_wbc_ge_20", "tick_le_4x_mj_step", "rtf_policy_1khz_too_ge_20",
        "tick_le_4x_mj_step_policy_1khz", "reset_le_20ms", "two_workers_ge_1.8x", "memory_le_150mb"}
    from cocarry_env.loop import compiled as fast_loop

    for scenario in ("straps", "closet"):
        parts = doc["scenarios"][scenario]["tick_us"]
        # the step's bookkeeping is timed in C++ as one part, or in Python in its parts
        book = {"bookkeeping"} if fast_loop.available() else {"mocap", "observation", "reward_and_infos"}
        expected = {"physics", "aci", "total", *book}
        assert expected <= set(parts) and any(k.startswith("wbc_") for k in parts)
        assert all(v["median"] >= 0 for k, v in parts.items() if k != "step_rest")
        assert doc["scenarios"][scenario]["env_100hz"]["rtf"]["median"] > 0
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
        # the threads' figure beside the machine's own two-core figure, measured alike
        assert batched["processes_2_over_1"]["median"] > 0 and batched["threads_2_over_1"]["median"] > 0
        import importlib.util

        if importlib.util.find_spec("stable_baselines3") is None:  # said, not measured
            assert batched["ppo_robot_steps_per_s"] is None
            assert "rl extra" in batched["targets"]["ppo_ge_5000_robot_steps_per_s"]["why"]
        else:
            assert batched["ppo_robot_steps_per_s"]["batched"]["median"] > 0


def test_every_scenario_table_says_which_bookkeeping_each_row_ran(tmp_path):
    """The per-scenario table (issue 25): one row per scenario and sensing variant, with the
    batch's and the single env's bookkeeping; the targets over every row."""
    import json

    import pytest

    from benchmarks.cli import main
    from cocarry_env.loop import compiled as fast_loop

    if not fast_loop.available():
        pytest.skip("the batched env needs the compiled loop")
    out = tmp_path / "speed.json"
    assert main(["speed", "--scenarios-only", "--scenario", "straps", "--scenario-seconds", "0.1",
                 "--batched-envs", "1", "--out", str(out)]) == 0
    table = json.loads(out.read_text())["every_scenario"]
    assert [(r["scenario"], r["variant"]) for r in table["rows"]] == [
        ("straps", "as configured"), ("straps", "sensing on")]
    plain = table["rows"][0]
    assert (plain["batched_bookkeeping"], plain["single_bookkeeping"]) == ("compiled", "compiled")
    assert all(r["batched_tick_over_mj_step"] > 0 < r["single_tick_over_mj_step"] for r in table["rows"])
    assert all(r["single_with_python_aci_over_mj_step"] > r["single_tick_over_mj_step"]
               for r in table["rows"])
    worst = max(r["batched_tick_over_mj_step"] for r in table["rows"])
    assert table["targets"]["every_scenario_batched_le_1.5x"] == {"value": worst, "met": worst <= 1.5}


def test_policy_benchmark_times_every_compiled_policy_against_its_python_loop():
    import pytest

    from cocarry_env.loop import compiled as fast_loop

    if not fast_loop.available():
        pytest.skip("the compiled loop is not built")
    from benchmarks.speed_policies import NAMES, measure
    from cocarry_env.loop.builtin_policies import BUILTIN_POLICY_NAMES

    result = measure(n_slots=4, n_steps=20, repeats=1)
    assert set(result) == set(NAMES) == set(BUILTIN_POLICY_NAMES)
    for r in result.values():
        assert r["compiled_us"] > 0 and r["python_us"] > 0 and r["n_slots"] == 4
        assert r["speedup"] == r["python_us"] / r["compiled_us"]


def test_a_ratio_is_measured_in_pieces_that_cover_every_step():
    from benchmarks.speed_vector import PIECES, _pieces

    for steps in (1, 3, PIECES, 7, 1000, 2001):
        pieces = _pieces(steps)
        assert sum(pieces) == steps and len(pieces) == min(steps, PIECES)
        assert max(pieces) - min(pieces) <= 1
