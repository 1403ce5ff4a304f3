"""The `fossen` model form and the built-in BlueROV2 Heavy.

The reference values are computed here, from the formulas of Fossen 2021 (sections 3.3, 4.1,
6.3, 10.3) written out with NumPy, and from the paper's numbers typed in below; nothing of
auvsym's model code is used for a reference.
"""

from __future__ import annotations

import copy
from importlib import resources

import casadi as ca
import numpy as np
import pytest
import yaml
from helpers import ROOT

from auvsym.errors import ConfigError, ModelError
from auvsym.model.actuation import ThrusterSet, allocation_matrix_of, thrusters_of
from auvsym.model.vehicles import load_vehicle, vehicle_from_mapping
from auvsym.model.vehicles.fossen import FossenVehicle
from auvsym.model.vehicles.registry import VehicleModel

pytestmark = pytest.mark.unit

FILE = resources.files("auvsym.model.vehicles") / "data" / "bluerov2_heavy.yaml"
BASE = yaml.safe_load(FILE.read_text(encoding="utf-8"))

# von Benzon et al. 2022, Table A1, Heavy configuration (typed from the task brief)
PAPER = {
    "m": 13.5, "V": 0.0134, "rho": 1000.0, "g": 9.82,
    "r_g": [0.0, 0.0, 0.0], "r_b": [0.0, 0.0, -0.01],
    "I": [0.26, 0.23, 0.37],
    "added": [6.36, 7.12, 18.68, 0.189, 0.135, 0.222],
    "d_lin": [13.7, 0.0, 33.0, 0.0, 0.8, 0.0],
    "d_quad": [141.0, 217.0, 190.0, 1.19, 0.47, 1.5],
}


# ------------------------------------------------------------------ independent reference
def S(a):
    """Cross-product matrix: S(a) b = a x b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


class Reference:
    """Fossen's model written out with NumPy from the formulas."""

    def __init__(self, m, I_o, r_g, r_b, added, d_lin, d_quad, rho, g, V):
        self.m, self.I_o = m, np.asarray(I_o, float)
        self.r_g, self.r_b = np.asarray(r_g, float), np.asarray(r_b, float)
        self.MA = np.diag(added) if np.ndim(added) == 1 else np.asarray(added, float)
        self.dl, self.dq = np.asarray(d_lin, float), np.asarray(d_quad, float)
        self.W, self.B = m * g, rho * g * V
        self.MRB = np.block([[m * np.eye(3), -m * S(self.r_g)], [m * S(self.r_g), self.I_o]])
        self.M = self.MRB + self.MA

    @staticmethod
    def C_matrix(Mm, nu):
        a = Mm[:3, :3] @ nu[:3] + Mm[:3, 3:] @ nu[3:]
        b = Mm[3:, :3] @ nu[:3] + Mm[3:, 3:] @ nu[3:]
        return np.block([[np.zeros((3, 3)), -S(a)], [-S(a), -S(b)]])

    def C_RB_nu(self, nu):
        """Newton-Euler about CO: [m w x (v + w x r_g); w x I_o w + m r_g x (w x v)]."""
        v, w = nu[:3], nu[3:]
        f = self.m * np.cross(w, v + np.cross(w, self.r_g))
        t = np.cross(w, self.I_o @ w) + self.m * np.cross(self.r_g, np.cross(w, v))
        return np.concatenate([f, t])

    def C_A_nu(self, nu):
        """Kirchhoff: with [p; h] = M_A nu: [w x p; v x p + w x h]."""
        v, w = nu[:3], nu[3:]
        ph = self.MA @ nu
        p, h = ph[:3], ph[3:]
        return np.concatenate([np.cross(w, p), np.cross(v, p) + np.cross(w, h)])

    def D(self, nu):
        return np.diag(self.dl + self.dq * np.abs(nu))

    def g(self, eta):
        W, B = self.W, self.B
        (xg, yg, zg), (xb, yb, zb) = self.r_g, self.r_b
        ph, th = eta[3], eta[4]
        sp, cp, st, ct = np.sin(ph), np.cos(ph), np.sin(th), np.cos(th)
        return np.array([
            (W - B) * st,
            -(W - B) * ct * sp,
            -(W - B) * ct * cp,
            -(yg * W - yb * B) * ct * cp + (zg * W - zb * B) * ct * sp,
            (zg * W - zb * B) * st + (xg * W - xb * B) * ct * cp,
            -(xg * W - xb * B) * ct * sp - (yg * W - yb * B) * st,
        ])

    def n(self, nu, eta):
        return self.C_RB_nu(nu) + self.C_A_nu(nu) + self.D(nu) @ nu + self.g(eta)


