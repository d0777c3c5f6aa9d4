"""Eq. 1 (V = F / (M s + D)) against its analytic solution, the deadband and the input checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cocarry_env.errors import ConfigError
from controllers.admittance import AdmittanceConfig, AdmittanceFilter, ControllerInputError

M, D = 4.0, 45.0  # the paper's defaults
F = np.array([9.0, -4.5, 22.5])  # [N]


def analytic_step(t: float, f: np.ndarray, m: float = M, d: float = D) -> np.ndarray:
    """v(t) of M dv/dt + D v = f from rest, f constant."""
    return f / d * (1.0 - math.exp(-d * t / m))


@pytest.mark.parametrize("dt", [1e-3, 1e-2])
def test_step_response_is_exact_at_every_sample(dt):
    filt = AdmittanceFilter()
    for k in range(1, 401):
        v = filt.update(F, dt)
        np.testing.assert_allclose(v, analytic_step(k * dt, F), rtol=1e-11, atol=1e-15)


def test_reaches_63_percent_of_f_over_d_at_one_time_constant():
    tau = M / D
    n = 50
    filt = AdmittanceFilter()
    for _ in range(n):
        v = filt.update(F, tau / n)
    np.testing.assert_allclose(v, (1.0 - 1.0 / math.e) * F / D, rtol=1e-12)
    assert AdmittanceConfig().time_constant == pytest.approx((tau, tau, tau))


def test_steady_state_is_f_over_d():
    filt = AdmittanceFilter()
    for _ in range(5000):  # 56 time constants
        v = filt.update(F, 1e-3)
    np.testing.assert_allclose(v, F / D, rtol=1e-12)


def test_large_dt_stays_exact_without_overshoot():
    filt = AdmittanceFilter()
    v = filt.update(F, 1.0)  # 11 time constants in one step: forward Euler would blow up
    np.testing.assert_allclose(v, analytic_step(1.0, F), rtol=1e-12)
    assert np.all(np.abs(v) <= np.abs(F / D))


def test_axes_are_independent_with_their_own_mass_and_damping():
    cfg = AdmittanceConfig(mass=(1.0, 4.0, 10.0), damping=(10.0, 45.0, 20.0))
    filt = AdmittanceFilter(cfg)
    f = np.array([1.0, 2.0, 3.0])
    dt = 2e-3
    for _ in range(199):
        v = filt.update(f, dt)
    t = 199 * dt
    expected = [
        analytic_step(t, f[i : i + 1], m, d)[0]
        for i, (m, d) in enumerate(zip(cfg.mass, cfg.damping, strict=True))
    ]
    np.testing.assert_allclose(v, expected, rtol=1e-11)


def test_free_decay_from_v0():
    filt = AdmittanceFilter()
    v0 = np.array([0.3, -0.2, 0.1])
    filt.reset(v0)
    for _ in range(100):
        v = filt.update(np.zeros(3), 1e-3)
    np.testing.assert_allclose(v, v0 * math.exp(-D / M * 0.1), rtol=1e-12)
    filt.reset()
    np.testing.assert_array_equal(filt.v_adm, 0.0)


def test_coefficients_are_cached_per_dt(monkeypatch):
    calls = []
    real_exp = np.exp

    def counting_exp(*args, **kwargs):
        calls.append(1)
        return real_exp(*args, **kwargs)

    monkeypatch.setattr(np, "exp", counting_exp)
    filt = AdmittanceFilter()
    for _ in range(100):
        filt.update(F, 1e-3)
    assert len(calls) == 1
    for _ in range(10):
        filt.update(F, 2e-3)
    assert len(calls) == 2


def test_deadband_is_continuous_and_keeps_the_sign():
    cfg = AdmittanceConfig(deadband=(2.0, 2.0, 2.0))
    dt = 1e-3
    # inside the band: no motion at all
    filt = AdmittanceFilter(cfg)
    for _ in range(100):
        v = filt.update(np.array([1.9, -1.9, 0.5]), dt)
    np.testing.assert_array_equal(v, 0.0)
    # outside: behaves as the force minus the band, sign kept
    f = np.array([5.0, -7.0, 2.0])
    ref = AdmittanceFilter()
    filt.reset()
    for _ in range(100):
        v = filt.update(f, dt)
        v_ref = ref.update(np.array([3.0, -5.0, 0.0]), dt)
    np.testing.assert_allclose(v, v_ref, rtol=1e-14)
    # per-axis band given as a scalar is applied to every axis
    assert AdmittanceConfig(deadband=1.5).deadband == (1.5, 1.5, 1.5)


def test_per_axis_deadband():
    filt = AdmittanceFilter(AdmittanceConfig(deadband=(0.0, 10.0, 0.0)))
    v = filt.update(np.array([5.0, 5.0, 5.0]), 1e-2)
    assert v[0] > 0 and v[1] == 0.0 and v[2] > 0


def test_non_finite_force_raises_and_leaves_the_state():
    filt = AdmittanceFilter()
    v_before = filt.update(F, 1e-3).copy()
    for bad in ([np.nan, 0, 0], [0, np.inf, 0], [0, 0, -np.inf]):
        with pytest.raises(ControllerInputError, match="finite"):
            filt.update(np.array(bad), 1e-3)
        assert isinstance(ControllerInputError("x"), ValueError)
    np.testing.assert_array_equal(filt.v_adm, v_before)


@pytest.mark.parametrize("shape", [(2,), (3, 1), (4,)])
def test_wrong_force_shape_raises(shape):
    with pytest.raises(ControllerInputError, match="shape"):
        AdmittanceFilter().update(np.zeros(shape), 1e-3)


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan"), float("inf")])
def test_bad_dt_raises(dt):
    with pytest.raises(ConfigError, match="dt"):
        AdmittanceFilter().update(F, dt)


def test_returned_velocity_is_a_read_only_view_of_the_state():
    filt = AdmittanceFilter()
    v = filt.update(F, 1e-3)
    with pytest.raises(ValueError):
        v[0] = 1.0
    v2 = filt.update(F, 1e-3)
    assert v2 is v  # no allocation per update


def test_float32_force_is_accepted():
    a, b = AdmittanceFilter(), AdmittanceFilter()
    f32 = F.astype(np.float32)
    for _ in range(10):
        va = a.update(f32, 1e-3)
        vb = b.update(f32.astype(float), 1e-3)
    np.testing.assert_array_equal(va, vb)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"mass": (4.0, 0.0, 4.0)}, "mass"),
        ({"mass": -1.0}, "mass"),
        ({"mass": (4.0, 4.0)}, "mass"),
        ({"damping": (45.0, float("nan"), 45.0)}, "damping"),
        ({"damping": 0.0}, "damping"),
        ({"damping": "lots"}, "damping"),
        ({"deadband": -0.1}, "deadband"),
        ({"deadband": (0.0, 0.0, float("inf"))}, "deadband"),
    ],
)
def test_bad_config_is_rejected(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        AdmittanceConfig(**kwargs)


def test_config_normalises_to_float_tuples():
    cfg = AdmittanceConfig(mass=2, damping=[10, 20, 30])
    assert cfg.mass == (2.0, 2.0, 2.0) and cfg.damping == (10.0, 20.0, 30.0)
    with pytest.raises(AttributeError):
        cfg.mass = (1.0, 1.0, 1.0)  # frozen
