"""auvsym.sim: what the closed loop does (installed from the repository's ``sim/``).

``simulate(problem)`` -> :class:`SimResult`; :mod:`.closed_loop` (the ODE, the IDAS DAE and the
sampled-data step), :mod:`.integrate`, :mod:`.outputs` (NPZ, CSV, summary.json), :mod:`.plots`
(the paper's Fig. 2 layout and more), :mod:`.validate` (Theorem 2's predictions along a run).
"""

from auvsym.sim.closed_loop import DiagnosedLoop
from auvsym.sim.integrate import INTEGRATORS, METHODS, MODES, SimResult, simulate

__all__ = ["DiagnosedLoop", "SimResult", "simulate", "INTEGRATORS", "METHODS", "MODES"]
