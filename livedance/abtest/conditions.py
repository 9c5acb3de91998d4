"""What is compared: the conditions and the A/B cells of a test (thesis Table 6.3).

A *condition* says how a segment is danced: the expert's original choreography danced with its
capture takes (``choreography = "original"``, corpus pieces only), or one of the synthesis
scenarios of §6.3.1 (``best``, ``likely``, ``exchangeable``, ``acoustic``, ``transition``) with a
motion method (``mlpg`` or the thesis' sampler ``thesis``, §6.3.2), a model file, a variation
and a seed.  A *cell* is a pair of conditions ``(a, b)`` with a number of segments; a cell with
``a == b`` compares two renderings of the same condition (another seed for a synthesis, the
next capture take of each figure for the original), as Table 6.3's diagonal.

A table file (TOML) names both::

    [conditions]
    original = { choreography = "original" }
    mlpg     = { choreography = "best", method = "mlpg" }
    thesis   = { choreography = "best", method = "thesis", variation = 1.0 }

    [[pairs]]
    a = "mlpg"
    b = "thesis"
    segments = 6
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from pathlib import Path

from livedance.errors import LivedanceError

try:  # Python >= 3.11; tomli (the same parser) before
    import tomllib
except ImportError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: Synthesis scenarios of thesis §6.3.1 (as :data:`livedance.learn.decode.SCENARIOS`).
SCENARIOS = ("best", "likely", "exchangeable", "acoustic", "transition")
ORIGINAL = "original"
METHODS = ("mlpg", "thesis")
_CONDITION_KEYS = {"choreography", "method", "model", "variation", "seed"}
_PAIR_KEYS = {"a", "b", "segments"}


@dataclass(frozen=True)
class Condition:
    """How a segment is danced.

    ``choreography``: ``"original"`` or a scenario; ``method``: ``"mlpg"`` or ``"thesis"``;
    ``model``: model file (``None``: the shipped default); ``variation``: scale of the random
    variation (0 = the mean performance); ``seed``: random seed of the figures and the
    variation.  The original is always danced with ``variation`` 0 (the capture itself).
    """

    name: str
    choreography: str
    method: str = "mlpg"
    model: str | None = None
    variation: float = 0.5
    seed: int = 0

    @property
    def is_original(self) -> bool:
        return self.choreography == ORIGINAL

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Cell:
    """A/B cell: conditions ``a`` and ``b`` (names) compared on ``segments`` segments."""

    a: str
    b: str
    segments: int

    @property
    def diagonal(self) -> bool:
        return self.a == self.b


@dataclass(frozen=True)
class Table:
    """The conditions (in display order) and the cells of a test."""

    conditions: dict[str, Condition]
    cells: list[Cell]

    @property
    def n_segments(self) -> int:
        return sum(c.segments for c in self.cells)

    @property
    def needs_original(self) -> bool:
        used = {n for c in self.cells for n in (c.a, c.b)}
        return any(self.conditions[n].is_original for n in used)

    def to_dict(self) -> dict:
        return {"conditions": {k: v.to_dict() for k, v in self.conditions.items()},
                "cells": [asdict(c) for c in self.cells]}

    @classmethod
    def from_dict(cls, d: dict) -> Table:
        conds = {k: Condition(**v) for k, v in d["conditions"].items()}
        return cls(conds, [Cell(**c) for c in d["cells"]])


def table_6_3(with_original: bool = True) -> Table:
    """Thesis Table 6.3: original, best, likely, exchangeable and only-transition, one segment
    per diagonal cell and three per other cell (35 segments).  Without the original (songs
    that are not corpus pieces) the four synthesis scenarios (22 segments)."""
    names = ([ORIGINAL] if with_original else []) + ["best", "likely", "exchangeable",
                                                     "transition"]
    conds = {n: Condition(n, n) for n in names}
    cells = [Cell(a, b, 1 if i == j else 3)
             for i, a in enumerate(names) for j, b in enumerate(names) if j >= i]
    return Table(conds, cells)


def load_table(path: str | os.PathLike) -> Table:
    """Read a table file (TOML, see the module docstring); one-line errors naming the file."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise LivedanceError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise LivedanceError(f"{p}: cannot read ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise LivedanceError(f"{p}: not valid TOML ({exc})") from None
    return table_from_data(data, str(p), base=p.parent)


