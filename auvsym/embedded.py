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
        f"{prefix}.h": Template(_API_H).substitute(subst),
        f"{prefix}.c": Template(_API_C).substitute(subst),
        "main.c": Template(_MAIN_C).substitute(subst),
        "Makefile": Template(_MAKEFILE).substitute(subst),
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
    files["README.md"] = Template(_README).substitute(subst_readme)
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
_API_H = r"""/* ${P}.h -- RISE + NN controller of Fischer, Bhasin & Dixon,
 * discrete time at ${RATE} Hz. Generated by auvsym codegen.
 * C99, no dynamic memory: the caller owns every struct below.
 *
 * Per sample:  ${P}_step(&state, &params, &input, &output, &work)
 *   tau = W_hat^T sigma(V_hat^T gamma_d) + (ks + 1)(e2 - e2(0)) + v          (18), (19)
 *   then v, W_hat, V_hat advance by one explicit Euler step of (20), (22), (23) over
 *   dt = ${DT} s and W_hat, V_hat are projected radially onto ||.||_F^2 <= W_B, V_B.
 * tau is meant to be applied (held) until the next sample.
 */
#ifndef ${PU}_H
#define ${PU}_H

#ifdef __cplusplus
extern "C" {
#endif

typedef ${REAL} ${P}_real;

/* ---- sizes ------------------------------------------------------------------------ */
#define ${PU}_N_DOF 6  /* eta, nu, tau, e1, e2, each gain */
#define ${PU}_N_HIDDEN ${N_HIDDEN}  /* N2 */
#define ${PU}_N_W ${N_W}  /* (N2 + 1) x 6 entries of W_hat */
#define ${PU}_N_V ${N_V}  /* 19 x N2 entries of V_hat */
#define ${PU}_N_STATE ${N_STATE}  /* x_c = [vec W_hat; vec V_hat; v] */
#define ${PU}_OFFSET_W 0  /* column-major vec, as auvsym pack_state */
#define ${PU}_OFFSET_V ${PU}_N_W
#define ${PU}_OFFSET_v (${PU}_N_W + ${PU}_N_V)
/* work sizes of the generated functions (maximum of step and e2(0), from ${GEN}.h)  */
#define ${PU}_SZ_ARG ${SZ_ARG}
#define ${PU}_SZ_RES ${SZ_RES}
#define ${PU}_SZ_IW ${SZ_IW}
#define ${PU}_SZ_W ${SZ_W}
#define ${PU}_SZ_IW_ALLOC (${PU}_SZ_IW > 0 ? ${PU}_SZ_IW : 1)
#define ${PU}_SZ_W_ALLOC (${PU}_SZ_W > 0 ? ${PU}_SZ_W : 1)
/* baked-in constants */
#define ${PU}_RATE_HZ ${RATE}
#define ${PU}_DT ${DT}
#define ${PU}_COS_MIN ${COS_MIN}     /* |cos(theta)| below this: J is singular  */
#define ${PU}_W_B ${W_B}
#define ${PU}_V_B ${V_B}

/* ---- status codes ------------------------------------------------------------------ */
#define ${PU}_OK 0
#define ${PU}_ERR_NULL (-1)        /* a NULL pointer argument                               */
#define ${PU}_ERR_NOT_INIT (-2)    /* ${P}_step before ${P}_init                           */
#define ${PU}_ERR_NONFINITE (-3)   /* an input or a gain is NaN or infinite                 */
#define ${PU}_ERR_SINGULAR (-4)    /* |cos(theta)| < ${PU}_COS_MIN: J(eta) not invertible  */
#define ${PU}_ERR_NUMERIC (-5)     /* the result is not finite                              */

/* ---- structs ----------------------------------------------------------------------- */
/* RISE gains (diagonal matrices as 6-vectors). Gamma1, Gamma2, W_B, V_B are baked in.      */
typedef struct {
    ${P}_real k1[6];
    ${P}_real ks[6];
    ${P}_real alpha[6];
    ${P}_real beta[6];
} ${P}_params;

/* One sample: measurements and the desired trajectory with its first three derivatives.   */
typedef struct {
    ${P}_real eta[6];          /* [x y z phi theta psi], earth frame [m, rad]              */
    ${P}_real nu[6];           /* [u v w p q r], body frame [m/s, rad/s]                   */
    ${P}_real eta_d[6];        /* desired eta                                               */
    ${P}_real eta_d_dot[6];    /* d/dt eta_d                                                */
    ${P}_real eta_d_ddot[6];   /* d^2/dt^2 eta_d                                            */
    ${P}_real eta_d_dddot[6];  /* d^3/dt^3 eta_d                                            */
} ${P}_input;

typedef struct {
    ${P}_real tau[6];          /* body-frame force/moment to apply [N, N m]                */
    ${P}_real e1[6];           /* eta_d - eta (5)                                           */
    ${P}_real e2[6];           /* nu_d - nu (8)                                             */
} ${P}_output;

/* Controller state, double-buffered so that a failed step leaves it unchanged.             */
typedef struct {
    ${P}_real x_c[2][${PU}_N_STATE];
    ${P}_real e2_0[6];         /* e2(0), captured by ${P}_init                            */
    int active;                /* which x_c buffer is current                               */
    int initialized;
} ${P}_state;

/* Work memory of the generated code; contents need not persist between calls.              */
typedef struct {
    const ${P}_real *arg[${PU}_SZ_ARG];
    ${P}_real *res[${PU}_SZ_RES];
    int iw[${PU}_SZ_IW_ALLOC];
    ${P}_real w[${PU}_SZ_W_ALLOC];
} ${P}_work;

/* ---- API --------------------------------------------------------------------------- */
/* The gains of the config the code was generated from. */
void ${P}_params_default(${P}_params *params);
/* W_hat(0), V_hat(0) of the config, v = 0; clears e2(0) and the initialized flag. */
void ${P}_state_reset(${P}_state *state);
/* Capture e2(0) from the first measurement (19). Uses eta, nu, eta_d, eta_d_dot. */
int ${P}_init(${P}_state *state, const ${P}_params *params, const ${P}_input *input,
              ${P}_work *work);
/* One controller sample. On a nonzero status the state is unchanged; output is written only
 * for ${PU}_OK (and holds the non-finite result for ${PU}_ERR_NUMERIC). */
int ${P}_step(${P}_state *state, const ${P}_params *params, const ${P}_input *input,
              ${P}_output *output, ${P}_work *work);
/* The current x_c = [vec W_hat; vec V_hat; v] (${PU}_N_STATE values). */
const ${P}_real *${P}_state_x_c(const ${P}_state *state);
/* A short constant description of a status code. */
const char *${P}_status_name(int status);

#ifdef __cplusplus
} /* extern "C" */
#endif
#endif /* ${PU}_H */
"""

