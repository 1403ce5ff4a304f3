"""Pieces every vehicle form shares: the restoring-force vector, the cross-product matrix, the
(6, 1) argument check, the tolerant number of vehicle files and the source-key check."""

from __future__ import annotations

import itertools
import re
from typing import Annotated, Any

import casadi as ca
import numpy as np
from pydantic import BeforeValidator

from auvsym.config.errors import suggest
from auvsym.errors import ConfigError, ModelError

__all__ = ["build_named", "readonly", "VehicleForm", "skew", "as_column",
           "restoring_expr", "number", "Number", "check_source"]


_SYMBOL_COUNTER = itertools.count()


class VehicleForm:
    """What every vehicle form sets up alike: its identity (``name``, ``description``,
    ``sources`` and ``_tag``, the name made an identifier plus a number no other vehicle of
    this process has, so the CasADi symbols of two vehicles never share a name), its mass
    matrix with the spectrum, and the check of a numeric 6-vector argument."""

    name: str
    description: str
    sources: tuple
    _tag: str
    M: np.ndarray
    M_eigenvalues: np.ndarray
    m_low: float
    m_high: float

    def _take_identity(self, data) -> None:
        self.name = data.name
        self.description = data.description
        self.sources = tuple(data.sources)
        self._tag = f"{re.sub(r'[^A-Za-z0-9_]', '_', data.name)}_{next(_SYMBOL_COUNTER)}"

    def _set_mass_matrix(self, M: np.ndarray, advice: str = "") -> None:
        """Symmetrise M and set ``M``, ``M_eigenvalues``, ``m_low``, ``m_high`` (read-only).

        Raises ModelError naming the vehicle when M is not positive definite; ``advice`` ends
        the message (which keys of the file to check).
        """
        M = 0.5 * (M + M.T)
        eig = np.linalg.eigvalsh(M)
        if eig[0] <= 0.0:
            raise ModelError(
                f"vehicle `{self.name}`: M = M_RB + M_A is not positive definite: eigenvalues "
                f"[{', '.join(f'{x:.6g}' for x in eig)}]" + (f"; {advice}" if advice else ""))
        self.M = readonly(M)
        self.M_eigenvalues = readonly(eig)
        self.m_low, self.m_high = float(eig[0]), float(eig[-1])

    @staticmethod
    def _vec6(x, name: str, where: str) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        if a.shape not in ((6,), (6, 1)):
            raise ConfigError(f"{where}: `{name}` must have shape (6,); received shape {a.shape}")
        a = a.reshape(6)
        if not np.all(np.isfinite(a)):
            raise ConfigError(f"{where}: `{name}` contains NaN or inf: {a.tolist()}")
        return a


def readonly(a) -> np.ndarray:
    """A float copy of ``a`` that cannot be written (a vehicle's numbers are data)."""
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def skew(a):
    """Cross-product matrix S(a) with S(a) b = a x b, shape (3, 3); ``a`` has 3 entries."""
    return ca.vertcat(
        ca.horzcat(0, -a[2], a[1]),
        ca.horzcat(a[2], 0, -a[0]),
        ca.horzcat(-a[1], a[0], 0),
    )


def as_column(x, name: str, owner: str):
    """CasADi expressions pass through, reshaped to (6, 1); array-likes become a DM column.

    ``owner`` (the vehicle class) starts the message of a wrong size.
    """
    if isinstance(x, (ca.SX, ca.MX, ca.DM)):
        if x.numel() != 6:
            raise ConfigError(f"{owner}: `{name}` must have 6 entries; received shape {x.shape}")
        return ca.reshape(x, 6, 1)
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (6,):
        raise ConfigError(f"{owner}: `{name}` must have shape (6,); received shape {a.shape}")
    return ca.DM(a)


def restoring_expr(eta, W: float, B: float, r_g, r_b):
    """Restoring forces g(eta) of weight W at r_g and buoyancy B at r_b, shape (6, 1)
    (Fossen 2021, section 4.1; ZYX Euler angles, phi = eta[3], theta = eta[4])::

        [ (W-B) s(th), -(W-B) c(th) s(ph), -(W-B) c(th) c(ph),
          -(yg W - yb B) c(th) c(ph) + (zg W - zb B) c(th) s(ph),
           (zg W - zb B) s(th) + (xg W - xb B) c(th) c(ph),
          -(xg W - xb B) c(th) s(ph) - (yg W - yb B) s(th) ]
    """
    xg, yg, zg = (float(v) for v in r_g)
    xb, yb, zb = (float(v) for v in r_b)
    sf, cf = ca.sin(eta[3]), ca.cos(eta[3])
    st, ct = ca.sin(eta[4]), ca.cos(eta[4])
    gx, gy, gz = xg * W - xb * B, yg * W - yb * B, zg * W - zb * B
    return ca.vertcat(
        (W - B) * st,
        -(W - B) * ct * sf,
        -(W - B) * ct * cf,
        -gy * ct * cf + gz * ct * sf,
        gz * st + gx * ct * cf,
        -gx * ct * sf - gy * st,
    )


def number(x: Any) -> float:
    """A float from a vehicle file's value: PyYAML reads 1e-4 (no dot) as a string, so numeric
    strings are accepted; booleans are refused."""
    if isinstance(x, bool):
        raise ValueError(f"expected a number; received {x!r} (bool)")
    if isinstance(x, (int, float)):
        return float(x)
    if isinstance(x, str):
        try:
            return float(x)
        except ValueError:
            pass
    raise ValueError(f"expected a number; received {x!r} ({type(x).__name__})")


#: A pydantic float field that goes through :func:`number`.
Number = Annotated[float, BeforeValidator(number)]


def check_source(where: str, path: str, key: str | None, known: list[str]) -> None:
    """``key`` (if given) must name one of the file's ``sources``."""
    if key is not None and key not in known:
        raise ConfigError(
            f"{where}: {path}: unknown source `{key}`{suggest(key, known)}; "
            f"expected a key of `sources` ({', '.join(known)})"
        )


def build_named(where: str, cls, data):
    """``cls(data)`` with every ConfigError / ModelError it raises prefixed by ``where`` (the
    file the data came from)."""
    try:
        return cls(data)
    except ModelError as exc:
        raise ModelError(f"{where}: {exc}") from None
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
