"""The assumptions of the proof: which are discharged by the figures, which remain, and how
each is covered."""

from __future__ import annotations

from typing import Any

from auvsym.verify.bounds.core import JACOBIAN_STAGE, TRAJECTORY_STAGE, BoundSettings
from auvsym.verify.bounds.n_d import r_dot_needed
from auvsym.verify.bounds.trajectory import JacobianSups, TrajectorySups
from auvsym.verify.interval import LIBRARY_ASSUMPTION


# ---------------------------------------------------------------------- assumptions
def assumptions(problem, shared: dict[str, Any],
                settings: BoundSettings | None = None) -> list[str]:
    """What the verdict rests on, with the pitch range and the growing trajectory components
    the Jacobian and trajectory stages found (left out when a registry has no such stage),
    and, when interval arithmetic was asked for (``settings.certify``), the accuracy it
    assumes of the library functions."""
    reg = problem.region
    out = [f"operating region: ||z|| <= R_op = {reg.R_op:g} (z = [e1; e2; r]) for all t"]
    out.append("r_dot: zeta3 uses the closed-loop r_dot at each state of the region (M r_dot = "
               "N_d + N_tilde + N_B - e2 - (k_s + 1) r - beta sgn(e2)), no assumed bound"
               if r_dot_needed(problem) else
               "r_dot: not needed (tau_d does not depend on nu, so N_d_dot does not involve it)")
    js: JacobianSups | None = shared.get(JACOBIAN_STAGE)
    if js is not None:
        out.append(f"|theta| <= {js.theta_max:.4g} rad on the region (|cos(theta)| >= "
                   f"{reg.cos_min:g})" + ("" if js.theta_certified else
                                          " (the largest |theta| found: NOT certified)"))
    out += [
        f"weights: ||W_hat||_F^2 <= W_B = {problem.controller.W_B:g}, "
        f"||V_hat||_F^2 <= V_B = {problem.controller.V_B:g} (projection); the ideal weights "
        f"lie in the same balls (Property 3)",
        "disturbance: tau_d = [" + ", ".join(problem.disturbance.tau_d_text) + "]",
    ]
    if not problem.disturbance.assumption2_holds:
        out.append("Assumption 2 FAILS: tau_d has no bounded derivatives "
                   "(sample-and-hold noise); zeta1 and zeta3 take the noise derivative "
                   "as 0 almost everywhere and are not valid bounds")
    sups: TrajectorySups | None = shared.get(TRAJECTORY_STAGE)
    for tname, items in (sups.growing if sups is not None else {}).items():
        if items:
            comps = ", ".join(f"{d['component']}" + (f"^({d['order']})" if d["order"] else "")
                              for d in items)
            out.append(
                f"trajectory `{tname}`: {comps} not certified bounded in t: eta_d leaves every "
                f"compact set, so the NN input is not compact (universal approximation (15) is "
                f"assumed on a non-compact set); the figures that depend on these components "
                f"are sups over [0, T] only (their t_domain says so)")
    if settings is not None and settings.certify:
        out.append(LIBRARY_ASSUMPTION)
    return out
