"""The model-free policies in compiled code, over many robots at once: ``BuiltinPolicies``.

One slot per robot (of one env copy): ``"aci"`` (:class:`controllers.policies.ACIPolicy`:
Eq. 1, then Eq. 2 and 3) or ``"admittance"`` (:class:`controllers.policies.AdmittancePolicy`:
Eq. 1). :meth:`BuiltinPolicies.act` maps a stack of observations (n_slots, obs_dim) to their
``v_d`` (n_slots, 3) in one call, for the slots asked: no Python per robot. The Python
policies stay the reference: the constants come from them (the filter's per-axis
coefficients, the window's sample count), the C++ (``_fast_loop.cpp``'s ``BuiltinPolicies``)
repeats their update, and ``tests/test_builtin_policies.py`` checks the two to 1e-12.

What it does not take: the robust ACI (``aci_robust``) and learned policies (use the Python
ones). An observation with a non-finite force or ``v_h``, or a negative ``v_h_age``, raises
ControllerInputError, as the Python policies do (the env's observations are finite).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cocarry_env.errors import ConfigError, ControllerInputError, UnknownNameError
from cocarry_env.loop.compiled import IMPORT_ERROR, available
from controllers.aci import ACIConfig, ReferenceGenerator
from controllers.admittance import AdmittanceConfig, AdmittanceFilter, check_dt
from controllers.observation import OBS_SLICES

if available():
    from cocarry_env.loop import _fast_loop

__all__ = ["BUILTIN_POLICY_NAMES", "BuiltinPolicies"]

BUILTIN_POLICY_NAMES: tuple[str, ...] = ("aci", "admittance")


class BuiltinPolicies:
    """Compiled ACI and admittance policies, one slot each.

    Args:
        dt: policy period [s] (1 / policy_hz).
        slots: one ``(name, admittance, aci)`` per slot: ``name`` ``"aci"`` or
            ``"admittance"``, the Eq. 1 parameters and (``"aci"``) the Eq. 2, 3 ones (None:
            the paper's defaults).

    Raises:
        ConfigError: the compiled loop is not built, or no slot.
        UnknownNameError: a policy name it has no kernel for.
    """

    def __init__(self, dt: float,
                 slots: Sequence[tuple[str, AdmittanceConfig | None, ACIConfig | None]]) -> None:
        if not available():
            raise ConfigError(f"the compiled policies are not built ({IMPORT_ERROR})")
        self.dt = check_dt(dt)
        if not slots:
            raise ConfigError("BuiltinPolicies needs at least one slot")
        f, vh = OBS_SLICES["f_ee_world"].start, OBS_SLICES["v_h_world"].start
        self._c = _fast_loop.BuiltinPolicies(self.dt, f, vh, OBS_SLICES["v_h_age"].start)
        self.names: tuple[str, ...] = tuple(name for name, _, _ in slots)
        for name, admittance, aci in slots:
            if name not in BUILTIN_POLICY_NAMES:
                raise UnknownNameError(f"no compiled policy {name!r}; valid: "
                                       f"{', '.join(BUILTIN_POLICY_NAMES)}")
            # The constants from the Python classes themselves: one derivation.
            filt = AdmittanceFilter(admittance)
            filt._coefficients(self.dt)
            cfg = aci if aci is not None else ACIConfig()
            n_window = ReferenceGenerator(cfg, dt=self.dt).n_samples if name == "aci" else 1
            self._c.add(list(filt._a_f), list(filt._b_f), list(filt.config.deadband), name == "aci",
                        n_window, cfg.eps, cfg.rest_behaviour == "hold", cfg.rest_distance,
                        -1.0 if cfg.alpha_rate_limit is None else cfg.alpha_rate_limit, cfg.alpha_init,
                        -1.0 if cfg.vh_timeout is None else cfg.vh_timeout, cfg.vh_fade)
        self.n_slots = len(self.names)
        self._all = np.ones(self.n_slots, dtype=bool)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Bring the slots flagged (default: all) to rest, as the policies' ``reset``."""
        self._c.reset(self._all if mask is None else np.ascontiguousarray(mask, dtype=bool))

    def act(self, obs: np.ndarray, mask: np.ndarray | None = None,
            out: np.ndarray | None = None) -> np.ndarray:
        """``v_d`` [m/s] of the slots flagged (default: all) from their observations.

        Args:
            obs: (n_slots, obs_dim) observations (the env's layout).
            mask: (n_slots,) bool; the other slots neither update nor write.
            out: (n_slots, 3) float64 to write into; a new zeroed array if None.
        """
        obs = np.ascontiguousarray(obs, dtype=np.float64)
        out = np.zeros((self.n_slots, 3)) if out is None else out
        try:
            self._c.act(obs, self._all if mask is None else np.ascontiguousarray(mask, dtype=bool), out)
        except ValueError as exc:  # the C++ check of the inputs (std::invalid_argument)
            raise ControllerInputError(str(exc)) from None
        return out

    @property
    def alpha(self) -> np.ndarray:
        """Every slot's adaptive index of its latest step [-] (admittance slots: alpha_init)."""
        return self._c.alpha()

    @property
    def v_adm(self) -> np.ndarray:
        """Every slot's latest admittance velocity [m/s], (n_slots, 3)."""
        return self._c.v_adm()
