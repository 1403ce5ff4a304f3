"""The standalone C export (`auvsym codegen`): signature, sources, vectors, and the built folder.

Tests marked ``needs_cc`` build the generated folder with the system C compiler and run its
``make test`` (the replay of vectors recorded from the Python controller). The default run uses
2 s of the paper scenario at 1 kHz; the full 100 s runs under ``-m slow``.
"""

import copy
import re
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest
import yaml
from helpers import PAPER_CONFIG

import auvsym
from auvsym._casadi.compile_cache import find_compiler
from auvsym.config.schema import rise_section
from auvsym.control.rise_nn import GAINS
from auvsym.errors import CodegenError, ConfigError
from auvsym.export import embedded
from auvsym.model import actuation as act
from auvsym.sim.reference_numpy import NumpyClosedLoop, _J_inv

pytestmark = pytest.mark.e2e

CC = find_compiler()


def needs_cc(test):
    """Marked ``needs_cc`` and skipped when find_compiler finds none (AUVSYM_CC, CC, cc, ...)."""
    skip = pytest.mark.skipif(CC is None, reason="no C compiler (AUVSYM_CC, CC, cc, gcc, clang)")
    return pytest.mark.needs_cc(skip(test))


#: What the controller objects may leave undefined: libm (C99) and gcc's sincos fusion, which
#: glibc and newlib libm provide.
LIBM = {"sin", "cos", "tan", "tanh", "exp", "log", "sqrt", "pow", "fabs", "fmax", "fmin",
        "sincos", "atan2", "floor", "ceil"}


@pytest.fixture(scope="module")
def problem():
    return auvsym.build_problem(PAPER_CONFIG)


@pytest.fixture(scope="module")
def short_vectors(problem):
    return embedded.record_vectors(problem, 1000.0, 0.2)


def _folder(problem, tmp_path_factory, real, seconds=2.0):
    out = tmp_path_factory.mktemp(f"c_{real}")
    res = embedded.export(problem, out, real=real, vectors_horizon=seconds)
    return out, res


@pytest.fixture(scope="module")
def double_folder(problem, tmp_path_factory):
    return _folder(problem, tmp_path_factory, "double")


@pytest.fixture(scope="module")
def float_folder(problem, tmp_path_factory):
    return _folder(problem, tmp_path_factory, "float")


def _make(folder, *targets, env=None):
    proc = subprocess.run(["make", "-C", str(folder), *targets], capture_output=True, text=True,
                          timeout=600, env=env)
    return proc


def _make_ok(folder, *targets):
    """``make -C folder targets``, asserted to succeed; (process, replay error table)."""
    proc = _make(folder, *targets)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc, _errors(proc.stdout)


def _errors(stdout: str) -> dict[str, tuple[float, float]]:
    """(per-sample, run-scale) max errors by quantity from the replay's table."""
    out = {}
    for m in re.finditer(r"^\s+(tau|e1|e2|u|scale|x_c)\s+(\S+)\s+\d+\s+(\S+)", stdout, re.M):
        out[m.group(1)] = (float(m.group(2)), float(m.group(3)))
    return out


def _undefined(folder) -> set[str]:
    objs = sorted(str(p) for p in folder.glob("*.o") if p.name != "main.o")
    proc = subprocess.run(["nm", "-u", *objs], capture_output=True, text=True, check=True)
    return {ln.split()[-1] for ln in proc.stdout.splitlines() if ln.strip().startswith("U ")}


# ----------------------------------------------------------------------------- no compiler
def _numpy_step(ref, eta, nu, jet, x_c, e2_0, dt):
    """One sample of the discrete RISE-NN controller in plain numpy, written from the paper's
    (5), (8), (18)-(23) and the docstring of ``RiseNN.step`` (isotropic gains: the unprojected
    explicit Euler step, then the radial projection onto ||W||_F^2 <= W_B, ||V||_F^2 <= V_B),
    with the constants of the independent numpy closed loop ``ref`` (sim/reference_numpy.py).
    Returns (tau, x_c_next, e1, e2)."""
    n2, nW, nV = ref.n2, ref.nW, ref.nV
    Wh = x_c[:nW].reshape(6, n2 + 1).T
    Vh = x_c[nW:nW + nV].reshape(n2, 19).T
    v = x_c[nW + nV:]
    e1 = jet[:, 0] - eta
    e2 = _J_inv(eta) @ (ref.k1 * e1 + jet[:, 1]) - nu
    gam = np.concatenate([[1.0], jet[:, 0], jet[:, 1], jet[:, 2]])
    gam_dot = np.concatenate([[0.0], jet[:, 1], jet[:, 2], jet[:, 3]])
    s = 1.0 / (1.0 + np.exp(-(Vh.T @ gam)))
    sp = np.vstack([np.zeros((1, n2)), np.diag(s * (1 - s))])
    tau = Wh.T @ np.concatenate([[1.0], s]) + (ref.ks + 1) * (e2 - e2_0) + v
    W = Wh + dt * ref.G1 @ np.outer(sp @ (Vh.T @ gam_dot), e2)
    V = Vh + dt * ref.G2 @ np.outer(gam_dot, sp.T @ Wh @ e2)
    v_next = v + dt * ((ref.ks + 1) * ref.alpha * e2 + ref.beta * np.sign(e2))

    def radial(theta, bound):
        n = np.sum(theta**2)
        return theta * np.sqrt(bound / n) if n > bound else theta

    x_next = np.concatenate([radial(W, ref.W_B).T.ravel(), radial(V, ref.V_B).T.ravel(), v_next])
    return tau, x_next, e1, e2


