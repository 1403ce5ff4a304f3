"""The plan of one C export, computed once (:class:`ExportPlan`, :func:`plan`): the C
signature of the controller's step (its layouts mapped onto the API structs and the generated
functions' arguments), the input, output and vector-record layouts, the thrust allocation
fields, the kernel choice, the scalar type, the rate and the names.

Every size, offset and argument index of the C side comes from layout objects
(:mod:`auvsym.layout`), never from literals.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from auvsym.control import STEP_OUTPUTS, Controller
from auvsym.control.rise_nn import GAINS, RiseNN
from auvsym.errors import CodegenError, ConfigError
from auvsym.layout import DOF_NAMES, PLANT_STATE, VELOCITY_NAMES, Field, Layout
from auvsym.model import actuation as act

if TYPE_CHECKING:
    from auvsym.problem import Problem

__all__ = ["REAL_TYPES", "CFLAGS", "N_DOF", "JET_FIELDS", "INPUT", "OUTPUT", "NEXT_STATE",
           "VECTORS", "VECTOR_LAYOUT", "SIZE_MACROS", "PREFIX_RE", "KERNELS", "HEAD_EXTRA",
           "CArg", "CSignature", "ExportPlan", "plan", "allocation_layout", "output_layout",
           "vectors_layout", "thruster_set", "allocation_outputs", "check_real", "c_signature",
           "rise_nn_controller", "loops_apply", "choose_kernel"]

#: Supported scalar types and the replay tolerance each must meet (issue 5).
REAL_TYPES = {"double": 1e-12, "float": 1e-4}
#: Flags the folder's Makefile compiles with.
CFLAGS = "-std=c99 -O2 -Wall -Wextra -Werror -pedantic"
#: Entries of eta, nu, tau, e1, e2 and of each gain.
N_DOF = len(DOF_NAMES)


#: The desired-jet columns the C input carries (columns 0..3 of the controller's jet); the
#: controller's remaining jet columns must not be read by its step (checked by c_functions).
JET_FIELDS = (
    ("eta_d", "desired eta"),
    ("eta_d_dot", "d/dt eta_d"),
    ("eta_d_ddot", "d^2/dt^2 eta_d"),
    ("eta_d_dddot", "d^3/dt^3 eta_d"),
)
_MEASUREMENT_NOTES = {
    "eta": f"[{' '.join(DOF_NAMES)}], earth frame [m, rad]",
    "nu": f"[{' '.join(VELOCITY_NAMES)}], body frame [m/s, rad/s]",
}
#: The C ``<prefix>_input`` struct: the measured plant state, then the desired jet columns.
INPUT = Layout("c.input", [
    *((f.name, f.shape, _MEASUREMENT_NOTES.get(f.name, f.description)) for f in PLANT_STATE),
    *((name, N_DOF, note) for name, note in JET_FIELDS),
])
#: The C ``<prefix>_output`` struct: the step's outputs other than the next state, in order.
OUTPUT = Layout("c.output", [
    ("tau", N_DOF, "body-frame force/moment to apply [N, N m]"),
    ("e1", N_DOF, "eta_d - eta (5)"),
    ("e2", N_DOF, "nu_d - nu (8)"),
])
#: Name of the step output that is the next controller state (the rest are :data:`OUTPUT`).
NEXT_STATE = "x_c_next"
#: Per-sample record of the vector file: the inputs, then the reference outputs.
VECTORS = Layout.compose("vectors.record", {"input": INPUT, "output": OUTPUT})
#: Field names of one record, in order (``TestVectors.field`` takes these).
VECTOR_LAYOUT = tuple(f.short_name for f in VECTORS)
#: C size-macro stem (``<PREFIX>_N_<stem>``) of an output field whose size is neither
#: ``N_DOF`` nor 1; a field not listed here uses its upper-cased name.
SIZE_MACROS = {"u": "THRUSTERS"}


PREFIX_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,30}$")


#: Step kernels of the export: ``loops`` (the NN and the weight updates as plain C loops over a
#: CasADi-generated head, isotropic adaptation gains only) and ``casadi`` (the whole step as
#: CasADi straight-line code); ``auto`` picks ``loops`` where it applies.
KERNELS = ("auto", "loops", "casadi")
#: Head inputs beyond the step's arguments: the NN output and the RISE integral term.
HEAD_EXTRA = ("f_d_hat", "v")


def allocation_layout(problem: Problem, allocation: bool = True) -> Layout | None:
    """The thrust fields of the C output struct, or None (no thrusters, or ``allocation``
    off): ``u`` (one command per thruster, N) and ``scale`` (the factor s, see
    :func:`allocation_outputs`)."""
    thrusters = act.thrusters_of(problem.vehicle)
    if not allocation or thrusters is None:
        return None
    return Layout("c.allocation", [
        ("u", thrusters.n, "thrust commands [N], within [u_min, u_max]"),
        ("scale", 1, "s in (0, 1] keeping s u_pinv in the limits"),
    ])


def output_layout(allocation: Layout | None = None) -> Layout:
    """The C ``<prefix>_output`` struct: :data:`OUTPUT`, then the fields of ``allocation``."""
    if allocation is None:
        return OUTPUT
    return Layout("c.output", [(f.name, f.shape, f.description)
                               for lay in (OUTPUT, allocation) for f in lay])


def vectors_layout(output: Layout = OUTPUT) -> Layout:
    """Per-sample record of the vector file for the C output struct ``output``."""
    if output is OUTPUT:
        return VECTORS
    return Layout.compose("vectors.record", {"input": INPUT, "output": output})


def thruster_set(problem: Problem) -> act.ThrusterSet:
    """The thrusters the plant allocates to (those of ``problem.vehicle``)."""
    thrusters = problem.plant.thrusters
    if thrusters is None:
        raise CodegenError("codegen: the vehicle has no thrusters to allocate to")
    return thrusters


def allocation_outputs(problem: Problem, tau) -> dict[str, Any]:
    """``{"u": ..., "scale": ...}`` of a commanded wrench ``tau`` (SX), by the plant's rule.

    ``u`` is the thrust command the simulated plant applies (:meth:`Plant.thrust
    <auvsym.plant.Plant.thrust>`, second result: the pseudo-inverse ``u_pinv``, then scaled by
    s (``simulation.allocation: scaled``) or clipped (``clip``) into the limits, then
    saturated). ``scale`` is s, the largest factor in (0, 1] with ``s u_pinv`` within the
    limits (:func:`~auvsym.model.actuation.scale_expr`): the factor the scaled rule applies;
    with ``clip`` it is not applied, and s < 1 marks a sample where a thruster was clipped.
    """
    thrusters = thruster_set(problem)
    u_pinv, u = problem.plant.thrust(tau)
    _, s = act.scale_expr(u_pinv, thrusters.u_min, thrusters.u_max)
    return {"u": u, "scale": s}


def check_real(real: str, error: type[Exception] = CodegenError) -> None:
    if real not in REAL_TYPES:
        raise error(f"codegen: unknown `real` {real!r}; expected one of {', '.join(REAL_TYPES)}")


# ----------------------------------------------------------------------------- C signature
@dataclass(frozen=True)
class CArg:
    """One argument (or result) of a generated function and where the C API keeps it.

    ``struct`` is ``"input"``, ``"params"`` (the gains), ``"state"`` (x_c), ``"captured"`` (a
    value ``<prefix>_init`` captures into the state struct), ``"output"`` or ``"next"`` (the
    next state buffer).
    """

    name: str
    size: int
    struct: str


@dataclass(frozen=True)
class CSignature:
    """How a controller's layouts map onto the C API.

    The C step takes, in order: the fields of :data:`INPUT` (the measurement and the jet
    columns), the controller state ``x_c`` (:attr:`state`, the controller's ``state_layout``),
    the parameters that ``<prefix>_init`` captures from the first measurement (:attr:`captured`:
    every field of the controller's ``param_layout`` that is not a gain; a field ``<y>_0``
    captures the step output ``<y>``), then the gains (:attr:`gains`: the fields of
    ``param_layout`` that are in :data:`~auvsym.control.rise_nn.GAINS`), each by name. It
    returns the controller's step outputs, then the fields of :attr:`allocation` (the thrust
    allocation of tau, :func:`allocation_layout`) when there is one.
    """

    state: Layout
    params: Layout
    captured: Layout
    gains: Layout
    step_args: tuple[CArg, ...]
    step_res: tuple[CArg, ...]
    allocation: Layout | None = None

    @property
    def output(self) -> Layout:
        """The C output struct: :data:`OUTPUT`, then the :attr:`allocation` fields if any."""
        return output_layout(self.allocation)

    @property
    def c_params(self) -> Layout:
        """The step's parameters in C argument order: captured values, then gains."""
        return Layout("c.params", [(f.name, f.shape, f.description)
                                   for lay in (self.captured, self.gains) for f in lay])

    def captured_output(self, f: Field) -> str:
        """The step output a captured field ``<y>_0`` takes its value from (``<y>``)."""
        return f.name[:-2]


