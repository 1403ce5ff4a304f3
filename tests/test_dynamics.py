"""Tests of auvsym.model.vehicles.coefficients: M, C_RB, the hull, cross-flow and restoring terms,
n(nu, eta)."""

from __future__ import annotations

import copy
import dataclasses
from importlib import resources

import casadi as ca
import numpy as np
import pytest
import sympy as sp
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_sympy import sym_n, to_float

from auvsym.errors import ConfigError
from auvsym.model.vehicles import form_names, load_vehicle, vehicle_form
from auvsym.model.vehicles.coefficients import Vehicle, VehicleData

pytestmark = pytest.mark.unit

BUILTIN = resources.files("auvsym.model.vehicles") / "data" / "nps_auv.yaml"

# Check values of docs/vehicles/nps_auv.md, to the printed digits.
M_DIAGONAL = [6023.30, 9639.90, 23755.30, 4181.25, 50022.28, 20874.06]
M_EIG_RANGE = (4154.7, 50309.5)
NU_HELIX = [0.2, 0.0, 0.05, 0.0, 0.0, -0.1]
N_HELIX = [-20.08, -70.34, 78.72, 28.02, -140.53, -150.42]


@pytest.fixture(scope="module")
def veh() -> Vehicle:
    return load_vehicle("nps_auv")


@pytest.fixture(scope="module")
def skewed_path(tmp_path_factory):
    """A variant with W != B and every component of r_g, r_b nonzero (all of g(eta) active)."""
    data = yaml.safe_load(BUILTIN.read_text(encoding="utf-8"))
    data = copy.deepcopy(data)
    data["name"] = "nps_auv_skewed"
    data["constants"]["W"]["value"] = 54000.0
    data["constants"]["r_g"]["value"] = [0.02, -0.01, 0.061]
    data["constants"]["r_b"]["value"] = [-0.01, 0.015, -0.005]
    path = tmp_path_factory.mktemp("veh") / "skewed.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def skewed(skewed_path) -> Vehicle:
    return load_vehicle(skewed_path)


finite = st.floats(min_value=-3.0, max_value=3.0, allow_nan=False, allow_infinity=False)
six = st.lists(finite, min_size=6, max_size=6)


# ------------------------------------------------------------------------------ M
def test_mass_matrix_symmetric_positive_definite(veh):
    assert veh.M.shape == (6, 6)
    np.testing.assert_array_equal(veh.M, veh.M.T)
    assert np.all(np.linalg.eigvalsh(veh.M) > 0)
    np.testing.assert_allclose(veh.M, veh.M_RB + veh.M_A, rtol=1e-14, atol=1e-9)


def test_mass_matrix_diagonal_check_value(veh):
    diag = np.diag(veh.M)
    assert np.max(np.abs(diag - M_DIAGONAL)) <= 0.005, f"diag(M) = {diag}"


def test_mass_matrix_eigenvalue_check_value(veh):
    eig = np.linalg.eigvalsh(veh.M)
    assert round(veh.m_low, 1) == M_EIG_RANGE[0], veh.m_low
    assert round(veh.m_high, 1) == M_EIG_RANGE[1], veh.m_high
    assert veh.m_low == pytest.approx(eig[0]) and veh.m_high == pytest.approx(eig[-1])
    lo, hi = M_EIG_RANGE
    assert np.all((eig >= lo - 0.05) & (eig <= hi + 0.05)), eig


def test_rigid_body_mass_from_weight_and_inertia(veh):
    assert veh.mass == pytest.approx(53400.0 / 9.81)
    assert veh.mass == pytest.approx(5443.425, abs=5e-4)
    np.testing.assert_allclose(veh.M_RB[:3, :3], veh.mass * np.eye(3))
    inertia = veh.M_RB[3:, 3:]
    np.testing.assert_allclose(np.diag(inertia), [2038.0, 13587.0, 13587.0])
    off = inertia[~np.eye(3, dtype=bool)]
    np.testing.assert_allclose(off, 13.58)  # I_o off-diagonals are -Ixy = +13.58
    # m S(r_g) couples surge to pitch and sway to roll: z_g = 0.061 m
    assert veh.M_RB[0, 4] == pytest.approx(veh.mass * 0.061)
    assert veh.M_RB[1, 3] == pytest.approx(-veh.mass * 0.061)


