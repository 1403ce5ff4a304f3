"""Standalone C export of the discrete-time controller (``auvsym codegen``).

The exported code is the controller's :meth:`~auvsym.control.Controller.step` at the
configured rate (for ``rise_nn``: explicit Euler for v, W_hat, V_hat, radial projection after
the step; the same Function the sampled-data simulation runs), generated with
``casadi_int = int``, plus a small API over it rendered from the Jinja2 templates in
``auvsym/export/templates/``. Kernel ``loops`` (:data:`KERNELS`, the default for isotropic
adaptation gains): the network, the weight updates and the projection as C loops
(``templates/kernel.c.in``) around the CasADi code of the rest (:func:`head_function`); kernel
``casadi``: the whole step as CasADi code. The folder is self-contained: C99, no CasADi
runtime, no malloc, every buffer owned by the caller and sized by macros in the header.

For a vehicle with thrusters (:func:`auvsym.model.actuation.thrusters_of`) the step also
allocates tau to thrust commands by the plant's own rule (:meth:`Plant.thrust
<auvsym.plant.Plant.thrust>`: the weighted pseudo-inverse, then ``simulation.allocation``,
direction-preserving scaling or a clip; the constant matrices baked into the generated code)
and the output struct gains ``u`` and ``scale`` (:func:`allocation_layout`); ``allocation=False``
(``--no-allocation``) or a vehicle without thrusters exports tau only.

Every size, offset and argument index of the C side comes from layout objects
(:mod:`auvsym.layout`), never from literals: :func:`c_signature` maps the controller's
``state_layout`` and ``param_layout`` and the jet columns onto the C structs and the generated
functions' arguments, and the templates loop over it.

Stages (each callable alone, docs/architecture.md "codegen in stages"):

* :func:`c_functions` -- the two CasADi Functions with the C-side signature (step, e2(0));
* :func:`generate_sources` -- their C text (float mode maps the math calls to ``sinf``, ...);
  :func:`loops_sources` -- the same for the ``loops`` kernel (head, e2(0), the rendered loops);
* :func:`record_vectors` -- test vectors from the Python closed loop
  (:meth:`ClosedLoop.sample_function <auvsym.closed_loop.ClosedLoop.sample_function>`);
* :func:`export` -- the folder (generated C, API C/H, ``main.c``, Makefile, vectors, README);
* :func:`build` -- ``make -C DIR TARGET`` with a plain error when there is no C compiler.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from functools import cache
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import casadi as ca
import jinja2
import numpy as np

from auvsym._casadi.compile_cache import find_compiler
from auvsym.control import STEP_OUTPUTS, Controller
from auvsym.control.rise_nn import GAINS, GainSymbols, RiseNN
from auvsym.errors import CodegenError, ConfigError
from auvsym.layout import DOF_NAMES, JET_ORDERS, PLANT_STATE, VELOCITY_NAMES, Field, Layout
from auvsym.model import actuation as act

if TYPE_CHECKING:
    from auvsym.problem import Problem

__all__ = [
    "REAL_TYPES",
    "CFLAGS",
    "INPUT",
    "OUTPUT",
    "VECTORS",
    "VECTOR_LAYOUT",
    "allocation_layout",
    "output_layout",
    "vectors_layout",
    "allocation_outputs",
    "CSignature",
    "EmbeddedExport",
    "TestVectors",
    "c_signature",
    "c_functions",
    "KERNELS",
    "loops_apply",
    "head_function",
    "operation_count",
    "generate_sources",
    "loops_sources",
    "record_vectors",
    "render",
    "export",
    "build",
]

#: Supported scalar types and the replay tolerance each must meet (issue 5).
REAL_TYPES = {"double": 1e-12, "float": 1e-4}
#: Flags the folder's Makefile compiles with.
CFLAGS = "-std=c99 -O2 -Wall -Wextra -Werror -pedantic"
#: Entries of eta, nu, tau, e1, e2 and of each gain.
N_DOF = len(DOF_NAMES)

#: The desired-jet columns the C input carries (columns 0..3 of the controller's jet); the
#: controller's remaining jet columns must not be read by its step (checked by c_functions).
_JET_FIELDS = (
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
    *((name, N_DOF, note) for name, note in _JET_FIELDS),
])
#: The C ``<prefix>_output`` struct: the step's outputs other than the next state, in order.
OUTPUT = Layout("c.output", [
    ("tau", N_DOF, "body-frame force/moment to apply [N, N m]"),
    ("e1", N_DOF, "eta_d - eta (5)"),
    ("e2", N_DOF, "nu_d - nu (8)"),
])
#: Name of the step output that is the next controller state (the rest are :data:`OUTPUT`).
_NEXT_STATE = "x_c_next"
#: Per-sample record of the vector file: the inputs, then the reference outputs.
VECTORS = Layout.compose("vectors.record", {"input": INPUT, "output": OUTPUT})
#: Field names of one record, in order (``TestVectors.field`` takes these).
VECTOR_LAYOUT = tuple(f.short_name for f in VECTORS)
#: C size-macro stem (``<PREFIX>_N_<stem>``) of an output field whose size is neither
#: ``N_DOF`` nor 1; a field not listed here uses its upper-cased name.
_SIZE_MACROS = {"u": "THRUSTERS"}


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


def _thrusters(problem: Problem) -> act.ThrusterSet:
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
    thrusters = _thrusters(problem)
    u_pinv, u = problem.plant.thrust(tau)
    _, s = act.scale_expr(u_pinv, thrusters.u_min, thrusters.u_max)
    return {"u": u, "scale": s}

_MAGIC = b"AUVSYMV1"
_FORMAT_VERSION = 1.0
#: libm functions CasADi may call; float mode renames each to its f-suffixed version.
_MATH_FUNCS = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
               "asinh", "acosh", "atanh", "exp", "log", "log10", "sqrt", "cbrt", "pow", "fabs",
               "fmin", "fmax", "floor", "ceil", "fmod", "erf", "copysign", "remainder", "hypot",
               "log1p", "expm1")
_PREFIX_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,30}$")
_TEMPLATES = Path(__file__).resolve().parent / "templates"
#: Template -> output file name (``{P}`` is the prefix).
_TEMPLATE_FILES = {"api.h.in": "{P}.h", "api.c.in": "{P}.c", "main.c.in": "main.c",
                   "Makefile.in": "Makefile"}


def _check_real(real: str, error: type[Exception] = CodegenError) -> None:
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
    res = [CArg(n, controller.state_layout.size, "next") if n == _NEXT_STATE
           else CArg(n, OUTPUT[n].size, "output") for n in STEP_OUTPUTS]
    if {a.name for a in res if a.struct == "output"} != set(OUTPUT.names):
        raise CodegenError(f"codegen: step outputs {STEP_OUTPUTS} do not match the C output "
                           f"struct ({', '.join(OUTPUT.names)}) and `{_NEXT_STATE}`")
    if allocation is not None:
        clash = set(allocation.names) & (set(STEP_OUTPUTS) | set(OUTPUT.names))
        if clash:
            raise CodegenError(f"codegen: allocation fields {sorted(clash)} clash with the "
                               "step outputs")
        res += [CArg(f.name, f.size, "output") for f in allocation]
    return CSignature(state=controller.state_layout, params=params, captured=captured,
                      gains=gains, step_args=tuple(args), step_res=tuple(res),
                      allocation=allocation)


def _rise_nn(problem: Problem) -> RiseNN:
    """The problem's controller; the C export (N2, W_B, V_B, e2(0)) is written for ``rise_nn``."""
    ctrl = problem.controller
    if not isinstance(ctrl, RiseNN):
        raise ConfigError(f"codegen: the C export is written for the `rise_nn` controller; "
                          f"controller.type is `{ctrl.name}`")
    return ctrl


