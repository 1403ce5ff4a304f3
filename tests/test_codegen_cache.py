"""auvsym._casadi.compile_cache: generate -> build -> load, its cache and the VM fallback."""

import json
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from auvsym._casadi import compile_cache as codegen
from auvsym.errors import CodegenError

pytestmark = pytest.mark.integration


def _fn(expr_kind="sin", name="tiny"):
    x = ca.SX.sym("x", 3)
    y = ca.sin(x) * x if expr_kind == "sin" else ca.cos(x) * x
    return ca.Function(name, [x], [ca.sum1(y)], ["x"], ["y"])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("AUVSYM_CACHE", str(d))
    return d


needs_cc = pytest.mark.needs_cc


@needs_cc
def test_build_reuses_cache_and_rebuilds_when_source_changes(cache):
    f = _fn("sin")
    gen = codegen.generate([f], "tiny")
    first = codegen.build(gen)
    assert first.rebuilt and first.path.is_file() and first.path.parent.parent == cache
    again = codegen.build(codegen.generate([_fn("sin")], "tiny"))
    assert not again.rebuilt, "identical source must hit the cache"
    assert again.path == first.path and again.key == first.key
    changed = codegen.build(codegen.generate([_fn("cos")], "tiny"))
    assert changed.rebuilt and changed.key != first.key and changed.path != first.path
    flags = codegen.build(gen, flags=["-O1"])
    assert flags.rebuilt and flags.key != first.key, "the flags are part of the key"
    manifest = json.loads((first.path.parent / "manifest.json").read_text())
    assert manifest["key"] == first.key
    assert manifest["casadi_version"] == ca.__version__
    assert manifest["flags"] == ["-O2"]
    assert manifest["functions"] == ["tiny"]
    # no temporary files left behind
    assert not list(first.path.parent.glob("*.tmp"))


@needs_cc
def test_loaded_library_matches_the_vm(cache):
    f = _fn("sin")
    comp = codegen.compile_functions([f], "tiny")
    assert comp.compiled
    x = np.array([0.3, -1.2, 2.0])
    assert float(comp["tiny"](x)) == pytest.approx(float(f(x)), rel=1e-14)


@needs_cc
def test_corrupt_manifest_triggers_rebuild(cache):
    gen = codegen.generate([_fn("sin")], "tiny")
    first = codegen.build(gen)
    (first.path.parent / "manifest.json").write_text("{not json")
    second = codegen.build(gen)
    assert second.rebuilt


