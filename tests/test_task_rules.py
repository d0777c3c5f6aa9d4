"""The task's step rules (cocarry_env/task/rules.py) against their equations, the compiled
Book's mirror of them, and the batched env's public seam to the single env."""

import ast
import re
from pathlib import Path

import numpy as np
import pytest

from cocarry_env.errors import ActionError
from cocarry_env.task.rules import DIVERGENCE_INDEX, REWARD_TERMS, TaskRules
from controllers.observation import OBS_SIZE, OBS_SLICES

ROOT = Path(__file__).resolve().parents[1]
OFFSET = OBS_SLICES["offset_ee_human"]


def rules(n=2, smoothness=0.0, drop_height=0.1):
    return TaskRules(n_robots=n, angular=False, n_beams=0, range_max=0.0, alignment_weight=2.0,
                     force_weight=0.01, smoothness_weight=smoothness, drop_height=drop_height,
                     action_bound=0.5)


def test_reward_parts_follow_their_equations_and_a_divergence_zeroes_the_reward_only():
    task = rules(smoothness=0.5)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(2, OBS_SIZE))
    f_regions = np.abs(rng.normal(size=4)) * 30.0
    task.remember_actions(np.array([[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]]))
    v_d = np.array([[0.1, 0.3, 0.0], [0.0, 0.2, -0.4]])
    reward, parts = task.reward_parts(obs, f_regions, v_d, None)
    assert tuple(parts) == REWARD_TERMS
    np.testing.assert_allclose(parts["reward_alignment"], -2.0 * np.linalg.norm(obs[:, OFFSET], axis=1))
    # the effort, not |sum f|
    np.testing.assert_allclose(parts["reward_force"], [-0.01 * f_regions.sum()] * 2)
    np.testing.assert_allclose(parts["reward_smoothness"], [-0.5 * 0.3, -0.5 * 0.4])
    np.testing.assert_allclose(reward, sum(parts.values()))
    zero, kept = task.reward_parts(obs, f_regions, v_d, "physics_diverged")
    assert not zero.any()
    np.testing.assert_allclose(kept["reward_alignment"], parts["reward_alignment"])
    assert tuple(rules().reward_parts(obs, f_regions, v_d, None)[1]) == REWARD_TERMS[:2]  # w_s = 0: no term


def test_termination_beats_truncation_and_truncation_comes_at_the_episode_length():
    task = rules()
    task.start_episode(np.zeros((2, 3)), 1.0, np.zeros(20, dtype=int), episode_len=3.0)
    assert task.episode_end(None, 2.99) == (False, False)
    assert task.episode_end(None, 3.0 - 1e-10) == (False, True)
    assert task.episode_end("object_dropped", 5.0) == (True, False)


def test_a_planned_down_move_is_not_a_drop():
    task = rules(drop_height=0.1)
    task.start_episode(np.zeros((2, 3)), 1.0, np.zeros(20, dtype=int), episode_len=3.0)
    assert not task.object_dropped(0.65, plan_z=-0.3)  # 5 cm under the planned 0.7 m
    assert task.object_dropped(0.65, plan_z=0.0)


def test_divergence_is_a_new_warning_or_a_non_finite_acceleration():
    task = rules()
    warnings = np.zeros(20, dtype=int)
    warnings[DIVERGENCE_INDEX[0]] = 3  # counted before the reset: not this episode's
    task.start_episode(np.zeros((2, 3)), 1.0, warnings, episode_len=3.0)
    qacc = np.zeros(7)
    assert not task.diverged(warnings, qacc)
    qacc[2] = np.nan
    assert task.diverged(warnings, qacc)
    warnings[DIVERGENCE_INDEX[1]] += 1
    assert task.diverged(warnings, np.zeros(7))


def test_a_clipped_row_counts_once_and_the_offset_is_from_the_start():
    task = rules()
    offset0 = np.array([[0.1, 0.0, 0.0], [0.0, -0.2, 0.0]])
    task.start_episode(offset0, 1.0, np.zeros(20, dtype=int), episode_len=3.0)
    obs = np.zeros((2, task.obs_size))
    p_h = np.array([1.0, 0.0, 1.0])
    task.observation_row(obs[0], 0, np.array([2000.0, -2000.0, 0.0]), np.zeros(3), p_h + [0.3, 0.0, 0.0], p_h,
                         np.zeros(3), np.zeros(3), 1e9)
    np.testing.assert_allclose(obs[0, OFFSET], [0.2, 0.0, 0.0])
    task.clip_observations(obs)
    assert task.obs_clipped.tolist() == [1, 0]  # force and age clipped: one count
    assert obs[0, OBS_SLICES["f_ee_world"]].tolist() == [1000.0, -1000.0, 0.0]


def test_the_compiled_book_mirrors_every_rule_by_name():
    """Each rule the module docstring lists has a C++ function of the same name (in the loop or
    a header beside it) whose comment names the Python one, called from book_step in the
    docstring's order."""
    doc = (ROOT / "cocarry_env/task/rules.py").read_text()
    listed = re.findall(r":meth:`TaskRules\.(\w+)`\s+``(\w+)``", doc)
    assert len(listed) == 8
    loop = ROOT / "cocarry_env/loop"
    cpp = (loop / "_fast_loop.cpp").read_text()
    body = cpp[cpp.index("double book_step("):cpp.index("void read_poses()")]
    cpp += "".join(h.read_text() for h in sorted(loop.glob("*.hpp")))  # the Book's parts beside it
    calls = []
    for python, name in listed:
        assert python == name
        assert hasattr(TaskRules, python)
        comment_then_definition = rf"// TaskRules\.{name}\b[^\n]*(?:\n\s*//[^\n]*)*\n\s+\w[\w\s*&]*\b{name}\("
        assert re.search(comment_then_definition, cpp), name
        calls.append(body.index(f"{name}("))
    assert calls == sorted(calls)


def test_the_batched_env_reads_nothing_private_of_another_object():
    tree = ast.parse((ROOT / "cocarry_env/envs/batched.py").read_text())
    private = [(node.lineno, node.attr) for node in ast.walk(tree)
               if isinstance(node, ast.Attribute) and node.attr.startswith("_")
               and not node.attr.startswith("__")
               and not (isinstance(node.value, ast.Name) and node.value.id == "self")]
    assert private == []


def test_a_batched_env_stepped_before_its_first_reset_refuses():
    from cocarry_env.vector import BatchedCoCarryEnv

    batch = BatchedCoCarryEnv("straps", 1)
    with pytest.raises(ActionError, match="before the first reset"):
        batch.step(np.zeros((1, batch.n_agents, 3)))
