"""The grid of a sweep: axes parsed from ``--grid`` text, their points, and the run seeds.

An axis is ``name=start:stop:count[:log]`` (``count`` values from ``start`` to ``stop``, both
included, evenly or log-spaced) or ``name=v1,v2,...`` (the values as given), in SI units.
Every value is checked against :data:`mc_ros.core.params.PARAM_SPECS` before anything runs;
the counts ``N_m`` and ``N_c`` must be integers on every point.

Seeds (:func:`derive_seed`): each run's seed is a stable hash of (the base seed, the point's
parameter values, the seed index) -- SHA-256 of a canonical JSON text fed to
:class:`numpy.random.SeedSequence` -- so a run's result does not depend on the number of
workers, the order of completion or the other points of the grid.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from mc_ros.core.params import PARAM_SPECS, ParameterError, Params

__all__ = ["Axis", "Grid", "parse_axis", "derive_seed", "integral_count", "COUNT_TOLERANCE"]

#: a count within this relative distance of an integer is that integer (linspace rounding)
COUNT_TOLERANCE = 1e-9
#: the most values one axis may have (a typo such as 1:2:1e6 is refused, not allocated)
MAX_AXIS_VALUES = 100_000


@dataclass(frozen=True)
class Axis:
    """One swept parameter: its name, its values (SI) and how they were given."""

    name: str
    values: tuple[float, ...]
    spec: str  #: the ``--grid`` text after ``name=``
    log: bool = False  #: log-spaced (the plot uses a log axis)

    def to_json(self) -> dict:
        return {"name": self.name, "values": list(self.values), "spec": self.spec, "log": self.log}


def _number(text: str, item: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ParameterError(f"--grid {item!r}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise ParameterError(f"--grid {item!r}: {text!r} is not a finite number")
    return v


def _range_values(parts: list[str], item: str) -> tuple[list[float], bool]:
    """Values of ``start:stop:count[:log]``."""
    if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] not in ("log", "lin")):
        raise ParameterError(
            f"--grid {item!r}: expected name=start:stop:count[:log] or name=v1,v2,..."
        )
    start, stop = _number(parts[0], item), _number(parts[1], item)
    try:
        n = int(parts[2])
    except ValueError:
        raise ParameterError(f"--grid {item!r}: count {parts[2]!r} is not an integer") from None
    if not 1 <= n <= MAX_AXIS_VALUES:
        raise ParameterError(f"--grid {item!r}: count {n} outside 1..{MAX_AXIS_VALUES}")
    log = len(parts) == 4 and parts[3] == "log"
    if log:
        if start <= 0 or stop <= 0:
            raise ParameterError(f"--grid {item!r}: a log grid needs start and stop > 0")
        values = np.geomspace(start, stop, n)
    else:
        values = np.linspace(start, stop, n)
    if n > 1:  # exact end points (geomspace/linspace may round the last one)
        values[0], values[-1] = start, stop
    return [float(v) for v in values], log


def integral_count(name: str, value: float, where: str) -> float:
    """``value`` as an exact integer if it is one (within :data:`COUNT_TOLERANCE`), else a
    :class:`ParameterError` naming ``where``."""
    r = round(value)
    if abs(value - r) > COUNT_TOLERANCE * max(1.0, abs(value)):
        raise ParameterError(
            f"{where}: {name} = {value!r} is not an integer (counts of molecules must be integral)"
        )
    return float(r)


def parse_axis(item: str) -> Axis:
    """One ``--grid`` argument -> :class:`Axis` (values checked, counts integral)."""
    name, eq, rest = item.partition("=")
    name = name.strip()
    if not eq or not name or not rest.strip():
        raise ParameterError(
            f"--grid {item!r}: expected name=start:stop:count[:log] or name=v1,v2,..."
        )
    if name not in PARAM_SPECS:
        raise ParameterError(
            f"--grid {item!r}: unknown parameter {name!r}; known: {', '.join(PARAM_SPECS)}"
        )
    rest = rest.strip()
    if ":" in rest:
        values, log = _range_values(rest.split(":"), item)
    else:
        values, log = [_number(v.strip(), item) for v in rest.split(",")], False
    spec = PARAM_SPECS[name]
    out = []
    for v in values:
        try:
            spec.check(v)
        except ParameterError as exc:
            raise ParameterError(f"--grid {item!r}: {exc}") from None
        out.append(integral_count(name, v, f"--grid {item!r}") if spec.count else v)
    if len(set(out)) != len(out):
        raise ParameterError(f"--grid {item!r}: repeated values")
    return Axis(name=name, values=tuple(out), spec=rest, log=log)


@dataclass(frozen=True)
class Grid:
    """The swept axes (in command-line order) on top of base parameters."""

    axes: tuple[Axis, ...]

    @classmethod
    def parse(cls, items: Sequence[str]) -> Grid:
        axes = tuple(parse_axis(item) for item in items)
        names = [a.name for a in axes]
        for n in names:
            if names.count(n) > 1:
                raise ParameterError(f"--grid: {n} is given twice")
        return cls(axes)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.axes)

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    def points(self) -> Iterator[tuple[tuple[int, ...], dict[str, float]]]:
        """``(index, {name: value})`` for every point, in C order."""
        for index in itertools.product(*(range(n) for n in self.shape)):
            yield index, {a.name: a.values[i] for a, i in zip(self.axes, index)}

    def check(self, base: Params, *, integral_counts: bool) -> None:
        """Refuse (ParameterError naming it) a point whose parameter set is invalid, or, for
        the stochastic kernel (``integral_counts``), a non-integral base count."""
        if integral_counts:
            for name in ("N_m", "N_c"):
                if name not in self.names:
                    integral_count(name, getattr(base, name), "base parameters")
        for _index, point in self.points():
            base.replace(**point)

    def to_json(self) -> list[dict]:
        return [a.to_json() for a in self.axes]


def _canonical(value: float) -> str:
    """A float's exact text (``float.hex``): the same value always gives the same text."""
    return float(value).hex()


def derive_seed(base_seed: int, point: dict[str, float], seed_index: int) -> int:
    """The seed of one run, in [0, 2**63): a stable hash of (``base_seed``, the point's
    parameter values, ``seed_index``), independent of the rest of the grid."""
    text = json.dumps(
        {
            "seed": int(base_seed),
            "index": int(seed_index),
            "point": {k: _canonical(v) for k, v in sorted(point.items())},
        },
        sort_keys=True,
        separators=(",", ":"),
    )
    digest = hashlib.sha256(text.encode()).digest()
    ss = np.random.SeedSequence(int.from_bytes(digest, "little"))
    return int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