def test_c_functions_match_an_independent_numpy_step(problem):
    """The exported step and e2(0) against a numpy re-implementation (not the CasADi step
    they are built from); weights far outside their balls so the projection acts."""
    step, init = embedded.c_functions(problem, 500.0)
    assert step.name_in() == ["eta", "nu", "eta_d", "eta_d_dot", "eta_d_ddot", "eta_d_dddot",
                              "x_c", "e2_0", "k1", "ks", "alpha", "beta"]
    assert step.name_out() == ["tau", "x_c_next", "e1", "e2"]
    assert init.name_in() == ["eta", "nu", "eta_d", "eta_d_dot", "k1"]
    assert init.name_out() == ["e2_0"]
    ctrl = problem.controller
    assert ctrl.isotropic_gains  # the rule _numpy_step writes out
    ref = NumpyClosedLoop(problem)
    rng = np.random.default_rng(1)
    eta = np.array([0.1, 1.9, 0.05, 0.02, -0.03, 0.2])
    nu = rng.normal(0, 0.1, 6)
    jet = np.asarray(problem.trajectories[0].jet_function(3.0, []))
    W0, V0 = rng.normal(0, 1, (6, 6)), rng.normal(0, 1, problem.V_hat0.shape)
    v0, e2_0 = rng.normal(0, 1, 6), rng.normal(0, 0.1, 6)
    gains = [problem.gains[n] for n in GAINS.names]
    # inside the weight balls, then both scaled to twice their bound (the projection acts)
    for scale_W, scale_V in ((1.0, 1.0), (np.sqrt(2 * ctrl.W_B / np.sum(W0**2)),
                                          np.sqrt(2 * ctrl.V_B / np.sum(V0**2)))):
        x_c = ctrl.pack_state(scale_W * W0, scale_V * V0, v0)
        got = step(eta, nu, *[jet[:, k] for k in range(4)], x_c, e2_0, *gains)
        want = _numpy_step(ref, eta, nu, jet, x_c, e2_0, 1 / 500.0)
        for name, w, h in zip(["tau", "x_c_next", "e1", "e2"], want, got, strict=True):
            np.testing.assert_allclose(np.asarray(h).ravel(), w, rtol=1e-10,
                                       atol=1e-12 * max(1.0, np.abs(w).max()), err_msg=name)
    # the radially projected weights of the second case sit on their balls
    x_next = np.asarray(got[1]).ravel()
    assert np.sum(x_next[:ref.nW] ** 2) == pytest.approx(ctrl.W_B, rel=1e-9)
    assert np.sum(x_next[ref.nW:ref.nW + ref.nV] ** 2) == pytest.approx(ctrl.V_B, rel=1e-9)
    # e2(0) = J(eta0)^-1 (k1 e1(0) + eta_d_dot(0)) - nu0 (19), by hand
    x0 = problem.initial_state()
    jet0 = np.asarray(problem.trajectories[0].jet_function(0.0, []))
    e2 = np.asarray(init(x0[:6], x0[6:12], jet0[:, 0], jet0[:, 1], problem.gains["k1"])).ravel()
    by_hand = _J_inv(x0[:6]) @ (ref.k1 * (jet0[:, 0] - x0[:6]) + jet0[:, 1]) - x0[6:12]
    np.testing.assert_allclose(e2, by_hand, rtol=1e-12, atol=1e-14)


def test_c_signature_follows_the_layouts(problem):
    ctrl = problem.controller
    sig = embedded.c_signature(ctrl)
    assert sig.state is ctrl.state_layout
    assert [f.name for f in sig.gains] == list(GAINS.names)
    assert [f.name for f in sig.captured] == [f.name for f in ctrl.param_layout
                                              if f.name not in GAINS]
    args = [(a.name, a.struct) for a in sig.step_args]
    assert args[:len(embedded.INPUT)] == [(f.name, "input") for f in embedded.INPUT]
    assert sum(a.size for a in sig.step_args) == (embedded.INPUT.size + ctrl.state_layout.size
                                                  + ctrl.param_layout.size)
    assert embedded.VECTORS.size == embedded.INPUT.size + embedded.OUTPUT.size
    assert embedded.VECTOR_LAYOUT == ("eta", "nu", "eta_d", "eta_d_dot", "eta_d_ddot",
                                      "eta_d_dddot", "tau", "e1", "e2")


def test_export_needs_the_rise_nn_controller(paper_config_dict, tmp_path):
    cfg = dict(paper_config_dict, controller={"type": "pd", "settings": {"kp": 1.0, "kd": 1.0}})
    problem = auvsym.build_problem(cfg)
    with pytest.raises(ConfigError, match="rise_nn"):
        embedded.export(problem, tmp_path, vectors_horizon=0.01)


def test_float_math_renames_only_libm_calls():
    src = "y = tanh(x) + casadi_fmax(a, b) + sqrt (c) + my_sin(d) + fmax(e, f);"
    assert embedded.float_math(src) == (
        "y = tanhf(x) + casadi_fmax(a, b) + sqrtf(c) + my_sin(d) + fmaxf(e, f);")


def test_float_sources_call_float_math(problem):
    step, init = embedded.c_functions(problem, 1000.0)
    srcs = embedded.generate_sources([step, init], "ctrl_gen", "float")
    c = srcs["ctrl_gen.c"]
    assert "#define casadi_real float" in c and "#define casadi_int int" in c
    assert "tanhf(" in c
    assert not re.search(r"(?<![\w])(sin|cos|tanh|sqrt|fmax|exp|pow)\s*\(", c)


def test_generated_header_sizes_are_parsed(problem):
    step, init = embedded.c_functions(problem, 1000.0)
    srcs = embedded.generate_sources([step, init], "g", "double")
    sizes = embedded.header_sizes(srcs["g.h"], "step")
    assert sizes["SZ_ARG"] == 12 and sizes["SZ_RES"] == 4
    with pytest.raises(CodegenError, match="lacks"):
        embedded.header_sizes(srcs["g.h"], "nonexistent")


def test_vectors_come_from_the_python_controller(problem, short_vectors):
    v = short_vectors
    assert v.n_samples == 200 and v.records.shape == (200, 54) and v.every == 200
    np.testing.assert_array_equal(v.x_c0, problem.initial_state()[12:])
    np.testing.assert_allclose(v.e2_0, problem.e2_0(0), atol=1e-15)
    # replay every sample through the independent numpy step from x_c(0): the recorded tau,
    # e1, e2 are the controller's outputs for the recorded inputs
    ref = NumpyClosedLoop(problem)
    x_c = v.x_c0
    for k, r in enumerate(v.records):
        jet = np.column_stack([r[12:18], r[18:24], r[24:30], r[30:36]])
        tau, x_c, e1, e2 = _numpy_step(ref, r[0:6], r[6:12], jet, x_c, v.e2_0, 1e-3)
        for name, w in (("tau", tau), ("e1", e1), ("e2", e2)):
            np.testing.assert_allclose(v.field(name)[k], w, rtol=1e-9,
                                       atol=1e-11 * max(1.0, np.abs(w).max()),
                                       err_msg=f"{name} at sample {k}")
    assert not np.allclose(v.field("tau")[0], v.field("tau")[-1])
    # the recorded eta follows the helix (the closed loop tracks)
    assert np.max(np.abs(v.field("eta") - v.field("eta_d"))) < 0.05


