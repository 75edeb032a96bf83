"""Arena maps: a plain-text grid of 1 m cells, the two scenarios of the paper and the house.

Format: one character per cell, one line per row, north row first; ``S`` start, ``T`` target
(the exit), ``#`` pillar, ``.`` free. Lines starting with ``#`` followed by a space, and blank
lines, are comments. The arena is walled all round; the exit is the target cell.

Obstacles with a vertical extent (`KINDS`; the ceiling is 3 m, the drone flies at the levels
0.5, 1.5 and 2.5 m): ``W`` wall (0-3 m, fills its cell), ``_`` low furniture (0-1 m: table,
bed, sofa), ``=`` tall furniture (0-2 m: wardrobe, fridge, bookcase), ``-`` hanging lamp or
wall shelf (2-3 m), ``~`` low-hanging cupboard or soffit (1-3 m). ``#`` and ``W`` block every
level; a map with any of the other kinds `has_heights`: its state then includes the altitude
level, and a cell is free or blocked per level.
"""

from __future__ import annotations

import hashlib
from collections import deque
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from dronecoach.errors import UserError

SCENARIOS = ("open", "pillars", "house")  # the built-in maps, by name
PAPER_SCENARIOS = ("open", "pillars")  # the paper's two arenas: an experiment's default
CELL_SIZE = 1.0
PILLAR_DIAMETER = 0.8
FURNITURE_SIZE = 0.8  # m: the square footprint of a piece of furniture, centred in its cell
LEVELS = (0.5, 1.5, 2.5)  # m: the drone's altitude levels; level 1 is the start
START_LEVEL = 1
CEILING = 3.0  # m


@dataclass(frozen=True)
class Kind:
    """An obstacle kind of the map format: what it is, its vertical extent and footprint."""

    char: str
    name: str
    bottom: float  # m
    top: float  # m
    footprint: float  # m, side of the square (or diameter of a pillar) centred in the cell

    def blocks(self, level: int) -> bool:
        """Whether the obstacle fills the altitude `level` (0, 1, 2)."""
        return self.bottom < LEVELS[level] < self.top


KINDS: dict[str, Kind] = {
    k.char: k
    for k in (
        Kind("#", "pillar", 0.0, CEILING, PILLAR_DIAMETER),
        Kind("W", "wall", 0.0, CEILING, CELL_SIZE),
        Kind("_", "low furniture", 0.0, 1.0, FURNITURE_SIZE),
        Kind("=", "tall furniture", 0.0, 2.0, FURNITURE_SIZE),
        Kind("-", "hanging lamp or shelf", 2.0, CEILING, FURNITURE_SIZE),
        Kind("~", "low-hanging cupboard", 1.0, CEILING, FURNITURE_SIZE),
    )
}
FULL_HEIGHT = frozenset(c for c, k in KINDS.items() if k.bottom <= 0.0 and k.top >= CEILING)
_CHARS = {".": "free", "S": "start", "T": "target", **{c: k.name for c, k in KINDS.items()}}
_LEGEND = "'.' free, 'S' start, 'T' target, " + ", ".join(
    f"'{k.char}' {k.name} ({k.bottom:g}-{k.top:g} m)" for k in KINDS.values()
)


class MapError(UserError):
    """A map file that cannot be used; the message names the line and column."""


