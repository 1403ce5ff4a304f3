"""Gain sweep: the simulated behaviour over a grid of RISE gains, beside where (35) certifies.

Every grid point is one set of gains (the cartesian product of the ``--grid`` axes; a value
sets all six entries of that gain). The gains are parameters of the compiled closed loop, so a
point costs runs, never a compile. Per point:

* the config's own initial state (one run): tracking RMS of e1 (sqrt(mean ||e1(t)||^2) over
  the output grid), final-window max |e1_i|, max ||z||, converged (the rule of
  :meth:`auvsym.sim.montecarlo.RunStats.converged`);
* optionally N runs from random initial errors at the radius S of Theorem 2
  (:mod:`auvsym.sim.roa`): the same N directions at every point (common random numbers:
  direction k from (seed, 0, k)), each scaled to S for that point's gains; converged fraction
  and its one-sided 95 % Clopper-Pearson lower bound;
* optionally whether (35) certifies there: a check function (the CLI passes one that runs
  ``auvsym.verify.check_gains`` on ``problem.with_gains(...)`` with reduced samples; ``sim``
  does not import ``verify``), run as engine tasks too.
"""

from __future__ import annotations

import csv
import functools
import io
import itertools
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from auvsym.errors import ConfigError
from auvsym.sim.montecarlo import (
    Engine,
    KernelSettings,
    ProblemSource,
    problem_for,
    run_initial_state,
)
from auvsym.sim.roa import clopper_pearson_lower, json_value, run_at_radius

__all__ = ["GAIN_AXES", "parse_grid", "grid_points", "run_sweep", "write_outputs",
           "SWEEP_FILES"]

#: The gains a grid axis may name (Problem.with_gains).
GAIN_AXES = ("k1", "ks", "alpha", "beta")
#: Files ``auvsym sweep`` writes.
SWEEP_FILES = ("sweep.json", "sweep.csv", "sweep.png")


def parse_grid(specs: list[str]) -> dict[str, list[float]]:
    """``["ks=100,1000", "alpha=1,2"]`` -> ``{"ks": [100, 1000], "alpha": [1, 2]}``.

    Raises
    ------
    ConfigError
        An unknown gain, a repeated axis, or a value that is not a positive finite number.
    """
    grid: dict[str, list[float]] = {}
    for spec in specs:
        name, sep, values = spec.partition("=")
        name = name.strip()
        if not sep or not values.strip():
            raise ConfigError(f"--grid: expected NAME=V1,V2,... (e.g. ks=100,1000); received "
                              f"`{spec}`")
        if name not in GAIN_AXES:
            raise ConfigError(f"--grid: unknown gain `{name}`; expected one of "
                              f"{', '.join(GAIN_AXES)}")
        if name in grid:
            raise ConfigError(f"--grid: gain `{name}` given twice; put all its values in one "
                              f"--grid {name}=...")
        vals = []
        for part in values.split(","):
            try:
                v = float(part)
            except ValueError:
                raise ConfigError(f"--grid {name}: expected numbers; received `{part}`") from None
            if not (v > 0 and math.isfinite(v)):
                raise ConfigError(f"--grid {name}: every value must be positive and finite; "
                                  f"received {part}")
            vals.append(v)
        grid[name] = vals
    if not grid:
        raise ConfigError("--grid: give at least one axis, e.g. --grid ks=100,1000")
    return grid


def grid_points(grid: dict[str, list[float]]) -> list[dict[str, float]]:
    """The cartesian product of the axes, the last axis fastest."""
    names = list(grid)
    return [dict(zip(names, combo, strict=True))
            for combo in itertools.product(*(grid[n] for n in names))]


def _six(point: dict[str, float]) -> dict[str, np.ndarray]:
    return {k: np.full(6, float(v)) for k, v in point.items()}


def _random_task(ctx: tuple, item: tuple) -> dict:
    """One random run at radius S for grid point ``item[0]`` (engine task body)."""
    source, settings, seed, radius = ctx
    pi, k, gvec = item
    return run_at_radius(source, settings, seed, pi, k, radius, gvec, direction_index=0)


