"""The standalone C export (`auvsym codegen`): signature, sources, vectors, and the built folder.

Tests marked ``needs_cc`` build the generated folder with the system C compiler and run its
``make test`` (the replay of vectors recorded from the Python controller). The default run uses
2 s of the paper scenario at 1 kHz; the full 100 s runs under ``-m slow``.
"""

import re
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest
from conftest import PAPER_CONFIG

import auvsym
from auvsym import embedded
from auvsym.errors import CodegenError, ConfigError

HAS_CC = shutil.which("cc") is not None or shutil.which("gcc") is not None
needs_cc = pytest.mark.skipif(not HAS_CC, reason="no C compiler (cc/gcc) on PATH")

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


def _errors(stdout: str) -> dict[str, tuple[float, float]]:
    """(per-sample, run-scale) max errors by quantity from the replay's table."""
    out = {}
    for m in re.finditer(r"^\s+(tau|e1|e2|x_c)\s+(\S+)\s+\d+\s+(\S+)", stdout, re.M):
        out[m.group(1)] = (float(m.group(2)), float(m.group(3)))
    return out


def _undefined(folder) -> set[str]:
    objs = sorted(str(p) for p in folder.glob("*.o") if p.name != "main.o")
    proc = subprocess.run(["nm", "-u", *objs], capture_output=True, text=True, check=True)
    return {ln.split()[-1] for ln in proc.stdout.splitlines() if ln.strip().startswith("U ")}


# ----------------------------------------------------------------------------- no compiler
def test_c_functions_match_the_step_function(problem):
    step, init = embedded.c_functions(problem, 500.0)
    assert step.n_in() == 12 and step.name_out() == ["tau", "x_c_next", "e1", "e2"]
    ref = problem.error_system.controller_step_function(1 / 500.0)
    rng = np.random.default_rng(1)
    eta = np.array([0.1, 1.9, 0.05, 0.02, -0.03, 0.2])
    nu = rng.normal(0, 0.1, 6)
    jet = np.asarray(problem.trajectories[0].jet_function(3.0, []))
    x_c = problem.controller.pack_state(rng.normal(0, 1, (6, 6)), problem.V_hat0,
                                        rng.normal(0, 1, 6))
    e2_0, g = problem.e2_0(0), problem.gain_vector
    want = ref(eta, nu, jet, x_c, e2_0, g)
    got = step(eta, nu, *[jet[:, k] for k in range(4)], x_c, e2_0, *np.split(g, 4))
    for w, h in zip(want, got, strict=True):
        np.testing.assert_array_equal(np.asarray(h), np.asarray(w))
    x0 = problem.initial_state()
    jet0 = np.asarray(problem.trajectories[0].jet_function(0.0, []))
    e2 = np.asarray(init(x0[:6], x0[6:12], jet0[:, 0], jet0[:, 1], g[:6])).ravel()
    np.testing.assert_allclose(e2, problem.e2_0(0), rtol=0, atol=1e-15)


