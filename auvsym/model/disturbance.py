"""The disturbance model tau_d(t, nu) of (3) and Assumption 2, with its total time derivatives.

This module lives in the symbolic core, not in ``sim/``: the error system needs tau_d-dot
(``N_d = f_d-dot + tau_d-dot``, docs/formulation.md section 6) and the bound zeta3 needs
tau_d-ddot, so the core builds both symbolically; ``sim`` only evaluates
:meth:`Disturbance.tau_d_expr`.

A disturbance is six expressions in ``t`` (s) and the body velocities ``u v w p q r`` written in
the grammar of :mod:`auvsym.model.expressions`, plus named noise channels called as ``n1(t)``. Two
kinds of channel are registered in :data:`NOISE_KINDS`:

``smooth`` (:class:`SmoothNoise`)
    Seeded band-limited noise, a closed-form SymPy expression in t, so tau_d-dot and tau_d-ddot
    are exact and certified bounds on ``|n^(k)|`` are known (the project's default reading of the
    paper's ``rand()``, docs/formulation.md section 8).
``sample_and_hold`` (:class:`SampleAndHold`)
    The paper's literal form: uniform values in [-1, 1] held for ``hold_period`` s. It has no
    derivative as a function, Assumption 2 fails, and its derivatives are taken as 0 (their
    value almost everywhere).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence

import casadi as ca
import numpy as np
import sympy

from auvsym.errors import ConfigError
from auvsym.layout import VELOCITY_NAMES, WRENCH_NAMES
from auvsym.model.expressions import (
    CONSTANTS,
    ELEMENTARY_FUNCTIONS,
    parse_expression,
    six_expressions,
    to_casadi,
)

__all__ = [
    "NOISE_KINDS",
    "NoiseChannel",
    "SmoothNoise",
    "SampleAndHold",
    "make_noise",
    "Disturbance",
]

_NU_NAMES = VELOCITY_NAMES
_instances = itertools.count()
#: Largest sample-and-hold table, in entries (8 bytes each).
_MAX_TABLE = 10_000_000


def _positive(value, key: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if not math.isfinite(number) or number <= 0:
        raise ConfigError(f"{key}: expected a finite positive number; received {value!r}")
    return number


def _integer(value, key: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ConfigError(f"{key}: expected an integer >= {minimum}; received {value!r}")
    return int(value)


class NoiseChannel:
    """A scalar noise signal n(t) with ``|n| <= 1`` used in disturbance expressions.

    Every channel takes ``seed`` (int >= 0, default 0), the seed of
    :func:`numpy.random.default_rng` that draws its random parts: the same seed gives the same
    signal.

    Attributes
    ----------
    kind : str
        Registry name in :data:`NOISE_KINDS`.
    smooth : bool
        Whether n is infinitely differentiable (needed by Assumption 2).
    bounds : dict[int, float]
        ``bounds[k]`` bounds ``sup_t |n^(k)(t)|`` for k = 0..3 (inf when none exists).
    """

    kind = ""
    smooth = False
    OPTIONS: tuple[str, ...] = ()

    def _seeded(self, seed: int) -> np.random.Generator:
        """Every channel is reproducible: ``seed`` (an integer >= 0) seeds its generator."""
        self.seed = _integer(seed, "noise.seed", 0)
        return np.random.default_rng(self.seed)

    @property
    def bounds(self) -> dict[int, float]:
        raise NotImplementedError

    def symbolic(self, argument: sympy.Expr, function: type[sympy.Function]) -> sympy.Expr:
        """SymPy expression of n at ``argument``; ``function`` is an undefined stand-in."""
        raise NotImplementedError

    def casadi(self, argument, order: int):
        """CasADi expression of the ``order``-th derivative at ``argument`` (stand-in only)."""
        raise NotImplementedError

    def evaluate(self, t, order: int = 0) -> np.ndarray:
        """NumPy values of ``n^(order)`` at the times ``t``, same shape as ``t``."""
        raise NotImplementedError

    def describe(self) -> str:
        raise NotImplementedError


class SmoothNoise(NoiseChannel):
    r"""Seeded band-limited noise :math:`n(t) = \sum_i a_i \sin(w_i t + \phi_i)`.

    ``a_i >= 0`` with ``sum a_i = 1``, so ``|n| <= 1``; ``w_i`` in (0, bandwidth] rad/s and
    ``phi_i`` uniform in [0, 2 pi). The closed-form certified bounds are

    .. math:: |n^{(k)}(t)| \le \sum_i a_i w_i^k \le \mathrm{bandwidth}^k.

    Parameters
    ----------
    bandwidth : float, optional
        Highest angular frequency (rad/s), default 2.
    components : int, optional
        Number of sinusoids, default 8.
    seed : int, optional
        See :class:`NoiseChannel`.
    """

    kind = "smooth"
    smooth = True
    OPTIONS = ("bandwidth", "components", "seed")

    def __init__(self, bandwidth: float = 2.0, components: int = 8, seed: int = 0):
        self.bandwidth = _positive(bandwidth, "noise.bandwidth")
        self.components = _integer(components, "noise.components", 1)
        rng = self._seeded(seed)
        raw = rng.uniform(0.5, 1.0, self.components)
        #: Amplitudes a_i, ndarray shape (components,), summing to 1.
        self.amplitudes = raw / raw.sum()
        #: Angular frequencies w_i (rad/s), ndarray shape (components,), in (0, bandwidth].
        self.frequencies = self.bandwidth * (1.0 - rng.random(self.components))
        #: Phases phi_i (rad), ndarray shape (components,).
        self.phases = rng.uniform(0.0, 2.0 * np.pi, self.components)

    def bound(self, order: int) -> float:
        """Certified bound on ``sup_t |n^(order)(t)|``: ``sum_i a_i w_i^order``."""
        return float(np.sum(self.amplitudes * self.frequencies**order))

    @property
    def bounds(self) -> dict[int, float]:
        return {k: self.bound(k) for k in range(4)}

    def symbolic(self, argument, function=None):
        return sum(
            (
                sympy.Float(a) * sympy.sin(sympy.Float(w) * argument + sympy.Float(phi))
                for a, w, phi in zip(self.amplitudes, self.frequencies, self.phases, strict=True)
            ),
            sympy.Integer(0),
        )

    def casadi(self, argument, order: int):
        raise TypeError("SmoothNoise is expanded in closed form; it has no stand-in function")

    def evaluate(self, t, order: int = 0) -> np.ndarray:
        times = np.asarray(t, dtype=float)
        phase = np.multiply.outer(times, self.frequencies) + self.phases + order * np.pi / 2
        return np.sin(phase) @ (self.amplitudes * self.frequencies**order)

    def describe(self) -> str:
        return (
            f"smooth band-limited noise ({self.components} sinusoids up to "
            f"{self.bandwidth:g} rad/s, seed {self.seed}); |n| <= 1, "
            + ", ".join(f"|n^({k})| <= {self.bound(k):.4g}" for k in (1, 2, 3))
        )


class SampleAndHold(NoiseChannel):
    """Seeded uniform values in [-1, 1] held for ``hold_period`` s: the paper's ``rand()``.

    The value on ``[i h, (i+1) h)`` is ``values[i]``, i = 0..ceil(horizon/h); before 0 the first
    and past the horizon the last value is held. In CasADi the index ``floor(t/h)`` (clamped) is
    fed to a linear ``casadi.interpolant`` over the grid 0, 1, ..., whose value at a grid point
    is the table entry exactly (the interpolation weight of the neighbour is 0; the table
    repeats its last entry so no index falls on the right end of an interval). Derivatives
    exist only almost everywhere and are 0 there; no bound holds for k >= 1.

    Parameters
    ----------
    hold_period : float, optional
        Hold time h (s), default 0.01.
    horizon : float, optional
        Time covered by the table (s), default 100.
    seed : int, optional
        See :class:`NoiseChannel`.
    """

    kind = "sample_and_hold"
    smooth = False
    OPTIONS = ("hold_period", "horizon", "seed")

    def __init__(self, hold_period: float = 0.01, horizon: float = 100.0, seed: int = 0):
        self.hold_period = _positive(hold_period, "noise.hold_period")
        self.horizon = _positive(horizon, "noise.horizon")
        rng = self._seeded(seed)
        count = math.ceil(self.horizon / self.hold_period) + 1
        if count > _MAX_TABLE:
            raise ConfigError(
                f"noise.hold_period: {count} held values for a {self.horizon:g} s horizon; "
                f"expected at most {_MAX_TABLE} (a longer hold period)"
            )
        #: Held values, ndarray shape (ceil(horizon/h) + 1,), in [-1, 1].
        self.values = rng.uniform(-1.0, 1.0, count)
        self._table = ca.interpolant(
            f"sample_and_hold_{next(_instances)}",
            "linear",
            [np.arange(count + 1, dtype=float)],
            np.append(self.values, self.values[-1]),
        )

    @property
    def bounds(self) -> dict[int, float]:
        return {0: 1.0, 1: math.inf, 2: math.inf, 3: math.inf}

    def symbolic(self, argument, function):
        return function(argument)

    def casadi(self, argument, order: int):
        if order >= 1:
            return 0.0 * argument
        index = ca.fmin(ca.fmax(ca.floor(argument / self.hold_period), 0), self.values.size - 1)
        return self._table(index)

    def evaluate(self, t, order: int = 0) -> np.ndarray:
        times = np.asarray(t, dtype=float)
        if order >= 1:
            return np.zeros_like(times)
        index = np.clip(np.floor(times / self.hold_period), 0, self.values.size - 1)
        return self.values[index.astype(int)]

    def describe(self) -> str:
        return (
            f"sample-and-hold uniform noise in [-1, 1] held {self.hold_period:g} s over "
            f"{self.horizon:g} s (seed {self.seed}); not differentiable, Assumption 2 fails"
        )


#: Noise channels by kind name.
NOISE_KINDS: dict[str, type[NoiseChannel]] = {
    "smooth": SmoothNoise,
    "sample_and_hold": SampleAndHold,
}


def make_noise(kind: str, where: str = "noise", **options) -> NoiseChannel:
    """Build a noise channel from its registry name and options (unknown names list valid ones)."""
    if kind not in NOISE_KINDS:
        raise ConfigError(
            f"{where}.kind: unknown noise kind `{kind}`; expected one of {', '.join(NOISE_KINDS)}"
        )
    cls = NOISE_KINDS[kind]
    for key in options:
        if key not in cls.OPTIONS:
            raise ConfigError(
                f"{where}.{key}: unknown option `{key}` for {kind} noise; expected one of "
                f"{', '.join(cls.OPTIONS)}"
            )
    return cls(**options)


class Disturbance:
    """The disturbance tau_d(t, nu) of (3), body-frame forces (N) and moments (N m).

    Parameters
    ----------
    tau_d : sequence of 6 str
        Expressions in ``t`` and ``u v w p q r`` and noise-channel calls such as ``n1(t)``.
    noise : Mapping[str, NoiseChannel], optional
        Noise channels by the name used in the expressions.
    where : str, optional
        Config key path prefixed to messages, default ``"disturbance"``.

    Attributes
    ----------
    tau_d_sym, tau_d_dot_sym, tau_d_ddot_sym : sympy.ImmutableMatrix, shape (6, 1)
        tau_d and its total time derivatives in ``t_symbol``, ``nu_symbols``,
        ``nu_dot_symbols``, ``nu_ddot_symbols``.
    used_noise : tuple of str
        Names of the channels the expressions call.
    """

    def __init__(
        self,
        tau_d: Sequence[str],
        noise: Mapping[str, NoiseChannel] | None = None,
        *,
        where: str = "disturbance",
    ):
        self.where = where
        self.noise = dict(noise or {})
        self.tau_d_text = six_expressions(tau_d, f"{where}.tau_d", WRENCH_NAMES)
        tag = next(_instances)
        self.t_symbol = sympy.Symbol(f"t__dist{tag}", real=True)
        self.nu_symbols = tuple(sympy.Symbol(f"{n}__dist{tag}", real=True) for n in _NU_NAMES)
        self.nu_dot_symbols = tuple(
            sympy.Symbol(f"{n}_dot__dist{tag}", real=True) for n in _NU_NAMES
        )
        self.nu_ddot_symbols = tuple(
            sympy.Symbol(f"{n}_ddot__dist{tag}", real=True) for n in _NU_NAMES
        )

        reserved = {"t", *_NU_NAMES, *CONSTANTS, *ELEMENTARY_FUNCTIONS}
        used: list[str] = []
        parse_functions = {}
        self._lowerings = {}
        for name, channel in self.noise.items():
            if not isinstance(name, str) or not name.isidentifier() or name in reserved:
                raise ConfigError(
                    f"{where}.noise: `{name}` cannot name a noise channel; expected an "
                    f"identifier other than {', '.join(sorted(reserved))}"
                )
            if not isinstance(channel, NoiseChannel):
                raise ConfigError(
                    f"{where}.noise.{name}: expected a noise channel ({', '.join(NOISE_KINDS)}); "
                    f"received {type(channel).__name__}"
                )
            stand_in = sympy.Function(f"{name}__dist{tag}")
            self._lowerings[stand_in.__name__] = channel.casadi
            parse_functions[name] = self._recorder(name, channel, stand_in, used)

        names = {"t": self.t_symbol, **dict(zip(_NU_NAMES, self.nu_symbols, strict=True))}
        tau = sympy.ImmutableMatrix(
            [
                parse_expression(text, names, f"{where}.tau_d[{k}]", parse_functions)
                for k, text in enumerate(self.tau_d_text)
            ]
        )
        self.used_noise: tuple[str, ...] = tuple(dict.fromkeys(used))
        nu = sympy.Matrix(self.nu_symbols)
        nu_dot = sympy.Matrix(self.nu_dot_symbols)
        nu_ddot = sympy.Matrix(self.nu_ddot_symbols)
        t = self.t_symbol
        tau_dot = tau.diff(t) + tau.jacobian(nu) * nu_dot
        tau_ddot = (
            tau_dot.diff(t) + tau_dot.jacobian(nu) * nu_dot + tau_dot.jacobian(nu_dot) * nu_ddot
        )
        self.tau_d_sym = tau
        self.tau_d_dot_sym = sympy.ImmutableMatrix(tau_dot)
        self.tau_d_ddot_sym = sympy.ImmutableMatrix(tau_ddot)
        self._functions: dict[str, ca.Function] = {}

    @staticmethod
    def _recorder(name, channel, stand_in, used):
        def call(argument):
            used.append(name)
            return channel.symbolic(argument, stand_in)

        return call

    # -- constructors ---------------------------------------------------------------------------
    @classmethod
    def paper(cls, kind: str = "smooth", seed: int = 0, **options) -> Disturbance:
        """docs/formulation.md section 8:
        ``tau_d = [u sin(t/2), 0.5 v sin(t/4), 0.2 w n(t), 0, 0, 0]``.

        Parameters
        ----------
        kind : str, optional
            Noise kind of n(t) in :data:`NOISE_KINDS`, default ``"smooth"``.
        seed : int, optional
            Seed of the noise, default 0.
        **options
            Options of the noise kind (e.g. ``bandwidth``, ``hold_period``).
        """
        channel = make_noise(kind, where="disturbance.noise.n", seed=seed, **options)
        return cls(
            ["u*sin(t/2)", "0.5*v*sin(t/4)", "0.2*w*n(t)", "0", "0", "0"], {"n": channel}
        )

    @classmethod
    def none(cls) -> Disturbance:
        """tau_d = 0."""
        return cls(["0"] * 6)

    # -- properties -----------------------------------------------------------------------------
    @property
    def depends_on_nu(self) -> bool:
        """Whether tau_d depends on the body velocity nu (then tau_d-dot needs nu-dot)."""
        return bool(self.tau_d_sym.free_symbols & set(self.nu_symbols))

    @property
    def assumption2_holds(self) -> bool:
        """Whether tau_d is C^2 as written, so Assumption 2 can hold on a bounded region.

        Syntactic and conservative: False when a called noise channel is not smooth, or when
        the second derivative holds a DiracDelta (``abs`` of a varying term). Whether the
        derivatives are bounded on the operating region is for ``verify`` to establish.
        """
        if any(not self.noise[name].smooth for name in self.used_noise):
            return False
        return not self.tau_d_ddot_sym.has(sympy.DiracDelta)

    # -- CasADi ---------------------------------------------------------------------------------
    def _lower(self, matrix, values: Sequence) -> ca.SX | ca.MX:
        groups = (self.nu_symbols, self.nu_dot_symbols, self.nu_ddot_symbols)[: len(values) - 1]
        mapping = {self.t_symbol: values[0]}
        for group, value in zip(groups, values[1:], strict=True):
            if value.numel() != 6:
                raise ValueError(f"{self.where}: expected a 6-vector; received {value.shape}")
            mapping.update({s: value[i] for i, s in enumerate(group)})
        return to_casadi(matrix, mapping, self._lowerings)

    def tau_d_expr(self, t, nu):
        """tau_d(t, nu), casadi shape (6, 1), for t (1x1) and nu (6x1) CasADi expressions."""
        return self._lower(self.tau_d_sym, (t, nu))

    def tau_d_dot_expr(self, t, nu, nu_dot):
        """Total derivative ``d tau_d/dt = dtau_d/dt + (dtau_d/dnu) nu_dot``, shape (6, 1)."""
        return self.tau_d_dot_function(t, nu, nu_dot)

    def tau_d_ddot_expr(self, t, nu, nu_dot, nu_ddot):
        """Second total derivative of tau_d along nu(t), shape (6, 1)."""
        return self.tau_d_ddot_function(t, nu, nu_dot, nu_ddot)

    @property
    def tau_d_function(self) -> ca.Function:
        """casadi.Function ``tau_d``: (t, nu) -> (6x1), built once."""
        if "tau_d" not in self._functions:
            t, nu = ca.SX.sym("t"), ca.SX.sym("nu", 6)
            self._functions["tau_d"] = ca.Function("tau_d", [t, nu], [self.tau_d_expr(t, nu)],
                                                   ["t", "nu"], ["tau_d"])
        return self._functions["tau_d"]

    def _derivatives(self) -> None:
        """tau_d_dot and tau_d_ddot by forward AD (``jtimes``) of tau_d along (t, nu(t)).

        The error system's N_d and N_d_dot use these (docs/formulation.md section 6); the SymPy
        derivatives above serve only :attr:`assumption2_holds` (a Dirac term means no bounded
        tau_d_ddot) and, in the tests, as an independent reference.
        """
        t, nu = ca.SX.sym("t"), ca.SX.sym("nu", 6)
        nu_dot, nu_ddot = ca.SX.sym("nu_dot", 6), ca.SX.sym("nu_ddot", 6)
        td = self.tau_d_function(t, nu)
        td1 = ca.jtimes(td, t, ca.SX(1)) + ca.jtimes(td, nu, nu_dot)
        td2 = ca.jtimes(td1, t, ca.SX(1)) + ca.jtimes(td1, nu, nu_dot) + \
            ca.jtimes(td1, nu_dot, nu_ddot)
        self._functions["tau_d_dot"] = ca.Function(
            "tau_d_dot", [t, nu, nu_dot], [td1], ["t", "nu", "nu_dot"], ["tau_d_dot"])
        self._functions["tau_d_ddot"] = ca.Function(
            "tau_d_ddot", [t, nu, nu_dot, nu_ddot], [td2], ["t", "nu", "nu_dot", "nu_ddot"],
            ["tau_d_ddot"])

    @property
    def tau_d_dot_function(self) -> ca.Function:
        """casadi.Function ``tau_d_dot``: (t, nu, nu_dot) -> (6x1), built once."""
        if "tau_d_dot" not in self._functions:
            self._derivatives()
        return self._functions["tau_d_dot"]

    @property
    def tau_d_ddot_function(self) -> ca.Function:
        """casadi.Function ``tau_d_ddot``: (t, nu, nu_dot, nu_ddot) -> (6x1), built once."""
        if "tau_d_ddot" not in self._functions:
            self._derivatives()
        return self._functions["tau_d_ddot"]

    def describe(self) -> str:
        """Components, channels and the Assumption 2 status, for reports."""
        lines = ["disturbance tau_d(t, nu):"]
        for label, text in zip(WRENCH_NAMES, self.tau_d_text, strict=True):
            lines.append(f"  {label} = {text}")
        for name in self.used_noise:
            lines.append(f"  {name}(t): {self.noise[name].describe()}")
        lines.append(f"  depends on nu: {'yes' if self.depends_on_nu else 'no'}")
        if self.assumption2_holds:
            lines.append("  Assumption 2: tau_d is C^2 (bounds on the region come from verify)")
        else:
            lines.append("  Assumption 2: fails (tau_d-dot or tau_d-ddot does not exist)")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"Disturbance(tau_d={list(self.tau_d_text)!r}, noise={list(self.noise)!r})"
