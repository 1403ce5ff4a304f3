"""Named layouts of packed vectors: the one place where sizes, offsets and slices live.

Every packed vector auvsym passes around (the plant state, a controller's state and
parameters, the closed loop's state and parameters, the gain vector, the C API's structs) is
described by a :class:`Layout`: an ordered list of :class:`Field` objects, each with a name, a
shape and an offset. Other modules index *through* a layout (``layout["nu"].slice``,
``layout.get(x, "W_hat")``, ``layout.pack(...)``), never with literal slices, so a change of
size or order is made once, here or in the object that owns the layout.

Matrices are stored column-major (``vec``), as CasADi's ``reshape`` and ``vec`` do; the numpy
helpers use ``order="F"`` to agree with them.

Layouts compose: :meth:`Layout.compose` stacks named parts (for example the plant's state and
a controller's state into the closed loop's state); a field of a part is then reachable by its
qualified name ``"plant.eta"`` and, when no other part has a field of that name, by its short
name ``"eta"``; :meth:`Layout.part` gives the slice of a whole part.
"""

from __future__ import annotations

import builtins
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

__all__ = [
    "DOF_NAMES",
    "VELOCITY_NAMES",
    "WRENCH_NAMES",
    "Field",
    "Layout",
    "PLANT_STATE",
    "JET_ORDERS",
    "per_axis",
    "NN_INPUT_SIZE",
]

#: Earth-frame position and Euler angles eta (ZYX convention), in order.
DOF_NAMES = ("x", "y", "z", "phi", "theta", "psi")
#: Body-frame linear and angular velocities nu, in order.
VELOCITY_NAMES = ("u", "v", "w", "p", "q", "r")
#: Body-frame forces and moments tau, in order (SNAME notation).
WRENCH_NAMES = ("X", "Y", "Z", "K", "M", "N")
#: Columns of the desired jet: eta_d and its time derivatives up to order 4.
JET_ORDERS = 5
#: Size of the NN input gamma_d = [1; eta_d; eta_d_dot; eta_d_ddot]: 1 + 6 + 6 + 6
#: (``auvsym.control.network.INPUT_SIZE``; the config's shapes of Gamma2 and V_hat(0)).
NN_INPUT_SIZE = 19


def per_axis(value) -> np.ndarray:
    """A gain given as one number or one per axis, as a fresh float array (6,) (the one place
    where gains are broadcast to the six axes)."""
    return np.broadcast_to(np.asarray(value, dtype=float), (6,)).copy()


def _shape(shape: int | tuple[int, ...]) -> tuple[int, int]:
    if isinstance(shape, (int, np.integer)):
        return (int(shape), 1)
    if len(shape) == 1:
        return (int(shape[0]), 1)
    if len(shape) == 2:
        return (int(shape[0]), int(shape[1]))
    raise ValueError(f"layout: a field is a vector or a matrix; received shape {shape}")


@dataclass(frozen=True)
class Field:
    """One named block of a packed vector.

    Attributes
    ----------
    name : str
        Qualified name (``"plant.eta"`` inside a composed layout).
    shape : tuple of int
        (rows, cols); a vector is (n, 1). Stored column-major.
    offset : int
        Index of the first element in the packed vector.
    description : str
    """

    name: str
    shape: tuple[int, int]
    offset: int
    description: str = ""

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]

    @property
    def stop(self) -> int:
        return self.offset + self.size

    @property
    def slice(self) -> slice:
        return slice(self.offset, self.stop)

    @property
    def short_name(self) -> str:
        return self.name.rsplit(".", 1)[-1]

    @property
    def is_matrix(self) -> bool:
        return self.shape[1] > 1

    def get(self, vec: Any) -> Any:
        """This field of ``vec`` (CasADi expression or numpy array), reshaped to its shape.

        numpy: ``vec`` of shape (n,) gives (rows,) or (rows, cols); ``vec`` of shape (N, n)
        (one packed vector per row) gives (N, rows) or (N, rows, cols).
        """
        if isinstance(vec, (ca.SX, ca.MX, ca.DM)):
            block = vec[self.offset : self.stop]
            return ca.reshape(block, *self.shape) if self.is_matrix else block
        a = np.asarray(vec)
        values = a[..., self.offset : self.stop]
        if not self.is_matrix:
            return values
        return values.reshape(*a.shape[:-1], self.shape[1], self.shape[0]).swapaxes(-1, -2)


