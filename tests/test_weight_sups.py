"""zeta2, zeta4, zeta5 (verify/bounds/weight_sups.py): the estimates against a second
implementation of N_B and N_B_dot in numpy (from the formulas of docs/check-gains.md, compared
with the error system's CasADi function first), against the rank-one construction computed
here, and against the closed forms (soundness: every estimate is an attained value, so at
most the bound)."""

import math

import numpy as np
import pytest
from helpers import EXAMPLES, PAPER_CONFIG, toy_config
from scipy.optimize import minimize

import auvsym
from auvsym.verify import bounds as bd
from auvsym.verify.bounds import BoundContext, BoundSettings
from auvsym.verify.registry import DEFAULT_REGISTRY
from auvsym.verify.sampling import Evaluator

pytestmark = pytest.mark.integration

BLUEROV_CONFIG = EXAMPLES["bluerov2_heavy"]
NB_STAGE = "zeta2, zeta4, zeta5"
NAMES = ("zeta2", "zeta4", "zeta5")
SAMPLES = 2000
#: rank-one points strictly inside the balls, where the projection of the update laws is off
INSIDE = 1.0 - 1e-9


# ---------------------------------------------------------------------- the second implementation
def logistic(x):
    s = 1.0 / (1.0 + np.exp(-x))
    return s, s * (1 - s), s * (1 - s) * (1 - 2 * s)


def gammas(jet):
    """gamma_d, gamma_d_dot, gamma_d_ddot (19,) from a jet (6, 5)."""
    return (np.concatenate([[1.0], jet[:, 0], jet[:, 1], jet[:, 2]]),
            np.concatenate([[0.0], jet[:, 1], jet[:, 2], jet[:, 3]]),
            np.concatenate([[0.0], jet[:, 2], jet[:, 3], jet[:, 4]]))


def proj(theta, Y, G, bound, active=None):
    """The projection of the update laws (auvsym/control/network.py `project`); appends to
    ``active`` whether it changed Y."""
    inner = float(np.sum(theta * Y))
    on = float(np.sum(theta**2)) >= bound and inner > 0
    if active is not None:
        active.append(on)
    return Y - G @ theta * inner / float(np.sum(theta * (G @ theta))) if on else Y


def n_b_numpy(c, W, V, jet, e2, active=None):
    """N_B = -W^T sigma' V^T gamma_d_dot and N_B_dot along the jet and the update laws
    W_dot = proj(Gamma1 sigma' V^T gamma_d_dot e2^T), V_dot = proj(Gamma2 gamma_d_dot
    (sigma'^T W e2)^T), with sigma' = [0; diag(s'(x))] and x = V^T gamma_d."""
    g0, g1, g2 = gammas(jet)
    n2 = V.shape[1]
    x = V.T @ g0
    _, d1, d2 = logistic(x)
    Sp = np.vstack([np.zeros((1, n2)), np.diag(d1)])
    Wd = proj(W, c.Gamma1 @ Sp @ V.T @ np.outer(g1, e2), c.Gamma1, c.W_B, active)
    Vd = proj(V, c.Gamma2 @ np.outer(g1, Sp.T @ W @ e2), c.Gamma2, c.V_B, active)
    Spd = np.vstack([np.zeros((1, n2)), np.diag(d2 * (Vd.T @ g0 + V.T @ g1))])
    NB = -W.T @ Sp @ V.T @ g1
    NBd = -Wd.T @ Sp @ V.T @ g1 - W.T @ Spd @ V.T @ g1 - W.T @ Sp @ Vd.T @ g1 \
        - W.T @ Sp @ V.T @ g2
    return NB, NBd


