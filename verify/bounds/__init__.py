"""The bounds of Theorem 2 over the trajectory set and the operating region
(docs/formulation.md section 6), one module per concept.

For each figure: an *estimate* (sampling + local maximisation, :mod:`auvsym.verify.sampling`:
a lower bound of the sup) and, where one is available, a certified *bound* (closed forms
through the weight radii and the logistic's derivative bounds, or interval arithmetic with
branch and bound over time and trajectory parameters, :mod:`auvsym.verify.interval`,
:mod:`auvsym.verify.branch_and_bound`). See docs/check-gains.md for every figure.

- :mod:`.core`: the settings, the context, the function builder, the lift of time, the
  interval certifier, the reduction over the trajectory set;
- :mod:`.trajectory`: m_low, m_high, the trajectory sups, Jbar and delta;
- :mod:`.n_d`: zeta1, zeta3 (N_d);
- :mod:`.n_b` with :mod:`.weight_sups`: zeta2, zeta4, zeta5 (N_B, the weight-ball estimators);
- :mod:`.assumptions`: what the proof assumes and how each assumption is covered;
- rho: :mod:`auvsym.verify.rho`.

This package holds the mathematics only. Which figures there are, in which order and which
stage computes them is :mod:`auvsym.verify.registry`'s, and so is
:func:`~auvsym.verify.registry.estimate_bounds`, the loop that runs them.
"""

from auvsym.verify.bounds.assumptions import assumptions
from auvsym.verify.bounds.core import (
    GAINS_SIZE,
    JACOBIAN_STAGE,
    TRAJECTORY_STAGE,
    BoundContext,
    BoundSettings,
    Builder,
    Certified,
    Member,
    certify,
    gains_block,
    joint_domain,
    lift_blocks,
    over_set,
    set_horizon,
    z_syms,
)
from auvsym.verify.bounds.n_b import (
    BestEstimate,
    NBClosedForms,
    certify_n_b,
    estimate_n_b,
    kappa,
    n_b_closed_forms,
    report_closed_forms,
    weight_blocks,
    zeta5_terms,
)
from auvsym.verify.bounds.n_d import (
    NdTrajectory,
    certify_n_d,
    closed_loop_r_dot,
    estimate_n_d,
    r_dot_needed,
    through_disturbance,
)
from auvsym.verify.bounds.trajectory import (
    JacobianSups,
    TrajectorySups,
    delta,
    jacobian_sups,
    jbar,
    m_high,
    m_low,
    mass_eigenvalues,
    report_pitch,
    report_trajectory_sups,
    trajectory_sups,
)

__all__ = ["BoundSettings", "BoundContext", "Certified", "Member", "Builder", "over_set",
           "certify", "gains_block", "joint_domain", "lift_blocks", "set_horizon", "z_syms",
           "GAINS_SIZE", "TRAJECTORY_STAGE", "JACOBIAN_STAGE", "TrajectorySups", "JacobianSups",
           "NdTrajectory", "NBClosedForms", "BestEstimate", "mass_eigenvalues", "m_low",
           "m_high", "trajectory_sups", "report_trajectory_sups", "jacobian_sups", "jbar",
           "delta", "report_pitch", "closed_loop_r_dot", "r_dot_needed", "estimate_n_d",
           "certify_n_d", "through_disturbance", "weight_blocks", "kappa", "zeta5_terms",
           "n_b_closed_forms", "report_closed_forms", "estimate_n_b", "certify_n_b",
           "assumptions"]
