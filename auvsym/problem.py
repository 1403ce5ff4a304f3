"""Assemble a :class:`Problem` from a :class:`~auvsym.config.Config`.

The Problem holds the vehicle, the trajectory set, the disturbance model, the controller and the
error system, built once and shared by ``verify``, ``sim`` and ``codegen``. Nothing here runs a
computation over samples; it only builds descriptions and small numeric set-up values.
"""

from __future__ import annotations

import copy
from functools import cached_property
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from auvsym import config as cfgmod
from auvsym.analysis.error_system import ErrorSystem
from auvsym.analysis.proof import RiseAnalysis
from auvsym.closed_loop import ClosedLoop
from auvsym.control import Controller, ControllerContext, RiseNN, controller_factory
from auvsym.control.rise_nn import GAINS, gain_vector
from auvsym.errors import ConfigError
from auvsym.layout import per_axis
from auvsym.model.disturbance import Disturbance
from auvsym.model.trajectory import Trajectory, TrajectorySet
from auvsym.model.vehicles import load_vehicle, locate
from auvsym.plant import Plant

__all__ = ["Problem", "build_problem", "build_disturbance"]


def build_disturbance(dc: cfgmod.DisturbanceConfig, horizon: float) -> Disturbance:
    """The disturbance model a config declares (docs/formulation.md section 8)."""
    if dc.model == "none":
        return Disturbance.none()
    if dc.model == "paper":
        return Disturbance.paper(**_noise_kwargs(dc.noise, horizon))
    channels = {name: _noise_channel(nc, horizon) for name, nc in dc.channels.items()}
    if dc.tau_d is None:  # the schema requires tau_d for a custom model
        raise ConfigError("disturbance.tau_d: required for `model: expression`")
    return Disturbance(dc.tau_d, channels, where="disturbance")


def _noise_kwargs(nc: cfgmod.NoiseConfig, horizon: float) -> dict:
    kw: dict[str, Any] = {"kind": nc.kind, "seed": nc.seed}
    if nc.kind == "smooth":
        kw.update(bandwidth=nc.bandwidth, components=nc.components)
    else:
        kw.update(hold_period=nc.hold_period, horizon=horizon)
    return kw


def _noise_channel(nc: cfgmod.NoiseConfig, horizon: float):
    from auvsym.model.disturbance import make_noise

    return make_noise(**_noise_kwargs(nc, horizon))


