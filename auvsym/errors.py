"""The exception hierarchy of auvsym.

Every error a user can provoke derives from :class:`AuvsymError`; the CLI turns it into one line
on stderr and an exit status. A traceback means a bug in auvsym.
"""

__all__ = [
    "AuvsymError",
    "ConfigError",
    "ModelError",
    "SingularityError",
    "IntegrationError",
    "CodegenError",
]


class AuvsymError(Exception):
    """Base class of all errors auvsym raises on purpose."""

    exit_code = 2


class ConfigError(AuvsymError, ValueError):
    """A configuration or input file is invalid. The message names the key path."""


class ModelError(AuvsymError):
    """A vehicle model is inconsistent (e.g. M not symmetric positive definite)."""


class SingularityError(AuvsymError):
    """The Euler-angle kinematics are evaluated too close to theta = +-90 deg."""


class IntegrationError(AuvsymError):
    """The integrator failed; carries the time reached and what to try."""

    exit_code = 3


class CodegenError(AuvsymError):
    """Generating, compiling or loading C code failed (e.g. no C compiler)."""
