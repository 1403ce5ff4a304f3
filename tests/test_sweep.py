"""``auvsym sweep`` and sim/sweep.py: the grid, the runs against the full simulator with the
same gains, outputs and exit codes."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from helpers import PAPER_CONFIG

from auvsym.cli.main import main
from auvsym.config.schema import rise_section
from auvsym.errors import ConfigError
from auvsym.sim.montecarlo import ProblemSource, problem_for
from auvsym.sim.sweep import grid_points, parse_grid

pytestmark = pytest.mark.e2e


def test_parse_grid_and_product():
    grid = parse_grid(["ks=100,1000", "alpha=1,2,3"])
    assert grid == {"ks": [100.0, 1000.0], "alpha": [1.0, 2.0, 3.0]}
    pts = grid_points(grid)
    assert len(pts) == 6 and pts[0] == {"ks": 100.0, "alpha": 1.0}
    assert pts[-1] == {"ks": 1000.0, "alpha": 3.0}
    for bad in (["kz=1"], ["ks=1,x"], ["ks=-1"], ["ks"], ["ks=1", "ks=2"], []):
        with pytest.raises(ConfigError):
            parse_grid(bad)


def test_sweep_cli_end_to_end(tmp_path, capsys):
    from auvsym.sim import simulate

    out = tmp_path / "sw"
    code = main(["sweep", str(PAPER_CONFIG), "--grid", "ks=2000,4000", "--grid", "beta=0.3",
                 "--samples", "2", "--radius", "1900", "--horizon", "2", "--scheduler",
                 "synchronous", "--quiet", "--out", str(out)])
    assert code == 0
    assert "ks" in capsys.readouterr().out
    data = json.loads((out / "sweep.json").read_text())
    assert data["scheduler"] == "synchronous" and data["failed_tasks"] == []
    assert data["grid"] == {"ks": [2000.0, 4000.0], "beta": [0.3]}
    assert [p["gains"] for p in data["points"]] == [{"ks": 2000.0, "beta": 0.3},
                                                    {"ks": 4000.0, "beta": 0.3}]
    pb = problem_for(ProblemSource.of(PAPER_CONFIG))
    for p in data["points"]:
        # the full simulator with the same gains (all six entries) from the config's state
        ref = simulate(pb.with_gains(ks=np.full(6, p["gains"]["ks"]),
                                     beta=np.full(6, p["gains"]["beta"])), horizon=2.0)
        e1 = ref.series()["e1"]
        assert p["nominal"]["rms_e1_norm"] == pytest.approx(
            float(np.sqrt(np.mean(np.sum(e1**2, axis=1)))), rel=1e-12)
        win = ref.t >= 0.9 * ref.t[-1]
        assert p["nominal"]["final_e1_max"] == pytest.approx(float(np.abs(e1[win]).max()),
                                                             rel=1e-12)
        assert p["random"]["runs"] + p["random"]["unreached"] == 2
        assert p["check"] is None
    # the gains matter: different ks, different RMS
    assert data["points"][0]["nominal"]["rms_e1_norm"] != data["points"][1]["nominal"][
        "rms_e1_norm"]
    with open(out / "sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["ks"]) for r in rows] == [2000.0, 4000.0]
    assert float(rows[1]["rms_e1"]) == data["points"][1]["nominal"]["rms_e1_norm"]
    assert (out / "sweep.png").stat().st_size > 1000


def test_sweep_usage_errors(tmp_path, capsys):
    blocker = tmp_path / "f"
    blocker.write_text("x")
    assert main(["sweep", str(PAPER_CONFIG), "--grid", "ks=1", "--out", str(blocker)]) == 2
    assert "--out" in capsys.readouterr().err
    assert main(["sweep", str(PAPER_CONFIG), "--grid", "kq=1", "--scheduler", "synchronous",
                 "--out", str(tmp_path / "a")]) == 2
    assert "unknown gain" in capsys.readouterr().err
    assert main(["sweep", str(PAPER_CONFIG), "--grid", "ks=1", "--samples", "3", "--scheduler",
                 "synchronous", "--out", str(tmp_path / "b")]) == 2


@pytest.mark.slow
def test_sweep_check_matches_check_gains(tmp_path):
    """--check: the verdict at a grid point is check-gains' verdict for those gains."""
    import yaml

    out = tmp_path / "sw"
    assert main(["sweep", str(PAPER_CONFIG), "--grid", "ks=5000", "--horizon", "1", "--check",
                 "--check-samples", "200", "--scheduler", "synchronous", "--quiet",
                 "--out", str(out)]) == 0
    data = json.loads((out / "sweep.json").read_text())
    cfg = yaml.safe_load(PAPER_CONFIG.read_text())
    rise_section(cfg, "gains")["ks"] = [5000.0] * 6
    cfg["vehicle"] = "nps_auv"
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(cfg))
    assert main(["check-gains", str(path), "--samples", "200", "--multistart", "1", "--quiet",
                 "--json", str(tmp_path / "c.json")]) == 1
    ref = json.loads((tmp_path / "c.json").read_text())
    chk = data["points"][0]["check"]
    assert chk["verdict"] == ref["verdict"] and chk["certain"] == ref["certain"]
    assert chk["certified"] is False
