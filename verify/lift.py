"""Bounds for every t >= 0: the sinusoids of time lifted to angles (docs/derivation.md D11).

Theorem 2 is a statement about all t >= 0, while a trajectory's ``horizon`` only says how long
it is sampled and simulated. Time enters the desired trajectories and the disturbances through
sinusoids ``sin(c t + b)``, ``cos(c t + b)`` (c independent of t: a number, or an expression of
the trajectory parameters) and through other functions of t (polynomials, ``exp(-t)``).
:func:`lift_time` rewrites the SX graph of a Function ``F(t, ...)``: every ``sin``/``cos`` whose
argument is affine in t becomes ``sin(n theta_g + b)`` with an angle ``theta_g`` in [0, 2 pi].

Why this covers every t >= 0: numeric frequencies are grouped when their ratios are rationals
with small numerators and denominators (every harmonic number ``|n| <= N_MAX``): with the group's
base frequency w0 (c = n w0 for each member), theta_g = w0 t mod 2 pi gives
``sin(c t + b) = sin(n theta_g + b)`` exactly, for every t. Frequencies in different groups get
independent angles: the set of their joint values is contained in the torus [0, 2 pi]^K, so the
sup over the angles is at or above the sup over t (for incommensurate frequencies the orbit is
dense in the torus, and the two sups are equal). A frequency that depends on the parameters gets
an angle of its own (theta = c(p) t mod 2 pi), shared only by structurally equal expressions.

When t still occurs after the rewrite (a bare t, a polynomial, ``exp(-t)``, the argument of a
sinusoid that is not affine in t), the lifted function is not returned: the figure is then a
sup over [0, T] only and says so (``t_domain``).
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import NamedTuple

import casadi as ca

from auvsym.verify.figures import ALL_TIME

__all__ = ["N_MAX", "ALL_TIME", "AngleGroup", "Lifted", "lift_time", "lifts", "orbit_period",
           "horizon_domain"]

#: The largest harmonic number |n| of a shared-angle group: a larger one would make the
#: enclosure over the angle oscillate n times and need that many more boxes.
N_MAX = 32
#: Two float frequencies are in a rational ratio p/q when the ratio of their floats is within
#: this relative distance of p/q (the floats of exact decimals differ from them by a few ulp).
_RATIO_TOL = 8 * 2.0**-52


def horizon_domain(T: float) -> str:
    """The t_domain of a figure that holds on [0, T] only."""
    return f"[0, {T:g}]"


class AngleGroup(NamedTuple):
    """Frequencies that share one angle theta = base t mod 2 pi: member k is
    ``harmonics[k] * base``. ``base`` is None for a frequency that depends on the parameters
    (one member, harmonic 1)."""

    base: float | None
    harmonics: tuple[int, ...]
    frequencies: tuple[float, ...]


class Lifted(NamedTuple):
    """What :func:`lift_time` found.

    ``function`` takes (angles (K,), the other inputs of F in their order) and is None when t
    still occurs after the rewrite (``all_time`` False; ``reason`` says why). ``split`` lists
    the angles worth bisecting in a branch and bound (those of the frequencies the caller
    named, by default all)."""

    function: ca.Function | None
    all_time: bool
    groups: tuple[AngleGroup, ...]
    split: tuple[int, ...]
    reason: str

    @property
    def n_angles(self) -> int:
        return len(self.groups)


def _group_numeric(freqs: list[float]) -> list[tuple[float, dict[float, int]]]:
    """Greedy grouping of |frequencies| into (base, {frequency: harmonic}) with rational
    ratios and every |harmonic| <= N_MAX. Signs are applied by the caller."""
    groups: list[tuple[float, dict[float, int]]] = []
    for w in sorted(set(abs(f) for f in freqs if f != 0.0)):
        placed = False
        for gi, (base, members) in enumerate(groups):
            ratio = w / base
            frac = Fraction(ratio).limit_denominator(N_MAX)
            if frac.numerator == 0 or abs(frac - Fraction(ratio)) > _RATIO_TOL * ratio:
                continue
            q = frac.denominator
            new = {f: n * q for f, n in members.items()}
            new[w] = frac.numerator
            if max(new.values()) > N_MAX:
                continue
            groups[gi] = (base / q, new)
            placed = True
            break
        if not placed:
            groups.append((w, {w: 1}))
    return groups


# per register of the SX program: (depends on t, numeric coefficient of t or None when the
# coefficient is not a number, a numeric value when the register is a constant)
class _Info(NamedTuple):
    dep: bool
    affine: bool
    coef: float | None
    const: float | None


_LINEAR = {ca.OP_ADD, ca.OP_SUB}
_TRIG = {ca.OP_SIN, ca.OP_COS}


def _analyse(F: ca.Function, t_index: int) -> tuple[list[float], bool, bool]:
    """First pass over F's instructions: the numeric frequencies of the sinusoids whose argument
    is affine in t (with a numeric coefficient), whether a parametric one exists, and whether
    t remains once they are lifted (an output reached by t other than through them)."""
    info: dict[int, _Info] = {}
    freqs: list[float] = []
    parametric = False
    remains = False
    for k in range(F.n_instructions()):
        op = F.instruction_id(k)
        ins, outs = list(F.instruction_input(k)), list(F.instruction_output(k))
        if op == ca.OP_OUTPUT:
            remains = remains or info[ins[0]].dep
            continue
        if op == ca.OP_INPUT:
            if ins[0] == t_index:
                info[outs[0]] = _Info(True, True, 1.0, None)
            else:
                info[outs[0]] = _Info(False, True, 0.0, None)
            continue
        if op == ca.OP_CONST:
            info[outs[0]] = _Info(False, True, 0.0, float(F.instruction_constant(k)))
            continue
        a = info[ins[0]]
        b = info[ins[1]] if len(ins) > 1 else None
        if op in _TRIG and a.dep and a.affine and a.coef != 0.0:
            if a.coef is None:
                parametric = True
            else:
                freqs.append(a.coef)
            info[outs[0]] = _Info(False, True, 0.0, None)
            continue
        info[outs[0]] = _propagate(op, a, b)
    return freqs, parametric, remains


def lifts(F: ca.Function, t_index: int = 0) -> bool:
    """Whether :func:`lift_time` would eliminate t from F (its first pass only, without
    rebuilding the graph)."""
    if not F.is_a("SXFunction"):
        F = F.expand()
    return not _analyse(F, t_index)[2]


def orbit_period(F: ca.Function, t_index: int = 0) -> float | None:
    """The time after which every lifted angle of F has covered its circle once: 2 pi over the
    smallest base frequency, when F lifts (no t left), has numeric frequencies only, and at
    least one; else None. Sampling t over [0, period] reaches every value a shared-angle group
    takes, so estimates from there are attained values of the sup over t >= 0."""
    if not F.is_a("SXFunction"):
        F = F.expand()
    freqs, parametric, remains = _analyse(F, t_index)
    if remains or parametric or not any(freqs):
        return None
    return 2 * math.pi / min(base for base, _members in _group_numeric(freqs))


def _propagate(op: int, a: _Info, b: _Info | None) -> _Info:
    dep = a.dep or (b is not None and b.dep)
    const = None
    if not dep and a.const is not None and (b is None or b.const is not None):
        try:
            if b is None:
                const = float(ca.SX.unary(op, ca.SX(a.const)))
            else:
                const = float(ca.SX.binary(op, ca.SX(a.const), ca.SX(float(b.const))))  # type: ignore[arg-type]
        except (RuntimeError, TypeError, ValueError):
            const = None
    if not dep:
        return _Info(False, True, 0.0, const)
    if op == ca.OP_ASSIGN:
        return a
    if op == ca.OP_NEG:
        return _Info(True, a.affine, None if a.coef is None else -a.coef, None)
    if op == ca.OP_TWICE:
        return _Info(True, a.affine, None if a.coef is None else 2 * a.coef, None)
    if b is None:
        return _Info(True, False, None, None)
    if op in _LINEAR and a.affine and b.affine:
        sign = 1.0 if op == ca.OP_ADD else -1.0
        coef = None if a.coef is None or b.coef is None else a.coef + sign * b.coef
        return _Info(True, True, coef, None)
    if op == ca.OP_MUL and a.affine and b.affine and not (a.dep and b.dep):
        lin, other = (a, b) if a.dep else (b, a)
        coef = None if lin.coef is None or other.const is None else lin.coef * other.const
        return _Info(True, True, coef, None)
    if op == ca.OP_DIV and a.affine and a.dep and not b.dep:
        coef = None if a.coef is None or b.const is None or b.const == 0 else a.coef / b.const
        return _Info(True, True, coef, None)
    return _Info(True, False, None, None)


def lift_time(F: ca.Function, t_index: int = 0,
              split_frequencies: list[float] | None = None) -> Lifted:
    """Rewrite ``F(..., t, ...)`` (input ``t_index`` a scalar t) with its sinusoids of t on
    angles; see the module docstring for why the lifted function's sup over the angles bounds
    F's sup over every t >= 0.

    Parameters
    ----------
    F : casadi.Function
        An SX function (an MX one is expanded).
    t_index : int
        The input that is time.
    split_frequencies : list of float, optional
        The angles of the groups holding one of these |frequencies| are the ones worth
        splitting (``Lifted.split``); default: every numeric group. Parametric angles are
        always split.
    """
    if not F.is_a("SXFunction"):
        F = F.expand()
    freqs, _parametric, _remains = _analyse(F, t_index)
    numeric = _group_numeric(freqs)
    harmonic: dict[float, tuple[int, int]] = {}
    for gi, (_base, members) in enumerate(numeric):
        for f, n in members.items():
            harmonic[f] = (gi, n)
    angles = [ca.SX.sym(f"theta_{gi}") for gi in range(len(numeric))]
    groups = [AngleGroup(base, tuple(members.values()), tuple(members))
              for base, members in numeric]
    param_coefs: list[tuple[ca.SX, ca.SX]] = []

    ins_new = [ca.SX.sym(F.name_in(i), F.sparsity_in(i)) for i in range(F.n_in())]
    t_sym = ins_new[t_index]
    # per register: value, and (dep, affine, numeric coef, const, SX coef, SX rest) where
    # value = coef * t + rest when affine
    val: dict[int, ca.SX] = {}
    inf: dict[int, _Info] = {}
    cs: dict[int, ca.SX] = {}
    rs: dict[int, ca.SX] = {}
    outs_nz: list[dict[int, ca.SX]] = [dict() for _ in range(F.n_out())]
    zero = ca.SX(0)
    for k in range(F.n_instructions()):
        op = F.instruction_id(k)
        ins, outs = list(F.instruction_input(k)), list(F.instruction_output(k))
        if op == ca.OP_OUTPUT:
            outs_nz[outs[0]][outs[1]] = val[ins[0]]
            continue
        o = outs[0]
        if op == ca.OP_INPUT:
            x = ins_new[ins[0]].nz[ins[1]]
            val[o] = x
            if ins[0] == t_index:
                inf[o], cs[o], rs[o] = _Info(True, True, 1.0, None), ca.SX(1), zero
            else:
                inf[o], cs[o], rs[o] = _Info(False, True, 0.0, None), zero, x
            continue
        if op == ca.OP_CONST:
            c = float(F.instruction_constant(k))
            val[o] = ca.SX(c)
            inf[o], cs[o], rs[o] = _Info(False, True, 0.0, c), zero, val[o]
            continue
        a = ins[0]
        b = ins[1] if len(ins) > 1 else None
        ia, ib = inf[a], (inf[b] if b is not None else None)
        if op in _TRIG and ia.dep and ia.affine and ia.coef != 0.0:
            theta, n = _angle(ia, cs[a], harmonic, angles, groups, param_coefs)
            val[o] = ca.SX.unary(op, n * theta + rs[a])
            inf[o], cs[o], rs[o] = _Info(False, True, 0.0, None), zero, val[o]
            continue
        value = ca.SX.unary(op, val[a]) if b is None else ca.SX.binary(op, val[a], val[b])
        new = _propagate(op, ia, ib)
        # the parts read the argument registers: before o (which may be one of them) is written
        parts = (_affine_parts(op, a, b, ia, ib, cs, rs, val) if new.dep and new.affine
                 else (zero, value if not new.dep else zero))
        val[o], inf[o] = value, new
        cs[o], rs[o] = parts
    outs_new = []
    for i in range(F.n_out()):
        sp = F.sparsity_out(i)
        nz = [outs_nz[i].get(j, zero) for j in range(sp.nnz())]
        outs_new.append(ca.SX(sp, ca.vertcat(*nz)) if nz else ca.SX(sp))
    others = [x for i, x in enumerate(ins_new) if i != t_index]
    all_out = ca.vertcat(*[ca.vec(x) for x in outs_new]) if outs_new else ca.SX(0, 1)
    if ca.depends_on(all_out, t_sym):
        return Lifted(None, False, tuple(groups), (), "t occurs outside sinusoids of an "
                      "argument affine in t (a polynomial, an exponential, a bare t)")
    theta = ca.vertcat(*angles) if angles else ca.SX(0, 1)
    names_in = ["angles", *[F.name_in(i) for i in range(F.n_in()) if i != t_index]]
    G = ca.Function(f"{F.name()}_lifted", [theta, *others], outs_new, names_in,
                    [F.name_out(i) for i in range(F.n_out())])
    wanted = None if split_frequencies is None else {abs(f) for f in split_frequencies}
    split = tuple(gi for gi, g in enumerate(groups)
                  if g.base is None or wanted is None or wanted & set(g.frequencies))
    return Lifted(G, True, tuple(groups), split, "")


def _affine_parts(op, a, b, ia, ib, cs, rs, val):
    """The SX coefficient of t and the rest of an affine register (see _propagate)."""
    if op == ca.OP_ASSIGN:
        return cs[a], rs[a]
    if op == ca.OP_NEG:
        return -cs[a], -rs[a]
    if op == ca.OP_TWICE:
        return 2 * cs[a], 2 * rs[a]
    if op == ca.OP_ADD:
        return cs[a] + cs[b], rs[a] + rs[b]
    if op == ca.OP_SUB:
        return cs[a] - cs[b], rs[a] - rs[b]
    if op == ca.OP_MUL:
        lin, other = (a, b) if ia.dep else (b, a)
        return cs[lin] * val[other], rs[lin] * val[other]
    if op == ca.OP_DIV:
        return cs[a] / val[b], rs[a] / val[b]
    raise AssertionError(f"lift: opcode {op} marked affine")  # pragma: no cover


def _angle(ia: _Info, coef: ca.SX, harmonic, angles, groups, param_coefs):
    """The angle variable and harmonic number of a sinusoid of coefficient ``coef``."""
    if ia.coef is not None:
        gi, n = harmonic[abs(ia.coef)]
        return angles[gi], int(math.copysign(n, ia.coef))
    for c, th in param_coefs:
        if ca.is_equal(c, coef, 20):
            return th, 1
        if ca.is_equal(c, -coef, 20):
            return th, -1
    th = ca.SX.sym(f"theta_p{len(param_coefs)}")
    param_coefs.append((coef, th))
    angles.append(th)
    groups.append(AngleGroup(None, (1,), ()))
    return th, 1