# ----------------------------------------------------------------------------- CasADi side
def c_functions(problem: Problem, rate: float,
                allocation: bool = True) -> tuple[ca.Function, ca.Function]:
    """The step and e2(0) Functions with the C API's argument layout.

    ``step(eta, nu, eta_d, eta_d_dot, eta_d_ddot, eta_d_dddot, x_c, e2_0, k1, ks, alpha, beta)
    -> (tau, x_c_next, e1, e2)`` is ``problem.controller.step(1/rate)`` with the jet split into
    its columns (the step must not read the columns beyond :data:`INPUT`'s) and ``p_c`` split
    by the fields of the controller's ``param_layout`` (order: :func:`c_signature`). For a
    vehicle with thrusters (and ``allocation``) it also returns ``u, scale``
    (:func:`allocation_outputs` of tau: the plant's allocation rule).
    ``e2_0(eta, nu, eta_d, eta_d_dot, k1) -> e2_0`` is the e2 output of the same step, captured
    from the first measurement (19); its arguments are the step arguments e2 depends on.
    """
    if not rate > 0 or not np.isfinite(rate):
        raise ConfigError(f"codegen: `rate` must be a positive number of Hz; received {rate}")
    ctrl = _rise_nn(problem)
    sig = c_signature(ctrl, allocation_layout(problem, allocation))
    syms = {a.name: ca.SX.sym(a.name, a.size) for a in sig.step_args}
    measured = [syms[f.name] for f in PLANT_STATE]
    cols = [syms[f.name] for f in INPUT if f.name not in PLANT_STATE]
    rest = ca.SX.sym("jet_unused", N_DOF, JET_ORDERS - len(cols))
    jet = ca.horzcat(*cols, rest)
    p_c = ca.vertcat(*(syms[f.name] for f in sig.params))
    outs = dict(zip(STEP_OUTPUTS, ctrl.step(1.0 / rate)(*measured, jet, syms["x_c"], p_c),
                    strict=True))
    if ca.depends_on(ca.vertcat(*outs.values()), ca.vec(rest)):
        raise CodegenError(f"codegen: the step of `{ctrl.name}` reads jet columns beyond "
                           f"{', '.join(n for n, _ in _JET_FIELDS)}, which the C input lacks")
    if sig.allocation is not None:
        outs.update(allocation_outputs(problem, outs["tau"]))
    names_in = [a.name for a in sig.step_args]
    names_out = [a.name if a.struct != "next" else _NEXT_STATE for a in sig.step_res]
    f_step = ca.Function("step", [syms[n] for n in names_in], [outs[n] for n in names_out],
                         names_in, names_out)
    init_out = [outs[sig.captured_output(f)] for f in sig.captured]
    init_in = [a for a in sig.step_args if ca.depends_on(ca.vertcat(*init_out), syms[a.name])]
    bad = [a.name for a in init_in if a.struct not in ("input", "params")]
    if bad:
        raise CodegenError(f"codegen: the captured {', '.join(sig.captured.names)} depend on "
                           f"{', '.join(bad)}, which `<prefix>_init` does not have")
    f_init = ca.Function("e2_0", [syms[a.name] for a in init_in], init_out,
                         [a.name for a in init_in], list(sig.captured.names))
    return f_step, f_init


#: Step kernels of the export: ``loops`` (the NN and the weight updates as plain C loops over a
#: CasADi-generated head, isotropic adaptation gains only) and ``casadi`` (the whole step as
#: CasADi straight-line code); ``auto`` picks ``loops`` where it applies.
KERNELS = ("auto", "loops", "casadi")
#: Head inputs beyond the step's arguments: the NN output and the RISE integral term.
_HEAD_EXTRA = ("f_d_hat", "v")


def loops_apply(controller: Controller) -> bool:
    """Whether the ``loops`` kernel can run ``controller``'s step: ``rise_nn`` with isotropic
    Gamma1, Gamma2 (the projected-Euler rule, whose update needs no continuous projection)."""
    return isinstance(controller, RiseNN) and controller.isotropic_gains


def _kernel(problem: Problem, kernel: str) -> str:
    if kernel not in KERNELS:
        raise ConfigError(f"codegen: unknown `kernel` {kernel!r}; expected one of "
                          f"{', '.join(KERNELS)}")
    ok = loops_apply(problem.controller)
    if kernel == "loops" and not ok:
        raise ConfigError("codegen: the `loops` kernel needs isotropic adaptation gains "
                          "(Gamma1, Gamma2 multiples of I); use kernel `casadi`")
    return "loops" if kernel == "auto" and ok else ("casadi" if kernel == "auto" else kernel)


