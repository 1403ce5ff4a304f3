"""The controller protocol and the registry of controllers.

A controller is a description (docs/architecture.md: descriptions apart from engines): it declares
its state ``x_c`` and parameters ``p_c`` through :class:`~auvsym.layout.Layout` objects and gives

* a continuous law ``law()``: ``(eta, nu, jet, x_c, p_c) -> (tau, x_c_dot, e1, e2)``;
* a discrete step ``step(dt)``: ``(eta, nu, jet, x_c, p_c) -> (tau, x_c_next, e1, e2)``, tau
  computed from the sample and held for ``dt`` (what the sampled-data simulation and the C
  export run);
* the numeric initial state and parameters.

``jet`` is the desired trajectory's (6, 5) jet (columns: eta_d and its time derivatives up to
order 4); ``e1 = eta_d - eta`` (5) and ``e2`` is the controller's body-frame velocity error
(for the paper's law, (8)); the simulator records both.

The closed loop (:mod:`auvsym.closed_loop`), the simulator and the export use only this
protocol. Adding a controller is one module with a subclass of :class:`Controller` and one
:func:`register_controller` call (docs/architecture.md, "Adding a controller").
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from auvsym.errors import ConfigError
from auvsym.layout import JET_ORDERS, Layout

__all__ = [
    "Controller",
    "LAW_INPUTS",
    "LAW_OUTPUTS",
    "STEP_OUTPUTS",
    "register_controller",
    "ControllerContext",
    "controller_factory",
    "controller_names",
]

#: Input names of every controller's law and step Function.
LAW_INPUTS = ("eta", "nu", "jet", "x_c", "p_c")
#: Output names of the continuous law.
LAW_OUTPUTS = ("tau", "x_c_dot", "e1", "e2")
#: Output names of the discrete step.
STEP_OUTPUTS = ("tau", "x_c_next", "e1", "e2")


class Controller(ABC):
    """Base class of a controller: layouts, a continuous law and a discrete step.

    Subclasses set :attr:`name`, :attr:`state_layout` and :attr:`param_layout` and implement
    :meth:`expressions` (the law on symbols) and :meth:`initial_state` /
    :meth:`parameters`. The default :meth:`step` is one explicit Euler step of the law.
    """

    #: Registry name.
    name: str = "controller"
    state_layout: Layout
    param_layout: Layout

    # ------------------------------------------------------------------ to implement
    @abstractmethod
    def expressions(self, eta, nu, jet, x_c, p_c) -> tuple[Any, Any, Any, Any]:
        """(tau, x_c_dot, e1, e2) as SX expressions of the law's symbolic inputs."""

    @abstractmethod
    def initial_state(self) -> np.ndarray:
        """Numeric x_c(0), shape (state_layout.size,)."""

    @abstractmethod
    def parameters(self, eta0, nu0, jet0, overrides: dict | None = None) -> np.ndarray:
        """Numeric p_c, shape (param_layout.size,).

        ``eta0``, ``nu0`` are the first measurement and ``jet0`` the desired jet at t = 0 (some
        laws capture an initial error); ``overrides`` replaces named gains (a gain sweep).
        """

    # ------------------------------------------------------------------ provided
    def symbols(self) -> tuple[Any, Any, Any, Any, Any]:
        """Fresh symbolic inputs (eta, nu, jet, x_c, p_c)."""
        sym = ca.SX.sym
        return (sym("eta", 6), sym("nu", 6), sym("jet", 6, JET_ORDERS),
                self.state_layout.symbol("x_c"), self.param_layout.symbol("p_c"))

    def law(self) -> ca.Function:
        """``(eta, nu, jet, x_c, p_c) -> (tau, x_c_dot, e1, e2)``, the continuous law."""
        cached = getattr(self, "_law_fn", None)
        if cached is None:
            ins = self.symbols()
            cached = ca.Function(f"{self.name}_law", list(ins), list(self.expressions(*ins)),
                                 list(LAW_INPUTS), list(LAW_OUTPUTS))
            self._law_fn = cached
        return cached

    def step(self, dt: float) -> ca.Function:
        """``(eta, nu, jet, x_c, p_c) -> (tau, x_c_next, e1, e2)``: one sample of length dt.

        Default: tau from the sample (held), ``x_c_next = x_c + dt x_c_dot``.
        """
        check_dt(dt)
        ins = self.symbols()
        tau, x_c_dot, e1, e2 = self.law()(*ins)
        return ca.Function(f"{self.name}_step", list(ins), [tau, ins[3] + dt * x_c_dot, e1, e2],
                           list(LAW_INPUTS), list(STEP_OUTPUTS))

    def describe(self) -> dict:
        """What ``auvsym info`` prints about the controller."""
        return {"name": self.name, "state_size": self.state_layout.size,
                "parameter_size": self.param_layout.size}


