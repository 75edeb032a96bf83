"""Arena maps: a plain-text grid of 1 m cells, and the two scenarios of the paper.

Format: one character per cell, one line per row, north row first; ``S`` start, ``T`` target
(the exit), ``#`` pillar, ``.`` free. Lines starting with ``#`` followed by a space, and blank
lines, are comments. The arena is walled all round; the exit is the target cell.
"""

from __future__ import annotations

import hashlib
from collections import deque
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from dronecoach.errors import UserError

SCENARIOS = ("open", "pillars")
CELL_SIZE = 1.0
PILLAR_DIAMETER = 0.8
_CHARS = {".": "free", "#": "pillar", "S": "start", "T": "target"}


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

    def in_bounds(self, x: int, y: int) -> bool:
        return 0 <= x < self.width and 0 <= y < self.height

    def is_free(self, x: int, y: int) -> bool:
        """True for a cell inside the arena that holds no pillar."""
        return self.in_bounds(x, y) and (x, y) not in self.pillars

    def reachable_cells(self) -> list[tuple[int, int]]:
        """Free cells reachable from the start by 1 m moves, in row-major order (y, then x)."""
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

    def to_text(self) -> str:
        """The map in its file format (without comments)."""
        rows = []
        for y in range(self.height - 1, -1, -1):
            row = []
            for x in range(self.width):
                if (x, y) == self.start:
                    row.append("S")
                elif (x, y) == self.target:
                    row.append("T")
                elif (x, y) in self.pillars:
                    row.append("#")
                else:
                    row.append(".")
            rows.append("".join(row))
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
                    raise MapError(
                        f"{where}: unknown character {char!r}; use '.' free, '#' pillar, "
                        "'S' start, 'T' target"
                    )
                if char == "#":
                    pillars.add((x, y))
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
        grid = cls(width, height, start, target, frozenset(pillars), name)
        if target not in grid.reachable_cells():
            raise MapError(
                f"{source}:{target_at[0]}:{target_at[1]}: the target cannot be reached from the "
                "start; open a path through the pillars"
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
