"""sim/validate.py: the theorem table against hand-made check-gains results."""


import numpy as np
import pytest
from helpers import PAPER_CONFIG, check_dict

import auvsym
from auvsym.sim import outputs, simulate, validate

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def run():
    pb = auvsym.build_problem(PAPER_CONFIG)
    res = simulate(pb, horizon=3.0, compile=False)
    return res, outputs.time_series(res)


def test_without_check_results_the_comparisons_are_na(run):
    res, series = run
    table = validate.validate(res, series, None, check_source="not available")
    zeta = [r for r in table["rows"] if "zeta" in r["check"] or "rho" in r["check"]]
    assert zeta and all(r["holds"] is None and "n/a" in r["note"] for r in zeta)
    pv = [r for r in table["rows"] if r["check"].startswith(("P(t)", "V(t)"))]
    assert len(pv) == 2 and all(r["holds"] is None for r in pv)
    region = [r for r in table["rows"] if "R_op" in r["check"]]
    assert region[0]["holds"] is True  # needs only the config
    assert any("no check-gains results" in w for w in table["warnings"])


def test_an_estimate_below_the_realized_value_is_called_wrong(run):
    res, series = run
    realized = float(np.linalg.norm(series["N_d"], axis=1).max())
    table = validate.validate(res, series, check_dict(zeta1=realized / 2,
                                                      zeta1_method="estimate"))
    row = next(r for r in table["rows"] if "zeta1" in r["check"])
    assert row["holds"] is False and "ESTIMATE WRONG" in row["note"]
    assert row["realized"] == pytest.approx(realized)
    assert any("ESTIMATE WRONG" in w for w in table["warnings"])


def test_a_violated_bound_is_called_a_bug(run):
    res, series = run
    table = validate.validate(res, series, check_dict(zeta1=1e-9, zeta1_method="bound"))
    row = next(r for r in table["rows"] if "zeta1" in r["check"])
    assert row["holds"] is False and "BOUND VIOLATED" in row["note"]


def test_generous_figures_hold_and_P_is_computed(run):
    res, series = run
    table = validate.validate(res, series, check_dict(verdict="holds"))
    by = {r["check"]: r for r in table["rows"]}
    assert by["sup ||N_d|| <= zeta1"]["holds"] is True
    p_row = by["P(t) = P(0) - int L >= 0"]
    # P and V predict only where the output grid resolves the sign term: e2 changing sign
    # between samples at more than 1 % of the steps means it slides on a finer scale
    s = np.sign(series["e2"])
    switching = float(np.mean(np.any(s[1:] != s[:-1], axis=1)))
    assert p_row["realized"] is not None
    assert p_row["predicted_by_theorem"] is (switching <= validate.SWITCHING_RESOLVED)
    if switching > validate.SWITCHING_RESOLVED:
        assert "not resolved on the output grid" in p_row["note"]
    assert table["ideal_weight_fit_rms"] is not None
    assert table["verdict"] == "holds"
    # a `holds` that is not certain (it rests on estimates) predicts nothing
    loose = validate.validate(res, series, check_dict(verdict="holds", certain=False))
    p_loose = next(r for r in loose["rows"] if r["check"].startswith("P(t)"))
    assert p_loose["predicted_by_theorem"] is False
    assert any("not certain" in w for w in loose["warnings"])


def test_e1_window_uses_the_threshold(run):
    res, series = run
    strict = validate.validate(res, series, None, e1_threshold=1e-12)
    row = next(r for r in strict["rows"] if r["check"].startswith("e1 -> 0"))
    assert row["holds"] is False
    loose = validate.validate(res, series, None, e1_threshold=10.0)
    row = next(r for r in loose["rows"] if r["check"].startswith("e1 -> 0"))
    assert row["holds"] is True


def test_results_without_validation_hooks_say_so(run):
    res, series = run
    d = check_dict()
    for f in d["bounds"].values():
        f.pop("validation", None)
    table = validate.validate(res, series, d)
    zeta = [r for r in table["rows"] if "zeta" in r["check"] or "rho" in r["check"]]
    assert len(zeta) == 1 and zeta[0]["holds"] is None and "validation hooks" in zeta[0]["note"]
    assert any("validation hooks" in w for w in table["warnings"])