@needs_cc
def test_two_processes_building_at_once_do_not_corrupt_the_cache(cache, tmp_path):
    script = tmp_path / "build.py"
    script.write_text(
        "import casadi as ca\n"
        "from auvsym._casadi import compile_cache as codegen\n"
        "x = ca.SX.sym('x', 40)\n"
        "y = x\n"
        "for _ in range(30):\n"
        "    y = ca.sin(y) + x\n"
        "f = ca.Function('race', [x], [ca.sum1(y)])\n"
        "c = codegen.compile_functions([f], 'race')\n"
        "print(float(c['race'](list(range(40)))))\n")
    procs = [subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(3)]
    outs = [p.communicate(timeout=120) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
    values = {o.strip() for o, _ in outs}
    assert len(values) == 1
    folders = list(cache.iterdir())
    assert len(folders) == 1
    assert not list(folders[0].glob("*.tmp"))


def test_no_compiler_falls_back_to_the_vm_with_one_warning(cache, monkeypatch):
    monkeypatch.setenv("AUVSYM_CC", "/nonexistent/cc")
    monkeypatch.setattr(codegen, "_warned_no_compiler", False)
    assert codegen.find_compiler() is None
    f = _fn("sin")
    with pytest.warns(codegen.CompilerWarning, match="no C compiler"):
        comp = codegen.compile_functions([f], "tiny")
    assert not comp.compiled and comp["tiny"] is f
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again = codegen.compile_functions([f], "tiny")  # no second warning
    assert not again.compiled
    assert not cache.exists() or not any(cache.iterdir())


def test_find_compiler_honours_the_argument_then_auvsym_cc_then_cc(monkeypatch, tmp_path):
    fake = tmp_path / "mycc"
    fake.write_text("#!/bin/sh\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("AUVSYM_CC", str(fake))
    monkeypatch.setenv("CC", "/nonexistent/cc")
    assert codegen.find_compiler() == str(fake)
    assert codegen.find_compiler(str(fake)) == str(fake)
    assert codegen.find_compiler("no-such-compiler-xyz") is None, "an explicit cc has no fallback"
    monkeypatch.delenv("AUVSYM_CC")
    assert codegen.find_compiler() is None, "CC that does not resolve means no compiler"


def test_build_without_compiler_raises_codegen_error(cache, monkeypatch):
    monkeypatch.setenv("AUVSYM_CC", "/nonexistent/cc")
    with pytest.raises(CodegenError, match="no C compiler"):
        codegen.build(codegen.generate([_fn()], "tiny"))


@needs_cc
def test_compiler_failure_is_a_codegen_error(cache):
    with pytest.raises(CodegenError, match="failed with status"):
        codegen.build(codegen.generate([_fn()], "tiny"), flags=["-no-such-flag-xyz"])


def test_name_must_be_an_identifier():
    with pytest.raises(CodegenError, match="C identifier"):
        codegen.generate([_fn()], "not a name")


def test_flags_for_lowers_the_optimisation_of_large_sources_only(monkeypatch):
    monkeypatch.delenv("AUVSYM_CFLAGS", raising=False)
    small = "x" * (codegen.LARGE_SOURCE - 1)
    assert codegen.flags_for(small) == ["-O2"]
    assert codegen.flags_for(small + "x") == ["-O0"]
    assert codegen.flags_for(small + "x", hot=True) == ["-O2"], "hot code keeps -O2"
    monkeypatch.setenv("AUVSYM_CFLAGS", "-O3 -g")
    assert codegen.flags_for(small + "x") == ["-O3", "-g"], "AUVSYM_CFLAGS always wins"


@needs_cc
def test_build_uses_the_size_policy_and_pic_flags(cache, monkeypatch):
    monkeypatch.delenv("AUVSYM_CFLAGS", raising=False)
    monkeypatch.setattr(codegen, "LARGE_SOURCE", 10)  # every source is "large" now
    built = codegen.build(codegen.generate([_fn()], "tiny"))
    assert built.manifest["flags"] == ["-O0"]
    cmd = built.manifest["command"]
    assert "-fPIC" in cmd and "-shared" in cmd
    # the probe's answer is the compiler's: it accepts the flag iff a compile with it succeeds
    cc = codegen.find_compiler()
    probe = subprocess.run([cc, "-fno-semantic-interposition", "-x", "c", "-c", "-o",
                            "/dev/null", "-"], input="int f(void) { return 0; }\n",
                           capture_output=True, text=True)
    assert ("-fno-semantic-interposition" in cmd) == (probe.returncode == 0)
    x = np.array([0.3, -1.2, 2.0])
    f = codegen.load(built)["tiny"]
    assert float(f(x)) == pytest.approx(float(_fn()(x)), rel=1e-14)


@needs_cc
def test_compile_many_builds_each_library_and_keeps_the_order(cache):
    fs = [_fn("sin", "many_a"), _fn("cos", "many_b")]
    out = codegen.compile_many([([fs[0]], "many_a"), ([fs[1]], "many_b", ["many_b"])])
    assert [list(c.functions) for c in out] == [["many_a"], ["many_b"]]
    assert all(c.compiled and c.library.rebuilt for c in out)
    x = np.array([0.3, -1.2, 2.0])
    for c, f in zip(out, fs, strict=True):
        assert float(c[f.name()](x)) == pytest.approx(float(f(x)), rel=1e-14)
    again = codegen.compile_many([([fs[0]], "many_a"), ([fs[1]], "many_b")])
    assert not any(c.library.rebuilt for c in again), "a second batch hits the cache"
    assert [c.library.path for c in again] == [c.library.path for c in out]


@needs_cc
def test_compile_many_raises_the_compiler_failure(cache):
    with pytest.raises(CodegenError, match="failed with status"):
        codegen.compile_many([([_fn()], "tiny")], flags=["-no-such-flag-xyz"])


def test_compile_many_without_compiler_gives_the_vm(cache, monkeypatch):
    monkeypatch.setenv("AUVSYM_CC", "/nonexistent/cc")
    monkeypatch.setattr(codegen, "_warned_no_compiler", False)
    f = _fn()
    with pytest.warns(codegen.CompilerWarning, match="no C compiler"):
        out = codegen.compile_many([([f], "tiny")])
    assert not out[0].compiled and out[0]["tiny"] is f
