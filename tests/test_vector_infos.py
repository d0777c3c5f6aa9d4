"""The batched env's infos and safety monitor on the compiled bookkeeping (``book_safety.hpp``):
every info key against the single env's, to 1e-9, over a protective stop, obstacles, contacts,
limit counts and autoresets, in the dict and the array form."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_vector import COMPILED, _actions, _stack

from cocarry_env.config.env import ControlConfig, RewardConfig
from cocarry_env.envs.batched import BatchedCoCarryEnv
from cocarry_env.envs.parallel import CoCarryEnv
from cocarry_env.errors import ConfigError
from cocarry_env.loop import compiled as fast_loop
from cocarry_env.scenarios import build_config
from cocarry_env.sensing.safety import SafetyLimits
from cocarry_env.sensing.wrist import WristSensorConfig
from cocarry_env.world.contacts import PAIRS
from cocarry_env.world.obstacles import Pillar
from cocarry_env.world.scene import build_scene
from controllers.admittance import AdmittanceConfig

pytestmark = pytest.mark.skipif(not fast_loop.available(),
                                reason=f"compiled loop not built: {fast_loop.IMPORT_ERROR}")

# Limits far below ISO's, so the first pull on the straps trips the monitor.
LOW = SafetyLimits(regions={"back_shoulders": (20.0, 60.0), "hand": (20.0, 60.0)}, transient_duration=0.05)


def _assert_info_equal(got, want, where):
    assert set(got) == set(want), where
    for key, w in want.items():
        g = got[key]
        if isinstance(w, dict):
            assert list(g) == list(w), (where, key)
            np.testing.assert_allclose(list(g.values()), list(w.values()), rtol=0, atol=1e-9,
                                       err_msg=f"{where} {key}")
        elif isinstance(w, (str, bool)) or w is None:
            assert g == w, (where, key)
        else:
            assert type(g) is type(w), (where, key)
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-9, err_msg=f"{where} {key}")


def _assert_rows(arrays, k, infos, agents, where):
    """The array form's copy ``k`` holds the dicts' values."""
    for j, ag in enumerate(agents):
        for key, a in arrays.items():
            w = infos[ag][key]
            w = list(w.values()) if isinstance(w, dict) else w
            np.testing.assert_allclose(a[k, j], w, rtol=0, atol=1e-9, err_msg=f"{where} {key}")


def _run(batch, singles, seeds, steps, scale=1.0, twin=None):
    """Step the batch (same-step autoreset) and the single envs with the same random actions
    for ``steps`` steps, comparing every info key (and ``final_info``) at every step; the
    single envs reset unseeded when they end, as the batch's copies do. ``twin``: a batch
    with the array form stepped alongside. Returns the termination reasons seen, and the
    largest value of each of the twin's integer arrays over the run."""
    agents = batch.agents
    rng = np.random.default_rng(0)
    seen, most = set(), {}
    obs, extra = batch.reset(seed=seeds)
    if twin is not None:
        _, twin_extra = twin.reset(seed=seeds)
    for k, env in enumerate(singles):
        o, inf = env.reset(seed=seeds[k])
        np.testing.assert_allclose(obs[k], _stack(o, agents), rtol=0, atol=1e-9)
        for j, ag in enumerate(agents):
            _assert_info_equal(extra["infos"][k][j], inf[ag], f"reset copy {k} {ag}")
        if twin is not None:
            _assert_rows(twin_extra["infos"], k, inf, agents, f"reset copy {k}")
    for step in range(steps):
        a = _actions(rng, len(singles), len(agents)) * scale
        obs, rew, term, trunc, extra = batch.step(a)
        if twin is not None:
            _, _, _, _, twin_extra = twin.step(a)
            for form in ("infos", "final_info"):
                for key, v in twin_extra.get(form, {}).items():
                    if v.dtype.kind == "i":
                        most[key] = np.maximum(most.get(key, 0), v.max(axis=(0, 1)))
        for k, env in enumerate(singles):
            o, r, te, tr, inf = env.step({ag: a[k, j] for j, ag in enumerate(agents)})
            np.testing.assert_allclose(rew[k], [r[ag] for ag in agents], rtol=0, atol=1e-9)
            done = te[agents[0]] or tr[agents[0]]
            assert bool(term[k] or trunc[k]) == done
            got = extra["final_info"][k] if done else extra["infos"][k]
            for j, ag in enumerate(agents):
                _assert_info_equal(got[j], inf[ag], f"step {step} copy {k} {ag}")
            if twin is not None:
                _assert_rows(twin_extra["final_info"] if done else twin_extra["infos"], k, inf, agents,
                             f"step {step} copy {k}")
            if done:
                seen.add(inf[agents[0]]["termination_reason"] or "truncated")
                o, inf = env.reset()
                np.testing.assert_allclose(obs[k], _stack(o, agents), rtol=0, atol=1e-9)
                for j, ag in enumerate(agents):
                    _assert_info_equal(extra["infos"][k][j], inf[ag], f"autoreset copy {k} {ag}")
                if twin is not None:
                    _assert_rows(twin_extra["infos"], k, inf, agents, f"autoreset copy {k}")
            else:
                np.testing.assert_allclose(obs[k], _stack(o, agents), rtol=0, atol=1e-9)
    return seen, most


def _pair(config, n):
    """A dict-form and an array-form batch of ``config`` (an EnvConfig) and ``n`` single envs."""
    batch = BatchedCoCarryEnv(config, n, num_threads=2, autoreset_mode="same_step", infos=True)
    twin = BatchedCoCarryEnv(config, n, num_threads=1, autoreset_mode="same_step", infos="arrays")
    assert (batch.bookkeeping, twin.bookkeeping) == ("compiled", "compiled"), batch.bookkeeping_reason
    return batch, twin, [CoCarryEnv(replace(batch.config, bookkeeping="python")) for _ in range(n)]