class Problem:
    """Everything a command needs about one configuration.

    Built once from a :class:`~auvsym.config.Config`; passes explicit objects down (``verify``,
    ``sim`` and ``export`` read the attributes below, never the config).

    Attributes
    ----------
    config : Config
    vehicle : a registered vehicle form (:mod:`auvsym.model.vehicles`)
    trajectories : TrajectorySet
    disturbance : Disturbance
    plant : Plant
        The vehicle and the disturbance: ``M nu_dot + n(nu, eta) + tau_d = tau``.
    controller : auvsym.control.Controller
        The registered controller ``config.controller.type`` (default ``rise_nn``).
    error_system : ErrorSystem
        The proof quantities of the RISE + NN analysis (only for the ``rise_nn`` controller).
    region, estimation, simulation : the config's sections of those names
    gains : dict of ndarray (6,)
        k1, ks, alpha, beta as 6-vectors (``rise_nn``).
    W_hat0 : ndarray (N2 + 1, 6)
    V_hat0 : ndarray (19, N2)
    """

    def __init__(self, config: cfgmod.Config, controller: Controller | None = None):
        self.config = config
        #: Where the config's vehicle is (a built-in or a file: the one rule of ``locate``)
        self.vehicle_location = locate(config.vehicle, config.base_dir)
        self.vehicle = load_vehicle(self.vehicle_location)
        trajs = []
        for i, tc in enumerate(config.trajectories):
            trajs.append(Trajectory(tc.name, tc.eta_d, parameters=tc.box(), nominal=tc.nominal,
                                    horizon=tc.horizon, where=f"trajectories[{i}]"))
        self.trajectories = TrajectorySet(trajs)
        self.disturbance = build_disturbance(config.disturbance, self.trajectories.max_horizon)
        self.plant = Plant(self.vehicle, self.disturbance, current=config.disturbance.current,
                           allocation=config.simulation.allocation)
        if controller is None:
            controller = controller_factory(config.controller.type)(
                config.controller_settings(), ControllerContext.of(config))
        self.controller = controller
        #: The operating region, estimation and simulation settings, passed down explicitly
        #: (consumers read ``problem.region.R_op``, never ``problem.config...``).
        self.region = config.region
        self.estimation = config.estimation
        self.simulation = config.simulation
        self.cos_min = config.region.cos_min
        self._loops: dict[int, ClosedLoop] = {}

    def _rise(self, what: str) -> RiseNN:
        c = self.controller
        if not isinstance(c, RiseNN):
            raise ConfigError(f"{what} is defined for the `rise_nn` controller (Theorem 2); "
                              f"controller.type is `{c.name}`")
        return c

    @cached_property
    def error_system(self) -> ErrorSystem:
        return ErrorSystem(self.plant, self._rise("the error system"))

    @cached_property
    def analysis(self) -> RiseAnalysis | None:
        """Theorem 2's proof quantities of this problem's loops (r, z, P(0), Q(0), y(0),
        V(0): :class:`~auvsym.analysis.proof.RiseAnalysis`), None for a controller without
        a proof."""
        c = self.controller
        if not isinstance(c, RiseNN):
            return None
        return RiseAnalysis(self.error_system, c, self.vehicle.M)

    def require_analysis(self, what: str) -> RiseAnalysis:
        """:attr:`analysis`, or a ConfigError saying that ``what`` needs the proof's
        controller."""
        self._rise(what)
        an = self.analysis
        if an is None:  # not reached: _rise raised
            raise ConfigError(f"{what}: no proof quantities for this controller")
        return an

    @property
    def gains(self) -> dict[str, np.ndarray]:
        gains = self._rise("`gains`").gains
        if gains is None:
            raise ConfigError("gains: the controller was built without numeric gains")
        return gains

    @property
    def W_hat0(self) -> np.ndarray:
        return self._rise("`W_hat0`").W_hat0

    @property
    def V_hat0(self) -> np.ndarray:
        return self._rise("`V_hat0`").V_hat0

    # ------------------------------------------------------------------ numeric set-up
    @property
    def gain_vector(self) -> np.ndarray:
        """The (24,) gain parameter vector [k1, ks, alpha, beta]."""
        return gain_vector(self.gains)

    @property
    def eta0(self) -> np.ndarray:
        return np.asarray(self.config.initial_state.eta, float)

    @property
    def nu0(self) -> np.ndarray:
        return np.asarray(self.config.initial_state.nu, float)

    def initial_errors(self, index: int = 0) -> dict[str, np.ndarray]:
        """e1(0), e2(0), r(0) and nu_d(0) for trajectory ``index`` at its nominal parameters
        (:meth:`~auvsym.analysis.proof.RiseAnalysis.initial_function`: r(0) = e2_dot(0) +
        alpha e2(0) with nu_dot(0) from the plant at tau(0) = f_d_hat(0))."""
        an = self.require_analysis("the initial errors")
        self.e2_0(index)  # the pitch of the initial state, checked with its message
        v = an.initial_values(self.closed_loop(index), index, self.eta0, self.nu0,
                              self.gain_vector, 0.0, 0.0, 0.0)
        return {"e1": v["e1"], "e2": v["e2"], "r": v["r"], "nu_d": v["e2"] + self.nu0,
                "z_norm": v["z_norm"]}

    def e2_0(self, index: int = 0) -> np.ndarray:
        """e2(0) = J(eta(0))^-1 (k1 e1(0) + eta_d_dot(0)) - nu(0), captured by (19)."""
        traj = self.trajectories[index]
        jet = np.asarray(traj.jet_function(0.0, traj.nominal_vector))
        ctrl = self._rise("e2(0)")
        return ctrl.e2_0(self.eta0, self.nu0, jet, self.gains["k1"])

    def initial_state(self, index: int = 0) -> np.ndarray:
        """Closed-loop x(0) = [eta(0); nu(0); x_c(0)] (:attr:`ClosedLoop.state_layout`)."""
        return self.closed_loop(index).initial_state(self.eta0, self.nu0)

    def parameter_vector(self, index: int = 0, gains: dict | None = None,
                         traj_params=None) -> np.ndarray:
        """p = [trajectory parameters; p_c] (:attr:`ClosedLoop.param_layout`).

        For ``rise_nn``, p_c = [gains (24); e2_0 (6)]; ``gains`` overrides the configured ones.
        """
        return self.closed_loop(index).parameters(self.eta0, self.nu0, traj_params, gains)

    def with_gains(self, **gains) -> Problem:
        """A copy of this problem whose ``rise_nn`` gains (k1, ks, alpha, beta) are replaced.

        Everything symbolic is shared (the gains are Function parameters, so nothing is
        rebuilt); the copy's controller and closed loops carry the new numbers.
        """
        ctrl = self._rise("with_gains")
        unknown = sorted(set(gains) - set(GAINS.names))
        if unknown:
            raise ConfigError(f"with_gains: unknown gain(s) {', '.join(unknown)}; expected "
                              f"{', '.join(GAINS.names)}")
        new_ctrl = copy.copy(ctrl)
        new_ctrl.gains = {**self.gains, **{k: per_axis(v)
                                           for k, v in gains.items()}}
        out = copy.copy(self)
        out.controller = new_ctrl
        out._loops = {}
        for i, loop in self._loops.items():
            twin = copy.copy(loop)
            twin.controller = new_ctrl
            out._loops[i] = twin
        return out

    #: Config sections a copy may change without assembling anything again: they carry
    #: numbers read when used (x(0), the region, the settings), never symbols.
    NUMERIC_SECTIONS = ("initial_state", "region", "estimation", "simulation")

    def replace(self, **sections) -> Problem:
        """This problem with config ``sections`` replaced (each a section model or its
        mapping), through the config's validation: the numeric sections of
        :data:`NUMERIC_SECTIONS` give a copy that shares everything symbolic (the error system,
        the closed loops); any other section assembles a new Problem from the new config."""
        unknown = sorted(set(sections) - set(cfgmod.Config.model_fields) - {"base_dir"})
        if unknown:
            raise ConfigError(f"replace: unknown config section(s) {', '.join(unknown)}")
        data = self.config.to_data()
        for k, v in sections.items():
            value = v.model_dump() if hasattr(v, "model_dump") else v
            if k in cfgmod.RISE_SECTIONS and self.config.controller.type == "rise_nn":
                data["controller"]["settings"][k] = value
            else:
                data[k] = value
        config = cfgmod.schema.from_dict(data, base_dir=self.config.base_dir,
                                         source="replace")
        if not set(sections) <= set(self.NUMERIC_SECTIONS):
            return Problem(config)
        out = copy.copy(self)
        out.config = config
        out.region, out.estimation, out.simulation = (config.region, config.estimation,
                                                      config.simulation)
        out.cos_min = config.region.cos_min
        out._loops = dict(self._loops)
        return out

    def with_controller(self, controller: Controller, plant_vehicle=None) -> Problem:
        """A copy of this problem flown by ``controller`` and, if given, with the plant on
        another vehicle model (a model-error copy: the disturbance, current and allocation rule
        stay the config's; the controller keeps whatever model it was built with)."""
        out = copy.copy(self)
        for cached in ("error_system", "analysis"):  # for the original plant and controller
            out.__dict__.pop(cached, None)
        out.controller = controller
        out._loops = {}
        if plant_vehicle is not None:
            out.vehicle = plant_vehicle
            out.plant = Plant(plant_vehicle, self.disturbance,
                              current=self.config.disturbance.current,
                              allocation=self.config.simulation.allocation)
        return out

    def closed_loop(self, index: int = 0) -> ClosedLoop:
        """The :class:`~auvsym.closed_loop.ClosedLoop` of trajectory ``index``, cached."""
        if index not in self._loops:
            self._loops[index] = ClosedLoop(self.plant, self.controller, self.trajectories[index])
        return self._loops[index]

    def closed_loop_function(self, index: int = 0) -> ca.Function:
        """The closed-loop (t, x, p) -> (x_dot, tau) Function of trajectory ``index``."""
        return self.closed_loop(index).ode_function

    # ------------------------------------------------------------------ description
    def pitch_proximity(self, traj, n_times: int = 20001, n_params: int = 16) -> dict:
        """How close a desired trajectory comes to the Euler singularity theta = +-90 deg.

        Sampled (an estimate, not a certified bound): ``n_times`` times over the horizon, at the
        nominal parameters and ``n_params - 1`` seeded random points of the parameter box. The
        operating region widens the pitch by up to R_op (|e1| <= ||z|| <= R_op), which
        check-gains certifies separately (Jbar).
        """
        t = np.linspace(0.0, traj.horizon, n_times)
        params = [traj.nominal_vector]
        if traj.n_parameters:
            rng = np.random.default_rng(0)
            lo, hi = traj.box[:, 0], traj.box[:, 1]
            params += [lo + (hi - lo) * rng.random(lo.size) for _ in range(n_params - 1)]
        best = (np.inf, 0.0, 0.0, params[0])
        for p in params:
            with np.errstate(all="ignore"):
                theta = traj.evaluate(t, p)[:, 4, 0]
                c = np.abs(np.cos(theta))
            if not np.any(np.isfinite(c)):
                continue
            i = int(np.nanargmin(np.where(np.isfinite(c), c, np.nan)))
            if c[i] < best[0]:
                best = (float(c[i]), float(t[i]), float(theta[i]), p)
        if not np.isfinite(best[0]):
            return {"min_abs_cos_theta_d": None, "within_cos_min": False,
                    "region_reaches_cos_min": False,
                    "method": "sampled: theta_d is not finite on the horizon"}
        cmin, t_at, th, p_at = best
        # |cos(theta)| = sin(distance of theta to the nearest of +-90 deg)
        margin = float(np.arcsin(min(1.0, cmin)))
        guard = float(np.arcsin(self.cos_min))
        R = float(self.region.R_op)
        return {"min_abs_cos_theta_d": cmin, "t": t_at, "theta_d": th,
                "parameters": [float(x) for x in np.asarray(p_at).ravel()],
                "margin_rad": margin,
                "within_cos_min": bool(cmin < self.cos_min),
                "region_reaches_cos_min": bool(margin - R <= guard),
                "method": f"sampled ({n_times} times x {len(params)} parameter points): an "
                          f"estimate of the closest approach"}


    def info(self) -> dict:
        """A summary for ``auvsym info``: vehicle, trajectories, gains, network, sizes."""
        veh = self.vehicle
        c = self.controller
        eig = np.linalg.eigvalsh(veh.M)
        trajs = []
        for traj in self.trajectories:
            trajs.append({
                "name": traj.name,
                "eta_d": list(traj.eta_d_text),
                "horizon_s": traj.horizon,
                "parameters": dict(zip(traj.parameter_names, traj.box.tolist(), strict=True)),
                "growing_components": traj.growing_components(),
                "pitch": self.pitch_proximity(traj),
            })
        loop = self.closed_loop(0)
        out = {
            "vehicle": {"name": veh.name, "description": veh.description,
                        "mass_kg": float(veh.mass), "M_eigenvalues": eig.tolist(),
                        "m_low": float(eig.min()), "m_high": float(eig.max())},
            "trajectories": trajs,
            "disturbance": self.disturbance.describe(),
            "assumption2_holds": bool(self.disturbance.assumption2_holds),
            "controller": c.describe(),
            "state_dimension": {"plant": loop.plant.state_layout.size,
                                "controller": c.state_layout.size,
                                "closed_loop": loop.state_layout.size},
            "region": {"R_op": self.region.R_op, "cos_min": self.cos_min},
        }
        if isinstance(c, RiseNN):
            ie = self.initial_errors(0)
            out["gains"] = {k: v.tolist() for k, v in self.gains.items()}
            out["network"] = {"N2": c.hidden, "W_hat_shape": list(c.W_shape),
                              "V_hat_shape": list(c.V_shape),
                              "Gamma1_shape": list(c.Gamma1.shape),
                              "Gamma2_shape": list(c.Gamma2.shape),
                              "W_B": c.W_B, "V_B": c.V_B,
                              "W_hat0_norm2": float(np.sum(self.W_hat0**2)),
                              "V_hat0_norm2": float(np.sum(self.V_hat0**2))}
            out["initial_errors"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                     for k, v in ie.items()}
        return out


def build_problem(config_or_path, controller: Controller | None = None) -> Problem:
    """A Problem from a Config, a mapping, or a path to a YAML file.

    ``controller`` (optional) replaces the one the config names: any
    :class:`~auvsym.control.Controller` instance.
    """
    if isinstance(config_or_path, cfgmod.Config):
        return Problem(config_or_path, controller)
    if isinstance(config_or_path, dict):
        return Problem(cfgmod.from_dict(config_or_path), controller)
    if isinstance(config_or_path, (str, Path)):
        return Problem(cfgmod.load(config_or_path), controller)
    raise ConfigError(f"build_problem: expected a Config, mapping or path; "
                      f"received {type(config_or_path).__name__}")
