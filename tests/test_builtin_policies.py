"""The compiled model-free policies compute what controllers.policies computes."""

from __future__ import annotations

import numpy as np
import pytest

from cocarry_env.errors import ConfigError, ControllerInputError, UnknownNameError
from cocarry_env.loop import compiled as fast_loop
from controllers.aci import ACIConfig
from controllers.aci_robust import RobustACIConfig
from controllers.aci_rotation import RotationConfig
from controllers.admittance import AdmittanceConfig
from controllers.observation import ANGULAR_OBS_SIZE, ANGULAR_OBS_SLICES, OBS_SIZE, OBS_SLICES
from controllers.policies import (
    ACIPolicy,
    ACIRotationPolicy,
    AdmittancePolicy,
    RobustACIPolicy,
    make_policy,
)
from controllers.stack import ControlConfig

pytestmark = pytest.mark.skipif(not fast_loop.available(),
                                reason=f"compiled loop not built: {fast_loop.IMPORT_ERROR}")

if fast_loop.available():
    from cocarry_env.loop.builtin_policies import BuiltinPolicies

DT = 0.01
VARIANTS = {
    "paper": ("aci", None, None),
    "hold_rate_limit": ("aci", AdmittanceConfig(mass=(3.0, 4.0, 5.0), damping=30.0),
                        ACIConfig(rest_behaviour="hold", alpha_rate_limit=4.0, alpha_init=0.5)),
    "no_timeout_short_window": ("aci", None, ACIConfig(vh_timeout=None, window=0.03)),
    "instant_fade": ("aci", AdmittanceConfig(deadband=(1.0, 0.0, 2.0)), ACIConfig(vh_fade=0.0, window=2.0)),
    "admittance": ("admittance", AdmittanceConfig(deadband=0.5), None),
}
ROBUST_VARIANTS = {
    "robust_default": ("aci_robust", None, None),
    "robust_gain_no_compensation": ("aci_robust", AdmittanceConfig(mass=3.0, damping=(30.0, 45.0, 60.0)),
                                    RobustACIConfig(gain=2.5, compensate_feedforward=False,
                                                    alpha_rate_limit=None)),
    "robust_short_window_instant_fade": ("aci_robust", AdmittanceConfig(deadband=(0.5, 0.0, 1.0)),
                                         RobustACIConfig(window=0.05, vh_fade=0.0, alpha_max=0.5,
                                                         alpha_init=0.3, rest_distance=0.002)),
    # eps above rest_distance: the gate is eps; a long window (over 128 samples: numpy's
    # pairwise split) and no timeout.
    "robust_eps_gate_long_window": ("aci_robust", None,
                                    RobustACIConfig(eps=0.03, window=2.0, vh_timeout=None,
                                                    alpha_rate_limit=1.0)),
}
ROTATION_VARIANTS = {
    "rot_default": ("aci_rot", None, None, None),
    "rot_no_lever_no_tare_turn": ("aci_rot", None, ACIConfig(rest_behaviour="hold", alpha_rate_limit=4.0),
                                  RotationConfig(rigid_body=False, turn_tare=False)),
    "rot_own_gains": ("aci_rot", AdmittanceConfig(mass=3.0, damping=30.0), ACIConfig(window=0.2),
                      RotationConfig(admittance=AdmittanceConfig(mass=0.3, damping=(1.0, 2.0, 4.0),
                                                                 deadband=(0.0, 0.0, 0.2)),
                                     aci=ACIConfig(window=1.0, vh_fade=0.0, alpha_init=0.0,
                                                   rest_behaviour="hold", rest_distance=0.05))),
}