def table_from_data(data: dict, where: str = "table", base: Path | None = None) -> Table:
    """A :class:`Table` from parsed TOML ``data``; model paths are relative to ``base``."""
    extra = set(data) - {"conditions", "pairs"}
    if extra:
        raise LivedanceError(f"{where}: unknown section(s) {', '.join(sorted(extra))} "
                             f"(expected [conditions] and [[pairs]])")
    raw = data.get("conditions")
    if not isinstance(raw, dict) or not raw:
        raise LivedanceError(f"{where}: needs a [conditions] table naming at least one condition")
    conds: dict[str, Condition] = {}
    for name, spec in raw.items():
        conds[name] = _condition(name, spec, where, base)
    pairs = data.get("pairs")
    if not isinstance(pairs, list) or not pairs:
        raise LivedanceError(f"{where}: needs at least one [[pairs]] entry (a, b, segments)")
    cells, seen = [], set()
    for i, pr in enumerate(pairs, 1):
        if not isinstance(pr, dict) or set(pr) - _PAIR_KEYS or not {"a", "b"} <= set(pr):
            raise LivedanceError(f"{where}: pair {i} must have a, b and optionally segments "
                                 f"(and nothing else)")
        a, b, n = pr["a"], pr["b"], pr.get("segments", 1)
        for c in (a, b):
            if c not in conds:
                raise LivedanceError(f"{where}: pair {i} names condition {c!r}, which "
                                     f"[conditions] does not define")
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 1000:
            raise LivedanceError(f"{where}: pair {i}: segments must be an integer 1..1000")
        key = frozenset((a, b))
        if key in seen:
            raise LivedanceError(f"{where}: pair {i} ({a}, {b}) is listed twice")
        seen.add(key)
        cells.append(Cell(a, b, n))
    used = {n for c in cells for n in (c.a, c.b)}
    return Table({k: v for k, v in conds.items() if k in used}, cells)


def _condition(name: str, spec, where: str, base: Path | None) -> Condition:
    if not isinstance(name, str) or not name.replace("_", "").replace("-", "").isalnum():
        raise LivedanceError(f"{where}: condition name {name!r} must be letters, digits, - or _")
    if not isinstance(spec, dict):
        raise LivedanceError(f"{where}: condition {name} must be a table, e.g. "
                             f"{name} = {{ choreography = \"best\" }}")
    extra = set(spec) - _CONDITION_KEYS
    if extra:
        raise LivedanceError(f"{where}: condition {name}: unknown key(s) "
                             f"{', '.join(sorted(extra))} (known: "
                             f"{', '.join(sorted(_CONDITION_KEYS))})")
    ch = spec.get("choreography")
    if ch not in (ORIGINAL, *SCENARIOS):
        raise LivedanceError(f"{where}: condition {name}: choreography must be one of "
                             f"{', '.join((ORIGINAL, *SCENARIOS))}, got {ch!r}")
    method = spec.get("method", "mlpg")
    if method not in METHODS:
        raise LivedanceError(f"{where}: condition {name}: method must be mlpg or thesis, "
                             f"got {method!r}")
    var = spec.get("variation", 0.0 if ch == ORIGINAL else 0.5)
    if not isinstance(var, (int, float)) or isinstance(var, bool) or not 0 <= var <= 10:
        raise LivedanceError(f"{where}: condition {name}: variation must be a number 0..10")
    seed = spec.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise LivedanceError(f"{where}: condition {name}: seed must be a non-negative integer")
    model = spec.get("model")
    if model is not None:
        if not isinstance(model, str) or not model:
            raise LivedanceError(f"{where}: condition {name}: model must be a file name")
        mp = Path(model)
        if base is not None and not mp.is_absolute():
            mp = base / mp
        if not mp.is_file():
            raise LivedanceError(f"{where}: condition {name}: model file {mp} does not exist")
        model = str(mp.resolve())
    if ch == ORIGINAL and (method != "mlpg" or var != 0 or model is not None):
        raise LivedanceError(f"{where}: condition {name}: the original is the capture itself; "
                             f"it takes no method, variation or model")
    return Condition(name, ch, method, model, float(var), int(seed))
