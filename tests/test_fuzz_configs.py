"""Generated bad input never ends in a traceback.

Configs mutated from examples/fischer2011.yaml (wrong types, missing and unknown keys,
NaN/inf/huge/negative numbers, wrong lengths, bad expressions, bad encodings, duplicate keys,
broken YAML) are run through ``auvsym info`` in process (``auvsym.cli.main.main``, stdout and
stderr captured): each must exit 0, 1 or 2, never with a traceback, and an exit 2 is one line
on stderr. Generated ``--json`` paths (missing parents, files and directories in the way,
symlinks, trailing slashes) must be written or refused in one line with exit 2.

The slow tests (``-m slow``) run 1000 configs and 300 paths; the default run keeps a small
deterministic sample of each.
"""

from __future__ import annotations

import collections
import contextlib
import copy
import io
import json
import math
import os
import tempfile
import warnings
from pathlib import Path

import pytest
import yaml
from helpers import PAPER_CONFIG
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auvsym.cli.main import main

pytestmark = pytest.mark.e2e

BASE = yaml.safe_load(PAPER_CONFIG.read_text())

#: Tallies of the runs of this session (printed by the slow tests: the counts in the report).
TALLY: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)


def run_main(*args) -> tuple[int, str, str]:
    """``auvsym ARGS`` in process, with the warning filters of a real run (pytest's turn every
    warning into an error; the command prints them as ``auvsym: warning: ...`` lines)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings():
        warnings.simplefilter("default")
        code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def _errors_and_warnings(err: str) -> tuple[list[str], list[str]]:
    lines = err.strip().splitlines()
    warned = [ln for ln in lines if ln.startswith("auvsym: warning: ")]
    return [ln for ln in lines if ln not in warned], warned


@pytest.fixture(scope="module")
def workdir():
    with tempfile.TemporaryDirectory(prefix="auvsym-fuzz-") as d, pytest.MonkeyPatch.context() \
            as mp:
        mp.setenv("AUVSYM_CACHE", str(Path(d) / "cache"))  # where a traceback file would go
        yield Path(d)


# ----------------------------------------------------------------------------- configs
NUMBERS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-320, 0, 0.0, -1, -0.5, 1.5, 3,
           10**30, 2**63, 10**400, -(10**400), 1e-12, 200, 201, 1e6]
EXPRESSIONS = ["__import__('os').system('true')", "t**t**t", "1/0", "sqrt(-1)", "sin(", "t t",
               "exp(1000*t)", "lambda: 0", "9^9^9", "t.real", "t[0]", "'s'", "t if t else 0",
               "", " ", "\u221e", "open('x')", "log(t)", "q(t)", "2*sin(t/10", "1e999", "0x10",
               "t;t", "t=1", "((((((((t))))))))", "abs(t)", "pi*t", "t/0.0", "-t^2", "2**-1",
               "sin(t, t)", "exp(exp(t))", "n(t)", "u*v", "A*t", "(" * 60 + "t" + ")" * 60]
KEYS = ["alpah", "Gains", "k1 ", "", "1", "base_dir", "__class__", "R_op", "unknown", "eta_d"]

scalars = st.one_of(st.none(), st.booleans(), st.integers(-1000, 1000), st.sampled_from(NUMBERS),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                    st.sampled_from(EXPRESSIONS))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=8),
    st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=5)), inner, max_size=3)),
    max_leaves=10)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


def _get(node, path):
    for k in path:
        node = node[k]
    return node


@st.composite
def mutated_config(draw) -> tuple[dict, list[str]]:
    cfg = copy.deepcopy(BASE)
    done = []
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(cfg) if p]
        if not paths:
            break
        op = draw(st.sampled_from(["replace", "delete", "unknown_key", "resize", "expression",
                                   "number", "number", "type_swap", "scale", "scale"]))
        if op in ("number", "scale"):
            numeric = [p for p in paths if isinstance(_get(cfg, p), (int, float))
                       and not isinstance(_get(cfg, p), bool)]
            paths = numeric or paths
        elif op == "expression":
            expr = [p for p in paths if isinstance(_get(cfg, p), str) and len(p) >= 3]
            paths = expr or paths
        elif op == "resize":
            paths = [p for p in paths if isinstance(_get(cfg, p), list)] or paths
        elif op == "unknown_key":
            paths = [p for p in paths if isinstance(_get(cfg, p), dict)] or paths
        path = draw(st.sampled_from(paths))
        parent, key = _get(cfg, path[:-1]), path[-1]
        cur = parent[key]
        if op == "delete":
            del parent[key]
        elif op == "unknown_key" and isinstance(cur, dict):
            cur[draw(st.sampled_from(KEYS))] = draw(scalars)
        elif op == "resize" and isinstance(cur, list):
            if cur and draw(st.booleans()):
                cur.pop(draw(st.integers(0, len(cur) - 1)))
            else:
                cur.append(copy.deepcopy(cur[0]) if cur and draw(st.booleans()) else draw(scalars))
        elif op == "expression":
            parent[key] = draw(st.one_of(st.sampled_from(EXPRESSIONS), st.text(max_size=10)))
        elif op == "number":
            parent[key] = draw(st.sampled_from(NUMBERS))
        elif op == "scale" and isinstance(cur, (int, float)) and not isinstance(cur, bool):
            # often still valid: reaches the model, the network and the region checks
            parent[key] = type(cur)(cur * draw(st.sampled_from([0.5, 2, 3, 10, -1, 1e3])))
        elif op == "type_swap":
            parent[key] = draw(st.sampled_from([[cur], {"value": cur}, str(cur), None]))
        else:
            parent[key] = draw(values)
        done.append(f"{op}:{'.'.join(map(str, path))}")
    return cfg, done


@st.composite
def config_bytes(draw) -> tuple[bytes, str]:
    cfg, ops = draw(mutated_config()) if draw(st.integers(0, 9)) else (copy.deepcopy(BASE), [])
    text = yaml.safe_dump(cfg, sort_keys=False, allow_unicode=True)
    kind = draw(st.sampled_from(["yaml"] * 8 + ["duplicate", "duplicate_nested", "bad_bytes",
                                                "truncate", "control", "bom", "latin1", "utf16",
                                                "flip", "tab", "alias_bomb", "empty"]))
    data = text.encode("utf-8")
    if kind == "duplicate":
        section = draw(st.sampled_from(list(BASE)))
        data += f"\n{section}: {json.dumps(BASE[section])}\n".encode()
    elif kind == "duplicate_nested" and "  k1:" in text:
        data = text.replace("  k1:", "  k1: 1\n  k1:", 1).encode()
    elif kind == "bad_bytes":
        pos = draw(st.integers(0, len(data)))
        data = data[:pos] + draw(st.sampled_from([b"\xff", b"\xc3\x28", b"\xe2\x82", b"\x80",
                                                  b"\xfe\xff"])) + data[pos:]
    elif kind == "truncate":
        data = data[:draw(st.integers(0, len(data)))]
    elif kind == "control":
        pos = draw(st.integers(0, len(data)))
        data = data[:pos] + draw(st.sampled_from([b"\x00", b"\x07", b"\x1b", b"\r"])) + data[pos:]
    elif kind == "bom":
        data = b"\xef\xbb\xbf" + data
    elif kind == "latin1":
        data = ("# caf\u00e9\n" + text).encode("latin-1", errors="replace")
    elif kind == "utf16":
        data = text.encode("utf-16")
    elif kind == "flip" and data:
        pos = draw(st.integers(0, len(data) - 1))
        data = data[:pos] + bytes([draw(st.integers(0, 255))]) + data[pos + 1:]
    elif kind == "tab":
        data = text.replace("\n  ", "\n\t", 1).encode()
    elif kind == "alias_bomb":
        lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
        lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 7)]
        data = ("\n".join(lines) + "\n").encode() + data
    elif kind == "empty":
        data = draw(st.sampled_from([b"", b"\n", b"---\n", b"~\n", b"[]\n", b"42\n"]))
    return data, "+".join([kind, *ops])


def check_config(workdir: Path, data: bytes, what: str) -> None:
    path = workdir / "config.yaml"
    path.write_bytes(data)
    code, _, err = run_main("info", path)
    TALLY["configs"][code] += 1
    TALLY["config kinds"][what.split("+")[0]] += 1
    assert code in (0, 1, 2), (what, code, err)
    assert "Traceback" not in err, (what, err)
    lines, warned = _errors_and_warnings(err)
    if warned:
        TALLY["config runs with a warning line"][code] += 1
        for line in warned:
            TALLY["warnings"][line[:110]] += 1
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith("auvsym: error: "), (what, err)
    else:
        assert lines == [], (what, err)


_CONFIG_SETTINGS = dict(deadline=None, database=None, print_blob=True,
                        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                               HealthCheck.filter_too_much])


@settings(max_examples=40, derandomize=True, **_CONFIG_SETTINGS)
@given(case=config_bytes())
def test_mutated_configs_never_end_in_a_traceback(workdir, case):
    check_config(workdir, *case)


@pytest.mark.slow
@settings(max_examples=1000, **_CONFIG_SETTINGS)
@given(case=config_bytes())
def test_a_thousand_mutated_configs_never_end_in_a_traceback(workdir, case):
    check_config(workdir, *case)


# ------------------------------------------------------------------------------ output paths
COMPONENTS = ["afile", "adir", "inner.json", "sub", "link_file", "link_dir", "dangling", "new",
               "new.json", ".", "..", "x y.json", "\u00fcn\u00ef.json", "adir/afile2"]


def _layout(root: Path) -> None:
    (root / "adir" / "sub").mkdir(parents=True)
    (root / "afile").write_text("a file")
    (root / "adir" / "inner.json").write_text("{}")
    (root / "adir" / "afile2").write_text("another file")
    (root / "link_file").symlink_to(root / "afile")
    (root / "link_dir").symlink_to(root / "adir")
    (root / "dangling").symlink_to(root / "nowhere" / "x.json")


@st.composite
def output_path(draw) -> tuple[list[str], str]:
    parts = draw(st.lists(st.sampled_from(COMPONENTS), min_size=1, max_size=4))
    return parts, draw(st.sampled_from(["", "", "", "/"]))


def _junk(root: Path) -> list[str]:
    return [str(p) for p in root.rglob("*") if ".tmp" in p.name or "auvsym-probe" in p.name]


def _quick_config(workdir: Path) -> Path:
    """The paper's config without disturbance and with a straight line: the cheapest `info`
    (the paths, not the config, are under test)."""
    path = workdir / "quick.yaml"
    if not path.exists():
        cfg = copy.deepcopy(BASE)
        cfg["disturbance"] = {"model": "none"}
        cfg["trajectories"][0]["eta_d"] = ["t/20", "2", "0", "0", "0", "0"]
        path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def check_output_path(workdir: Path, parts: list[str], tail: str) -> None:
    config = _quick_config(workdir)
    root = Path(tempfile.mkdtemp(dir=workdir, prefix="paths-"))
    _layout(root)
    target = str(root / "/".join(parts)) + tail
    was_dir = os.path.isdir(target)
    plain = (not tail and os.path.isdir(os.path.dirname(target)) and not was_dir
             and parts[-1] not in (".", ".."))
    code, _, err = run_main("info", config, "--json", target)
    TALLY["paths"][code] += 1
    assert code in (0, 2), (target, code, err)
    assert "Traceback" not in err, (target, err)
    if code == 0:
        assert os.path.isfile(target), target
        assert json.loads(Path(target).read_text())["state_dimension"]["closed_loop"] == 149
    else:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "--json" in lines[0], (target, err)
    if was_dir:
        assert code == 2, target
    if plain:
        assert code == 0, (target, err)
    assert _junk(root) == [], target


@settings(max_examples=10, derandomize=True, deadline=None, database=None)
@given(case=output_path())
def test_generated_output_paths_are_written_or_refused(workdir, case):
    check_output_path(workdir, *case)


@pytest.mark.slow
@settings(max_examples=300, deadline=None, database=None, print_blob=True)
@given(case=output_path())
def test_three_hundred_generated_output_paths(workdir, case):
    check_output_path(workdir, *case)


@pytest.mark.slow
def test_fuzz_counts():
    """Print the tallies of the slow runs above (run in the same session: -m slow -s)."""
    for name, counter in sorted(TALLY.items()):
        print(f"\n{name}: {sum(counter.values())} runs: "
              + ", ".join(f"{k}: {v}" for k, v in sorted(counter.items(), key=str)))
