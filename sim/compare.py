"""Controllers side by side on one scenario: the engine of ``auvsym compare``.

Every controller flies the same trajectory, disturbance, initial state and integrator settings
(the config's ``simulation`` section, continuous or sampled, with the vehicle's thrusters and
their saturation where it has them): each run is one :func:`auvsym.sim.integrate.simulate` call
on a :class:`~auvsym.problem.Problem` that differs from the config's only in its controller (and,
with a model error, in its plant). The ``rise_nn`` row is therefore the run ``auvsym simulate``
makes of the same config.

Model error: the plant's vehicle is a perturbed copy (:mod:`auvsym.model.perturb`, one per seed
``0 .. N-1``) while every controller keeps the config's (nominal) vehicle: a model-based
controller (computed torque, sliding mode) is built on the nominal model before the plant is
swapped. The runs are serial and local.

Figures of a run (:func:`run_figures`; per DOF lists are in the order x y z phi theta psi for
errors and X Y Z K M N for tau):

``rms_e1``, ``max_abs_e1``
    RMS (trapezoidal, over time) and max |e1_i| over the whole run (the numbers ``auvsym
    simulate`` writes to summary.json);
``rms_e1_final``, ``max_abs_e1_final``
    the same over the final window, the last ``simulation.final_window`` of the horizon;
``settling_time_s``
    per DOF, the first output time after which |e1_i| stays within the band (``settle_band``,
    default ``simulation.e1_threshold``), ``None`` when the run ends outside it;
``effort``
    the integral of ||tau||^2 dt of the commanded tau (trapezoidal);
``tv_tau``, ``tv_tau_total``
    the total variation sum_k |tau_i(t_k+1) - tau_i(t_k)| on the output grid (chattering:
    a finer ``simulation.output_dt`` resolves more of it), per DOF and summed;
``peak_abs_tau``
    max |tau_i| per DOF;
``saturated_time_s``
    the time any thruster's command is outside its limits (``None`` without thrusters);
``wall_time_s``
    build plus integration wall time of the run.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.integrate import trapezoid

from auvsym.errors import ConfigError
from auvsym.layout import DOF_NAMES, WRENCH_NAMES
from auvsym.sim import integrate, outputs
from auvsym.sim.plots import save_figures

__all__ = ["DEFAULT_CONTROLLERS", "CompareResult", "RunRecord", "build_controller",
           "compare", "problem_for", "run_figures", "aggregate", "PER_DOF", "SCALARS"]

#: The controllers ``compare`` runs when none are named, in table order.
DEFAULT_CONTROLLERS = ("rise_nn", "rise", "pid", "computed_torque", "smc")

#: Figures that are 6-lists, and scalar figures (the order of the tables).
PER_DOF = ("rms_e1", "max_abs_e1", "rms_e1_final", "max_abs_e1_final", "settling_time_s",
           "tv_tau", "peak_abs_tau")
SCALARS = ("effort", "tv_tau_total", "saturated_time_s", "wall_time_s")


def _rms(a: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Time RMS by the trapezoidal rule (the rule of summary.json)."""
    if t.size < 2 or t[-1] <= t[0]:
        return np.sqrt(np.mean(a**2, axis=0))
    return np.sqrt(trapezoid(a**2, t, axis=0) / (t[-1] - t[0]))


def settling_times(t: np.ndarray, e1: np.ndarray, band) -> list[float | None]:
    """Per DOF, the first time after which |e1_i| <= band_i to the end; None if it ends out."""
    band = np.broadcast_to(np.asarray(band, float), (e1.shape[1],))
    out: list[float | None] = []
    for i in range(e1.shape[1]):
        outside = np.flatnonzero(np.abs(e1[:, i]) > band[i])
        if outside.size == 0:
            out.append(0.0)
        elif outside[-1] == t.size - 1:
            out.append(None)
        else:
            out.append(float(t[outside[-1] + 1]))
    return out


