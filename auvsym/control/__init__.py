"""Controllers behind one protocol (:class:`Controller`) and one registry.

Built in: ``rise_nn`` (the RISE + NN law of Fischer, Bhasin and Dixon, (18)-(23)), ``pd``
(a PD law on the tracking errors, the smallest example of the seam), and the baselines of
``auvsym compare`` (docs/compare.md): ``rise`` (RISE without the network), ``pid`` (earth-frame
PID through J^T, clamped integral), ``computed_torque`` (PD plus nominal-model feedforward) and
``smc`` (sliding mode with a boundary layer on the nominal model). See docs/architecture.md,
"Adding a controller".
"""

from auvsym.control import (  # noqa: F401  (importing registers them)
    computed_torque,
    pd,
    pid,
    rise,
    rise_nn,
    smc,
)
from auvsym.control.base import (
    LAW_INPUTS,
    LAW_OUTPUTS,
    STEP_OUTPUTS,
    Controller,
    ControllerContext,
    controller_factory,
    controller_names,
    register_controller,
)
from auvsym.control.rise_nn import RiseNN

__all__ = ["Controller", "ControllerContext", "RiseNN", "register_controller", "controller_factory",
           "controller_names", "LAW_INPUTS", "LAW_OUTPUTS", "STEP_OUTPUTS"]
