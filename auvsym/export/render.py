"""The templates of the export (``auvsym/export/templates``, Jinja2), the data they read
(:func:`template_context`: names, constants and the layouts as loop data) and C literals that
round-trip a double (:func:`c_num`).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from functools import cache
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import casadi as ca
import jinja2
import numpy as np

from auvsym.errors import CodegenError
from auvsym.export.plan import (
    CFLAGS,
    INPUT,
    N_DOF,
    OUTPUT,
    REAL_TYPES,
    SIZE_MACROS,
    ExportPlan,
    thruster_set,
    vectors_layout,
)
from auvsym.layout import DOF_NAMES, PLANT_STATE, Field, Layout

__all__ = ["TEMPLATE_FILES", "render", "template_context", "c_num"]

_TEMPLATES = Path(__file__).resolve().parent / "templates"
#: Template -> output file name (``{P}`` is the prefix).
TEMPLATE_FILES = {"api.h.in": "{P}.h", "api.c.in": "{P}.c", "main.c.in": "main.c",
                   "Makefile.in": "Makefile"}


def c_num(value, suffix: str = "") -> str:
    """A C floating literal that round-trips ``value`` (double) exactly."""
    s = f"{float(value):.17g}"
    return s + (".0" if re.fullmatch(r"-?\d+", s) else "") + suffix


def _c_initializer(values) -> str:
    """``{ a, b, ... }`` of double literals that round-trip (Python's shortest ``repr``)."""
    items = [repr(float(v)) for v in np.asarray(values, float).ravel()]
    return "{ " + ", ".join(s + (".0" if re.fullmatch(r"-?\d+", s) else "") for s in items) + " }"


def _c_array(values, real: str, per_line: int = 4) -> str:
    suffix = "f" if real == "float" else ""
    items = [c_num(v, suffix) for v in np.asarray(values, float).ravel()]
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
    ``<PU>_N_<stem>`` for a field of :data:`SIZE_MACROS` or neither ``N_DOF`` nor 1 long),
    the macro, its index among the replay's scales and its offset in a vector record."""
    out = []
    for k, f in enumerate(output):
        own = f.name in SIZE_MACROS or f.size not in (N_DOF, 1)
        macro = f"{PU}_N_{SIZE_MACROS.get(f.name, f.name.upper())}" if own else ""
        out.append(SimpleNamespace(name=f.name, size=f.size, description=f.description,
                                   dim=macro or str(f.size), macro=macro, scale=k,
                                   rec_offset=record[f"output.{f.name}"].offset))
    return out


def _allocation_context(p: ExportPlan) -> dict[str, Any]:
    """Template data of the thrust allocation (``ALLOC`` is None without one)."""
    problem = p.problem
    if p.signature.allocation is None:
        return {"ALLOC": None}
    T = thruster_set(problem)
    return {"ALLOC": SimpleNamespace(
        rule=problem.plant.allocation, n=T.n, names=list(T.names),
        u_min=_c_initializer(T.u_min), u_max=_c_initializer(T.u_max),
        limits=[SimpleNamespace(name=n, lo=f"{lo:g}", hi=f"{hi:g}")
                for n, lo, hi in zip(T.names, T.u_min, T.u_max, strict=True)])}


def template_context(p: ExportPlan, sizes: dict[str, int], p_c: np.ndarray,
                     init: ca.Function) -> dict[str, Any]:
    """Everything the templates read: names, constants, and the layouts as loop data, for
    the plan ``p``, the generated code's work sizes, the controller parameters ``p_c``
    (the gains' defaults) and the e2(0) Function ``init``."""
    problem, c, sig = p.problem, p.controller, p.signature
    prefix, real, rate, gen, kernel = p.prefix, p.real, p.rate, p.gen, p.kernel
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
        "RATE": c_num(rate), "DT": c_num(1.0 / rate),
        "COS_MIN": c_num(problem.cos_min),
        "TOL": f"{REAL_TYPES[real]:g}", "CFLAGS": CFLAGS,
        "GATE": "1" if real == "float" else "0",
        "W_B": c_num(c.W_B), "V_B": c_num(c.V_B),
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
        **_allocation_context(p),
    }