def test_float_vectors_use_float_representable_inputs(problem):
    v = embedded.record_vectors(problem, 1000.0, 0.05, real="float")
    ins = v.records[:, :36]
    np.testing.assert_array_equal(ins, ins.astype(np.float32).astype(float))
    np.testing.assert_array_equal(v.x_c0, v.x_c0.astype(np.float32).astype(float))


def test_vector_file_layout(tmp_path, short_vectors):
    path = tmp_path / "v.bin"
    size = short_vectors.write(path)
    raw = path.read_bytes()
    assert raw[:8] == b"AUVSYMV1" and len(raw) == size
    head = np.frombuffer(raw[8:72], "<f8")
    assert head.tolist()[:6] == [1.0, 200.0, 36.0, 18.0, 137.0, 200.0]
    n_doubles = 8 + 4 + 6 + 137 + 200 * 54 + 1 * 137
    assert size == 8 + 8 * n_doubles


def test_export_writes_the_folder(problem, tmp_path):
    res = embedded.export(problem, tmp_path / "c", vectors_horizon=0.05, prefix="rov")
    names = {p.name for p in (tmp_path / "c").iterdir()}
    assert {"rov_gen.c", "rov_gen.h", "rov.h", "rov.c", "main.c", "Makefile", "README.md",
            "vectors.bin", "manifest.json"} <= names
    assert res.n_state == 137 and res.vectors["samples"] == 50
    assert res.operations["total"] > 1000 and res.operations["libm"] > 0
    h = (tmp_path / "c" / "rov.h").read_text()
    for macro in ("ROV_N_STATE 137", "ROV_SZ_ARG", "ROV_SZ_W", "ROV_DT 0.001", "ROV_ERR_NONFINITE"):
        assert macro in h
    src = (tmp_path / "c" / "rov.c").read_text() + (tmp_path / "c" / "rov_gen.c").read_text()
    assert not re.search(r"\b(malloc|calloc|free|printf|memcpy|memset)\s*\(", src)


@pytest.mark.parametrize("kwargs, match", [
    ({"prefix": "1abc"}, "C identifier"),
    ({"real": "half"}, "unknown `real`"),
    ({"rate": -5.0}, "positive"),
])
def test_export_rejects_bad_options(problem, tmp_path, kwargs, match):
    with pytest.raises(ConfigError, match=match):
        embedded.export(problem, tmp_path, vectors_horizon=0.01, **kwargs)


def test_missing_compiler_is_reported_plainly(tmp_path, monkeypatch):
    with pytest.raises(CodegenError, match="no C compiler found"):
        embedded.build(tmp_path, cc="no-such-compiler-xyz")
    monkeypatch.setenv("AUVSYM_CC", "/nonexistent/cc")
    with pytest.raises(CodegenError, match="no C compiler found .*AUVSYM_CC"):
        embedded.build(tmp_path)


def test_cli_usage_errors(run_cli, tmp_path):
    res = run_cli("codegen", PAPER_CONFIG, "--out", tmp_path / "c", "--prefix", "9x")
    assert res.returncode == 2 and "C identifier" in res.stderr
    assert "Traceback" not in res.stderr
    res = run_cli("codegen", PAPER_CONFIG, "--out", tmp_path / "c", "--trajectory", "nope")
    assert res.returncode == 2 and "helix" in res.stderr


# ----------------------------------------------------------------------------- C layout
_DEFINE_RE = re.compile(r"^#define (\w+) (.+?)\s*(?:/\*.*)?$", re.M)


def _macros(header: str) -> dict[str, int]:
    """Integer values of the header's ``#define NAME expr`` (sums of other macros)."""
    raw = dict(_DEFINE_RE.findall(header))
    out: dict[str, int] = {}

    def value(name):
        if name not in out:
            expr = re.sub(r"[A-Za-z_]\w*", lambda m: str(value(m.group(0))), raw[name])
            assert re.fullmatch(r"[\d\s()+]+", expr), (name, raw[name])
            out[name] = eval(expr)  # digits, +, parentheses only
        return out[name]

    for name, expr in raw.items():
        if re.fullmatch(r"[\w\s()+]+", expr) and not expr.strip().startswith('"'):
            try:
                value(name)
            except (AssertionError, KeyError):
                pass
    return out


def _struct(header: str, typename: str, macros: dict[str, int]) -> list[tuple[str, list[int]]]:
    """(field, dimensions) of ``typedef struct {...} typename;`` in declaration order."""
    body = re.search(r"typedef struct \{\n([^{}]*)\n\} " + typename + ";", header).group(1)
    out = []
    for line in body.splitlines():
        m = re.match(r"\s*(?:const )?\w+ \*?(\w+)((?:\[\w+\])*);", line)
        dims = [int(d) if d.isdigit() else macros[d] for d in re.findall(r"\[(\w+)\]", m.group(2))]
        out.append((m.group(1), dims))
    return out


def _fields(layout) -> list[tuple[str, int, int]]:
    """(short name, offset, size) of every field of a layout, from ``to_dict``."""
    return [(f["name"].rsplit(".", 1)[-1], f["offset"], f["size"])
            for f in layout.to_dict()["fields"]]


def _laid_out(struct) -> list[tuple[str, int, int]]:
    """(name, offset, size) of a struct of real arrays, packed in declaration order."""
    out, offset = [], 0
    for name, dims in struct:
        size = int(np.prod(dims))
        out.append((name, offset, size))
        offset += size
    return out


@pytest.fixture(scope="module")
def layout_folder(problem, tmp_path_factory):
    out = tmp_path_factory.mktemp("c_layout")
    embedded.export(problem, out, vectors_horizon=0.01, prefix="lay")
    return out