def run_figures(result, series: dict, *, final_window: float, settle_band) -> dict:
    """The figures of one run (module docstring) from its :class:`SimResult` and series."""
    t, e1, tau = series["t"], series["e1"], series["tau"]
    summary = outputs.summarize(result, series)
    te = summary["tracking_error"]
    dofs = list(te)
    t_end = float(t[-1]) if t.size else 0.0
    final = t >= t_end - final_window * result.horizon - 1e-12
    sat = None
    if "u_command" in series:
        T = result.closed_loop.plant.thrusters
        uc = series["u_command"]
        outside = np.any((uc < T.u_min - 1e-12) | (uc > T.u_max + 1e-12), axis=1)
        dt = np.diff(t, prepend=t[0])
        sat = float(np.sum(dt[outside]))
    tv = np.sum(np.abs(np.diff(tau, axis=0)), axis=0) if t.size > 1 else np.zeros(6)
    return {
        "success": bool(result.success),
        "message": result.message,
        "t_end_s": t_end,
        "rms_e1": [te[k]["rms_e1"] for k in dofs],
        "max_abs_e1": [te[k]["max_abs_e1"] for k in dofs],
        "rms_e1_final": _rms(e1[final], t[final]).tolist(),
        "max_abs_e1_final": np.max(np.abs(e1[final]), axis=0).tolist(),
        "settling_time_s": settling_times(t, e1, settle_band),
        "effort": summary["control_effort"]["integral_tau_squared"],
        "tv_tau": tv.tolist(),
        "tv_tau_total": float(np.sum(tv)),
        "peak_abs_tau": np.max(np.abs(tau), axis=0).tolist(),
        "saturated_time_s": sat,
        "wall_time_s": float(result.build_seconds + result.integrate_seconds),
        "run": {"mode": result.mode, "integrator": result.integrator, "method": result.method,
                "compiled": result.compiled},
    }


def _worst(values: list) -> Any:
    if any(v is None for v in values):
        return None
    return max(values)


def _mean(values: list) -> Any:
    if any(v is None for v in values):
        return None
    return float(np.mean(values))


def aggregate(runs: Sequence[dict], how: str) -> dict:
    """Mean (``how="mean"``) or worst case (``"worst"``: the max, None if any run has None) of
    the figures of several runs, figure by figure and DOF by DOF."""
    fn = _worst if how == "worst" else _mean
    out: dict[str, Any] = {"success": all(r["success"] for r in runs),
                           "t_end_s": min(r["t_end_s"] for r in runs)}
    for key in PER_DOF:
        out[key] = [fn([r[key][i] for r in runs]) for i in range(6)]
    for key in SCALARS:
        out[key] = fn([r[key] for r in runs])
    return out


def build_controller(config, name: str, settings: dict | None = None):
    """Controller ``name`` of the registry with ``settings`` (its ``controller.settings``;
    default: the config's own settings if the config selects ``name``, else none, i.e. the
    controller's documented defaults) and the config's :class:`ControllerContext`."""
    from auvsym.control import ControllerContext, controller_factory

    factory = controller_factory(name)  # an unknown name lists the valid ones
    own = config.controller_settings() if config.controller.type == name else None
    if settings is None:
        settings = own if own is not None else {}
    try:
        return factory(settings, ControllerContext.of(config))
    except ConfigError as exc:
        if own is not None and settings == own:
            raise
        raise ConfigError(f"settings of controller `{name}`: {exc}") from None


def problem_for(base, controller, plant_vehicle=None):
    """A copy of Problem ``base`` with ``controller`` and, if given, a plant on another vehicle
    (:meth:`auvsym.problem.Problem.with_controller`)."""
    return base.with_controller(controller, plant_vehicle)


@dataclass
class RunRecord:
    """One controller on one plant: its figures, and its result and series for the plots."""

    controller: str
    seed: int | None
    figures: dict
    result: Any = None
    series: dict | None = None


@dataclass
class CompareResult:
    """Every run of a comparison and the table rows.

    ``rows[name]`` is the headline figures of controller ``name``: the run's own (nominal) or,
    with a model error, the worst case over the seeds, with the mean beside it under ``mean``
    and each seed's under ``per_seed``.
    """

    config_path: str
    controllers: list[str]
    model_error: dict | None
    seeds: list[int]
    plants: list[dict]
    settle_band: list[float]
    final_window: float
    runs: list[RunRecord] = field(default_factory=list)
    rows: dict[str, dict] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return all(r.figures["success"] for r in self.runs)

    def failures(self) -> list[str]:
        return [f"{r.controller}" + (f" (seed {r.seed})" if r.seed is not None else "")
                + f": {r.figures['message']}" for r in self.runs if not r.figures["success"]]

    def to_dict(self) -> dict:
        return {"config": self.config_path, "controller_order": self.controllers,
                "model_error": self.model_error, "seeds": self.seeds, "plants": self.plants,
                "settle_band": self.settle_band, "final_window": self.final_window,
                "success": self.success, "failures": self.failures(),
                "controllers": self.rows}


