"""The YAML configuration schema (pydantic) and its loader.

Every field documents its unit. Loading validates everything before any work starts; errors
name the key path, what was expected and what was received, and raise
:class:`~auvsym.errors.ConfigError` (the CLI exits with status 2). Expression strings are kept as
text here and parsed later by :mod:`auvsym.model.expressions` (an ``ast`` whitelist, never
``eval``).
"""

from __future__ import annotations

import copy
import math
import re
import warnings
from pathlib import Path
from typing import Annotated, Any, Literal, Union, cast

import numpy as np
import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from auvsym.config.errors import format_validation_error, suggest
from auvsym.errors import ConfigError
from auvsym.layout import NN_INPUT_SIZE, per_axis

__all__ = [
    "Config",
    "TrajectoryConfig",
    "DisturbanceConfig",
    "NoiseConfig",
    "GainsConfig",
    "NetworkConfig",
    "InitialStateConfig",
    "RegionConfig",
    "EstimationConfig",
    "SimulationConfig",
    "ControllerConfig",
    "RiseNNSettings",
    "ConfigDeprecation",
    "RISE_SECTIONS",
    "rise_section",
    "load",
    "load_yaml",
    "read_text",
    "UniqueKeyLoader",
    "MAX_YAML_NODES",
    "from_dict",
]

# allow_inf_nan=False: .inf, -.inf and .nan are refused in every float field ("Input should be
# a finite number"), with the key named; no field of the schema has a use for them.
_FROZEN = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=False,
                     allow_inf_nan=False)


def _exactly(n: int, what: str = "values") -> BeforeValidator:
    """Refuse a list of another length than ``n`` with one message ("expected exactly 6
    values; received 5"), before pydantic's "at least" / "at most" pair."""
    def check(value):
        if isinstance(value, (list, tuple)) and len(value) != n:
            raise ValueError(f"expected exactly {n} {what}; received {len(value)}")
        return value
    return BeforeValidator(check)


