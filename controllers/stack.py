"""The control stack of one robot, as one config: Eq. 1's admittance, the ACI's reference
generator (Eq. 2-3) and the whole-body controllers.

Every robot carries all four parts; each uses the whole-body controller its drive needs
(torque-driven robots such as MOCA the weighted impedance controller, position-driven ones such
as Kairos the CLIK). The env builds each robot's whole-body controller and its default ACI
policy from its :class:`ControlConfig`; :func:`controllers.policies.make_policy` builds named
policies from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from controllers.aci import ACIConfig
from controllers.aci_rotation import RotationConfig
from controllers.admittance import AdmittanceConfig
from controllers.errors import ConfigError
from controllers.wbc.avoidance import AvoidanceConfig
from controllers.wbc.clik_law import ClikConfig
from controllers.wbc.impedance import ImpedanceConfig

__all__ = ["ControlConfig", "PARTS"]


@dataclass(frozen=True, kw_only=True)
class ControlConfig:
    """One robot's control parameters (defaults: the paper's).

    Attributes:
        admittance: Eq. 1's filter (the ACI's and the admittance baseline's).
        aci: Eq. 2 and 3 (window, eps, rest behaviour ...).
        impedance: MOCA's weighted Cartesian impedance controller (torque-driven robots).
        clik: Kairos's weighted CLIK QP (position-driven robots).
        avoidance: base obstacle avoidance from the robot's own laser returns (velocity
            dampers, :mod:`controllers.wbc.avoidance`), in either whole-body controller; None
            (default): off, the paper's controllers. Needs ``EnvConfig.lidar``.
        rotation: the ACI's angular extension (:mod:`controllers.aci_rotation`), used by the
            ``aci_rot`` policy only (``action_mode="twist_angular"``).
    """

    admittance: AdmittanceConfig = field(default_factory=AdmittanceConfig)
    aci: ACIConfig = field(default_factory=ACIConfig)
    impedance: ImpedanceConfig = field(default_factory=ImpedanceConfig)
    clik: ClikConfig = field(default_factory=ClikConfig)
    avoidance: AvoidanceConfig | None = None
    rotation: RotationConfig = field(default_factory=RotationConfig)

    def __post_init__(self) -> None:
        for name, kind in PARTS.items():
            value = getattr(self, name)
            if value is None and name == "avoidance":  # off
                continue
            if not isinstance(value, kind):
                raise ConfigError(
                    f"ControlConfig.{name} must be a {kind.__name__}, got {type(value).__name__}")

    @classmethod
    def with_part(cls, part: object) -> ControlConfig:
        """The paper's stack with one part replaced (an AdmittanceConfig, ACIConfig, ...)."""
        for name, kind in PARTS.items():
            if isinstance(part, kind):
                return cls(**{name: part})
        raise ConfigError(f"a control config must be a ControlConfig or one of "
                          f"{', '.join(k.__name__ for k in PARTS.values())}, got {type(part).__name__}")


PARTS: dict[str, type] = {"admittance": AdmittanceConfig, "aci": ACIConfig, "impedance": ImpedanceConfig,
                          "clik": ClikConfig, "avoidance": AvoidanceConfig, "rotation": RotationConfig}
