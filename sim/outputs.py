"""Time series, summary and files of a run: NPZ, CSV, summary.json.

``timeseries.npz`` holds ``t`` (N,), ``eta``, ``nu``, ``tau``, ``e1``, ``e2``, ``eta_d``, ``r``,
``tau_d`` (N, 6), ``W_norm``, ``V_norm``, ``z_norm`` (N,), the full state ``x`` (N, n_x), and
the initial weights ``W_hat0`` (N2+1, 6) and ``V_hat0`` (19, N2). ``timeseries.csv`` has the
same time series as columns (one row per output time); ``W_hat0.csv`` and ``V_hat0.csv`` the
initial weights.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["time_series", "summarize", "write_outputs", "CSV_GROUPS", "json_default"]

from scipy.integrate import trapezoid as _trapz

from auvsym.layout import DOF_NAMES as _DOF
from auvsym.layout import VELOCITY_NAMES as _VEL
from auvsym.layout import WRENCH_NAMES as _TAU

#: Scalar series of the RISE + NN controller (absent for other controllers).
_RISE_SCALARS = ("W_norm", "V_norm", "z_norm")

#: CSV column groups: (npz key, column suffixes).
CSV_GROUPS = (("eta", _DOF), ("nu", _VEL), ("tau", _TAU), ("e1", _DOF), ("e2", _VEL))


def time_series(result) -> dict[str, np.ndarray]:
    """Every output signal of a :class:`~auvsym.sim.integrate.SimResult` on its grid."""
    cl = result.closed_loop
    t, X = result.t, result.x
    diag = cl.evaluate_diagnostics(t, X)
    tp = cl.param_layout.get(cl.p, "trajectory")
    jet = cl.trajectory.evaluate(t, tp) if t.size else np.zeros((0, 6, 5))
    prob = cl.problem
    lay = cl.state_layout
    out = {"t": t, "x": X, "eta": lay.get(X, "plant.eta"), "nu": lay.get(X, "plant.nu"),
           "eta_d": jet[:, :, 0]}
    if prob.analysis is not None:
        out.update(W_hat0=np.asarray(prob.W_hat0, float), V_hat0=np.asarray(prob.V_hat0, float))
    out.update(diag)
    return out


def _rms(a, t):
    if t.size < 2:
        return np.sqrt(np.mean(a**2, axis=0))
    return np.sqrt(_trapz(a**2, t, axis=0) / (t[-1] - t[0]))


def summarize(result, series: dict) -> dict:
    """summary.json content: per-DOF errors, effort, weight norms, integrator stats, timings."""
    t = series["t"]
    e1, tau = series["e1"], series["tau"]
    per_dof = {}
    rms = _rms(e1, t)
    for i, name in enumerate(_DOF):
        per_dof[name] = {"final_abs_e1": float(abs(e1[-1, i])),
                         "max_abs_e1": float(np.max(np.abs(e1[:, i]))),
                         "rms_e1": float(rms[i])}
    effort = {
        "rms_tau": {n: float(v) for n, v in zip(_TAU, _rms(tau, t), strict=True)},
        "max_abs_tau": {n: float(v) for n, v in zip(_TAU, np.max(np.abs(tau), 0), strict=True)},
        "integral_tau_squared": float(_trapz(np.sum(tau**2, 1), t)) if t.size > 1 else 0.0,
    }
    out = {
        "run": result.to_dict(),
        "tracking_error": per_dof,
        "rms_e1_norm": float(_rms(np.linalg.norm(e1, axis=1)[:, None], t)[0]),
        "control_effort": effort,
    }
    if "u" in series:  # thrusters: per-thruster time with the command outside the limits
        T = result.closed_loop.plant.thrusters
        uc = series["u_command"]
        outside = (uc < T.u_min - 1e-12) | (uc > T.u_max + 1e-12)
        dt = np.diff(t, prepend=t[0]) if t.size else t
        out["thrusters"] = {
            "names": list(T.names),
            "saturated_time_s": {n: float(np.sum(dt[outside[:, i]]))
                                 for i, n in enumerate(T.names)},
            "max_abs_u": {n: float(np.max(np.abs(series["u"][:, i]))) if t.size else 0.0
                          for i, n in enumerate(T.names)},
            "u_min": T.u_min.tolist(), "u_max": T.u_max.tolist(),
            "allocation": result.closed_loop.plant.allocation,
        }
    if "W_norm" in series:
        out.update(max_W_hat_fro=float(np.max(series["W_norm"])),
                   max_V_hat_fro=float(np.max(series["V_norm"])),
                   max_z_norm=float(np.max(series["z_norm"])))
    return out


def _csv(path: Path, series: dict) -> None:
    cols = [series["t"][:, None]]
    header = ["t"]
    for key, names in CSV_GROUPS:
        cols.append(series[key])
        header += [f"{key}_{n}" for n in names]
    for key in (k for k in _RISE_SCALARS if k in series):
        cols.append(series[key][:, None])
        header.append(key)
    np.savetxt(path, np.hstack(cols), delimiter=",", header=",".join(header), comments="",
               fmt="%.10g")


def write_outputs(outdir, result, series: dict, summary: dict) -> list[Path]:
    """Write timeseries.npz, timeseries.csv, W_hat0.csv, V_hat0.csv and summary.json."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "timeseries.npz", **series)
    _csv(out / "timeseries.csv", series)
    names = ["timeseries.npz", "timeseries.csv"]
    for key in ("W_hat0", "V_hat0"):
        if key in series:
            np.savetxt(out / f"{key}.csv", series[key], delimiter=",", fmt="%.17g")
            names.append(f"{key}.csv")
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=json_default))
    return [out / n for n in [*names, "summary.json"]]


def json_default(o):
    """``json.dumps`` default for numpy values and paths."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