def run_sweep(source: ProblemSource, engine: Engine, settings: KernelSettings, *,
              grid: dict[str, list[float]], samples: int = 0, radius: float | None = None,
              seed: int = 0, check_fn: Callable[[Any], dict] | None = None,
              batch: int | None = None) -> dict:
    """The sweep (module docstring); returns ``sweep.json``'s content.

    Parameters
    ----------
    source, engine, settings
        As :func:`auvsym.sim.roa.run_roa`.
    grid : dict
        Axis name -> values (:func:`parse_grid`).
    samples, radius : int, float
        Random runs per point at radius ``radius`` (both or neither).
    check_fn : callable, optional
        Picklable ``check_fn(gains_point) -> dict`` with at least ``verdict``, ``certain``,
        ``certified``; run once per grid point on the engine.
    """
    from auvsym.control.rise_nn import gain_vector

    if samples and radius is None:
        raise ConfigError("--samples: needs --radius S (the radius of the random initial "
                          "states)")
    if radius is not None and not (radius > 0 and math.isfinite(radius)):
        raise ConfigError(f"--radius: expected a positive finite number; received {radius}")
    pb = problem_for(source)
    if pb.analysis is None:
        raise ConfigError(f"sweep: the gains k1, ks, alpha, beta belong to the `rise_nn` "
                          f"controller; controller.type is `{pb.controller.name}`")
    points = grid_points(grid)
    nominal = [(pb.eta0, pb.nu0, _six(pt)) for pt in points]
    fn = functools.partial(run_initial_state, (source, settings))
    m_nom = engine.map(fn, nominal, batch=batch, label="sweep")
    m_rand = None
    if samples and radius is not None:
        items = [(pi, k, gain_vector({**pb.gains, **_six(pt)}))
                 for pi, pt in enumerate(points) for k in range(samples)]
        fr = functools.partial(_random_task, (source, settings, int(seed), float(radius)))
        m_rand = engine.map(fr, items, batch=batch, label="sweep-random")
    m_chk = engine.map(check_fn, points, batch=1, label="check-gains") if check_fn else None
    failed = [{**f.to_dict(), "kind": "nominal"} for f in m_nom.failures]
    if m_rand is not None:
        failed += [{**f.to_dict(), "kind": "random"} for f in m_rand.failures]
    if m_chk is not None:
        failed += [{**f.to_dict(), "kind": "check-gains"} for f in m_chk.failures]
    rows = []
    for pi, pt in enumerate(points):
        nom = m_nom.results[pi]
        row: dict[str, Any] = {"gains": pt, "nominal": _nominal(nom)}
        if m_rand is not None:
            mine = [r for r in m_rand.results[pi * samples:(pi + 1) * samples] if r is not None]
            sim = [r for r in mine if r.get("reached")]
            n, k = len(sim), sum(1 for r in sim if r["converged"])
            row["random"] = {"runs": n, "converged": k, "fraction": k / n if n else None,
                             "lower95": clopper_pearson_lower(k, n),
                             "worst_final_e1": max((r["final_e1_max"] for r in sim),
                                                   default=None),
                             "unreached": len(mine) - n,
                             "lost": samples - len(mine)}
        else:
            row["random"] = None
        row["check"] = None if m_chk is None else m_chk.results[pi]
        rows.append(row)
    secs = m_nom.seconds + (m_rand.seconds if m_rand else 0.0)
    n_runs = len(points) + (len(points) * samples if samples else 0)
    return {
        "grid": grid,
        "points": rows,
        "scheduler": engine.describe(),
        "failed_tasks": failed,
        "settings": {"trajectory": settings.index, "mode": settings.mode,
                     "integrator": "cvodes" if settings.mode == "continuous" else "zoh-rk4",
                     "method": settings.method or "adams (bdf if adams fails)",
                     "rtol": settings.rtol, "atol": settings.atol,
                     "horizon": settings.horizon, "output_dt": settings.output_dt,
                     "rate": settings.rate, "R_op": float(pb.region.R_op),
                     "e1_threshold": settings.e1_threshold,
                     "final_window": settings.final_window, "samples": samples,
                     "radius": radius, "seed": int(seed), "checked": check_fn is not None,
                     "rms": "sqrt(mean over the output grid of ||e1(t)||^2)",
                     "convergence": "finished, max ||z|| <= region.R_op and final-window "
                                    "max |e1_i| < simulation.e1_threshold"},
        "runs": n_runs,
        "seconds": secs,
        "check_seconds": None if m_chk is None else m_chk.seconds,
        "runs_per_second": n_runs / secs if secs > 0 else None,
    }


