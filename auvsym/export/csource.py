"""The C text of the export: CasADi's generated translation unit (:func:`generate_sources`;
float mode maps the libm calls to ``sinf``, ...; every generated function's unused
parameters silenced for -Wextra), the ``loops`` kernel (:func:`loops_sources`: the head, e2(0)
and the loops rendered from ``templates/kernel.c.in``), the sizes the generated header
declares.
"""

from __future__ import annotations

import re
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import casadi as ca

from auvsym.errors import CodegenError
from auvsym.export.plan import NEXT_STATE, ExportPlan, check_real, loops_apply
from auvsym.export.render import c_num, render

__all__ = ["float_math", "header_sizes", "generate_sources", "loops_sources"]

#: libm functions CasADi may call; float mode renames each to its f-suffixed version.
_MATH_FUNCS = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
               "asinh", "acosh", "atanh", "exp", "log", "log10", "sqrt", "cbrt", "pow", "fabs",
               "fmin", "fmax", "floor", "ceil", "fmod", "erf", "copysign", "remainder", "hypot",
               "log1p", "expm1")


def float_math(text: str) -> str:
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


def header_sizes(header: str, fname: str) -> dict[str, int]:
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
    check_real(real)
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
        out[f"{basename}.c"] = float_math(out[f"{basename}.c"])
    return out


def loops_sources(p: ExportPlan, f_head: ca.Function, f_init: ca.Function,
                  avoid_stack: bool = False) -> dict[str, str]:
    """C source and header of the ``loops`` kernel: CasADi's ``f_head`` and ``f_init``, then
    ``<prefix>_step_gen`` rendered from ``templates/kernel.c.in``, with the CasADi step's
    signature (arguments :attr:`CSignature.step_args`, results :attr:`CSignature.step_res`)
    and ``<prefix>_step_gen_SZ_*`` macros in the header."""
    ctrl, sig, basename, prefix, real = p.controller, p.signature, p.gen, p.prefix, p.real
    if not loops_apply(ctrl):
        raise CodegenError("codegen: the `loops` kernel needs isotropic Gamma1, Gamma2")
    srcs = generate_sources([f_head, f_init], basename, real, avoid_stack)
    hsz = header_sizes(srcs[f"{basename}.h"], f_head.name())
    A = {a.name: k for k, a in enumerate(sig.step_args)}
    R = {(a.name if a.struct != "next" else NEXT_STATE): k for k, a in enumerate(sig.step_res)}
    lay = sig.state
    suffix = "f" if real == "float" else ""
    f = "f" if real == "float" else ""
    v_off = lay["v"].offset
    extra = {"f_d_hat": "fd", "v": f"x_c + {v_off}"}
    head_args = [extra.get(n) or f"arg[{A[n]}]" for n in f_head.name_in()]
    head_res = [f"res[{R[NEXT_STATE]}] + {v_off}" if n == "v_next" else f"res[{R[n]}]"
                for n in f_head.name_out()]
    dt = p.dt
    g1, g2 = float(ctrl.Gamma1[0, 0]), float(ctrl.Gamma2[0, 0])
    W, V = lay["W_hat"], lay["V_hat"]
    ctx = {"P": prefix, "PU": prefix.upper(), "GEN": basename,
           "NI": V.shape[0], "NH": V.shape[1], "NW": W.shape[0], "NO": W.shape[1],
           "OFF_W": W.offset, "OFF_V": V.offset, "OFF_v": v_off, "A": A, "R": R,
           "HEAD_ARGS": head_args, "HEAD_RES": head_res,
           "GAMMA1": f"{g1:g}", "GAMMA2": f"{g2:g}", "DT": f"{dt:g}",
           "G1DT": c_num(g1 * dt, suffix), "G2DT": c_num(g2 * dt, suffix),
           "W_B": c_num(ctrl.W_B, suffix), "V_B": c_num(ctrl.V_B, suffix),
           "HALF": c_num(0.5, suffix), "TANH": "tanh" + f, "SQRT": "sqrt" + f,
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
