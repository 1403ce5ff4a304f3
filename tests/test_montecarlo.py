"""The Monte Carlo engine (sim/montecarlo.py): batching, order, retries, failures, a toy basin,
the fast kernel against the full simulator, and a two-worker LocalCluster against the
synchronous path."""

from __future__ import annotations

import functools
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import PAPER_CONFIG

from auvsym.sim.montecarlo import (
    Engine,
    Kernel,
    KernelSettings,
    ProblemSource,
    problem_for,
)

pytestmark = pytest.mark.integration


# ---------------------------------------------------------------------- toy system
def toy_converges(x0: float, horizon: float = 12.0, dt: float = 1e-3) -> bool:
    """x' = -x + x^3 by RK4 from x0: True if x decays (|x(T)| < 0.5; basin |x0| < 1), False if
    it blows up (|x| > 10). Exactly, x(t)^2 = 1 / (1 + (1/x0^2 - 1) e^(2t))."""
    x = float(x0)
    f = lambda v: -v + v**3  # noqa: E731
    for _ in range(int(horizon / dt)):
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x += dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if abs(x) > 10:
            return False
    return abs(x) < 0.5


def toy_task(item: tuple[int, int]) -> tuple[float, bool]:
    """(seed, index) -> (x0, converged), x0 uniform in [0, 2] from its own generator."""
    seed, k = item
    x0 = float(np.random.default_rng([seed, k]).uniform(0.0, 2.0))
    return x0, toy_converges(x0, horizon=8.0, dt=2e-3)


def flaky(item: tuple[str, int]) -> int:
    """Raise on the first call for ``marker`` (creating it), succeed afterwards."""
    marker, value = item
    p = Path(marker)
    if not p.exists():
        p.write_text("attempted")
        raise RuntimeError(f"first attempt of {value} fails")
    return value * 10


def always_fails(item: int) -> int:
    if item == 3:
        raise ValueError(f"item {item} is broken")
    return item


# ---------------------------------------------------------------------- synchronous
def test_toy_basin_fraction():
    """The converged fraction of x0 ~ U[0, 2] is the independent count of x0 < 1, and within
    the binomial spread of the exact 1/2."""
    n = 300
    with Engine("synchronous", quiet=True) as eng:
        res = eng.map(toy_task, [(7, k) for k in range(n)], batch=40)
    assert res.ok and res.tasks == math.ceil(n / 40)
    x0 = np.array([np.random.default_rng([7, k]).uniform(0.0, 2.0) for k in range(n)])
    got = np.array([c for _, c in res.results])
    assert np.array_equal(np.array([x for x, _ in res.results]), x0)
    assert np.array_equal(got, x0 < 1.0)  # the exact basin |x0| < 1, counted independently
    frac = got.mean()
    assert abs(frac - 0.5) < 3 * math.sqrt(0.25 / n)


@pytest.mark.parametrize("batch", [1, 7, None])
def test_results_in_item_order(batch):
    items = list(range(-20, 23))
    with Engine("synchronous", quiet=True) as eng:
        res = eng.map(abs, items, batch=batch)
        size = eng.batch_size(len(items), batch)
    assert res.results == [abs(i) for i in items]
    assert res.tasks == math.ceil(len(items) / size)


def test_retry_then_success_and_failure_reported(tmp_path):
    items = [(str(tmp_path / f"m{i}"), i) for i in range(4)]
    with Engine("synchronous", quiet=True, retries=1) as eng:  # one raise per task, one retry
        res = eng.map(flaky, items, batch=1)
    assert res.ok and res.results == [0, 10, 20, 30]
    # without retries the first attempt's error is reported, with the items of its task
    items = [(str(tmp_path / f"n{i}"), i) for i in range(4)]
    with Engine("synchronous", quiet=True, retries=0) as eng:
        res = eng.map(flaky, items, batch=2)
    assert res.results == [None] * 4
    assert [f.items for f in res.failures] == [[0, 1], [2, 3]]
    assert res.failures[0].error == "RuntimeError: first attempt of 0 fails"
    with Engine("synchronous", quiet=True, retries=2) as eng:
        res = eng.map(always_fails, list(range(6)), batch=2)
    assert res.results == [0, 1, None, None, 4, 5]
    assert len(res.failures) == 1 and res.failures[0].items == [2, 3]
    assert res.failures[0].error == "ValueError: item 3 is broken"
    assert "always_fails" in res.failures[0].traceback