def test_a_protective_stop_fires_in_the_compiled_bookkeeping_as_in_the_single_env():
    """The low limit trips the monitor: peaks, events, the stop (v_d held at zero: the smoothness
    term sees it), termination_reason and the autoreset's infos, at 1e-9, both info forms."""
    over = {**COMPILED, "safety_limits": LOW, "protective_stop": True,
            "reward": RewardConfig(smoothness_weight=0.5)}
    batch, twin, singles = _pair(build_config("straps", ("moca", "kairos"), **over), 2)
    seen, most = _run(batch, singles, [3, 4], 60, twin=twin)
    assert "protective_stop" in seen and most["safety_events"] >= 1


@pytest.mark.parametrize(("team", "over"), [
    (("moca",), {}),
    (("moca", "kairos"), {"hardware": "real"}),  # the command path and the wrist filter in every copy
    (("kairos",), {"controllers": (("kairos", ControlConfig(admittance=AdmittanceConfig(deadband=3.0))),)}),
])
def test_the_monitor_runs_without_the_stop_when_infos_are_on(team, over):
    """protective_stop off: the peaks and events are reported, no episode stops."""
    over = {**COMPILED, "safety_limits": LOW, **over}
    batch, twin, singles = _pair(build_config("straps", team, **over), 1)
    seen, most = _run(batch, singles, [5], 40, twin=twin)
    assert "protective_stop" not in seen and most["safety_events"] >= 1


def test_obstacle_clearance_contacts_and_limits_match_the_single_env():
    """A thin pillar in MOCA's arm (arm-obstacle contacts from the start, clearances, actuator
    limit counts under full-speed actions, truncation by max_cycles), without the scanner and
    so without avoidance (MOCA stays in the pillar's contact)."""
    cfg = build_config("closet_pillar", ("moca", "kairos"), settle_time=0.3, lidar=None, controllers=(),
                       max_cycles=40)
    _, layout = build_scene(cfg.scene)
    x, y = layout.robots[0].q0[:2]
    cfg = replace(cfg, scene=replace(cfg.scene, obstacles=(Pillar(center=(0.4 * x, 0.4 * y), radius=0.04),)))
    batch, twin, singles = _pair(cfg, 2)
    seen, most = _run(batch, singles, [0, 1], 45, scale=3.0, twin=twin)
    assert "truncated" in seen
    assert most["collisions"][PAIRS.index("arm-obstacle")] >= 1 and most["limit_violations"].sum() >= 1
    arrays = twin.step(np.zeros((2, 2, 3)))[4]["infos"]
    assert (arrays["obstacle_clearance"] < 2.0).all()  # the pillar is within the reported range


def test_infos_and_the_stop_no_longer_send_the_batch_to_python():
    batch = BatchedCoCarryEnv("straps", 1, num_threads=1, team="moca", infos=True, protective_stop=True,
                              **COMPILED)
    assert (batch.bookkeeping, batch.bookkeeping_reason) == ("compiled", None)


def test_an_unknown_info_form_is_refused():
    with pytest.raises(ConfigError, match="infos must be False, True, 'dicts' or 'arrays'"):
        BatchedCoCarryEnv("straps", 1, team="moca", infos="lists", **COMPILED)


def test_the_array_form_on_the_python_bookkeeping_holds_its_dicts():
    """The Python reference bookkeeping gives the same arrays, made from the copies' own dicts."""
    over = {**COMPILED, "wrist_sensor": WristSensorConfig(noise_std=0.5), "max_cycles": 6}
    batches = [BatchedCoCarryEnv("straps", 2, num_threads=1, team="moca", autoreset_mode="same_step",
                                 infos=form, bookkeeping="python", **over) for form in (True, "arrays")]
    assert [b.bookkeeping for b in batches] == ["python", "python"]
    extras = [b.reset(seed=7)[1] for b in batches]
    a = np.full((2, 1, 3), 0.05)
    finals = 0
    for step in range(8):  # through the truncation and its same-step autoreset
        for form in ("infos", "final_info"):
            if form in extras[0]:
                finals += form == "final_info"
                for k in range(2):
                    _assert_rows(extras[1][form], k, {"moca_0": extras[0][form][k][0]}, ("moca_0",),
                                 f"{form} {step}")
        extras = [b.step(a)[4] for b in batches]
    assert finals == 1


def test_the_wrist_faults_counts_reach_the_infos():
    """The wrist sensor's faults (book_wrist.hpp) in the compiled infos: saturated samples,
    spikes and the drift, the single env's to 1e-9, over every sensing fault and the scanner."""
    from cocarry_env.sensing.lidar import LaserConfig
    from cocarry_env.sensing.mocap import MocapConfig
    from cocarry_env.sensing.wrist import WristFaults

    faults = WristFaults(noise_std=0.5, bias_drift_rate=0.5, spike_rate=2.0, spike_magnitude=80.0,
                         saturation=(40.0, 40.0, 60.0), spike_filter="median3")
    over = {**COMPILED, "wrist_faults": faults, "lidar": LaserConfig(),
            "mocap": MocapConfig(dropout_rate=1.0, freeze_rate=1.0, noise_std=0.01)}
    batch, twin, singles = _pair(build_config("straps", ("moca", "kairos"), **over), 2)
    _, most = _run(batch, singles, [1, 2], 60, scale=2.0, twin=twin)
    assert most["wrist_spikes"] >= 1 and most["wrist_saturated_samples"] >= 1