def test_generated_header_agrees_with_the_layouts(problem, layout_folder):
    header = (layout_folder / "lay.h").read_text()
    macros = _macros(header)
    ctrl = problem.controller
    gains = [f for f in ctrl.param_layout if f.name in GAINS]
    captured = [f for f in ctrl.param_layout if f.name not in GAINS]
    # params: the gains of the controller's param_layout, in its order (GAINS offsets)
    assert _laid_out(_struct(header, "lay_params", macros)) == _fields(GAINS)
    assert [f.name for f in gains] == list(GAINS.names)
    # input / output: the C layouts, which are also the two parts of a vector-file record
    assert _laid_out(_struct(header, "lay_input", macros)) == _fields(embedded.INPUT)
    assert _laid_out(_struct(header, "lay_output", macros)) == _fields(embedded.OUTPUT)
    rec = embedded.VECTORS
    assert [(n, o) for n, o, _ in _fields(rec)] == (
        [(n, o) for n, o, _ in _fields(embedded.INPUT)]
        + [(n, o + rec.part("output").start) for n, o, _ in _fields(embedded.OUTPUT)])
    # state: x_c (double-buffered, the controller's state_layout), then the captured p_c fields
    state = _struct(header, "lay_state", macros)
    assert state[0] == ("x_c", [2, ctrl.state_layout.size])
    assert state[1:-2] == [(f.name, [f.size]) for f in captured]
    assert [n for n, _ in state[-2:]] == ["active", "initialized"]
    assert macros["LAY_N_STATE"] == ctrl.state_layout.size
    # x_c: one OFFSET macro per state field, in layout order; sizes N_<m> (or N_DOF)
    offsets = re.findall(r"^#define LAY_OFFSET_(\w+) ", header, re.M)
    assert offsets == [f["name"].removesuffix("_hat")
                       for f in ctrl.state_layout.to_dict()["fields"]]
    got = [(f.name, macros[f"LAY_OFFSET_{m}"], macros.get(f"LAY_N_{m}", macros["LAY_N_DOF"]))
           for f, m in zip(ctrl.state_layout, offsets, strict=True)]
    assert got == _fields(ctrl.state_layout)
    assert macros["LAY_N_HIDDEN"] == ctrl.hidden


def test_generated_arguments_follow_the_signature(problem, layout_folder):
    src = (layout_folder / "lay.c").read_text()
    sig = embedded.c_signature(problem.controller)
    body = src[src.index("int lay_step(") :]
    args = re.findall(r"work->arg\[(\d+)\] = (?:\w+->)?(\w+)", body)
    assert [int(i) for i, _ in args] == list(range(len(sig.step_args)))
    assert [n for _, n in args] == [a.name for a in sig.step_args]
    res = re.findall(r"work->res\[(\d+)\] = (?:\w+->)?(\w+)", body)
    assert [n for _, n in res] == ["tau", "next", "e1", "e2"]
    header = (layout_folder / "lay_gen.h").read_text()
    assert embedded.header_sizes(header, "lay_step_gen")["SZ_ARG"] == len(sig.step_args)


# ----------------------------------------------------------------------------- compiled
@needs_cc
def test_double_folder_matches_python(double_folder):
    folder, _ = double_folder
    proc, err = _make_ok(folder, "test")
    assert "warning" not in (proc.stdout + proc.stderr).lower()
    assert set(err) == {"tau", "e1", "e2", "x_c"}
    assert all(e[0] <= 1e-12 for e in err.values()), err
    assert proc.stdout.count("error contract case") == 3 and "PASS" in proc.stdout


@pytest.mark.slow
@needs_cc
def test_float_folder_matches_python_and_calls_float_math(float_folder):
    folder, _ = float_folder
    _, err = _make_ok(folder, "test")
    assert all(e[1] <= 1e-4 for e in err.values()), err
    und = _undefined(folder)
    maths = {s for s in und if not s.startswith("auvsym_ctrl_")}
    assert maths and all(s.endswith("f") and s[:-1] in LIBM for s in maths), maths
    assert {"tanhf", "sqrtf"} <= maths


@pytest.mark.slow
@needs_cc
def test_compiled_struct_layout_agrees_with_the_layouts(problem, layout_folder, tmp_path):
    """offsetof / sizeof of the generated structs, printed by a C program, against to_dict()."""
    ctrl = problem.controller

    def member(tag, struct, name):
        offset = f"(unsigned long)(offsetof({struct}, {name}) / R)"
        size = f"(unsigned long)(sizeof((({struct} *)0)->{name}) / R)"
        return f'printf("{tag} {name} %lu %lu\\n", {offset}, {size});'

    lines = []
    for struct, layout in (("params", GAINS), ("input", embedded.INPUT),
                           ("output", embedded.OUTPUT)):
        lines += [member(struct, f"lay_{struct}", f["name"]) for f in layout.to_dict()["fields"]]
        lines.append(f'printf("{struct} . 0 %lu\\n", (unsigned long)(sizeof(lay_{struct}) / R));')
    for f in ctrl.state_layout.to_dict()["fields"]:
        m = f["name"].removesuffix("_hat")
        lines.append(f'printf("x_c {f["name"]} %ld 0\\n", (long)LAY_OFFSET_{m});')
    lines.append('printf("x_c . 0 %lu\\n", (unsigned long)(sizeof(((lay_state *)0)->x_c[0]) / R));')
    lines += [member("captured", "lay_state", f["name"])
              for f in ctrl.param_layout.to_dict()["fields"] if f["name"] not in GAINS]
    exe = _compile_probe(tmp_path, layout_folder, "lay", lines)
    seen: dict[str, list] = {}
    for line in subprocess.run([str(exe)], check=True, capture_output=True,
                               text=True).stdout.splitlines():
        struct, name, a, b = line.split()
        seen.setdefault(struct, []).append((name, int(a), int(b)))
    for struct, layout in (("params", GAINS), ("input", embedded.INPUT),
                           ("output", embedded.OUTPUT)):
        assert seen[struct][:-1] == _fields(layout), struct
        assert seen[struct][-1] == (".", 0, layout.size), struct
    n_state = ctrl.state_layout.size
    assert [(n, o) for n, o, _ in seen["x_c"][:-1]] == [
        (n, o) for n, o, _ in _fields(ctrl.state_layout)]
    assert seen["x_c"][-1] == (".", 0, n_state)
    # the captured fields follow the two x_c buffers, packed in param_layout order
    captured = [(n, s) for n, _, s in _fields(ctrl.param_layout) if n not in GAINS]
    offset = 2 * n_state
    for (name, off, size), (want, want_size) in zip(seen["captured"], captured, strict=True):
        assert (name, off, size) == (want, offset, want_size)
        offset += size