def test_bad_scheduler_argument():
    from auvsym.errors import UsageError

    with pytest.raises(UsageError):
        Engine(123)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- the kernel
def test_kernel_matches_full_simulation():
    """The kernel's statistics equal those of the full simulator's output series."""
    from auvsym.sim import simulate

    src = ProblemSource.of(PAPER_CONFIG)
    pb = problem_for(src)
    ks = KernelSettings.resolve(pb, horizon=8.0)
    k = Kernel(pb, ks)
    eta0 = pb.eta0 + np.array([0.1, -0.05, 0.02, 0.01, -0.02, 0.05])
    st = k.run(eta0, pb.nu0)
    # the same state through the full simulator (a problem built with that initial state)
    from auvsym.sim.roa import problem_with_initial_state

    ref = simulate(problem_with_initial_state(pb, eta0, pb.nu0), horizon=8.0)
    ser = ref.series()
    assert st.success and ref.success
    assert st.max_z == pytest.approx(float(ser["z_norm"].max()), rel=1e-12)
    win = ser["t"] >= 0.9 * ser["t"][-1]
    np.testing.assert_allclose(st.final_e1, np.abs(ser["e1"][win]).max(axis=0), rtol=1e-12)
    np.testing.assert_allclose(st.rms_e1, np.sqrt(np.mean(ser["e1"] ** 2, axis=0)), rtol=1e-12)
    np.testing.assert_allclose(st.e1_end, ser["e1"][-1], rtol=1e-12, atol=1e-15)
    # the rule: R_op = 1 and the threshold 1e-3
    assert st.converged(1.0, 1e-3) == bool(ser["z_norm"].max() <= 1.0 and
                                           np.abs(ser["e1"][win]).max() < 1e-3)


def test_kernel_sampled_mode_matches_simulate():
    from auvsym.sim import simulate

    pb = problem_for(ProblemSource.of(PAPER_CONFIG))
    ks = KernelSettings.resolve(pb, horizon=1.0, mode="sampled", rate=500.0)
    st = Kernel(pb, ks).run(pb.eta0, pb.nu0)
    ref = simulate(pb, mode="sampled", rate=500.0, horizon=1.0)
    ser = ref.series()
    assert st.success
    assert st.max_z == pytest.approx(float(ser["z_norm"].max()), rel=1e-12)
    np.testing.assert_allclose(st.e1_end, ser["e1"][-1], rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------------- cluster
@pytest.mark.slow
def test_local_cluster_matches_synchronous(tmp_path):
    """Two worker processes: the toy map and a short Monte Carlo study give the results of
    the synchronous path; a flaky task is retried; a broken one is reported."""
    import cloudpickle

    from auvsym.sim.roa import run_roa

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers need not import us
    src = ProblemSource.of(PAPER_CONFIG)
    pb = problem_for(src)
    ks = KernelSettings.resolve(pb, horizon=1.0)
    toy = [(3, k) for k in range(40)]
    study = functools.partial(run_roa, src, settings=ks, samples=3, radii=[1900.0, 2300.0],
                              seed=5)
    with Engine("synchronous", quiet=True) as eng:
        sync_toy = eng.map(toy_task, toy, batch=10).results
        sync_roa = study(eng)
    with Engine(None, workers=2, quiet=True, retries=1) as eng:
        assert eng.n_workers == 2
        got_toy = eng.map(toy_task, toy, batch=10)
        got_roa = study(eng, batch=2)
        flaky_res = eng.map(flaky, [(str(tmp_path / f"c{i}"), i) for i in range(3)], batch=1)
        broken = eng.map(always_fails, list(range(5)), batch=2)
    assert got_toy.ok and got_toy.results == sync_toy
    assert got_roa["failed_tasks"] == [] and len(got_roa["runs"]) == 6
    for a, b in zip(sync_roa["runs"], got_roa["runs"], strict=True):
        for key in ("e1_0", "e2_0", "s", "max_z", "final_e1", "converged", "rms_e1"):
            assert a[key] == b[key], key
    assert got_roa["radii"] == sync_roa["radii"]
    assert flaky_res.ok and flaky_res.results == [0, 10, 20]
    assert broken.results == [0, 1, None, None, 4]
    assert [f.items for f in broken.failures] == [[2, 3]]
    assert "item 3 is broken" in broken.failures[0].error
