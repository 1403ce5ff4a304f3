"""sim/validate.py: the theorem table of a run of the certified linear config against its
real check-gains result (conftest's ``certified_check``), as written and with figures changed
on purpose; and the versioned record it is read through (verify/record.py)."""

import json

import numpy as np
import pytest
from helpers import CERTIFIED_LINEAR

import auvsym
from auvsym.errors import ConfigError
from auvsym.sim import outputs, simulate, validate
from auvsym.verify.record import RECORD_VERSION, CheckRecord

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def run():
    pb = auvsym.build_problem(CERTIFIED_LINEAR)
    res = simulate(pb, horizon=3.0, compile=False)
    return res, outputs.time_series(res)


@pytest.fixture
def check_json(certified_check):
    """The real check-gains JSON (a fresh dict per test, to change on purpose)."""
    return json.loads(certified_check.read_text())


def check_dict(data, zeta1=None, zeta1_method=None, verdict=None, certain=None):
    """The real result with zeta1, the verdict or its certainty changed on purpose."""
    d = json.loads(json.dumps(data))
    if zeta1 is not None:
        z = d["bounds"]["zeta1"]
        z.update(value=zeta1, method=zeta1_method or z["method"],
                 estimate=zeta1 if zeta1_method == "estimate" else z["estimate"],
                 bound=zeta1 if zeta1_method == "bound" else None)
    if verdict is not None:
        d["verdict"] = verdict
    if certain is not None:
        d["certain"] = certain
    return CheckRecord.from_json(d)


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


def test_an_estimate_below_the_realized_value_is_called_wrong(run, check_json):
    res, series = run
    realized = float(np.linalg.norm(series["N_d"], axis=1).max())
    table = validate.validate(res, series, check_dict(check_json, zeta1=realized / 2,
                                                      zeta1_method="estimate", verdict="fails"))
    row = next(r for r in table["rows"] if "zeta1" in r["check"])
    assert row["holds"] is False and "ESTIMATE WRONG" in row["note"]
    assert row["realized"] == pytest.approx(realized)
    assert any("ESTIMATE WRONG" in w for w in table["warnings"])


def test_a_violated_bound_is_called_a_bug(run, check_json):
    res, series = run
    table = validate.validate(res, series, check_dict(check_json, zeta1=1e-9,
                                                      zeta1_method="bound"))
    row = next(r for r in table["rows"] if "zeta1" in r["check"])
    assert row["holds"] is False and "BOUND VIOLATED" in row["note"]


def test_the_certified_figures_hold_along_the_run_and_P_is_computed(run, check_json):
    res, series = run
    assert check_json["verdict"] == "holds" and check_json["certain"] is True
    table = validate.validate(res, series, CheckRecord.from_json(check_json))
    assert not table["failures"], table["failures"]
    assert table["outcome"] == "held" and not table["not_tracking"]
    # 3 s is too short for e1 to settle below 1e-3: Theorem 2 gives no rate, so that is no
    # contradiction (it exited 5 until 2026-12-25), only a warning
    conv = next(r for r in table["rows"] if r["check"].startswith("e1 -> 0"))
    assert conv["holds"] is False and conv["predicted_by_theorem"] is False
    assert any("no rate" in w for w in table["warnings"])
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
    loose = validate.validate(res, series, check_dict(check_json, certain=False))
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


def test_results_without_validation_hooks_say_so(run, check_json):
    res, series = run
    d = check_json
    for f in d["bounds"].values():
        if isinstance(f, dict):
            f.pop("validation", None)
    table = validate.validate(res, series, CheckRecord.from_json(d))
    zeta = [r for r in table["rows"] if "zeta" in r["check"] or "rho" in r["check"]]
    assert len(zeta) == 1 and zeta[0]["holds"] is None and "validation hooks" in zeta[0]["note"]
    assert any("validation hooks" in w for w in table["warnings"])


def test_the_record_reads_what_check_gains_writes_and_upgrades_version_1(check_json):
    rec = CheckRecord.from_json(check_json)
    assert check_json["record_version"] == RECORD_VERSION == rec.version
    assert rec.certified and rec.to_json() == check_json
    assert rec.suggested["ks"] == check_json["suggested"]["ks"]
    # a version-1 file (before 2026-12-25) spelled the suggested gain k_s
    old = json.loads(json.dumps(check_json))
    del old["record_version"]
    old["suggested"].pop("ks")
    old["suggested"].update(k_s=123.5, k_s_note="why")
    up = CheckRecord.from_json(old)
    assert up.version == 1 and up.suggested["ks"] == 123.5 and up.suggested["ks_note"] == "why"
    assert "k_s" not in up.suggested and "k_s_note" not in up.suggested
    assert up.to_json()["record_version"] == RECORD_VERSION


@pytest.mark.parametrize("change, message", [
    ({"record_version": RECORD_VERSION + 1}, "newer auvsym"),
    ({"verdict": "maybe"}, "`verdict`"),
    ({"certain": "yes"}, "`certain`"),
    ({"bounds": [1, 2]}, "`bounds` must be an object"),
    ({"choices": None}, "`choices`"),
])
def test_the_record_refuses_what_is_not_a_check_gains_result(check_json, change, message):
    with pytest.raises(ConfigError, match=message):
        CheckRecord.from_json({**check_json, **change}, "f.json")
    with pytest.raises(ConfigError, match="not a check-gains result"):
        CheckRecord.from_json([check_json], "f.json")