def figure_numpy(problem, traj, name, where):
    """||F|| of ``name`` at an estimator's point ``where``, by the numpy implementation."""
    c = problem.controller
    W = np.asarray(where["W_hat"]).reshape(c.W_shape, order="F")
    V = np.asarray(where["V_hat"]).reshape(c.V_shape, order="F")
    jet = np.asarray(traj.jet_function(where["t"][0], where["p"]))
    NB, NBd0 = n_b_numpy(c, W, V, jet, np.zeros(6))
    if name == "zeta2":
        return float(np.linalg.norm(NB))
    if name == "zeta4":
        return float(np.linalg.norm(NBd0))
    _, NBd = n_b_numpy(c, W, V, jet, np.asarray(where["e2_unit"]))
    return float(np.linalg.norm(NBd - NBd0))


def figure_casadi(problem, name, traj, where):
    """The same through the error system's CasADi function N_B_function."""
    c = problem.controller
    W = np.asarray(where["W_hat"]).reshape(c.W_shape, order="F")
    V = np.asarray(where["V_hat"]).reshape(c.V_shape, order="F")
    jet = np.asarray(traj.jet_function(where["t"][0], where["p"]))
    f = problem.error_system.N_B_function
    NB, NBd0 = (np.asarray(v).ravel() for v in f(W, V, jet, np.zeros(6)))
    if name == "zeta2":
        return float(np.linalg.norm(NB))
    if name == "zeta4":
        return float(np.linalg.norm(NBd0))
    NBd = np.asarray(f(W, V, jet, np.asarray(where["e2_unit"]))[1]).ravel()
    return float(np.linalg.norm(NBd - NBd0))


# ---------------------------------------------------------------------- the rank-one construction
def basis(g0, g1, g2):
    e_g = g0 / np.linalg.norm(g0)
    u1 = g1 - (g1 @ e_g) * e_g
    e_1 = u1 / np.linalg.norm(u1)
    u2 = g2 - (g2 @ e_g) * e_g - (g2 @ e_1) * e_1
    return e_g, e_1, u2 / np.linalg.norm(u2)


def rank_one_point(c, jet, x, psi):
    """V = R_V a e_0^T, W = R_W e_1 d^T (row 1: the first neuron below the bias row), e2 = d
    = e_0, with a.gamma_d = x / R_V and a otherwise in span(gamma_d_dot, gamma_d_ddot)."""
    rv, rw = math.sqrt(c.V_B) * INSIDE, math.sqrt(c.W_B) * INSIDE
    g0, g1, g2 = gammas(jet)
    e_g, e_1, e_2 = basis(g0, g1, g2)
    cg = x / (rv * np.linalg.norm(g0))
    a = cg * e_g + math.sqrt(1 - cg**2) * (math.cos(psi) * e_1 + math.sin(psi) * e_2)
    V = np.zeros(c.V_shape)
    V[:, 0] = rv * a
    W = np.zeros(c.W_shape)
    W[1, 0] = rw
    return W, V, np.eye(6)[0]


def rank_one_scalar(c, g0, g1, g2, x, psi):
    """The rank-one values in closed form (broadcast over x, psi): zeta2 R_W |s' r1|, zeta4
    R_W |s'' r1^2 + s' r2|, zeta5 |G1_11 s'^2 r1^2 + R_W^2 (s'' s' r1 g1'G2 g0 + s'^2 g1'G2 g1)|
    with r1 = R_V a.gamma_d_dot, r2 = R_V a.gamma_d_ddot."""
    rv, rw = math.sqrt(c.V_B) * INSIDE, math.sqrt(c.W_B) * INSIDE
    e_g, e_1, e_2 = basis(g0, g1, g2)
    cg = x / (rv * np.linalg.norm(g0))
    sq = np.sqrt(1 - cg**2)
    r1 = rv * (cg * (e_g @ g1) + sq * (np.cos(psi) * (e_1 @ g1) + np.sin(psi) * (e_2 @ g1)))
    r2 = rv * (cg * (e_g @ g2) + sq * (np.cos(psi) * (e_1 @ g2) + np.sin(psi) * (e_2 @ g2)))
    _, d1, d2 = logistic(x)
    return {"zeta2": rw * np.abs(d1 * r1),
            "zeta4": rw * np.abs(d2 * r1**2 + d1 * r2),
            "zeta5": np.abs(c.Gamma1[1, 1] * d1**2 * r1**2 + rw**2 * (
                d2 * d1 * r1 * (g1 @ c.Gamma2 @ g0) + d1**2 * (g1 @ c.Gamma2 @ g1)))}


