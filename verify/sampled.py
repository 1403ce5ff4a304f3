"""A necessary condition of the sampled-data loop: the fast mode of the discretised r dynamics.

Theorem 2 is about the continuous law. The sampled controller (``simulation.mode: sampled``,
and what ``auvsym codegen`` exports) computes tau from the state at each sample, holds it for
``dt = 1 / simulation.rate`` while the plant moves, and advances v, W_hat, V_hat by one explicit
Euler step (:meth:`auvsym.control.rise_nn.RiseNN.step`, :meth:`auvsym.closed_loop.ClosedLoop.
sample_function`). docs/derivation.md, D12, derives what follows.

Near the trajectory the feedback mu = (k_s + 1)(e2 - e2(0)) + v of (19) is held over a sample,
so over one sample ``M (nu_{k+1} - nu_k) = dt (tau_k - n) + ...`` and the deviation of mu from
the value that balances the plant obeys ``delta_{k+1} = (I - dt K M^-1) delta_k + dt (slow
terms)``, K = diag(k_s + 1): a forward Euler step of the fast mode ``M r_dot = -K r + ...``.
Its eigenvalues are ``1 - lambda_i dt`` with lambda_i the eigenvalues of M^-1 K (those of the
symmetric M^-1/2 K M^-1/2). With the integral term v (whose Euler step feeds
``dt (k_s + 1) alpha e2`` back) the exact flip boundary of the per-axis linearised loop is
``lambda dt = 4 / (2 - alpha dt)`` (k1 drops out; linear damping moves it at second order in
dt). Above it one eigenvalue of the sampled loop lies below -1: the loop diverges, whatever
the continuous certificate says. Below it nothing is certified: the condition is NECESSARY,
from the linearised r dynamics, not a certificate of the sampled loop.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.linalg import eigh

from auvsym.layout import per_axis
from auvsym.verify.figures import json_number

__all__ = ["METHOD", "sampled_condition", "fast_mode_limit", "rate_needed", "outside_line"]

#: What the condition is (the ``method`` of the JSON section).
METHOD = ("NECESSARY condition from the linearised r dynamics of the sampled loop (tau held "
          "over dt, explicit Euler for v): the fast eigenvalue 1 - lambda dt of the "
          "discretised M r_dot = -(k_s + 1) r must not fall below -1, i.e. lambda_max dt < "
          "4 / (2 - alpha_max dt) with lambda the eigenvalues of M^-1 (k_s + 1); NOT a "
          "certificate of the sampled loop (docs/derivation.md, D12)")


def fast_mode_limit(alpha_dt: float) -> float:
    """The flip boundary ``4 / (2 - alpha dt)`` of lambda dt (inf when alpha dt >= 2)."""
    return 4.0 / (2.0 - alpha_dt) if alpha_dt < 2.0 else math.inf


def rate_needed(lam: float, alpha: float) -> float:
    """The rate [Hz] above which ``lam / rate < 4 / (2 - alpha / rate)``: the larger root of
    ``4 f^2 - 2 lam f + lam alpha = 0`` (``alpha / 2`` when there is none)."""
    disc = lam * (lam - 4.0 * alpha)
    if disc < 0:
        return alpha / 2.0
    return (lam + math.sqrt(disc)) / 4.0


def outside_line(section: dict) -> str:
    """The plain sentence printed when the condition fails."""
    return (f"certified in continuous time; at {section['rate']:g} Hz the controller is "
            f"outside the certificate")


def sampled_condition(problem: Any, rate: float | None = None) -> dict:
    """The sampled-loop condition at ``rate`` (default ``simulation.rate``) for ``problem``.

    Returns
    -------
    dict
        The ``sampled`` section of check-gains' JSON: ``rate``, ``dt``, ``mode`` (the
        config's ``simulation.mode``), ``fast_mode`` (lambda_max dt), ``limit``, ``holds``,
        ``margin`` (limit - fast_mode), ``rate_needed`` (the smallest rate at which it holds),
        ``lambda`` (the eigenvalues of M^-1 (k_s + 1), 1/s), ``alpha_dt``, ``method``,
        ``note``.
    """
    sim = problem.simulation
    rate = float(sim.rate if rate is None else rate)
    dt = 1.0 / rate
    M = np.asarray(problem.vehicle.M, float)
    gains = problem.gains
    K = np.diag(per_axis(gains["ks"]) + 1.0)
    lam = np.sort(eigh(K, M, eigvals_only=True))  # K x = lam M x: the eigenvalues of M^-1 K
    alpha_max = float(np.max(gains["alpha"]))
    fast = float(lam[-1] * dt)
    limit = fast_mode_limit(alpha_max * dt)
    holds = bool(fast < limit)
    need = rate_needed(float(lam[-1]), alpha_max)
    note = (f"lambda_max dt = {fast:.4g} against {limit:.4g}: "
            + ("holds (necessary only: the sampled loop is not certified by it)" if holds else
               f"FAILS: the sampled loop diverges near the trajectory; it needs a rate above "
               f"{need:.4g} Hz (or smaller k_s)"))
    return {
        "rate": rate, "dt": dt, "mode": sim.mode,
        "fast_mode": fast, "limit": json_number(limit), "holds": holds,
        "margin": json_number(limit - fast),
        "rate_needed": need,
        "lambda": [float(v) for v in lam],
        "alpha_dt": alpha_max * dt,
        "method": METHOD,
        "note": note,
    }
