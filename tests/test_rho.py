"""The certified rho(s) (verify/rho.py) against independent computations.

- Soundness: at fresh random points of the domain (t, the trajectory parameters, the weights
  in their balls, z at a random radius <= s), ||N_tilde(z)|| / ||z||, evaluated directly from
  the error system, never exceeds the certified rho(s).
- Tightness on the linear vehicle (examples/linear_hold_certified.yaml: M = 2 I, D = 3 I,
  a surge that starts at rest): the certificate is within 1.5x of the estimate and of the
  closed-form linearisation norm ||A||_2 of tests/test_design.py (A = dh/dz(0) at zero
  attitude and rest, reached at t = 0), which it must also lie above.
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from helpers import EXAMPLES

import auvsym
from auvsym.verify import rho as rh
from auvsym.verify.bounds import BoundContext, BoundSettings, Builder, z_syms
from auvsym.verify.interval_norms import interval_matrix_norm
from auvsym.verify.sampling import Evaluator

pytestmark = pytest.mark.integration

LINEAR = EXAMPLES["linear_hold_certified"]
BLUEROV = EXAMPLES["bluerov2_station"]
POINTS = 2000


def _rho(path: Path):
    problem = auvsym.build_problem(path)
    settings = BoundSettings(samples=400, multistart=1)
    ctx = BoundContext(problem, problem.gains, settings, Evaluator(compile=False))
    est = rh.estimate_rho(ctx, None)
    return problem, est, rh.rho_curve(ctx, None, est)


@pytest.fixture(scope="module")
def linear():
    return _rho(LINEAR)


@pytest.fixture(scope="module")
def bluerov():
    return _rho(BLUEROV)


def _ball(rng, n: int, size: int, radius: float) -> np.ndarray:
    """n points uniform in the ball of ``radius`` in R^size, as columns."""
    d = rng.normal(size=(size, n))
    d /= np.linalg.norm(d, axis=0)
    return d * radius * rng.random(n) ** (1.0 / size)


def _max_ratio_per_radius(problem, s_grid, seed: int) -> np.ndarray:
    """max ||N_tilde|| / ||z|| over POINTS fresh random points with ||z|| <= s, per s."""
    c = problem.controller
    es = problem.error_system
    rng = np.random.default_rng(seed)
    out = np.zeros(len(s_grid))
    for traj in problem.trajectories:
        b = Builder(problem, traj)
        z = z_syms()
        W, V = ca.SX.sym("W", c.n_W), ca.SX.sym("V", c.n_V)
        Nt = es.N_tilde_function(z[0:6], z[6:12], z[12:18], ca.reshape(W, *c.W_shape),
                                 ca.reshape(V, *c.V_shape), b.jet, ca.DM(problem.gain_vector))
        F = b.fn("N_tilde", [z, W, V], Nt).map(POINTS)
        for k, s in enumerate(s_grid):
            t = rng.uniform(0.0, traj.horizon, (1, POINTS))
            if traj.n_parameters:
                lo, hi = traj.box[:, 0:1], traj.box[:, 1:2]
                p = lo + (hi - lo) * rng.random((traj.n_parameters, POINTS))
            else:
                p = np.zeros((0, POINTS))
            d = rng.normal(size=(18, POINTS))
            d /= np.linalg.norm(d, axis=0)
            zz = d * s * np.maximum(rng.random(POINTS), 1e-3)
            Ws = _ball(rng, POINTS, c.n_W, math.sqrt(c.W_B))
            Vs = _ball(rng, POINTS, c.n_V, math.sqrt(c.V_B))
            N = np.asarray(F(t, p, zz, Ws, Vs))
            ratio = np.linalg.norm(N, axis=0) / np.linalg.norm(zz, axis=0)
            out[k] = max(out[k], float(ratio.max()))
    return out


@pytest.mark.parametrize("case", ["linear", pytest.param("bluerov", marks=pytest.mark.slow)])
def test_certified_rho_lies_above_the_ratio_at_fresh_random_points(case, request):
    problem, est, curve = request.getfixturevalue(case)
    assert curve.certified and curve.method == "bound"
    bound = np.asarray(curve.bound)
    assert np.all(np.diff(bound) >= 0)
    assert np.all(est.values <= bound)
    worst = _max_ratio_per_radius(problem, curve.s, seed=2026)
    assert np.all(worst <= bound), (worst, bound)
    # not vacuous: the random points reach a sizeable part of the attained sup
    assert np.all(worst >= 0.2 * est.values), (worst, est.values)


def closed_form_A(k1: float, alpha: float, m: float = 2.0, d: float = 3.0) -> np.ndarray:
    """dh/dz(0) of the decoupled linear vehicle at zero attitude and rest (as in
    tests/test_design.py)."""
    M, D, identity = m * np.eye(6), d * np.eye(6), np.eye(6)
    return np.hstack([k1**2 * (k1 * M - D),
                      -k1**2 * M + k1 * D - alpha * ((k1 + alpha) * M - D) + identity,
                      (k1 + alpha) * M - D])


def test_linear_vehicle_certificate_within_1_5x_of_estimate_and_linearisation(linear):
    problem, est, curve = linear
    g = problem.gains
    k1, alpha = float(np.min(g["k1"])), float(np.min(g["alpha"]))
    assert np.all(g["k1"] == k1) and np.all(g["alpha"] == alpha)
    a2 = float(np.linalg.norm(closed_form_A(k1, alpha), 2))
    # the surge starts at rest, so dh/dz(0) at t = 0 is the closed form: rho >= ||A||_2
    traj = problem.trajectories[0]
    jet0 = np.asarray(traj.jet_function(0.0, traj.nominal_vector))
    es = problem.error_system
    z = ca.SX.sym("z", 18)
    h = es.S_function(z[0:6], z[6:12], z[12:18], jet0, ca.DM(problem.gain_vector))[1] + z[6:12]
    A0 = np.asarray(ca.Function("J", [z], [ca.jacobian(h, z)])(np.zeros(18)))
    np.testing.assert_allclose(A0, closed_form_A(k1, alpha), rtol=0, atol=1e-12)
    bound = np.asarray(curve.bound)
    assert np.all(bound >= a2)
    assert np.all(bound <= 1.5 * a2), (bound / a2)
    assert np.all(bound <= 1.5 * est.values), (bound / est.values)
    assert np.all(est.values >= a2 * (1 - 1e-3))


def test_second_order_form_is_refused_on_non_smooth_graphs():
    """fabs and sign have derivatives that jump, which AD differentiates as if they did not:
    the second-order form must not be used on such a graph."""
    x = ca.SX.sym("x", 2)
    assert rh.is_smooth(ca.Function("f", [x], [ca.sin(x[0]) * x[1] ** 2 + ca.exp(x[1])]))
    assert not rh.is_smooth(ca.Function("g", [x], [ca.fabs(x[0]) * x[1]]))
    assert not rh.is_smooth(ca.Function("g", [x], [ca.sign(x[0]) * x[1]]))
    assert not rh.is_smooth(ca.Function("g", [x], [ca.fmax(x[0], x[1])]))


def test_interval_matrix_norm_bounds_every_member():
    """sup ||A||_2 over an interval matrix, against the norms of random members and of the
    vertices, and the two bounds it takes the smaller of."""
    rng = np.random.default_rng(3)
    mid = rng.normal(size=(6, 18)) * 10
    rad = np.abs(rng.normal(size=(6, 18)))
    lo, hi = mid - rad, mid + rad
    ub = interval_matrix_norm(lo, hi)
    members = lo + (hi - lo) * rng.random((3000, 6, 18))
    members[:1000] = np.where(rng.random((1000, 6, 18)) < 0.5, lo, hi)  # vertices
    assert np.linalg.norm(members, 2, axis=(1, 2)).max() <= ub
    mag = np.maximum(np.abs(lo), np.abs(hi))
    assert ub <= np.linalg.norm(mag, 2) * (1 + 1e-9)
    assert ub <= (np.linalg.norm(mid, 2) + np.linalg.norm(rad, 2)) * (1 + 1e-9)


def test_radial_weights_partition_the_segment():
    radii = np.array([0.1, 0.2, 0.25, 0.3, 0.4])
    w1, w2, n = rh._radial_weights(radii, 0.3)
    assert n == 4
    assert w1.sum() == pytest.approx(1.0, abs=1e-15)
    assert w2.sum() == pytest.approx(0.5, abs=1e-15)  # int_0^1 (1 - tau) dtau
    np.testing.assert_allclose(w1, [1 / 3, 1 / 3, 1 / 6, 1 / 6], rtol=1e-14)


class _FakeBuilder:
    """What :func:`verify.rho._h_ratio_bounds` needs of a trajectory's builder: a time block
    [0, 1], no parameters, and Functions of (t, p, ...)."""

    def __init__(self):
        self.t = ca.SX.sym("t")
        self.p = ca.SX.sym("p", 0)

    def time_blocks(self):
        from auvsym.verify.sampling import Block

        return [Block.interval("t", 0.0, 1.0), Block.interval("p", [], [])]

    def fn(self, name, extra_syms, out):
        return ca.Function(name, [self.t, self.p, *extra_syms], [out])


@pytest.mark.parametrize("kink", [False, True])
def test_h_ratio_bound_is_exact_for_a_linear_h_and_sound_for_a_nonlinear_one(kink):
    """h(z) = A(t) z: sup ||h|| / ||z|| = sup_t ||A(t)||_2, which both forms must reach (the
    second-order one exactly, the mean-value one up to the time pieces). With a quadratic
    term (smooth, or through fabs) the bound must lie above sampled ratios."""
    rng = np.random.default_rng(5)
    A = rng.normal(size=(6, 18))
    b = _FakeBuilder()
    z = ca.SX.sym("z", 18)
    Az = ca.mtimes(ca.DM(A) * (1 + 0.1 * ca.sin(0.0 * b.t)), z)  # constant in t
    s_grid = np.array([0.1, 0.2, 0.3])
    L, _ = rh._h_ratio_bounds(b, z, Az + (0 * ca.fabs(z[0]) if kink else 0), s_grid)
    a2 = np.linalg.norm(A, 2)
    assert np.all(np.asarray(L) >= a2)
    assert np.all(np.asarray(L) <= a2 * (1 + 1e-8)), (np.asarray(L) / a2)
    quad = ca.vertcat(*[z[6 + i] * (ca.fabs(z[i]) if kink else z[i]) for i in range(6)])
    L, _ = rh._h_ratio_bounds(b, z, Az + 5.0 * quad, s_grid)
    F = ca.Function("h", [z], [Az + 5.0 * quad])
    for s, bound in zip(s_grid, L, strict=True):
        Z = _ball(rng, 3000, 18, s)
        # and points on the sphere along e_i +- e_(6+i), where the quadratic term is largest
        for i in range(6):
            d = np.zeros(18)
            d[i], d[6 + i] = 1.0, rng.choice([-1.0, 1.0])
            Z[:, 100 * i:100 * (i + 1)] = np.outer(d, s * rng.random(100) / math.sqrt(2))
        H = np.asarray(F(Z))
        ratio = np.linalg.norm(H, axis=0) / np.linalg.norm(Z, axis=0)
        assert ratio.max() <= bound
        assert bound <= 1.5 * (a2 + 5.0 * s), (bound, a2)


def test_structured_starts_lie_in_the_ball_and_reach_the_linearisation():
    """The candidates of :func:`verify.rho._structured_starts` lie in each ball of the grid
    and in the weight balls, and on the linear vehicle (dh/dz constant in z at rest) the best
    of them attains ||dh/dz(0)||_2 at t = 0 to first order, from samples alone."""
    from auvsym.verify.bounds import GAINS_SIZE, gains_block, weight_blocks
    from auvsym.verify.sampling import Block, Domain, sample_domain

    problem = auvsym.build_problem(LINEAR)
    settings = BoundSettings(samples=200, multistart=1)
    ctx = BoundContext(problem, problem.gains, settings, Evaluator(compile=False))
    c, es = problem.controller, problem.error_system
    traj = problem.trajectories[0]
    b = Builder(problem, traj)
    z = z_syms()
    W, V = ca.SX.sym("W", c.n_W), ca.SX.sym("V", c.n_V)
    g = ca.SX.sym("g", GAINS_SIZE)
    Nt = es.N_tilde_function(z[0:6], z[6:12], z[12:18], ca.reshape(W, *c.W_shape),
                             ca.reshape(V, *c.V_shape), b.jet, g)
    F = b.fn("rho", [z, W, V, g], Nt / ca.sqrt(ca.sumsqr(z) + 1e-300))
    R = problem.region.R_op
    blocks = [*b.time_blocks(), Block.ball("z", 18, R), *weight_blocks(problem),
              gains_block(ctx)]
    rng = np.random.default_rng(0)
    cols = sample_domain(Domain(tuple(blocks)), 200, rng)
    d = rng.normal(size=(18, 200))
    cols[2] = d / np.linalg.norm(d, axis=0) * R * rng.random(200)  # radius uniform
    Y = np.asarray(F.map(200)(*cols))
    nrm = np.linalg.norm(Y, axis=0)
    rad = np.linalg.norm(cols[2], axis=0)
    s_grid = R * np.array([0.25, 0.5, 1.0])
    per_ball = rh._structured_starts(ctx, b, F, cols, nrm, rad, s_grid, rng)
    k1, alpha = float(np.min(problem.gains["k1"])), float(np.min(problem.gains["alpha"]))
    a2 = float(np.linalg.norm(closed_form_A(k1, alpha), 2))
    for s, cand in zip(s_grid, per_ball, strict=True):
        assert np.all(np.linalg.norm(cand[2], axis=0) <= s)
        assert np.all(np.linalg.norm(cand[3], axis=0) <= math.sqrt(c.W_B) * (1 + 1e-12))
        assert np.all(np.linalg.norm(cand[4], axis=0) <= math.sqrt(c.V_B) * (1 + 1e-12))
        assert np.all((cand[0] >= 0) & (cand[0] <= traj.horizon))
        best = float(np.max(np.linalg.norm(np.asarray(F.map(cand[0].shape[1])(*cand)),
                                           axis=0)))
        # the seed at t = 0 points along the top singular vector of the closed form
        assert best >= a2 * (1 - 1e-2), (best, a2)


@pytest.mark.slow  # fast representative: tests/test_taylor.py (the models against sampling)
def test_taylor_bound_of_h_on_bluerov_lies_above_fresh_random_ratios(monkeypatch):
    """The ball Taylor bounds of sup ||h(z)|| / ||z|| (h = S_dot + e2, verify/taylor.py, the
    first- and second-order models, per time piece) on the BlueROV2 station config, where h
    holds |nu| nu and its sign(nu) terms: at or above ||h(z)|| / ||z|| at POINTS fresh random
    points of each ball (t uniform over the horizon, inside the all-time bound's angles), and
    also at points along the top right-singular vectors of dh/dz, where the ratio is largest;
    not vacuous at the smallest radius (within 8x of the sampled sup) and below the
    mean-value bound there (so it is the bound rho_curve certifies there)."""

    problem = auvsym.build_problem(BLUEROV)
    R = problem.region.R_op
    s_grid = R * np.array([1.0 / 6.0, 0.5, 1.0])
    rng = np.random.default_rng(77)
    for traj in problem.trajectories:
        b, z, h, all_time = _h_of(problem, traj)
        tb = rh._taylor_bounds(b, z, h, s_grid, all_time)
        assert tb is not None
        bound = np.array([float(np.max(v)) for v in tb])
        assert np.all(np.isfinite(bound))
        Fh = b.fn("h", [z], h).map(POINTS)
        J = b.fn("J", [z], ca.jacobian(h, z))
        for k, s in enumerate(s_grid):
            t = rng.uniform(0.0, traj.horizon, (1, POINTS))
            p = (traj.box[:, 0:1] + (traj.box[:, 1:2] - traj.box[:, 0:1])
                 * rng.random((traj.n_parameters, POINTS)) if traj.n_parameters
                 else np.zeros((0, POINTS)))
            d = rng.normal(size=(18, POINTS))
            d /= np.linalg.norm(d, axis=0)
            zz = d * s * np.maximum(rng.random(POINTS), 1e-3)
            # a tenth along +- the top singular vectors of dh/dz(0) at their times
            for i in range(POINTS // 10):
                Ji = np.asarray(J(t[0, i], p[:, i], np.zeros(18)))
                v = np.linalg.svd(Ji)[2][i % 2]
                zz[:, i] = (1 if i % 4 < 2 else -1) * s * rng.uniform(0.5, 1.0) * v
            H = np.asarray(Fh(t, p, zz))
            ratio = np.linalg.norm(H, axis=0) / np.linalg.norm(zz, axis=0)
            assert ratio.max() <= bound[k], (s, ratio.max(), bound[k])
            if k == 0:  # not vacuous where the model is meant to win: the small balls
                assert bound[k] <= 8 * ratio.max(), (s, ratio.max(), bound[k])
        # the mean-value forms alone at the smallest radius: above the Taylor one (the
        # attitude split, off here, is below both there: the soundness test of rho_curve
        # above covers it, and _split_soundness_on below covers it directly)
        with monkeypatch.context() as m:
            m.setattr(rh, "_taylor_bounds", lambda *a, **k: None)
            m.setattr(rh, "_split_bounds", lambda *a, **k: None)
            L, _ = rh._h_ratio_bounds(b, z, h, s_grid[:1], all_time)
        assert L[0] is not None and bound[0] < L[0], (bound[0], L[0])


def _split_h(b, z):
    """A rotation-like h with h(0) = 0 for :func:`verify.rho._split_bounds`: trigonometric
    in the attitude coordinates z[3:6], polynomial in the others, time-dependent."""
    th = z[3:6]
    return ca.vertcat(
        ca.sin(th[0]) * (1 + z[7]) + 2.0 * z[0] * (1 + 0.5 * ca.sin(b.t)),
        (ca.cos(th[1]) + 1.0) * z[8] * z[12] + 3.0 * z[13] * ca.cos(b.t),
        z[9] * z[10] * ca.sin(th[0] + th[1]) + 4.0 * ca.sin(th[2]) * z[14],
        ca.fabs(z[6]) * z[15] * ca.cos(th[2]) - z[16],
        (ca.cos(th[0]) - 1.0) * z[11] + ca.sin(th[1] * z[1]) * z[2],
        z[17] * (2.0 + ca.sin(th[2] + b.t)) * (1 + z[6] * z[7]))


def test_split_bound_is_exact_for_a_linear_h_and_sound_for_a_rotation_like_one():
    """The attitude split of rho (verify/rho._split_bounds): for h(z) = A z it gives
    sqrt(||A_theta||^2 + ||A_y||^2) (the closed form of its Cauchy-Schwarz step, at or above
    ||A||_2) on every piece; for a rotation-like h it lies above ||h|| / ||z|| at fresh
    random points of the ball, of its sphere, near the origin, at pure-attitude points (y =
    0) and attitude-dominated ones, over the whole time block, and within 3x of them."""
    rng = np.random.default_rng(41)
    b = _FakeBuilder()
    z = ca.SX.sym("z", 18)
    A = rng.normal(size=(6, 18))
    s_grid = np.array([0.05, 0.3, 0.8])
    out = rh._split_bounds(b, z, ca.mtimes(ca.DM(A), z), s_grid)
    assert out is not None
    th = list(rh.SPLIT_COORDS)
    ys = [i for i in range(18) if i not in th]
    closed = math.hypot(np.linalg.norm(A[:, th], 2), np.linalg.norm(A[:, ys], 2))
    for v in out:
        assert np.all(v >= closed) and np.all(v >= np.linalg.norm(A, 2))
        np.testing.assert_allclose(v, closed, rtol=1e-8)
    h = _split_h(b, z)
    out = rh._split_bounds(b, z, h, s_grid)
    assert out is not None
    F = ca.Function("h", [b.t, b.p, z], [h]).map(4 * POINTS)
    for s, v in zip(s_grid, out, strict=True):
        bound = float(np.max(v))
        assert np.isfinite(bound)
        Z = _ball(rng, 4 * POINTS, 18, s)
        n = POINTS // 2
        d = rng.normal(size=(18, n))
        Z[:, :n] = d / np.linalg.norm(d, axis=0) * s  # the sphere
        Z[:, n:2 * n] *= 1e-3  # near the origin
        Z[np.ix_(ys, range(2 * n, 3 * n))] = 0.0  # pure attitude
        Z[np.ix_(th, range(3 * n, 4 * n))] *= 0.9 * s / np.linalg.norm(
            Z[np.ix_(th, range(3 * n, 4 * n))], axis=0)  # the attitude near the sphere
        Z[np.ix_(ys, range(3 * n, 4 * n))] *= 0.4
        t = rng.uniform(0.0, 1.0, (1, Z.shape[1]))
        H = np.asarray(F(t, np.zeros((0, Z.shape[1])), Z))
        ratio = np.linalg.norm(H, axis=0) / np.linalg.norm(Z, axis=0)
        assert ratio.max() <= bound, (s, ratio.max(), bound)
        assert bound <= 3.0 * ratio.max(), (s, ratio.max(), bound)


def _split_soundness_on(path: Path, s_fractions, seed: int):
    """:func:`verify.rho._split_bounds` of h = S_dot + e2 on a real problem against
    ||h(z)|| / ||z|| at fresh random points per radius: POINTS uniform in the ball, and as
    many again on its sphere, near the origin, at pure-attitude points, at attitude-dominated
    ones and along +- the top right-singular vectors of dh/dz(0); t over three horizons (the
    bound holds for every t >= 0 through the lifted angles), the parameters over their box.
    Returns the split bounds and the sampled maxima."""

    problem = auvsym.build_problem(path)
    R = problem.region.R_op
    s_grid = R * np.asarray(s_fractions)
    rng = np.random.default_rng(seed)
    th = list(rh.SPLIT_COORDS)
    ys = [i for i in range(18) if i not in th]
    bounds, worst = [], []
    for traj in problem.trajectories:
        b, z, h, all_time = _h_of(problem, traj)
        out = rh._split_bounds(b, z, h, s_grid, all_time)
        assert out is not None
        bound = np.array([float(np.max(v)) for v in out])
        assert np.all(np.isfinite(bound))
        m = 2 * POINTS
        Fh = b.fn("h", [z], h).map(m)
        J = b.fn("J", [z], ca.jacobian(h, z))
        ws = []
        for s in s_grid:
            t = rng.uniform(0.0, 3.0 * traj.horizon, (1, m))
            p = (traj.box[:, 0:1] + (traj.box[:, 1:2] - traj.box[:, 0:1])
                 * rng.random((traj.n_parameters, m)) if traj.n_parameters
                 else np.zeros((0, m)))
            Z = _ball(rng, m, 18, s)
            q = POINTS // 5
            d = rng.normal(size=(18, q))
            Z[:, POINTS:POINTS + q] = d / np.linalg.norm(d, axis=0) * s
            Z[:, POINTS + q:POINTS + 2 * q] *= 1e-3
            Z[np.ix_(ys, range(POINTS + 2 * q, POINTS + 3 * q))] = 0.0
            sl = list(range(POINTS + 3 * q, POINTS + 4 * q))
            Z[np.ix_(th, sl)] *= 0.9 * s / np.linalg.norm(Z[np.ix_(th, sl)], axis=0)
            Z[np.ix_(ys, sl)] *= 0.3
            for i in range(POINTS + 4 * q, m):
                Ji = np.asarray(J(t[0, i], p[:, i], np.zeros(18)))
                v = np.linalg.svd(Ji)[2][i % 2]
                Z[:, i] = (1 if i % 4 < 2 else -1) * s * rng.uniform(0.5, 1.0) * v
            H = np.asarray(Fh(t, p, Z))
            ratio = np.linalg.norm(H, axis=0) / np.linalg.norm(Z, axis=0)
            ws.append(float(ratio.max()))
        bounds.append(bound)
        worst.append(np.array(ws))
    return s_grid, np.maximum.reduce(bounds), np.maximum.reduce(worst)


def test_split_bound_of_h_on_the_station_lies_above_fresh_random_ratios():
    s_grid, bound, worst = _split_soundness_on(BLUEROV, [1.0 / 6.0, 1.0], seed=91)
    assert np.all(worst <= bound), (worst, bound)
    # not vacuous (and tighter than the ball Taylor models alone at R_op: 12.7x there)
    assert np.all(bound <= 8 * worst), (bound / worst)


@pytest.mark.slow  # fast representative: the station test above
def test_split_bound_of_h_on_the_survey_lies_above_fresh_random_ratios():
    s_grid, bound, worst = _split_soundness_on(EXAMPLES["bluerov2_heavy"],
                                               [1.0 / 6.0, 0.5, 1.0], seed=92)
    assert np.all(worst <= bound), (worst, bound)


def test_forms_are_combined_per_piece_only_where_their_pieces_match():
    """For all t >= 0 each form's pieces split the first angle of its own lifted function.
    A frequency entering h only linearly in z is absent from d2h/dz2, whose first angle is
    then another one: its per-piece bounds must not be matched with h's pieces (taking the
    smaller per piece would bound only the intersections of two different partitions)."""
    import math

    from auvsym.verify import rho as rho_mod

    t, z = ca.SX.sym("t"), ca.SX.sym("z")
    slow, fast = 0.3, 0.3 * math.sqrt(2)
    h = ca.sin(slow * t) * z + ca.sin(fast * t) * z**2
    F_h = ca.Function("h", [t, z], [h])
    F_d2 = ca.Function("d2h", [t, z], [ca.hessian(h, z)[0]])
    assert rho_mod._first_angle(F_h, True) == pytest.approx(slow)
    assert rho_mod._first_angle(F_d2, True) == pytest.approx(fast)
    assert rho_mod._first_angle(F_h, False) == rho_mod._first_angle(F_d2, False) == "t"
    per_piece = np.array([1.0, 3.0, 2.0])
    assert np.array_equal(rho_mod._aligned(per_piece, True), per_piece)
    assert np.array_equal(rho_mod._aligned(per_piece, False), np.full(3, 3.0))


def _h_of(problem, traj):
    """(builder, z, h = S_dot + e2, whether h lifts to every t >= 0) of one trajectory."""
    from auvsym.control.rise_nn import gain_vector
    from auvsym.verify import lift

    b = Builder(problem, traj)
    z = z_syms()
    h = problem.error_system.S_function(z[0:6], z[6:12], z[12:18], b.jet,
                                        ca.DM(gain_vector(problem.gains)))[1] + z[6:12]
    return b, z, h, lift.lifts(b.fn("h", [z], h), 0)