def rank_one_sup(problem, traj, name):
    """The rank-one value: a grid over (t, x, psi), then Nelder-Mead from the best point;
    returns (value, (t, x, psi))."""
    c = problem.controller
    T = traj.horizon
    ts = np.linspace(0.0, T, 201)
    X, P = np.meshgrid(np.linspace(-3, 3, 121), np.linspace(0, 2 * np.pi, 48), indexing="ij")
    jets = traj.evaluate(ts)
    best, arg = -1.0, None
    for t, jet in zip(ts, jets, strict=True):
        v = rank_one_scalar(c, *gammas(jet), X, P)[name]
        k = np.unravel_index(np.argmax(v), v.shape)
        if v[k] > best:
            best, arg = float(v[k]), (t, X[k], P[k])

    def neg(z):
        t = float(np.clip(z[0], 0.0, T))
        return -float(rank_one_scalar(c, *gammas(traj.evaluate([t])[0]), z[1], z[2])[name])

    res = minimize(neg, np.asarray(arg), method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-12 * best, "maxiter": 4000})
    if -res.fun > best:
        best, arg = -float(res.fun), (float(np.clip(res.x[0], 0, T)), res.x[1], res.x[2])
    return best, arg


# ---------------------------------------------------------------------- the stages, for real
def run_nb_stage(problem, compile=True):
    """The registry's trajectory stage and N_B stage, run through their own stage functions:
    per figure (estimates per trajectory, the certified figure, the closed form)."""
    ctx = BoundContext(problem, problem.gains, BoundSettings(samples=SAMPLES), Evaluator(compile))
    out = {}
    for stage in DEFAULT_REGISTRY.plan(problem):
        if stage.name not in (bd.TRAJECTORY_STAGE, NB_STAGE):
            continue
        shared = stage.shared(ctx)
        ctx.shared[stage.name] = shared
        for spec in DEFAULT_REGISTRY.specs_of(stage.name):
            if spec.key in NAMES:
                est = spec.estimator(ctx, shared)
                out[spec.key] = (est, spec.certifier(ctx, shared, est), shared.values[spec.key])
    assert set(out) == set(NAMES)
    return out


@pytest.fixture(scope="module")
def paper():
    problem = auvsym.build_problem(PAPER_CONFIG)
    return problem, run_nb_stage(problem)


@pytest.fixture(scope="module")
def bluerov():
    problem = auvsym.build_problem(BLUEROV_CONFIG)
    return problem, run_nb_stage(problem)


def _traj(problem, name):
    return next(t for t in problem.trajectories if t.name == name)


