"""auvsym: the RISE + NN controller of Fischer, Bhasin and Dixon for 6-DOF AUVs.

The public entry points: :func:`load_vehicle`, :mod:`auvsym.kinematics`, :func:`load_config`,
:func:`build_problem`; the gain check in :mod:`auvsym.verify`, the simulation in
:mod:`auvsym.sim`.
"""

__version__ = "0.1.0"

from . import kinematics  # noqa: E402
from .config import load as load_config  # noqa: E402
from .errors import (  # noqa: E402
    AuvsymError,
    CodegenError,
    ConfigError,
    IntegrationError,
    ModelError,
    SingularityError,
)
from .vehicles import load_vehicle  # noqa: E402


def build_problem(config_or_path):
    """A :class:`~auvsym.problem.Problem` from a Config, a mapping or a YAML path."""
    from .problem import build_problem as _build

    return _build(config_or_path)


__all__ = [
    "__version__",
    "kinematics",
    "load_vehicle",
    "load_config",
    "build_problem",
    "AuvsymError",
    "ConfigError",
    "ModelError",
    "SingularityError",
    "IntegrationError",
    "CodegenError",
]
