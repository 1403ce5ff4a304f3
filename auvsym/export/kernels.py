"""The CasADi side of the export: the step and e2(0) Functions with the C API's argument
layout (:func:`c_functions`), the head of the ``loops`` kernel (:func:`head_function`: the
controller's own :meth:`~auvsym.control.RiseNN.step_head` plus the thrust allocation), and
the operation count of a generated Function.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca

from auvsym.control import STEP_OUTPUTS
from auvsym.control.rise_nn import GAINS, GainSymbols
from auvsym.errors import CodegenError
from auvsym.export.plan import (
    HEAD_EXTRA,
    INPUT,
    JET_FIELDS,
    N_DOF,
    NEXT_STATE,
    ExportPlan,
    allocation_outputs,
    plan,
)
from auvsym.layout import JET_ORDERS, PLANT_STATE

if TYPE_CHECKING:
    from auvsym.problem import Problem

__all__ = ["c_functions", "step_functions", "head_function", "head", "operation_count",
           "renamed"]

# ----------------------------------------------------------------------------- CasADi side
def c_functions(problem: Problem, rate: float,
                allocation: bool = True) -> tuple[ca.Function, ca.Function]:
    """:func:`step_functions` of the plan of ``problem`` at ``rate`` (with the thrust
    allocation unless ``allocation`` is False)."""
    return step_functions(plan(problem, rate=rate, allocation=allocation))


def step_functions(p: ExportPlan) -> tuple[ca.Function, ca.Function]:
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
    ctrl, sig = p.controller, p.signature
    syms = {a.name: ca.SX.sym(a.name, a.size) for a in sig.step_args}
    measured = [syms[f.name] for f in PLANT_STATE]
    cols = [syms[f.name] for f in INPUT if f.name not in PLANT_STATE]
    rest = ca.SX.sym("jet_unused", N_DOF, JET_ORDERS - len(cols))
    jet = ca.horzcat(*cols, rest)
    p_c = ca.vertcat(*(syms[f.name] for f in sig.params))
    outs = dict(zip(STEP_OUTPUTS, ctrl.step(p.dt)(*measured, jet, syms["x_c"], p_c),
                    strict=True))
    if ca.depends_on(ca.vertcat(*outs.values()), ca.vec(rest)):
        raise CodegenError(f"codegen: the step of `{ctrl.name}` reads jet columns beyond "
                           f"{', '.join(n for n, _ in JET_FIELDS)}, which the C input lacks")
    if sig.allocation is not None:
        outs.update(allocation_outputs(p.problem, outs["tau"]))
    names_in = [a.name for a in sig.step_args]
    names_out = [a.name if a.struct != "next" else NEXT_STATE for a in sig.step_res]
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


def head_function(problem: Problem, rate: float, allocation: bool = True) -> ca.Function:
    """:func:`head` of the plan of ``problem`` at ``rate``."""
    return head(plan(problem, rate=rate, allocation=allocation))


def head(p: ExportPlan) -> ca.Function:
    """The CasADi part of the ``loops`` kernel: everything of the step but the NN and the
    weight updates.

    ``head(eta, nu, eta_d, eta_d_dot, f_d_hat, v, e2_0, k1, ks, alpha, beta) -> (tau, e1, e2,
    v_next[, u, scale])``: the controller's :meth:`~auvsym.control.RiseNN.step_head` (the
    step given the NN output ``f_d_hat``) and ``u, scale``, the thrust allocation of tau
    (:func:`allocation_outputs`), when there is one.
    """
    sig = p.signature
    syms = {a.name: ca.SX.sym(a.name, a.size) for a in sig.step_args if a.struct != "state"}
    syms.update({n: ca.SX.sym(n, N_DOF) for n in HEAD_EXTRA})
    g = GainSymbols.of(ca.vertcat(*(syms[n] for n in GAINS.names)))
    jet = ca.horzcat(syms["eta_d"], syms["eta_d_dot"], ca.DM.zeros(N_DOF, JET_ORDERS - 2))
    outs = p.controller.step_head(syms["eta"], syms["nu"], jet, syms["f_d_hat"], syms["v"],
                                  syms["e2_0"], g, p.dt)
    if sig.allocation is not None:
        outs.update(allocation_outputs(p.problem, outs["tau"]))
    names_in = ["eta", "nu", "eta_d", "eta_d_dot", *HEAD_EXTRA, "e2_0", *GAINS.names]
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


def renamed(f: ca.Function, name: str, cse: bool = True) -> ca.Function:
    """The same SX Function under another C name, with common subexpressions merged."""
    ins = f.sx_in()
    outs = f.call(ins)
    if cse:
        outs = ca.cse(outs)
    return ca.Function(name, ins, outs, f.name_in(), f.name_out())