_API_C = r"""/* ${P}.c -- hand-written API over the CasADi-generated ${GEN}.c. Only libm is used. */
#include <math.h>

#include "${P}.h"
#include "${GEN}.h"

/* The buffers of ${P}.h must fit the generated code (C99 compile-time check). */
typedef char ${P}_check_arg[(${PU}_SZ_ARG >= ${P}_step_gen_SZ_ARG
                             && ${PU}_SZ_ARG >= ${P}_e2_0_gen_SZ_ARG) ? 1 : -1];
typedef char ${P}_check_res[(${PU}_SZ_RES >= ${P}_step_gen_SZ_RES
                             && ${PU}_SZ_RES >= ${P}_e2_0_gen_SZ_RES) ? 1 : -1];
typedef char ${P}_check_iw[(${PU}_SZ_IW_ALLOC >= ${P}_step_gen_SZ_IW
                            && ${PU}_SZ_IW_ALLOC >= ${P}_e2_0_gen_SZ_IW) ? 1 : -1];
typedef char ${P}_check_w[(${PU}_SZ_W_ALLOC >= ${P}_step_gen_SZ_W
                           && ${PU}_SZ_W_ALLOC >= ${P}_e2_0_gen_SZ_W) ? 1 : -1];

static const ${P}_real ${P}_x_c0[${PU}_N_STATE] = ${X_C0};
static const ${P}_real ${P}_k1_0[6] = ${K1};
static const ${P}_real ${P}_ks_0[6] = ${KS};
static const ${P}_real ${P}_alpha_0[6] = ${ALPHA};
static const ${P}_real ${P}_beta_0[6] = ${BETA};

static int all_finite(const ${P}_real *x, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) {
            return 0;
        }
    }
    return 1;
}

static int params_finite(const ${P}_params *p)
{
    return all_finite(p->k1, 6) && all_finite(p->ks, 6) && all_finite(p->alpha, 6)
        && all_finite(p->beta, 6);
}

static int check_input(const ${P}_input *in, int n_jet)
{
    if (!all_finite(in->eta, 6) || !all_finite(in->nu, 6) || !all_finite(in->eta_d, 6)
        || !all_finite(in->eta_d_dot, 6)) {
        return ${PU}_ERR_NONFINITE;
    }
    if (n_jet > 2 && (!all_finite(in->eta_d_ddot, 6) || !all_finite(in->eta_d_dddot, 6))) {
        return ${PU}_ERR_NONFINITE;
    }
    if (${FABS}(${COS}(in->eta[4])) < (${P}_real)${PU}_COS_MIN) {
        return ${PU}_ERR_SINGULAR;
    }
    return ${PU}_OK;
}

void ${P}_params_default(${P}_params *params)
{
    int i;
    if (!params) {
        return;
    }
    for (i = 0; i < 6; ++i) {
        params->k1[i] = ${P}_k1_0[i];
        params->ks[i] = ${P}_ks_0[i];
        params->alpha[i] = ${P}_alpha_0[i];
        params->beta[i] = ${P}_beta_0[i];
    }
}

void ${P}_state_reset(${P}_state *state)
{
    int i;
    if (!state) {
        return;
    }
    for (i = 0; i < ${PU}_N_STATE; ++i) {
        state->x_c[0][i] = ${P}_x_c0[i];
        state->x_c[1][i] = ${P}_x_c0[i];
    }
    for (i = 0; i < 6; ++i) {
        state->e2_0[i] = 0;
    }
    state->active = 0;
    state->initialized = 0;
}

const ${P}_real *${P}_state_x_c(const ${P}_state *state)
{
    return state ? state->x_c[state->active & 1] : 0;
}

int ${P}_init(${P}_state *state, const ${P}_params *params, const ${P}_input *input,
              ${P}_work *work)
{
    ${P}_real e2_0[6];
    int status, i;
    if (!state || !params || !input || !work) {
        return ${PU}_ERR_NULL;
    }
    if (!params_finite(params)) {
        return ${PU}_ERR_NONFINITE;
    }
    status = check_input(input, 2);
    if (status != ${PU}_OK) {
        return status;
    }
    work->arg[0] = input->eta;
    work->arg[1] = input->nu;
    work->arg[2] = input->eta_d;
    work->arg[3] = input->eta_d_dot;
    work->arg[4] = params->k1;
    work->res[0] = e2_0;
    if (${P}_e2_0_gen(work->arg, work->res, work->iw, work->w, 0) != 0 || !all_finite(e2_0, 6)) {
        return ${PU}_ERR_NUMERIC;
    }
    for (i = 0; i < 6; ++i) {
        state->e2_0[i] = e2_0[i];
    }
    state->initialized = 1;
    return ${PU}_OK;
}

int ${P}_step(${P}_state *state, const ${P}_params *params, const ${P}_input *input,
              ${P}_output *output, ${P}_work *work)
{
    int status, cur;
    ${P}_real *next;
    if (!state || !params || !input || !output || !work) {
        return ${PU}_ERR_NULL;
    }
    if (!state->initialized) {
        return ${PU}_ERR_NOT_INIT;
    }
    if (!params_finite(params)) {
        return ${PU}_ERR_NONFINITE;
    }
    status = check_input(input, 4);
    if (status != ${PU}_OK) {
        return status;
    }
    cur = state->active & 1;
    next = state->x_c[1 - cur];
    work->arg[0] = input->eta;
    work->arg[1] = input->nu;
    work->arg[2] = input->eta_d;
    work->arg[3] = input->eta_d_dot;
    work->arg[4] = input->eta_d_ddot;
    work->arg[5] = input->eta_d_dddot;
    work->arg[6] = state->x_c[cur];
    work->arg[7] = state->e2_0;
    work->arg[8] = params->k1;
    work->arg[9] = params->ks;
    work->arg[10] = params->alpha;
    work->arg[11] = params->beta;
    work->res[0] = output->tau;
    work->res[1] = next;
    work->res[2] = output->e1;
    work->res[3] = output->e2;
    if (${P}_step_gen(work->arg, work->res, work->iw, work->w, 0) != 0) {
        return ${PU}_ERR_NUMERIC;
    }
    if (!all_finite(output->tau, 6) || !all_finite(next, ${PU}_N_STATE)) {
        return ${PU}_ERR_NUMERIC;
    }
    state->active = 1 - cur;
    return ${PU}_OK;
}

const char *${P}_status_name(int status)
{
    switch (status) {
    case ${PU}_OK: return "ok";
    case ${PU}_ERR_NULL: return "null pointer argument";
    case ${PU}_ERR_NOT_INIT: return "step before init";
    case ${PU}_ERR_NONFINITE: return "non-finite input or gain";
    case ${PU}_ERR_SINGULAR: return "|cos(theta)| below cos_min: J(eta) singular";
    case ${PU}_ERR_NUMERIC: return "non-finite result";
    default: return "unknown status";
    }
}
"""