def _observations(n_steps: int, seed: int, extra: int = 0) -> np.ndarray:
    """Forces, human velocities and motion-capture ages with rests, pulls and stale spells;
    with ``extra`` entries after the layout, the angular fields (torques, yaw rates, levers,
    tares) and then random numbers (a scan)."""
    rng = np.random.default_rng(seed)
    obs = np.zeros((n_steps, OBS_SIZE + extra))
    t = np.arange(n_steps) * DT
    moving = (np.sin(t * 2.1) > -0.3)[:, None]
    obs[:, OBS_SLICES["f_ee_world"]] = rng.normal(0, 6, (n_steps, 3)) + 20 * np.sin(t)[:, None]
    v_h = 0.3 * np.cos(t * 0.7)[:, None] + rng.normal(0, 0.02, (n_steps, 3))
    obs[:, OBS_SLICES["v_h_world"]] = moving * v_h
    age = np.zeros(n_steps)
    stale = (t % 3.0) > 2.4  # a 0.6 s stale spell every 3 s: past the 0.2 s timeout and back
    age[stale] = (t[stale] % 3.0) - 2.4
    obs[:, OBS_SLICES["v_h_age"].start] = age
    if extra >= ANGULAR_OBS_SIZE:
        tau = rng.normal(0, 0.5, (n_steps, 3)) + 2.0 * np.sin(t * 0.4)[:, None]
        obs[:, ANGULAR_OBS_SLICES["tau_ee_world"]] = tau
        # Turns up to 1.5 rad/s: past OMEGA_D_LIMIT, so the integrated yaw's clip binds.
        turning = (np.cos(t * 0.9) > 0.2) * (1.5 * np.sin(t * 0.3) + rng.normal(0, 0.05, n_steps))
        obs[:, ANGULAR_OBS_SLICES["omega_h_z"].start] = turning
        obs[:, ANGULAR_OBS_SLICES["r_ee_human"]] = [0.9, -0.4, 0.1] + rng.normal(0, 0.01, (n_steps, 3))
        obs[:, ANGULAR_OBS_SLICES["f_tare_world"]] = [3.0, -5.0, -20.0]
        obs[:, OBS_SIZE + ANGULAR_OBS_SIZE:] = rng.normal(0, 1, (n_steps, extra - ANGULAR_OBS_SIZE))
    return obs


def _python_policy(name, admittance, aci, rotation=None):
    if name == "aci_rot":
        return ACIRotationPolicy(DT, admittance, aci, rotation)
    kind = {"aci": ACIPolicy, "aci_robust": RobustACIPolicy, "admittance": AdmittancePolicy}[name]
    return kind(DT, admittance, aci) if name != "admittance" else kind(DT, admittance)


def _run_against_python(slots, n_steps=900, extra=0, reset_at=500, force_scale=1.0):
    """Step compiled and Python policies over the same random streams (forces times
    ``force_scale``; every other slot reset at ``reset_at``) and check actions and states to
    1e-12 at every step."""
    compiled = BuiltinPolicies(DT, slots)
    python = [_python_policy(*slot) for slot in slots]
    obs = np.stack([_observations(n_steps, seed, extra) for seed in range(len(slots))], axis=1)
    obs[..., OBS_SLICES["f_ee_world"]] *= force_scale
    width = compiled.width
    for k in range(n_steps):
        if k == reset_at:
            mask = np.arange(len(slots)) % 2 == 0
            compiled.reset(mask)
            for policy, m in zip(python, mask, strict=True):
                if m:
                    policy.reset()
        u = compiled.act(obs[k])
        want = np.zeros((len(slots), width))
        for i, p in enumerate(python):
            a = p.act(obs[k, i])
            want[i, :a.shape[0]] = a
        np.testing.assert_allclose(u, want, rtol=0, atol=1e-12, err_msg=f"step {k}")
        np.testing.assert_allclose(compiled.v_adm, [p.v_adm for p in python], rtol=0, atol=1e-12)
        for i, p in enumerate(python):
            if hasattr(p, "alpha"):
                assert abs(compiled.alpha[i] - p.alpha) <= 1e-12, (k, i)
            if isinstance(p, ACIRotationPolicy):
                assert abs(compiled.alpha_rot[i] - p.alpha_rot) <= 1e-12, (k, i)
            if isinstance(p, RobustACIPolicy):
                c = p.reference.transmission
                assert (np.isnan(c) and np.isnan(compiled.transmission[i])) or \
                    abs(compiled.transmission[i] - c) <= 1e-12, (k, i)
    return compiled, python


