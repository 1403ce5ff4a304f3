"""`auvsym check-gains` end to end: JSON schema, exit codes, suggested gains that hold."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import EXAMPLES, EXAMPLES_DIR, PAPER_CONFIG, toy_config

from auvsym.config.schema import rise_section
from auvsym.verify.conditions import REPORTED_ONLY

pytestmark = pytest.mark.e2e

FIGS = ("zeta1", "zeta2", "zeta3", "zeta4", "zeta5")
IDS = {"35a", "35b", "35c", "35c_printed", "35d_V0", "35d_set_S"}
#: check-gains on examples/fischer2011.yaml before the V(0) test was added (commit 1814120,
#: the then "35d"): ||y(0)||, s_req = ||y(0)|| sqrt(2 max(m_high/2, 1) / min(1, m_low)), and
#: m_high; the set-S test must still give these
PAPER_Y0_NORM = 8.436932759995326
PAPER_S_REQ_SET_S = 1892.3861880475138
PAPER_M_HIGH = 50309.541964823395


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
        assert c["decides"] is (c["id"] not in REPORTED_ONLY)
        assert (c["region"] is not None) is c["id"].startswith("35d")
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
    """The paper, quickly; with --write-config: y(0) needs a region far beyond the pitch
    singularity, the report says so plainly (with the certified lower bound and the limit),
    and the suggested alpha and beta are still written, with one line on stderr."""
    j, m = tmp_path / "r.json", tmp_path / "r.md"
    out = tmp_path / "paper_suggested.yaml"
    res = run_cli("check-gains", PAPER_CONFIG, "--json", j, "--markdown", m, "--samples", "300",
                  "--multistart", "1", "--no-certify", "--write-config", out)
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
    # (35d): the paper's set-S test unchanged (the values before the V(0) test was added),
    # the V(0) test beside it, both failing since lambda1 <= 0 (R = 0)
    sS, sV = c["35d_set_S"], c["35d_V0"]
    assert sS["lhs"] == sV["lhs"] == 4000 and sS["rhs"] == sV["rhs"] == "inf"
    assert not sS["holds"] and not sV["holds"] and sS["certain"] and sV["certain"]
    assert d["y0"]["y0_norm"] == pytest.approx(PAPER_Y0_NORM, rel=1e-12)
    assert d["choices"]["s_required_set_S"] == pytest.approx(PAPER_S_REQ_SET_S, rel=1e-12)
    assert sS["region"]["s_required"] == pytest.approx(PAPER_S_REQ_SET_S, rel=1e-12)
    assert sS["region"]["value"] == pytest.approx(PAPER_M_HIGH / 2 * PAPER_Y0_NORM**2,
                                                  rel=1e-9)
    assert sS["region"]["lambda_U1_R2"] == sV["region"]["lambda_U1_R2"] == 0.0
    assert sV["region"]["value"] < sS["region"]["value"]  # V <= U2
    assert d["choices"]["s_required"] == pytest.approx(
        math.sqrt(sV["region"]["value"] / 0.5), rel=1e-12)  # lambda_U1 = min(1, m_low)/2
    for t in (res.stdout, text):
        assert "35d_V0" in t and "35d_set_S" in t and "V(y(0), 0)" in t and "U2(y(0))" in t
    # (35d) cannot be met inside the admissible region, whatever the gains
    s = d["suggested"]
    assert s["ks"] is None and s["region_admits_35d"] is False
    assert s["R_op_limit"] == pytest.approx(np.arccos(1e-3))  # the helix keeps theta_d = 0
    assert s["s_required_lower_bound"] > 1e3 * s["R_op_limit"]
    assert s["ks_note"].startswith("(35d) cannot be met inside the admissible region")
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("  k_s: "))
    assert "cannot be met inside the admissible region" in line
    assert f"{s['R_op_limit']:.4g}" in line and f"{s['s_required_lower_bound']:.4g}" in line
    assert "raise region.R_op" not in res.stdout
    warn = [ln for ln in res.stderr.splitlines() if "--write-config" in ln or "(35d)" in ln]
    assert len(warn) == 1 and "will not pass (35d)" in warn[0] and str(out) in warn[0], warn
    written = yaml.safe_load(out.read_text())
    original = yaml.safe_load(PAPER_CONFIG.read_text())
    assert list(written) == list(original)
    g = rise_section(written, "gains")
    assert g["alpha"] == pytest.approx([s["alpha"]] * 6)
    assert g["beta"] == pytest.approx([s["beta"]] * 6)
    g0 = rise_section(original, "gains")
    assert g["ks"] == g0["ks"] and g["k1"] == g0["k1"]
    assert run_cli("info", out).returncode == 0


@pytest.mark.slow
def test_suggested_gains_hold(run_cli, write_config, tmp_path):
    """--write-config on a toy where the suggestion is feasible: the written config (parent
    folder created, a relative vehicle path rewritten) loads, and passes check-gains."""
    # small amplitude, starting on the trajectory's velocity (e2(0) = 0) and small weight
    # balls, so that y(0) fits in an operating region away from the pitch singularity
    amp = 0.1
    cfg = toy_config(amplitude=amp, region={"R_op": 0.3, "r_dot_max": 1.0},
                     initial_state={"eta": [0.0] * 6, "nu": [amp * 0.8, 0, 0, 0, 0, 0]})
    rise_section(cfg, "network").update(W_B=1e-4, V_B=1e-4, Gamma1=1.0, Gamma2=1.0)
    cfg["estimation"] = {"samples": 400, "seed": 1, "multistart": 2}
    rise_section(cfg, "gains")["alpha"] = [3.0] * 6  # a vector stays a vector
    # the vehicle by a path relative to the config's folder
    (tmp_path / "vehicles").mkdir()
    (tmp_path / "vehicles" / "toy.yaml").write_text(Path(cfg["vehicle"]).read_text())
    cfg["vehicle"] = "vehicles/toy.yaml"
    p = write_config(cfg, "toy.yaml")
    j = tmp_path / "r.json"
    out = tmp_path / "new" / "folder" / "toy_suggested.yaml"
    res = run_cli("check-gains", p, "--json", j, "--write-config", out)
    assert res.returncode in (0, 1), res.stderr
    assert "will not pass" not in res.stderr
    s = json.loads(j.read_text())["suggested"]
    assert s["ks"] is not None and s["region_admits_35d"] is True, s
    written = yaml.safe_load(out.read_text())
    assert list(written) == list(cfg)
    assert list(rise_section(written, "gains")) == list(rise_section(cfg, "gains"))
    assert rise_section(written, "gains")["k1"] == rise_section(cfg, "gains")["k1"]
    assert rise_section(written, "gains")["ks"] == pytest.approx(s["ks"])
    assert rise_section(written, "gains")["alpha"] == pytest.approx([s["alpha"]] * 6)
    assert rise_section(written, "gains")["beta"] == pytest.approx(s["beta"])
    assert {k: v for k, v in written.items() if k not in ("controller", "vehicle")} == \
        {k: v for k, v in cfg.items() if k not in ("controller", "vehicle")}
    assert rise_section(written, "network") == rise_section(cfg, "network")
    assert written["controller"]["type"] == cfg["controller"]["type"]
    assert (out.parent / written["vehicle"]).resolve() == (tmp_path / "vehicles" / "toy.yaml")
    info = run_cli("info", out)
    assert info.returncode == 0, info.stderr
    j2 = tmp_path / "r2.json"
    res2 = run_cli("check-gains", out, "--json", j2)
    d2 = json.loads(j2.read_text())
    assert res2.returncode == 0, (res2.stdout, d2["conditions"])
    assert d2["verdict"] == "holds"
    assert all(c["holds"] for c in d2["conditions"] if c["id"] not in REPORTED_ONLY)


def test_write_config_to_a_directory_is_refused_before_the_check(run_cli, tmp_path):
    j = tmp_path / "r.json"
    res = run_cli("check-gains", PAPER_CONFIG, "--json", j, "--write-config", tmp_path)
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--write-config" in lines[0] and "directory" in lines[0], lines
    assert "Traceback" not in res.stderr and not j.exists() and res.stdout == ""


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


# ---------------------------------------------------------------------- (35d): V(0) by hand
def _J1(phi, th, psi):
    c, s = np.cos, np.sin
    Rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    Ry = np.array([[c(th), 0, s(th)], [0, 1, 0], [-s(th), 0, c(th)]])
    Rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _J_inv(eta):
    """J(eta)^-1 = blkdiag(J1^T, J2^-1) in closed form (docs/derivation.md section 1)."""
    phi, th, psi = eta[3:]
    c, s = np.cos, np.sin
    out = np.zeros((6, 6))
    out[:3, :3] = _J1(phi, th, psi).T
    out[3:, 3:] = [[1, 0, -s(th)], [0, c(phi), s(phi) * c(th)], [0, -s(phi), c(phi) * c(th)]]
    return out


@pytest.mark.parametrize("nu0", [None, [0.05, -0.02, 0.01, 0.0, 0.0, 0.0]],
                         ids=["as_configured", "moving_start"])
def test_35d_V0_against_the_closed_form_on_the_linear_vehicle(run_cli, write_config, tmp_path,
                                                              nu0):
    """examples/linear_hold.yaml (M = 2 I, D = 3 I, no disturbance, W_hat(0) = V_hat(0) = 0):
    V(y(0), 0) = e1^T e1 / 2 + e2^T e2 / 2 + r^T M r / 2 + P(0) + Q(0) by hand, against the
    value check-gains reports for 35d_V0, and the set-S test's U2(y(0)) beside it.

    With zero angular velocity at t = 0 the attitude does not move, so J^-1_dot(0) = 0;
    tau(0) = f_d_hat(0) + mu(0) = 0, so M nu_dot(0) = -D nu(0); e1_dot(0) = eta_d_dot(0) -
    J(eta(0)) nu(0); e2_dot(0) = J^-1 (k1 e1_dot + eta_d_ddot) - nu_dot(0); r = e2_dot +
    alpha e2. N(0) = N_d(0) = f_d_dot(0) = M eta_d^(3)(0) + D eta_d_ddot(0) (J(eta_d) = I: the
    trajectory is a surge), N_B(0) = 0 (W_hat(0) = 0)."""
    cfg = yaml.safe_load((EXAMPLES["linear_hold"]).read_text())
    vpath = EXAMPLES_DIR / cfg["vehicle"]
    cfg["vehicle"] = str(vpath)
    if nu0 is not None:
        cfg["initial_state"]["nu"] = nu0
    veh = yaml.safe_load(vpath.read_text())
    M, D = np.array(veh["M"], float), np.array(veh["D"], float)
    g, net = rise_section(cfg, "gains"), rise_section(cfg, "network")
    k1, alpha, beta = float(g["k1"]), float(g["alpha"]), float(g["beta"])
    assert net["W_hat0"] == {"kind": "zeros"} and net["V_hat0"] == {"kind": "zeros"}
    assert cfg["disturbance"] == {"model": "none"}
    eta0 = np.array(cfg["initial_state"]["eta"], float)
    nu = np.array(cfg["initial_state"].get("nu", [0.0] * 6), float)
    assert np.all(nu[3:] == 0)  # no angular velocity: J^-1_dot(0) = 0
    # eta_d = [0.1 (1 - cos(t/4))^2, 0, ...]: every derivative up to the third is 0 at t = 0
    jet = np.zeros((6, 4))
    e1 = jet[:, 0] - eta0
    Ji = _J_inv(eta0)
    e2 = Ji @ (k1 * e1 + jet[:, 1]) - nu
    e1_dot = jet[:, 1] - np.concatenate([_J1(*eta0[3:]) @ nu[:3], np.zeros(3)])
    nu_dot = np.linalg.solve(M, -D @ nu)
    r = Ji @ (k1 * e1_dot + jet[:, 2]) - nu_dot + alpha * e2
    P0 = beta * np.abs(e2).sum() - e2 @ (M @ jet[:, 3] + D @ jet[:, 2])
    Q0 = alpha / 2 * (net["W_B"] / net["Gamma1"] + net["V_B"] / net["Gamma2"])
    V0 = e1 @ e1 / 2 + e2 @ e2 / 2 + r @ M @ r / 2 + max(P0, 0.0) + Q0
    U2 = max(2.0 / 2, 1.0) * (e1 @ e1 + e2 @ e2 + r @ r + max(P0, 0.0) + Q0)

    j = tmp_path / "r.json"
    res = run_cli("check-gains", write_config(cfg), "--json", j, "--samples", "300",
                  "--multistart", "1", "--no-certify")
    assert res.returncode in (0, 1), res.stderr
    d = json.loads(j.read_text())
    c = {c["id"]: c for c in d["conditions"]}
    roa = d["choices"]["region_of_attraction_radius"]
    for cid, value in (("35d_V0", V0), ("35d_set_S", U2)):
        reg = c[cid]["region"]
        assert reg["value"] == pytest.approx(value, rel=1e-9), cid
        assert reg["lambda_U1"] == 0.5  # min(1, m_low) / 2 with m_low = 2
        assert reg["R"] == roa and reg["lambda_U1_R2"] == pytest.approx(0.5 * roa**2, rel=1e-12)
        assert reg["margin"] == pytest.approx(0.5 * roa**2 - value, rel=1e-9, abs=1e-15)
        assert reg["s_required"] == pytest.approx(math.sqrt(value / 0.5), rel=1e-9)
        assert reg["k_s_needed"] == c[cid]["rhs"] and reg["holds"] == c[cid]["holds"]
        # the k_s form and the region form agree: k_s > need puts s_req inside R
        if c[cid]["holds"]:
            assert reg["s_required"] <= roa
    assert d["y0"]["V0"] == pytest.approx(V0, rel=1e-9)
    assert d["choices"]["s_required"] == c["35d_V0"]["region"]["s_required"]
    assert d["choices"]["s_required_set_S"] == c["35d_set_S"]["region"]["s_required"]
    assert V0 < U2  # the V(0) test is the tighter one (here m_high = 2 weighs r alone)
    # the smallest k_s per test: the V(0) one needs no more than the set-S one
    need_V, need_S = c["35d_V0"]["rhs"], c["35d_set_S"]["rhs"]
    assert need_V == "inf" or need_S == "inf" or need_V <= need_S
    assert c["35d_V0"]["decides"] and not c["35d_set_S"]["decides"]


def test_no_suggestion_on_a_config_that_holds_for_certain(certified_check, tmp_path):
    """A certified config gets no suggested gains (the rule would propose a larger k_s than
    the one that holds), its report says so, and --write-config keeps its gains."""
    from helpers import CERTIFIED_LINEAR

    from auvsym.verify import report as rep
    from auvsym.verify.write_config import config_with_suggested_gains

    d = json.loads(certified_check.read_text())
    assert d["verdict"] == "holds" and d["certain"] is True
    s = d["suggested"]
    assert s["held"] is True and s["alpha"] is None and s["beta"] is None and s["ks"] is None
    assert "Suggested gains: none; the configured gains hold for certain" in rep.terminal(d)
    assert "None: the configured gains hold for certain" in rep.markdown(d)
    data = yaml.safe_load(CERTIFIED_LINEAR.read_text())
    out = config_with_suggested_gains(data, s, source=CERTIFIED_LINEAR,
                                      target=tmp_path / "w.yaml")
    assert out.replaced == {} and "hold for certain" in out.warning
    assert rise_section(out.data, "gains") == rise_section(data, "gains")
