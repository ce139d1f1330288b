"""The package's own exception types."""


class Pendulum3dError(Exception):
    """Base of every error this package raises on purpose."""


class ParameterError(Pendulum3dError, ValueError):
    """A parameter value is outside its allowed range; the message names it and the bound."""


class ConfigError(Pendulum3dError, ValueError):
    """A configuration file is missing, malformed or inconsistent."""


class BagError(Pendulum3dError, RuntimeError):
    """A recording cannot be written or read as asked."""


class Interrupted(Pendulum3dError):
    """Ctrl-C (or SIGTERM) came before anything ran; the command exits as interrupted (130)."""

    exit_code = 130


class BadMessage(Pendulum3dError, ValueError):
    """A message a node refuses; `reason` is the short name its report counts it under."""

    def __init__(self, reason: str, text: str):
        super().__init__(text)
        self.reason = reason


class NotABodyWarning(UserWarning):
    """The plant's inertia is no rigid body's (said once per inertia; the run goes on)."""
