"""Ideal NN weights for Property 3: V = V_hat(0), W by least squares of the output layer on
f_d (14) along desired jets. Used by the simulation's P and V checks
(:mod:`auvsym.sim.validate`) and by the design search's radii (:mod:`auvsym.verify.design`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["OutputLayerFit", "fit_output_layer", "gammas", "logistic"]


class OutputLayerFit(NamedTuple):
    """The fitted weights, f_d at the samples and the residual eps = f_d - W^T sigma."""

    W: np.ndarray         # (N2 + 1, 6)
    V: np.ndarray         # (19, N2)
    f_d: np.ndarray       # (N, 6)
    residual: np.ndarray  # (N, 6)

    @property
    def residual_rms(self) -> float:
        return float(np.sqrt(np.mean(self.residual**2)))


def logistic(x):
    """The logistic s(x) = 1 / (1 + exp(-x)) on numpy arrays, without overflow."""
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def gammas(jet: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """NN input gamma_d (16) and its time derivative at every sample of ``jet`` (N, 6, >= 4):
    arrays (N, 19)."""
    n = jet.shape[0]
    one = np.ones((n, 1))
    gam = np.hstack([one, jet[:, :, 0], jet[:, :, 1], jet[:, :, 2]])
    gam_dot = np.hstack([0 * one, jet[:, :, 1], jet[:, :, 2], jet[:, :, 3]])
    return gam, gam_dot


def fit_output_layer(problem, jet: np.ndarray) -> OutputLayerFit:
    """V = V_hat(0) and W minimising ||f_d - W^T sigma(V^T gamma_d)|| over the samples of
    ``jet`` (N, 6, 5): the ideal weights auvsym takes for Property 3."""
    V = np.asarray(problem.V_hat0, float)
    fdf = problem.error_system.f_d_function.map(jet.shape[0])
    fd = np.asarray(fdf(np.hstack(list(jet)))[0], float).T  # (N, 6)
    gam, _ = gammas(jet)
    sig = np.hstack([np.ones((jet.shape[0], 1)), logistic(gam @ V)])
    W, *_ = np.linalg.lstsq(sig, fd, rcond=None)
    return OutputLayerFit(W, V, fd, fd - sig @ W)
