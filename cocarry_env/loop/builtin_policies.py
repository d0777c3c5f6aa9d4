"""The model-free policies in compiled code, over many robots at once: ``BuiltinPolicies``.

One slot per robot (of one env copy), of any of the named model-free policies of
:mod:`controllers.policies`:

* ``"admittance"`` (:class:`~controllers.policies.AdmittancePolicy`: Eq. 1);
* ``"aci"`` (:class:`~controllers.policies.ACIPolicy`: Eq. 1, then Eq. 2 and 3);
* ``"aci_robust"`` (:class:`~controllers.policies.RobustACIPolicy`: Eq. 1, then the robust index
  of :mod:`controllers.aci_robust`);
* ``"aci_rot"`` (:class:`~controllers.policies.ACIRotationPolicy`: the ACI and its angular
  extension, :mod:`controllers.aci_rotation`; reads the angular observation fields of
  ``action_mode="twist_angular"``).

:meth:`BuiltinPolicies.act` maps a stack of observations (n_slots, obs_dim) to their actions in
one call, for the slots asked: no Python per robot. Output width: one per ``BuiltinPolicies``,
:attr:`BuiltinPolicies.width`, 3 (``v_d`` [m/s]) unless a slot is ``aci_rot``, then 6 (``[v_d,
omega_d]`` [m/s, rad/s]) for every slot, the twist slots' ``omega_d`` being 0. One width,
because the output is the action array of one env (or batch) as it is stepped: an env with
``action_mode="twist_angular"`` takes 6 entries from every robot (a twist policy's ``[v_d, 0,
0, 0]``), one in ``"twist"`` 3; two widths in one call would need two output arrays and a
copy to merge them.

The Python policies stay the reference: the constants come from them (the filters'
per-axis coefficients, the windows' sample counts), the C++
(``cocarry_env/loop/builtin_policies.hpp``) repeats their updates in the same order, and
``tests/test_builtin_policies.py`` checks the two to 1e-12. :meth:`BuiltinPolicies.from_policies`
builds the slots that copy given Python policies (those :func:`controllers.policies.make_policy`
returns), so a name means the same law in both.

Refused inputs: an observation the Python policy refuses (a non-finite force, ``v_h``, and for
``aci_rot`` ``tau_z``, ``omega_h``, ``r_ee_human`` with the lever term, or the tare with
``turn_tare``; a negative or NaN ``v_h_age``; an ``aci_rot`` row without the angular fields)
raises ControllerInputError naming the slot. Every flagged row is checked before any slot
updates, so a refused call changes no state (the Python ``aci_rot`` has by then updated its
translational part). The env's observations are finite. Learned policies are not built-ins
(use the Python ones).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from cocarry_env.errors import ConfigError, ControllerInputError, UnknownNameError
from cocarry_env.loop.compiled import IMPORT_ERROR, available
from controllers.aci import ACIConfig, ReferenceGenerator
from controllers.aci_robust import RobustACIConfig, RobustReferenceGenerator
from controllers.aci_rotation import RotationConfig
from controllers.admittance import AdmittanceConfig, AdmittanceFilter, check_dt
from controllers.observation import ANGULAR_OBS_SIZE, ANGULAR_OBS_SLICES, OBS_SIZE, OBS_SLICES
from controllers.policies import (
    OMEGA_D_LIMIT,
    ACIPolicy,
    ACIRotationPolicy,
    AdmittancePolicy,
    RobustACIPolicy,
)

if available():
    from cocarry_env.loop import _fast_loop

__all__ = ["BUILTIN_POLICY_NAMES", "BuiltinPolicies"]

BUILTIN_POLICY_NAMES: tuple[str, ...] = ("admittance", "aci", "aci_robust", "aci_rot")
"""The policy names with a compiled kernel; the position is the C++ ``PolicyKind``."""

# The Python class of each kernel: from_policies takes exactly these (a subclass may change
# the law).
_POLICY_CLASSES: dict[type, str] = {AdmittancePolicy: "admittance", ACIPolicy: "aci",
                                    RobustACIPolicy: "aci_robust", ACIRotationPolicy: "aci_rot"}

Slot = (tuple[str, AdmittanceConfig | None, Any]
        | tuple[str, AdmittanceConfig | None, Any, RotationConfig | None])


def _filter_and_index(dt: float, admittance: AdmittanceConfig | None,
                      aci: ACIConfig | RobustACIConfig | None) -> list:
    """The C++ arguments of one filter and its index, derived by the Python classes
    themselves (one derivation): a, b, deadband, n_window and the index's fields."""
    filt = AdmittanceFilter(admittance)
    filt._coefficients(dt)
    if isinstance(aci, RobustACIConfig):
        n_window, hold = RobustReferenceGenerator(aci, dt=dt).n_samples, False
    else:
        aci = ACIConfig() if aci is None else aci
        n_window, hold = ReferenceGenerator(aci, dt=dt).n_samples, aci.rest_behaviour == "hold"
    return [list(filt._a_f), list(filt._b_f), list(filt.config.deadband), n_window, aci.eps, hold,
            aci.rest_distance, -1.0 if aci.alpha_rate_limit is None else aci.alpha_rate_limit,
            aci.alpha_init, -1.0 if aci.vh_timeout is None else aci.vh_timeout, aci.vh_fade]


