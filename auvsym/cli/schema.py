"""``auvsym schema [--vehicle] [--out FILE]``: the JSON Schema of a config (or of a vehicle file).

Editors with a YAML language server complete and check a config against it (for example a
``# yaml-language-server: $schema=auvsym-config.schema.json`` first line). It is pydantic's
schema of :class:`auvsym.config.Config` in the spelling a file uses: rise_nn's ``gains`` and
``network`` under ``controller.settings`` (the old top-level keys marked deprecated), and no
``base_dir`` (the loader sets it). ``--vehicle``: one schema per registered model form, chosen
by ``model_form``.

Exit codes: 0 written; 2 usage error (``--out`` is checked first).
"""

from __future__ import annotations

import copy
import json
import sys
from typing import Any

from auvsym.cli.common import HelpFormatter

__all__ = ["register", "config_schema", "vehicle_schema"]

DIALECT = "https://json-schema.org/draft/2020-12/schema"


def config_schema() -> dict[str, Any]:
    """The JSON Schema of a config file as written."""
    from auvsym.config.schema import RISE_SECTIONS, Config, RiseNNSettings

    out = copy.deepcopy(Config.model_json_schema())
    props = out["properties"]
    props.pop("base_dir", None)
    for key in RISE_SECTIONS:  # the old spelling: still read, not to be written
        props[key] = {**props[key], "deprecated": True,
                      "description": f"old spelling of controller.settings.{key} (rise_nn)"}
    rise = RiseNNSettings.model_json_schema(ref_template="#/$defs/{model}")
    out["$defs"].update(rise.pop("$defs", {}))
    out["$defs"]["RiseNNSettings"] = rise
    ctrl = out["$defs"]["ControllerConfig"]
    ctrl["allOf"] = [{
        "if": {"properties": {"type": {"const": "rise_nn"}}},
        "then": {"properties": {"settings": {"$ref": "#/$defs/RiseNNSettings"}}},
    }]
    return {"$schema": DIALECT, **out, "title": "auvsym config"}


def vehicle_schema() -> dict[str, Any]:
    """The JSON Schema of a vehicle file: one branch per registered model form."""
    from auvsym.model.vehicles.registry import form_names, vehicle_form

    defs: dict[str, Any] = {}
    branches = []
    for name in form_names():
        # the forms' own models may share names (two forms have an AddedMassEntry): each
        # form's definitions are prefixed with the form
        s = copy.deepcopy(vehicle_form(name).schema.model_json_schema(
            ref_template=f"#/$defs/{name}.{{model}}"))
        defs.update({f"{name}.{k}": v for k, v in s.pop("$defs", {}).items()})
        defs[f"form_{name}"] = s
        branches.append({"if": {"properties": {"model_form": {"const": name}},
                                "required": ["model_form"]},
                         "then": {"$ref": f"#/$defs/form_{name}"}})
    return {"$schema": DIALECT, "title": "auvsym vehicle file", "type": "object",
            "required": ["model_form"],
            "properties": {"model_form": {"enum": form_names(),
                                          "description": "the file's model form"}},
            "allOf": branches, "$defs": defs}


def register(subparsers) -> None:
    """Add the ``schema`` subcommand."""
    p = subparsers.add_parser(
        "schema", help="print the JSON Schema of a config (or of a vehicle file)",
        description="Print the JSON Schema of a config file (--vehicle: of a vehicle file), "
                    "for editors that complete and check YAML against a schema. docs/config.md "
                    "lists the same keys.", formatter_class=HelpFormatter)
    p.add_argument("--vehicle", action="store_true", help="the schema of a vehicle file")
    p.add_argument("--out", metavar="FILE", help="write it to FILE instead of stdout")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from auvsym._io import atomic_write_text, check_outputs

    if args.out:
        check_outputs(files=[("--out", args.out)])
    text = json.dumps(vehicle_schema() if args.vehicle else config_schema(), indent=2) + "\n"
    if args.out:
        atomic_write_text(args.out, text)
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0
