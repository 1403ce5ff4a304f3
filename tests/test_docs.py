"""The Python code blocks of README.md and docs/architecture.md run as written.

Each document's blocks run in order in one fresh interpreter (later blocks may use names of
earlier ones), from the repository root, as a reader would paste them.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import PAPER_CONFIG, ROOT

pytestmark = pytest.mark.e2e

_BLOCK = re.compile(r"^```python\n(.*?)^```", re.M | re.S)


def python_blocks(path: Path) -> list[str]:
    return _BLOCK.findall(path.read_text(encoding="utf-8"))


#: what a document's blocks must print, beyond running (docs/architecture.md: the two worked
#: examples say their closed loop ran and converged)
PRINTS = {"README.md": [], "docs/architecture.md": ["PID: success True", "box: success True"]}


@pytest.mark.slow
@pytest.mark.parametrize("doc", ["README.md", "docs/architecture.md"])
def test_code_blocks_run(doc, tmp_path):
    blocks = python_blocks(ROOT / doc)
    assert blocks, f"{doc} has no python block"
    script = tmp_path / "blocks.py"
    script.write_text("\n\n".join(blocks))
    proc = subprocess.run([sys.executable, str(script)], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, f"{doc}:\n{proc.stdout}\n{proc.stderr}"
    for line in PRINTS[doc]:
        assert line in proc.stdout, f"{doc} did not print {line!r}:\n{proc.stdout}"


def test_example_config_comment_quotes_what_info_computes():
    """The paper config's comment on ||z(0)|| is the figure `auvsym info` reports."""
    import auvsym

    text = (PAPER_CONFIG).read_text()
    quoted = float(re.search(r"gives \|\|z\(0\)\|\| = ([0-9.]+)", text).group(1))
    z0 = auvsym.build_problem(PAPER_CONFIG).initial_errors()["z_norm"]
    assert quoted == float(f"{z0:.4g}")


def test_config_reference_is_the_schema():
    """docs/config.md's key tables are what the schema generates, and name every key of every
    section model (a new key without a row fails here)."""
    from auvsym.config import reference, schema

    text = (ROOT / "docs" / "config.md").read_text(encoding="utf-8")
    i, j = text.index(reference.BEGIN) + len(reference.BEGIN), text.index(reference.END)
    assert text[i:j].strip() == reference.tables().strip(), (
        "docs/config.md is stale: run `python -m auvsym.config.reference --write "
        "docs/config.md`")
    block = text[i:j]
    for _heading, _path, model in reference.SECTIONS:
        for name, field in model.model_fields.items():
            assert f"| `{field.alias or name}` |" in block, (model.__name__, name)
    for name in schema.Config.model_fields:
        if name not in ("base_dir", "gains", "network"):
            assert f"| `{name}` |" in block, name


def _properties(schema: dict, node: dict, seen: set) -> set[str]:
    """Every property name reachable from ``node`` in a JSON Schema (through $ref, anyOf,
    allOf, if/then, items and additionalProperties)."""
    out: set[str] = set()
    if not isinstance(node, dict):
        return out
    ref = node.get("$ref")
    if ref:
        name = ref.rsplit("/", 1)[-1]
        if name not in seen:
            seen.add(name)
            out |= _properties(schema, schema["$defs"][name], seen)
    for key, sub in node.get("properties", {}).items():
        out.add(key)
        out |= _properties(schema, sub, seen)
    for key in ("anyOf", "allOf", "oneOf"):
        for sub in node.get(key, []):
            out |= _properties(schema, sub, seen)
    for key in ("if", "then", "items", "additionalProperties"):
        out |= _properties(schema, node.get(key), seen)
    return out


@pytest.mark.parametrize("vehicle", [False, True], ids=["config", "vehicle"])
def test_every_property_of_the_schema_is_in_the_config_reference(run_cli, tmp_path, vehicle):
    """`auvsym schema [--vehicle]` (the JSON Schema editors use) and docs/config.md agree: every
    property the schema knows has a row in the reference."""
    import json

    out = tmp_path / "s.json"
    proc = run_cli("schema", *(["--vehicle"] if vehicle else []), "--out", out)
    assert proc.returncode == 0 and f"wrote {out}" in proc.stderr, proc.stderr
    schema = json.loads(out.read_text())
    assert schema["$schema"].startswith("https://json-schema.org/")
    names = _properties(schema, schema, set())
    assert len(names) > (40 if vehicle else 50)
    text = (ROOT / "docs" / "config.md").read_text(encoding="utf-8")
    missing = sorted(n for n in names if f"| `{n}` |" not in text)
    assert not missing, missing


def test_the_shipped_configs_use_only_keys_the_schema_knows():
    """Each key path of every example config (and of the shipped vehicle files) is a property
    of the schema at that place: a key the schema does not know would be refused."""
    import yaml

    from auvsym.cli.schema import config_schema, vehicle_schema

    def walk(schema, node, data, path):
        while "$ref" in node:
            node = schema["$defs"][node["$ref"].rsplit("/", 1)[-1]]
        branches = [b for b in node.get("anyOf", []) if b.get("type") != "null"]
        if branches and "properties" not in node:
            node = branches[0]
            while "$ref" in node:
                node = schema["$defs"][node["$ref"].rsplit("/", 1)[-1]]
        if isinstance(data, dict):
            props = dict(node.get("properties", {}))
            for cond in node.get("allOf", []):
                const = cond.get("if", {}).get("properties", {})
                if all(data.get(k) == v.get("const") for k, v in const.items()):
                    then = cond["then"]
                    while "$ref" in then:
                        then = schema["$defs"][then["$ref"].rsplit("/", 1)[-1]]
                    props.update(then.get("properties", {}))
            extra = node.get("additionalProperties")
            for k, v in data.items():
                sub = props.get(k, extra if isinstance(extra, dict) else None)
                assert sub is not None, f"{path}.{k}"
                walk(schema, sub, v, f"{path}.{k}")
        elif isinstance(data, list) and "items" in node:
            for i, v in enumerate(data):
                walk(schema, node["items"], v, f"{path}[{i}]")

    cs = config_schema()
    for p in sorted((ROOT / "examples").glob("*.yaml")):
        data = yaml.safe_load(p.read_text())
        data.setdefault("controller", {}).setdefault("type", "rise_nn")
        walk(cs, cs, data, p.name)
    vs = vehicle_schema()
    vehicles = sorted((ROOT / "auvsym" / "model" / "vehicles" / "data").glob("*.yaml")) + \
        sorted((ROOT / "examples" / "vehicles").glob("*.yaml"))
    assert vehicles
    for p in vehicles:
        data = yaml.safe_load(p.read_text())
        form = next(b["then"] for b in vs["allOf"]
                    if b["if"]["properties"]["model_form"]["const"] == data["model_form"])
        walk(vs, form, data, p.name)
