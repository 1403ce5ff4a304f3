"""Control allocation (auvsym.model.actuation) on the BlueROV2 Heavy's eight thrusters.

References are independent of the module: the pseudo-inverse is checked through its defining
properties (B u = tau, minimum weighted effort among the exact solutions), the QP through its
KKT conditions and against SciPy's bounded least squares, the scaling through the direction of
B u; the CasADi versions against the NumPy ones.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import lsq_linear

import auvsym.model.actuation as act
from auvsym.errors import ConfigError, ModelError
from auvsym.model.actuation import (
    ThrusterSet,
    allocate,
    allocate_pseudo_inverse,
    allocate_qp,
    allocate_scaled,
    allocation_function,
    allocation_matrix,
    saturate,
    saturate_expr,
    scale_expr,
    scale_factor,
    scale_to_limits,
    weighted_pseudo_inverse,
)
from auvsym.model.vehicles import load_vehicle

pytestmark = pytest.mark.unit

ROV = load_vehicle("bluerov2_heavy")
T = ROV.thrusters
B = ROV.allocation_matrix
LO, HI = T.u_min, T.u_max
RNG = np.random.default_rng(7)
SMALL = [RNG.normal(scale=[5, 5, 5, 0.5, 0.5, 0.5]) for _ in range(20)]
LARGE = [RNG.normal(scale=[150, 150, 150, 15, 15, 15]) for _ in range(20)]
BOUND_TOL = 0.0  # the limited methods never exceed the limits, not even by rounding


def _null_space(A):
    _, s, vt = np.linalg.svd(A)
    return vt[int(np.sum(s > 1e-12)):].T


def _within(u):
    return bool(np.all(u >= LO - BOUND_TOL) and np.all(u <= HI + BOUND_TOL))


# ------------------------------------------------------------------ geometry
def test_allocation_matrix_columns():
    r = np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 0.5]])
    d = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    Bm = allocation_matrix(r, d)
    np.testing.assert_array_equal(Bm[:, 0], [0, 0, 1, 2, -1, 0])
    np.testing.assert_array_equal(Bm[:, 1], [1, 0, 0, 0, 0.5, 0])
    with pytest.raises(ConfigError, match="shape"):
        allocation_matrix(r, d[:1])


def test_bluerov2_B_rank_and_condition():
    assert B.shape == (6, 8) and np.linalg.matrix_rank(B) == 6
    sv = np.linalg.svd(B, compute_uv=False)
    assert sv[-1] > 0.2 and sv[0] / sv[-1] == pytest.approx(8.3643, abs=5e-5)


def test_thruster_set_validation():
    good = dict(names=("a", "b"), positions=np.zeros((2, 3)),
                directions=np.array([[1.0, 0, 0], [0, 1.0, 0]]),
                u_min=np.array([-1.0, -1.0]), u_max=np.array([1.0, 2.0]))
    t = ThrusterSet(**good)
    assert t.n == 2 and t.time_constants.tolist() == [0.0, 0.0]
    assert t.to_dict()["u_max"] == [1.0, 2.0]
    for change, fragment in ((dict(names=("a", "a")), "duplicate"),
                             (dict(directions=np.array([[2.0, 0, 0], [0, 1.0, 0]])), "unit"),
                             (dict(u_min=np.array([1.0, -1.0])), "u_min < u_max"),
                             (dict(positions=np.zeros((3, 3))), "`positions`"),
                             (dict(time_constants=np.array([0.1, -0.1])), ">= 0"),
                             (dict(supply_voltage=-12.0), "supply_voltage")):
        with pytest.raises(ConfigError, match=fragment):
            ThrusterSet(**{**good, **change})


# ------------------------------------------------------------------ pseudo-inverse
@pytest.mark.parametrize("k", range(10))
def test_pseudo_inverse_solves_and_minimises_effort(k):
    tau = SMALL[k] if k < 5 else LARGE[k]
    W = np.diag(RNG.uniform(0.5, 3.0, size=8)) if k % 2 else None
    u = allocate_pseudo_inverse(B, tau, W)
    np.testing.assert_allclose(B @ u, tau, atol=1e-11 * max(1, np.linalg.norm(tau)))
    Wm = np.eye(8) if W is None else W
    N = _null_space(B)
    assert N.shape == (8, 2)
    for _ in range(20):  # every other exact solution costs more effort
        z = u + N @ RNG.normal(size=2)
        assert z @ Wm @ z >= u @ Wm @ u - 1e-9
    # closed form against the formula, written out
    Winv = np.linalg.inv(Wm)
    np.testing.assert_allclose(weighted_pseudo_inverse(B, W),
                               Winv @ B.T @ np.linalg.inv(B @ Winv @ B.T), atol=1e-12)


def test_pseudo_inverse_needs_full_rank():
    Bd = B.copy()
    Bd[5] = 0.0  # no yaw authority
    with pytest.raises(ModelError, match="rank 5 < 6"):
        weighted_pseudo_inverse(Bd)
    with pytest.raises(ConfigError, match="positive definite"):
        weighted_pseudo_inverse(B, -np.ones(8))


# ------------------------------------------------------------------ saturation and scaling
def test_saturate():
    u = np.array([-100.0, -40.2, 0.0, 10.0, 51.5, 60.0, -41.0, 51.6])
    np.testing.assert_array_equal(saturate(u, LO, HI),
                                  [-40.2, -40.2, 0.0, 10.0, 51.5, 51.5, -40.2, 51.5])


@pytest.mark.parametrize("k", range(20))
def test_scaling_keeps_direction_and_limits(k):
    tau = LARGE[k]
    u0 = allocate_pseudo_inverse(B, tau)
    res = allocate_scaled(B, tau, LO, HI)
    s = res.scale
    assert 0 < s <= 1 and _within(res.u)
    np.testing.assert_allclose(res.u, s * u0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.tau, s * tau, atol=1e-10)  # parallel to tau
    cos = res.tau @ tau / (np.linalg.norm(res.tau) * np.linalg.norm(tau))
    assert cos == pytest.approx(1.0, abs=1e-13)
    if s < 1:  # as large as possible: some thruster sits on its limit
        assert res.status == "scaled" and not res.attained
        assert np.any(np.isclose(res.u, LO, rtol=0, atol=1e-9) |
                      np.isclose(res.u, HI, rtol=0, atol=1e-9))
        assert not _within(u0 * min(1.0, s * 1.001))


def test_scaling_is_one_within_limits():
    tau = SMALL[0]
    u0 = allocate_pseudo_inverse(B, tau)
    assert _within(u0)
    res = allocate_scaled(B, tau, LO, HI)
    assert res.scale == 1.0 and res.status == "within_limits" and res.attained
    np.testing.assert_array_equal(res.u, u0)


def test_scaling_handles_asymmetric_limits():
    u = np.array([80.0, -80.0])
    assert scale_factor(u, [-40.2, -40.2], [51.5, 51.5]) == pytest.approx(40.2 / 80.0)
    assert scale_factor(np.array([80.0, -50.0]), [-40.2, -40.2], [51.5, 51.5]) == \
        pytest.approx(51.5 / 80.0)
    us, s = scale_to_limits(np.array([0.0, 100.0]), [-1, -1], [1, 2])
    assert s == 0.02 and us.tolist() == [0.0, 2.0]
    with pytest.raises(ConfigError, match="u_min <= 0 <= u_max"):
        scale_factor(np.ones(2), [0.5, -1], [1, 1])


# ------------------------------------------------------------------ the QP
def _kkt(u, tau, eps, Q=None, tol=1e-6):
    """Gradient of (Bu - tau)^T Q (Bu - tau) + eps u^T u, stationarity on the free set,
    the sign of the multipliers on the active set, complementary slackness, the bounds."""
    Q = np.eye(6) if Q is None else Q
    grad = 2 * B.T @ Q @ (B @ u - tau) + 2 * eps * u
    scale = max(1.0, np.abs(2 * B.T @ Q @ tau).max())
    at_lo = np.isclose(u, LO, rtol=0, atol=1e-8)
    at_hi = np.isclose(u, HI, rtol=0, atol=1e-8)
    free = ~(at_lo | at_hi)
    assert np.all(np.abs(grad[free]) <= tol * scale), grad
    assert np.all(grad[at_lo] >= -tol * scale)  # moving up from a lower bound does not help
    assert np.all(grad[at_hi] <= tol * scale)  # moving down from an upper bound does not help
    lam_lo, lam_hi = np.maximum(grad, 0), np.maximum(-grad, 0)
    assert np.all(np.abs(lam_lo * (u - LO)) <= tol * scale * (HI - LO))
    assert np.all(np.abs(lam_hi * (HI - u)) <= tol * scale * (HI - LO))
    assert _within(u)
    return at_lo | at_hi


@pytest.mark.parametrize("k", range(20))
def test_qp_attains_attainable_tau(k):
    tau = SMALL[k]
    res = allocate_qp(B, tau, LO, HI)
    assert res.success and res.status == "optimal" and res.solver == "daqp"
    assert res.attained and _within(res.u)
    np.testing.assert_allclose(B @ res.u, tau, atol=1e-5 * max(1, np.linalg.norm(tau)))
    # with eps -> 0 it is the minimum-effort exact solution, i.e. the pseudo-inverse here
    np.testing.assert_allclose(res.u, allocate_pseudo_inverse(B, tau), atol=1e-4)


def test_qp_attains_tau_the_pseudo_inverse_cannot():
    """tau inside the attainable set whose minimum-norm u breaks a limit: the QP uses the
    null space of B (8 thrusters, rank 6) and still attains it; the scaling does not."""
    found = 0
    for _ in range(400):
        u_feasible = RNG.uniform(LO, HI)
        tau = B @ u_feasible
        if _within(allocate_pseudo_inverse(B, tau)):
            continue
        found += 1
        res = allocate_qp(B, tau, LO, HI, eps=1e-9)
        assert res.success and _within(res.u)
        np.testing.assert_allclose(B @ res.u, tau, atol=1e-5 * np.linalg.norm(tau))
        assert not allocate_scaled(B, tau, LO, HI).attained
        if found == 10:
            break
    assert found == 10


@pytest.mark.parametrize("k", range(20))
def test_qp_kkt_when_unattainable(k):
    tau = LARGE[k] * 3
    eps = 1e-6
    res = allocate_qp(B, tau, LO, HI, eps=eps)
    assert res.success and not res.attained
    active = _kkt(res.u, tau, eps)
    assert active.any()
    # the same minimiser from SciPy's bounded least squares on the stacked problem
    A = np.vstack([B, np.sqrt(eps) * np.eye(8)])
    b = np.concatenate([tau, np.zeros(8)])
    ref = lsq_linear(A, b, bounds=(LO, HI), method="bvls", tol=1e-12)
    np.testing.assert_allclose(res.u, ref.x, atol=1e-6)
    # and it is better than the cheap fallback in the wrench error
    assert res.residual <= allocate_scaled(B, tau, LO, HI).residual + 1e-9


def test_qp_asymmetric_limits_are_used():
    tau = np.array([0.0, 0.0, -400.0, 0.0, 0.0, 0.0])  # far more than 4 x 51.5 N upwards
    res = allocate_qp(B, tau, LO, HI)
    np.testing.assert_allclose(res.u[4:], np.full(4, 51.5), atol=1e-9)
    res = allocate_qp(B, -tau, LO, HI)  # downwards the vertical thrusters give 40.2 N each
    np.testing.assert_allclose(res.u[4:], np.full(4, -40.2), atol=1e-9)
    assert res.tau[2] == pytest.approx(4 * 40.2, abs=1e-6)


def test_qp_weighted_and_kkt_with_Q():
    Q = np.diag([1.0, 1.0, 1.0, 100.0, 100.0, 100.0])
    tau = LARGE[2] * 3
    res = allocate_qp(B, tau, LO, HI, Q=Q, eps=1e-6)
    _kkt(res.u, tau, 1e-6, Q=Q)


def test_qp_falls_back_when_the_solver_fails(monkeypatch):
    import qpsolvers

    def broken(problem, solver=None, **kw):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(qpsolvers, "solve_problem", broken)
    tau = LARGE[0] * 3
    res = allocate_qp(B, tau, LO, HI)
    assert not res.success and res.status == "fallback_scaled" and "exploded" in res.message
    assert _within(res.u) and 0 < res.scale < 1
    np.testing.assert_allclose(res.u, allocate_scaled(B, tau, LO, HI).u)

    class NotFound:
        found, x = False, None

    monkeypatch.setattr(qpsolvers, "solve_problem", lambda problem, solver=None: NotFound())
    res = allocate_qp(B, tau, LO, HI)
    assert not res.success and res.status == "fallback_scaled" and _within(res.u)


def test_qp_refuses_bad_arguments():
    with pytest.raises(ConfigError, match="eps"):
        allocate_qp(B, SMALL[0], LO, HI, eps=0.0)
    with pytest.raises(ConfigError, match="`tau`"):
        allocate_qp(B, np.zeros(5), LO, HI)
    with pytest.raises(ConfigError, match="u_min <= u_max"):
        allocate_qp(B, SMALL[0], HI, LO)
    with pytest.raises(ConfigError, match="shape \\(6, n\\)"):
        allocate_qp(B[:5], SMALL[0], LO, HI)


@pytest.mark.parametrize("k", range(40))
def test_bounds_never_exceeded(k):
    tau = (LARGE + SMALL)[k] * RNG.uniform(0.1, 10.0)
    for res in (allocate_qp(B, tau, LO, HI), allocate_scaled(B, tau, LO, HI)):
        assert _within(res.u)
        assert res.to_dict()["u"] == res.u.tolist()


def test_allocate_on_a_vehicle():
    tau = SMALL[1]
    for method in ("qp", "scaled", "pinv"):
        res = allocate(ROV, tau, method=method)
        assert res.method == method and res.attained
    assert allocate(T, tau).status == "optimal"
    with pytest.raises(ConfigError, match="no thrusters"):
        allocate(load_vehicle("nps_auv"), tau)
    with pytest.raises(ConfigError, match="unknown method"):
        allocate(ROV, tau, method="magic")


# ------------------------------------------------------------------ symbolic against numeric
@pytest.mark.parametrize("k", range(20))
def test_casadi_allocation_matches_numpy(k):
    f = allocation_function(B, LO, HI)
    assert f.name_in() == ["tau"] and f.name_out() == ["u", "scale"]
    for tau in (SMALL[k], LARGE[k], 10 * LARGE[k]):
        u, s = f(tau)
        ref = allocate_scaled(B, tau, LO, HI)
        np.testing.assert_allclose(np.asarray(u).ravel(), ref.u, atol=1e-12)
        assert float(s) == pytest.approx(ref.scale, rel=1e-14)


def test_casadi_pieces_match_numpy():
    for kind in (ca.SX, ca.MX):
        x = kind.sym("x", 8)
        us, s = scale_expr(x, LO, HI)
        F = ca.Function("F", [x], [us, s, saturate_expr(x, LO, HI),
                                   act.pseudo_inverse_expr(B, x[:6])])
        for _ in range(10):
            u = RNG.normal(scale=80, size=8)
            a, b, c, d = F(u)
            ref_u, ref_s = scale_to_limits(u, LO, HI)
            np.testing.assert_allclose(np.asarray(a).ravel(), ref_u, atol=1e-12)
            assert float(b) == pytest.approx(ref_s, rel=1e-14)
            np.testing.assert_allclose(np.asarray(c).ravel(), saturate(u, LO, HI), atol=0)
            np.testing.assert_allclose(np.asarray(d).ravel(), allocate_pseudo_inverse(B, u[:6]),
                                       atol=1e-12)


def test_casadi_allocation_derivatives_are_finite():
    tau = ca.SX.sym("tau", 6)
    u, _ = allocation_function(B, LO, HI)(tau)
    J = ca.Function("J", [tau], [ca.jacobian(u, tau)])
    for t in (np.zeros(6), SMALL[0], LARGE[0] * 3, np.array([0, 0, 1e3, 0, 0, 0.0])):
        assert np.all(np.isfinite(np.asarray(J(t))))
    # inside the limits the Jacobian is the pseudo-inverse itself
    np.testing.assert_allclose(np.asarray(J(SMALL[0])), weighted_pseudo_inverse(B), atol=1e-12)