REF = Reference(PAPER["m"], np.diag(PAPER["I"]), PAPER["r_g"], PAPER["r_b"], PAPER["added"],
                PAPER["d_lin"], PAPER["d_quad"], PAPER["rho"], PAPER["g"], PAPER["V"])
RNG = np.random.default_rng(20221205)
NUS = [RNG.normal(scale=[1, 1, 1, 2, 2, 2]) for _ in range(25)] + [np.zeros(6)]
ETAS = [np.concatenate([RNG.normal(size=3), RNG.uniform(-1.2, 1.2, size=3)]) for _ in range(25)]


@pytest.fixture(scope="module")
def rov() -> FossenVehicle:
    v = load_vehicle("bluerov2_heavy")
    assert isinstance(v, FossenVehicle)
    return v


def _write(tmp_path, data, name="vehicle.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


# ------------------------------------------------------------------ the data
def test_file_numbers_are_the_papers():
    assert BASE["model_form"] == "fossen"
    assert BASE["mass"]["value"] == PAPER["m"] and BASE["mass"]["unit"] == "kg"
    assert BASE["volume"]["value"] == PAPER["V"] and BASE["volume"]["unit"] == "m^3"
    assert BASE["density"]["value"] == PAPER["rho"] and BASE["gravity"]["value"] == PAPER["g"]
    assert BASE["r_g"]["value"] == PAPER["r_g"] and BASE["r_b"]["value"] == PAPER["r_b"]
    assert BASE["inertia"]["value"] == PAPER["I"]
    assert BASE["added_mass"]["value"] == PAPER["added"]
    assert BASE["damping"]["linear"]["value"] == PAPER["d_lin"]
    assert BASE["damping"]["quadratic"]["value"] == PAPER["d_quad"]


def test_every_number_has_a_unit_and_a_known_source():
    keys = {s["key"] for s in BASE["sources"]}
    entries = [BASE[k] for k in ("mass", "gravity", "density", "volume", "r_g", "r_b",
                                 "inertia", "added_mass")]
    entries += [BASE["damping"]["linear"], BASE["damping"]["quadratic"],
                BASE["thrusters"]["supply_voltage"]]
    for e in entries:
        assert e["unit"] and e["source"] in keys
    t = BASE["thrusters"]
    assert t["geometry_source"] in keys and t["limits_source"] in keys
    assert t["units"] == {"position": "m", "limits": "N", "time_constant": "s"}


def test_loaded_by_name_and_protocol(rov):
    assert isinstance(rov, VehicleModel)
    assert rov.model_form == "fossen" and rov.has_matrices is True
    assert rov.name == "bluerov2_heavy" and "BlueROV2 Heavy" in rov.description
    assert rov.mass == 13.5
    with resources.as_file(FILE) as path:
        np.testing.assert_array_equal(load_vehicle(path).M, rov.M)


# ------------------------------------------------------------------ M
def test_M_against_reference_and_spd(rov):
    np.testing.assert_allclose(rov.M_RB, REF.MRB, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rov.M_A, REF.MA, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rov.M, REF.M, rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.diag(rov.M), [19.86, 20.62, 32.18, 0.449, 0.365, 0.592],
                               rtol=1e-12)
    np.testing.assert_array_equal(rov.M, rov.M.T)
    eig = np.linalg.eigvalsh(rov.M)
    assert eig.min() > 0
    assert rov.m_low == pytest.approx(eig.min()) and rov.m_high == pytest.approx(eig.max())
    np.linalg.cholesky(rov.M)


# ------------------------------------------------------------------ C
@pytest.mark.parametrize("k", range(len(NUS)))
def test_C_against_reference(rov, k):
    nu = NUS[k]
    np.testing.assert_allclose(rov.C_RB(nu), Reference.C_matrix(REF.MRB, nu), atol=1e-12)
    np.testing.assert_allclose(rov.C_A(nu), Reference.C_matrix(REF.MA, nu), atol=1e-12)
    np.testing.assert_allclose(rov.C(nu), rov.C_RB(nu) + rov.C_A(nu), atol=1e-12)
    # the matrices times nu against the vector forms (Newton-Euler, Kirchhoff)
    np.testing.assert_allclose(rov.C_RB(nu) @ nu, REF.C_RB_nu(nu), atol=1e-12)
    np.testing.assert_allclose(rov.C_A(nu) @ nu, REF.C_A_nu(nu), atol=1e-12)


@pytest.mark.parametrize("k", range(len(NUS)))
def test_C_skew_and_power_free(rov, k):
    nu = NUS[k]
    for C in (rov.C(nu), rov.C_RB(nu), rov.C_A(nu)):
        np.testing.assert_array_equal(C, -C.T)
        scale = np.linalg.norm(C) * nu @ nu
        assert abs(nu @ C @ nu) <= 1e-12 * max(scale, 1e-300)


def test_C_rb_with_offset_cg_and_products_of_inertia(tmp_path):
    """Newton-Euler about CO with r_g != 0 and a full inertia tensor and full M_A."""
    data = copy.deepcopy(BASE)
    I_o = [[0.26, -0.01, 0.02], [-0.01, 0.23, -0.015], [0.02, -0.015, 0.37]]
    r_g = [0.01, -0.02, 0.03]
    A = np.diag(PAPER["added"])
    A[1, 5] = A[5, 1] = 0.3  # Yrdot-like coupling
    A[2, 4] = A[4, 2] = -0.4
    data["inertia"]["value"] = I_o
    data["r_g"]["value"] = r_g
    data["added_mass"]["value"] = A.tolist()
    data["added_mass"]["unit"] = "kg, kg m, kg m^2"
    v = load_vehicle(_write(tmp_path, data))
    ref = Reference(PAPER["m"], I_o, r_g, PAPER["r_b"], A, PAPER["d_lin"], PAPER["d_quad"],
                    PAPER["rho"], PAPER["g"], PAPER["V"])
    np.testing.assert_allclose(v.M, ref.M, atol=1e-14)
    for nu, eta in zip(NUS, ETAS, strict=False):
        np.testing.assert_allclose(v.C_RB(nu) @ nu, ref.C_RB_nu(nu), atol=1e-12)
        np.testing.assert_allclose(v.C_A(nu) @ nu, ref.C_A_nu(nu), atol=1e-12)
        np.testing.assert_allclose(v.n(nu, eta), ref.n(nu, eta), atol=1e-11)
        C = v.C(nu)
        np.testing.assert_allclose(C, -C.T, atol=1e-15)
        assert abs(nu @ C @ nu) <= 1e-12 * max(np.linalg.norm(C) * nu @ nu, 1e-300)


# ------------------------------------------------------------------ D
@pytest.mark.parametrize("k", range(len(NUS)))
def test_D_against_reference_and_dissipative(rov, k):
    nu = NUS[k]
    D = rov.D(nu)
    np.testing.assert_allclose(D, REF.D(nu), rtol=1e-15, atol=0)
    assert nu @ D @ nu >= 0
    assert np.all(np.diag(D) >= 0) and np.count_nonzero(D - np.diag(np.diag(D))) == 0


def test_D_opposes_motion_in_every_axis(rov):
    for i in range(6):
        for s in (-0.7, 0.4):
            nu = np.zeros(6)
            nu[i] = s
            force = rov.D(nu) @ nu  # on the left-hand side: the damping force is -D nu
            assert np.sign(force[i]) == np.sign(s)


def test_D_nu_is_c1_at_zero_and_fabs_kink_documented(rov):
    """d(D(nu) nu)/dnu = diag(d_l + 2 d_q |nu|): continuous, equal to diag(d_l) at 0."""
    nu = ca.SX.sym("nu", 6)
    J = ca.Function("J", [nu], [ca.jacobian(ca.mtimes(rov.D_expr(nu), nu), nu)])
    np.testing.assert_allclose(np.asarray(J(np.zeros(6))), np.diag(PAPER["d_lin"]))
    x = np.array([0.2, -0.3, 0.1, -0.5, 0.4, 0.6])
    np.testing.assert_allclose(np.asarray(J(x)),
                               np.diag(REF.dl + 2 * REF.dq * np.abs(x)), rtol=1e-13)
    import auvsym.model.vehicles.fossen as module

    assert "fabs" in module.__doc__ and "not differentiable" in module.__doc__


# ------------------------------------------------------------------ g
def test_g_at_rest_and_its_sign(rov):
    W, B = 13.5 * 9.82, 1000.0 * 9.82 * 0.0134
    assert rov.W == pytest.approx(W, rel=1e-15) and rov.B == pytest.approx(B, rel=1e-15)
    g0 = rov.g(np.zeros(6))
    np.testing.assert_allclose(g0, [0, 0, -(W - B), 0, 0, 0], atol=1e-14)
    # W - B = 0.982 N > 0: the force on the vehicle, -g_z, is +0.982 N along +z (down, NED)
    assert W - B == pytest.approx(0.982, abs=1e-9) and -g0[2] > 0


def test_net_buoyancy_pushes_up(tmp_path):
    data = copy.deepcopy(BASE)
    data["volume"]["value"] = 0.0140  # B = 137.48 N > W
    v = load_vehicle(_write(tmp_path, data))
    assert v.B > v.W
    force_z = -v.g(np.zeros(6))[2]
    assert force_z == pytest.approx(v.W - v.B) and force_z < 0  # negative z: upward


@pytest.mark.parametrize("k", range(len(ETAS)))
def test_g_against_reference(rov, k):
    np.testing.assert_allclose(rov.g(ETAS[k]), REF.g(ETAS[k]), atol=1e-13)


def test_restoring_moments_are_stabilising(rov):
    """r_b above r_g: a positive roll or pitch gives a restoring moment -g of the other sign."""
    for i in (3, 4):
        eta = np.zeros(6)
        eta[i] = 0.2
        moment = -rov.g(eta)[i]
        assert moment < 0
        assert moment == pytest.approx(-0.01 * rov.B * np.sin(0.2), rel=1e-12)


# ------------------------------------------------------------------ n and its forms
@pytest.mark.parametrize("k", range(len(ETAS)))
def test_n_against_reference(rov, k):
    nu, eta = NUS[k], ETAS[k]
    np.testing.assert_allclose(rov.n(nu, eta), REF.n(nu, eta), atol=1e-11)
    np.testing.assert_allclose(rov.n(nu, eta),
                               rov.C(nu) @ nu + rov.D(nu) @ nu + rov.g(eta), atol=1e-12)


def test_n_relative(rov):
    for nu, eta in zip(NUS, ETAS, strict=False):
        np.testing.assert_allclose(rov.n_relative(nu, nu, eta), rov.n(nu, eta), atol=1e-12)
        nu_c = np.concatenate([RNG.normal(scale=0.3, size=3), np.zeros(3)])
        nu_r = nu - nu_c
        expected = REF.C_RB_nu(nu) + REF.C_A_nu(nu_r) + REF.D(nu_r) @ nu_r + REF.g(eta)
        np.testing.assert_allclose(rov.n_relative(nu, nu_r, eta), expected, atol=1e-11)


def test_functions_and_symbol_kinds(rov):
    nu, eta = NUS[3], ETAS[3]
    f = rov.n_function
    assert f.name_in() == ["nu", "eta"] and f.size1_out(0) == 6
    np.testing.assert_allclose(np.asarray(f(nu, eta)).ravel(), rov.n(nu, eta), atol=1e-14)
    for kind in (ca.SX, ca.MX):
        x, e = kind.sym("x", 6), kind.sym("e", 6)
        F = ca.Function("F", [x, e], [rov.n_expr(x, e), rov.n_relative_expr(x, x, e)])
        a, b = F(nu, eta)
        np.testing.assert_allclose(np.asarray(a).ravel(), rov.n(nu, eta), atol=1e-12)
        np.testing.assert_allclose(np.asarray(b).ravel(), rov.n(nu, eta), atol=1e-12)
    for name, fn, arg in (("C", rov.C_function, nu), ("C_RB", rov.C_RB_function, nu),
                          ("C_A", rov.C_A_function, nu), ("D", rov.D_function, nu),
                          ("g", rov.g_function, eta)):
        assert isinstance(fn, ca.Function) and fn.name() == name
        np.testing.assert_allclose(np.asarray(fn(arg)).squeeze(),
                                   getattr(rov, name)(arg).squeeze(), atol=1e-14)
    assert isinstance(rov.n_expr(nu, eta), ca.DM)
    assert rov.n_relative_function.name_in() == ["nu", "nu_r", "eta"]


def test_two_instances_do_not_share_symbols():
    a, b = load_vehicle("bluerov2_heavy"), load_vehicle("bluerov2_heavy")
    assert a.n_function.name_in() == b.n_function.name_in()
    assert str(a.n_function.sx_in(0)) != str(b.n_function.sx_in(0))


@pytest.mark.parametrize("bad", [np.zeros(5), np.full(6, np.nan)])
def test_numeric_calls_refuse_bad_arguments(rov, bad):
    with pytest.raises(ConfigError, match="`nu`"):
        rov.n(bad, np.zeros(6))
    with pytest.raises(ConfigError, match="`eta`"):
        rov.g(bad)


def test_summary(rov):
    s = rov.summary()
    assert s["model_form"] == "fossen" and s["mass"] == 13.5 and s["has_matrices"] is True
    assert s["n_thrusters"] == 8 and s["allocation_rank"] == 6
    assert s["source"].startswith("vonbenzon2022")
    assert s["W"] == pytest.approx(132.57) and s["B"] == pytest.approx(131.588)


# ------------------------------------------------------------------ thrusters in the file
def test_thrusters_and_allocation_matrix(rov):
    t = rov.thrusters
    assert isinstance(t, ThrusterSet) and t.n == 8 and t.names[0] == "T1"
    assert thrusters_of(rov) is t and allocation_matrix_of(rov) is rov.allocation_matrix
    s = 1 / np.sqrt(2)
    pos = np.array([[0.156, 0.111, 0.085], [0.156, -0.111, 0.085], [-0.156, 0.111, 0.085],
                    [-0.156, -0.111, 0.085], [0.12, 0.218, 0], [0.12, -0.218, 0],
                    [-0.12, 0.218, 0], [-0.12, -0.218, 0]])
    dirs = np.array([[s, -s, 0], [s, s, 0], [-s, -s, 0], [-s, s, 0]] + [[0, 0, -1]] * 4)
    np.testing.assert_allclose(t.positions, pos, atol=0)
    np.testing.assert_allclose(t.directions, dirs, atol=1e-15)
    B = np.zeros((6, 8))
    for i in range(8):  # column by hand: [d; r x d]
        r, d = pos[i], dirs[i]
        B[:, i] = [*d, r[1] * d[2] - r[2] * d[1], r[2] * d[0] - r[0] * d[2],
                   r[0] * d[1] - r[1] * d[0]]
    np.testing.assert_allclose(rov.allocation_matrix, B, atol=1e-15)
    assert np.linalg.matrix_rank(B) == 6
    np.testing.assert_array_equal(t.u_min, np.full(8, -40.2))
    np.testing.assert_array_equal(t.u_max, np.full(8, 51.5))
    np.testing.assert_array_equal(t.time_constants, np.zeros(8))
    assert t.supply_voltage == 16.0 and not t.has_dynamics.any()
    with pytest.raises(ValueError):
        t.u_max[0] = 100.0  # read-only


def test_condition_number_is_the_documented_one(rov):
    cond = np.linalg.cond(rov.allocation_matrix)
    assert cond == pytest.approx(8.3643, abs=5e-5)
    assert rov.summary()["allocation_condition"] == pytest.approx(cond, rel=1e-12)
    page = (ROOT / "docs/vehicles/bluerov2_heavy.md").read_text(encoding="utf-8")
    assert f"{cond:.4f}" in page


def test_vehicle_without_thrusters(tmp_path):
    data = copy.deepcopy(BASE)
    del data["thrusters"]
    v = load_vehicle(_write(tmp_path, data))
    assert v.thrusters is None and v.allocation_matrix is None
    assert thrusters_of(v) is None and allocation_matrix_of(v) is None
    assert "allocation_rank" not in v.summary() and v.summary()["n_thrusters"] == 0
    for other in ("nps_auv",):  # other forms need no change
        assert thrusters_of(load_vehicle(other)) is None


def test_time_constant_and_direction_normalisation(tmp_path):
    data = copy.deepcopy(BASE)
    data["thrusters"]["entries"][0]["time_constant"] = 0.05
    data["thrusters"]["entries"][0]["direction"] = [3, -3, 0]
    v = load_vehicle(_write(tmp_path, data))
    assert v.thrusters.time_constants[0] == 0.05 and v.thrusters.has_dynamics[0]
    np.testing.assert_allclose(v.thrusters.directions[0], [2**-0.5, -(2**-0.5), 0], atol=1e-15)


# ------------------------------------------------------------------ refused files
def _set(data, path, value):
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value


_DELETE = object()


@pytest.mark.parametrize("path, value, fragment", [
    (("added_mass", "value", 0), -6.36, "added_mass.value: expected non-negative magnitudes"),
    (("damping", "quadratic", "value", 1), -217.0, "damping.quadratic.value: expected non-neg"),
    (("damping", "linear", "value"), [1.0] * 5, "damping.linear.value: expected 6 numbers"),
    (("mass", "unit"), "g", "mass.unit: expected `kg`"),
    (("damping", "linear", "unit", 3), "N s/m", "damping.linear.unit: expected"),
    (("volume", "value"), 0.0, "volume.value: expected a positive number"),
    (("mass", "source"), "benzon", "mass.source: unknown source `benzon`"),
    (("inertia", "value"), [0.26, -0.23, 0.37], "inertia.value: the inertia tensor must be"),
    (("added_mass", "value"), [[1.0] * 6] * 5, "added_mass.value: expected 6 magnitudes"),
    (("thrusters", "entries", 1, "name"), "T1", "thrusters.entries[1].name: `T1` is already"),
    (("thrusters", "entries", 0, "limits"), [51.5, -40.2], "thrusters.entries[0].limits"),
    (("thrusters", "entries", 0, "direction"), [0, 0, 0], "entries[0].direction: expected a"),
    (("thrusters", "entries", 0, "time_constant"), -1.0, "entries[0].time_constant"),
    (("thrusters", "supply_voltage", "unit"), "mV", "supply_voltage.unit: expected `V`"),
    (("thrusters", "units", "limits"), "kgf", "thrusters.units.limits"),
    (("thrusters", "colour"), "blue", "unknown key `colour`"),
    (("r_b",), _DELETE, "r_b"),
])
def test_refused(path, value, fragment):
    data = copy.deepcopy(BASE)
    _set(data, path, value)
    with pytest.raises(ConfigError) as info:
        vehicle_from_mapping(data, where="rov.yaml")
    assert fragment in str(info.value) and str(info.value).startswith("rov.yaml")


def test_full_added_mass_must_be_symmetric_and_psd():
    data = copy.deepcopy(BASE)
    A = np.diag(PAPER["added"])
    A[0, 1] = 0.5
    data["added_mass"]["value"] = A.tolist()
    data["added_mass"]["unit"] = "kg, kg m, kg m^2"
    with pytest.raises(ConfigError, match="must be symmetric"):
        vehicle_from_mapping(data, where="rov.yaml")
    A = np.diag(PAPER["added"])
    A[0, 1] = A[1, 0] = 50.0  # indefinite
    data["added_mass"]["value"] = A.tolist()
    with pytest.raises(ConfigError, match="positive semidefinite"):
        vehicle_from_mapping(data, where="rov.yaml")
    data["added_mass"]["value"] = np.diag(PAPER["added"]).tolist()
    v = vehicle_from_mapping(data, where="rov.yaml")  # the full form of the same M_A
    np.testing.assert_array_equal(v.M_A, np.diag(PAPER["added"]))


def test_not_positive_definite_M_is_a_model_error():
    from auvsym.model.vehicles.fossen import FossenData

    d = FossenData(name="x", description="", mass=1.0, gravity=9.81, density=1000.0,
                   volume=1e-3, r_g=np.array([0.0, 0.0, 2.0]), r_b=np.zeros(3),
                   inertia=np.eye(3) * 0.01, added_mass=np.zeros((6, 6)),
                   damping_linear=np.zeros(6), damping_quadratic=np.zeros(6))
    with pytest.raises(ModelError, match="not positive definite"):
        FossenVehicle(d)
