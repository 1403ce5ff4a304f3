"""Assemble a :class:`Problem` from a :class:`~auvsym.config.Config`.

The Problem holds the vehicle, the trajectory set, the disturbance model, the controller and the
error system, built once and shared by ``verify``, ``sim`` and ``codegen``. Nothing here runs a
computation over samples; it only builds descriptions and small numeric set-up values.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from . import config as cfgmod
from . import kinematics as kin
from .controller import Controller, gain_vector
from .disturbance import Disturbance
from .error_system import ErrorSystem
from .errors import ConfigError
from .trajectory import Trajectory, TrajectorySet
from .vehicles import load_vehicle

__all__ = ["Problem", "build_problem", "build_disturbance"]


def build_disturbance(dc: cfgmod.DisturbanceConfig, horizon: float) -> Disturbance:
    """The disturbance model a config declares (SPEC section 8)."""
    if dc.model == "none":
        return Disturbance.none()
    if dc.model == "paper":
        return Disturbance.paper(**_noise_kwargs(dc.noise, horizon))
    channels = {name: _noise_channel(nc, horizon) for name, nc in dc.channels.items()}
    return Disturbance(dc.tau_d, channels, where="disturbance")


def _noise_kwargs(nc: cfgmod.NoiseConfig, horizon: float) -> dict:
    kw = {"kind": nc.kind, "seed": nc.seed}
    if nc.kind == "smooth":
        kw.update(bandwidth=nc.bandwidth, components=nc.components)
    else:
        kw.update(hold_period=nc.hold_period, horizon=horizon)
    return kw


def _noise_channel(nc: cfgmod.NoiseConfig, horizon: float):
    from .disturbance import make_noise

    return make_noise(**_noise_kwargs(nc, horizon))


class Problem:
    """Everything a command needs about one configuration.

    Attributes
    ----------
    config : Config
    vehicle : auvsym.dynamics.Vehicle
    trajectories : TrajectorySet
    disturbance : Disturbance
    controller : Controller
    error_system : ErrorSystem
    gains : dict of ndarray (6,)
        k1, ks, alpha, beta as 6-vectors.
    W_hat0 : ndarray (N2 + 1, 6)
    V_hat0 : ndarray (19, N2)
    """

    def __init__(self, config: cfgmod.Config):
        self.config = config
        self.vehicle = load_vehicle(config.vehicle_ref())
        trajs = []
        for i, tc in enumerate(config.trajectories):
            trajs.append(Trajectory(tc.name, tc.eta_d, parameters=tc.box(), nominal=tc.nominal,
                                    horizon=tc.horizon, where=f"trajectories[{i}]"))
        self.trajectories = TrajectorySet(trajs)
        self.disturbance = build_disturbance(config.disturbance, self.trajectories.max_horizon)
        net = config.network
        self.controller = Controller(net.hidden, net.gamma_matrix("Gamma1"),
                                     net.gamma_matrix("Gamma2"), net.W_B, net.V_B)
        self.error_system = ErrorSystem(self.vehicle, self.controller, self.disturbance)
        self.gains = config.gains.as_arrays()
        self.W_hat0 = net.W_hat0.build(self.controller.W_shape, "network.W_hat0")
        self.V_hat0 = net.V_hat0.build(self.controller.V_shape, "network.V_hat0")
        self.cos_min = config.region.cos_min
        self._loops: dict[int, ca.Function] = {}

    # ------------------------------------------------------------------ numeric set-up
    @property
    def gain_vector(self) -> np.ndarray:
        """The (24,) gain parameter vector [k1, ks, alpha, beta]."""
        return gain_vector(self.gains)

    def initial_errors(self, index: int = 0) -> dict[str, np.ndarray]:
        """e1(0), e2(0), r(0) and nu_d(0) for trajectory ``index`` at its nominal parameters.

        r(0) = e2_dot(0) + alpha e2(0) uses nu_dot(0) from the plant with tau(0) = f_d_hat(0)
        (mu(0) = 0 since v(0) = 0 and e2 - e2(0) = 0).
        """
        traj = self.trajectories[index]
        nu0 = np.asarray(self.config.initial_state.nu, float)
        jet = np.asarray(traj.jet_function(0.0, traj.nominal_vector))
        es = self.error_system
        e1 = jet[:, 0] - np.asarray(self.config.initial_state.eta, float)
        e2 = self.e2_0(index)
        nu_d = e2 + nu0
        x0 = self.initial_state(index)
        f = self.closed_loop_function(index)
        x_dot = np.asarray(f(0.0, x0, self.parameter_vector(index))[0]).ravel()
        nu_dot0 = x_dot[6:12]
        _, nu_d_dot, _, _, _ = es.nu_d_function(e1, e2, jet, self.gain_vector)
        e2_dot = np.asarray(nu_d_dot).ravel() - nu_dot0
        r = e2_dot + self.gains["alpha"] * e2
        return {"e1": e1, "e2": e2, "r": r, "nu_d": nu_d,
                "z_norm": float(np.linalg.norm(np.concatenate([e1, e2, r])))}

    def e2_0(self, index: int = 0) -> np.ndarray:
        """e2(0) = J(eta(0))^-1 (k1 e1(0) + eta_d_dot(0)) - nu(0), captured by (19)."""
        traj = self.trajectories[index]
        eta0 = np.asarray(self.config.initial_state.eta, float)
        nu0 = np.asarray(self.config.initial_state.nu, float)
        kin.check_pitch(eta0, self.cos_min, "initial_state.eta")
        jet = np.asarray(traj.jet_function(0.0, traj.nominal_vector))
        e1 = jet[:, 0] - eta0
        return kin.J_inv(eta0, self.cos_min) @ (self.gains["k1"] * e1 + jet[:, 1]) - nu0

    def initial_state(self, index: int = 0) -> np.ndarray:
        """Closed-loop x(0) = [eta(0); nu(0); vec W_hat(0); vec V_hat(0); v(0) = 0]."""
        ic = self.config.initial_state
        xc = self.controller.pack_state(self.W_hat0, self.V_hat0, np.zeros(6))
        return np.concatenate([np.asarray(ic.eta, float), np.asarray(ic.nu, float), xc])

    def parameter_vector(self, index: int = 0, gains: dict | None = None,
                         traj_params=None) -> np.ndarray:
        """p = [trajectory parameters; gains (24); e2_0 (6)] of the closed-loop Function."""
        traj = self.trajectories[index]
        tp = traj.nominal_vector if traj_params is None else np.asarray(traj_params, float)
        g = self.gain_vector if gains is None else gain_vector(gains)
        return np.concatenate([np.asarray(tp, float).ravel(), g, self.e2_0(index)])

    def closed_loop_function(self, index: int = 0) -> ca.Function:
        """The closed-loop (t, x, p) -> (x_dot, tau) Function of trajectory ``index``, cached."""
        if index not in self._loops:
            self._loops[index] = self.error_system.closed_loop_function(self.trajectories[index])
        return self._loops[index]

    # ------------------------------------------------------------------ description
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
            })
        ie = self.initial_errors(0)
        return {
            "vehicle": {"name": veh.name, "description": veh.description,
                        "mass_kg": float(veh.mass), "M_eigenvalues": eig.tolist(),
                        "m_low": float(eig.min()), "m_high": float(eig.max())},
            "trajectories": trajs,
            "disturbance": self.disturbance.describe(),
            "assumption2_holds": bool(self.disturbance.assumption2_holds),
            "gains": {k: v.tolist() for k, v in self.gains.items()},
            "network": {"N2": c.hidden, "W_hat_shape": list(c.W_shape),
                        "V_hat_shape": list(c.V_shape),
                        "Gamma1_shape": list(c.Gamma1.shape), "Gamma2_shape": list(c.Gamma2.shape),
                        "W_B": c.W_B, "V_B": c.V_B,
                        "W_hat0_norm2": float(np.sum(self.W_hat0**2)),
                        "V_hat0_norm2": float(np.sum(self.V_hat0**2))},
            "state_dimension": {"plant": 12, "controller": c.n_state,
                                "closed_loop": self.error_system.n_closed_loop_state},
            "initial_errors": {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                               for k, v in ie.items()},
            "region": {"R_op": self.config.region.R_op,
                       "r_dot_max": self.config.region.r_dot_max,
                       "cos_min": self.cos_min},
        }


def build_problem(config_or_path) -> Problem:
    """A Problem from a Config, a mapping, or a path to a YAML file."""
    if isinstance(config_or_path, cfgmod.Config):
        return Problem(config_or_path)
    if isinstance(config_or_path, dict):
        return Problem(cfgmod.from_dict(config_or_path))
    if isinstance(config_or_path, (str, Path)):
        return Problem(cfgmod.load(config_or_path))
    raise ConfigError(f"build_problem: expected a Config, mapping or path; "
                      f"received {type(config_or_path).__name__}")