class Layout:
    """An ordered set of named fields: the description of one packed vector.

    Parameters
    ----------
    name : str
        What the vector is (``"rise_nn.state"``); used in messages and in the C export.
    fields : iterable of (name, shape) or (name, shape, description)
        ``shape`` is an int (a vector) or (rows, cols) (a matrix, stored column-major).
    """

    def __init__(self, name: str, fields: Iterable[tuple] = ()):
        self.name = name
        out: list[Field] = []
        offset = 0
        for spec in fields:
            fname, shape = spec[0], _shape(spec[1])
            desc = spec[2] if len(spec) > 2 else ""
            out.append(Field(fname, shape, offset, desc))
            offset += shape[0] * shape[1]
        self._init(out, offset, {})

    def _init(self, fields: list[Field], size: int, parts: dict[str, slice]) -> None:
        self.fields: tuple[Field, ...] = tuple(fields)
        self.size = int(size)
        self._parts = dict(parts)
        by_name: dict[str, Field] = {}
        for f in self.fields:
            if f.name in by_name:
                raise ValueError(f"layout `{self.name}`: duplicate field `{f.name}`")
            by_name[f.name] = f
        short: dict[str, list[Field]] = {}
        for f in self.fields:
            short.setdefault(f.short_name, []).append(f)
        for s, fs in short.items():
            if len(fs) == 1 and s not in by_name:
                by_name[s] = fs[0]
        self._by_name = by_name

    # ------------------------------------------------------------------ composition
    @classmethod
    def compose(cls, name: str, parts: Mapping[str, Layout]) -> Layout:
        """Stack ``parts`` in order; field ``f`` of part ``p`` becomes ``"p.f"``."""
        fields: list[Field] = []
        spans: dict[str, slice] = {}
        offset = 0
        for pname, lay in parts.items():
            spans[pname] = slice(offset, offset + lay.size)
            for f in lay.fields:
                fields.append(Field(f"{pname}.{f.name}", f.shape, offset + f.offset,
                                    f.description))
            for sub, sl in lay._parts.items():
                spans[f"{pname}.{sub}"] = slice(offset + sl.start, offset + sl.stop)
            offset += lay.size
        out = cls.__new__(cls)
        out.name = name
        out._init(fields, offset, spans)
        return out

    def part(self, name: str) -> slice:
        """The slice of a whole part of a composed layout."""
        if name not in self._parts:
            raise self._unknown("part", name, self._parts)
        return self._parts[name]

    def _unknown(self, kind: str, name: str, known) -> KeyError:
        return KeyError(f"layout `{self.name}`: no {kind} `{name}`; {kind}s are "
                        f"{', '.join(known) or '(none)'}")

    @property
    def parts(self) -> tuple[str, ...]:
        return tuple(self._parts)

    # ------------------------------------------------------------------ lookup
    def __getitem__(self, name: str) -> Field:
        if name not in self._by_name:
            raise self._unknown("field", name, self.names)
        return self._by_name[name]

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __iter__(self) -> Iterator[Field]:
        return iter(self.fields)

    def __len__(self) -> int:
        return len(self.fields)

    def __repr__(self) -> str:
        inner = ", ".join(f"{f.name}{list(f.shape) if f.is_matrix else f'[{f.size}]'}"
                          for f in self.fields)
        return f"Layout({self.name!r}, size={self.size}: {inner})"

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    def slice(self, name: str) -> slice:
        """Slice of a field, or of a whole part of a composed layout."""
        if name in self._by_name:
            return self._by_name[name].slice
        return self.part(name)

    def span(self, first: str, last: str) -> builtins.slice:  # `slice` is the method above
        """The contiguous slice from field ``first`` to field ``last`` inclusive."""
        return slice(self[first].offset, self[last].stop)

    # ------------------------------------------------------------------ packing
    def get(self, vec: Any, name: str) -> Any:
        """Field (or part) ``name`` of ``vec``; see :meth:`Field.get`."""
        if name in self._by_name:
            return self._by_name[name].get(vec)
        sl = self.part(name)
        if isinstance(vec, (ca.SX, ca.MX, ca.DM)):
            return vec[sl.start : sl.stop]
        return np.asarray(vec)[..., sl]

    def unpack(self, vec: Any) -> dict[str, Any]:
        """Every field of ``vec`` by (qualified) name."""
        return {f.name: f.get(vec) for f in self.fields}

    def pack(self, values: Mapping[str, Any] | None = None, **kw: Any) -> np.ndarray:
        """The numeric packed vector from field values (all fields required; scalars broadcast).

        Matrices are flattened column-major. Raises ``KeyError`` naming a missing or unknown
        field, ``ValueError`` naming a field of the wrong size.
        """
        vals = dict(values or {}, **kw)
        out = np.zeros(self.size)
        seen = set()
        for key, value in vals.items():
            f = self[key]
            seen.add(f.name)
            a = np.asarray(value, dtype=float)
            if a.size == 1 and f.size != 1:
                a = np.full(f.shape, float(a.reshape(-1)[0]))
            if a.size != f.size:
                raise ValueError(f"layout `{self.name}`: field `{f.name}` has {f.size} values "
                                 f"{list(f.shape)}; received {a.size} {list(a.shape)}")
            out[f.slice] = a.reshape(-1, order="F") if a.ndim == 2 else a.reshape(-1)
        missing = [f.name for f in self.fields if f.name not in seen]
        if missing:
            raise KeyError(f"layout `{self.name}`: missing field(s) {', '.join(missing)}")
        return out

    def symbol(self, prefix: str | None = None,
               kind: type[ca.SX] | type[ca.MX] = ca.SX) -> Any:
        """A fresh symbol of this layout's size, named ``prefix`` (default the layout name)."""
        return kind.sym((prefix or self.name).replace(".", "_"), self.size)

    def to_dict(self) -> dict:
        """Name, size and every field's offset and shape (what the C export and tests read)."""
        return {"name": self.name, "size": self.size,
                "fields": [{"name": f.name, "offset": f.offset, "shape": list(f.shape),
                            "size": f.size, "description": f.description}
                           for f in self.fields],
                "parts": {k: [v.start, v.stop] for k, v in self._parts.items()}}


#: The plant's state: earth-frame pose and body-frame velocity.
PLANT_STATE = Layout("plant.state", [
    ("eta", 6, "earth-frame position [m] and ZYX Euler angles [rad]"),
    ("nu", 6, "body-frame linear [m/s] and angular [rad/s] velocity"),
])
