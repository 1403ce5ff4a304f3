"""Ball Taylor models (verify/taylor.py) against dense sampling of the ball.

- Every sampled value of small known functions (x |x|, sin(x) cos(y), products, quotients,
  compositions, a sign(u) * w * u product) lies in the enclosure of the first-order model
  (c + [a]^T z + [-Q, Q] ||z||^2) and of the second-order one (c + [a]^T z + z^T [B] z +
  [-R, R] ||z||^3), on boxes of a time-like input and several radii; the value at z = 0 in
  [c].
- The sign rewrite keeps the function and removes the sign nodes of sign(u) * w * u; a
  sign(u) * w alone is refused where 0 is in u's range, accepted where it is not.
- The ratio bounds of an h with h(0) = 0 lie above sampled ||h(z)|| / ||z||.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from auvsym.verify import taylor as tm
from auvsym.verify.interval_norms import interval_matrix_norm

pytestmark = pytest.mark.unit

N_Z = 3


def _x():
    x = ca.SX.sym("x", 1 + N_Z)  # x[0] = t (a box), x[1:] = z (the ball)
    return x, x[0], x[1:]


def _cases():
    x, t, z = _x()
    u = z[0] + 0.3 * ca.sin(t)
    return x, {
        "x|x|": z[0] * ca.fabs(z[0]),
        "sin cos": ca.sin(z[0]) * ca.cos(z[1] + t),
        "product": (z[0] + 2 * z[1] - t) * (3 * z[2] + z[0] * z[1] + 1.0) * (z[1] - 0.5),
        "quotient": ca.exp(z[0] * z[1]) / (2 + ca.cos(z[2])),
        "composition": ca.sqrt(3 + z[0] + t) * ca.tan(0.5 * z[1]) + ca.log(4 + z[2] * z[0]),
        "sin of product": ca.sin(3 * z[0] * z[1] + t) * ca.cos(z[0]) ** 2,
        "sign product": ca.sign(u) * (z[1] + 1.0) * 2.0 * u,
        "sign of negation": 5.0 * ca.sign(-u) * z[2] * u,
        "abs sum": ca.fabs(z[0] - z[1]) * (z[2] + t) + ca.fabs(z[1] + 0.1 * t),
        "square": (z[0] + z[1] * z[2] + t) ** 2 - t**2,
    }


def _boxes():
    K = 6
    lo = np.zeros((1 + N_Z, K))
    lo[0] = [0.0, 0.2, 0.5, 0.9, 0.0, 0.3]
    hi = lo.copy()
    hi[0] = lo[0] + [0.2, 0.3, 0.0, 0.1, 0.05, 0.2]
    s = np.array([0.05, 0.2, 0.5, 1.0, 0.01, 0.8])
    return lo, hi, s


def _samples(rng, lo_t, hi_t, s, n=6000):
    d = rng.normal(size=(N_Z, n))
    d /= np.linalg.norm(d, axis=0)
    Z = d * s * rng.random(n) ** (1.0 / N_Z)
    Z[:, : n // 6] = d[:, : n // 6] * s  # the sphere
    # and the axes, where |.| kinks and products of coordinates are largest
    for i in range(N_Z):
        Z[:, n // 6 + 100 * i: n // 6 + 100 * (i + 1)] = 0.0
        Z[i, n // 6 + 100 * i: n // 6 + 100 * (i + 1)] = s * rng.uniform(-1, 1, 100)
    T = rng.uniform(lo_t, hi_t, n)
    return T, Z


def _lin(alo, ahi, Z):
    """[lo, hi] of [a]^T z over the sampled z (columns)."""
    up = np.where(Z > 0, ahi[:, None], alo[:, None]) * Z
    dn = np.where(Z > 0, alo[:, None], ahi[:, None]) * Z
    return dn.sum(0), up.sum(0)


@pytest.mark.parametrize("order", [1, 2])
def test_models_enclose_sampled_values(order):
    x, cases = _cases()
    names = list(cases)
    F = ca.Function("f", [x], [ca.vertcat(*cases.values())])
    model = (tm.BallTaylor if order == 1 else tm.SecondOrderTaylor)(F, slice(1, 1 + N_Z))
    lo, hi, s = _boxes()
    enc = model.evaluate(lo, hi, s)
    rng = np.random.default_rng(11 + order)
    for k in range(s.size):
        assert enc.ok[k], k
        T, Z = _samples(rng, lo[0, k], hi[0, k], s[k])
        V = np.asarray(F(np.vstack([T, Z])))
        V0 = np.asarray(F(np.vstack([T, 0 * Z])))
        nz = np.linalg.norm(Z, axis=0)
        for i, name in enumerate(names):
            assert np.all((enc.c_lo[i, k] <= V0[i]) & (V0[i] <= enc.c_hi[i, k])), name
            dn, up = _lin(enc.a_lo[i, :, k], enc.a_hi[i, :, k], Z)
            if order == 1:
                rem = enc.Q[i, k] * nz**2
            else:
                ZZ = Z[:, None] * Z[None, :]
                Bl, Bh = enc.B_lo[i, :, :, k, None], enc.B_hi[i, :, :, k, None]
                dn = dn + np.where(ZZ > 0, Bl, Bh).__mul__(ZZ).sum((0, 1))
                up = up + np.where(ZZ > 0, Bh, Bl).__mul__(ZZ).sum((0, 1))
                rem = enc.R[i, k] * nz**3
            D = V[i] - V0[i]
            # the samples' own floating-point error (the models' bounds are exact ones)
            tol = 1e-13 * (1.0 + np.abs(V[i]) + np.abs(V0[i]))
            assert np.all(D <= up + rem + tol), (name, k, float(np.max(D - up - rem)))
            assert np.all(D >= dn - rem - tol), (name, k, float(np.max(dn - rem - D)))


def test_models_are_exact_on_affine_functions():
    x, t, z = _x()
    A = np.array([[1.0, -2.0, 0.5], [0.0, 3.0, 1.0]])
    F = ca.Function("f", [x], [ca.mtimes(ca.DM(A), z) + ca.vertcat(t, 0)])
    lo, hi, s = _boxes()
    for cls in (tm.BallTaylor, tm.SecondOrderTaylor):
        enc = cls(F, slice(1, 1 + N_Z)).evaluate(lo, hi, s)
        assert np.all(enc.ok)
        At = np.repeat(A[:, :, None], s.size, axis=2)
        assert np.all(enc.a_lo <= At) and np.all(At <= enc.a_hi)
        np.testing.assert_allclose(enc.a_lo, At, rtol=1e-15, atol=1e-300)
        np.testing.assert_allclose(enc.a_hi, At, rtol=1e-15, atol=1e-300)
        assert np.all((enc.Q if cls is tm.BallTaylor else enc.R) <= 1e-290)


def test_sign_rewrite_keeps_the_function_and_removes_the_sign_nodes():
    x, cases = _cases()
    rng = np.random.default_rng(2)
    X = rng.normal(size=(1 + N_Z, 500))
    for name in ("sign product", "sign of negation"):
        F = ca.Function("f", [x], [cases[name]])
        G = tm.rewrite_sign_products(F)
        ops = {G.instruction_id(k) for k in range(G.n_instructions())}
        assert ca.OP_SIGN not in ops, name
        np.testing.assert_allclose(np.asarray(G(X)), np.asarray(F(X)), rtol=1e-13, atol=1e-13)


def test_sign_without_its_argument_is_refused_where_the_range_holds_zero():
    x, t, z = _x()
    F = ca.Function("f", [x], [ca.sign(z[0] + t) * z[1]])
    lo = np.zeros((1 + N_Z, 2))
    lo[0] = [0.0, 1.0]
    hi = lo.copy()
    hi[0] = [0.5, 1.5]
    for cls in (tm.BallTaylor, tm.SecondOrderTaylor):
        enc = cls(F, slice(1, 1 + N_Z)).evaluate(lo, hi, np.array([0.1, 0.1]))
        # [0, 0.5] + z_0 crosses 0: refused; [1, 1.5] + z_0 > 0: sign = 1
        assert list(enc.ok) == [False, True]
        assert enc.a_lo[0, 1, 1] <= 1.0 <= enc.a_hi[0, 1, 1]
        assert enc.a_hi[0, 1, 1] - enc.a_lo[0, 1, 1] < 1e-15


def test_domain_violations_are_refused():
    x, t, z = _x()
    lo, hi, s = _boxes()
    for expr in (1.0 / (z[0] + t), ca.sqrt(z[0] + t), ca.log(z[1] + 0.5 + 0 * t)):
        F = ca.Function("f", [x], [expr])
        for cls in (tm.BallTaylor, tm.SecondOrderTaylor):
            enc = cls(F, slice(1, 1 + N_Z)).evaluate(lo, hi, s)
            if "log" not in str(expr):
                # t in [0, 0.2] and the ball reaches z_0 = -0.05: 0 is in the range at k = 0
                assert not enc.ok[0]
            else:  # z_1 + 0.5 in [0.45, 0.55] at k = 0
                assert enc.ok[0]
            assert not enc.ok[3]  # s = 1


@pytest.mark.parametrize("order", [1, 2])
def test_ratio_bounds_lie_above_sampled_ratios(order):
    """h(0, t) = 0: sup ||h|| / ||z|| over the ball against samples."""
    x, t, z = _x()
    h = ca.vertcat(
        z[0] * (2 + ca.sin(t)) + 3 * z[1] * ca.fabs(z[0] + z[2]) - z[2],
        ca.sin(z[1] + t) - ca.sin(t) + 4 * z[0] * z[2],
        ca.sign(z[1] + 0.2 * ca.cos(t)) * (z[1] + 0.2 * ca.cos(t)) - ca.fabs(0.2 * ca.cos(t)),
    )
    F = ca.Function("h", [x], [h])
    lo, hi, s = _boxes()
    if order == 1:
        enc = tm.BallTaylor(F, slice(1, 1 + N_Z)).evaluate(lo, hi, s)
        bound = tm.ratio_bounds(enc, s, interval_matrix_norm)
    else:
        enc = tm.SecondOrderTaylor(F, slice(1, 1 + N_Z)).evaluate(lo, hi, s)
        bound = tm.second_order_ratio_bounds(enc, s, interval_matrix_norm)
    rng = np.random.default_rng(7)
    for k in range(s.size):
        assert np.isfinite(bound[k])
        T, Z = _samples(rng, lo[0, k], hi[0, k], s[k])
        keep = np.linalg.norm(Z, axis=0) > 0
        T, Z = T[keep], Z[:, keep]
        H = np.asarray(F(np.vstack([T, Z])))
        ratio = np.linalg.norm(H, axis=0) / np.linalg.norm(Z, axis=0)
        assert ratio.max() <= bound[k], (k, ratio.max(), bound[k])
        # not vacuous: within a few times the sampled sup
        assert bound[k] <= 6 * ratio.max(), (k, ratio.max(), bound[k])
