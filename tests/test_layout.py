"""auvsym.layout: packing agrees with CasADi's column-major vec/reshape; composition; errors;
and the layouts of the paper's closed loop reproduce the offsets the state always had."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from helpers import PAPER_CONFIG

import auvsym
from auvsym.layout import PLANT_STATE, Layout

pytestmark = pytest.mark.integration


def test_pack_and_get_agree_with_casadi_vec_and_reshape():
    lay = Layout("t", [("a", 3), ("B", (4, 2)), ("c", 1)])
    rng = np.random.default_rng(0)
    a, B, c = rng.normal(size=3), rng.normal(size=(4, 2)), rng.normal()
    v = lay.pack(a=a, B=B, c=c)
    assert lay.size == 12 and v.shape == (12,)
    # CasADi's own vec of the same blocks is the reference
    ref = np.asarray(ca.vertcat(ca.DM(a), ca.vec(ca.DM(B)), ca.DM(c))).ravel()
    np.testing.assert_array_equal(v, ref)
    np.testing.assert_array_equal(lay.get(v, "B"), B)
    np.testing.assert_array_equal(np.asarray(lay.get(ca.DM(v), "B")), B)
    x = lay.symbol("x")
    f = ca.Function("f", [x], [lay.get(x, "B")])
    np.testing.assert_array_equal(np.asarray(f(v)), B)
    # batched rows: one packed vector per row
    V = np.vstack([v, 2 * v])
    np.testing.assert_array_equal(lay.get(V, "B")[1], 2 * B)


def test_compose_qualifies_names_and_keeps_offsets():
    ctrl = Layout("c", [("W", (2, 3)), ("v", 6)])
    lay = Layout.compose("loop", {"plant": PLANT_STATE, "controller": ctrl})
    assert lay.size == 12 + 12
    assert lay["plant.nu"].slice == slice(6, 12)
    assert lay["controller.W"].offset == 12 and lay["W"].offset == 12  # short name: unique
    assert lay.part("controller") == slice(12, 24)
    assert lay.names[0] == "plant.eta"
    with pytest.raises(KeyError, match="no field `w`"):
        lay["w"]


def test_pack_refuses_missing_and_wrong_sizes():
    lay = Layout("t", [("a", 3), ("b", 2)])
    with pytest.raises(KeyError, match="missing field"):
        lay.pack(a=[1, 2, 3])
    with pytest.raises(ValueError, match="field `b` has 2 values"):
        lay.pack(a=[1, 2, 3], b=[1, 2, 3])
    np.testing.assert_array_equal(lay.pack(a=1.0, b=2.0), [1, 1, 1, 2, 2])  # scalars broadcast
    with pytest.raises(ValueError, match="duplicate field"):
        Layout("d", [("a", 1), ("a", 2)])


def test_paper_closed_loop_layouts():
    pb = auvsym.build_problem(PAPER_CONFIG)
    loop = pb.closed_loop()
    sl, pl = loop.state_layout, loop.param_layout
    n2 = pb.controller.hidden
    n_w, n_v = 6 * (n2 + 1), 19 * n2
    assert sl.size == 149 == 12 + n_w + n_v + 6
    assert sl["controller.W_hat"].slice == slice(12, 12 + n_w)
    assert sl["controller.V_hat"].slice == slice(12 + n_w, 12 + n_w + n_v)
    assert sl["controller.v"].slice == slice(12 + n_w + n_v, 149)
    assert pl.names == ("controller.k1", "controller.ks", "controller.alpha", "controller.beta",
                        "controller.e2_0")
    x0 = pb.initial_state()
    np.testing.assert_array_equal(sl.get(x0, "W_hat"), pb.W_hat0)
    np.testing.assert_array_equal(sl.get(x0, "V_hat"), pb.V_hat0)
    p = pb.parameter_vector()
    np.testing.assert_array_equal(pl.get(p, "ks"), pb.gains["ks"])
    np.testing.assert_allclose(pl.get(p, "e2_0"), pb.e2_0(), rtol=0, atol=0)