@dataclass(frozen=True)
class GridMap:
    """A rectangular arena of 1 m cells with pillars, a start and a target cell."""

    width: int
    height: int
    start: tuple[int, int]
    target: tuple[int, int]
    pillars: frozenset[tuple[int, int]] = field(default_factory=frozenset)
    name: str = "custom"
    # Every other obstacle: cell -> its `KINDS` character (walls and furniture).
    obstacles: dict[tuple[int, int], str] = field(default_factory=dict, hash=False)

    def in_bounds(self, x: int, y: int) -> bool:
        return 0 <= x < self.width and 0 <= y < self.height

    @property
    def has_heights(self) -> bool:
        """True when some obstacle blocks only some levels: the state then has the level."""
        return any(c not in FULL_HEIGHT for c in self.obstacles.values())

    def kind_at(self, x: int, y: int) -> Kind | None:
        """The obstacle kind in a cell (None for a free cell or one outside the arena)."""
        if (x, y) in self.pillars:
            return KINDS["#"]
        char = self.obstacles.get((x, y))
        return None if char is None else KINDS[char]

    def is_free(self, x: int, y: int, level: int | None = None) -> bool:
        """True for a cell inside the arena with nothing in it at `level` (None: at any)."""
        if not self.in_bounds(x, y):
            return False
        kind = self.kind_at(x, y)
        if kind is None:
            return True
        return level is not None and not kind.blocks(level)

    def reachable_cells(self) -> list[tuple[int, int]]:
        """Free cells reachable from the start by 1 m moves, in row-major order (y, then x).
        In a map with heights: the cells of `reachable_voxels`."""
        if self.has_heights:
            return sorted(
                {(x, y) for x, y, _ in self.reachable_voxels()}, key=lambda c: (c[1], c[0])
            )
        seen = {self.start}
        queue = deque([self.start])
        while queue:
            x, y = queue.popleft()
            for dx, dy in ((0, 1), (1, 0), (0, -1), (-1, 0)):
                nxt = (x + dx, y + dy)
                if nxt not in seen and self.is_free(*nxt):
                    seen.add(nxt)
                    queue.append(nxt)
        return sorted(seen, key=lambda c: (c[1], c[0]))

    def reachable_voxels(self) -> list[tuple[int, int, int]]:
        """(x, y, level) free and reachable from the start at `START_LEVEL` by 1 m moves and
        climbs, ordered by y, then x, then level. The target cell is terminal: nothing is
        reached through it."""
        first = (*self.start, START_LEVEL)
        seen = {first}
        queue = deque([first])
        steps = ((0, 1, 0), (1, 0, 0), (0, -1, 0), (-1, 0, 0), (0, 0, 1), (0, 0, -1))
        while queue:
            x, y, z = queue.popleft()
            if (x, y) == self.target:
                continue
            for dx, dy, dz in steps:
                nxt = (x + dx, y + dy, z + dz)
                if (
                    nxt not in seen
                    and 0 <= nxt[2] < len(LEVELS)
                    and self.is_free(nxt[0], nxt[1], nxt[2])
                ):
                    seen.add(nxt)
                    queue.append(nxt)
        return sorted(seen, key=lambda v: (v[1], v[0], v[2]))

    def char_at(self, x: int, y: int) -> str:
        """The map-format character of a cell."""
        if (x, y) == self.start:
            return "S"
        if (x, y) == self.target:
            return "T"
        if (x, y) in self.pillars:
            return "#"
        return self.obstacles.get((x, y), ".")

    def boxes(self) -> list[tuple[int, int, Kind]]:
        """Every obstacle with its kind, (x, y, kind), sorted by cell: what a 3-D model of the
        arena (MuJoCo, a picture, another engine) builds at each cell's heights."""
        cells = sorted(set(self.pillars) | set(self.obstacles), key=lambda c: (c[1], c[0]))
        return [(x, y, self.kind_at(x, y)) for x, y in cells]

    def to_text(self) -> str:
        """The map in its file format (without comments)."""
        rows = []
        for y in range(self.height - 1, -1, -1):
            rows.append("".join(self.char_at(x, y) for x in range(self.width)))
        return "\n".join(rows) + "\n"

    @property
    def digest(self) -> str:
        """Short content hash of the layout; stored with trainers to check they match a map."""
        return hashlib.sha256(self.to_text().encode()).hexdigest()[:16]

    @classmethod
    def from_text(cls, text: str, name: str = "custom", source: str = "<map>") -> GridMap:
        """Parse the map format; raise `MapError` naming line and column of what is wrong."""
        rows: list[tuple[int, str]] = []
        for lineno, raw in enumerate(text.splitlines(), start=1):
            line = raw.rstrip()
            if not line or line.startswith("# ") or line == "#":
                continue
            rows.append((lineno, line))
        if not rows:
            raise MapError(f"{source}: the map has no rows; expected lines of {''.join(_CHARS)}")
        width = len(rows[0][1])
        height = len(rows)
        start = target = None
        pillars = set()
        obstacles: dict[tuple[int, int], str] = {}
        for row_index, (lineno, line) in enumerate(rows):
            if len(line) != width:
                raise MapError(
                    f"{source}:{lineno}: row has {len(line)} cells but the first row has {width}; "
                    "all rows must be the same length"
                )
            y = height - 1 - row_index
            for x, char in enumerate(line):
                where = f"{source}:{lineno}:{x + 1}"
                if char not in _CHARS:
                    raise MapError(f"{where}: unknown character {char!r}; use {_LEGEND}")
                if char == "#":
                    pillars.add((x, y))
                elif char in KINDS:
                    obstacles[(x, y)] = char
                elif char == "S":
                    if start is not None:
                        raise MapError(f"{where}: a second start 'S'; a map has exactly one")
                    start = (x, y)
                elif char == "T":
                    if target is not None:
                        raise MapError(f"{where}: a second target 'T'; a map has exactly one")
                    target = (x, y)
                    target_at = (lineno, x + 1)
        if start is None:
            raise MapError(f"{source}: no start cell; mark one cell 'S'")
        if target is None:
            raise MapError(f"{source}: no target cell; mark one cell 'T'")
        grid = cls(width, height, start, target, frozenset(pillars), name, obstacles)
        if target not in grid.reachable_cells():
            raise MapError(
                f"{source}:{target_at[0]}:{target_at[1]}: the target cannot be reached from the "
                "start; open a path through the pillars"
                + (" at some altitude level (0.5, 1.5, 2.5 m)" if grid.has_heights else "")
            )
        return grid

    @classmethod
    def load(cls, path: str | Path) -> GridMap:
        """Read a map file; its stem becomes the map's name."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise MapError(f"cannot read map file {path}: {exc}") from exc
        return cls.from_text(text, name=path.stem, source=str(path))


def load_scenario(scenario: str | Path) -> GridMap:
    """A built-in scenario by name ("open", "pillars") or a map file by path."""
    if str(scenario) in SCENARIOS:
        text = resources.files("dronecoach.maps").joinpath(f"{scenario}.txt").read_text()
        return GridMap.from_text(text, name=str(scenario), source=f"<scenario {scenario}>")
    path = Path(scenario)
    if path.suffix == "" and not path.exists():
        raise MapError(
            f"unknown scenario {str(scenario)!r}; use one of {', '.join(SCENARIOS)} or a map file path"
        )
    if not path.exists():
        raise MapError(f"map file {path} does not exist")
    return GridMap.load(path)