def compare(problem, controllers: Sequence[str] = DEFAULT_CONTROLLERS, *, index: int = 0,
            settings: dict[str, dict] | None = None, model_error=None, seeds: int = 1,
            settle_band=None, output_dt: float | None = None, compile: bool = True,
            keep_series: bool = True,
            config_path: str = "", progress: Callable[[str], Any] | None = None
            ) -> CompareResult:
    """Run ``controllers`` on ``problem``'s scenario; nominal, or on ``seeds`` perturbed plants.

    Parameters
    ----------
    problem : auvsym.problem.Problem
        Built from the config (its controller is not used).
    controllers : sequence of str
        Registered controller names.
    index : int
        Trajectory index.
    settings : dict, optional
        name -> ``controller.settings`` for that controller (see :func:`build_controller`).
    model_error : auvsym.model.perturb.ModelErrorSpec, optional
        Perturb the plant; ``seeds`` plants, seeds 0 .. seeds - 1.
    settle_band : float or 6 floats, optional
        Band of the settling time; default ``simulation.e1_threshold``.
    output_dt : float, optional
        Output grid [s] (default ``simulation.output_dt``); the saturation time and the total
        variation are measured on it.
    compile : bool
        False: CasADi's virtual machine.
    keep_series : bool
        Keep each run's series (for the plots): only seed 0's with a model error.
    progress : callable, optional
        Called as a context manager factory ``progress(label)`` around each run.
    """
    from auvsym.model import perturb

    sc = problem.simulation
    band = np.broadcast_to(np.asarray(sc.e1_threshold if settle_band is None else settle_band,
                                      float), (6,)).tolist()
    settings = settings or {}
    seed_list = list(range(int(seeds))) if model_error is not None else []
    plants: list[Any] = [None]
    plant_info: list[dict] = []
    if model_error is not None:
        plants = []
        for s in seed_list:
            pv = perturb.perturbed_vehicle(problem.vehicle_location, model_error, s)
            plants.append(pv.vehicle)
            plant_info.append(pv.to_dict())
    out = CompareResult(config_path=config_path, controllers=list(controllers),
                        model_error=None if model_error is None else model_error.to_dict(),
                        seeds=seed_list, plants=plant_info, settle_band=band,
                        final_window=float(sc.final_window))
    for name in controllers:
        ctrl = build_controller(problem.config, name, settings.get(name))
        records = []
        for k, vehicle in enumerate(plants):
            seed = seed_list[k] if seed_list else None
            label = name + ("" if seed is None else f" (plant seed {seed})")
            prob = problem_for(problem, ctrl, vehicle)
            start = time.perf_counter()
            ctx = progress(label) if progress is not None else _null()
            with ctx:
                result = integrate.simulate(prob, index, output_dt=output_dt, compile=compile)
                series = result.series()
                figs = run_figures(result, series, final_window=float(sc.final_window),
                                   settle_band=band)
            figs["elapsed_s"] = time.perf_counter() - start
            keep = keep_series and k == 0
            rec = RunRecord(name, seed, figs, result if keep else None, series if keep else None)
            records.append(rec)
            out.runs.append(rec)
        if seed_list:
            row = aggregate([r.figures for r in records], "worst")
            row["statistic"] = f"worst of {len(records)} perturbed plants"
            row["mean"] = aggregate([r.figures for r in records], "mean")
            row["per_seed"] = [r.figures for r in records]
        else:
            row = dict(records[0].figures)
            row["statistic"] = "nominal plant"
        row["describe"] = ctrl.describe()
        out.rows[name] = row
    return out


class _null:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


# ------------------------------------------------------------------------------ tables
_DOF = DOF_NAMES
_TAU = WRENCH_NAMES


def _f(v, fmt: str = "{:.3g}") -> str:
    if v is None:
        return "-"
    return fmt.format(v)