class BuiltinPolicies:
    """Compiled model-free policies, one slot each (module docstring).

    Args:
        dt: policy period [s] (1 / policy_hz).
        slots: one ``(name, admittance, aci)`` or ``(name, admittance, aci, rotation)`` per
            slot: ``name`` one of :data:`BUILTIN_POLICY_NAMES`, the Eq. 1 parameters, the
            index's (an ACIConfig; for ``"aci_robust"`` a RobustACIConfig) and, for
            ``"aci_rot"``, the angular extension's (RotationConfig); None: the defaults
            (the paper's; RobustACIConfig's for ``"aci_robust"``), as ``make_policy``'s.

    Raises:
        ConfigError: the compiled loop is not built, no slot, or a config of the wrong type.
        UnknownNameError: a policy name it has no kernel for.
    """

    def __init__(self, dt: float, slots: Sequence[Slot]) -> None:
        if not available():
            raise ConfigError(f"the compiled policies are not built ({IMPORT_ERROR})")
        self.dt = check_dt(dt)
        if not slots:
            raise ConfigError("BuiltinPolicies needs at least one slot")
        angular = ANGULAR_OBS_SLICES
        self._c = _fast_loop.BuiltinPolicies(
            self.dt, OBS_SLICES["f_ee_world"].start, OBS_SLICES["v_h_world"].start,
            OBS_SLICES["v_h_age"].start, angular["tau_ee_world"].start + 2, angular["omega_h_z"].start,
            angular["r_ee_human"].start, angular["f_tare_world"].start)
        names = []
        for slot in slots:
            name, admittance, aci = slot[:3]
            rotation = slot[3] if len(slot) > 3 else None
            names.append(name)
            self._add(name, admittance, aci, rotation)
        self.names: tuple[str, ...] = tuple(names)
        self.n_slots = len(self.names)
        self.width: int = self._c.width
        """Entries per action: 3, or 6 when a slot is ``aci_rot`` (module docstring)."""
        self._all = np.ones(self.n_slots, dtype=bool)

    def _add(self, name: str, admittance: AdmittanceConfig | None, aci: Any,
             rotation: RotationConfig | None) -> None:
        if name not in BUILTIN_POLICY_NAMES:
            raise UnknownNameError(f"no compiled policy {name!r}; valid: {', '.join(BUILTIN_POLICY_NAMES)}")
        want = RobustACIConfig if name == "aci_robust" else ACIConfig
        if aci is not None and not isinstance(aci, want):
            raise ConfigError(f"the index config of a {name!r} slot must be a {want.__name__} or None, "
                              f"got {type(aci).__name__}")
        if rotation is not None and (name != "aci_rot" or not isinstance(rotation, RotationConfig)):
            raise ConfigError(f"a rotation config is for 'aci_rot' slots only and must be a "
                              f"RotationConfig, got {type(rotation).__name__} for {name!r}")
        if name == "aci_robust" and aci is None:
            aci = RobustACIConfig()
        robust = aci if isinstance(aci, RobustACIConfig) else RobustACIConfig()
        index = self._c.add(BUILTIN_POLICY_NAMES.index(name), *_filter_and_index(self.dt, admittance, aci),
                            robust.alpha_max, robust.gain, robust.compensate_feedforward)
        if name == "aci_rot":
            rot = RotationConfig() if rotation is None else rotation
            self._c.add_rotation(index, *_filter_and_index(self.dt, rot.admittance, rot.aci),
                                 rot.rigid_body, rot.turn_tare, OMEGA_D_LIMIT)

    @classmethod
    def from_policies(cls, policies: Sequence[Any]) -> BuiltinPolicies:
        """The compiled slots of Python policies (as :func:`controllers.policies.make_policy`
        builds them), one each, with their configs and period; their state is not copied
        (the slots start at rest).

        Raises:
            ConfigError: no policy, a policy of a class without a kernel (a subclass
                included: it may change the law), or periods that differ.
        """
        slots: list[Slot] = []
        for policy in policies:
            name = _POLICY_CLASSES.get(type(policy))
            if name is None:
                raise ConfigError(f"no compiled kernel for a {type(policy).__name__}; compiled: "
                                  f"{', '.join(c.__name__ for c in _POLICY_CLASSES)}")
            reference = getattr(policy, "reference", None)
            slots.append((name, policy.filter.config, None if reference is None else reference.config,
                          policy.angular.config if name == "aci_rot" else None))
        dts = {p.dt for p in policies}
        if len(dts) > 1:
            raise ConfigError(f"the policies' periods differ: {sorted(dts)} [s]")
        if not dts:
            raise ConfigError("BuiltinPolicies needs at least one slot")
        return cls(dts.pop(), slots)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Bring the slots flagged (default: all) to rest, as the policies' ``reset``."""
        self._c.reset(self._all if mask is None else np.ascontiguousarray(mask, dtype=bool))

    def act(self, obs: np.ndarray, mask: np.ndarray | None = None,
            out: np.ndarray | None = None) -> np.ndarray:
        """The actions of the slots flagged (default: all) from their observations.

        Args:
            obs: (n_slots, obs_dim) observations (the env's layout; with an ``aci_rot`` slot
                the angular fields after it).
            mask: (n_slots,) bool; the other slots neither update nor write.
            out: (n_slots, :attr:`width`) float64 to write into; a new zeroed array if None.

        Returns:
            ``out``: ``v_d`` [m/s], or with width 6 ``[v_d, omega_d]`` [m/s, rad/s].

        Raises:
            ControllerInputError: an observation the Python policy refuses (module docstring);
                no slot is updated.
        """
        obs = np.ascontiguousarray(obs, dtype=np.float64)
        if self.width == 6 and obs.ndim == 2 and obs.shape[1] < OBS_SIZE + ANGULAR_OBS_SIZE:
            raise ControllerInputError(
                f"aci_rot needs the angular observation fields (action_mode='twist_angular'): "
                f"at least {OBS_SIZE + ANGULAR_OBS_SIZE} entries, got {obs.shape[1]}")
        out = np.zeros((self.n_slots, self.width)) if out is None else out
        try:
            self._c.act(obs, self._all if mask is None else np.ascontiguousarray(mask, dtype=bool), out)
        except ValueError as exc:  # the C++ check of the inputs (std::invalid_argument)
            message = str(exc)
            if ": slot " in message:
                raise ControllerInputError(message) from None
            raise
        return out

    @property
    def alpha(self) -> np.ndarray:
        """Every slot's adaptive index of its latest step [-] (admittance slots: alpha_init)."""
        return self._c.alpha()

    @property
    def alpha_rot(self) -> np.ndarray:
        """Every ``aci_rot`` slot's angular index of its latest step [-]; NaN for the others."""
        return self._c.alpha_rot()

    @property
    def transmission(self) -> np.ndarray:
        """Every ``aci_robust`` slot's transmission estimate c_hat [-]; NaN below its gate and
        for the others."""
        return self._c.transmission()

    @property
    def v_adm(self) -> np.ndarray:
        """Every slot's latest admittance velocity [m/s], (n_slots, 3)."""
        return self._c.v_adm()