def head_function(problem: Problem, rate: float, allocation: bool = True) -> ca.Function:
    """The CasADi part of the ``loops`` kernel: everything of the step but the NN and the
    weight updates.

    ``head(eta, nu, eta_d, eta_d_dot, f_d_hat, v, e2_0, k1, ks, alpha, beta) -> (tau, e1, e2,
    v_next[, u, scale])`` with ``e1, e2`` of (5), (8), (9) (:meth:`RiseNN.tracking_errors`),
    ``tau = f_d_hat + mu`` (18), (19) and ``v_next = v + dt v_dot`` (20): the same expressions,
    in the same order, as :meth:`RiseNN.step`, given the NN output ``f_d_hat``; ``u, scale``
    the thrust allocation of tau (:func:`allocation_outputs`) when there is one.
    """
    ctrl = _rise_nn(problem)
    sig = c_signature(ctrl, allocation_layout(problem, allocation))
    dt = 1.0 / rate
    syms = {a.name: ca.SX.sym(a.name, a.size) for a in sig.step_args if a.struct != "state"}
    syms.update({n: ca.SX.sym(n, N_DOF) for n in _HEAD_EXTRA})
    g = GainSymbols.of(ca.vertcat(*(syms[n] for n in GAINS.names)))
    jet = ca.horzcat(syms["eta_d"], syms["eta_d_dot"], ca.DM.zeros(N_DOF, JET_ORDERS - 2))
    e1, e2 = ctrl.tracking_errors(syms["eta"], syms["nu"], jet, g.k1)
    outs = {"tau": syms["f_d_hat"] + ctrl.mu(e2, syms["e2_0"], syms["v"], g), "e1": e1,
            "e2": e2, "v_next": syms["v"] + dt * ctrl.v_dot(e2, g)}
    if sig.allocation is not None:
        outs.update(allocation_outputs(problem, outs["tau"]))
    names_in = ["eta", "nu", "eta_d", "eta_d_dot", *_HEAD_EXTRA, "e2_0", *GAINS.names]
    names_out = ["tau", "e1", "e2", "v_next", *(sig.allocation.names if sig.allocation else ())]
    return ca.Function("head", [syms[n] for n in names_in], [outs[n] for n in names_out],
                       names_in, names_out)


def operation_count(f: ca.Function) -> dict[str, int]:
    """Operations per call of an SX Function, by kind (inputs, outputs and constants excluded)."""
    skip = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER}
    names = {ca.OP_ADD: "add/sub", ca.OP_SUB: "add/sub", ca.OP_NEG: "add/sub",
             ca.OP_MUL: "mul", ca.OP_SQ: "mul", ca.OP_TWICE: "mul", ca.OP_DIV: "div",
             ca.OP_INV: "div", ca.OP_SIN: "libm", ca.OP_COS: "libm", ca.OP_TAN: "libm",
             ca.OP_TANH: "libm", ca.OP_EXP: "libm", ca.OP_SQRT: "libm", ca.OP_FMAX: "compare",
             ca.OP_FMIN: "compare", ca.OP_SIGN: "compare", ca.OP_LT: "compare",
             ca.OP_LE: "compare", ca.OP_EQ: "compare", ca.OP_NE: "compare",
             ca.OP_NOT: "compare", ca.OP_AND: "compare", ca.OP_OR: "compare",
             ca.OP_IF_ELSE_ZERO: "compare", ca.OP_FABS: "compare"}
    out: dict[str, int] = {}
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        if op in skip:
            continue
        key = names.get(op, "other")
        out[key] = out.get(key, 0) + 1
    out["total"] = sum(out.values())
    return out


def _float_math(text: str) -> str:
    """Rename libm calls to their float versions (``tanh(`` -> ``tanhf(``)."""
    pattern = re.compile(r"(?<![A-Za-z0-9_])(" + "|".join(_MATH_FUNCS) + r")\s*\(")
    return pattern.sub(lambda m: m.group(1) + "f(", text)


_FUNC_DEF_RE = re.compile(
    r"^((?:static |CASADI_SYMBOL_EXPORT )*[A-Za-z_][\w \*]*?\b\w+)\(([^()]*)\)\s*\{[ \t]*$",
    re.M)


def _silence_unused(text: str) -> str:
    """Add ``(void)param;`` to every generated function body (-Wextra: unused parameter)."""

    def fix(m):
        params = [q.strip() for q in m.group(2).split(",")]
        names = [re.findall(r"\w+", q)[-1] for q in params if q and q != "void"]
        if not names or m.group(1).split()[0] in ("if", "for", "while", "switch", "else"):
            return m.group(0)
        return m.group(0) + "\n  " + " ".join(f"(void){n};" for n in names)

    return _FUNC_DEF_RE.sub(fix, text)


def _header_sizes(header: str, fname: str) -> dict[str, int]:
    sizes = {}
    for key in ("SZ_ARG", "SZ_RES", "SZ_IW", "SZ_W"):
        m = re.search(rf"#define {re.escape(fname)}_{key} (\d+)", header)
        if not m:
            raise CodegenError(f"codegen: generated header lacks `{fname}_{key}`")
        sizes[key] = int(m.group(1))
    return sizes


def generate_sources(functions: Sequence[ca.Function], basename: str, real: str = "double",
                     avoid_stack: bool = False) -> dict[str, str]:
    """C source and header text of ``functions`` in one CasADi translation unit.

    Returns ``{"<basename>.c": ..., "<basename>.h": ...}``. ``avoid_stack`` puts CasADi's
    intermediates into the caller's work array ``w`` (sized by ``<fn>_SZ_W``) instead of
    automatic variables. Off by default: measured with gcc 12 -O2 on x86-64, the step's stack
    frame was about 2.5 KB either way (the compiler spills the same values) and the automatic
    variables ran faster (docs/embedded.md).
    """
    _check_real(real)
    opts: dict[str, Any] = {"with_header": True, "casadi_int": "int", "casadi_real": real,
            "avoid_stack": bool(avoid_stack), "verbose": False}
    with tempfile.TemporaryDirectory(prefix="auvsym-cg-") as tmp:
        cg = ca.CodeGenerator(f"{basename}.c", opts)
        for f in functions:
            cg.add(f)
        cg.generate(tmp + "/")
        out = {name: (Path(tmp) / name).read_text() for name in (f"{basename}.c", f"{basename}.h")}
    out[f"{basename}.c"] = _silence_unused(out[f"{basename}.c"])
    if real == "float":
        out[f"{basename}.c"] = _float_math(out[f"{basename}.c"])
    return out