def summary_rows(res: CompareResult) -> list[list[str]]:
    """The headline table: one row per controller (position errors are the max over x y z,
    angle errors over phi theta psi)."""
    head = ["controller", "ok", "rms pos [m]", "max pos [m]", "final max pos [m]",
            "rms ang [rad]", "max ang [rad]", "final max ang [rad]", "settle max [s]",
            "effort [N^2 s]", "TV tau", "peak tau", "sat [s]", "wall [s]"]
    rows = [head]
    for name in res.controllers:
        r = res.rows[name]

        def mx(key, sl, r=r):
            vals = r[key][sl]
            return None if any(v is None for v in vals) else max(vals)

        rows.append([name, "yes" if r["success"] else "NO",
                     _f(mx("rms_e1", slice(0, 3))), _f(mx("max_abs_e1", slice(0, 3))),
                     _f(mx("max_abs_e1_final", slice(0, 3))),
                     _f(mx("rms_e1", slice(3, 6))), _f(mx("max_abs_e1", slice(3, 6))),
                     _f(mx("max_abs_e1_final", slice(3, 6))),
                     _f(mx("settling_time_s", slice(0, 6)), "{:.1f}"),
                     _f(r["effort"]), _f(r["tv_tau_total"]), _f(max(r["peak_abs_tau"])),
                     _f(r["saturated_time_s"], "{:.3g}"), _f(r["wall_time_s"], "{:.2f}")])
    return rows


def dof_rows(res: CompareResult, key: str, names: Sequence[str] = _DOF) -> list[list[str]]:
    """One per-DOF figure ``key`` for every controller."""
    rows = [["controller", *names]]
    for name in res.controllers:
        rows.append([name, *(_f(v) for v in res.rows[name][key])])
    return rows


def text_table(rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                       for i, (c, w) in enumerate(zip(r, widths, strict=True))) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def markdown_table(rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(rows[0]) + " |",
             "|" + "|".join("---" if i == 0 else "---:" for i in range(len(rows[0]))) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows[1:]]
    return "\n".join(lines)


def report_tables(res: CompareResult) -> list[tuple[str, list[list[str]]]]:
    """(title, rows) of every table the outputs print."""
    me = res.model_error
    what = "nominal plant" if me is None else \
        (f"worst case over {len(res.seeds)} perturbed plants, mass +-{me['mass']:g}, "
         f"damping +-{me['damping']:g}")
    band = res.settle_band
    return [
        (f"summary ({what}; settle: |e1| <= {band[0]:g} to the end; final window: last "
         f"{res.final_window:g} of the horizon)", summary_rows(res)),
        ("RMS |e1| per DOF [m, rad]", dof_rows(res, "rms_e1")),
        ("max |e1| per DOF [m, rad]", dof_rows(res, "max_abs_e1")),
        ("max |e1| per DOF over the final window [m, rad]", dof_rows(res, "max_abs_e1_final")),
        ("settling time per DOF [s]", dof_rows(res, "settling_time_s")),
        ("peak |tau| per DOF [N, N m]", dof_rows(res, "peak_abs_tau", _TAU)),
        ("total variation of tau per DOF [N, N m]", dof_rows(res, "tv_tau", _TAU)),
    ] + ([] if res.model_error is None else [
        ("mean over the perturbed plants: summary", summary_rows(_mean_view(res)))])


def _mean_view(res: CompareResult) -> CompareResult:
    view = copy.copy(res)
    view.rows = {n: r["mean"] for n, r in res.rows.items()}
    return view


def csv_text(res: CompareResult) -> str:
    """compare.csv: one row per controller and statistic, every figure as a column."""
    head = ["controller", "statistic", "success"]
    for key in PER_DOF:
        names = _TAU if "tau" in key else _DOF
        head += [f"{key}_{n}" for n in names]
    head += list(SCALARS)
    lines = [",".join(head)]

    def row(name, stat, r):
        vals = [name, stat, str(bool(r["success"]))]
        for key in PER_DOF:
            vals += ["" if v is None else f"{v:.10g}" for v in r[key]]
        vals += ["" if r[k] is None else f"{r[k]:.10g}" for k in SCALARS]
        return ",".join(vals)

    for name in res.controllers:
        r = res.rows[name]
        if res.model_error is None:
            lines.append(row(name, "nominal", r))
        else:
            lines.append(row(name, "worst", r))
            lines.append(row(name, "mean", r["mean"]))
            for s, fr in zip(res.seeds, r["per_seed"], strict=True):
                lines.append(row(name, f"seed{s}", fr))
    return "\n".join(lines) + "\n"


