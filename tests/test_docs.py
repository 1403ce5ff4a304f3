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
