"""The check-gains result as the simulation layer reads it: a versioned, typed record.

``auvsym check-gains --json`` writes :meth:`CheckResult.to_dict` (``record_version``
:data:`RECORD_VERSION`); ``simulate``, ``roa`` and their theorem checks read it back through
:meth:`CheckRecord.from_json`, which checks the shape of every part they use and upgrades
an older file, so no consumer reads the JSON by key on its own.

Versions:

* 1 (no ``record_version``; up to auvsym 0.x of 2026-12-21): the suggested k_s was spelled
  ``suggested.k_s`` / ``suggested.k_s_note``.
* 2: every gain is spelled as in the config (``ks``): ``suggested.ks``, ``suggested.ks_note``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from auvsym.errors import ConfigError

__all__ = ["RECORD_VERSION", "CheckRecord"]

#: The version of the check-gains JSON this auvsym writes (``record_version``).
RECORD_VERSION = 2

_RENAMED_V1 = {"k_s": "ks", "k_s_note": "ks_note"}


def _mapping(data: Mapping, key: str, where: str, optional: bool = False) -> Mapping | None:
    value = data.get(key)
    if value is None and (optional or key not in data):
        if optional:
            return None
        raise ConfigError(f"{where}: not a check-gains result: `{key}` is missing (expected the "
                          f"JSON object of `auvsym check-gains --json`)")
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where}: not a check-gains result: `{key}` must be an object; "
                          f"received {type(value).__name__}")
    return value


@dataclass(frozen=True)
class CheckRecord:
    """What the simulation layer reads of a check-gains result.

    Attributes
    ----------
    verdict : "holds" or "fails"
    certain : bool
        The verdict is certain (every step discharged but the named assumptions).
    bounds : Mapping
        ``bounds.<figure>``: value, method, estimate, bound, t_domain, validation hook.
    choices : Mapping
        The derived quantities (lambda1, beta2, R_op, s_required, the certified radius, ...).
    suggested : Mapping
        The suggested gains (``alpha``, ``beta``, ``ks`` and notes).
    sampled : Mapping or None
        The sampled loop's necessary condition (check-gains' ``sampled`` section).
    sections : Mapping or None
        ``config_sections_sha256``: which config the result was made for (None: not recorded).
    version : int
        The record version it was read from (it is held upgraded to :data:`RECORD_VERSION`).
    data : Mapping
        The whole result, upgraded (for writing it out again).
    """

    verdict: str
    certain: bool
    bounds: Mapping[str, Any]
    choices: Mapping[str, Any]
    suggested: Mapping[str, Any]
    sampled: Mapping[str, Any] | None
    sections: Mapping[str, str] | None
    version: int
    data: Mapping[str, Any] = field(repr=False)

    @classmethod
    def from_json(cls, data: Any, where: str = "check-gains result") -> CheckRecord:
        """Read a check-gains JSON object (as ``json.load`` gives it); ConfigError naming
        ``where`` and the key when it is not one, or is of a newer version."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where}: not a check-gains result (expected the JSON object of "
                              f"`auvsym check-gains --json`)")
        version = data.get("record_version", 1)
        if not isinstance(version, int) or isinstance(version, bool) or version < 1:
            raise ConfigError(f"{where}: `record_version` must be an integer >= 1; received "
                              f"{version!r}")
        if version > RECORD_VERSION:
            raise ConfigError(f"{where}: record_version {version} was written by a newer auvsym "
                              f"(this one reads up to {RECORD_VERSION}); upgrade auvsym or run "
                              f"check-gains again")
        out = dict(data)
        bounds = _mapping(out, "bounds", where)
        choices = _mapping(out, "choices", where)
        suggested = dict(_mapping(out, "suggested", where, optional=True) or {})
        if version == 1:
            suggested = {_RENAMED_V1.get(k, k): v for k, v in suggested.items()}
        out["suggested"], out["record_version"] = suggested, RECORD_VERSION
        verdict = out.get("verdict")
        if verdict not in ("holds", "fails"):
            raise ConfigError(f"{where}: not a check-gains result: `verdict` must be \"holds\" "
                              f"or \"fails\"; received {verdict!r}")
        certain = out.get("certain")
        if not isinstance(certain, bool):
            raise ConfigError(f"{where}: not a check-gains result: `certain` must be true or "
                              f"false; received {certain!r}")
        sections = _mapping(out, "config_sections_sha256", where, optional=True)
        return cls(verdict=verdict, certain=certain, bounds=bounds or {},
                   choices=choices or {}, suggested=suggested,
                   sampled=_mapping(out, "sampled", where, optional=True),
                   sections=sections, version=version, data=out)

    def to_json(self) -> dict[str, Any]:
        """The whole result as check-gains writes it (``record_version`` current)."""
        return dict(self.data)

    @property
    def certified(self) -> bool:
        """The verdict holds and is certain: the theorem's predictions apply."""
        return self.verdict == "holds" and self.certain

    def choice(self, key: str) -> Any:
        """``choices.<key>`` or None."""
        return self.choices.get(key)
