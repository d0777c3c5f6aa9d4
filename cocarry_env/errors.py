"""One exception family for everything a user can get wrong."""


class CocarryError(Exception):
    """Base class of every error cocarry raises on bad input or impossible configurations."""


class ConfigError(CocarryError, ValueError):
    """A configuration field has an invalid value; the message names the field and the allowed values."""


class UnknownNameError(CocarryError, KeyError):
    """An unknown robot type, object, scenario, agent or controller name."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else ""


class ActionError(CocarryError, ValueError):
    """An action has the wrong shape, is not finite, or names an agent that does not exist."""


class SimulationError(CocarryError, RuntimeError):
    """The physics diverged or reached a state the models cannot represent."""
