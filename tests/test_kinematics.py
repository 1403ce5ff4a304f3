"""Tests of auvsym.model.kinematics: J, J^-1, J-dot^-1 and the singularity guard
(docs/formulation.md section 1)."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_sympy import sym_J, sym_J2, sym_J2_inv, sym_J_inv, sym_J_inv_dot, to_float

from auvsym.errors import SingularityError
from auvsym.model import kinematics as kin

pytestmark = pytest.mark.unit

angle = st.floats(min_value=-np.pi, max_value=np.pi, allow_nan=False)
pitch = st.floats(min_value=-1.45, max_value=1.45, allow_nan=False)
position = st.floats(min_value=-100.0, max_value=100.0, allow_nan=False)


@st.composite
def poses(draw):
    return np.array(
        [draw(position), draw(position), draw(position), draw(angle), draw(pitch), draw(angle)]
    )


def _random_pose(rng) -> np.ndarray:
    return np.concatenate(
        [
            rng.uniform(-50, 50, 3),
            rng.uniform(-np.pi, np.pi, 1),
            rng.uniform(-1.4, 1.4, 1),
            rng.uniform(-np.pi, np.pi, 1),
        ]
    )


@settings(deadline=None, max_examples=60)
@given(eta=poses())
def test_J1_is_a_rotation(eta):
    J1 = kin.J(eta)[:3, :3]
    np.testing.assert_allclose(J1.T @ J1, np.eye(3), atol=1e-14)
    assert np.linalg.det(J1) == pytest.approx(1.0, abs=1e-14)


@settings(deadline=None, max_examples=60)
@given(eta=poses())
def test_J_times_J_inv_is_identity(eta):
    J, Ji = kin.J(eta), kin.J_inv(eta)
    cond = 1.0 / abs(np.cos(eta[4]))
    np.testing.assert_allclose(J @ Ji, np.eye(6), atol=1e-13 * cond)
    np.testing.assert_allclose(Ji @ J, np.eye(6), atol=1e-13 * cond)
    np.testing.assert_allclose(Ji, np.linalg.inv(J), atol=1e-12 * cond)


def test_J_is_block_diagonal_and_position_free():
    rng = np.random.default_rng(1)
    eta = _random_pose(rng)
    J = kin.J(eta)
    np.testing.assert_array_equal(J[:3, 3:], 0.0)
    np.testing.assert_array_equal(J[3:, :3], 0.0)
    shifted = eta.copy()
    shifted[:3] += [10.0, -3.0, 7.0]
    np.testing.assert_array_equal(kin.J(shifted), J)


@pytest.mark.parametrize("seed", range(5))
def test_J_inv_dot_against_central_differences(seed):
    # a smooth path eta(t) = a + b sin(omega t + c); J_inv_dot(eta(t), eta_dot(t)) = d/dt J^-1
    rng = np.random.default_rng(seed)
    a = np.concatenate([rng.normal(size=3), rng.uniform(-0.5, 0.5, 3)])
    b = np.concatenate([rng.normal(size=3), rng.uniform(-0.6, 0.6, 3)])
    omega, c = rng.uniform(0.3, 2.0, 6), rng.uniform(0, 2 * np.pi, 6)

    def eta(t):
        return a + b * np.sin(omega * t + c)

    def eta_dot(t):
        return b * omega * np.cos(omega * t + c)

    h = 1e-5
    for t in rng.uniform(0.0, 10.0, 4):
        fd = (kin.J_inv(eta(t + h)) - kin.J_inv(eta(t - h))) / (2 * h)
        got = kin.J_inv_dot(eta(t), eta_dot(t))
        np.testing.assert_allclose(got, fd, atol=1e-8)
        assert np.max(np.abs(got)) > 1e-3  # not trivially zero


@pytest.mark.parametrize("seed", range(6))
def test_sympy_reference_agrees(seed):
    rng = np.random.default_rng(40 + seed)
    eta = _random_pose(rng)
    eta_dot = rng.normal(size=6)
    e = [sp.Float(x) for x in eta]
    ed = [sp.Float(x) for x in eta_dot]
    np.testing.assert_allclose(kin.J(eta), to_float(sym_J(e)), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(kin.J_inv(eta), to_float(sym_J_inv(e)), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        kin.J_inv_dot(eta, eta_dot), to_float(sym_J_inv_dot(e, ed)), rtol=1e-12, atol=1e-12
    )


def test_sympy_reference_is_consistent():
    phi, theta = sp.symbols("phi theta", real=True)
    eta = [0, 0, 0, phi, theta, 0]
    product = sp.simplify(sym_J2(eta) * sym_J2_inv(eta))
    assert product == sp.eye(3)
    # the closed form of docs/formulation.md section 1
    closed = sp.Matrix(
        [
            [1, 0, -sp.sin(theta)],
            [0, sp.cos(phi), sp.sin(phi) * sp.cos(theta)],
            [0, -sp.sin(phi), sp.cos(phi) * sp.cos(theta)],
        ]
    )
    assert sp.simplify(sym_J2_inv(eta) - closed) == sp.zeros(3, 3)


@pytest.mark.parametrize("theta", [np.pi / 2, np.pi / 2 - 1e-5, -np.pi / 2 + 1e-5, 3 * np.pi / 2])
@pytest.mark.parametrize("which", ["J", "J_inv", "J_inv_dot"])
def test_singularity_refused(theta, which):
    eta = np.array([0.0, 0.0, 0.0, 0.2, theta, -0.3])
    args = (eta, np.ones(6)) if which == "J_inv_dot" else (eta,)
    with pytest.raises(SingularityError) as info:
        getattr(kin, which)(*args)
    message = str(info.value)
    assert "`theta`" in message, message
    assert "cos_min" in message, message


def test_singularity_guard_is_configurable():
    eta = np.array([0.0, 0.0, 0.0, 0.0, np.pi / 2 - 1e-4, 0.0])  # |cos| ~ 1e-4
    with pytest.raises(SingularityError):
        kin.J(eta)
    J = kin.J(eta, cos_min=1e-6)
    assert np.all(np.isfinite(J))


def test_near_singularity_still_finite():
    eta = np.array([0.0, 0.0, 0.0, 0.3, np.arccos(2e-3), 0.0])  # just inside the default guard
    for value in (kin.J(eta), kin.J_inv(eta), kin.J_inv_dot(eta, np.ones(6))):
        assert np.all(np.isfinite(value))