def loops_sources(problem: Problem, sig: CSignature, f_head: ca.Function, f_init: ca.Function,
                  basename: str, prefix: str, real: str, rate: float,
                  avoid_stack: bool = False) -> dict[str, str]:
    """C source and header of the ``loops`` kernel: CasADi's ``f_head`` and ``f_init``, then
    ``<prefix>_step_gen`` rendered from ``templates/kernel.c.in``, with the CasADi step's
    signature (arguments :attr:`CSignature.step_args`, results :attr:`CSignature.step_res`)
    and ``<prefix>_step_gen_SZ_*`` macros in the header."""
    ctrl = _rise_nn(problem)
    if not loops_apply(ctrl):
        raise CodegenError("codegen: the `loops` kernel needs isotropic Gamma1, Gamma2")
    srcs = generate_sources([f_head, f_init], basename, real, avoid_stack)
    hsz = _header_sizes(srcs[f"{basename}.h"], f_head.name())
    A = {a.name: k for k, a in enumerate(sig.step_args)}
    R = {(a.name if a.struct != "next" else _NEXT_STATE): k for k, a in enumerate(sig.step_res)}
    lay = sig.state
    suffix = "f" if real == "float" else ""
    f = "f" if real == "float" else ""
    v_off = lay["v"].offset
    extra = {"f_d_hat": "fd", "v": f"x_c + {v_off}"}
    head_args = [extra.get(n) or f"arg[{A[n]}]" for n in f_head.name_in()]
    head_res = [f"res[{R[_NEXT_STATE]}] + {v_off}" if n == "v_next" else f"res[{R[n]}]"
                for n in f_head.name_out()]
    dt = 1.0 / rate
    g1, g2 = float(ctrl.Gamma1[0, 0]), float(ctrl.Gamma2[0, 0])
    W, V = lay["W_hat"], lay["V_hat"]
    ctx = {"P": prefix, "PU": prefix.upper(), "GEN": basename,
           "NI": V.shape[0], "NH": V.shape[1], "NW": W.shape[0], "NO": W.shape[1],
           "OFF_W": W.offset, "OFF_V": V.offset, "OFF_v": v_off, "A": A, "R": R,
           "HEAD_ARGS": head_args, "HEAD_RES": head_res,
           "GAMMA1": f"{g1:g}", "GAMMA2": f"{g2:g}", "DT": f"{dt:g}",
           "G1DT": _c_num(g1 * dt, suffix), "G2DT": _c_num(g2 * dt, suffix),
           "W_B": _c_num(ctrl.W_B, suffix), "V_B": _c_num(ctrl.V_B, suffix),
           "HALF": _c_num(0.5, suffix), "TANH": "tanh" + f, "SQRT": "sqrt" + f,
           "ALLOC": sig.allocation is not None}
    srcs[f"{basename}.c"] += render("kernel.c.in", ctx)
    name = f"{prefix}_step_gen"
    decl = (f"/* {name}: the step as C loops over {f_head.name()} ({basename}.c) */\n"
            f"int {name}(const casadi_real** arg, casadi_real** res, casadi_int* iw, "
            "casadi_real* w, int mem);\n"
            f"#define {name}_SZ_ARG {len(sig.step_args)}\n"
            f"#define {name}_SZ_RES {len(sig.step_res)}\n"
            f"#define {name}_SZ_IW {hsz['SZ_IW']}\n"
            f"#define {name}_SZ_W {hsz['SZ_W']}\n")
    h = srcs[f"{basename}.h"]
    tail = '#ifdef __cplusplus\n} /* extern "C" */'
    cut = h.rindex(tail)
    srcs[f"{basename}.h"] = h[:cut] + decl + h[cut:]
    return srcs


