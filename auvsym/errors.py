"""The exception hierarchy of auvsym.

Every error a user can provoke derives from :class:`AuvsymError`; the CLI turns it into one line
on stderr and the class's ``exit_code``. A traceback means a bug in auvsym.

Exit codes of the ``auvsym`` command (the table is ``auvsym.cli.common.EXIT_CODES``): 0 ok or
the conditions hold, 1 a condition of Theorem 2 fails (check-gains only), 2 usage or
configuration error, 3 integrator failure, 4 compiler / code generation failure, 5 a prediction
of the theorem failed along a run (a contradiction), 6 a run did not track and no certificate
covers it, 70 internal error (a bug; the traceback goes to a file).
"""

__all__ = [
    "AuvsymError",
    "ConfigError",
    "ModelError",
    "SingularityError",
    "IntegrationError",
    "CodegenError",
    "PredictionError",
    "TrackingError",
    "UsageError",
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

    exit_code = 4


class PredictionError(AuvsymError):
    """The simulation ran to its end but a prediction of Theorem 2 did not hold along it: a
    contradiction (a bug, or an unsound certificate)."""

    exit_code = 5


class TrackingError(AuvsymError):
    """A run did not track (it diverged, left the operating region, or its final error is
    above the threshold) and no certificate predicted otherwise: check-gains fails or is not
    certain, there are no check-gains results, or the run is outside the certificate (the
    sampled controller, an ocean current, a saturated thruster). Not a contradiction."""

    exit_code = 6


class UsageError(AuvsymError, ValueError):
    """A command-line argument cannot be used, e.g. an output path where a directory is in the
    way of a file, or a folder that cannot be written. The message names the argument."""