# ---------------------------------------------------------------------- tests
def test_numpy_implementation_matches_the_error_system():
    """The second implementation agrees with N_B_function at random points: inside the balls
    (the projection off) and outside them (on), with V_hat nearly orthogonal to gamma_d so
    that s' and s'' are not negligible (else both sides would be ~0)."""
    problem = auvsym.build_problem(PAPER_CONFIG)
    c = problem.controller
    traj = problem.trajectories[0]
    f = problem.error_system.N_B_function
    rng = np.random.default_rng(7)
    largest = 0.0
    active: list[bool] = []
    for k in range(24):
        jet = np.asarray(traj.jet_function(rng.uniform(0, traj.horizon), []))
        g0 = gammas(jet)[0]
        e_g = g0 / np.linalg.norm(g0)
        V = rng.normal(size=c.V_shape)
        V -= np.outer(e_g, e_g @ V)  # x = V^T gamma_d set below, of order 1
        V += np.outer(e_g, rng.normal(scale=1.5, size=c.V_shape[1]) / np.linalg.norm(g0))
        W = rng.normal(size=c.W_shape)
        e2 = rng.normal(size=6)
        e2 /= np.linalg.norm(e2)
        scale = 1.01 if k % 3 == 0 else rng.uniform(0.2, 0.99)  # every third outside
        W *= scale * math.sqrt(c.W_B) / np.linalg.norm(W)
        V *= scale * math.sqrt(c.V_B) / np.linalg.norm(V)
        NB, NBd = n_b_numpy(c, W, V, jet, e2, active)
        cNB, cNBd = (np.asarray(v).ravel() for v in f(W, V, jet, e2))
        # atol: values far below the terms they are sums of (cancellation) agree to 1e-6
        np.testing.assert_allclose(cNB, NB, rtol=1e-9, atol=1e-6)
        np.testing.assert_allclose(cNBd, NBd, rtol=1e-9, atol=1e-6)
        largest = max(largest, float(np.linalg.norm(NBd)))
    assert largest > 1e5  # the comparison is not between zeros (zeta4's bound: 5.2e5)
    assert any(active[0::2]) and any(active[1::2])  # both projections were on somewhere
    assert not all(active)


def test_rank_one_closed_form_matches_the_matrices(paper):
    """The scalar rank-one formulas equal the matrix implementation at rank-one points."""
    problem, _ = paper
    c = problem.controller
    traj = problem.trajectories[0]
    for t, x, psi in ((3.0, 0.0, 0.3), (50.0, 1.317, 2.0), (97.0, -0.9, 4.0)):
        jet = np.asarray(traj.jet_function(t, []))
        W, V, d = rank_one_point(c, jet, x, psi)
        NB, NBd0 = n_b_numpy(c, W, V, jet, np.zeros(6))
        _, NBd = n_b_numpy(c, W, V, jet, d)
        s = rank_one_scalar(c, *gammas(jet), x, psi)
        assert float(s["zeta2"]) == pytest.approx(np.linalg.norm(NB), rel=1e-9)
        assert float(s["zeta4"]) == pytest.approx(np.linalg.norm(NBd0), rel=1e-9)
        assert float(s["zeta5"]) == pytest.approx(np.linalg.norm(NBd - NBd0), rel=1e-9)


def test_paper_estimates_near_closed_forms_and_sound(paper):
    """zeta2 and zeta4 reach 95 % of their closed forms; no estimate exceeds its bound."""
    _, out = paper
    for name in NAMES:
        est, fig, closed_form = out[name]
        assert fig.bound == closed_form and fig.method == "bound"
        assert fig.estimate == max(be.estimate.value for be in est)
        assert fig.estimate <= closed_form, (name, fig.estimate, closed_form)
    for name in ("zeta2", "zeta4"):
        _, fig, closed_form = out[name]
        assert fig.estimate >= 0.95 * closed_form, (name, fig.estimate / closed_form)


@pytest.mark.parametrize("name", NAMES)
def test_paper_estimates_at_least_rank_one(paper, name):
    """Each estimate is at least the rank-one value computed here (zeta5: about 31 % of its
    closed form; the closed form multiplies sups that no point attains together)."""
    problem, out = paper
    value, arg = rank_one_sup(problem, problem.trajectories[0], name)
    est = out[name][1].estimate
    assert est >= value * (1 - 1e-9), (name, est, value, arg)
    if name == "zeta5":
        assert 0.25 * out[name][2] < value < 0.4 * out[name][2]