def test_float_math_renames_only_libm_calls():
    src = "y = tanh(x) + casadi_fmax(a, b) + sqrt (c) + my_sin(d) + fmax(e, f);"
    assert embedded._float_math(src) == (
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
    sizes = embedded._header_sizes(srcs["g.h"], "step")
    assert sizes["SZ_ARG"] == 12 and sizes["SZ_RES"] == 4
    with pytest.raises(CodegenError, match="lacks"):
        embedded._header_sizes(srcs["g.h"], "nonexistent")


def test_vectors_come_from_the_python_controller(problem, short_vectors):
    v = short_vectors
    assert v.n_samples == 200 and v.records.shape == (200, 54) and v.every == 200
    np.testing.assert_array_equal(v.x_c0, problem.initial_state()[12:])
    np.testing.assert_allclose(v.e2_0, problem.e2_0(0), atol=1e-15)
    # replay sample 0 through the step function by hand
    step = problem.error_system.controller_step_function(1e-3)
    r = v.records[0]
    jet = np.column_stack([r[12:18], r[18:24], r[24:30], r[30:36], np.zeros(6)])
    tau, x_next, e1, e2 = step(r[0:6], r[6:12], jet, v.x_c0, v.e2_0, problem.gain_vector)
    np.testing.assert_array_equal(np.asarray(tau).ravel(), v.field("tau")[0])
    np.testing.assert_array_equal(np.asarray(e2).ravel(), v.field("e2")[0])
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


def test_missing_compiler_is_reported_plainly(tmp_path):
    with pytest.raises(CodegenError, match="no C compiler found"):
        embedded.build(tmp_path, cc="no-such-compiler-xyz")


def test_cli_usage_errors(run_cli, tmp_path):
    res = run_cli("codegen", PAPER_CONFIG, "--out", tmp_path / "c", "--prefix", "9x")
    assert res.returncode == 2 and "C identifier" in res.stderr
    assert "Traceback" not in res.stderr
    res = run_cli("codegen", PAPER_CONFIG, "--out", tmp_path / "c", "--trajectory", "nope")
    assert res.returncode == 2 and "helix" in res.stderr


# ----------------------------------------------------------------------------- compiled
@pytest.mark.needs_cc
@needs_cc
def test_double_folder_matches_python(double_folder):
    folder, _ = double_folder
    proc = _make(folder, "test")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "warning" not in (proc.stdout + proc.stderr).lower()
    err = _errors(proc.stdout)
    assert set(err) == {"tau", "e1", "e2", "x_c"}
    assert all(e[0] <= 1e-12 for e in err.values()), err
    assert proc.stdout.count("error contract case") == 3 and "PASS" in proc.stdout


@pytest.mark.needs_cc
@needs_cc
def test_float_folder_matches_python_and_calls_float_math(float_folder):
    folder, _ = float_folder
    proc = _make(folder, "test")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    err = _errors(proc.stdout)
    assert all(e[1] <= 1e-4 for e in err.values()), err
    und = _undefined(folder)
    maths = {s for s in und if not s.startswith("auvsym_ctrl_")}
    assert maths and all(s.endswith("f") and s[:-1] in LIBM for s in maths), maths
    assert {"tanhf", "sqrtf"} <= maths


@pytest.mark.needs_cc
@needs_cc
def test_objects_need_only_libm(double_folder):
    folder, _ = double_folder
    assert _make(folder, "all").returncode == 0
    und = _undefined(folder)
    foreign = {s for s in und if not s.startswith("auvsym_ctrl_") and s not in LIBM}
    assert not foreign, f"undefined symbols beyond libm: {sorted(foreign)}"
    assert "tanh" in und


@pytest.mark.needs_cc
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
def test_valgrind_memcheck_clean(double_folder):
    folder, _ = double_folder
    proc = _make(folder, "valgrind")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "ERROR SUMMARY: 0 errors" in proc.stderr


@pytest.mark.needs_cc
@pytest.mark.skipif(shutil.which("clang") is None, reason="clang not installed")
def test_clang_builds_warning_free(problem, tmp_path):
    embedded.export(problem, tmp_path, vectors_horizon=0.5)
    proc = _make(tmp_path, "test", "CC=clang")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "warning" not in proc.stderr.lower()


@pytest.mark.needs_cc
@needs_cc
def test_cli_codegen_and_make_test(run_cli, tmp_path):
    out = tmp_path / "c"
    res = run_cli("codegen", PAPER_CONFIG, "--out", out, "--vectors-seconds", "0.5", "--build",
                  "--prefix", "auv")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "PASS" in res.stdout and (out / "auv.h").exists()


@pytest.mark.needs_cc
@needs_cc
def test_sanitizers_clean(double_folder):
    folder, _ = double_folder
    proc = _make(folder, "sanitize")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "runtime error" not in proc.stderr and "AddressSanitizer" not in proc.stderr
    assert "PASS" in proc.stdout


# ----------------------------------------------------------------------------- slow
@pytest.mark.slow
@pytest.mark.needs_cc
@needs_cc
@pytest.mark.parametrize("real", ["double", "float"])
def test_full_paper_scenario(problem, tmp_path_factory, real):
    folder, res = _folder(problem, tmp_path_factory, real, seconds=None)
    assert res.vectors["samples"] == 100_000
    proc = _make(folder, "test")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    err = _errors(proc.stdout)
    gate = 0 if real == "double" else 1
    assert all(e[gate] <= embedded.REAL_TYPES[real] for e in err.values()), err


def test_operation_count_counts_every_instruction():
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.sin(x[0]) * x[1] + x[0]])
    ops = embedded.operation_count(f)
    assert ops == {"libm": 1, "mul": 1, "add/sub": 1, "total": 3}