_MAIN_C = r"""/* main.c -- replay the recorded inputs of vectors.bin through ${P}_step and compare
 * with the Python controller's outputs. Host-side example: it uses stdio; the controller does not.
 *
 * usage: ./replay [vectors.bin [tolerance]]      exit status 0 when every error <= tolerance
 * Errors of a vector c against its reference r, for tau, e1, e2 at every sample and for x_c
 * at every checkpoint (once per second of run), maximised over the run:
 *   per sample  ||c - r||_inf / max(||r||_inf, 1e-6 S),  S = max over the run of ||r||_inf
 *   run scale   ||c - r||_inf / S
 * The gate (REPLAY_GATE) is the per-sample error in double and the run-scale error in float:
 * in float, e2 = nu_d - nu loses digits by cancellation when e2 is small next to nu, which a
 * per-sample relative error amplifies by ||nu|| / ||e2|| (it is reported beside the gate).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "${P}.h"

#ifndef REPLAY_TOL
#define REPLAY_TOL ${TOL}
#endif
#ifndef REPLAY_GATE
#define REPLAY_GATE ${GATE} /* 0: per-sample relative error, 1: run-scale error */
#endif

#define N_REC 54

static ${P}_state state;
static ${P}_params params;
static ${P}_work work;
static double rec[N_REC];
static double xref[${PU}_N_STATE];

/* Vectors come from a file, or, on a target without one, from an array compiled in with
 *   xxd -i vectors.bin > vectors_bin.h;  cc ... -DREPLAY_VECTORS_H='"vectors_bin.h"'
 * (xxd names it vectors_bin / vectors_bin_len). The file is little-endian IEEE-754. */
#ifdef REPLAY_VECTORS_H
#include REPLAY_VECTORS_H
#endif

typedef struct {
    FILE *file;
    const unsigned char *mem;
    size_t len, pos;
} source;

static int src_read(source *s, void *dst, size_t bytes)
{
    if (s->mem) {
        if (s->len - s->pos < bytes) {
            return 0;
        }
        memcpy(dst, s->mem + s->pos, bytes);
        s->pos += bytes;
        return 1;
    }
    return fread(dst, 1, bytes, s->file) == bytes;
}

static void src_close(source *s)
{
    if (s->file) {
        fclose(s->file);
    }
}

static int read_doubles(source *f, double *x, size_t n)
{
    return src_read(f, x, n * sizeof(double));
}

/* per-sample relative error; *abs_err receives ||c - r||_inf */
static double rel_err(const ${P}_real *c, const double *r, int n, double scale,
                      double *abs_err)
{
    double num = 0.0, den = 0.0;
    int i;
    for (i = 0; i < n; ++i) {
        double d = fabs((double)c[i] - r[i]);
        if (!(d <= num)) {
            num = d; /* also catches NaN */
        }
        if (fabs(r[i]) > den) {
            den = fabs(r[i]);
        }
    }
    if (den < 1e-6 * scale) {
        den = 1e-6 * scale;
    }
    if (den <= 0.0) {
        den = 1.0;
    }
    if (abs_err) {
        *abs_err = num;
    }
    return num / den;
}

static void to_real(${P}_real *dst, const double *src)
{
    int i;
    for (i = 0; i < 6; ++i) {
        dst[i] = (${P}_real)src[i];
    }
}

static int error_contract(const ${P}_input *good)
{
    /* non-finite input, singular attitude and missing init: error code, state unchanged */
    static ${P}_state saved;
    ${P}_input bad;
    ${P}_output out;
    int failures = 0, status, i;
    const int cases = 3;
    int c;
    saved = state;
    for (c = 0; c < cases; ++c) {
        bad = *good;
        if (c == 0) {
            bad.nu[2] = (${P}_real)NAN;
        } else if (c == 1) {
            bad.eta_d_dddot[5] = (${P}_real)INFINITY;
        } else {
            bad.eta[4] = (${P}_real)1.5707963267948966;
        }
        status = ${P}_step(&state, &params, &bad, &out, &work);
        if (status == ${PU}_OK) {
            printf("FAIL error contract case %d: status ok\n", c);
            ++failures;
        }
        for (i = 0; i < ${PU}_N_STATE; ++i) {
            if (${P}_state_x_c(&state)[i] != ${P}_state_x_c(&saved)[i]) {
                printf("FAIL error contract case %d: state changed\n", c);
                ++failures;
                break;
            }
        }
        printf("error contract case %d: %s\n", c, ${P}_status_name(status));
    }
    {
        static ${P}_state fresh;
        ${P}_state_reset(&fresh);
        status = ${P}_step(&fresh, &params, good, &out, &work);
        if (status != ${PU}_ERR_NOT_INIT) {
            printf("FAIL step before init returned %d\n", status);
            ++failures;
        }
    }
    return failures;
}

int main(int argc, char **argv)
{
    const char *path = argc > 1 ? argv[1] : "vectors.bin";
    double tol = argc > 2 ? strtod(argv[2], NULL) : REPLAY_TOL;
    double head[8], scales[4], e2_0_ref[6], x_c0[${PU}_N_STATE];
    double err_max[4] = {0.0, 0.0, 0.0, 0.0}, abs_max[4] = {0.0, 0.0, 0.0, 0.0};
    long err_at[4] = {0, 0, 0, 0};
    const char *names[4] = {"tau", "e1", "e2", "x_c"};
    char magic[8];
    long n, k, every, n_check = 0;
    ${P}_input in;
    ${P}_output out;
    int status, q, failures = 0;
    source src = {0, 0, 0, 0}, *f = &src;
#ifdef REPLAY_VECTORS_H
    if (argc < 2) {
        src.mem = vectors_bin;
        src.len = vectors_bin_len;
        path = "(compiled-in vectors)";
    }
#endif
    if (!src.mem) {
        src.file = fopen(path, "rb");
        if (!src.file) {
            printf("cannot open %s\n", path);
            return 2;
        }
    }
    if (!src_read(f, magic, 8) || memcmp(magic, "AUVSYMV1", 8) != 0 || !read_doubles(f, head, 8)
        || head[0] != 1.0 || head[2] != 36.0 || head[3] != 18.0
        || head[4] != (double)${PU}_N_STATE) {
        printf("%s: not a vector file for this controller (n_state %d)\n", path, ${PU}_N_STATE);
        src_close(f);
        return 2;
    }
    if (fabs(head[6] - ${PU}_DT) > 1e-12 * ${PU}_DT) {
        printf("%s: recorded at dt = %g s, this controller runs at dt = %g s\n", path, head[6],
               ${PU}_DT);
        src_close(f);
        return 2;
    }
    n = (long)head[1];
    every = (long)head[5];
    if (!read_doubles(f, scales, 4) || !read_doubles(f, e2_0_ref, 6)
        || !read_doubles(f, x_c0, ${PU}_N_STATE)) {
        printf("%s: truncated\n", path);
        src_close(f);
        return 2;
    }
    ${P}_params_default(&params);
    ${P}_state_reset(&state);
    if (rel_err(${P}_state_x_c(&state), x_c0, ${PU}_N_STATE, 1.0, NULL) > tol) {
        printf("FAIL x_c(0) of ${P}_state_reset differs from the vectors\n");
        ++failures;
    }
    for (k = 0; k < n; ++k) {
        if (!read_doubles(f, rec, N_REC)) {
            printf("%s: truncated at sample %ld\n", path, k);
            src_close(f);
            return 2;
        }
        to_real(in.eta, rec + 0);
        to_real(in.nu, rec + 6);
        to_real(in.eta_d, rec + 12);
        to_real(in.eta_d_dot, rec + 18);
        to_real(in.eta_d_ddot, rec + 24);
        to_real(in.eta_d_dddot, rec + 30);
        if (k == 0) {
            status = ${P}_init(&state, &params, &in, &work);
            if (status != ${PU}_OK) {
                printf("FAIL init: %s\n", ${P}_status_name(status));
                src_close(f);
                return 1;
            }
            if (rel_err(state.e2_0, e2_0_ref, 6, scales[2], NULL) > tol) {
                printf("FAIL e2(0) differs from the vectors\n");
                ++failures;
            }
        }
        status = ${P}_step(&state, &params, &in, &out, &work);
        if (status != ${PU}_OK) {
            printf("FAIL step %ld: %s\n", k, ${P}_status_name(status));
            src_close(f);
            return 1;
        }
        for (q = 0; q < 3; ++q) {
            const ${P}_real *c = q == 0 ? out.tau : q == 1 ? out.e1 : out.e2;
            double a, e = rel_err(c, rec + 36 + 6 * q, 6, scales[q], &a);
            if (!(e <= err_max[q])) {
                err_max[q] = e;
                err_at[q] = k;
            }
            if (!(a <= abs_max[q])) {
                abs_max[q] = a;
            }
        }
        if ((k + 1) % every == 0 && n_check < (long)head[7]) {
            double a, e;
            if (!read_doubles(f, xref, ${PU}_N_STATE)) {
                printf("%s: truncated at checkpoint %ld\n", path, n_check);
                src_close(f);
                return 2;
            }
            e = rel_err(${P}_state_x_c(&state), xref, ${PU}_N_STATE, scales[3], &a);
            if (!(e <= err_max[3])) {
                err_max[3] = e;
                err_at[3] = k;
            }
            if (!(a <= abs_max[3])) {
                abs_max[3] = a;
            }
            ++n_check;
        }
    }
    src_close(f);
    printf("footprint (sizeof, bytes): state %lu, params %lu, input %lu, output %lu, work %lu\n",
           (unsigned long)sizeof(${P}_state), (unsigned long)sizeof(${P}_params),
           (unsigned long)sizeof(${P}_input), (unsigned long)sizeof(${P}_output),
           (unsigned long)sizeof(${P}_work));
    printf("${P} (${REAL}, %g Hz): %ld samples, %ld state checkpoints, tolerance %g on the %s "
           "error\n", ${PU}_RATE_HZ, n, n_check, tol, REPLAY_GATE ? "run-scale" : "per-sample");
    printf("  %-4s %12s %10s %12s %12s\n", "", "per-sample", "at sample", "run-scale",
           "scale S");
    for (q = 0; q < 4; ++q) {
        double run = abs_max[q] / (scales[q] > 0.0 ? scales[q] : 1.0);
        double gate = REPLAY_GATE ? run : err_max[q];
        int ok = gate <= tol && run <= tol;
        printf("  %-4s %12.3e %10ld %12.3e %12.4e  %s\n", names[q], err_max[q], err_at[q], run,
               scales[q], ok ? "ok" : "FAIL");
        failures += !ok;
    }
    if (n > 0) {
        failures += error_contract(&in);
    }
    printf("%s\n", failures ? "FAIL" : "PASS");
    return failures ? 1 : 0;
}
"""