def _number_as_text(value):
    """A YAML number where an expression goes (``0``, ``1.5``) is that constant's text."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"expected an expression or a finite number; received {value}")
        return repr(value)
    return str(value)


Vector6 = Annotated[list[float], Field(min_length=6, max_length=6), _exactly(6)]
Gain = Union[float, Vector6]  # noqa: UP007 (a runtime alias)
#: An expression text; a number is accepted as its constant.
Expression = Annotated[str, BeforeValidator(_number_as_text)]
Expressions6 = Annotated[list[Expression], Field(min_length=6, max_length=6),
                         _exactly(6, "expressions")]


def _finite(value, where: str):
    a = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{where} must be finite; received {value!r}")
    return value


class _Model(BaseModel):
    model_config = _FROZEN


class TrajectoryConfig(_Model):
    """One desired trajectory family: eta_d(t; parameters) over [0, horizon]."""

    name: str = Field("trajectory", description="label used in reports")
    eta_d: Expressions6 = Field(
        ...,
        description="six expressions in t [s] and the declared parameters: x, y, z [m], "
        "phi, theta, psi [rad]; a number is a constant",
    )
    horizon: float = Field(..., gt=0, description="end of the time window [s]")
    parameters: dict[str, float | list[float]] = Field(
        default_factory=dict,
        description="parameter boxes: name -> value (fixed) or [low, high] (units as used)",
    )
    nominal: dict[str, float] | None = Field(
        None, description="parameter values for the simulation (default: box mid-points)")

    @field_validator("parameters")
    @classmethod
    def _boxes(cls, v):
        for name, box in v.items():
            if not name.isidentifier() or name in ("t", "pi"):
                raise ValueError(f"parameter name `{name}` must be an identifier other than t, pi")
            if isinstance(box, list):
                if len(box) != 2 or box[0] > box[1]:
                    raise ValueError(f"parameter `{name}`: expected [low, high] with low <= high; "
                                     f"received {box}")
            _finite(box, f"parameter `{name}`")
        return v

    def box(self) -> dict[str, tuple[float, float]]:
        return {k: (cast(tuple[float, float], tuple(b)) if isinstance(b, list)
                    else (float(b), float(b)))
                for k, b in self.parameters.items()}


class NoiseConfig(_Model):
    """A noise channel n(t) in [-1, 1] used in the disturbance."""

    kind: Literal["smooth", "sample_and_hold"] = Field(
        "smooth", description="smooth: seeded band-limited sum of sinusoids (bounded "
        "derivatives); sample_and_hold: the paper's literal rand() held per period")
    seed: int = Field(0, description="random seed")
    bandwidth: float = Field(2.0, gt=0, le=1e6, description="smooth: highest frequency "
                             "[rad/s] (at most 1e6: the derivative bounds grow as its cube)")
    components: int = Field(8, ge=1, le=200, description="smooth: number of sinusoids")
    hold_period: float = Field(0.01, gt=0, description="sample_and_hold: hold time [s]")


class DisturbanceConfig(_Model):
    """tau_d(t, nu) [N, N m] in the body frame."""

    model: Literal["paper", "expression", "none"] = Field(
        "paper", description="paper: [u sin(t/2), 0.5 v sin(t/4), 0.2 w n(t), 0, 0, 0]")
    # pydantic's Field stub infers Never when default_factory is a model class (BaseModel's
    # __init__ takes **data, so the class matches both factory signatures); the arg-type
    # ignores on default_factory=<model class> here and below are for that alone
    noise: NoiseConfig = Field(default_factory=NoiseConfig,  # type: ignore[arg-type]
                               description="paper model: the channel n(t)")
    tau_d: Expressions6 | None = Field(
        None, description="expression model: six expressions in t, u v w p q r and channels; "
        "a number is a constant")
    channels: dict[str, NoiseConfig] = Field(
        default_factory=dict, description="expression model: noise channels by name, "
        "called as name(t)")
    current: list[float] | None = Field(
        None, description="earth-fixed ocean current [m/s] (north, east, down), constant; "
        "enters the plant through the relative velocity (fossen vehicles); the controller and "
        "the bounds do not model it")

    @field_validator("current")
    @classmethod
    def _current3(cls, v):
        if v is not None and (len(v) != 3 or not all(np.isfinite(x) for x in v)):
            raise ValueError(f"expected 3 finite numbers [m/s] (north, east, down); received {v}")
        return v

    @model_validator(mode="after")
    def _consistent(self):
        if self.model == "expression" and self.tau_d is None:
            raise ValueError("model `expression` needs `tau_d` (six expressions)")
        if self.model != "expression" and (self.tau_d is not None or self.channels):
            raise ValueError(f"`tau_d` and `channels` belong to model `expression`, "
                             f"not `{self.model}`")
        return self


class GainsConfig(_Model):
    """RISE gains (18)-(20): scalars or 6-vectors (diagonal matrices), all positive."""

    k1: Gain = Field(..., description="kinematic gain (9) [1/s]")
    ks: Gain = Field(..., description="RISE proportional gain k_s (19)")
    alpha: Gain = Field(..., description="filter gain (11) [1/s]")
    beta: Gain = Field(..., description="sign-term gain (20) [N, N m]")

    @field_validator("k1", "ks", "alpha", "beta")
    @classmethod
    def _positive(cls, v, info):
        a = np.asarray(v, dtype=float)
        _finite(v, f"`{info.field_name}`")
        if np.any(a <= 0):
            raise ValueError(f"`{info.field_name}` must be positive; received {v}")
        return v

    def as_arrays(self) -> dict[str, np.ndarray]:
        return {k: per_axis(getattr(self, k))
                for k in ("k1", "ks", "alpha", "beta")}

    def is_scalar(self, name: str) -> bool:
        a = per_axis(getattr(self, name))
        return bool(np.all(a == a[0]))


class WeightInit(_Model):
    """Initial NN weight estimate."""

    kind: Literal["zeros", "uniform", "matrix"] = Field("zeros", description="how to make it")
    low: float = Field(0.0, description="uniform: lower end")
    high: float = Field(1.0, description="uniform: upper end (exclusive)")
    seed: int = Field(0, description="uniform: random seed (numpy default_rng)")
    value: list[list[float]] | None = Field(None, description="matrix: the entries, row-major")

    @model_validator(mode="after")
    def _interval(self):
        if self.kind == "uniform":
            if self.low > self.high:
                raise ValueError(f"uniform: expected `low` <= `high`; received low {self.low:g}, "
                                 f"high {self.high:g}")
            if not math.isfinite(self.high - self.low):
                raise ValueError(f"uniform: `high` - `low` overflows; received low "
                                 f"{self.low:g}, high {self.high:g}")
        if self.kind == "matrix" and self.value is None:
            raise ValueError("kind `matrix` needs `value` (the rows of the matrix)")
        return self

    def build(self, shape: tuple[int, int], where: str) -> np.ndarray:
        if self.kind == "zeros":
            return np.zeros(shape)
        if self.kind == "uniform":
            return np.random.default_rng(self.seed).uniform(self.low, self.high, size=shape)
        a = _matrix(self.value, f"{where}.value")
        if a.shape != shape:
            raise ConfigError(f"{where}.value: expected shape {shape}; received {a.shape}")
        return a


def _matrix(rows, where: str) -> np.ndarray:
    """``rows`` (a list of lists) as a 2-D array, or a ConfigError for ragged rows."""
    lengths = sorted({len(r) for r in rows or []})
    if len(lengths) > 1:
        raise ConfigError(f"{where}: expected rows of one length; received rows of lengths "
                          f"{', '.join(map(str, lengths))}")
    return np.asarray(rows, dtype=float).reshape(len(rows or []), lengths[0] if lengths else 0)


class NetworkConfig(_Model):
    """NN feedforward (15)-(23)."""

    hidden: int = Field(..., ge=1, le=200, description="N2, hidden neurons")
    Gamma1: float | list[list[float]] = Field(
        ..., description="W_hat adaptation gain: scalar (times I) or (N2+1)x(N2+1) matrix")
    Gamma2: float | list[list[float]] = Field(
        ..., description="V_hat adaptation gain: scalar (times I) or 19x19 matrix")
    W_B: float = Field(..., gt=0, description="squared Frobenius radius of the W ball (12)")
    V_B: float = Field(..., gt=0, description="squared Frobenius radius of the V ball (12)")
    # default_factory=<model class>: see the note in DisturbanceConfig
    W_hat0: WeightInit = Field(default_factory=WeightInit,  # type: ignore[arg-type]
                               description="W_hat(0), (N2+1)x6")
    V_hat0: WeightInit = Field(default_factory=WeightInit,  # type: ignore[arg-type]
                               description="V_hat(0), 19xN2")

    def gamma_matrix(self, which: str) -> np.ndarray:
        n = self.hidden + 1 if which == "Gamma1" else NN_INPUT_SIZE
        g = getattr(self, which)
        if isinstance(g, (int, float)):
            if g <= 0:
                raise ConfigError(f"network.{which}: must be positive; received {g}")
            return float(g) * np.eye(n)
        a = _matrix(g, f"network.{which}")
        if a.shape != (n, n):
            raise ConfigError(
                f"network.{which}: expected a scalar or a {n}x{n} matrix "
                f"({'N2+1' if which == 'Gamma1' else f'the NN input size {NN_INPUT_SIZE}'}); "
                f"received shape {a.shape}")
        try:
            with np.errstate(all="ignore"):
                spd = np.allclose(a, a.T) and np.linalg.eigvalsh(0.5 * (a + a.T)).min() > 0
        except np.linalg.LinAlgError:
            spd = False
        if not spd:
            raise ConfigError(f"network.{which}: must be symmetric positive definite")
        return a

    @model_validator(mode="after")
    def _in_the_balls(self):
        """Gamma1, Gamma2 valid; W_hat(0), V_hat(0) of their shapes and inside the balls."""
        for which in ("Gamma1", "Gamma2"):
            self.gamma_matrix(which)
        W0 = self.W_hat0.build((self.hidden + 1, 6), "network.W_hat0")
        V0 = self.V_hat0.build((NN_INPUT_SIZE, self.hidden), "network.V_hat0")
        with np.errstate(over="ignore"):  # an overflow is inf, which exceeds any ball
            W2, V2 = float(np.sum(W0**2)), float(np.sum(V0**2))
        if W2 > self.W_B:
            raise ConfigError(f"network.W_hat0: ||W_hat(0)||_F^2 = {W2:.6g} exceeds "
                              f"network.W_B = {self.W_B:.6g}; the initial estimate must lie in "
                              f"the projection ball")
        if V2 > self.V_B:
            raise ConfigError(f"network.V_hat0: ||V_hat(0)||_F^2 = {V2:.6g} exceeds "
                              f"network.V_B = {self.V_B:.6g}; the initial estimate must lie in "
                              f"the projection ball")
        return self


class InitialStateConfig(_Model):
    """Initial vehicle state."""

    eta: Vector6 = Field(..., description="eta(0): x, y, z [m], phi, theta, psi [rad]")
    nu: Vector6 = Field(default_factory=lambda: [0.0] * 6,
                        description="nu(0): u, v, w [m/s], p, q, r [rad/s]")


class RegionConfig(_Model):
    """Operating region over which the bounds of Theorem 2 are taken (docs/formulation.md
    section 6)."""

    R_op: float = Field(..., gt=0, description="radius of ||z||, z = [e1; e2; r] (mixed units)")
    r_dot_max: float | None = Field(
        None, gt=0, description="no longer used (accepted for old configs): check-gains takes "
        "r_dot from the closed-loop equation at each state of the region, and simulate reports "
        "the largest ||r_dot|| of a run (docs/derivation.md D11)")
    cos_min: float = Field(1e-3, gt=0, lt=1, description="refuse |cos(theta)| below this")


class EstimationConfig(_Model):
    """Settings of the sampling estimator of the sups (check-gains)."""

    samples: int = Field(20000, ge=10, description="random samples per figure")
    seed: int = Field(0, description="random seed of the sampler")
    multistart: int = Field(8, ge=0, description="local maximisations from the best samples")


class SimulationConfig(_Model):
    """Closed-loop simulation settings."""

    horizon: float | None = Field(None, gt=0, description="[s]; default: trajectory horizon")
    mode: Literal["continuous", "sampled"] = Field("continuous", description="controller mode")
    integrator: Literal["cvodes", "idas"] = Field("cvodes", description="SUNDIALS integrator")
    method: Literal["adams", "bdf"] | None = Field(
        None, description="CVODES method; default adams (functional iteration), retried with "
        "bdf if adams fails")
    rtol: float = Field(1e-6, gt=0, description="relative tolerance")
    atol: float = Field(1e-8, gt=0, description="absolute tolerance")
    rate: float = Field(1000.0, gt=0, description="sampled mode: controller rate [Hz]")
    output_dt: float = Field(0.05, gt=0, description="output grid spacing [s]")
    allocation: Literal["scaled", "clip"] = Field(
        "scaled", description="vehicles with thrusters: the pseudo-inverse thrust command, then "
        "scaled into the limits keeping the wrench's direction (scaled) or clipped (clip)")
    e1_threshold: float = Field(1e-3, gt=0, description="theorem check e1 -> 0: largest "
                                "|e1_i| allowed over the final window [m, rad]")
    final_window: float = Field(0.1, gt=0, le=1, description="theorem check e1 -> 0: the "
                                "last fraction of the horizon examined")


class RiseNNSettings(_Model):
    """controller.settings of rise_nn: its gains and its network (both required)."""

    gains: GainsConfig = Field(..., description="the RISE gains (below)")
    network: NetworkConfig = Field(..., description="the NN feedforward (below)")


class ControllerConfig(_Model):
    """Which registered controller runs and its own settings. rise_nn (the default, the
    paper's law) has settings {gains, network} (below); every other controller validates
    its settings with its own schema (docs/compare.md). (The loader keeps rise_nn's two as
    Config.gains and Config.network.)
    """

    type: str = Field("rise_nn", description="registered controller name")
    settings: dict[str, Any] = Field(default_factory=dict,
                                     description="the controller's own settings")


class Config(_Model):
    """A complete auvsym configuration."""

    vehicle: str = Field(..., description="built-in vehicle name or path to a vehicle YAML "
                         "(relative to the config's folder)")
    trajectories: list[TrajectoryConfig] = Field(
        ..., min_length=1, description="the set of desired trajectories (at least one)")
    # default_factory=<model class>: see the note in DisturbanceConfig
    disturbance: DisturbanceConfig = Field(
        default_factory=DisturbanceConfig,  # type: ignore[arg-type]
        description="the disturbance tau_d")
    # the rise_nn controller's settings (written under controller.settings, or top-level as
    # before 2026-12-25), validated here: from_dict moves them (see _place_rise_sections)
    gains: GainsConfig | None = Field(None, description="RISE gains (controller.settings.gains)")
    network: NetworkConfig | None = Field(
        None, description="the NN feedforward (controller.settings.network)")
    initial_state: InitialStateConfig = Field(..., description="x(0) of the vehicle")
    region: RegionConfig = Field(..., description="the operating region of the proof")
    estimation: EstimationConfig = Field(
        default_factory=EstimationConfig,  # type: ignore[arg-type]
        description="check-gains' sampling estimator")
    simulation: SimulationConfig = Field(
        default_factory=SimulationConfig,  # type: ignore[arg-type]
        description="simulate, roa, sweep and compare")
    controller: ControllerConfig = Field(
        default_factory=ControllerConfig,  # type: ignore[arg-type]
        description="the controller and its settings")
    base_dir: str = Field(".", exclude=True, description="directory of the config file "
                          "(set by the loader; vehicle paths are relative to it)")

    @model_validator(mode="after")
    def _cross_checks(self):
        if self.controller.type == "rise_nn":
            for key in self.controller.settings:  # gains and network were moved out
                raise ConfigError(f"controller.settings: unknown key `{key}` of rise_nn"
                                  f"{suggest(key, RISE_SECTIONS)} (valid keys: "
                                  f"{', '.join(RISE_SECTIONS)})")
            for key in RISE_SECTIONS:
                if getattr(self, key) is None:
                    raise ConfigError(f"controller.settings.{key}: missing; the rise_nn "
                                      f"controller needs {RISE_SECTIONS[key]}")
        th = self.initial_state.eta[4]
        if abs(np.cos(th)) < self.region.cos_min:
            raise ConfigError(f"initial_state.eta[4]: pitch theta = {th} rad is at the Euler "
                              f"singularity (|cos(theta)| < region.cos_min)")
        return self

    def to_data(self) -> dict[str, Any]:
        """The config as a mapping in the current spelling (rise_nn's gains and network
        under ``controller.settings``), which :func:`from_dict` reads back to an equal
        config."""
        data = self.model_dump()
        if self.controller.type == "rise_nn":
            settings = data["controller"]["settings"]
            for key in RISE_SECTIONS:
                settings[key] = data.pop(key)
        return data

    def controller_settings(self) -> dict[str, Any]:
        """The settings the configured controller's factory takes: for ``rise_nn`` its
        validated ``gains`` and ``network``, for any other ``controller.settings``."""
        if self.controller.type == "rise_nn":  # its settings hold nothing else (checked)
            return {"gains": self.gains, "network": self.network}
        return dict(self.controller.settings)


#: The sections of the rise_nn controller's settings, and what each holds.
RISE_SECTIONS = {"gains": "its gains (k1, ks, alpha, beta)",
                 "network": "its network (hidden, Gamma1, Gamma2, W_B, V_B, W_hat0, V_hat0)"}


def rise_section(data: dict, key: str) -> dict:
    """The mapping the raw config ``data`` holds rise_nn's ``key`` ("gains" or "network")
    in, to read or change in place: ``controller.settings.<key>``, or the top-level ``key``
    of the old spelling where the file uses it. A file with neither gets the new one."""
    if key not in RISE_SECTIONS:
        raise ValueError(f"rise_section: `key` must be one of {', '.join(RISE_SECTIONS)}")
    if isinstance(data.get(key), dict):
        return data[key]
    ctrl = data.setdefault("controller", {"type": "rise_nn"})
    settings = ctrl.setdefault("settings", {})
    return settings.setdefault(key, {})


class ConfigDeprecation(UserWarning):
    """A config written in an older spelling that is still read (the CLI prints one line)."""


def _place_rise_sections(data: dict, source: str) -> tuple[dict, dict[str, str]]:
    """``data`` with rise_nn's ``controller.settings.gains`` / ``.network`` moved to the
    validated top-level fields, and where each was written (for the messages). The top-level
    spelling (before 2026-12-25) is still read, with one line of notice."""
    out = dict(data)
    spelled: dict[str, str] = {}
    ctrl = out.get("controller")
    settings = ctrl.get("settings") if isinstance(ctrl, dict) else None
    rise = not isinstance(ctrl, dict) or ctrl.get("type", "rise_nn") == "rise_nn"
    if rise and isinstance(ctrl, dict) and isinstance(settings, dict) \
            and any(k in settings for k in RISE_SECTIONS):
        settings = dict(settings)
        for key in RISE_SECTIONS:
            if key not in settings:
                continue
            if key in out:
                raise ConfigError(f"{source}: controller.settings.{key}: given twice (also as "
                                  f"the top-level `{key}`, its old spelling); keep one")
            out[key] = copy.deepcopy(settings.pop(key))
            spelled[key] = f"controller.settings.{key}"
        out["controller"] = {**ctrl, "settings": settings}
    old = [k for k in RISE_SECTIONS if k in data] if rise else []
    if old:
        warnings.warn(f"{source}: the top-level {' and '.join(f'`{k}`' for k in old)} "
                      f"{'are' if len(old) > 1 else 'is'} the old spelling (still read): "
                      f"write {'them' if len(old) > 1 else 'it'} under `controller.settings` "
                      f"(docs/config.md)", ConfigDeprecation, stacklevel=3)
    return out, spelled


def _respelled(message: str, spelled: dict[str, str]) -> str:
    """``message`` with each moved section named where the config wrote it."""
    for key, where in spelled.items():
        # the key as a location: at the start of an error (after "source: " or "; ") or
        # before a sub-key, never inside prose
        message = re.sub(rf"(?:(?<=: )|(?<=; )|(?<=\s)|(?<=^)){key}(?=\.[A-Za-z_]|: |\[)",
                         where, message)
        message = message.replace(f"`{key}`", f"`{where}`")
    return message


def from_dict(data: Any, base_dir: str | Path = ".", source: str = "config") -> Config:
    """Validate a parsed mapping into a :class:`Config`."""
    if data is None:
        raise ConfigError(f"{source}: the config is empty; expected a mapping of keys "
                          f"(vehicle, trajectories, gains, ...)")
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping of keys "
                          f"(vehicle, trajectories, gains, ...); received {type(data).__name__}")
    data, spelled = _place_rise_sections(data, source)

    def named(err: ConfigError) -> ConfigError:
        text = _respelled(str(err), spelled)
        return ConfigError(text if text.startswith(f"{source}: ") else f"{source}: {text}")

    try:
        return Config.model_validate({**data, "base_dir": str(base_dir)})
    except ConfigError as exc:
        raise named(exc) from None
    except ValidationError as exc:
        # ConfigErrors raised inside validators arrive wrapped; unwrap the first one
        for err in exc.errors(include_url=False):
            ctx = err.get("ctx") or {}
            if isinstance(ctx.get("error"), ConfigError):
                raise named(ctx["error"]) from None
        raise ConfigError(_respelled(format_validation_error(exc, source, Config),
                                     spelled)) from None


#: Most values a YAML document may expand to (aliases included); a config has a few hundred.
MAX_YAML_NODES = 100_000

_MERGE_TAG = "tag:yaml.org,2002:merge"


class UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` (no tags, no code) that refuses a key given twice in one mapping,
    naming the key, where it sits and both lines, and refuses a document whose aliases loop or
    expand past :data:`MAX_YAML_NODES` values. Merge keys (``<<: *base``) may still be
    overridden by an explicit key."""

    source = "config"

    def get_single_data(self):
        node = self.get_single_node()
        if node is None:
            return None
        _inspect_nodes(node, self.source)
        return self.construct_document(node)


def _inspect_nodes(root: yaml.Node, source: str) -> None:
    """Duplicate keys, alias loops and alias bombs in the composed tree (iterative walk)."""
    size: dict[int, int] = {}
    state: dict[int, int] = {}  # 1 being visited, 2 done
    stack: list[tuple[yaml.Node, tuple, bool]] = [(root, (), False)]

    def children(node):
        if isinstance(node, yaml.MappingNode):
            return [c for pair in node.value for c in pair]
        if isinstance(node, yaml.SequenceNode):
            return list(node.value)
        return []

    while stack:
        node, path, leaving = stack.pop()
        nid = id(node)
        if leaving:
            size[nid] = 1 + sum(size[id(c)] for c in children(node))
            if size[nid] > MAX_YAML_NODES:
                raise ConfigError(f"{source}: the YAML expands to more than {MAX_YAML_NODES} "
                                  f"values (through aliases?) at line {node.start_mark.line + 1}")
            state[nid] = 2
            continue
        if state.get(nid) == 2:
            continue
        if state.get(nid) == 1:
            raise ConfigError(f"{source}: the alias at line {node.start_mark.line + 1} refers to "
                              f"a value that contains it (a recursive structure)")
        state[nid] = 1
        stack.append((node, path, True))
        if isinstance(node, yaml.MappingNode):
            seen: dict[str, int] = {}
            for key, value in node.value:
                if key.tag == _MERGE_TAG or not isinstance(key, yaml.ScalarNode):
                    stack.append((key, path, False))
                    stack.append((value, path, False))
                    continue
                line = key.start_mark.line + 1
                if key.value in seen:
                    where = f" in `{_dotted(path)}`" if path else ""
                    raise ConfigError(f"{source}: duplicate key `{key.value}`{where} at line "
                                      f"{line} (first at line {seen[key.value]}); a key may "
                                      f"appear once per mapping")
                seen[key.value] = line
                stack.append((key, path, False))
                stack.append((value, (*path, key.value), False))
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                stack.append((item, (*path, i), False))


def _dotted(path: tuple) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _yaml_problem(exc: yaml.YAMLError, text: str) -> str:
    """One line: what is wrong and where (line, column) in a YAML error."""
    if isinstance(exc, yaml.reader.ReaderError):
        pos = int(exc.position)
        line = text.count("\n", 0, pos) + 1
        col = pos - (text.rfind("\n", 0, pos) + 1) + 1
        char = exc.character if isinstance(exc.character, int) else ord(str(exc.character)[0])
        return f"invalid YAML: character #x{char:04x} at line {line}, column {col}: {exc.reason}"
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
    problem = getattr(exc, "problem", None) or getattr(exc, "context", None) or str(exc)
    return f"invalid YAML{where}: " + " ".join(str(problem).split())


def load_yaml(text: str, source: str = "config") -> Any:
    """Parse YAML ``text`` with :class:`UniqueKeyLoader`; errors are one-line ConfigErrors that
    start with ``source``."""
    loader = None
    try:
        loader = UniqueKeyLoader(text)  # the reader refuses unprintable characters here
        loader.source = source
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: {_yaml_problem(exc, text)}") from None
    except RecursionError:
        raise ConfigError(f"{source}: the YAML is nested too deeply") from None
    finally:
        if loader is not None:
            loader.dispose()


def read_text(path: str | Path, what: str = "config") -> str:
    """The UTF-8 text of file ``path``, or a one-line ConfigError: not found, a directory, not
    readable, not UTF-8 (naming the first bad byte's line and column)."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{what}: `{path}` is a directory, not a file; expected the path of a "
                          f"YAML file (e.g. examples/fischer2011.yaml)")
    if not p.exists():
        raise ConfigError(f"{what}: file `{path}` not found")
    if not p.is_file():
        raise ConfigError(f"{what}: `{path}` is not a regular file; expected a YAML file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{what}: cannot read `{path}`: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise ConfigError(f"{path}: not UTF-8 text: byte 0x{data[exc.start]:02x} at line {line}, "
                          f"column {col} cannot be decoded; save the file as UTF-8") from None
    return text.removeprefix("\ufeff")


def load(path: str | Path) -> Config:
    """Read and validate a YAML config file (:func:`load_yaml`: safe, no tags, no code, no
    duplicate keys)."""
    text = read_text(path)
    data = load_yaml(text, str(path))
    return from_dict(data, base_dir=Path(path).resolve().parent, source=str(path))