@needs_cc
def test_objects_need_only_libm(double_folder):
    folder, _ = double_folder
    assert _make(folder, "all").returncode == 0
    und = _undefined(folder)
    foreign = {s for s in und if not s.startswith("auvsym_ctrl_") and s not in LIBM}
    assert not foreign, f"undefined symbols beyond libm: {sorted(foreign)}"
    assert "tanh" in und


@pytest.mark.slow
@pytest.mark.needs_cc
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
def test_valgrind_memcheck_clean(double_folder):
    folder, _ = double_folder
    proc = _make(folder, "valgrind")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "ERROR SUMMARY: 0 errors" in proc.stderr


@pytest.mark.slow
@pytest.mark.needs_cc
@pytest.mark.skipif(shutil.which("clang") is None, reason="clang not installed")
def test_clang_builds_warning_free(problem, tmp_path):
    embedded.export(problem, tmp_path, vectors_horizon=0.5)
    proc = _make(tmp_path, "test", "CC=clang")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "warning" not in proc.stderr.lower()


@pytest.mark.slow
@needs_cc
def test_cli_codegen_and_make_test(run_cli, tmp_path):
    out = tmp_path / "c"
    res = run_cli("codegen", PAPER_CONFIG, "--out", out, "--vectors-seconds", "0.5", "--build",
                  "--prefix", "auv")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "PASS" in res.stdout and (out / "auv.h").exists()


@pytest.mark.slow
@needs_cc
def test_sanitizers_clean(double_folder):
    folder, _ = double_folder
    proc = _make(folder, "sanitize")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "runtime error" not in proc.stderr and "AddressSanitizer" not in proc.stderr
    assert "PASS" in proc.stdout


# ----------------------------------------------------------------------------- slow
@pytest.mark.slow
@needs_cc
@pytest.mark.parametrize("real", ["double", "float"])
def test_full_paper_scenario(problem, tmp_path_factory, real):
    folder, res = _folder(problem, tmp_path_factory, real, seconds=None)
    assert res.vectors["samples"] == 100_000
    _, err = _make_ok(folder, "test")
    gate = 0 if real == "double" else 1
    assert all(e[gate] <= embedded.REAL_TYPES[real] for e in err.values()), err


def test_operation_count_counts_every_instruction():
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.sin(x[0]) * x[1] + x[0]])
    ops = embedded.operation_count(f)
    assert ops == {"libm": 1, "mul": 1, "add/sub": 1, "total": 3}


# ----------------------------------------------------------------------------- thrust allocation
#: A BlueROV2 Heavy scenario from the paper's config: its gains, a slow path, the paper's
#: initial state (2 m off the path, so the first second saturates the thrusters).
ROV_PATH = ["1.5*sin(t/6)", "1.5*(1 - cos(t/6))", "0.5*(1 - cos(t/20))", "0.05*sin(t/4)",
            "0.05*sin(t/5)", "-t/12"]


def _rov_config(rule="scaled"):
    d = copy.deepcopy(yaml.safe_load(PAPER_CONFIG.read_text()))
    d["vehicle"] = "bluerov2_heavy"
    d["controller"]["settings"]["gains"] = {"k1": [2] * 6, "ks": [300, 300, 300, 30, 30, 30],
                                            "alpha": [2] * 6, "beta": [2, 2, 2, 0.2, 0.2, 0.2]}
    rise_section(d, "network").update(Gamma1=10, Gamma2=1, W_B=1e4, V_B=1e3)
    d["trajectories"][0].update(eta_d=ROV_PATH, horizon=20.0)
    d["simulation"].update(rate=500.0, allocation=rule)
    return d


@pytest.fixture(scope="module", params=["scaled", "clip"])
def rov(request):
    return auvsym.build_problem(_rov_config(request.param))


@pytest.fixture(scope="module")
def rov_vectors(rov):
    return embedded.record_vectors(rov, 500.0, 2.0)


def _thrust(plant):
    t = ca.SX.sym("tau", 6)
    return ca.Function("thrust", [t], [plant.thrust(t)[1]])


def test_allocation_layout_follows_the_thrusters(rov, problem):
    T = act.thrusters_of(rov.vehicle)
    lay = embedded.allocation_layout(rov)
    assert [(f.name, f.size) for f in lay] == [("u", T.n), ("scale", 1)]
    assert embedded.allocation_layout(rov, allocation=False) is None
    assert embedded.allocation_layout(problem) is None  # nps_auv: tau only
    out = embedded.output_layout(lay)
    assert out.names == (*embedded.OUTPUT.names, "u", "scale")
    assert out.size == embedded.OUTPUT.size + T.n + 1
    assert embedded.output_layout(None) is embedded.OUTPUT
    assert embedded.vectors_layout(embedded.OUTPUT) is embedded.VECTORS
    sig = embedded.c_signature(rov.controller, lay)
    assert [a.name for a in sig.step_res] == ["tau", "x_c_next", "e1", "e2", "u", "scale"]
    assert sig.output.names == out.names