def _nominal(d: dict | None) -> dict | None:
    if d is None:
        return None
    return {k: d[k] for k in ("converged", "success", "rms_e1_norm", "final_e1_max", "max_z",
                              "rms_e1", "final_e1", "t_end", "method", "message")}


# ---------------------------------------------------------------------- outputs
def table_rows(result: dict) -> tuple[list[str], list[dict]]:
    """Columns and rows of ``sweep.csv`` (one row per grid point)."""
    names = list(result["grid"])
    keys = [*names, "converged", "rms_e1", "final_e1_max", "max_z", "success",
            "random_runs", "random_converged", "random_fraction", "random_lower95",
            "verdict", "certain", "certified"]
    rows = []
    for p in result["points"]:
        nom = p["nominal"] or {}
        rnd = p["random"] or {}
        chk = p["check"] or {}
        row = {**p["gains"], "converged": nom.get("converged"), "rms_e1": nom.get("rms_e1_norm"),
               "final_e1_max": nom.get("final_e1_max"), "max_z": nom.get("max_z"),
               "success": nom.get("success"), "random_runs": rnd.get("runs"),
               "random_converged": rnd.get("converged"), "random_fraction": rnd.get("fraction"),
               "random_lower95": rnd.get("lower95"), "verdict": chk.get("verdict"),
               "certain": chk.get("certain"), "certified": chk.get("certified")}
        rows.append(row)
    return keys, rows


def write_outputs(folder: Path, result: dict) -> list[Path]:
    """sweep.json, sweep.csv and sweep.png into ``folder`` (a staging folder)."""
    folder = Path(folder)
    (folder / "sweep.json").write_text(json.dumps(json_value(result), indent=2) + "\n",
                                       encoding="utf-8")
    keys, rows = table_rows(result)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    for r in rows:
        w.writerow(["" if r[k] is None else r[k] for k in keys])
    (folder / "sweep.csv").write_text(buf.getvalue(), encoding="utf-8")
    plot(folder / "sweep.png", result)
    return [folder / n for n in SWEEP_FILES]


def plot(path: Path, result: dict) -> None:
    """RMS of e1 over the grid: a line per value of the second axis (or one line) against the
    first axis; certified points (where (35) holds, certain) ringed, non-converged crossed."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    names = list(result["grid"])
    pts = result["points"]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    x_name = names[0]
    others = names[1:]
    groups: dict[tuple, list[dict]] = {}
    for p in pts:
        groups.setdefault(tuple(p["gains"][n] for n in others), []).append(p)
    for gi, (key, ps) in enumerate(groups.items()):
        x = np.array([p["gains"][x_name] for p in ps])
        y = np.array([(p["nominal"] or {}).get("rms_e1_norm", np.nan) for p in ps], float)
        y = np.where(np.isfinite(y), y, np.nan)
        label = ", ".join(f"{n} = {v:g}" for n, v in zip(others, key, strict=True)) or "RMS"
        ax.plot(x, y, "o-", color=f"C{gi % 10}", label=label)
        for p, xi, yi in zip(ps, x, y, strict=True):
            if not np.isfinite(yi):
                continue
            if (p["check"] or {}).get("certified"):
                ax.plot(xi, yi, "o", ms=13, mfc="none", mec="C2", mew=2)
            if not (p["nominal"] or {}).get("converged"):
                ax.plot(xi, yi, "x", ms=9, color="C3")
    if result["settings"]["checked"]:
        ax.plot([], [], "o", ms=13, mfc="none", mec="C2", mew=2, label="(35) certifies")
    ax.plot([], [], "x", ms=9, color="C3", label="not converged")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"{x_name} (all six entries)")
    ax.set_ylabel("tracking RMS of ||e1|| [m, rad]")
    ax.set_title("gain sweep: the config's initial state")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