_MAKEFILE = r"""# Makefile for the ${P} controller (generated by auvsym codegen).
#   make            build the library objects and ./replay
#   make test       replay vectors.bin and compare with the Python controller
#   make symbols    list undefined symbols of the controller objects (only libm expected)
#   make sanitize   build and replay under -fsanitize=address,undefined
#   make valgrind   replay under valgrind memcheck (if installed)
CFLAGS = ${CFLAGS}
LDLIBS = -lm
OBJS = ${GEN}.o ${P}.o
SAN = -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all -g

.PHONY: all test symbols sanitize valgrind clean

all: replay

${GEN}.o: ${GEN}.c ${GEN}.h
	$$(CC) $$(CFLAGS) -c -o $$@ ${GEN}.c

${P}.o: ${P}.c ${P}.h ${GEN}.h
	$$(CC) $$(CFLAGS) -c -o $$@ ${P}.c

main.o: main.c ${P}.h
	$$(CC) $$(CFLAGS) -c -o $$@ main.c

replay: main.o $$(OBJS)
	$$(CC) $$(CFLAGS) $$(LDFLAGS) -o $$@ main.o $$(OBJS) $$(LDLIBS)

test: replay
	./replay vectors.bin

symbols: $$(OBJS)
	nm -u $$(OBJS)

replay-san: main.c ${P}.c ${GEN}.c ${P}.h ${GEN}.h
	$$(CC) $$(CFLAGS) $$(SAN) -o $$@ main.c ${P}.c ${GEN}.c $$(LDLIBS)

sanitize: replay-san
	ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 ./replay-san vectors.bin

valgrind: replay
	valgrind --tool=memcheck --error-exitcode=3 --leak-check=full ./replay vectors.bin

clean:
	rm -f $$(OBJS) main.o replay replay-san
"""