def test_mass_matrices_are_read_only(veh):
    for name in ("M", "M_RB", "M_A"):
        with pytest.raises(ValueError):
            getattr(veh, name)[0, 0] = 1.0


# ------------------------------------------------------------------------------ C_RB
@settings(deadline=None, max_examples=60)
@given(nu=six)
def test_C_RB_is_skew_symmetric_and_does_no_work(veh, nu):
    C = veh.C_RB(nu)
    scale = np.max(np.abs(veh.M_RB)) * max(1.0, float(np.dot(nu, nu)))
    np.testing.assert_allclose(C, -C.T, atol=1e-12 * scale)
    assert abs(np.asarray(nu) @ C @ np.asarray(nu)) <= 1e-12 * scale


def test_C_RB_expr_symbolic_matches_numeric(veh):
    nu = ca.MX.sym("nu", 6)
    f = ca.Function("c", [nu], [veh.C_RB_expr(nu)])
    x = np.random.default_rng(3).normal(size=6)
    np.testing.assert_allclose(np.asarray(f(ca.DM(x))), veh.C_RB(x), rtol=1e-14, atol=1e-12)


# ------------------------------------------------------------------------------ n
def test_n_check_value_helix(veh):
    n = veh.n(NU_HELIX, np.zeros(6))
    assert n.shape == (6,)
    assert np.max(np.abs(n - N_HELIX)) <= 0.005, f"n = {n}, expected {N_HELIX}"


def test_n_is_sum_of_its_parts(veh):
    rng = np.random.default_rng(7)
    nu, eta = rng.normal(size=6), rng.normal(size=6)
    parts = (
        np.asarray(veh.C_RB_expr(nu) @ ca.DM(nu)).ravel()
        - np.asarray(veh.hull_expr(nu)).ravel()
        - np.asarray(veh.crossflow_expr(nu)).ravel()
        + np.asarray(veh.restoring_expr(eta)).ravel()
    )
    np.testing.assert_allclose(veh.n(nu, eta), parts, rtol=1e-12, atol=1e-9)


def test_n_function_interface(veh):
    f = veh.n_function
    assert isinstance(f, ca.Function)
    assert f.name() == "n"
    assert f.name_in() == ["nu", "eta"] and f.name_out() == ["n"]
    assert f.size_in(0) == (6, 1) and f.size_in(1) == (6, 1) and f.size_out(0) == (6, 1)
    assert f.is_a("SXFunction")
    assert veh.n_function is f  # built once


def test_n_function_sx_and_mx_builds_agree(veh):
    nu, eta = ca.MX.sym("nu", 6), ca.MX.sym("eta", 6)
    f_mx = ca.Function("n_mx", [nu, eta], [veh.n_expr(nu, eta)])
    assert f_mx.is_a("MXFunction")
    rng = np.random.default_rng(11)
    for _ in range(20):
        x, y = rng.normal(size=6), rng.uniform(-1.2, 1.2, size=6)
        a = np.asarray(veh.n_function(ca.DM(x), ca.DM(y))).ravel()
        b = np.asarray(f_mx(ca.DM(x), ca.DM(y))).ravel()
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)


def test_symbols_are_per_instance():
    a, b = load_vehicle("nps_auv"), load_vehicle("nps_auv")
    names_a = {s.name() for i in range(2) for s in ca.symvar(a.n_function.sx_in(i))}
    names_b = {s.name() for i in range(2) for s in ca.symvar(b.n_function.sx_in(i))}
    assert names_a.isdisjoint(names_b), (names_a, names_b)