# ----------------------------------------------------------------------------- test vectors
@dataclass
class TestVectors:
    """A recorded closed-loop run and the Python controller's outputs on it.

    Attributes
    ----------
    dt : float
        Sample period (s).
    records : ndarray, shape (N, layout.size)
        Per sample, the fields of :attr:`layout`: measured eta, nu, the desired jet columns,
        then the reference tau, e1, e2 of the step at that sample (and u, scale of its thrust
        allocation for a vehicle with thrusters).
    e2_0 : ndarray
        The captured parameters (:attr:`CSignature.captured`: e2(0)) from the first sample.
    x_c0 : ndarray, shape (n_state,)
        Controller state before the first step.
    checkpoints : ndarray, shape (N // every, n_state)
        Controller state after samples every-1, 2 every-1, ...
    every : int
    layout : Layout
        One record (:func:`vectors_layout`; :data:`VECTORS` without thrust allocation).
    """

    __test__ = False  # not a pytest class

    dt: float
    records: np.ndarray
    e2_0: np.ndarray
    x_c0: np.ndarray
    checkpoints: np.ndarray
    every: int
    layout: Layout = VECTORS

    @property
    def output(self) -> Layout:
        """The reference outputs of a record (the C output struct)."""
        if self.layout is VECTORS:
            return OUTPUT
        return Layout("c.output", [(f.short_name, f.shape, f.description) for f in self.layout
                                   if f.name.startswith("output.")])

    @property
    def n_samples(self) -> int:
        return int(self.records.shape[0])

    def field(self, name: str) -> np.ndarray:
        """One (N, size) column block of :attr:`records` by its :attr:`layout` field name."""
        return self.layout.get(self.records, name)

    def scales(self) -> np.ndarray:
        """max over samples of ||y||_inf for each output field, and of ||x_c||_inf."""
        s = [float(np.max(np.abs(self.field(f.name)))) for f in self.output]
        s.append(float(np.max(np.abs(self.checkpoints)) if self.checkpoints.size else 1.0))
        return np.array(s)

    def write(self, path: str | Path) -> int:
        """Write the little-endian binary file ``main.c`` reads; returns its size in bytes."""
        n_state = self.x_c0.size
        head = np.array([_FORMAT_VERSION, self.n_samples, INPUT.size, self.output.size, n_state,
                         self.every, self.dt, len(self.checkpoints)], dtype="<f8")
        with open(path, "wb") as fh:
            fh.write(_MAGIC)
            head.tofile(fh)
            self.scales().astype("<f8").tofile(fh)
            self.e2_0.astype("<f8").tofile(fh)
            self.x_c0.astype("<f8").tofile(fh)
            for c in range(self.n_samples // self.every):
                lo = c * self.every
                self.records[lo : lo + self.every].astype("<f8").tofile(fh)
                self.checkpoints[c].astype("<f8").tofile(fh)
            rest = self.records[(self.n_samples // self.every) * self.every :]
            rest.astype("<f8").tofile(fh)
        return Path(path).stat().st_size


def _chunked_accum(one: ca.Function, x0, mapped, fixed, chunk: int, every: int):
    """Run ``one(x, mapped[:, k], fixed) -> (x_next, out_k)`` over the columns of ``mapped``.

    Returns (out (N, n_out), states after samples every-1, 2 every-1, ... (K, n_x), x_final).
    """
    n = mapped.shape[1]
    outs, states = [], []
    cache_ = {}
    x = np.asarray(x0, float)
    for k in range(0, n, chunk):
        m = min(chunk, n - k)
        if m not in cache_:
            cache_[m] = one.mapaccum(m)
        X, R = cache_[m](x, mapped[:, k : k + m], fixed)
        X, R = np.asarray(X), np.asarray(R)
        outs.append(R.T)
        for j in range(m):
            if (k + j + 1) % every == 0:
                states.append(X[:, j].copy())
        x = X[:, -1]
    return np.vstack(outs), states, x


def _record_function(loop, dt: float, layout: Layout = VECTORS,
                     problem: Problem | None = None) -> ca.Function:
    """``(x, t, p) -> (x_next, record)``: one sample of the closed loop and its ``layout``
    record (measurement and jet columns at the sample, the step's outputs, and, when the
    layout has them, u and scale of :func:`allocation_outputs` of the step's tau)."""
    t, x, p = loop.symbols()
    fn = loop.sample_function(dt)
    sample = dict(zip(fn.name_out(), fn(x, t, p), strict=True))
    if layout is not VECTORS and problem is not None:
        sample.update(allocation_outputs(problem, sample["tau"]))
    jet = loop.jet(t, p)
    values = {f.name: loop.state_layout.get(x, f"plant.{f.name}") for f in PLANT_STATE}
    values.update((f.name, jet[:, k])
                  for k, f in enumerate(f for f in INPUT if f.name not in PLANT_STATE))
    values.update((f.short_name, sample[f.short_name]) for f in layout
                  if f.name.startswith("output."))
    rec = ca.vertcat(*(values[f.short_name] for f in layout))
    return ca.Function("sample", [x, t, p], [sample["x_next"], rec])


def record_vectors(problem: Problem, rate: float, horizon: float, index: int = 0,
                   real: str = "double", every: int | None = None,
                   chunk: int = 2000, allocation: bool = True) -> TestVectors:
    """Run the sampled-data loop in Python and record the controller's inputs and outputs.

    One sample is :meth:`ClosedLoop.sample_function` of ``problem.closed_loop(index)`` at
    ``dt = 1/rate`` (the controller's step, the Python reference in double, then one RK4 step
    of the plant with tau held); the run is a ``mapaccum`` of it, evaluated in chunks, from
    the loop's initial state and parameters.

    With ``real="float"`` the recorded inputs, the gains and the initial weights are rounded to
    float32 (the values a float controller receives) and the reference outputs are those of the
    double Python controller replayed on exactly these values, so the comparison measures the
    float arithmetic and not the quantisation of the inputs.

    For a vehicle with thrusters (and ``allocation``) each record also holds u and scale of
    the reference tau (:func:`allocation_outputs`: ``problem.plant.thrust(tau)``).
    """
    _check_real(real)
    sig = c_signature(_rise_nn(problem), allocation_layout(problem, allocation))
    layout = vectors_layout(sig.output)
    dt = 1.0 / rate
    n = int(round(horizon * rate))
    if n < 1:
        raise ConfigError(f"codegen: `vectors horizon` {horizon} s gives no sample at {rate} Hz")
    every = every or max(1, min(n, int(round(rate))))
    loop = problem.closed_loop(index)
    x0 = problem.initial_state(index)
    p_num = problem.parameter_vector(index)
    records, states, _ = _chunked_accum(_record_function(loop, dt, layout, problem), x0,
                                        (np.arange(n) * dt).reshape(1, n), p_num, chunk, every)
    sl, pl = loop.state_layout, loop.param_layout
    x_c0 = sl.get(x0, "controller").copy()
    checkpoints = np.array([sl.get(s, "controller") for s in states]).reshape(-1, sig.state.size)
    p_c = pl.get(p_num, "controller")
    captured = np.concatenate([sig.params.get(p_c, f.name) for f in sig.captured])
    if real == "float":
        step, init = c_functions(problem, rate, allocation)
        gains = np.concatenate([sig.params.get(p_c, f.name) for f in sig.gains])
        records, captured, x_c0, checkpoints = _float_reference(sig, step, init, records, x_c0,
                                                                gains, chunk, every)
    if not np.all(np.isfinite(records)):
        raise CodegenError("codegen: the recorded closed-loop run became non-finite")
    return TestVectors(dt=dt, records=records, e2_0=captured, x_c0=x_c0,
                       checkpoints=checkpoints.reshape(-1, sig.state.size), every=every,
                       layout=layout)


def _f32(x) -> np.ndarray:
    return np.asarray(x, float).astype(np.float32).astype(float)


def _float_reference(sig: CSignature, step: ca.Function, init: ca.Function, records, x_c0,
                     gains, chunk: int, every: int):
    """Reference outputs of the double controller on float32-rounded inputs (see above)."""
    inputs = _f32(vectors_layout(sig.output).get(records, "input"))
    gains = _f32(gains)
    x_c0 = _f32(x_c0)
    first = {f.name: INPUT.get(inputs[0], f.name) for f in INPUT}
    first.update((f.name, sig.gains.get(gains, f.name)) for f in sig.gains)
    captured = np.concatenate([np.asarray(v).ravel()
                               for v in init.call({n: first[n] for n in init.name_in()}).values()])
    xc = ca.SX.sym("xc", x_c0.size)
    u = INPUT.symbol("u")
    cp = sig.c_params
    par = cp.symbol("par")
    args = {f.name: INPUT.get(u, f.name) for f in INPUT}
    args.update((f.name, cp.get(par, f.name)) for f in cp)
    args["x_c"] = xc
    res = step.call({n: args[n] for n in step.name_in()})
    one = ca.Function("replay", [xc, u, par],
                      [res[_NEXT_STATE], ca.vertcat(*(res[f.name] for f in sig.output))])
    outs, states, _ = _chunked_accum(one, x_c0, inputs.T.copy(),
                                     np.concatenate([captured, gains]), chunk, every)
    return (np.hstack([inputs, outs]), captured, x_c0,
            np.array(states).reshape(-1, x_c0.size))


# ----------------------------------------------------------------------------- export
@dataclass
class EmbeddedExport:
    """What :func:`export` wrote.

    ``footprint_bytes`` are the ``sizeof`` of the API structs for the chosen scalar type on a
    target with 8-byte pointers (only ``work`` holds pointers); ``./replay`` prints the values
    of the target it runs on. ``operations`` counts the generated step (after ``cse``).
    ``allocation`` describes the thrust allocation in the step (rule, thrusters, limits), None
    when there is none (then :meth:`to_dict` leaves the key out).
    """

    out_dir: str
    prefix: str
    real: str
    rate_hz: float
    files: list[str]
    n_state: int
    sizes: dict[str, int]
    footprint_bytes: dict[str, int]
    operations: dict[str, int]
    vectors: dict = field(default_factory=dict)
    source_sha256: str = ""
    allocation: dict | None = None

    def to_dict(self) -> dict:
        out = asdict(self)
        if out["allocation"] is None:
            del out["allocation"]
        return out


def _c_num(value, suffix: str = "") -> str:
    """A C floating literal that round-trips ``value`` (double) exactly."""
    s = f"{float(value):.17g}"
    return s + (".0" if re.fullmatch(r"-?\d+", s) else "") + suffix


def _c_initializer(values) -> str:
    """``{ a, b, ... }`` of double literals that round-trip (Python's shortest ``repr``)."""
    items = [repr(float(v)) for v in np.asarray(values, float).ravel()]
    return "{ " + ", ".join(s + (".0" if re.fullmatch(r"-?\d+", s) else "") for s in items) + " }"


def _c_array(values, real: str, per_line: int = 4) -> str:
    suffix = "f" if real == "float" else ""
    items = [_c_num(v, suffix) for v in np.asarray(values, float).ravel()]
    lines = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
    return "{\n    " + ",\n    ".join(lines) + "\n}"


def _cjoin(items: Sequence[Any], fmt: str, op: str, lead: str = "", tail: str = "",
           indent: int = 4, width: int = 100) -> str:
    """Template filter: ``fmt.format(f=item)`` for each item, joined by `` op ``, wrapped.

    ``lead`` starts the first line (which the template indents by ``indent``) and ``tail`` ends
    the last; a term that would pass ``width`` starts a new line with ``op``, indented one
    level deeper.
    """
    terms = [fmt.format(f=item) for item in items]
    lines = [lead + terms[0]]
    for k, term in enumerate(terms[1:], start=1):
        room = width - (indent if len(lines) == 1 else 0)
        cand = f"{lines[-1]} {op} {term}"
        if len(cand) + (len(tail) if k == len(terms) - 1 else 0) > room:
            lines.append(" " * (indent + 4) + f"{op} {term}")
        else:
            lines[-1] = cand
    return "\n".join(lines) + tail


@cache
def _environment() -> jinja2.Environment:
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(_TEMPLATES)),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True, autoescape=False)
    env.filters["cjoin"] = _cjoin
    return env


def render(template: str, context: dict[str, Any]) -> str:
    """Render one template of ``auvsym/export/templates`` (e.g. ``"api.h.in"``)."""
    try:
        return _environment().get_template(template).render(context)
    except jinja2.TemplateError as exc:
        raise CodegenError(f"codegen: template `{template}`: {exc}") from None


def _macro_name(f: Field) -> str:
    """C macro stem of a state field: an estimate is named by its matrix (``W_hat`` -> ``W``)."""
    return f.name.removesuffix("_hat")


def _state_fields(state: Layout, PU: str) -> list[SimpleNamespace]:
    """Per state field: macro stem, size, shape and its offset as a C expression of the sizes.

    A field of ``N_DOF`` entries has no size macro of its own (``N_DOF`` sizes it); the offset
    of a field is the sum of the preceding fields' size macros.
    """
    out: list[SimpleNamespace] = []
    before: list[str] = []
    macros = [_macro_name(f) for f in state]
    if len(set(macros)) != len(macros):
        raise CodegenError(f"codegen: state fields {state.names} give clashing C macro names")
    for f, m in zip(state, macros, strict=True):
        own = f.size != N_DOF
        if len(before) <= 1:
            offset = before[0] if before else "0"
        else:
            offset = "(" + " + ".join(before) + ")"
        out.append(SimpleNamespace(name=f.name, macro=m, size=f.size, shape=f.shape,
                                   offset=f.offset, offset_expr=offset, own_size=own,
                                   matrix=f.is_matrix))
        before.append(f"{PU}_N_{m}" if own else f"{PU}_N_DOF")
    return out


def _output_fields(output: Layout, PU: str, record: Layout) -> list[SimpleNamespace]:
    """Per field of the C output struct: its dimension in C (the size, or the size macro
    ``<PU>_N_<stem>`` for a field of :data:`_SIZE_MACROS` or neither ``N_DOF`` nor 1 long),
    the macro, its index among the replay's scales and its offset in a vector record."""
    out = []
    for k, f in enumerate(output):
        own = f.name in _SIZE_MACROS or f.size not in (N_DOF, 1)
        macro = f"{PU}_N_{_SIZE_MACROS.get(f.name, f.name.upper())}" if own else ""
        out.append(SimpleNamespace(name=f.name, size=f.size, description=f.description,
                                   dim=macro or str(f.size), macro=macro, scale=k,
                                   rec_offset=record[f"output.{f.name}"].offset))
    return out


def _allocation_context(problem: Problem, sig: CSignature) -> dict[str, Any]:
    """Template data of the thrust allocation (``ALLOC`` is None without one)."""
    if sig.allocation is None:
        return {"ALLOC": None}
    T = _thrusters(problem)
    return {"ALLOC": SimpleNamespace(
        rule=problem.plant.allocation, n=T.n, names=list(T.names),
        u_min=_c_initializer(T.u_min), u_max=_c_initializer(T.u_max),
        limits=[SimpleNamespace(name=n, lo=f"{lo:g}", hi=f"{hi:g}")
                for n, lo, hi in zip(T.names, T.u_min, T.u_max, strict=True)])}


def _context(problem: Problem, sig: CSignature, prefix: str, real: str, rate: float,
             sizes: dict[str, int], gen: str, p_c: np.ndarray,
             init: ca.Function, kernel: str = "casadi") -> dict[str, Any]:
    """Everything the templates read: names, constants, and the layouts as loop data."""
    c = _rise_nn(problem)
    f = "f" if real == "float" else ""
    PU = prefix.upper()
    state = _state_fields(sig.state, PU)
    output = sig.output
    record = vectors_layout(output)
    out_fields = _output_fields(output, PU, record)
    init_in = set(init.name_in())
    init_inputs = [fl for fl in INPUT if fl.name in init_in]
    if [fl.name for fl in init_inputs] != list(INPUT.names[: len(init_inputs)]):
        raise CodegenError("codegen: `<prefix>_init` must read a leading part of the input "
                           f"struct; it reads {', '.join(fl.name for fl in init_inputs)}")
    by_name = {a.name: a for a in sig.step_args}
    return {
        "P": prefix, "PU": PU, "GEN": gen, "REAL": real, "N_DOF": N_DOF, "KERNEL": kernel,
        "COS": "cos" + f, "FABS": "fabs" + f,
        "N_HIDDEN": c.hidden, "N_STATE": sig.state.size,
        "SZ_ARG": sizes["SZ_ARG"], "SZ_RES": sizes["SZ_RES"],
        "SZ_IW": sizes["SZ_IW"], "SZ_W": sizes["SZ_W"],
        "RATE": _c_num(rate), "DT": _c_num(1.0 / rate),
        "COS_MIN": _c_num(problem.cos_min),
        "TOL": f"{REAL_TYPES[real]:g}", "CFLAGS": CFLAGS,
        "GATE": "1" if real == "float" else "0",
        "W_B": _c_num(c.W_B), "V_B": _c_num(c.V_B),
        "X_C0": _c_array(c.initial_state(), real),
        "x_c_doc": "x_c = [" + "; ".join(("vec " if s.matrix else "") + s.name
                                         for s in state) + "]",
        "state_fields": state,
        "gains": [SimpleNamespace(name=g.name, size=g.size,
                                  default=_c_array(sig.params.get(p_c, g.name), real, g.size))
                  for g in sig.gains],
        "captured": [SimpleNamespace(name=k.name, size=k.size, output=sig.captured_output(k),
                                     scale=OUTPUT.names.index(sig.captured_output(k)))
                     for k in sig.captured],
        "inputs": list(INPUT),
        "outputs": list(OUTPUT),
        "c_outputs": out_fields,
        "alloc_outputs": out_fields[len(OUTPUT):],
        "size_macros": [o for o in out_fields if o.macro],
        "ALLOC_N": next((o.dim for o in out_fields if o.name == "u"), "0"),
        # the loops kernel checks tau and the next state itself (its nonzero return)
        "result_checks": [*([] if kernel == "loops" else [f"output->tau, {N_DOF}"]),
                          *(f"output->{o.name}, {o.dim}" for o in out_fields[len(OUTPUT):]),
                          *([] if kernel == "loops" else [f"next, {PU}_N_STATE"])],
        "init_inputs": init_inputs,
        "late_inputs": [fl for fl in INPUT if fl.name not in init_in],
        "n_jet_init": len(init_inputs) - len(PLANT_STATE),
        "n_jet": len(INPUT) - len(PLANT_STATE),
        "step_args": sig.step_args,
        "step_res": sig.step_res,
        "init_args": [by_name[n] for n in init.name_in()],
        "init_res": [by_name[n] for n in init.name_out()],
        "record_inputs": [fl for fl in record if fl.name.startswith("input.")],
        "n_rec": record.size, "n_in": INPUT.size, "n_out": output.size,
        "n_scales": len(output) + 1, "scale_names": [*output.names, "x_c"],
        "x_c_scale": len(output),
        "NAME_W": max(4, *(len(n) for n in output.names)),
        "out_offset": record.part("output").start,
        "theta": DOF_NAMES.index("theta"),
        **_allocation_context(problem, sig),
    }


def export(problem: Problem, out_dir: str | Path, *, real: str = "double",
           rate: float | None = None, prefix: str = "auvsym_ctrl",
           vectors_horizon: float | None = None, index: int = 0,
           avoid_stack: bool = False, allocation: bool = True,
           kernel: str = "auto") -> EmbeddedExport:
    """Write the standalone C controller folder for ``problem``.

    Parameters
    ----------
    problem : auvsym.problem.Problem
    out_dir : path
        Created if missing; files of a previous export are overwritten.
    real : {"double", "float"}
    rate : float, optional
        Controller rate (Hz); default the problem's ``simulation.rate``.
    prefix : str
        C identifier prefix of the API (``<prefix>_step``) and of the file names.
    vectors_horizon : float, optional
        Seconds of closed-loop run in the test vectors; default the trajectory horizon.
    index : int
        Which trajectory of the config the vectors fly.
    allocation : bool
        For a vehicle with thrusters, include the thrust allocation in the step (output ``u``,
        ``scale``; the rule of ``simulation.allocation``). No effect without thrusters.
    kernel : {"auto", "loops", "casadi"}
        How ``<prefix>_step_gen`` is written (:data:`KERNELS`): ``loops`` (the NN forward pass,
        the weight updates and the radial projection as C loops around a CasADi-generated
        head, :func:`loops_sources`; isotropic Gamma1, Gamma2 only) or ``casadi`` (the whole
        step as CasADi straight-line code); ``auto``: ``loops`` where it applies.
    """
    _check_real(real, ConfigError)
    if not _PREFIX_RE.match(prefix):
        raise ConfigError(f"codegen: `prefix` must be a C identifier of at most 31 characters; "
                          f"received {prefix!r}")
    rate = float(problem.simulation.rate if rate is None else rate)
    horizon = float(problem.trajectories[index].horizon if vectors_horizon is None
                    else vectors_horizon)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    kernel = _kernel(problem, kernel)
    f_step, f_init = c_functions(problem, rate, allocation)
    sig = c_signature(problem.controller, allocation_layout(problem, allocation))
    gen = f"{prefix}_gen"
    f_step = _renamed(f_step, f"{prefix}_step_gen")
    f_init = _renamed(f_init, f"{prefix}_e2_0_gen")
    if kernel == "loops":
        f_head = _renamed(head_function(problem, rate, allocation), f"{prefix}_head_gen")
        srcs = loops_sources(problem, sig, f_head, f_init, gen, prefix, real, rate, avoid_stack)
    else:
        srcs = generate_sources([f_step, f_init], gen, real, avoid_stack)
    sz_step = _header_sizes(srcs[f"{gen}.h"], f"{prefix}_step_gen")
    sz_init = _header_sizes(srcs[f"{gen}.h"], f"{prefix}_e2_0_gen")
    sizes = {k: max(sz_step[k], sz_init[k]) for k in sz_step}
    rb = 4 if real == "float" else 8
    ptr = 8
    iw_bytes = -(-max(1, sizes["SZ_IW"]) * 4 // rb) * rb  # padded to the alignment of w
    work_bytes = (sizes["SZ_ARG"] + sizes["SZ_RES"]) * ptr + iw_bytes + max(1, sizes["SZ_W"]) * rb
    work_bytes = -(-work_bytes // ptr) * ptr  # sizeof rounds up to the pointer alignment
    footprint = {"state": (2 * sig.state.size + sig.captured.size) * rb + 2 * 4,
                 "params": sig.gains.size * rb, "input": INPUT.size * rb,
                 "output": sig.output.size * rb,
                 "work": work_bytes, "work_w_only": sizes["SZ_W"] * rb}
    loop = problem.closed_loop(index)
    p_c = loop.param_layout.get(problem.parameter_vector(index), "controller")
    ctx = _context(problem, sig, prefix, real, rate, sizes, gen, p_c, f_init, kernel)
    files = {f"{gen}.c": srcs[f"{gen}.c"], f"{gen}.h": srcs[f"{gen}.h"]}
    for template, name in _TEMPLATE_FILES.items():
        files[name.format(P=prefix)] = render(template, ctx)
    vectors = record_vectors(problem, rate, horizon, index=index, real=real,
                             allocation=allocation)
    ops = operation_count(f_step)
    info = {"samples": vectors.n_samples, "horizon_s": horizon, "every": vectors.every,
            "trajectory": problem.trajectories[index].name, "tolerance": REAL_TYPES[real],
            "kernel": kernel}
    files["README.md"] = render("README.md.in", dict(
        ctx, N_SAMPLES=vectors.n_samples, HORIZON=f"{horizon:g}",
        TRAJ=problem.trajectories[index].name, OPS=ops["total"],
        OPS_DETAIL=", ".join(f"{k} {v}" for k, v in ops.items() if k != "total"),
        FP_STATE=footprint["state"], FP_WORK=footprint["work"], FP_PARAMS=footprint["params"],
        GATE_NAME="run-scale" if real == "float" else "per-sample"))
    for name, text in files.items():
        (out / name).write_text(text)
    info["bytes"] = vectors.write(out / "vectors.bin")
    sha = hashlib.sha256("".join(files[k] for k in sorted(files)).encode()).hexdigest()
    result = EmbeddedExport(out_dir=str(out), prefix=prefix, real=real, rate_hz=rate,
                            files=sorted([*files, "vectors.bin", "manifest.json"]),
                            n_state=sig.state.size, sizes=sizes, footprint_bytes=footprint,
                            operations=ops, vectors=info, source_sha256=sha,
                            allocation=_allocation_summary(problem, sig, vectors))
    version = ca.__version__  # type: ignore[attr-defined]  # not in CasADi's stubs
    manifest = dict(result.to_dict(), casadi_version=version, cflags=CFLAGS)
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return result


def _allocation_summary(problem: Problem, sig: CSignature,
                        vectors: TestVectors) -> dict | None:
    """What the manifest records of the thrust allocation (None without one)."""
    if sig.allocation is None:
        return None
    T = _thrusters(problem)
    scale = vectors.field("scale").ravel()
    return {"rule": problem.plant.allocation, "n_thrusters": T.n, "thrusters": list(T.names),
            "u_min": T.u_min.tolist(), "u_max": T.u_max.tolist(),
            "vectors_scaled_samples": int(np.count_nonzero(scale < 1.0)),
            "vectors_min_scale": float(scale.min()) if scale.size else 1.0}


def _renamed(f: ca.Function, name: str, cse: bool = True) -> ca.Function:
    """The same SX Function under another C name, with common subexpressions merged."""
    ins = f.sx_in()
    outs = f.call(ins)
    if cse:
        outs = ca.cse(outs)
    return ca.Function(name, ins, outs, f.name_in(), f.name_out())


# ----------------------------------------------------------------------------- build
def build(out_dir: str | Path, target: str = "test", cc: str | None = None,
          timeout: float = 600.0) -> subprocess.CompletedProcess:
    """Run ``make -C out_dir target``; raise :class:`CodegenError` with its output on failure.

    The compiler is :func:`auvsym._casadi.compile_cache.find_compiler` (``cc``, else
    ``AUVSYM_CC``, ``CC``, cc, gcc, clang), passed to make as ``CC``.
    """
    compiler = find_compiler(cc)
    if compiler is None:
        looked = cc or "AUVSYM_CC, CC, cc, gcc, clang"
        raise CodegenError(f"codegen: no C compiler found (looked for {looked}); install gcc "
                           "or set AUVSYM_CC to a compiler")
    make = shutil.which("make")
    if make is None:
        raise CodegenError("codegen: `make` not found on PATH; build the folder by hand "
                           "(see its README.md)")
    proc = subprocess.run([make, "-C", str(out_dir), target, f"CC={compiler}"],
                          capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).splitlines()[-30:])
        raise CodegenError(f"codegen: `make {target}` failed in {out_dir} "
                           f"(exit {proc.returncode}):\n{tail}")
    return proc