_README = r"""# ${P}: standalone C controller (generated by `auvsym codegen`)

The RISE + NN controller of Fischer, Bhasin & Dixon, discrete time at ${RATE} Hz
(dt = ${DT} s), scalar type `${REAL}`. C99, no dynamic memory, no libc beyond libm in the
controller objects (`${GEN}.o`, `${P}.o`).

| file | what |
|---|---|
| `${GEN}.c`, `${GEN}.h` | CasADi-generated step and e2(0) functions (`casadi_int` = int) |
| `${P}.h`, `${P}.c` | the API: structs, `${P}_init`, `${P}_step`, sizes as macros |
| `main.c` | host example: replays `vectors.bin`, compares with the Python controller |
| `vectors.bin` | ${N_SAMPLES} samples (${HORIZON} s of `${TRAJ}`) recorded from Python |
| `manifest.json` | sizes, footprint, operation count, source hash, CasADi version, flags |

## Use
```c
static ${P}_state st; static ${P}_params par; static ${P}_work wk;
${P}_input in; ${P}_output out;
${P}_params_default(&par);            /* or set the gains yourself */
${P}_state_reset(&st);                /* W_hat(0), V_hat(0), v = 0 */
/* fill in.eta, in.nu, in.eta_d and its first three derivatives at the first sample */
${P}_init(&st, &par, &in, &wk);       /* captures e2(0) */
/* then at every sample: */
if (${P}_step(&st, &par, &in, &out, &wk) == ${PU}_OK) { /* apply out.tau until the next sample */ }
```
Discrete-time rule: tau from the state at the sample (zero-order hold); v, W_hat, V_hat advance
by one explicit Euler step; then W_hat, V_hat are projected radially onto their balls.
A nonzero status (NULL pointer, step before init, non-finite input or gain, |cos(theta)| <
${COS_MIN}, non-finite result) leaves the state unchanged.

Memory: state ${FP_STATE} B, params ${FP_PARAMS} B, work ${FP_WORK} B (all caller-owned).
Operations per step: ${OPS} (${OPS_DETAIL}).

The generated step keeps its intermediates in automatic variables: budget its stack frame
(about 2.5 KB in double with gcc 12 -O2 on x86-64; measure yours with `-fstack-usage`).

## Tests
`make test` builds with `${CFLAGS}` and replays the vectors. For tau, e1, e2 at every sample
and x_c once per second it prints the per-sample relative error
`||c - r||_inf / max(||r||_inf, 1e-6 S)` and the run-scale error `||c - r||_inf / S`
(S: the run's largest `||r||_inf`); the gate is ${TOL} on the
`${GATE_NAME}` error. It then checks that NaN/Inf inputs and a singular attitude return an
error code with the state unchanged. `make symbols`, `make sanitize`, `make valgrind`: see the
Makefile. Without a file system: `xxd -i vectors.bin > vectors_bin.h` and build `main.c` with
`-DREPLAY_VECTORS_H='"vectors_bin.h"'`; `./replay` without arguments reads the compiled-in
array (regenerate with `--vectors-seconds 1` to keep it small).
"""