def test_every_variant_matches_its_python_policy_over_resets():
    slots = list(VARIANTS.values()) * 2  # each twice: the slots do not share state
    compiled, _ = _run_against_python(slots)
    assert {round(float(a), 3) for a in compiled.alpha[:4]} != {1.0}  # alpha did move


def test_robust_variants_match_the_python_policy_over_resets():
    slots = list(ROBUST_VARIANTS.values()) * 2
    # Weak forces beside the hand's motion: a partly transmitting object, alpha inside (0, 1).
    compiled, python = _run_against_python(slots, n_steps=1200, force_scale=0.05)
    assert np.isfinite(compiled.transmission).any()  # the gate opened
    assert len({round(float(a), 3) for a in compiled.alpha}) > 2  # alpha moved, slot by slot


def test_rotation_variants_match_the_python_policy_in_a_mixed_batch():
    # aci_rot slots make the batch 6 wide; the twist slots beside them act [v_d, 0, 0, 0].
    slots = [*ROTATION_VARIANTS.values(), VARIANTS["paper"], ROBUST_VARIANTS["robust_default"],
             VARIANTS["admittance"], *ROTATION_VARIANTS.values()]
    compiled, python = _run_against_python(slots, extra=ANGULAR_OBS_SIZE + 5)
    assert compiled.width == 6
    rot = [i for i, s in enumerate(slots) if s[0] == "aci_rot"]
    assert np.isnan(np.delete(compiled.alpha_rot, rot)).all()
    assert len({round(float(a), 3) for a in compiled.alpha_rot[rot]}) > 1  # the index moved
    assert all(abs(python[i].yaw_d) > 0.05 for i in rot)  # the tare turned


def test_from_policies_builds_the_slots_make_policy_means():
    control = ControlConfig(admittance=AdmittanceConfig(mass=3.0, damping=40.0),
                            aci=ACIConfig(window=0.3), rotation=RotationConfig(lever=0.6))
    names = ("aci", "aci_robust", "aci_rot", "admittance")
    python = [make_policy(name, DT, control) for name in names]
    compiled = BuiltinPolicies.from_policies(python)
    assert compiled.names == names and compiled.width == 6 and compiled.dt == DT
    obs = np.stack([_observations(300, seed, ANGULAR_OBS_SIZE) for seed in range(4)], axis=1)
    for k in range(obs.shape[0]):
        u = compiled.act(obs[k])
        for i, p in enumerate(python):
            a = p.act(obs[k, i])
            np.testing.assert_allclose(u[i, :a.shape[0]], a, rtol=0, atol=1e-12, err_msg=f"{names[i]} {k}")
    with pytest.raises(ConfigError, match="periods differ"):
        BuiltinPolicies.from_policies([make_policy("aci", DT), make_policy("aci", 2 * DT)])
    with pytest.raises(ConfigError, match="no compiled kernel for a object"):
        BuiltinPolicies.from_policies([object()])


def test_masked_slots_neither_update_nor_write():
    compiled = BuiltinPolicies(DT, [VARIANTS["paper"]] * 2)
    obs = _observations(3, 0)[:2]
    out = np.full((2, 3), 7.0)
    compiled.act(obs, mask=np.array([True, False]), out=out)
    assert (out[1] == 7.0).all() and (compiled.v_adm[1] == 0).all() and (out[0] != 7.0).all()


