"""Figures of a run (matplotlib, Agg backend: no display needed).

``fig2_tracking_errors``: the six tracking errors e1 = eta_d - eta against time in the layout of
the paper's Fig. 2 (3 rows x 2 columns: surge x, sway y, heave z on the left, roll, pitch, yaw
on the right). ``control``: forces and moments tau. ``weights``: ||W_hat||_F and ||V_hat||_F.
``path3d``: the vehicle's path against the desired helix.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["FIGURES", "write_figures", "save_figures"]

#: Figure names, each written as NAME.png (and NAME.svg on request).
FIGURES = ("fig2_tracking_errors", "control", "weights", "path3d")

_POS = ("x", "y", "z")
_ANG = (r"\phi", r"\theta", r"\psi")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _fig2(plt, t, e1):
    fig, axes = plt.subplots(3, 2, figsize=(9, 7), sharex=True)
    for i in range(3):
        ax = axes[i, 0]
        ax.plot(t, e1[:, i], lw=1)
        ax.set_ylabel(f"${_POS[i]}$ error [m]")
        ax = axes[i, 1]
        ax.plot(t, np.degrees(e1[:, 3 + i]), lw=1)
        ax.set_ylabel(f"${_ANG[i]}$ error [deg]")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    axes[2, 0].set_xlabel("time [s]")
    axes[2, 1].set_xlabel("time [s]")
    fig.suptitle("Tracking errors e1 = eta_d - eta (layout of the paper's Fig. 2)")
    fig.tight_layout()
    return fig


def _control(plt, t, tau):
    fig, axes = plt.subplots(3, 2, figsize=(9, 7), sharex=True)
    labels = [("X [N]", "Y [N]", "Z [N]"), ("K [N m]", "M [N m]", "N [N m]")]
    for j in range(2):
        for i in range(3):
            ax = axes[i, j]
            ax.plot(t, tau[:, 3 * j + i], lw=1)
            ax.set_ylabel(labels[j][i])
            ax.grid(True, alpha=0.3)
        axes[2, j].set_xlabel("time [s]")
    fig.suptitle("Control forces and moments tau (body frame)")
    fig.tight_layout()
    return fig


def _weights(plt, t, w_norm, v_norm):
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, w_norm, label=r"$\|\hat W\|_F$")
    ax.plot(t, v_norm, label=r"$\|\hat V\|_F$")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("Frobenius norm")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.suptitle("NN weight estimates")
    fig.tight_layout()
    return fig


def _path(plt, eta, eta_d):
    """The path in the earth frame (NED: z points down, so the z axis is drawn downward).

    The vehicle is drawn first and thin, the desired path on top, dashed and in a contrasting
    colour with markers at its ends, so a vehicle that tracks well does not hide it.
    """
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(eta[:, 0], eta[:, 1], eta[:, 2], color="tab:blue", lw=2.0, alpha=0.6,
            label="vehicle", zorder=1)
    ax.plot(eta_d[:, 0], eta_d[:, 1], eta_d[:, 2], "--", color="tab:red", lw=1.2,
            label="desired", zorder=2)
    if len(eta_d):
        ax.scatter(*eta_d[0, 0:3], color="tab:red", marker="o", s=20, label="desired start")
        ax.scatter(*eta_d[-1, 0:3], color="tab:red", marker="s", s=20, label="desired end")
    ax.set_xlabel("x (north) [m]")
    ax.set_ylabel("y (east) [m]")
    ax.set_zlabel("z (down) [m]")
    ax.invert_zaxis()
    ax.legend()
    fig.suptitle("Path against the desired trajectory (NED earth frame)")
    fig.tight_layout()
    return fig


def write_figures(outdir, series: dict, svg: bool = False) -> list[Path]:
    """Write the figures of ``series`` (as in ``timeseries.npz``) into ``outdir``.

    Parameters
    ----------
    outdir : path
    series : dict
        Needs t (N,), e1, eta, eta_d, tau (N, 6); W_norm, V_norm (N,) when present.
    svg : bool
        Also write SVG next to each PNG.

    Returns
    -------
    list of Path
    """
    plt = _pyplot()
    out = Path(outdir)
    t = series["t"]
    figs = {
        "fig2_tracking_errors": _fig2(plt, t, series["e1"]),
        "control": _control(plt, t, series["tau"]),
    }
    if "W_norm" in series:  # the network's weights (RISE + NN only)
        figs["weights"] = _weights(plt, t, series["W_norm"], series["V_norm"])
    figs["path3d"] = _path(plt, series["eta"], series["eta_d"])
    return save_figures(plt, figs, out, svg, dpi=120)


def save_figures(plt, figs: dict, out, svg: bool, dpi: int) -> list:
    """Write each figure of ``figs`` (name -> figure) as ``out/<name>.png`` (and ``.svg`` with
    ``svg``), close it, and return the paths written."""
    written = []
    for name, fig in figs.items():
        for ext in ("png", "svg") if svg else ("png",):
            p = out / f"{name}.{ext}"
            fig.savefig(p, dpi=dpi)
            written.append(p)
        plt.close(fig)
    return written
