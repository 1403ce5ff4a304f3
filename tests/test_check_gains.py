"""`auvsym check-gains` end to end: JSON schema, exit codes, suggested gains that hold."""

import json

import pytest
from conftest import PAPER_CONFIG
from test_bounds import toy_config

FIGS = ("zeta1", "zeta2", "zeta3", "zeta4", "zeta5")
IDS = {"35a", "35b", "35c", "35c_printed", "35d"}


def _check_schema(d):
    assert d["verdict"] in ("holds", "fails")
    assert isinstance(d["certain"], bool)
    for k in FIGS:
        f = d["bounds"][k]
        assert isinstance(f["value"], float) and f["value"] > 0
        assert f["method"] in ("bound", "estimate")
        assert f["estimate"] is None or f["estimate"] <= f["value"] * (1 + 1e-9) or \
            f["method"] == "estimate"
    rho = d["bounds"]["rho"]
    assert len(rho["s"]) == len(rho["value"]) >= 2
    assert all(b >= a for a, b in zip(rho["value"], rho["value"][1:], strict=False))
    assert {c["id"] for c in d["conditions"]} == IDS
    for c in d["conditions"]:
        assert isinstance(c["holds"], bool) and "lhs" in c and "rhs" in c
    assert isinstance(d["assumptions"], list) and d["assumptions"]


@pytest.mark.slow
def test_paper_config_full_run(run_cli, tmp_path):
    j, m = tmp_path / "r.json", tmp_path / "r.md"
    res = run_cli("check-gains", PAPER_CONFIG, "--json", j, "--markdown", m)
    assert res.returncode == 1, res.stderr
    d = json.loads(j.read_text())
    _check_schema(d)
    assert d["verdict"] == "fails" and d["certain"]


def test_paper_config_quick(run_cli, tmp_path):
    j, m = tmp_path / "r.json", tmp_path / "r.md"
    res = run_cli("check-gains", PAPER_CONFIG, "--json", j, "--markdown", m, "--samples", "300",
                  "--multistart", "1", "--no-certify")
    assert res.returncode == 1, res.stderr
    assert "Traceback" not in res.stderr
    d = json.loads(j.read_text())
    _check_schema(d)
    c = {c["id"]: c for c in d["conditions"]}
    # (35c) fails for a reason that needs no estimate: alpha_min = 0.1 < 1/(4 min k1) = 0.5
    assert not c["35c"]["holds"] and c["35c"]["certain"] and c["35c"]["lhs"] == 0.1
    assert d["verdict"] == "fails"
    assert any("not compact" in a for a in d["assumptions"])
    assert any("vector" in n for n in d["notes"])
    text = m.read_text()
    assert "# check-gains report" in text and "35c" in text
    assert "verdict" in res.stdout


def test_suggested_gains_hold(run_cli, write_config, tmp_path):
    # small amplitude, starting on the trajectory's velocity (e2(0) = 0) and small weight
    # balls, so that y(0) fits in an operating region away from the pitch singularity
    amp = 0.1
    cfg = toy_config(amplitude=amp, region={"R_op": 0.3, "r_dot_max": 1.0},
                     initial_state={"eta": [0.0] * 6, "nu": [amp * 0.8, 0, 0, 0, 0, 0]})
    cfg["network"].update(W_B=1e-4, V_B=1e-4, Gamma1=1.0, Gamma2=1.0)
    cfg["estimation"] = {"samples": 400, "seed": 1, "multistart": 2}
    p = write_config(cfg, "toy.yaml")
    j = tmp_path / "r.json"
    res = run_cli("check-gains", p, "--json", j)
    assert res.returncode in (0, 1), res.stderr
    s = json.loads(j.read_text())["suggested"]
    assert s["k_s"] is not None, s
    cfg["gains"] = {"k1": cfg["gains"]["k1"], "ks": s["k_s"], "alpha": s["alpha"],
                    "beta": s["beta"]}
    p2 = write_config(cfg, "toy_suggested.yaml")
    j2 = tmp_path / "r2.json"
    res2 = run_cli("check-gains", p2, "--json", j2)
    d2 = json.loads(j2.read_text())
    assert res2.returncode == 0, (res2.stdout, d2["conditions"])
    assert d2["verdict"] == "holds"
    assert all(c["holds"] for c in d2["conditions"] if c["id"] != "35c_printed")


@pytest.mark.parametrize("args,needle", [
    (["--samples", "many"], "--samples"),
    (["--samples", "3"], "--samples"),
    (["--norm", "max"], "--norm"),
    (["--seed", "x"], "--seed"),
])
def test_bad_options_exit_2(run_cli, args, needle):
    res = run_cli("check-gains", PAPER_CONFIG, *args)
    assert res.returncode == 2 and needle in res.stderr and "Traceback" not in res.stderr


def test_region_reaching_the_singularity_is_refused(run_cli, paper_config_dict, write_config):
    paper_config_dict["region"]["R_op"] = 2.0
    res = run_cli("check-gains", write_config(paper_config_dict), "--samples", "100",
                  "--multistart", "0", "--no-certify")
    assert res.returncode == 2, res.stderr
    assert "region.R_op" in res.stderr and "singularity" in res.stderr
    assert "Traceback" not in res.stderr
