"""A config with check-gains' suggested gains: ``auvsym check-gains CONFIG --write-config FILE``.

The written file is the original YAML mapping, with the same keys, in which ``gains.alpha``,
``gains.beta`` and ``gains.ks`` take the suggested values (``k1`` unchanged; ``ks`` unchanged too
when no k_s is suggested); a relative vehicle path is rewritten so that it still names the same
file from the new folder. Each gain keeps its form: a scalar stays a scalar, a 6-vector becomes
a 6-vector of the suggested value. Comments of the original are not kept (YAML loses them); a
header says where the file comes from.
"""

from __future__ import annotations

import copy
import math
import os
from pathlib import Path

import yaml

from auvsym.config.schema import rise_section
from auvsym.errors import ConfigError

__all__ = ["SuggestedConfig", "config_with_suggested_gains", "render"]


class SuggestedConfig:
    """The mapping to write, what was replaced, and ``warning``: one line saying why the
    written config will not pass (35d), or None when the check suggested a k_s."""

    def __init__(self, data: dict, replaced: dict[str, float], warning: str | None):
        self.data = data
        self.replaced = replaced
        self.warning = warning


def _like(original, value: float):
    """``value`` in the form of ``original``: a list of the same length or a scalar."""
    if isinstance(original, list):
        return [float(value)] * len(original)
    return float(value)


def _vehicle_path(vehicle, source_dir: Path, target_dir: Path):
    """A relative vehicle path as seen from ``target_dir`` (built-in names unchanged)."""
    if not isinstance(vehicle, str) or not (vehicle.endswith((".yaml", ".yml")) or
                                            "/" in vehicle):
        return vehicle
    p = Path(vehicle).expanduser()
    if p.is_absolute():
        return vehicle
    absolute = (source_dir / p).resolve()
    try:
        return os.path.relpath(absolute, target_dir.resolve())
    except ValueError:  # another drive (Windows): no relative path
        return str(absolute)


def config_with_suggested_gains(data: dict, suggested: dict, *, source: str | os.PathLike,
                                target: str | os.PathLike) -> SuggestedConfig:
    """The config mapping ``data`` (read from ``source``) with the suggested gains of a
    check-gains result (its ``suggested`` entry), to be written at ``target``."""
    out = copy.deepcopy(data)
    if not isinstance(out, dict) or not rise_section(out, "gains"):
        raise ConfigError(f"{source}: expected a mapping with the rise_nn gains "
                          f"(controller.settings.gains)")
    gains = rise_section(out, "gains")
    replaced: dict[str, float] = {}
    for key in ("alpha", "beta", "ks"):
        value = suggested.get(key)
        if value is None or not math.isfinite(float(value)):
            continue
        gains[key] = _like(gains.get(key), float(value))
        replaced[key] = float(value)
    if "vehicle" in out:
        out["vehicle"] = _vehicle_path(out["vehicle"], Path(source).resolve().parent,
                                       Path(target).parent)
    warning = None
    if suggested.get("held"):
        warning = "written with the configured gains: they hold for certain (nothing suggested)"
    elif suggested.get("ks") is None:
        if suggested.get("region_admits_35d") is False:
            why = (f"(35d) cannot be met inside the admissible region (y(0) needs a radius of at "
                   f"least {suggested['s_required_lower_bound']:.4g}, region.R_op must stay "
                   f"below {suggested['R_op_limit']:.4g})")
        else:
            why = "no k_s satisfies (35d) with these bounds"
        warning = (f"written with the suggested alpha and beta (ks unchanged), but it will not "
                   f"pass (35d): {why}")
    return SuggestedConfig(out, replaced, warning)


def render(sc: SuggestedConfig, source: str | os.PathLike) -> str:
    """The YAML text of ``sc``, with a header naming the source and the replaced gains."""
    what = ", ".join(f"{k} = {v:.6g}" for k, v in sc.replaced.items()) or "nothing"
    head = (f"# Written by `auvsym check-gains {source} --write-config`: the config of "
            f"{source}\n# with the suggested gains ({what}); k1 unchanged.\n")
    if sc.warning:
        head += f"# WARNING: {sc.warning}\n"
    return head + yaml.safe_dump(sc.data, sort_keys=False, default_flow_style=None)
