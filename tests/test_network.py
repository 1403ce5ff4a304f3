"""NN activation, update laws and projection (15)-(23) against numpy and closed forms."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from auvsym.control import network as nn

pytestmark = pytest.mark.unit

N2 = 5


def _np_sigma(x):
    return np.concatenate([[1.0], 1.0 / (1.0 + np.exp(-x))])


def test_logistic_matches_textbook_form_and_does_not_overflow():
    x = np.linspace(-30, 30, 121)
    s = np.asarray(ca.Function("s", [xs := ca.SX.sym("x")], [nn.logistic(xs)]).map(121)(x))
    # absolute accuracy: 1 + tanh cancels in the far negative tail (relative error there ~1e-4)
    np.testing.assert_allclose(s.ravel(), 1 / (1 + np.exp(-x)), rtol=1e-13, atol=1e-16)
    f = ca.Function("s", [xs], [nn.logistic(xs)])
    assert float(f(1e4)) == 1.0 and float(f(-1e4)) == 0.0


def test_sigma_prime_is_the_jacobian_of_sigma():
    x = ca.SX.sym("x", N2)
    f = ca.Function("f", [x], [nn.sigma_prime(x), ca.jacobian(nn.sigma(x), x)])
    rng = np.random.default_rng(1)
    for _ in range(5):
        a, b = f(rng.normal(size=N2) * 3)
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-15)
    a, _ = f(np.zeros(N2))
    assert np.asarray(a)[0].tolist() == [0.0] * N2
    np.testing.assert_allclose(np.diag(np.asarray(a)[1:]), nn.LOGISTIC_D1_MAX)


def test_logistic_derivative_bounds_are_the_sups():
    x = np.linspace(-10, 10, 200001)
    s = 1 / (1 + np.exp(-x))
    d1 = s * (1 - s)
    d2 = d1 * (1 - 2 * s)
    assert d1.max() <= nn.LOGISTIC_D1_MAX and d1.max() > nn.LOGISTIC_D1_MAX - 1e-12
    assert np.abs(d2).max() <= nn.LOGISTIC_D2_MAX and np.abs(d2).max() > nn.LOGISTIC_D2_MAX - 1e-9


def _numpy_updates(W, V, gam, gam_dot, e2, G1, G2):
    x = V.T @ gam
    s = 1 / (1 + np.exp(-x))
    sp = np.vstack([np.zeros((1, N2)), np.diag(s * (1 - s))])
    Wd = G1 @ sp @ V.T @ np.outer(gam_dot, e2)
    Vd = G2 @ np.outer(gam_dot, sp.T @ W @ e2)
    fd = W.T @ np.concatenate([[1.0], s])
    return Wd, Vd, fd


def test_update_laws_and_feedforward_against_numpy():
    rng = np.random.default_rng(2)
    W = rng.normal(size=(N2 + 1, 6))
    V = rng.uniform(size=(19, N2))
    gam = np.concatenate([[1.0], rng.normal(size=18)])
    gam_dot = np.concatenate([[0.0], rng.normal(size=18)])
    e2 = rng.normal(size=6)
    G1 = np.diag(rng.uniform(1, 3, N2 + 1))
    G2 = np.diag(rng.uniform(1, 3, 19))
    Ws, Vs = ca.SX.sym("W", N2 + 1, 6), ca.SX.sym("V", 19, N2)
    gs, gds, es = ca.SX.sym("g", 19), ca.SX.sym("gd", 19), ca.SX.sym("e", 6)
    big = 1e12  # projection inactive
    f = ca.Function("f", [Ws, Vs, gs, gds, es], [
        nn.W_hat_dot(Ws, Vs, gs, gds, es, ca.DM(G1), big),
        nn.V_hat_dot(Ws, Vs, gs, gds, es, ca.DM(G2), big),
        nn.fd_hat(Ws, Vs, gs)])
    Wd, Vd, fd = f(W, V, gam, gam_dot, e2)
    rWd, rVd, rfd = _numpy_updates(W, V, gam, gam_dot, e2, G1, G2)
    np.testing.assert_allclose(np.asarray(Wd), rWd, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(Vd), rVd, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(fd).ravel(), rfd, rtol=1e-12)


def _proj_fn(shape, B):
    th, Y = ca.SX.sym("th", *shape), ca.SX.sym("Y", *shape)
    G = ca.SX.sym("G", shape[0], shape[0])
    return ca.Function("p", [th, Y, G], [nn.project(th, Y, G, B)])


@settings(max_examples=60, deadline=None)
@given(th=arrays(float, (4, 3), elements=st.floats(-3, 3)),
       Y=arrays(float, (4, 3), elements=st.floats(-3, 3)),
       g=arrays(float, (4,), elements=st.floats(0.5, 4)))
def test_projection_cases(th, Y, g):
    B = 4.0
    G = np.diag(g)
    out = np.asarray(_proj_fn((4, 3), B)(th, G @ Y, G))
    inner = np.sum(th * (G @ Y))
    if np.sum(th**2) < B or inner <= 0:
        np.testing.assert_allclose(out, G @ Y)
    else:
        # tangential: the Frobenius norm does not grow
        assert abs(np.sum(th * out)) <= 1e-9 * max(1.0, np.abs(G @ Y).sum() * np.abs(th).sum())


def test_projection_keeps_the_estimate_in_the_ball():
    # explicit Euler on theta_dot = proj(Gamma G) with G pushing outward
    B = 2.0
    f = _proj_fn((3, 2), B)
    G = np.diag([1.0, 2.0, 3.0])
    th = np.full((3, 2), 0.1)
    push = np.array([[1.0, 0.5], [0.2, 1.0], [0.3, -0.4]])
    h = 1e-3
    for _ in range(5000):
        th = th + h * np.asarray(f(th, G @ push, G))
    assert np.sum(th**2) <= B * 1.01
    assert np.sum(th**2) >= B * 0.99  # it did reach the boundary