def _sublayout(name: str, fields: Sequence[Field]) -> Layout:
    return Layout(name, [(f.name, f.shape, f.description) for f in fields])


def c_signature(controller: Controller, allocation: Layout | None = None) -> CSignature:
    """The C-side signature of ``controller``'s step, from its layouts (see :class:`CSignature`);
    ``allocation``: the thrust fields of the output (:func:`allocation_layout`), if any."""
    params = controller.param_layout
    gains = _sublayout("c.gains", [f for f in params if f.name in GAINS])
    captured = _sublayout("c.captured", [f for f in params if f.name not in GAINS])
    if any(f.size != N_DOF for f in gains):
        raise CodegenError(f"codegen: the C params struct holds {N_DOF}-vectors; the gains of "
                           f"`{controller.name}` are {gains}")
    for f in captured:
        if not f.name.endswith("_0") or f.name[:-2] not in OUTPUT:
            raise CodegenError(f"codegen: parameter `{f.name}` of `{controller.name}` is neither "
                               f"a gain nor the initial value `<y>_0` of a step output")
    args = [CArg(f.name, f.size, "input") for f in INPUT]
    args.append(CArg("x_c", controller.state_layout.size, "state"))
    args += [CArg(f.name, f.size, "captured") for f in captured]
    args += [CArg(f.name, f.size, "params") for f in gains]
    res = [CArg(n, controller.state_layout.size, "next") if n == NEXT_STATE
           else CArg(n, OUTPUT[n].size, "output") for n in STEP_OUTPUTS]
    if {a.name for a in res if a.struct == "output"} != set(OUTPUT.names):
        raise CodegenError(f"codegen: step outputs {STEP_OUTPUTS} do not match the C output "
                           f"struct ({', '.join(OUTPUT.names)}) and `{NEXT_STATE}`")
    if allocation is not None:
        clash = set(allocation.names) & (set(STEP_OUTPUTS) | set(OUTPUT.names))
        if clash:
            raise CodegenError(f"codegen: allocation fields {sorted(clash)} clash with the "
                               "step outputs")
        res += [CArg(f.name, f.size, "output") for f in allocation]
    return CSignature(state=controller.state_layout, params=params, captured=captured,
                      gains=gains, step_args=tuple(args), step_res=tuple(res),
                      allocation=allocation)