def _jacobian_at(veh, nu0, eta0) -> np.ndarray:
    nu, eta = ca.SX.sym("nu", 6), ca.SX.sym("eta", 6)
    jac = ca.Function("dn_dnu", [nu, eta], [ca.jacobian(veh.n_expr(nu, eta), nu)])
    return np.asarray(jac(ca.DM(nu0), ca.DM(eta0)))


@pytest.mark.parametrize("eta0", [np.zeros(6), [1.0, -2.0, 3.0, 0.3, -0.4, 1.0]])
def test_jacobian_finite_at_rest(veh, eta0):
    J = _jacobian_at(veh, np.zeros(6), eta0)
    assert J.shape == (6, 6)
    assert np.all(np.isfinite(J)), J


def test_regularisation_is_what_keeps_the_jacobian_finite(veh):
    data = VehicleData(
        name="unregularised",
        description="",
        sources=(),
        constants={**veh.constants, "eps_cf": 0.0},
        added_mass=veh.added_mass_terms,
        hull_terms=veh.hull_terms,
    )
    J = _jacobian_at(Vehicle(data), np.zeros(6), np.zeros(6))
    assert not np.all(np.isfinite(J))


def test_hull_resistance_opposes_surge(veh):
    for u in (-1.5, 1.5):
        x_force = float(np.asarray(veh.hull_expr([u, 0, 0, 0, 0, 0]))[0, 0])
        assert np.sign(x_force) == -np.sign(u)
        r2 = 0.5 * 1025.0 * 5.3**2
        assert x_force == pytest.approx(-0.00385 * r2 * u * abs(u))


def test_signed_terms_keep_their_sign(veh):
    term = next(t for t in veh.hull_terms if t.name == "Zwn")
    assert (term.sign, term.value, term.coefficient) == (-1, -5.1e-3, 5.1e-3)
    # heave force of pure u, w: r2 (Zw - Zwn) u w, with Zw = -0.3, Zwn = -5.1e-3
    u, w = 1.3, 0.2
    z = float(np.asarray(veh.hull_expr([u, 0, w, 0, 0, 0]))[2, 0])
    r2 = 0.5 * 1025.0 * 5.3**2
    assert z == pytest.approx(r2 * (-0.3 + 5.1e-3) * u * w)


def test_crossflow_stations(veh):
    x, w = veh.crossflow_stations()
    assert len(x) == 11
    assert x[0] == pytest.approx(-2.65) and x[-1] == pytest.approx(2.65)
    assert w.sum() == pytest.approx(5.3)


def test_crossflow_pure_sway_closed_form(veh):
    # pure sway: v_x = v everywhere, the strip integral is exact: -1/2 rho Cdy Hx L v |v|
    v = 0.7
    cf = np.asarray(veh.crossflow_expr([0, v, 0, 0, 0, 0])).ravel()
    expected = -0.5 * 1025.0 * 0.5 * 0.53 * 5.3 * v * np.sqrt(v**2 + 1e-8)
    assert cf[1] == pytest.approx(expected, rel=1e-12)
    assert cf[5] == pytest.approx(0.0, abs=1e-9)  # symmetric stations: no yaw moment


def _restoring_closed_form(W, B, rg, rb, eta):
    """Fossen 2011 (4.6), written out by hand."""
    phi, theta = eta[3], eta[4]
    xg, yg, zg = rg
    xb, yb, zb = rb
    s, c = np.sin, np.cos
    return np.array(
        [
            (W - B) * s(theta),
            -(W - B) * c(theta) * s(phi),
            -(W - B) * c(theta) * c(phi),
            -(yg * W - yb * B) * c(theta) * c(phi) + (zg * W - zb * B) * c(theta) * s(phi),
            (zg * W - zb * B) * s(theta) + (xg * W - xb * B) * c(theta) * c(phi),
            -(xg * W - xb * B) * c(theta) * s(phi) - (yg * W - yb * B) * s(theta),
        ]
    )


@settings(deadline=None, max_examples=40)
@given(eta=six)
def test_restoring_against_closed_form(veh, skewed, eta):
    for v in (veh, skewed):
        got = np.asarray(v.restoring_expr(eta)).ravel()
        want = _restoring_closed_form(v.W, v.B, v.r_g, v.r_b, eta)
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-9)


