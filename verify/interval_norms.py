"""Certified sups of matrix 2-norms over boxes, from interval enclosures of the entries
(:mod:`.interval`): :func:`interval_matrix_norm` of an interval matrix, and
:func:`piecewise_matrix_norms`, the norms of one vectorised interval evaluation of a Function
over many boxes, each cut into pieces along time (or the angles time lifts to, for every
t >= 0). Used by :mod:`.rho` and :mod:`.taylor`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from auvsym.verify import lift
from auvsym.verify.bounds import lift_blocks
from auvsym.verify.interval import IntervalFunction

__all__ = ["TIME_PIECES", "round_up", "norm_up", "interval_matrix_norm",
           "piecewise_matrix_norms"]

#: Pieces of the first coordinate of the time block (t today) every enclosure is cut into.
TIME_PIECES = 64


def round_up(x):
    """x rounded up after one floating-point operation (a relative 4 eps suffices)."""
    return np.asarray(x) * (1 + 4 * np.finfo(float).eps)


def norm_up(A: np.ndarray):
    """||A||_2 of a float matrix (or of each of a stack, the last two axes), rounded up:
    numpy's SVD is backward stable with a relative error of a few n eps; a relative 1e-10
    covers it."""
    return np.linalg.norm(A, 2, axis=(-2, -1)) * (1 + 1e-10) + 1e-300


def interval_matrix_norm(lo: np.ndarray, hi: np.ndarray):
    """A certified upper bound of sup ||A||_2 over lo <= A <= hi (entrywise, finite ends; a
    stack of matrices along the leading axes gives one bound each): the smaller of ||M||_2
    with M = max(|lo|, |hi|) (|A| <= M, and the spectral norm is monotone on nonnegative
    matrices) and ||A_mid||_2 + ||A_rad||_2 with A_mid any float matrix and A_rad >=
    |A - A_mid| entrywise (rounded up)."""
    mag = np.maximum(np.abs(lo), np.abs(hi))
    best = norm_up(mag)
    mid = 0.5 * lo + 0.5 * hi
    ok = np.all(np.isfinite(mid), axis=(-2, -1))
    mid = np.where(np.isfinite(mid), mid, 0.0)
    rad = np.nextafter(np.maximum(hi - mid, mid - lo), np.inf)
    rad = np.where(np.isfinite(rad), rad, 0.0)
    centred = round_up(norm_up(mid) + norm_up(rad))
    out = np.where(ok, np.minimum(best, centred), best)
    return float(out) if out.ndim == 0 else out


def piecewise_matrix_norms(F, block_sets, specs, pieces: int = TIME_PIECES,
                            all_time: bool = False) -> list[list[np.ndarray] | None]:
    """Certified sups of ||A||_2 per piece, for each set of blocks in ``block_sets`` (the
    same structure, other boxes) and each matrix of ``specs``, in one vectorised interval
    evaluation of F.

    Each set's box is cut into ``pieces`` sub-boxes that split the first coordinate of the
    first block (time) evenly and cover it. A spec ``(m, n, rows)`` is the m x n matrix
    whose column-major entries are the entries ``rows`` of F's dense output (all of them
    when None; -1 for an entry that is zero); its norm on a piece is bounded by
    :func:`interval_matrix_norm`. Returns, per set, one array of ``pieces`` bounds per
    spec, or None for a set whose enclosure is not finite; all None when interval
    arithmetic does not support the function.

    ``all_time``: the first block (time) is replaced by the angles its sinusoids lift to
    (:func:`~auvsym.verify.bounds.lift_blocks`), so that the bounds hold for every t >= 0,
    and the pieces split the first angle; all None when F does not lift (t left outside
    sinusoids), never a silent [0, T].
    """
    if all_time:
        lifted, first, _split, domain, _factor = lift_blocks(F, block_sets[0])
        if domain != lift.ALL_TIME:
            return [None] * len(block_sets)
        if first and first[0].name == "angles":
            F = lifted
            block_sets = [[first[0], *bs[1:]] for bs in block_sets]

    Ls, Hs = [], []
    for blocks in block_sets:
        boxes = [bl.box() for bl in blocks]
        lo = np.concatenate([bx[0] for bx in boxes])
        hi = np.concatenate([bx[1] for bx in boxes])
        L = np.repeat(lo[:, None], pieces, axis=1)
        H = np.repeat(hi[:, None], pieces, axis=1)
        edges = np.linspace(lo[0], hi[0], pieces + 1)
        edges[0], edges[-1] = lo[0], hi[0]
        L[0], H[0] = edges[:-1], edges[1:]
        Ls.append(L)
        Hs.append(H)
    x = ca.SX.sym("x", Ls[0].shape[0])
    args, j = [], 0
    for bl in block_sets[0]:
        args.append(x[j : j + bl.size])
        j += bl.size
    G = ca.Function("G", [x], [F(*args)])
    try:
        olo, ohi = IntervalFunction(G).evaluate([np.hstack(Ls)], [np.hstack(Hs)])
    except (NotImplementedError, ValueError):
        return [None] * len(block_sets)
    nz = np.asarray(G.sparsity_out(0).row(), dtype=int)  # structural nonzeros of the output
    size = G.size1_out(0) * G.size2_out(0)
    out: list[list[np.ndarray] | None] = []
    for k in range(len(block_sets)):
        plo = olo[0][:, k * pieces:(k + 1) * pieces]
        phi = ohi[0][:, k * pieces:(k + 1) * pieces]
        if not (np.all(np.isfinite(plo)) and np.all(np.isfinite(phi))):
            out.append(None)
            continue
        flo, fhi = np.zeros((size, pieces)), np.zeros((size, pieces))
        flo[nz], fhi[nz] = plo, phi
        per_spec = []
        for m, n, rows in specs:
            if rows is None:
                slo, shi = flo, fhi
            else:  # a row -1 is a structural zero
                slo = np.where((rows >= 0)[:, None], flo[np.maximum(rows, 0)], 0.0)
                shi = np.where((rows >= 0)[:, None], fhi[np.maximum(rows, 0)], 0.0)
            # (m n, pieces) -> (pieces, m, n), column-major within each matrix
            per_spec.append(interval_matrix_norm(
                slo.T.reshape((pieces, n, m)).transpose(0, 2, 1),
                shi.T.reshape((pieces, n, m)).transpose(0, 2, 1)))
        out.append(per_spec)
    return out
