"""The Reference Generator (Eq. 2, 3) against the paper's Table I and its documented options."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cocarry_env.errors import ConfigError
from controllers.aci import ACIConfig, ReferenceGenerator, SlidingWindowSum
from controllers.admittance import ControllerInputError

DT = 0.01
V_H = np.array([0.25, 0.0, 0.0])  # a walking human [m/s]
ZERO = np.zeros(3)


def run(gen: ReferenceGenerator, v_adm, v_h, steps: int, dt: float = DT, age: float = 0.0):
    v_adm, v_h = np.asarray(v_adm, float), np.asarray(v_h, float)
    for _ in range(steps):
        v_d = gen.update(v_adm, v_h, dt, v_h_age=age)
    return v_d


def eq2(i_adm: float, i_h: float, eps: float) -> float:
    return min(max(1.0 - i_adm / (i_h + eps), 0.0), 1.0)


# ---- Table I ------------------------------------------------------------------------------


def test_rigid_object_gives_alpha_zero_and_v_d_equal_v_h():
    gen = ReferenceGenerator()
    v_d = run(gen, V_H, V_H, 100)
    i = 0.25 * 0.5
    assert gen.alpha == pytest.approx(eq2(i, i, 1e-6), rel=1e-9)
    assert gen.alpha < 1e-4
    np.testing.assert_allclose(v_d, V_H, rtol=1e-4)


def test_slack_object_gives_alpha_one_and_v_d_equal_v_h():
    gen = ReferenceGenerator()
    v_d = run(gen, ZERO, V_H, 100)
    assert gen.alpha == 1.0
    np.testing.assert_array_equal(v_d, V_H)


@pytest.mark.parametrize("ratio", [0.1, 0.4, 0.75])
def test_partially_deformable_alpha_is_one_minus_the_velocity_ratio(ratio):
    gen = ReferenceGenerator()
    v_d = run(gen, ratio * V_H, V_H, 100)
    i_h = 0.25 * 0.5
    assert gen.alpha == pytest.approx(eq2(ratio * i_h, i_h, 1e-6), rel=1e-9)
    assert gen.alpha == pytest.approx(1.0 - ratio, abs=1e-4)
    np.testing.assert_allclose(v_d, ratio * V_H + gen.alpha * V_H, rtol=1e-12)


def test_alpha_uses_norms_and_saturates_at_zero():
    gen = ReferenceGenerator()
    run(gen, [0.0, 0.1, 0.0], V_H, 100)  # perpendicular, |v_adm| = 0.4 |v_h|
    assert gen.alpha == pytest.approx(0.6, abs=1e-4)
    run(gen, 2 * V_H, V_H, 100)  # the robot moves faster than the human
    assert gen.alpha == 0.0
    np.testing.assert_allclose(gen.v_d, 2 * V_H)


def test_integrals_are_rectangle_sums_over_the_window():
    gen = ReferenceGenerator()
    run(gen, 0.1 * V_H, V_H, 30)  # 30 of 50 samples: 0.3 s of motion so far
    assert gen.integral_h == pytest.approx(0.25 * 30 * DT, rel=1e-12)
    assert gen.integral_adm == pytest.approx(0.025 * 30 * DT, rel=1e-12)
    run(gen, 0.1 * V_H, V_H, 100)
    assert gen.integral_h == pytest.approx(0.25 * 0.5, rel=1e-12)


# ---- window length ------------------------------------------------------------------------


@pytest.mark.parametrize("window, dt", [(0.5, 0.01), (0.5, 0.001), (0.2, 0.01)])
def test_a_signal_that_stops_affects_alpha_for_exactly_one_window(window, dt):
    gen = ReferenceGenerator(ACIConfig(window=window))
    n = round(window / dt)
    run(gen, V_H, V_H, 2 * n, dt=dt)  # rigid: alpha ~ 0
    eps_n = 1e-6 / (0.25 * dt)
    for k in range(1, n + 1):
        run(gen, ZERO, V_H, 1, dt=dt)  # v_adm stops
        expected = 1.0 - (n - k) / (n + eps_n)  # the stopped signal drains linearly
        assert gen.alpha == pytest.approx(expected, abs=1e-9), k
        if k < n:
            assert gen.alpha < 1.0 - 0.5 / n  # still affected one sample before the end
    assert gen.alpha == pytest.approx(1.0, abs=1e-12)
    assert gen.n_samples == n
    assert gen.window_effective == pytest.approx(window)


def test_window_rounds_to_whole_samples():
    gen = ReferenceGenerator(ACIConfig(window=0.5), dt=0.03)
    assert gen.n_samples == 17
    assert gen.window_effective == pytest.approx(0.51)


# ---- O(1) and drift -----------------------------------------------------------------------


class CountingArray(np.ndarray):
    """A buffer that counts element reads and writes and refuses whole-array work."""

    gets = 0
    sets = 0
    whole = 0

    def __getitem__(self, idx):
        if not isinstance(idx, (int, np.integer)):
            CountingArray.whole += 1
        CountingArray.gets += 1
        return super().__getitem__(idx)

    def __setitem__(self, idx, value):
        CountingArray.sets += 1
        return super().__setitem__(idx, value)

    def __iter__(self):
        CountingArray.whole += 1
        return super().__iter__()

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        CountingArray.whole += 1
        inputs = tuple(np.asarray(x) if isinstance(x, CountingArray) else x for x in inputs)
        return getattr(ufunc, method)(*inputs, **kwargs)


@pytest.mark.parametrize("window", [0.05, 5.0])
def test_update_cost_does_not_grow_with_the_window(window, monkeypatch):
    dt = 1e-3
    gen = ReferenceGenerator(ACIConfig(window=window), dt=dt)
    resyncs = []
    for win in (gen._win_adm, gen._win_h):
        win._buf = np.zeros(win.n).view(CountingArray)
        monkeypatch.setattr(win, "_resync", lambda: resyncs.append(1))
    CountingArray.gets = CountingArray.sets = CountingArray.whole = 0
    steps = 200
    run(gen, 0.1 * V_H, V_H, steps, dt=dt)
    # per update, each window reads one element and writes one: independent of its length
    assert CountingArray.gets == 2 * steps
    assert CountingArray.sets == 2 * steps
    assert CountingArray.whole == 0
    # the exact re-summation runs once per lap of the ring buffer: amortised O(1)
    n = round(window / dt)
    assert len(resyncs) == 2 * (steps // n)


def test_running_sum_does_not_drift_over_a_million_updates():
    rng = np.random.default_rng(0)
    n, k = 50, 1_000_000
    block = np.arange(k) // 200 % 2 == 0  # bursts of fast motion, then near-rest noise
    xs = np.where(block, rng.uniform(0.0, 2.0, k), rng.uniform(0.0, 1e-6, k))
    xs[-3 * n :] = rng.uniform(0.0, 1e-6, 3 * n)
    guarded, unguarded = SlidingWindowSum(n), SlidingWindowSum(n)
    unguarded._resync = lambda: None  # the same sum without the guard, to show the test bites
    for x in xs.tolist():
        guarded.push(x)
        unguarded.push(x)
    exact = math.fsum(xs[-n:].tolist())
    assert guarded.total == pytest.approx(exact, rel=1e-12)
    assert abs(unguarded.total - exact) / exact > 1e-10


def test_alpha_is_exactly_one_at_rest_after_a_long_run():
    gen = ReferenceGenerator(ACIConfig(window=0.05))
    rng = np.random.default_rng(1)
    for _ in range(200):
        v = rng.uniform(-0.5, 0.5, 3)
        run(gen, 0.3 * v, v, 37, dt=1e-3)
    run(gen, ZERO, ZERO, 2 * 50, dt=1e-3)  # two windows of rest
    assert gen.integral_adm == 0.0 and gen.integral_h == 0.0
    assert gen.alpha == 1.0  # Eq. 2 at rest: 1 - 0 / (0 + eps)


# ---- rest behaviours and the rate limit ---------------------------------------------------


def test_paper_rest_behaviour_goes_to_one_when_the_human_stops():
    gen = ReferenceGenerator()
    run(gen, V_H, V_H, 100)
    assert gen.alpha < 1e-4
    run(gen, ZERO, ZERO, 50)
    assert gen.alpha == 1.0


def test_hold_rest_behaviour_keeps_the_last_alpha_while_the_human_is_still():
    gen = ReferenceGenerator(ACIConfig(rest_behaviour="hold", rest_distance=0.01))
    run(gen, 0.5 * V_H, V_H, 100)
    assert gen.alpha == pytest.approx(0.5, abs=1e-4)
    # the human stops: Eq. 2 runs on while the window still holds 1 cm of travel, then holds
    held = None
    for _ in range(200):
        before = gen.alpha
        run(gen, ZERO, ZERO, 1)
        if gen.integral_h < 0.01:
            held = before if held is None else held
            assert gen.alpha == held
        else:
            assert gen.alpha == gen.alpha_raw
    assert held == pytest.approx(0.5, abs=1e-4)
    assert gen.alpha_raw == 1.0  # Eq. 2 itself went to 1
    # tiny motion below rest_distance over the window: still held
    run(gen, ZERO, [0.01, 0.0, 0.0], 100)  # 0.005 m per window
    assert gen.alpha == held
    # real motion again: Eq. 2 takes over
    run(gen, ZERO, V_H, 100)
    assert gen.alpha == 1.0


def test_hold_with_alpha_init_zero_waits_until_the_human_has_moved():
    gen = ReferenceGenerator(ACIConfig(rest_behaviour="hold", alpha_init=0.0, rest_distance=0.02))
    assert gen.alpha == 0.0
    v_h = np.array([0.1, 0.0, 0.0])
    steps = 0
    while gen.integral_h < 0.02 - 1e-12:
        run(gen, ZERO, v_h, 1)
        steps += 1
        if gen.integral_h < 0.02 - 1e-12:
            assert gen.alpha == 0.0
    run(gen, ZERO, v_h, 1)
    assert gen.alpha == 1.0
    assert steps == 20  # 0.1 m/s x 20 x 10 ms = 0.02 m


def test_alpha_rate_limit_bounds_the_slew():
    gen = ReferenceGenerator(ACIConfig(alpha_rate_limit=4.0))
    run(gen, ZERO, V_H, 60)
    assert gen.alpha == 1.0
    alphas = []
    for _ in range(60):
        run(gen, 10 * V_H, V_H, 1)  # Eq. 2 falls by 0.2 per sample to 0
        alphas.append(gen.alpha)
        if len(alphas) == 6:
            assert gen.alpha_raw == 0.0
            assert gen.alpha == pytest.approx(1.0 - 6 * 4.0 * DT)
    steps = -np.diff([1.0, *alphas])
    assert np.all(steps <= 4.0 * DT + 1e-12)
    np.testing.assert_allclose(steps[:25], 4.0 * DT, rtol=1e-9)
    assert alphas[24] == pytest.approx(0.0, abs=1e-12)  # 1 / (4/s) = 0.25 s = 25 samples
    assert alphas[-1] == 0.0


def test_no_rate_limit_by_default_follows_eq2_exactly():
    gen = ReferenceGenerator()
    rng = np.random.default_rng(2)
    for _ in range(300):
        v_h = rng.uniform(-0.3, 0.3, 3)
        run(gen, rng.uniform(0, 1) * v_h, v_h, 1)
        assert gen.alpha == gen.alpha_raw == eq2(gen.integral_adm, gen.integral_h, 1e-6)


# ---- motion-capture timeout ---------------------------------------------------------------


def test_stale_motion_capture_fades_to_pure_admittance_and_back_smoothly():
    cfg = ACIConfig(vh_timeout=0.2, vh_fade=0.2)
    gen = ReferenceGenerator(cfg)
    v_adm = 0.1 * V_H
    run(gen, v_adm, V_H, 100)
    alpha = gen.alpha
    # age up to the timeout: full weight
    for age in (0.0, 0.1, 0.2):
        v_d = run(gen, v_adm, V_H, 1, age=age)
        assert gen.vh_weight == 1.0
        np.testing.assert_allclose(v_d, v_adm + gen.alpha * V_H, rtol=1e-12)
    # older: linear fade over vh_fade
    for age, w in ((0.25, 0.75), (0.3, 0.5), (0.35, 0.25), (0.4, 0.0), (5.0, 0.0)):
        v_d = run(gen, v_adm, V_H, 1, age=age)
        assert gen.vh_weight == pytest.approx(w, abs=1e-12)
        np.testing.assert_allclose(v_d, v_adm + w * gen.alpha * V_H, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(v_d, v_adm)  # pure admittance
    assert gen.alpha == pytest.approx(alpha)  # alpha itself is untouched
    # fresh again: the weight ramps back at 1 / vh_fade, no jump
    weights = []
    for _ in range(25):
        run(gen, v_adm, V_H, 1, age=0.0)
        weights.append(gen.vh_weight)
    np.testing.assert_allclose(np.diff([0.0, *weights])[:20], DT / 0.2, rtol=1e-9)
    assert weights[-1] == 1.0


def test_timeout_switches_at_once_with_zero_fade_and_can_be_disabled():
    gen = ReferenceGenerator(ACIConfig(vh_timeout=0.1, vh_fade=0.0))
    run(gen, ZERO, V_H, 60)
    np.testing.assert_array_equal(run(gen, ZERO, V_H, 1, age=0.11), ZERO)
    np.testing.assert_array_equal(run(gen, ZERO, V_H, 1, age=0.0), V_H)
    off = ReferenceGenerator(ACIConfig(vh_timeout=None))
    run(off, ZERO, V_H, 60)
    np.testing.assert_array_equal(run(off, ZERO, V_H, 1, age=math.inf), V_H)


def test_infinite_age_is_stale_and_nan_or_negative_age_is_rejected():
    gen = ReferenceGenerator()
    np.testing.assert_array_equal(run(gen, ZERO, V_H, 1, age=math.inf), ZERO)
    for bad in (float("nan"), -0.1):
        with pytest.raises(ControllerInputError, match="v_h_age"):
            gen.update(ZERO, V_H, DT, v_h_age=bad)


# ---- x_d, xdot_d, dt handling, inputs -----------------------------------------------------


def test_x_d_integrates_v_d_and_xdot_d_holds_orientation():
    gen = ReferenceGenerator()
    x0 = np.array([1.0, -2.0, 0.8])
    gen.reset(x0)
    rng = np.random.default_rng(3)
    x = x0.copy()
    for _ in range(120):
        v_h = rng.uniform(-0.3, 0.3, 3)
        v_d = gen.update(0.2 * v_h, v_h, DT).copy()
        x += v_d * DT
        np.testing.assert_array_equal(gen.xdot_d[:3], v_d)
        np.testing.assert_array_equal(gen.xdot_d[3:], 0.0)
    np.testing.assert_allclose(gen.x_d, x, rtol=1e-12)
    gen.reset()
    np.testing.assert_array_equal(gen.x_d, 0.0)
    assert gen.xdot_d.shape == (6,)
    with pytest.raises(ValueError):
        gen.x_d[0] = 1.0  # read-only view


def test_dt_is_fixed_after_the_first_update_until_reset():
    gen = ReferenceGenerator()
    gen.update(ZERO, V_H, 0.01)
    gen.update(ZERO, V_H, 0.01 * (1 + 1e-12))  # rounding noise is fine
    with pytest.raises(ConfigError, match="dt changed"):
        gen.update(ZERO, V_H, 0.02)
    gen.reset()
    gen.update(ZERO, V_H, 0.02)
    assert gen.dt == 0.02 and gen.n_samples == 25
    fixed = ReferenceGenerator(dt=0.001)
    fixed.reset()
    with pytest.raises(ConfigError, match="dt changed"):
        fixed.update(ZERO, V_H, 0.01)


def test_reset_clears_the_window_and_alpha():
    gen = ReferenceGenerator(ACIConfig(alpha_init=0.3, rest_behaviour="hold"))
    run(gen, V_H, V_H, 100)
    gen.reset()
    assert gen.alpha == 0.3 and gen.integral_h == 0.0 and gen.integral_adm == 0.0
    np.testing.assert_array_equal(gen.v_d, 0.0)


@pytest.mark.parametrize("which", ["v_adm", "v_h"])
def test_non_finite_or_misshapen_velocity_is_rejected(which):
    gen = ReferenceGenerator()
    good = np.zeros(3)
    for bad, msg in ((np.array([np.nan, 0, 0]), "finite"), (np.zeros(2), "shape")):
        args = (bad, good) if which == "v_adm" else (good, bad)
        with pytest.raises(ControllerInputError, match=msg):
            gen.update(*args, DT)
    assert gen.integral_h == 0.0  # nothing was pushed


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"window": 0.0}, "window"),
        ({"window": float("nan")}, "window"),
        ({"eps": 0.0}, "eps"),
        ({"eps": -1e-3}, "eps"),
        ({"rest_behaviour": "freeze"}, "rest_behaviour"),
        ({"rest_distance": 0.0}, "rest_distance"),
        ({"alpha_rate_limit": 0.0}, "alpha_rate_limit"),
        ({"alpha_rate_limit": float("inf")}, "alpha_rate_limit"),
        ({"alpha_init": 1.5}, "alpha_init"),
        ({"alpha_init": -0.1}, "alpha_init"),
        ({"vh_timeout": -0.1}, "vh_timeout"),
        ({"vh_fade": -1.0}, "vh_fade"),
        ({"vh_fade": "slow"}, "vh_fade"),
    ],
)
def test_bad_config_is_rejected(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        ACIConfig(**kwargs)


def test_bad_dt_is_rejected():
    with pytest.raises(ConfigError, match="dt"):
        ReferenceGenerator(dt=0.0)
    with pytest.raises(ConfigError, match="dt"):
        ReferenceGenerator().update(ZERO, V_H, -0.01)