def test_restoring_upright_builtin(veh):
    # W = B, r_b = 0, z_g = 0.061 m: only a righting moment in roll and pitch
    g = np.asarray(veh.restoring_expr([0, 0, 0, 0.1, 0, 0])).ravel()
    np.testing.assert_allclose(g[:3], 0.0, atol=1e-9)
    assert g[3] == pytest.approx(0.061 * 53400.0 * np.sin(0.1))


@pytest.mark.parametrize("which", ["builtin", "skewed"])
@pytest.mark.parametrize("seed", range(6))
def test_sympy_reference_agrees(veh, skewed, skewed_path, which, seed):
    v, path = (veh, str(BUILTIN)) if which == "builtin" else (skewed, str(skewed_path))
    rng = np.random.default_rng(100 + seed)
    nu = rng.normal(scale=[1.5, 0.5, 0.5, 0.3, 0.3, 0.3])
    eta = rng.uniform(-1.4, 1.4, size=6)
    if seed == 0:
        nu[0] = -abs(nu[0])  # the u abs(u) branch
    ref = np.array(to_float(sym_n([sp.Float(x) for x in nu], [sp.Float(x) for x in eta], path)))
    got = v.n(nu, eta)
    err = np.linalg.norm(got - ref.ravel())
    assert err <= 1e-9 * max(1.0, np.linalg.norm(ref)), f"|diff| = {err:.3e}, ref = {ref.ravel()}"


def test_sympy_reference_check_value():
    ref = np.array(to_float(sym_n(NU_HELIX, [0] * 6, str(BUILTIN)))).ravel()
    assert np.max(np.abs(ref - N_HELIX)) <= 0.005, ref


# ------------------------------------------------------------------------------ inputs, API
@pytest.mark.parametrize(
    "nu, eta, name",
    [
        (np.zeros(5), np.zeros(6), "nu"),
        (np.zeros(6), np.zeros((2, 3)), "eta"),
        ([0, 0, np.nan, 0, 0, 0], np.zeros(6), "nu"),
        (np.zeros(6), [0, 0, 0, np.inf, 0, 0], "eta"),
    ],
)
def test_n_refuses_bad_arguments(veh, nu, eta, name):
    with pytest.raises(ConfigError, match=f"`{name}`"):
        veh.n(nu, eta)


def test_n_expr_of_numbers_is_a_DM(veh):
    out = veh.n_expr(NU_HELIX, np.zeros(6))
    assert isinstance(out, ca.DM) and out.shape == (6, 1)
    np.testing.assert_allclose(np.asarray(out).ravel(), veh.n(NU_HELIX, np.zeros(6)))


def test_model_form_registry(veh):
    assert form_names() == ["derivatives", "fossen", "linear"]
    assert isinstance(veh, Vehicle) and veh.model_form == "derivatives"
    assert vehicle_form("derivatives").build.__module__.endswith("coefficients_file")
    with pytest.raises(ConfigError, match="expected one of derivatives, fossen, linear"):
        vehicle_form("matrices")


def test_summary_and_flags(veh):
    s = veh.summary()
    assert s["name"] == "nps_auv"
    assert s["mass"] == pytest.approx(5443.425, abs=5e-4)
    assert s["L"] == 5.3
    assert s["n_hull_terms"] == len(veh.hull_terms) == 58
    assert len(s["M_eigenvalues"]) == 6 and s["m_low"] == veh.m_low
    assert s["source"].startswith("smith1978")
    assert veh.has_matrices is False
    assert isinstance(veh.constants["L"], float) and veh.constants["r_g"] == (0.0, 0.0, 0.061)


def test_vehicle_data_is_frozen(veh):
    data = VehicleData("x", "", (), dict(veh.constants), veh.added_mass_terms, veh.hull_terms)
    with pytest.raises(dataclasses.FrozenInstanceError):
        data.name = "y"  # type: ignore[misc]
