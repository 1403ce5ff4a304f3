"""Standalone C export of the discrete-time controller (``auvsym codegen``).

The exported code is the CasADi C of :meth:`ErrorSystem.controller_step_function` at the
configured rate (explicit Euler for v, W_hat, V_hat; radial projection after the step; the same
Function the sampled-data simulation runs), generated with ``casadi_int = int``, plus a small
hand-written API over it. The folder is self-contained: C99, no CasADi runtime, no malloc, every
buffer owned by the caller and sized by macros in the header.

Stages (each callable alone, STYLE.md "codegen in stages"):

* :func:`c_functions` -- the two CasADi Functions with the C-side signature (step, e2(0));
* :func:`generate_sources` -- their C text (float mode maps the math calls to ``sinf``, ...);
* :func:`record_vectors` -- test vectors from the Python controller over a closed-loop run;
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
from dataclasses import asdict, dataclass, field
from pathlib import Path
from string import Template

import casadi as ca
import numpy as np

from . import kinematics as kin
from .embedded_templates import API_C, API_H, MAIN_C, MAKEFILE, README
from .errors import CodegenError, ConfigError

__all__ = [
    "REAL_TYPES",
    "CFLAGS",
    "VECTOR_LAYOUT",
    "EmbeddedExport",
    "TestVectors",
    "c_functions",
    "operation_count",
    "generate_sources",
    "record_vectors",
    "export",
    "build",
    "find_cc",
]

#: Supported scalar types and the replay tolerance each must meet (issue 5).
REAL_TYPES = {"double": 1e-12, "float": 1e-4}
#: Flags the folder's Makefile compiles with.
CFLAGS = "-std=c99 -O2 -Wall -Wextra -Werror -pedantic"
#: Per-sample record of the vector file: inputs then reference outputs, each (6,).
VECTOR_LAYOUT = ("eta", "nu", "eta_d", "eta_d_dot", "eta_d_ddot", "eta_d_dddot",
                 "tau", "e1", "e2")
_MAGIC = b"AUVSYMV1"
_FORMAT_VERSION = 1.0
#: libm functions CasADi may call; float mode renames each to its f-suffixed version.
_MATH_FUNCS = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
               "asinh", "acosh", "atanh", "exp", "log", "log10", "sqrt", "cbrt", "pow", "fabs",
               "fmin", "fmax", "floor", "ceil", "fmod", "erf", "copysign", "remainder", "hypot",
               "log1p", "expm1")
_PREFIX_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,30}$")


# ----------------------------------------------------------------------------- CasADi side
def c_functions(problem, rate: float) -> tuple[ca.Function, ca.Function]:
    """The step and e2(0) Functions with the C API's argument layout.

    ``step(eta, nu, eta_d, eta_d_dot, eta_d_ddot, eta_d_dddot, x_c, e2_0, k1, ks, alpha, beta)
    -> (tau, x_c_next, e1, e2)`` is ``controller_step_function(1/rate)`` with the jet split into
    its columns 0..3 (column 4 is not used by the controller) and the gains split by name.
    ``e2_0(eta, nu, eta_d, eta_d_dot, k1) -> e2`` is the e2 output of the same controller,
    captured from the first measurement (19).
    """
    if not rate > 0 or not np.isfinite(rate):
        raise ConfigError(f"codegen: `rate` must be a positive number of Hz; received {rate}")
    es = problem.error_system
    n_state = problem.controller.n_state
    sym = ca.SX.sym
    eta, nu = sym("eta", 6), sym("nu", 6)
    cols = [sym(n, 6) for n in ("eta_d", "eta_d_dot", "eta_d_ddot", "eta_d_dddot")]
    x_c, e2_0 = sym("x_c", n_state), sym("e2_0", 6)
    k1, ks, alpha, beta = (sym(n, 6) for n in ("k1", "ks", "alpha", "beta"))
    jet = ca.horzcat(*cols, ca.SX.zeros(6, 1))
    gains = ca.vertcat(k1, ks, alpha, beta)
    step = es.controller_step_function(1.0 / rate)
    tau, x_next, e1, e2 = step(eta, nu, jet, x_c, e2_0, gains)
    f_step = ca.Function("step", [eta, nu, *cols, x_c, e2_0, k1, ks, alpha, beta],
                         [tau, x_next, e1, e2],
                         ["eta", "nu", "eta_d", "eta_d_dot", "eta_d_ddot", "eta_d_dddot", "x_c",
                          "e2_0", "k1", "ks", "alpha", "beta"],
                         ["tau", "x_c_next", "e1", "e2"])
    # e2 does not depend on x_c, e2_0 or the higher jet columns: only what (19) captures stays
    _, _, _, e2_init = es.controller_function(eta, nu, jet, ca.SX.zeros(n_state), ca.SX.zeros(6),
                                              ca.vertcat(k1, ca.SX.zeros(18)))
    f_init = ca.Function("e2_0", [eta, nu, cols[0], cols[1], k1], [e2_init],
                         ["eta", "nu", "eta_d", "eta_d_dot", "k1"], ["e2_0"])
    return f_step, f_init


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


def generate_sources(functions, basename: str, real: str = "double",
                     avoid_stack: bool = False) -> dict[str, str]:
    """C source and header text of ``functions`` in one CasADi translation unit.

    Returns ``{"<basename>.c": ..., "<basename>.h": ...}``. ``avoid_stack`` puts CasADi's
    intermediates into the caller's work array ``w`` (sized by ``<fn>_SZ_W``) instead of
    automatic variables. Off by default: measured with gcc 12 -O2 on x86-64, the step's stack
    frame was about 2.5 KB either way (the compiler spills the same values) and the automatic
    variables ran faster (docs/embedded.md).
    """
    if real not in REAL_TYPES:
        raise CodegenError(f"codegen: unknown `real` {real!r}; expected one of "
                           f"{', '.join(REAL_TYPES)}")
    opts = {"with_header": True, "casadi_int": "int", "casadi_real": real,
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


# ----------------------------------------------------------------------------- test vectors
@dataclass
class TestVectors:
    """A recorded closed-loop run and the Python controller's outputs on it.

    Attributes
    ----------
    dt : float
        Sample period (s).
    records : ndarray, shape (N, 54)
        Per sample, the fields of :data:`VECTOR_LAYOUT` (each 6 values): measured eta, nu, the
        desired jet columns 0..3, then the reference tau, e1, e2 of the step at that sample.
    e2_0 : ndarray, shape (6,)
        e2(0) captured from the first sample.
    x_c0 : ndarray, shape (n_state,)
        Controller state before the first step.
    checkpoints : ndarray, shape (N // every, n_state)
        Controller state after samples every-1, 2 every-1, ...
    every : int
    """

    __test__ = False  # not a pytest class

    dt: float
    records: np.ndarray
    e2_0: np.ndarray
    x_c0: np.ndarray
    checkpoints: np.ndarray
    every: int

    @property
    def n_samples(self) -> int:
        return int(self.records.shape[0])

    def field(self, name: str) -> np.ndarray:
        """One (N, 6) column block of :attr:`records` by its :data:`VECTOR_LAYOUT` name."""
        i = VECTOR_LAYOUT.index(name)
        return self.records[:, 6 * i : 6 * i + 6]

    def scales(self) -> np.ndarray:
        """max over samples of ||tau||_inf, ||e1||_inf, ||e2||_inf, and of ||x_c||_inf."""
        s = [float(np.max(np.abs(self.field(n)))) for n in ("tau", "e1", "e2")]
        s.append(float(np.max(np.abs(self.checkpoints)) if self.checkpoints.size else 1.0))
        return np.array(s)

    def write(self, path) -> int:
        """Write the little-endian binary file ``main.c`` reads; returns its size in bytes."""
        n_state = self.x_c0.size
        head = np.array([_FORMAT_VERSION, self.n_samples, 36, 18, n_state, self.every, self.dt,
                         len(self.checkpoints)], dtype="<f8")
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


def _plant_rk4(problem, t, xp, tau, dt):
    """One RK4 step of the plant (1), (3) with tau held over [t, t + dt]."""
    es = problem.error_system

    def rhs(tt, x):
        eta, nu = x[0:6], x[6:12]
        nu_dot = ca.mtimes(es.M_inv, tau - problem.vehicle.n_expr(nu, eta) - es.tau_d(tt, nu))
        return ca.vertcat(ca.mtimes(kin.J_function()(eta), nu), nu_dot)

    k1 = rhs(t, xp)
    k2 = rhs(t + dt / 2, xp + dt / 2 * k1)
    k3 = rhs(t + dt / 2, xp + dt / 2 * k2)
    k4 = rhs(t + dt, xp + dt * k3)
    return xp + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _chunked_accum(one: ca.Function, x0, mapped, fixed, chunk: int, every: int):
    """Run ``one(x, mapped[:, k], fixed) -> (x_next, out_k)`` over the columns of ``mapped``.

    Returns (out (N, n_out), states after samples every-1, 2 every-1, ... (K, n_x), x_final).
    """
    n = mapped.shape[1]
    outs, states = [], []
    cache = {}
    x = np.asarray(x0, float)
    for k in range(0, n, chunk):
        m = min(chunk, n - k)
        if m not in cache:
            cache[m] = one.mapaccum(m)
        X, R = cache[m](x, mapped[:, k : k + m], fixed)
        X, R = np.asarray(X), np.asarray(R)
        outs.append(R.T)
        for j in range(m):
            if (k + j + 1) % every == 0:
                states.append(X[:, j].copy())
        x = X[:, -1]
    return np.vstack(outs), states, x


def record_vectors(problem, rate: float, horizon: float, index: int = 0, real: str = "double",
                   every: int | None = None, chunk: int = 2000) -> TestVectors:
    """Run the sampled-data loop in Python and record the controller's inputs and outputs.

    The controller is ``controller_step_function(1/rate)`` (the Python reference, in double);
    the plant is integrated between samples by one RK4 step with tau held (zero-order hold). The
    run is a ``mapaccum`` of one sample, evaluated in chunks.

    With ``real="float"`` the recorded inputs, the gains and the initial weights are rounded to
    float32 (the values a float controller receives) and the reference outputs are those of the
    double Python controller replayed on exactly these values, so the comparison measures the
    float arithmetic and not the quantisation of the inputs.
    """
    if real not in REAL_TYPES:
        raise CodegenError(f"codegen: unknown `real` {real!r}; expected one of "
                           f"{', '.join(REAL_TYPES)}")
    dt = 1.0 / rate
    n = int(round(horizon * rate))
    if n < 1:
        raise ConfigError(f"codegen: `vectors horizon` {horizon} s gives no sample at {rate} Hz")
    every = every or max(1, min(n, int(round(rate))))
    traj = problem.trajectories[index]
    step, init = c_functions(problem, rate)
    n_state = problem.controller.n_state
    t = ca.SX.sym("t")
    xp = ca.SX.sym("xp", 12)
    xc = ca.SX.sym("xc", n_state)
    par = ca.SX.sym("par", 6 + 24 + traj.n_parameters)
    jet = traj.jet_expr(t, par[30:])
    cols = [jet[:, k] for k in range(4)]
    gains = [par[6 + 6 * i : 12 + 6 * i] for i in range(4)]
    tau, xc_next, e1, e2 = step(xp[0:6], xp[6:12], *cols, xc, par[0:6], *gains)
    xp_next = _plant_rk4(problem, t, xp, tau, dt)
    rec = ca.vertcat(xp, *cols, tau, e1, e2)
    one = ca.Function("sample", [ca.vertcat(xp, xc), t, par], [ca.vertcat(xp_next, xc_next), rec])
    x0 = problem.initial_state(index)
    jet0 = np.asarray(traj.jet_function(0.0, traj.nominal_vector))
    g = problem.gain_vector
    e2_0 = np.asarray(init(x0[0:6], x0[6:12], jet0[:, 0], jet0[:, 1], g[0:6])).ravel()
    p_num = np.concatenate([e2_0, g, np.asarray(traj.nominal_vector, float).ravel()])
    records, states, _ = _chunked_accum(one, x0, (np.arange(n) * dt).reshape(1, n), p_num,
                                        chunk, every)
    x_c0 = x0[12:].copy()
    checkpoints = np.array([s[12:] for s in states]).reshape(-1, n_state)
    if real == "float":
        records, e2_0, x_c0, checkpoints = _float_reference(step, init, records, x_c0, g,
                                                            chunk, every)
    if not np.all(np.isfinite(records)):
        raise CodegenError("codegen: the recorded closed-loop run became non-finite")
    return TestVectors(dt=dt, records=records, e2_0=e2_0, x_c0=x_c0,
                       checkpoints=checkpoints.reshape(-1, n_state), every=every)


def _f32(x) -> np.ndarray:
    return np.asarray(x, float).astype(np.float32).astype(float)


def _float_reference(step, init, records, x_c0, gains, chunk: int, every: int):
    """Reference outputs of the double controller on float32-rounded inputs (see above)."""
    inputs = _f32(records[:, 0:36])
    g = _f32(gains)
    x_c0 = _f32(x_c0)
    e2_0 = np.asarray(init(inputs[0, 0:6], inputs[0, 6:12], inputs[0, 12:18], inputs[0, 18:24],
                           g[0:6])).ravel()
    xc = ca.SX.sym("xc", x_c0.size)
    u = ca.SX.sym("u", 36)
    par = ca.SX.sym("par", 30)
    args = [u[6 * i : 6 * i + 6] for i in range(6)]
    gs = [par[6 + 6 * i : 12 + 6 * i] for i in range(4)]
    tau, xc_next, e1, e2 = step(*args, xc, par[0:6], *gs)
    one = ca.Function("replay", [xc, u, par], [xc_next, ca.vertcat(tau, e1, e2)])
    outs, states, _ = _chunked_accum(one, x_c0, inputs.T.copy(), np.concatenate([e2_0, g]),
                                     chunk, every)
    return (np.hstack([inputs, outs]), e2_0, x_c0,
            np.array(states).reshape(-1, x_c0.size))


# ----------------------------------------------------------------------------- export
@dataclass
class EmbeddedExport:
    """What :func:`export` wrote.

    ``footprint_bytes`` are the ``sizeof`` of the API structs for the chosen scalar type on a
    target with 8-byte pointers (only ``work`` holds pointers); ``./replay`` prints the values
    of the target it runs on. ``operations`` counts the generated step (after ``cse``).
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

    def to_dict(self) -> dict:
        return asdict(self)


def _c_num(value, suffix: str = "") -> str:
    """A C floating literal that round-trips ``value`` (double) exactly."""
    s = f"{float(value):.17g}"
    return s + (".0" if re.fullmatch(r"-?\d+", s) else "") + suffix


def _c_array(values, real: str, per_line: int = 4) -> str:
    suffix = "f" if real == "float" else ""
    items = [_c_num(v, suffix) for v in np.asarray(values, float).ravel()]
    lines = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
    return "{\n    " + ",\n    ".join(lines) + "\n}"


def export(problem, out_dir, *, real: str = "double", rate: float | None = None,
           prefix: str = "auvsym_ctrl", vectors_horizon: float | None = None,
           index: int = 0, avoid_stack: bool = False) -> EmbeddedExport:
    """Write the standalone C controller folder for ``problem``.

    Parameters
    ----------
    problem : auvsym.problem.Problem
    out_dir : path
        Created if missing; files of a previous export are overwritten.
    real : {"double", "float"}
    rate : float, optional
        Controller rate (Hz); default the config's ``simulation.rate``.
    prefix : str
        C identifier prefix of the API (``<prefix>_step``) and of the file names.
    vectors_horizon : float, optional
        Seconds of closed-loop run in the test vectors; default the trajectory horizon.
    index : int
        Which trajectory of the config the vectors fly.
    """
    if real not in REAL_TYPES:
        raise ConfigError(f"codegen: unknown `real` {real!r}; expected one of "
                          f"{', '.join(REAL_TYPES)}")
    if not _PREFIX_RE.match(prefix):
        raise ConfigError(f"codegen: `prefix` must be a C identifier of at most 31 characters; "
                          f"received {prefix!r}")
    rate = float(problem.config.simulation.rate if rate is None else rate)
    horizon = float(problem.trajectories[index].horizon if vectors_horizon is None
                    else vectors_horizon)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    f_step, f_init = c_functions(problem, rate)
    gen = f"{prefix}_gen"
    f_step = _renamed(f_step, f"{prefix}_step_gen")
    f_init = _renamed(f_init, f"{prefix}_e2_0_gen")
    srcs = generate_sources([f_step, f_init], gen, real, avoid_stack)
    sz_step = _header_sizes(srcs[f"{gen}.h"], f"{prefix}_step_gen")
    sz_init = _header_sizes(srcs[f"{gen}.h"], f"{prefix}_e2_0_gen")
    sizes = {k: max(sz_step[k], sz_init[k]) for k in sz_step}
    c = problem.controller
    rb = 4 if real == "float" else 8
    ptr = 8
    iw_bytes = -(-max(1, sizes["SZ_IW"]) * 4 // rb) * rb  # padded to the alignment of w
    work_bytes = (sizes["SZ_ARG"] + sizes["SZ_RES"]) * ptr + iw_bytes + max(1, sizes["SZ_W"]) * rb
    work_bytes = -(-work_bytes // ptr) * ptr  # sizeof rounds up to the pointer alignment
    footprint = {"state": (2 * c.n_state + 6) * rb + 2 * 4,
                 "params": 24 * rb, "input": 36 * rb, "output": 18 * rb,
                 "work": work_bytes, "work_w_only": sizes["SZ_W"] * rb}
    subst = _substitutions(problem, prefix, real, rate, sizes, gen)
    files = {
        f"{gen}.c": srcs[f"{gen}.c"],
        f"{gen}.h": srcs[f"{gen}.h"],
        f"{prefix}.h": Template(API_H).substitute(subst),
        f"{prefix}.c": Template(API_C).substitute(subst),
        "main.c": Template(MAIN_C).substitute(subst),
        "Makefile": Template(MAKEFILE).substitute(subst),
    }
    vectors = record_vectors(problem, rate, horizon, index=index, real=real)
    ops = operation_count(f_step)
    info = {"samples": vectors.n_samples, "horizon_s": horizon, "every": vectors.every,
            "trajectory": problem.trajectories[index].name, "tolerance": REAL_TYPES[real]}
    subst_readme = dict(subst, N_SAMPLES=str(vectors.n_samples), HORIZON=f"{horizon:g}",
                        TRAJ=problem.trajectories[index].name, OPS=str(ops["total"]),
                        OPS_DETAIL=", ".join(f"{k} {v}" for k, v in ops.items() if k != "total"),
                        FP_STATE=str(footprint["state"]), FP_WORK=str(footprint["work"]),
                        FP_PARAMS=str(footprint["params"]),
                        GATE_NAME="run-scale" if real == "float" else "per-sample")
    files["README.md"] = Template(README).substitute(subst_readme)
    for name, text in files.items():
        (out / name).write_text(text)
    info["bytes"] = vectors.write(out / "vectors.bin")
    sha = hashlib.sha256("".join(files[k] for k in sorted(files)).encode()).hexdigest()
    result = EmbeddedExport(out_dir=str(out), prefix=prefix, real=real, rate_hz=rate,
                            files=sorted([*files, "vectors.bin", "manifest.json"]),
                            n_state=c.n_state, sizes=sizes, footprint_bytes=footprint,
                            operations=ops, vectors=info, source_sha256=sha)
    manifest = dict(result.to_dict(), casadi_version=ca.__version__, cflags=CFLAGS)
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return result


def _renamed(f: ca.Function, name: str, cse: bool = True) -> ca.Function:
    """The same SX Function under another C name, with common subexpressions merged."""
    ins = f.sx_in()
    outs = f.call(ins)
    if cse:
        outs = ca.cse(outs)
    return ca.Function(name, ins, outs, f.name_in(), f.name_out())


def _substitutions(problem, prefix: str, real: str, rate: float, sizes, gen: str) -> dict:
    c = problem.controller
    f = "f" if real == "float" else ""
    x_c0 = c.pack_state(problem.W_hat0, problem.V_hat0, np.zeros(6))
    g = problem.gains
    return {
        "P": prefix, "PU": prefix.upper(), "GEN": gen, "REAL": real,
        "COS": "cos" + f, "FABS": "fabs" + f,
        "N_STATE": str(c.n_state), "N_W": str(c.n_W), "N_V": str(c.n_V),
        "N_HIDDEN": str(c.hidden),
        "SZ_ARG": str(sizes["SZ_ARG"]), "SZ_RES": str(sizes["SZ_RES"]),
        "SZ_IW": str(sizes["SZ_IW"]), "SZ_W": str(sizes["SZ_W"]),
        "RATE": _c_num(rate), "DT": _c_num(1.0 / rate),
        "COS_MIN": _c_num(problem.cos_min),
        "TOL": f"{REAL_TYPES[real]:g}", "CFLAGS": CFLAGS,
        "GATE": "1" if real == "float" else "0",
        "X_C0": _c_array(x_c0, real),
        "K1": _c_array(g["k1"], real, 6), "KS": _c_array(g["ks"], real, 6),
        "ALPHA": _c_array(g["alpha"], real, 6), "BETA": _c_array(g["beta"], real, 6),
        "W_B": _c_num(c.W_B), "V_B": _c_num(c.V_B),
    }


# ----------------------------------------------------------------------------- build
def find_cc(cc: str | None = None) -> str:
    """Path of the C compiler (``cc`` argument, else cc, gcc, clang on PATH)."""
    for name in ([cc] if cc else ["cc", "gcc", "clang"]):
        path = shutil.which(name)
        if path:
            return path
    raise CodegenError("codegen: no C compiler found (looked for "
                       f"{cc or 'cc, gcc, clang'} on PATH); install gcc or pass --cc")


def build(out_dir, target: str = "test", cc: str | None = None,
          timeout: float = 600.0) -> subprocess.CompletedProcess:
    """Run ``make -C out_dir target``; raise :class:`CodegenError` with its output on failure."""
    compiler = find_cc(cc)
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


# ----------------------------------------------------------------------------- C templates
