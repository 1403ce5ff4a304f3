"""A hash of a validated configuration, whole and per top-level section.

``auvsym check-gains --json`` records it (``config_sha256``, ``config_sections_sha256``) and
``auvsym simulate --check-json`` compares it with the config it runs, so a result computed for
other gains (or another vehicle, trajectory set, region, ...) is not silently reused.

The hash is taken over a canonical JSON dump of the validated :class:`~auvsym.config.Config`
(``model_dump(mode="json")``: defaults filled in, numbers as validated, ``base_dir`` left out,
keys sorted), plus the SHA-256 of the vehicle file's content when the caller gives it (the
``vehicle`` section then changes when the file does, not when it moves).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from typing import Any

from auvsym.config.schema import Config

__all__ = ["SECTIONS", "CHECK_SECTIONS", "fingerprint", "differing_sections"]

#: The top-level sections of a config, in schema order.
SECTIONS: tuple[str, ...] = tuple(k for k in Config.model_fields if k != "base_dir")

#: The sections a check-gains result depends on: all but ``simulation`` (which check-gains does
#: not read; a new horizon or tolerance keeps a saved result valid).
CHECK_SECTIONS: tuple[str, ...] = tuple(k for k in SECTIONS if k != "simulation")


def _canonical(value: Any) -> bytes:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      default=str).encode("ascii")


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def fingerprint(config: Config, vehicle_file: bytes | None = None) -> dict[str, Any]:
    """``{"sha256": whole config, "sections": {section: sha256}}`` for ``config``.

    Parameters
    ----------
    config : Config
        A validated configuration.
    vehicle_file : bytes, optional
        The content of the vehicle file the config names (or of the built-in vehicle's data
        file); folded into the ``vehicle`` section and the whole hash.
    """
    data = config.model_dump(mode="json")
    data.pop("base_dir", None)
    vehicle_sha = None if vehicle_file is None else _sha(vehicle_file)
    sections = {}
    for key in SECTIONS:
        value = data.get(key)
        if key == "vehicle":
            value = {"vehicle": value, "file_sha256": vehicle_sha}
        sections[key] = _sha(_canonical(value))
    whole = _sha(_canonical({"config": data, "vehicle_file_sha256": vehicle_sha}))
    return {"sha256": whole, "sections": sections}


def differing_sections(recorded: Mapping[str, str], current: Mapping[str, str],
                       sections: tuple[str, ...] = CHECK_SECTIONS) -> list[str]:
    """The sections among ``sections`` whose hashes differ between two fingerprints' section
    maps (a section missing from ``recorded`` counts as different)."""
    return [k for k in sections if recorded.get(k) != current.get(k)]