def _check_points(problem, out):
    """Every returned point is in the domain and its value is attained there (numpy and the
    error system's CasADi function, evaluated again)."""
    c = problem.controller
    for name in NAMES:
        est_list, fig, _ = out[name]
        for be in est_list:
            e = be.estimate
            traj = _traj(problem, be.trajectory)
            w = e.where
            assert 0.0 <= w["t"][0] <= traj.horizon
            if traj.n_parameters:
                assert np.all(traj.box[:, 0] <= w["p"]) and np.all(w["p"] <= traj.box[:, 1])
            W, V = np.asarray(w["W_hat"]), np.asarray(w["V_hat"])
            assert W.size == c.n_W and V.size == c.n_V
            assert W @ W <= c.W_B and V @ V <= c.V_B
            if name == "zeta5":
                u = np.asarray(w["e2_unit"])
                assert u @ u <= 1.0
            assert figure_casadi(problem, name, traj, w) == pytest.approx(e.value, rel=1e-12)
            assert figure_numpy(problem, traj, name, w) == pytest.approx(e.value, rel=1e-9)
            # components: |F_i| found, at most the norm found, and (rotations) equal to it
            assert np.all(e.components <= e.value * (1 + 1e-9))
        best = max(est_list, key=lambda be: be.estimate.value)
        assert fig.where["trajectory"] == best.trajectory
        assert fig.where["W_hat_norm"] <= math.sqrt(c.W_B) * (1 + 1e-15)


def test_paper_points_feasible_and_attained(paper):
    problem, out = paper
    _check_points(problem, out)
    for name in NAMES:
        e = out[name][0][0].estimate
        np.testing.assert_allclose(e.components, e.value, rtol=1e-9)


@pytest.mark.slow
def test_bluerov_sound_and_feasible(bluerov):
    problem, out = bluerov
    _check_points(problem, out)
    for name in NAMES:
        _, fig, closed_form = out[name]
        assert fig.method == "bound" and fig.estimate <= closed_form, (name, fig.estimate)
    assert out["zeta2"][1].estimate >= 0.95 * out["zeta2"][2]


@pytest.mark.slow
def test_parameterised_trajectories_and_anisotropic_gains():
    """A parameter box, two trajectories and non-isotropic Gamma1, Gamma2 (the projection
    factor enters zeta5's closed form): sound, feasible, attained."""
    g1 = np.diag([0.1, 0.05, 0.3])
    g2 = np.diag(np.linspace(0.05, 0.2, 19))
    cfg = toy_config(
        trajectories=[
            {"name": "sine", "eta_d": ["A*sin(w*t)", "0.1*t", "0", "0", "0", "0.3*cos(w*t)"],
             "horizon": 20.0, "parameters": {"A": [0.5, 1.5], "w": [0.2, 0.6]}},
            {"name": "line", "eta_d": ["0.2*t", "0", "0", "0", "0", "0"], "horizon": 10.0}],
        network={"hidden": 2, "Gamma1": g1.tolist(), "Gamma2": g2.tolist(), "W_B": 4.0,
                 "V_B": 9.0, "W_hat0": {"kind": "zeros"}, "V_hat0": {"kind": "zeros"}})
    problem = auvsym.build_problem(cfg)
    out = run_nb_stage(problem, compile=True)
    _check_points(problem, out)
    for name in NAMES:
        est_list, fig, closed_form = out[name]
        assert {be.trajectory for be in est_list} == {"sine", "line"}
        assert 0 < fig.estimate <= closed_form, (name, fig.estimate, closed_form)


@pytest.mark.slow
def test_check_gains_reports_the_estimates():
    """Through the full check: the table's zeta2, zeta4 near their bounds, all below."""
    from auvsym.verify import check_gains

    res = check_gains(auvsym.build_problem(PAPER_CONFIG), samples=SAMPLES, suggest=False)
    f = res.bounds.figures
    for name in NAMES:
        assert f[name].estimate <= f[name].bound
    assert f["zeta2"].estimate >= 0.95 * f["zeta2"].bound
    assert f["zeta4"].estimate >= 0.95 * f["zeta4"].bound
