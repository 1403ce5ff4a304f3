"""Standalone C export of the discrete-time controller (``auvsym codegen``).

The exported code is the controller's :meth:`~auvsym.control.Controller.step` at the
configured rate (for ``rise_nn``: explicit Euler for v, W_hat, V_hat, radial projection after
the step; the same Function the sampled-data simulation runs), generated with
``casadi_int = int``, plus a small API over it rendered from the Jinja2 templates in
``auvsym/export/templates/``. Kernel ``loops`` (:data:`KERNELS`, the default for isotropic
adaptation gains): the network, the weight updates and the projection as C loops
(``templates/kernel.c.in``) around the CasADi code of the rest (:func:`head_function`); kernel
``casadi``: the whole step as CasADi code. The folder is self-contained: C99, no CasADi
runtime, no malloc, every buffer owned by the caller and sized by macros in the header.

For a vehicle with thrusters (:func:`auvsym.model.actuation.thrusters_of`) the step also
allocates tau to thrust commands by the plant's own rule (:meth:`Plant.thrust
<auvsym.plant.Plant.thrust>`: the weighted pseudo-inverse, then ``simulation.allocation``,
direction-preserving scaling or a clip; the constant matrices baked into the generated code)
and the output struct gains ``u`` and ``scale`` (:func:`allocation_layout`); ``allocation=False``
(``--no-allocation``) or a vehicle without thrusters exports tau only.

Every size, offset and argument index of the C side comes from layout objects
(:mod:`auvsym.layout`), never from literals: :func:`c_signature` maps the controller's
``state_layout`` and ``param_layout`` and the jet columns onto the C structs and the generated
functions' arguments, and the templates loop over it.

The export is planned once (:func:`~auvsym.export.plan.plan` -> :class:`ExportPlan`: the C
signature, the layouts, the allocation, the kernel, the scalar type, the rate, the names), then
each stage takes the plan (each callable alone, docs/architecture.md "codegen in stages"):

* :mod:`.kernels` -- :func:`c_functions` / ``step_functions``: the two CasADi Functions with the
  C-side signature (step, e2(0)); ``head``: the ``loops`` kernel's CasADi part, the
  controller's own :meth:`~auvsym.control.RiseNN.step_head`;
* :mod:`.csource` -- :func:`generate_sources`: their C text (float mode maps the math calls to
  ``sinf``, ...); :func:`loops_sources`: the same for the ``loops`` kernel (head, e2(0), the
  rendered loops);
* :mod:`.vectors` -- :func:`record_vectors`: test vectors from the Python closed loop
  (:meth:`ClosedLoop.sample_function <auvsym.closed_loop.ClosedLoop.sample_function>`);
* :mod:`.render` -- the templates and the data they read;
* :mod:`.folder` -- :func:`export`: the folder (generated C, API C/H, ``main.c``, Makefile,
  vectors, README, manifest); :func:`build`: ``make -C DIR TARGET`` with a plain error when
  there is no C compiler.

This module gathers their public names (``auvsym.export.embedded`` is the export's API).
"""

from __future__ import annotations

from auvsym.export.csource import float_math, generate_sources, header_sizes, loops_sources
from auvsym.export.folder import EmbeddedExport, build, export, footprint
from auvsym.export.kernels import c_functions, head, head_function, operation_count, step_functions
from auvsym.export.plan import (
    CFLAGS,
    INPUT,
    KERNELS,
    OUTPUT,
    REAL_TYPES,
    VECTOR_LAYOUT,
    VECTORS,
    CSignature,
    ExportPlan,
    allocation_layout,
    allocation_outputs,
    c_signature,
    loops_apply,
    output_layout,
    plan,
    vectors_layout,
)
from auvsym.export.render import render
from auvsym.export.vectors import TestVectors, record, record_vectors

__all__ = [
    "REAL_TYPES",
    "CFLAGS",
    "INPUT",
    "OUTPUT",
    "VECTORS",
    "VECTOR_LAYOUT",
    "ExportPlan",
    "plan",
    "allocation_layout",
    "output_layout",
    "vectors_layout",
    "allocation_outputs",
    "CSignature",
    "EmbeddedExport",
    "TestVectors",
    "c_signature",
    "c_functions",
    "step_functions",
    "KERNELS",
    "loops_apply",
    "head_function",
    "head",
    "operation_count",
    "float_math",
    "header_sizes",
    "generate_sources",
    "loops_sources",
    "record_vectors",
    "record",
    "render",
    "footprint",
    "export",
    "build",
]