def test_bad_inputs_are_refused():
    with pytest.raises(UnknownNameError, match="no compiled policy 'aci_learned'; valid: admittance, aci"):
        BuiltinPolicies(DT, [("aci_learned", None, None)])
    with pytest.raises(ConfigError, match="'aci_robust' slot must be a RobustACIConfig"):
        BuiltinPolicies(DT, [("aci_robust", None, ACIConfig())])
    with pytest.raises(ConfigError, match="for 'aci_rot' slots only"):
        BuiltinPolicies(DT, [("aci", None, None, RotationConfig())])
    with pytest.raises(ConfigError, match="at least one slot"):
        BuiltinPolicies(DT, [])
    compiled = BuiltinPolicies(DT, [VARIANTS["paper"]])
    obs = np.zeros((1, OBS_SIZE))
    obs[0, 0] = np.nan
    with pytest.raises(ControllerInputError, match="slot 0: force not finite"):
        compiled.act(obs)
    with pytest.raises(ValueError, match=r"obs must be \(n_slots, obs_dim\)"):
        compiled.act(np.zeros((2, OBS_SIZE)))


@pytest.mark.parametrize("field, index, match", [
    ("f_ee_world", 1, "force not finite"),
    ("v_h_world", 2, "v_h not finite"),
    ("v_h_age", 0, "v_h_age must be >= 0"),
    ("tau_ee_world", 2, "tau_z or omega_h not finite"),
    ("omega_h_z", 0, "tau_z or omega_h not finite"),
    ("r_ee_human", 0, "r_ee_human not finite"),
    ("f_tare_world", 1, "force not finite"),  # through the re-tare
])
def test_a_bad_row_is_refused_as_python_refuses_it_and_changes_nothing(field, index, match):
    slots = [VARIANTS["paper"], ROBUST_VARIANTS["robust_default"], ROTATION_VARIANTS["rot_default"]]
    compiled = BuiltinPolicies(DT, slots)
    obs = np.stack([_observations(60, seed, ANGULAR_OBS_SIZE) for seed in range(3)], axis=1)
    for k in range(50):
        compiled.act(obs[k])
    before = (compiled.alpha, compiled.v_adm, compiled.alpha_rot)
    bad = obs[50].copy()
    slices = {**OBS_SLICES, **ANGULAR_OBS_SLICES}
    bad[2, slices[field].start + index] = -1.0 if field == "v_h_age" else np.nan
    python = ACIRotationPolicy(DT)
    with pytest.raises(ControllerInputError):
        python.act(bad[2])
    with pytest.raises(ControllerInputError, match=f"slot 2: {match}"):
        compiled.act(bad)
    # Every row was checked before any slot moved: the good rows did not update either.
    for a, b in zip(before, (compiled.alpha, compiled.v_adm, compiled.alpha_rot), strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_rows_a_law_does_not_read_may_be_anything():
    # AdmittancePolicy reads only the force; aci_rot without its lever term ignores r_ee_human,
    # and without turn_tare the tare: no refusal there, as in Python.
    slots = [VARIANTS["admittance"], ROTATION_VARIANTS["rot_no_lever_no_tare_turn"]]
    compiled = BuiltinPolicies(DT, slots)
    obs = np.stack([_observations(2, seed, ANGULAR_OBS_SIZE)[1] for seed in range(2)])
    obs[0, OBS_SLICES["v_h_world"]] = np.nan
    obs[0, OBS_SLICES["v_h_age"]] = -1.0
    obs[1, ANGULAR_OBS_SLICES["r_ee_human"]] = np.nan
    obs[1, ANGULAR_OBS_SLICES["f_tare_world"]] = np.inf
    u = compiled.act(obs)
    python = [_python_policy(*s) for s in slots]
    np.testing.assert_allclose(u[0, :3], python[0].act(obs[0]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(u[1], python[1].act(obs[1]), rtol=0, atol=1e-12)


def test_an_aci_rot_batch_needs_the_angular_fields():
    compiled = BuiltinPolicies(DT, [ROTATION_VARIANTS["rot_default"]])
    with pytest.raises(ControllerInputError, match="aci_rot needs the angular observation fields"):
        compiled.act(np.zeros((1, OBS_SIZE)))
    with pytest.raises(ValueError, match=r"out must be a writeable \(n_slots, 6\) array"):
        compiled.act(np.zeros((1, OBS_SIZE + ANGULAR_OBS_SIZE)), out=np.zeros((1, 3)))