def check_dt(dt: float) -> None:
    if not dt > 0:
        raise ValueError(f"controller step: `dt` must be positive; received {dt}")


# ---------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class ControllerContext:
    """What a controller may know of the config besides its own settings.

    Attributes
    ----------
    vehicle, base_dir : str
        The config's vehicle reference and the folder it is relative to: the *nominal* model a
        model-based controller keeps (:meth:`nominal_vehicle`; the plant may differ).
    cos_min : float
        ``region.cos_min``, the pitch guard of J^-1.
    rise_gains : dict of ndarray (6,) or None
        The config's RISE gains (k1, ks, alpha, beta), when it has them: the rule the
        baselines' default gains follow (docs/compare.md "Gains").
    """

    vehicle: str
    base_dir: str
    cos_min: float
    rise_gains: Mapping[str, np.ndarray] | None = None

    @classmethod
    def of(cls, config) -> ControllerContext:
        """The context of a validated :class:`auvsym.config.Config`."""
        return cls(vehicle=config.vehicle, base_dir=config.base_dir,
                   cos_min=config.region.cos_min,
                   rise_gains=None if config.gains is None else config.gains.as_arrays())

    def nominal_vehicle(self):
        """The vehicle the config names, built afresh: the model a model-based controller
        keeps."""
        from auvsym.model.vehicles import load_vehicle

        return load_vehicle(self.vehicle, self.base_dir)

    def rise_gains_for(self, keys, given: Mapping[str, Any]) -> Mapping[str, np.ndarray] | None:
        """The RISE gains the defaults of the ``keys`` not in ``given`` follow: None when
        every key is given, else :attr:`rise_gains`, or a ConfigError naming the first
        missing ``controller.settings.<key>`` when the config has none."""
        missing = [k for k in keys if k not in given]
        if not missing:
            return None
        if self.rise_gains is None:
            raise ConfigError(f"controller.settings.{missing[0]}: missing; with no RISE gains "
                              f"in the config (controller.settings.gains of a rise_nn config) "
                              f"there is no default to derive it from")
        return self.rise_gains


_REGISTRY: dict[str, Callable[..., Controller]] = {}


def register_controller(name: str, factory: Callable[..., Controller]) -> None:
    """Register ``factory(settings, context) -> Controller`` under ``name``.

    ``settings`` is the controller's own mapping (``controller.settings`` of the config,
    for ``rise_nn`` its validated ``gains`` and ``network``); ``context`` a
    :class:`ControllerContext`. The factory validates the settings and raises
    :class:`~auvsym.errors.ConfigError` naming the key (``controller.settings.<key>``).
    """
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"register_controller: `name` must be an identifier; received {name!r}")
    _REGISTRY[name] = factory


def controller_names() -> list[str]:
    """Registered controller names, sorted."""
    return sorted(_REGISTRY)


def controller_factory(name: str) -> Callable[..., Controller]:
    """The factory registered under ``name``; an unknown name lists the valid ones."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ConfigError(f"controller.type: unknown controller `{name}`; expected one of "
                          f"{', '.join(controller_names())}") from None
