"""The bounds of Theorem 2 over the trajectory set and the operating region (SPEC section 6).

For each figure: an *estimate* (sampling + local maximisation, :mod:`.sampling`: a lower bound
of the sup) and, where one is available, a certified *bound* (closed forms through the weight
radii and the logistic's derivative bounds, or interval arithmetic with branch and bound over
time and trajectory parameters, :mod:`.interval`, :mod:`.branch_and_bound`). See
docs/check-gains.md for every figure.

Domains (SPEC section 6): t in [0, T] and the trajectory parameters in their box, for every
trajectory of the set; z = [e1; e2; r] in the ball ||z|| <= R_op; ||r_dot|| <= r_dot_max (an
assumption, needed by tau_d_ddot); ||W_hat||_F^2 <= W_B, ||V_hat||_F^2 <= V_B.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from auvsym import kinematics as kin
from auvsym import network as nn
from auvsym.controller import gain_vector

from .figures import Bounds, Figure
from .sampling import (
    Block,
    Domain,
    _split,
    estimate_sup,
    evaluate_samples,
    local_max,
    local_problem,
    sample_domain,
)

__all__ = ["estimate_bounds", "BoundSettings"]

_AXES = ("x", "y", "z", "phi", "theta", "psi")


class BoundSettings:
    """Sampling effort and what to certify."""

    def __init__(self, samples: int = 20000, seed: int = 0, multistart: int = 8,
                 rho_points: int = 6, certify: bool = True, interval_boxes: int = 1024,
                 progress=None):
        self.samples = int(samples)
        self.seed = int(seed)
        self.multistart = int(multistart)
        self.rho_points = int(rho_points)
        self.certify = bool(certify)
        self.interval_boxes = int(interval_boxes)
        self.progress = progress

    def to_dict(self) -> dict:
        return {"samples": self.samples, "seed": self.seed, "multistart": self.multistart,
                "rho_points": self.rho_points, "certify": self.certify,
                "interval_boxes": self.interval_boxes}


def _tick(settings, label):
    if settings.progress is not None:
        settings.progress(label)


# ---------------------------------------------------------------------- function builders
class _Builder:
    """CasADi Functions of (t, p, ...) for one trajectory, inputs in Domain block order."""

    def __init__(self, problem, traj):
        self.problem = problem
        self.es = problem.error_system
        self.traj = traj
        self.t = ca.SX.sym("t")
        self.p = ca.SX.sym("p", traj.n_parameters)
        self.jet = traj.jet_expr(self.t, self.p)

    def time_blocks(self):
        tr = self.traj
        return [Block.interval("t", 0.0, tr.horizon),
                Block.interval("p", tr.box[:, 0] if tr.n_parameters else [],
                               tr.box[:, 1] if tr.n_parameters else [])]

    def fn(self, name, extra_syms, out):
        safe = "".join(ch if ch.isalnum() else "_" for ch in name).strip("_")
        while "__" in safe:
            safe = safe.replace("__", "_")
        return ca.Function(safe or "f", [self.t, self.p, *extra_syms], [out])


def _z_syms():
    return ca.SX.sym("z", 18)


def _est(F, blocks, settings, salt, **kw):
    kw.setdefault("multistart", settings.multistart)
    return estimate_sup(F, Domain(tuple(blocks)), samples=settings.samples,
                        seed=settings.seed + salt, **kw)


def _certify(F, blocks, settings, split_names=("t", "p"), components=True):
    """Certified sup of ||F|| and per-component maxima by interval B&B, or (None, None, msg)."""
    if not settings.certify:
        return None, None, "not requested (--no-certify)"
    from . import branch_and_bound as bb
    los, his, split, k = [], [], [], 0
    for b in blocks:
        lo, hi = b.box()
        los.append(lo)
        his.append(hi)
        if b.name in split_names:
            split += list(range(k, k + b.size))
        k += b.size
    x = ca.SX.sym("x", k)
    args, j = [], 0
    for b in blocks:
        args.append(x[j : j + b.size])
        j += b.size
    G = ca.Function("G", [x], [F(*args)])
    lo, hi = np.concatenate(los), np.concatenate(his)
    try:
        res = bb.maximize_norm(G, lo, hi, split=split, max_boxes=settings.interval_boxes)
    except (NotImplementedError, ValueError) as exc:
        return None, None, f"interval arithmetic failed: {exc}"
    comp = _component_bound(G, lo, hi, split) if components else None
    upper = float(res.upper)
    msg = (f"interval arithmetic, branch and bound over {', '.join(split_names)} "
           f"({res.boxes_evaluated} boxes{'' if res.converged else ', not converged'})")
    return upper, comp, msg


def _component_bound(G, lo, hi, split, pieces: int = 64):
    """Per-component sup |G_i|, certified: one vectorised interval evaluation over ``pieces``
    sub-boxes that split the first split dimension (time) evenly and cover the whole box."""
    try:
        d = split[0] if split else None
        K = pieces if d is not None and hi[d] > lo[d] else 1
        los = np.repeat(lo[:, None], K, axis=1)
        his = np.repeat(hi[:, None], K, axis=1)
        if K > 1:
            edges = np.linspace(lo[d], hi[d], K + 1)
            edges[-1] = hi[d]
            los[d], his[d] = edges[:-1], edges[1:]
        from .interval import IntervalFunction

        f = IntervalFunction(G)
        olo, ohi = f.evaluate([los], [his])
        mag = np.maximum(np.abs(olo[0]), np.abs(ohi[0]))
        comp = np.max(mag, axis=1)
        return np.where(np.isnan(comp), np.inf, comp)
    except (NotImplementedError, ValueError):
        return None


# ---------------------------------------------------------------------- the figures
def _trajectory_sups(problem, settings):
    """sup ||eta_d^(k)||, k = 0..4, and of gamma_d, gamma_d_dot, gamma_d_ddot (all trajs)."""
    out = {"eta_d": {}, "gamma_d": {}, "growing": {}}
    best = {}
    for traj in problem.trajectories:
        b = _Builder(problem, traj)
        jet = b.jet
        series = {f"eta_d^({k})": jet[:, k] for k in range(5)}
        series["gamma_d"] = nn.gamma_d(jet)
        series["gamma_d_dot"] = nn.gamma_d_dot(jet)
        series["gamma_d_ddot"] = ca.vertcat(0, jet[:, 2], jet[:, 3], jet[:, 4])
        for salt, (name, ex) in enumerate(series.items()):
            F = b.fn(name, [], ex)
            blocks = b.time_blocks()
            est = _est(F, blocks, settings, 100 + salt, multistart=min(settings.multistart, 3))
            bnd, comp, how = _certify(F, blocks, settings)
            prev = best.get(name)
            if prev is None or est.value > prev[0]:
                best[name] = (est.value, bnd, how, traj.name, est.where, est.components)
            elif bnd is not None and prev[1] is not None:
                best[name] = (prev[0], max(prev[1], bnd), *prev[2:])
        out["growing"][traj.name] = [
            {"component": _AXES[i], "order": k} for i, k in traj.growing_components()]
    for name, (e, bnd, how, tname, where, comp) in best.items():
        fig = Figure.combine(name, estimate=e, bound=bnd, bound_method=how,
                             where={"trajectory": tname, **where}, components_est=comp)
        (out["gamma_d"] if name.startswith("gamma") else out["eta_d"])[name] = fig
    return out


def _jbar(problem, settings):
    """Jbar = sup max(||J||_2, ||J^-1||_2) and delta = min sigma_min(J) over the region."""
    R = problem.config.region.R_op
    cos_min = problem.cos_min
    est_J, est_Ji, bounds = 0.0, 0.0, []
    where = {}
    theta_hi = 0.0
    for ti, traj in enumerate(problem.trajectories):
        b = _Builder(problem, traj)
        e1 = ca.SX.sym("e1", 6)
        eta = b.jet[:, 0] - e1
        blocks = [*b.time_blocks(), Block.ball("e1", 6, R)]
        # pitch range first: the singularity must be outside the region
        Fth = b.fn("theta", [e1], eta[4])
        th_est = _est(Fth, blocks, settings, 7, multistart=2)
        th_b, _, _ = _certify(Fth, blocks, settings)
        theta_hi = max(theta_hi, th_b if th_b is not None else th_est.value)
        if math.cos(min(theta_hi, math.pi / 2)) < cos_min:
            from auvsym.errors import SingularityError

            raise SingularityError(
                f"region.R_op: the operating region reaches |theta| = {theta_hi:.4g} rad "
                f"({math.degrees(theta_hi):.2f} deg) on trajectory `{traj.name}`, within the "
                f"Euler singularity (|cos(theta)| < region.cos_min = {cos_min:g}); Jbar and "
                f"every bound through J are infinite there: reduce region.R_op or keep the "
                f"desired pitch away from +-90 deg")
        FJ = b.fn("J", [e1], ca.vec(kin.J_function()(eta)))
        FJi = b.fn("Ji", [e1], ca.vec(kin.J_inv_function()(eta)))
        # estimate: exact 2-norms at samples (not the Frobenius norms the bound uses)
        rng = np.random.default_rng(settings.seed + 11 + ti)
        cols = sample_domain(Domain(tuple(blocks)), min(settings.samples, 20000), rng)
        n = cols[0].shape[1]
        Jv = np.asarray(FJ.map(n)(*cols)).T.reshape(n, 6, 6, order="F")
        Jiv = np.asarray(FJi.map(n)(*cols)).T.reshape(n, 6, 6, order="F")
        nJ = np.linalg.norm(Jv, 2, axis=(1, 2))
        nJi = np.linalg.norm(Jiv, 2, axis=(1, 2))
        if nJ.max() > est_J:
            i = int(np.argmax(nJ))
            est_J = float(nJ[i])
            where = {"trajectory": traj.name, "t": float(cols[0][0, i]),
                     "e1": cols[2][:, i].tolist()}
        est_Ji = max(est_Ji, float(nJi.max()))
        # certified: ||blkdiag(J1, J2)||_2 = max(1, ||J2||_2) (J1 orthogonal), and
        # ||A||_2 <= min(||A||_F, sqrt(||A||_1 ||A||_inf)); the same for J^-1 with J2^-1
        bJ = _certified_2norm(kin.J2_expr(eta), b, e1, blocks, settings)
        bJi = _certified_2norm(kin.J2_inv_expr(eta), b, e1, blocks, settings)
        if bJ is not None and bJi is not None:
            how = ("interval arithmetic, branch and bound over t, p; ||J||_2 = max(1, "
                   "||J2||_2) <= max(1, min(||J2||_F, sqrt(||J2||_1 ||J2||_inf)))")
            bounds.append((max(1.0, bJ), max(1.0, bJi), how))
    if bounds:
        bJ = max(x[0] for x in bounds)
        bJi = max(x[1] for x in bounds)
        bound = max(bJ, bJi)
        how = bounds[0][2]
    else:
        bound, bJi, how = None, None, ""
    jbar = Figure.combine("Jbar", estimate=max(est_J, est_Ji), bound=bound, bound_method=how,
                          where=where,
                          dominant="||J|| (1/cos(theta) in J2)" if est_J >= est_Ji
                          else "||J^-1||",
                          note="J1 is orthogonal, so Jbar >= 1 always")
    # delta = min singular value of J = 1 / sup ||J^-1||_2
    if bJi:
        delta = Figure("delta", 1.0 / bJi, "bound", estimate=1.0 / est_Ji, bound=1.0 / bJi,
                       bound_method="1 / (certified sup ||J^-1||): a certified LOWER bound",
                       note="Remark 1: sigma_min(J) >= delta on the region")
    else:
        delta = Figure("delta", 1.0 / est_Ji, "estimate", estimate=1.0 / est_Ji,
                       note="1 / (largest ||J^-1|| found): an upper bound of the true delta")
    return jbar, delta, theta_hi


def _certified_2norm(A, b, e1, blocks, settings):
    """Certified sup of an upper bound of ||A||_2 over the blocks, or None."""
    absA = ca.fabs(A)
    f_1inf = ca.sqrt(ca.mmax(ca.sum2(absA)) * ca.mmax(ca.sum1(absA)))
    out = []
    for name, ex in (("A_1inf", f_1inf), ("A_F", ca.vec(A))):
        ub, _, _ = _certify(b.fn(name, [e1], ex), blocks, settings, components=False)
        if ub is not None:
            out.append(ub)
    return min(out) if out else None


def _zeta13(problem, settings, gains):
    """zeta1 >= sup ||N_d||, zeta3 >= sup ||N_d_dot|| over trajectories x region."""
    R = problem.config.region.R_op
    rdm = problem.config.region.r_dot_max
    es = problem.error_system
    g = ca.DM(gain_vector(gains))
    res = {}
    for which, out_i, salt in (("zeta1", 0, 21), ("zeta3", 1, 23)):
        best = None
        for traj in problem.trajectories:
            b = _Builder(problem, traj)
            z = _z_syms()
            rd = ca.SX.sym("r_dot", 6)
            outs = es.N_d_function(b.t, z[0:6], z[6:12], z[12:18], rd, b.jet, g)
            F = b.fn(which, [z, rd], outs[out_i])
            fd = es.f_d_function(b.jet)[1 + out_i]
            blocks = [*b.time_blocks(), Block.ball("z", 18, R), Block.ball("r_dot", 6, rdm)]
            if out_i == 0:
                blocks[-1] = Block.fixed("r_dot", np.zeros(6))
            est = _est(F, blocks, settings, salt)
            bnd, comp_b, how = _certify(F, blocks, settings)
            # dominant term at the argmax: the trajectory part f_d^(k) or the disturbance part
            Ffd = ca.Function("fd", [b.t, b.p], [fd])
            fdv = float(np.linalg.norm(np.asarray(Ffd(est.where["t"], est.where["p"]))))
            cand = (est, bnd, comp_b, how, traj.name, fdv)
            if best is None or est.value > best[0].value:
                best = cand
        est, bnd, comp_b, how, tname, fdv = best
        k = "" if out_i == 0 else "d"
        dom = (f"f_d_{k}dot (trajectory part, {fdv:.3g} at the argmax)" if fdv >= 0.5 * est.value
               else f"tau_d_{k}dot (disturbance part; f_d_{k}dot is {fdv:.3g} at the argmax)")
        where = {"trajectory": tname, "t": est.where["t"][0], "p": est.where["p"],
                 "z_norm": float(np.linalg.norm(est.where["z"]))}
        res[which] = Figure.combine(which, estimate=est.value, bound=bnd, bound_method=how,
                                    where=where, components_est=est.components,
                                    components_bound=comp_b, dominant=dom)
    return res["zeta1"], res["zeta3"]


def _weight_blocks(problem):
    c = problem.controller
    return [Block.ball("W_hat", c.n_W, math.sqrt(c.W_B)), Block.ball("V_hat", c.n_V,
                                                                      math.sqrt(c.V_B))]


def _kappa(G):
    ev = np.linalg.eigvalsh(G)
    return float(ev.max() / ev.min()), float(ev.max())


def _zeta245(problem, settings, traj_sups):
    """zeta2 (N_B), zeta4 + zeta5 ||e2|| (N_B_dot): estimates and closed-form bounds."""
    c = problem.controller
    es = problem.error_system
    sW, sV = math.sqrt(c.W_B), math.sqrt(c.V_B)
    g0 = traj_sups["gamma_d"]["gamma_d"].value
    g1 = traj_sups["gamma_d"]["gamma_d_dot"].value
    g2 = traj_sups["gamma_d"]["gamma_d_ddot"].value
    d1, d2 = nn.LOGISTIC_D1_MAX, nn.LOGISTIC_D2_MAX
    k1, l1 = _kappa(c.Gamma1)
    k2, l2 = _kappa(c.Gamma2)
    certified = all(traj_sups["gamma_d"][k].method == "bound"
                    for k in ("gamma_d", "gamma_d_dot", "gamma_d_ddot"))
    how_g = "sups of ||gamma_d^(k)|| certified" if certified else \
        "sups of ||gamma_d^(k)|| are estimates, so this is NOT certified"
    # closed forms (docs/check-gains.md)
    b2 = d1 * sW * sV * g1
    t4a = d1 * sW * sV * g2
    t4b = d2 * sW * c.V_B * g1**2
    b4 = t4a + t4b
    t5a = k1 * l1 * d1**2 * c.V_B * g1**2
    t5b = k2 * l2 * d1**2 * c.W_B * g1**2
    t5c = k2 * l2 * d2 * d1 * c.W_B * sV * g1**2 * g0
    b5 = t5a + t5b + t5c
    ests = {}
    for which, salt in (("zeta2", 31), ("zeta4", 33), ("zeta5", 35)):
        best = None
        for traj in problem.trajectories:
            b = _Builder(problem, traj)
            W = ca.SX.sym("W", c.n_W)
            V = ca.SX.sym("V", c.n_V)
            Wm, Vm = ca.reshape(W, *c.W_shape), ca.reshape(V, *c.V_shape)
            blocks = [*b.time_blocks(), *_weight_blocks(problem)]
            if which == "zeta2":
                out = es.N_B_function(Wm, Vm, b.jet, ca.DM.zeros(6))[0]
                F = b.fn(which, [W, V], out)
            elif which == "zeta4":
                out = es.N_B_function(Wm, Vm, b.jet, ca.DM.zeros(6))[1]
                F = b.fn(which, [W, V], out)
            else:
                u = ca.SX.sym("u", 6)
                out = es.N_B_function(Wm, Vm, b.jet, u)[1] - \
                    es.N_B_function(Wm, Vm, b.jet, ca.DM.zeros(6))[1]
                F = b.fn(which, [W, V, u], out)
                blocks.append(Block.ball("e2_unit", 6, 1.0))
            est = _est(F, blocks, settings, salt)
            if best is None or est.value > best[0].value:
                best = (est, traj.name)
        ests[which] = best
    tag = f"closed form ({how_g})"

    def mk(which, closed_form, dom, note=""):
        est, tname = ests[which]
        if not certified:
            note = f"{note}; closed form {closed_form:.4g} uses estimated sups".lstrip("; ")
        # each component is at most the norm: the closed form bounds every component too
        return Figure.combine(which, estimate=est.value,
                              bound=closed_form if certified else None,
                              bound_method=tag if certified else "",
                              where={"trajectory": tname, "t": est.where["t"][0],
                                     "p": est.where["p"],
                                     "W_hat_norm": float(np.linalg.norm(est.where["W_hat"])),
                                     "V_hat_norm": float(np.linalg.norm(est.where["V_hat"]))},
                              components_est=est.components,
                              components_bound=np.full(6, closed_form) if certified else None,
                              dominant=dom, note=note)

    z2 = mk("zeta2", b2,
            "sqrt(W_B V_B): closed form 1/4 sqrt(W_B V_B) sup||gamma_d_dot||")
    dom4 = "sqrt(W_B) sqrt(V_B) sup||gamma_d_ddot|| / 4" if t4a >= t4b else \
        "sqrt(W_B) V_B sup||gamma_d_dot||^2 / (6 sqrt 3)"
    z4 = mk("zeta4", b4, dom4)
    terms5 = {"Gamma1 V_B sup||gamma_d_dot||^2 / 16 (W_hat update)": t5a,
              "Gamma2 W_B sup||gamma_d_dot||^2 / 16 (V_hat update)": t5b,
              "Gamma2 W_B sqrt(V_B) sup||gamma_d_dot||^2 sup||gamma_d|| s''/4 "
              "(sigma' moving with V_hat)": t5c}
    dom5 = max(terms5, key=terms5.get)
    z5 = mk("zeta5", b5, dom5,
            note="grows linearly with Gamma1 and Gamma2" +
            ("" if k1 == 1 and k2 == 1 else "; the projection factor lambda_max/lambda_min "
             "of Gamma is included"))
    return z2, z4, z5, {"zeta2": b2, "zeta4": b4, "zeta5": b5}


def _rho(problem, settings, gains):
    """rho(s) on a grid up to R_op: estimates of sup ||N_tilde|| / ||z|| (nondecreasing).

    One sampling pass serves every grid point: z is drawn with its radius uniform in
    [0, R_op] (so the small balls are populated too), and the sample with ||z|| <= s_j
    count for rho(s_j); then local maximisation inside each ball from its best samples.
    """
    R = problem.config.region.R_op
    es = problem.error_system
    c = problem.controller
    g = ca.DM(gain_vector(gains))
    s_grid = R * np.linspace(1.0 / settings.rho_points, 1.0, settings.rho_points)
    vals = np.zeros_like(s_grid)
    dominant = ""
    rng = np.random.default_rng(settings.seed + 41)
    for traj in problem.trajectories:
        b = _Builder(problem, traj)
        z = _z_syms()
        W = ca.SX.sym("W", c.n_W)
        V = ca.SX.sym("V", c.n_V)
        Wm, Vm = ca.reshape(W, *c.W_shape), ca.reshape(V, *c.V_shape)
        Nt = es.N_tilde_function(z[0:6], z[6:12], z[12:18], Wm, Vm, b.jet, g)
        ratio = Nt / ca.sqrt(ca.sumsqr(z) + 1e-300)
        F = b.fn("rho", [z, W, V], ratio)
        blocks = [*b.time_blocks(), Block.ball("z", 18, R), *_weight_blocks(problem)]
        n = settings.samples
        cols = sample_domain(Domain(tuple(blocks)), n, rng)
        d = rng.normal(size=(18, n))
        d /= np.linalg.norm(d, axis=0)
        rad = R * np.maximum(rng.random(n), 1e-3)
        cols[2] = d * rad
        Y = evaluate_samples(F, cols)
        nrm = np.sqrt(np.sum(Y**2, axis=0))
        nrm = np.where(np.isfinite(nrm), nrm, -np.inf)
        per_start = max(1, settings.multistart // max(1, len(s_grid) // 2))
        for j, s in enumerate(s_grid):
            inside = np.flatnonzero(rad <= s)
            if inside.size == 0:
                continue
            best = inside[np.argsort(nrm[inside])[::-1][:per_start]]
            dom_j = Domain((*blocks[:2], Block.ball("z", 18, s), *blocks[3:]))
            cand = float(nrm[best[0]])
            arg = [col[:, best[0]] for col in cols]
            if settings.multistart > 0:
                objf = local_problem(F, dom_j)
                for i in best:
                    x = local_max(objf, dom_j, [col[:, i] for col in cols])
                    pt = _split(x, dom_j)
                    v = float(np.linalg.norm(np.asarray(F(*pt))))
                    if np.isfinite(v) and v > cand:
                        cand, arg = v, pt
            if cand > vals[j]:
                vals[j] = cand
                if j == len(s_grid) - 1:
                    zz = np.asarray(arg[2]).ravel()
                    jet = np.asarray(traj.jet_function(float(np.asarray(arg[0]).ravel()[0]),
                                                       np.asarray(arg[1]).ravel()))
                    Sd = es.S_function(zz[0:6], zz[6:12], zz[12:18], jet, gain_vector(gains))[1]
                    sd = float(np.linalg.norm(np.asarray(Sd))) / max(np.linalg.norm(zz), 1e-300)
                    dominant = ("S_dot (terms like M k1^2 e1 and M k1 J r): ||S_dot||/||z|| = "
                                f"{sd:.3g} of {cand:.3g}" if sd >= 0.5 * cand else
                                "the update-law terms W_hat_dot^T sigma, W_hat^T sigma' "
                                f"V_hat_dot^T gamma_d (||S_dot||/||z|| = {sd:.3g} of "
                                f"{cand:.3g})")
    return s_grid, np.maximum.accumulate(vals), dominant


def estimate_bounds(problem, settings: BoundSettings | None = None, gains=None,
                    reuse: Bounds | None = None) -> Bounds:
    """Every figure of SPEC section 6 for ``problem`` (and ``gains``, default the config's).

    ``reuse``: bounds computed for the same problem with other gains; the figures that do not
    depend on the gains (trajectory sups, Jbar, zeta2, zeta4, zeta5; zeta1 and zeta3 too when
    tau_d does not depend on nu) are taken from it instead of being estimated again.
    """
    settings = settings or BoundSettings()
    gains = problem.gains if gains is None else gains
    t0 = time.perf_counter()
    if reuse is not None:
        figs = dict(reuse.figures)
        if problem.disturbance.depends_on_nu:
            _tick(settings, "zeta1, zeta3")
            figs["zeta1"], figs["zeta3"] = _zeta13(problem, settings, gains)
        _tick(settings, "rho")
        s_grid, rho_est, rho_dom = _rho(problem, settings, gains)
        traj_out = {**reuse.trajectory_sups, "rho_dominant": rho_dom}
        return Bounds(figures=figs, rho_s=s_grid, rho_estimate=rho_est, rho_bound=None,
                      trajectory_sups=traj_out, assumptions=reuse.assumptions,
                      settings=settings.to_dict(), seconds=time.perf_counter() - t0)
    eig = np.linalg.eigvalsh(problem.vehicle.M)
    figs = {
        "m_low": Figure("m_low", float(eig.min()), "exact", note="lambda_min(M), Property 1"),
        "m_high": Figure("m_high", float(eig.max()), "exact", note="lambda_max(M), Property 1"),
    }
    _tick(settings, "trajectory sups")
    tsups = _trajectory_sups(problem, settings)
    _tick(settings, "Jbar")
    jbar, delta, theta_hi = _jbar(problem, settings)
    figs["Jbar"], figs["delta"] = jbar, delta
    _tick(settings, "zeta1, zeta3")
    figs["zeta1"], figs["zeta3"] = _zeta13(problem, settings, gains)
    _tick(settings, "zeta2, zeta4, zeta5")
    z2, z4, z5, closed = _zeta245(problem, settings, tsups)
    figs["zeta2"], figs["zeta4"], figs["zeta5"] = z2, z4, z5
    _tick(settings, "rho")
    s_grid, rho_est, rho_dom = _rho(problem, settings, gains)
    reg = problem.config.region
    assumptions = [
        f"operating region: ||z|| <= R_op = {reg.R_op:g} (z = [e1; e2; r]) for all t",
        f"||r_dot|| <= r_dot_max = {reg.r_dot_max:g} (needed by tau_d_ddot; checked by simulate)",
        f"|theta| <= {theta_hi:.4g} rad on the region (|cos(theta)| >= {reg.cos_min:g})",
        f"weights: ||W_hat||_F^2 <= W_B = {problem.controller.W_B:g}, "
        f"||V_hat||_F^2 <= V_B = {problem.controller.V_B:g} (projection); the ideal weights "
        f"lie in the same balls (Property 3)",
        "disturbance: tau_d = [" + ", ".join(problem.disturbance.tau_d_text) + "]",
    ]
    if not problem.disturbance.assumption2_holds:
        assumptions.append("Assumption 2 FAILS: tau_d has no bounded derivatives "
                           "(sample-and-hold noise); zeta1 and zeta3 take the noise derivative "
                           "as 0 almost everywhere and are not valid bounds")
    for tname, items in tsups["growing"].items():
        if items:
            comps = ", ".join(f"{d['component']}" + (f"^({d['order']})" if d["order"] else "")
                              for d in items)
            assumptions.append(
                f"trajectory `{tname}`: {comps} not certified bounded in t: eta_d leaves every "
                f"compact set, so the NN input is not compact (universal approximation (15) is "
                f"assumed on a non-compact set); the sups here are over [0, T] only")
    traj_out = {
        "eta_d": {k: f.to_dict() for k, f in tsups["eta_d"].items()},
        "gamma_d": {k: f.to_dict() for k, f in tsups["gamma_d"].items()},
        "growing": tsups["growing"],
        "closed_forms": closed,
        "rho_dominant": rho_dom,
    }
    return Bounds(figures=figs, rho_s=s_grid, rho_estimate=rho_est, rho_bound=None,
                  trajectory_sups=traj_out, assumptions=assumptions,
                  settings=settings.to_dict(), seconds=time.perf_counter() - t0)
