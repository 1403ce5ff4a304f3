"""The exported folder (:func:`export`: generated C, API C/H, ``main.c``, Makefile, vectors,
README, manifest with the structs' footprint) and its build (:func:`build`: ``make`` with a
plain error when there is no C compiler).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from auvsym._casadi.compile_cache import find_compiler
from auvsym.errors import CodegenError
from auvsym.export.csource import generate_sources, header_sizes, loops_sources
from auvsym.export.kernels import head, operation_count, renamed, step_functions
from auvsym.export.plan import (
    CFLAGS,
    INPUT,
    REAL_TYPES,
    ExportPlan,
    plan,
    thruster_set,
)
from auvsym.export.render import TEMPLATE_FILES, render, template_context
from auvsym.export.vectors import TestVectors, record

if TYPE_CHECKING:
    from auvsym.problem import Problem

__all__ = ["EmbeddedExport", "export", "build", "footprint"]

# ----------------------------------------------------------------------------- export
@dataclass
class EmbeddedExport:
    """What :func:`export` wrote.

    ``footprint_bytes`` are the ``sizeof`` of the API structs for the chosen scalar type on a
    target with 8-byte pointers (only ``work`` holds pointers); ``./replay`` prints the values
    of the target it runs on. ``operations`` counts the generated step (after ``cse``).
    ``allocation`` describes the thrust allocation in the step (rule, thrusters, limits), None
    when there is none (then :meth:`to_dict` leaves the key out).
    """

    out_dir: str
    prefix: str
    real: str
    rate_hz: float
    files: list[str]
    n_state: int
    sizes: dict[str, int]
    footprint_bytes: dict[str, int]
    operations: dict[str, int]
    vectors: dict = field(default_factory=dict)
    source_sha256: str = ""
    allocation: dict | None = None

    def to_dict(self) -> dict:
        out = asdict(self)
        if out["allocation"] is None:
            del out["allocation"]
        return out


def footprint(p: ExportPlan, sizes: dict[str, int]) -> dict[str, int]:
    """``sizeof`` of the API structs in bytes for the plan's scalar type on a target with
    8-byte pointers (only ``work`` holds pointers), from the signature and the generated
    code's work sizes ``sizes`` (SZ_ARG, SZ_RES, SZ_IW, SZ_W); ``./replay`` prints the values
    of the target it runs on."""
    sig = p.signature
    rb = 4 if p.real == "float" else 8
    ptr = 8
    iw_bytes = -(-max(1, sizes["SZ_IW"]) * 4 // rb) * rb  # padded to the alignment of w
    work_bytes = (sizes["SZ_ARG"] + sizes["SZ_RES"]) * ptr + iw_bytes + max(1, sizes["SZ_W"]) * rb
    work_bytes = -(-work_bytes // ptr) * ptr  # sizeof rounds up to the pointer alignment
    return {"state": (2 * sig.state.size + sig.captured.size) * rb + 2 * 4,
            "params": sig.gains.size * rb, "input": INPUT.size * rb,
            "output": sig.output.size * rb,
            "work": work_bytes, "work_w_only": sizes["SZ_W"] * rb}


def export(problem: Problem, out_dir: str | Path, *, real: str = "double",
           rate: float | None = None, prefix: str = "auvsym_ctrl",
           vectors_horizon: float | None = None, index: int = 0,
           avoid_stack: bool = False, allocation: bool = True,
           kernel: str = "auto") -> EmbeddedExport:
    """Write the standalone C controller folder for ``problem``.

    Parameters
    ----------
    problem : auvsym.problem.Problem
    out_dir : path
        Created if missing; files of a previous export are overwritten.
    real : {"double", "float"}
    rate : float, optional
        Controller rate (Hz); default the problem's ``simulation.rate``.
    prefix : str
        C identifier prefix of the API (``<prefix>_step``) and of the file names.
    vectors_horizon : float, optional
        Seconds of closed-loop run in the test vectors; default the trajectory horizon.
    index : int
        Which trajectory of the config the vectors fly.
    allocation : bool
        For a vehicle with thrusters, include the thrust allocation in the step (output ``u``,
        ``scale``; the rule of ``simulation.allocation``). No effect without thrusters.
    kernel : {"auto", "loops", "casadi"}
        How ``<prefix>_step_gen`` is written (:data:`KERNELS`): ``loops`` (the NN forward pass,
        the weight updates and the radial projection as C loops around a CasADi-generated
        head, :func:`loops_sources`; isotropic Gamma1, Gamma2 only) or ``casadi`` (the whole
        step as CasADi straight-line code); ``auto``: ``loops`` where it applies.
    """
    p = plan(problem, real=real, rate=rate, prefix=prefix, allocation=allocation,
             kernel=kernel)
    rate, kernel, sig, gen = p.rate, p.kernel, p.signature, p.gen
    horizon = float(problem.trajectories[index].horizon if vectors_horizon is None
                    else vectors_horizon)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    f_step, f_init = step_functions(p)
    f_step = renamed(f_step, f"{prefix}_step_gen")
    f_init = renamed(f_init, f"{prefix}_e2_0_gen")
    if kernel == "loops":
        f_head = renamed(head(p), f"{prefix}_head_gen")
        srcs = loops_sources(p, f_head, f_init, avoid_stack)
    else:
        srcs = generate_sources([f_step, f_init], gen, real, avoid_stack)
    sz_step = header_sizes(srcs[f"{gen}.h"], f"{prefix}_step_gen")
    sz_init = header_sizes(srcs[f"{gen}.h"], f"{prefix}_e2_0_gen")
    sizes = {k: max(sz_step[k], sz_init[k]) for k in sz_step}
    fp = footprint(p, sizes)
    loop = problem.closed_loop(index)
    p_c = loop.param_layout.get(problem.parameter_vector(index), "controller")
    ctx = template_context(p, sizes, p_c, f_init)
    files = {f"{gen}.c": srcs[f"{gen}.c"], f"{gen}.h": srcs[f"{gen}.h"]}
    for template, name in TEMPLATE_FILES.items():
        files[name.format(P=prefix)] = render(template, ctx)
    vectors = record(p, horizon, index=index)
    ops = operation_count(f_step)
    info = {"samples": vectors.n_samples, "horizon_s": horizon, "every": vectors.every,
            "trajectory": problem.trajectories[index].name, "tolerance": REAL_TYPES[real],
            "kernel": kernel}
    files["README.md"] = render("README.md.in", dict(
        ctx, N_SAMPLES=vectors.n_samples, HORIZON=f"{horizon:g}",
        TRAJ=problem.trajectories[index].name, OPS=ops["total"],
        OPS_DETAIL=", ".join(f"{k} {v}" for k, v in ops.items() if k != "total"),
        FP_STATE=fp["state"], FP_WORK=fp["work"], FP_PARAMS=fp["params"],
        GATE_NAME="run-scale" if real == "float" else "per-sample"))
    for name, text in files.items():
        (out / name).write_text(text)
    info["bytes"] = vectors.write(out / "vectors.bin")
    sha = hashlib.sha256("".join(files[k] for k in sorted(files)).encode()).hexdigest()
    result = EmbeddedExport(out_dir=str(out), prefix=prefix, real=real, rate_hz=rate,
                            files=sorted([*files, "vectors.bin", "manifest.json"]),
                            n_state=sig.state.size, sizes=sizes, footprint_bytes=fp,
                            operations=ops, vectors=info, source_sha256=sha,
                            allocation=_allocation_summary(p, vectors))
    version = ca.__version__  # type: ignore[attr-defined]  # not in CasADi's stubs
    manifest = dict(result.to_dict(), casadi_version=version, cflags=CFLAGS)
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return result


def _allocation_summary(p: ExportPlan, vectors: TestVectors) -> dict | None:
    """What the manifest records of the thrust allocation (None without one)."""
    problem = p.problem
    if p.signature.allocation is None:
        return None
    T = thruster_set(problem)
    scale = vectors.field("scale").ravel()
    return {"rule": problem.plant.allocation, "n_thrusters": T.n, "thrusters": list(T.names),
            "u_min": T.u_min.tolist(), "u_max": T.u_max.tolist(),
            "vectors_scaled_samples": int(np.count_nonzero(scale < 1.0)),
            "vectors_min_scale": float(scale.min()) if scale.size else 1.0}


# ----------------------------------------------------------------------------- build
def build(out_dir: str | Path, target: str = "test", cc: str | None = None,
          timeout: float = 600.0) -> subprocess.CompletedProcess:
    """Run ``make -C out_dir target``; raise :class:`CodegenError` with its output on failure.

    The compiler is :func:`auvsym._casadi.compile_cache.find_compiler` (``cc``, else
    ``AUVSYM_CC``, ``CC``, cc, gcc, clang), passed to make as ``CC``.
    """
    compiler = find_compiler(cc)
    if compiler is None:
        looked = cc or "AUVSYM_CC, CC, cc, gcc, clang"
        raise CodegenError(f"codegen: no C compiler found (looked for {looked}); install gcc "
                           "or set AUVSYM_CC to a compiler")
    make = shutil.which("make")
    if make is None:
        raise CodegenError("codegen: `make` not found on PATH; build the folder by hand "
                           "(see its README.md)")
    proc = subprocess.run([make, "-C", str(out_dir), target, f"CC={compiler}"],
                          capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).splitlines()[-30:])
        raise CodegenError(f"codegen: `make {target}` failed in {out_dir} "
                           f"(exit {proc.returncode}):\n{tail}")
    return proc