def markdown_text(res: CompareResult, command: str = "") -> str:
    parts = [f"# auvsym compare: {res.config_path}", ""]
    if command:
        parts += [f"Command: `{command}`", ""]
    for title, rows in report_tables(res):
        parts += [f"## {title}", "", markdown_table(rows), ""]
    if res.failures():
        parts += ["## failed runs", ""] + [f"- {f}" for f in res.failures()] + [""]
    return "\n".join(parts)


# ------------------------------------------------------------------------------ figures
#: Figure names, each written as NAME.png (and NAME.svg on request).
FIGURES = ("compare_e1", "compare_tau", "compare_effort")


def write_figures(outdir, res: CompareResult, svg: bool = False) -> list:
    """e1 per DOF overlaid (the paper's Fig. 2 layout), tau overlaid, RMS error against effort.

    With a model error the traces are those of the first perturbed plant (seed 0) and the
    bars are the mean with the worst case as the whisker.
    """
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    out = Path(outdir)
    traces = [(r.controller, r.series) for r in res.runs
              if r.series is not None and r.series["t"].size >= 2]
    which = "" if res.model_error is None else " (plant seed 0)"
    figs = {}
    fig, axes = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
    for name, s in traces:
        for i in range(3):
            axes[i, 0].plot(s["t"], s["e1"][:, i], lw=1, label=name)
            axes[i, 1].plot(s["t"], np.degrees(s["e1"][:, 3 + i]), lw=1, label=name)
    labels = ("x", "y", "z"), (r"\phi", r"\theta", r"\psi")
    for i in range(3):
        axes[i, 0].set_ylabel(f"${labels[0][i]}$ error [m]")
        axes[i, 1].set_ylabel(f"${labels[1][i]}$ error [deg]")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    axes[2, 0].set_xlabel("time [s]")
    axes[2, 1].set_xlabel("time [s]")
    axes[0, 1].legend(fontsize=8)
    fig.suptitle(f"Tracking errors e1 = eta_d - eta, every controller{which}")
    fig.tight_layout()
    figs["compare_e1"] = fig

    fig, axes = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
    tl = (("X [N]", "Y [N]", "Z [N]"), ("K [N m]", "M [N m]", "N [N m]"))
    for name, s in traces:
        for j in range(2):
            for i in range(3):
                axes[i, j].plot(s["t"], s["tau"][:, 3 * j + i], lw=0.8, label=name)
    for j in range(2):
        for i in range(3):
            axes[i, j].set_ylabel(tl[j][i])
            axes[i, j].grid(True, alpha=0.3)
        axes[2, j].set_xlabel("time [s]")
    axes[0, 1].legend(fontsize=8)
    fig.suptitle(f"Commanded tau (body frame), every controller{which}")
    fig.tight_layout()
    figs["compare_tau"] = fig

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    names = res.controllers
    x = np.arange(len(names))

    def bars(ax, value, ylabel, log=False):
        if res.model_error is None:
            vals = [value(res.rows[n]) for n in names]
            ax.bar(x, vals, color="tab:blue")
        else:
            mean = np.array([value(res.rows[n]["mean"]) for n in names], float)
            worst = np.array([value(res.rows[n]) for n in names], float)
            ax.bar(x, mean, color="tab:blue", label="mean")
            ax.errorbar(x, worst, fmt="v", color="tab:red", label="worst")
            ax.legend(fontsize=8)
        ax.set_xticks(x, names, rotation=30, ha="right")
        ax.set_ylabel(ylabel)
        if log:
            ax.set_yscale("log")
        ax.grid(True, axis="y", alpha=0.3)

    def pos_rms(r):
        return float(np.sqrt(np.sum(np.square(r["rms_e1"][0:3]))))

    bars(axes[0], pos_rms, "RMS position error ||rms e1[x,y,z]|| [m]")
    bars(axes[1], lambda r: r["effort"], "control effort int ||tau||^2 dt")
    fig.suptitle("Tracking error against control effort" + ("" if res.model_error is None
                                                            else " (model error)"))
    fig.tight_layout()
    figs["compare_effort"] = fig

    return save_figures(plt, figs, out, svg, dpi=110)