def rise_nn_controller(problem: Problem) -> RiseNN:
    """The problem's controller; the C export (N2, W_B, V_B, e2(0)) is written for ``rise_nn``."""
    ctrl = problem.controller
    if not isinstance(ctrl, RiseNN):
        raise ConfigError(f"codegen: the C export is written for the `rise_nn` controller; "
                          f"controller.type is `{ctrl.name}`")
    return ctrl


def loops_apply(controller: Controller) -> bool:
    """Whether the ``loops`` kernel can run ``controller``'s step: ``rise_nn`` with isotropic
    Gamma1, Gamma2 (the projected-Euler rule, whose update needs no continuous projection)."""
    return isinstance(controller, RiseNN) and controller.isotropic_gains


def choose_kernel(problem: Problem, kernel: str) -> str:
    if kernel not in KERNELS:
        raise ConfigError(f"codegen: unknown `kernel` {kernel!r}; expected one of "
                          f"{', '.join(KERNELS)}")
    ok = loops_apply(problem.controller)
    if kernel == "loops" and not ok:
        raise ConfigError("codegen: the `loops` kernel needs isotropic adaptation gains "
                          "(Gamma1, Gamma2 multiples of I); use kernel `casadi`")
    return "loops" if kernel == "auto" and ok else ("casadi" if kernel == "auto" else kernel)


@dataclass(frozen=True)
class ExportPlan:
    """Everything an export decides before it generates anything, computed once by
    :func:`plan` and passed to every stage (the CasADi functions, the C source, the vectors,
    the templates, the folder).

    Attributes
    ----------
    problem : Problem
    controller : RiseNN
    signature : CSignature
        The step's C signature, with the allocation fields when there are any.
    real : {"double", "float"}
    rate : float
        Controller rate [Hz]; ``dt`` = 1 / rate.
    prefix : str
        C identifier prefix; ``gen`` the generated translation unit's base name.
    kernel : {"loops", "casadi"}
        The resolved kernel (:data:`KERNELS`).
    allocation : bool
        Whether the step allocates tau to the thrusters (a vehicle with thrusters only).
    """

    problem: Any
    controller: RiseNN
    signature: CSignature
    real: str
    rate: float
    prefix: str
    kernel: str
    allocation: bool

    @property
    def dt(self) -> float:
        return 1.0 / self.rate

    @property
    def gen(self) -> str:
        return f"{self.prefix}_gen"

    @property
    def output(self) -> Layout:
        """The C output struct (:attr:`CSignature.output`)."""
        return self.signature.output

    @property
    def record(self) -> Layout:
        """One record of the vector file (:func:`vectors_layout` of the output struct)."""
        return vectors_layout(self.signature.output)


def plan(problem: Problem, *, real: str = "double", rate: float | None = None,
         prefix: str = "auvsym_ctrl", allocation: bool = True, kernel: str = "auto",
         error: type[Exception] = ConfigError) -> ExportPlan:
    """The :class:`ExportPlan` of ``problem``'s controller (the checks of every argument
    first: a ConfigError, or ``error``, naming it)."""
    check_real(real, error)
    if not PREFIX_RE.match(prefix):
        raise ConfigError(f"codegen: `prefix` must be a C identifier of at most 31 characters; "
                          f"received {prefix!r}")
    rate = float(problem.simulation.rate if rate is None else rate)
    if not rate > 0 or not math.isfinite(rate):
        raise ConfigError(f"codegen: `rate` must be a positive number of Hz; received {rate}")
    ctrl = rise_nn_controller(problem)
    sig = c_signature(ctrl, allocation_layout(problem, allocation))
    return ExportPlan(problem, ctrl, sig, real, rate, prefix, choose_kernel(problem, kernel),
                      sig.allocation is not None)