def test_c_step_allocates_by_the_plant_rule(rov):
    """u of the C step function is plant.thrust(tau), within the limits; scaled keeps B u
    parallel to tau; on a far-away path s < 1."""
    step, _ = embedded.c_functions(rov, 500.0)
    assert step.name_out() == ["tau", "x_c_next", "e1", "e2", "u", "scale"]
    T, B = rov.plant.thrusters, rov.plant.B
    thrust = _thrust(rov.plant)
    ctrl = rov.controller
    rng = np.random.default_rng(3)
    jet = np.asarray(rov.trajectories[0].jet_function(1.0, []))
    p = {n: rov.gains[n] for n in GAINS.names}
    seen_scaled = False
    for shift in (0.0, 0.3, 100.0):
        eta = jet[:, 0] + shift + rng.normal(0, 0.05, 6)
        eta[3:5] = rng.normal(0, 0.05, 2)
        nu = rng.normal(0, 0.1, 6)
        x_c = ctrl.pack_state(rng.normal(0, 1, ctrl.W_hat0.shape), rov.V_hat0,
                              rng.normal(0, 20, 6))
        res = step(eta, nu, *[jet[:, k] for k in range(4)], x_c, rng.normal(0, 0.1, 6),
                   *p.values())
        tau, u, s = (np.asarray(res[k]).ravel() for k in (0, 4, 5))
        np.testing.assert_array_equal(u, np.asarray(thrust(tau)).ravel())
        assert np.all(u >= T.u_min) and np.all(u <= T.u_max)
        ref = act.allocate_scaled(B, tau, T.u_min, T.u_max)
        assert s[0] == pytest.approx(ref.scale, rel=1e-12)
        if rov.plant.allocation == "scaled":
            np.testing.assert_allclose(u, ref.u, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(B @ u, s[0] * tau, rtol=1e-10, atol=1e-9)
        else:
            pinv = act.allocate_pseudo_inverse(B, tau)
            np.testing.assert_allclose(u, np.clip(pinv, T.u_min, T.u_max), rtol=1e-12,
                                       atol=1e-12)
        seen_scaled |= s[0] < 1
    assert seen_scaled and s[0] < 1  # the 100 m case saturates


def test_rov_vectors_record_the_plant_allocation(rov, rov_vectors, tmp_path):
    v = rov_vectors
    T = rov.plant.thrusters
    lay = embedded.vectors_layout(embedded.output_layout(embedded.allocation_layout(rov)))
    assert v.layout.names == lay.names and v.records.shape == (1000, lay.size)
    tau, u, s = v.field("tau"), v.field("u"), v.field("scale").ravel()
    # u is problem.plant.thrust(tau) of the Python reference's tau, sample by sample
    want = np.asarray(_thrust(rov.plant).map(v.n_samples)(tau.T)).T
    np.testing.assert_array_equal(u, want)
    ref = [act.allocate_scaled(rov.plant.B, t, T.u_min, T.u_max) for t in tau]
    np.testing.assert_allclose(s, [r.scale for r in ref], rtol=1e-12)
    assert np.all(u >= T.u_min) and np.all(u <= T.u_max)
    assert np.count_nonzero(s < 1) > 100 and np.all(s > 0)  # the start saturates
    size = v.write(tmp_path / "v.bin")
    raw = (tmp_path / "v.bin").read_bytes()
    head = np.frombuffer(raw[8:72], "<f8")
    assert head[2:4].tolist() == [embedded.INPUT.size, embedded.OUTPUT.size + T.n + 1]
    n_scales = len(embedded.OUTPUT) + 2 + 1  # tau e1 e2 u scale x_c
    assert size == len(raw) == 8 + 8 * (8 + n_scales + 6 + v.x_c0.size + v.records.size
                                        + v.checkpoints.size)


def test_float_rov_vectors_replay_the_double_allocation(rov):
    v = embedded.record_vectors(rov, 500.0, 0.1, real="float")
    want = np.asarray(_thrust(rov.plant).map(v.n_samples)(v.field("tau").T)).T
    np.testing.assert_array_equal(v.field("u"), want)


@pytest.fixture(scope="module")
def rov_folder(rov, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"c_rov_{rov.plant.allocation}")
    res = embedded.export(rov, out, vectors_horizon=2.0, prefix="rov")
    return out, res


def test_rov_header_thrust_fields_follow_the_layout(rov, rov_folder):
    folder, res = rov_folder
    header = (folder / "rov.h").read_text()
    macros = _macros(header)
    T = rov.plant.thrusters
    lay = embedded.allocation_layout(rov)
    out = embedded.output_layout(lay)
    assert _laid_out(_struct(header, "rov_output", macros)) == _fields(out)
    assert re.search(r"^\s+rov_real u\[ROV_N_THRUSTERS\];", header, re.M)
    assert macros["ROV_N_THRUSTERS"] == lay["u"].size == T.n
    limits = dict(re.findall(r"^#define ROV_(U_MIN|U_MAX) \{ (.+) \}$", header, re.M))
    assert [float(x) for x in limits["U_MIN"].split(",")] == T.u_min.tolist()
    assert [float(x) for x in limits["U_MAX"].split(",")] == T.u_max.tolist()
    assert f'#define ROV_ALLOCATION "{rov.plant.allocation}"' in header
    src = (folder / "rov.c").read_text()
    body = src[src.index("int rov_step(") :]
    assert [n for n in re.findall(r"work->res\[\d+\] = (?:\w+->)?(\w+)", body)] == [
        "tau", "next", "e1", "e2", "u", "scale"]
    assert "all_finite(output->u, ROV_N_THRUSTERS)" in src
    assert res.footprint_bytes["output"] == out.size * 8
    assert res.allocation["rule"] == rov.plant.allocation
    assert res.allocation["n_thrusters"] == T.n and res.allocation["vectors_scaled_samples"] > 100
    gen = (folder / "rov.c").read_text() + (folder / "rov_gen.c").read_text()
    assert not re.search(r"\b(malloc|calloc|free|printf|memcpy|memset)\s*\(", gen)


@pytest.mark.slow
@needs_cc
def test_rov_folder_matches_python(rov, rov_folder):
    folder, _ = rov_folder
    proc, err = _make_ok(folder, "test")
    assert "warning" not in (proc.stdout + proc.stderr).lower()
    assert set(err) == {"tau", "e1", "e2", "u", "scale", "x_c"}
    assert all(e[0] <= 1e-12 for e in err.values()), err
    m = re.search(r"thrust allocation \((\w+)\): (\d+) of 1000 samples .*, (\d+) outside",
                  proc.stdout)
    assert m and m.group(1) == rov.plant.allocation and int(m.group(2)) > 100
    assert m.group(3) == "0"
    assert "saturation case: s = " in proc.stdout and "FAIL" not in proc.stdout
    assert "PASS" in proc.stdout


@pytest.mark.slow
@needs_cc
def test_rov_compiled_output_struct_agrees_with_the_layout(rov, rov_folder, tmp_path):
    folder, _ = rov_folder
    out = embedded.output_layout(embedded.allocation_layout(rov))
    lines = [f'printf("{f.name} %lu %lu\\n", (unsigned long)(offsetof(rov_output, {f.name}) / R), '
             f'(unsigned long)(sizeof(((rov_output *)0)->{f.name}) / R));' for f in out]
    exe = _compile_probe(tmp_path, folder, "rov", lines)
    seen = [(n, int(a), int(b)) for n, a, b in (ln.split() for ln in subprocess.run(
        [str(exe)], check=True, capture_output=True, text=True).stdout.splitlines())]
    assert seen == _fields(out)


@pytest.mark.slow
@needs_cc
def test_rov_float_folder_matches_python(tmp_path):
    rov = auvsym.build_problem(_rov_config("scaled"))
    embedded.export(rov, tmp_path, real="float", vectors_horizon=2.0)
    proc, err = _make_ok(tmp_path, "test")
    assert set(err) == {"tau", "e1", "e2", "u", "scale", "x_c"}
    assert all(e[1] <= 1e-4 for e in err.values()), err  # run-scale, as tau
    assert "0 outside the limits" in proc.stdout and "PASS" in proc.stdout


def test_no_allocation_exports_tau_only(tmp_path):
    rov = auvsym.build_problem(_rov_config())
    res = embedded.export(rov, tmp_path, vectors_horizon=0.01, allocation=False)
    header = (tmp_path / "auvsym_ctrl.h").read_text()
    assert "N_THRUSTERS" not in header and "U_MIN" not in header
    assert _laid_out(_struct(header, "auvsym_ctrl_output", _macros(header))) == _fields(
        embedded.OUTPUT)
    assert res.allocation is None and "allocation" not in res.to_dict()


def test_vehicle_without_thrusters_ignores_the_allocation_switch(problem, tmp_path):
    a = embedded.export(problem, tmp_path / "a", vectors_horizon=0.01)
    b = embedded.export(problem, tmp_path / "b", vectors_horizon=0.01, allocation=False)
    assert a.files == b.files and a.source_sha256 == b.source_sha256
    for name in a.files:
        if name != "manifest.json":
            assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert "allocation" not in a.to_dict()


def test_cli_no_allocation_flag(run_cli, tmp_path):
    cfg = tmp_path / "rov.yaml"
    cfg.write_text(yaml.safe_dump(_rov_config()))
    res = run_cli("codegen", cfg, "--out", tmp_path / "a", "--vectors-seconds", "0.02")
    assert res.returncode == 0, res.stderr
    assert "allocation     8 thrusters, rule scaled" in res.stdout
    assert "N_THRUSTERS 8" in (tmp_path / "a" / "auvsym_ctrl.h").read_text()
    res = run_cli("codegen", cfg, "--out", tmp_path / "b", "--vectors-seconds", "0.02",
                  "--no-allocation")
    assert res.returncode == 0, res.stderr
    assert "  allocation " not in res.stdout
    assert "N_THRUSTERS" not in (tmp_path / "b" / "auvsym_ctrl.h").read_text()


def _compile_probe(tmp_path, folder, prefix: str, lines: list[str]):
    """Compile a C program printing ``lines`` against ``<folder>/<prefix>.h``; its path."""
    probe = tmp_path / "probe.c"
    probe.write_text(f"#include <stddef.h>\n#include <stdio.h>\n#include \"{prefix}.h\"\n"
                     f"#define R sizeof({prefix}_real)\nint main(void)\n{{\n    "
                     + "\n    ".join(lines) + "\n    return 0;\n}\n")
    exe = tmp_path / "probe"
    subprocess.run([CC, *embedded.CFLAGS.split(), "-I", str(folder), str(probe), "-o",
                    str(exe)], check=True, capture_output=True, text=True)
    return exe


# ----------------------------------------------------------------------------- step kernels
def test_head_function_is_the_step_around_the_network(problem):
    """The CasADi head of the `loops` kernel, fed the network output, gives the step's tau, e1,
    e2 and v_next (the NN and the weight updates are the C loops)."""
    from auvsym.control import network as nn

    rate = 500.0
    head = embedded.head_function(problem, rate)
    assert head.name_in() == ["eta", "nu", "eta_d", "eta_d_dot", "f_d_hat", "v", "e2_0", "k1",
                              "ks", "alpha", "beta"]
    assert head.name_out() == ["tau", "e1", "e2", "v_next"]
    ctrl = problem.controller
    rng = np.random.default_rng(3)
    eta = np.array([0.1, 1.9, 0.05, 0.02, -0.03, 0.2])
    nu = rng.normal(0, 0.1, 6)
    jet = np.asarray(problem.trajectories[0].jet_function(3.0, []))
    W, V, v = rng.normal(0, 1, (6, 6)), rng.normal(0, 0.1, (19, 5)), rng.normal(0, 1, 6)
    x_c = ctrl.pack_state(W, V, v)
    e2_0 = problem.e2_0(0)
    p_c = ctrl.param_layout.pack(problem.gains, e2_0=e2_0)
    tau, x_next, e1, e2 = (np.asarray(a).ravel() for a in ctrl.step(1 / rate)(
        eta, nu, jet, x_c, p_c))
    fd = np.asarray(ca.Function("fd", [], [nn.fd_hat(ca.DM(W), ca.DM(V),
                                                     nn.gamma_d(ca.DM(jet)))])()["o0"]).ravel()
    got = [np.asarray(a).ravel() for a in head(eta, nu, jet[:, 0], jet[:, 1], fd, v, e2_0,
                                                *[problem.gains[n] for n in GAINS.names])]
    np.testing.assert_allclose(got[0], tau, rtol=1e-14, atol=0)
    np.testing.assert_array_equal(got[1], e1)
    np.testing.assert_array_equal(got[2], e2)
    np.testing.assert_array_equal(got[3], ctrl.state_layout.get(x_next, "v"))


def test_kernel_choice_follows_the_adaptation_gains(paper_config_dict, tmp_path, problem):
    assert embedded.loops_apply(problem.controller)
    d = copy.deepcopy(paper_config_dict)
    rise_section(d, "network")["Gamma1"] = np.diag([2000.0, 1000, 1000, 1000, 1000, 1000]).tolist()
    aniso = auvsym.build_problem(auvsym.config.from_dict(d, base_dir=PAPER_CONFIG.parent))
    assert not embedded.loops_apply(aniso.controller)
    res = embedded.export(aniso, tmp_path / "a", vectors_horizon=0.01)
    assert res.vectors["kernel"] == "casadi"
    assert "_head_gen" not in (tmp_path / "a" / "auvsym_ctrl_gen.c").read_text()
    with pytest.raises(ConfigError, match="isotropic"):
        embedded.export(aniso, tmp_path / "b", vectors_horizon=0.01, kernel="loops")
    with pytest.raises(ConfigError, match="kernel"):
        embedded.export(problem, tmp_path / "c", vectors_horizon=0.01, kernel="fast")


@pytest.mark.slow
@needs_cc
def test_casadi_kernel_folder_matches_python(problem, tmp_path):
    res = embedded.export(problem, tmp_path, vectors_horizon=0.5, kernel="casadi")
    assert res.vectors["kernel"] == "casadi"
    _, err = _make_ok(tmp_path, "test")
    assert all(e[0] <= 1e-12 for e in err.values()), err


def _edge_states(problem, real="double"):
    """Controller states the replay never reaches: both weight estimates outside their balls
    (the radial projection acts), W_hat so large that ||W_hat||_F^2 overflows in ``real``, a
    NaN."""
    ctrl = problem.controller
    rng = np.random.default_rng(7)
    W = rng.normal(0, 1, ctrl.W_shape)
    V = rng.normal(0, 1, ctrl.V_shape)
    W *= 3 * np.sqrt(ctrl.W_B) / np.linalg.norm(W)
    V *= 3 * np.sqrt(ctrl.V_B) / np.linalg.norm(V)
    v = rng.normal(0, 1, 6)
    huge = np.full(ctrl.W_shape, 1e160 if real == "double" else 1e25)
    nan = W.copy()
    nan[2, 3] = np.nan
    return {"outside": ctrl.pack_state(W, V, v), "overflow": ctrl.pack_state(huge, V * 0.1, v),
            "nan": ctrl.pack_state(nan, V, v)}


@pytest.mark.slow
@needs_cc
@pytest.mark.parametrize("real", ["double", "float"])
def test_both_kernels_step_edge_states_like_python(problem, tmp_path, real):
    """One step from each edge state, both kernels, against the Python step (the reference):
    status, tau and the next state (which the API must leave unchanged on an error)."""
    rate = 1000.0
    f = problem.controller.step(1 / rate)
    eta = np.array([0.1, 1.9, 0.05, 0.02, -0.03, 0.2])
    nu = np.array([0.05, -0.02, 0.01, 0.0, 0.01, -0.03])
    jet = np.asarray(problem.trajectories[0].jet_function(3.0, []))
    states = _edge_states(problem, real)
    fmt = "%.9g" if real == "float" else "%.17g"
    lines = ["static auvsym_ctrl_state st; static auvsym_ctrl_params par; "
             "static auvsym_ctrl_work wk; auvsym_ctrl_input in; auvsym_ctrl_output out; "
             "int i, s, before;"]
    inputs = {"eta": eta, "nu": nu, "eta_d": jet[:, 0], "eta_d_dot": jet[:, 1],
              "eta_d_ddot": jet[:, 2], "eta_d_dddot": jet[:, 3]}
    for name, val in inputs.items():
        lines += [f"in.{name}[{i}] = {float(x)!r};" for i, x in enumerate(val)]
    lines.append("auvsym_ctrl_params_default(&par);")
    for name, x_c in states.items():
        lines += ["auvsym_ctrl_state_reset(&st);", "auvsym_ctrl_init(&st, &par, &in, &wk);"]
        lines += [f"st.x_c[st.active][{i}] = {'NAN' if np.isnan(x) else repr(float(x))};"
                  for i, x in enumerate(x_c)]
        lines += ["before = st.active;", "s = auvsym_ctrl_step(&st, &par, &in, &out, &wk);",
                  f'printf("{name} %d %d\\n", s, st.active != before);',
                  f'for (i = 0; i < 6; ++i) printf("{fmt} ", (double)out.tau[i]);',
                  'printf("\\n");',
                  f'for (i = 0; i < AUVSYM_CTRL_N_STATE; ++i) printf("{fmt} ", '
                  '(double)auvsym_ctrl_state_x_c(&st)[i]);', 'printf("\\n");']
    results = {}
    for kernel in ("loops", "casadi"):
        folder = tmp_path / kernel
        embedded.export(problem, folder, real=real, rate=rate, vectors_horizon=0.01,
                        kernel=kernel)
        probe, exe = folder / "probe.c", folder / "probe"
        probe.write_text("#include <math.h>\n#include <stdio.h>\n#include \"auvsym_ctrl.h\"\n"
                         "int main(void)\n{\n    " + "\n    ".join(lines) + "\n    return 0;\n}\n")
        subprocess.run([CC, *embedded.CFLAGS.split(), "-I", str(folder), str(probe),
                        str(folder / "auvsym_ctrl.c"), str(folder / "auvsym_ctrl_gen.c"), "-lm",
                        "-o", str(exe)], check=True, capture_output=True, text=True)
        out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
        rows = out.splitlines()
        for k in range(0, len(rows), 3):
            name, status, flipped = rows[k].split()
            results[kernel, name] = (int(status), int(flipped),
                                     np.array(rows[k + 1].split(), float),
                                     np.array(rows[k + 2].split(), float))
    tol = 1e-13 if real == "double" else 1e-5
    p_c = problem.controller.param_layout.pack(problem.gains, e2_0=np.asarray(
        embedded.c_functions(problem, rate)[1](eta, nu, jet[:, 0], jet[:, 1],
                                               problem.gains["k1"])).ravel())
    for kernel in ("loops", "casadi"):
        for name, x_c in states.items():
            status, flipped, tau, x_next = results[kernel, name]
            want = [np.asarray(a).ravel() for a in f(eta, nu, jet, x_c, p_c)]
            if name == "nan":
                assert status == -5 and not flipped, (kernel, status)  # _ERR_NUMERIC
                np.testing.assert_array_equal(np.isnan(x_next), np.isnan(x_c))
                continue
            assert status == 0 and flipped, (kernel, name, status)
            if name == "overflow" and real == "float":
                continue  # the square overflows in float only: compared between kernels below
            scale = np.abs(want[1]).max()
            assert np.abs(x_next - want[1]).max() <= tol * scale, (kernel, name)
            assert np.abs(tau - want[0]).max() <= tol * np.abs(want[0]).max(), (kernel, name)
    W = problem.controller.state_layout
    lo = results["loops", "outside"][3]
    assert np.sum(W.get(lo, "W_hat") ** 2) == pytest.approx(problem.controller.W_B, rel=1e-5)
    assert np.sum(W.get(lo, "V_hat") ** 2) == pytest.approx(problem.controller.V_B, rel=1e-5)
    if real == "float":  # ||W_hat||^2 is inf: sqrt(W_B / inf) = 0 scales W_hat to 0, as CasADi's
        for kernel in ("loops", "casadi"):
            assert not np.any(W.get(results[kernel, "overflow"][3], "W_hat")), kernel
        np.testing.assert_array_equal(results["loops", "overflow"][3],
                                      results["casadi", "overflow"][3])
