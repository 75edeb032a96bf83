"""The sweep result store: one SQLite row per finished run, keyed by the run's hash.

Only the driver writes, one transaction per finished chunk, in WAL mode: a run is either
wholly in the store or not at all, and a `kill -9` of the driver loses at most the chunks
still in flight. Keys are content hashes of resolved config and replicate, so re-running a
sweep (or another sweep sharing runs) skips what is done. Failed runs are kept with their
error and retried on the next pass; a successful result replaces a failure, never the reverse.

Every row carries a SHA-256 checksum of its contents. Opening a store checks the file and
every row: a damaged store (a truncated file, garbage in the header or the pages, a value
edited by hand) raises `StoreDamaged`, which says which runs survive; `repair=True` keeps the
verified rows in a fresh file (the damaged one is kept beside it) so only the rest run again.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import shutil
import sqlite3
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dronecoach.errors import UserError
from dronecoach.learning.qlearning import STATS, EpisodeStats, EpisodeTable

EPISODE_FIELDS = STATS  # the scalar fields of EpisodeStats, in their declared order

SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    key TEXT PRIMARY KEY,
    status TEXT NOT NULL CHECK (status IN ('ok', 'failed')),
    error TEXT,
    episodes TEXT,
    q BLOB,
    wall_seconds REAL,
    finished_at REAL,
    checksum TEXT
);
CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT);
"""


COLUMNS = "key, status, error, episodes, q, wall_seconds, finished_at, checksum"
Row = tuple  # one runs row in COLUMNS order


class StoreDamaged(UserError):
    """The store file or some of its rows are damaged."""


def row_checksum(
    key: str, status: str, error: str | None, episodes: str | None, q: bytes | None, wall: float
) -> str:
    """SHA-256 of everything a row contributes to the outputs."""
    h = hashlib.sha256()
    for part in (key, status, error or "", episodes or "", repr(float(wall or 0.0))):
        h.update(part.encode())
        h.update(b"\0")
    h.update(q or b"")
    return h.hexdigest()


def _verified(row: Row) -> bool:
    """Whether a row (as read, possibly from a damaged page) matches its checksum."""
    try:
        key, status, error, episodes, q, wall, _, checksum = row
        return isinstance(checksum, str) and checksum == row_checksum(
            key, status, error, episodes, q, wall
        )
    except (TypeError, ValueError, AttributeError, UnicodeError):
        return False


@dataclass
class RunOutcome:
    """What a worker sends back for one run: its episodes as compact JSON rows (or an error)
    and, for pool agents, the Q-table. Encoded in the worker, so the driver only stores it."""

    key: str
    episodes_json: str | None
    error: str | None = None
    q: np.ndarray | None = None
    wall_seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.error is None

    @property
    def episodes(self) -> list[EpisodeStats] | None:
        return decode_episodes(self.episodes_json) if self.episodes_json is not None else None

    def episode_stats(self) -> np.ndarray:
        """The episodes as an (episodes, len(STATS)) float64 array, the learners' stats
        vectors (what statistics read), without an EpisodeStats per episode."""
        rows = json.loads(self.episodes_json or "[]")
        return np.array(rows, np.float64).reshape(len(rows), len(EPISODE_FIELDS))


def encode_episodes(episodes: Iterable[EpisodeStats]) -> str:
    """Episodes as JSON rows of EPISODE_FIELDS (floats round-trip exactly); an EpisodeTable
    is read column-wise, each field cast back to its type (the same text)."""
    if isinstance(episodes, EpisodeTable):
        stats = episodes.stats
        columns = [
            stats[:, i].tolist()
            if _TYPES[f] == "float"
            else (stats[:, i] != 0).tolist()
            if _TYPES[f] == "bool"
            else stats[:, i].astype(np.int64).tolist()
            for i, f in enumerate(EPISODE_FIELDS)
        ]
        return json.dumps([list(row) for row in zip(*columns, strict=True)])
    return json.dumps([[getattr(e, f) for f in EPISODE_FIELDS] for e in episodes])


_TYPES = {f.name: f.type for f in dataclasses.fields(EpisodeStats)}


def decode_episodes(text: str) -> list[EpisodeStats]:
    return [EpisodeStats.from_record(r) for r in json.loads(text)]


def _q_bytes(q: np.ndarray | None) -> bytes | None:
    if q is None:
        return None
    buf = io.BytesIO()
    np.save(buf, q, allow_pickle=False)
    return buf.getvalue()


class Store:
    """A sweep folder's `store.sqlite`, checked when opened.

    `expected` names the runs a caller needs (key -> label such as "run 12") so that a damage
    report can say which of them survive; `repair` rebuilds a damaged store from its verified
    rows instead of raising `StoreDamaged`. `repaired` then says what was dropped.
    """

    def __init__(self, path: Path, expected: Mapping[str, str] | None = None, repair: bool = False):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.repaired: str | None = None
        expected = expected or {}
        problem = _check(self.path)
        if problem is not None:
            rows = salvage(self.path, expected)
            if not repair:
                raise StoreDamaged(_damage_report(self.path, problem, rows, expected))
            self.repaired = _rebuild(self.path, rows, expected)
        self._db = sqlite3.connect(self.path, timeout=30)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.executescript(SCHEMA)
        self._db.commit()

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def put(self, outcomes: Iterable[RunOutcome]) -> None:
        """Record outcomes in one transaction; a failure never overwrites a success. A disk
        that is full or read-only loses this transaction only, never the committed ones."""
        try:
            self._put(list(outcomes))
        except sqlite3.OperationalError as exc:
            raise UserError(
                f"cannot write {self.path}: {exc}; every run committed before is kept: free some "
                "space and run the sweep again with --resume to do the rest"
            ) from None

    def _put(self, outcomes: list[RunOutcome]) -> None:
        now = time.time()
        with self._db:
            for o in outcomes:
                if o.ok:
                    episodes = o.episodes_json if o.episodes_json is not None else "[]"
                    q = _q_bytes(o.q)
                    self._db.execute(
                        "INSERT OR REPLACE INTO runs VALUES (?, 'ok', NULL, ?, ?, ?, ?, ?)",
                        (
                            o.key,
                            episodes,
                            q,
                            o.wall_seconds,
                            now,
                            row_checksum(o.key, "ok", None, episodes, q, o.wall_seconds),
                        ),
                    )
                else:
                    checksum = row_checksum(o.key, "failed", o.error, None, None, o.wall_seconds)
                    self._db.execute(
                        "INSERT INTO runs VALUES (?, 'failed', ?, NULL, NULL, ?, ?, ?) "
                        "ON CONFLICT(key) DO UPDATE SET error = excluded.error, "
                        "wall_seconds = excluded.wall_seconds, finished_at = excluded.finished_at, "
                        "checksum = excluded.checksum WHERE status = 'failed'",
                        (o.key, o.error, o.wall_seconds, now, checksum),
                    )

    def done(self) -> set[str]:
        """Keys of runs finished successfully."""
        return {k for (k,) in self._db.execute("SELECT key FROM runs WHERE status = 'ok'")}

    def get(self, keys: Iterable[str], with_q: bool = True) -> dict[str, RunOutcome]:
        """Stored outcomes of the keys that have one (`with_q=False`: without Q-tables)."""
        keys = list(keys)
        out: dict[str, RunOutcome] = {}
        q_column = "q" if with_q else "NULL"
        for i in range(0, len(keys), 500):
            part = keys[i : i + 500]
            marks = ",".join("?" * len(part))
            for key, status, error, episodes, q, wall in self._db.execute(
                f"SELECT key, status, error, episodes, {q_column}, wall_seconds FROM runs "
                f"WHERE key IN ({marks})",
                part,
            ):
                out[key] = RunOutcome(
                    key,
                    episodes if status == "ok" else None,
                    error,
                    np.load(io.BytesIO(q), allow_pickle=False) if q is not None else None,
                    wall or 0.0,
                )
        return out

    def set_meta(self, name: str, value: str) -> None:
        with self._db:
            self._db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (name, value))

    def meta(self, name: str) -> str | None:
        row = self._db.execute("SELECT value FROM meta WHERE name = ?", (name,)).fetchone()
        return row[0] if row else None


def _connect_ro(path: Path) -> sqlite3.Connection:
    return sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=30)


def _check(path: Path) -> str | None:
    """Why the store at `path` is damaged, or None when the file and every row check out.
    A store from before row checksums gets them here (its rows are trusted once)."""
    if not path.exists():
        return None
    try:
        db = sqlite3.connect(path, timeout=30)
        try:
            problems = [r[0] for r in db.execute("PRAGMA quick_check")]
            if problems != ["ok"]:
                return "; ".join(problems[:3])
            tables = {n for (n,) in db.execute("SELECT name FROM sqlite_master")}
            if "runs" not in tables:
                return None  # an empty store
            columns = [r[1] for r in db.execute("PRAGMA table_info(runs)")]
            if "checksum" not in columns:
                _add_checksums(db)
            bad = sum(not _verified(r) for r in db.execute(f"SELECT {COLUMNS} FROM runs"))
            if bad:
                return f"{bad} rows fail their checksum (changed after they were written)"
        finally:
            db.close()
    except sqlite3.DatabaseError as exc:
        return str(exc)
    return None


def _add_checksums(db: sqlite3.Connection) -> None:
    with db:
        db.execute("ALTER TABLE runs ADD COLUMN checksum TEXT")
        rows = db.execute("SELECT key, status, error, episodes, q, wall_seconds FROM runs")
        for key, status, error, episodes, q, wall in rows.fetchall():
            db.execute(
                "UPDATE runs SET checksum = ? WHERE key = ?",
                (row_checksum(key, status, error, episodes, q, wall), key),
            )


PAGE_SIZES = (4096, 1024, 2048, 8192, 16384, 32768, 65536)


def _header_fixed(path: Path, page_size: int) -> Path | None:
    """A copy of the store with a rebuilt 100-byte file header (for garbage written over it);
    sqlite then sizes the file from its length and reads the pages as they are."""
    data = bytearray(path.read_bytes())
    if len(data) < page_size * 2:
        return None
    header = bytearray(100)
    header[0:16] = b"SQLite format 3\0"
    header[16:18] = (page_size if page_size < 65536 else 1).to_bytes(2, "big")
    header[18], header[19] = 1, 1  # rollback journal (no -wal file needed)
    header[21], header[22], header[23] = 64, 32, 32
    header[24:28] = (1).to_bytes(4, "big")  # change counter != version-valid-for below, so
    header[92:96] = (0).to_bytes(4, "big")  # the page count is taken from the file's size
    header[44:48] = (4).to_bytes(4, "big")  # schema format
    header[56:60] = (1).to_bytes(4, "big")  # UTF-8
    header[96:100] = sqlite3.sqlite_version_info[0].to_bytes(4, "big")
    data[:100] = header
    fixed = path.with_name(path.name + f".header-{page_size}")
    fixed.write_bytes(bytes(data))
    return fixed


def _read_rows(path: Path, keys: Iterable[str]) -> dict[str, Row]:
    """Every row sqlite can still read: a full scan, else row by row (a damaged page stops a
    scan, while lookups by rowid or key may still reach the rows on the other pages)."""
    rows: dict[str, Row] = {}
    try:
        db = _connect_ro(path)
        db.execute("PRAGMA writable_schema = ON")  # read a file shorter than its header says
    except sqlite3.DatabaseError:
        return rows
    select = f"SELECT {COLUMNS} FROM runs"
    try:
        try:
            for row in db.execute(select):
                rows[row[0]] = row
            return rows
        except sqlite3.DatabaseError:
            pass
        rowids: list[int] = []
        with contextlib.suppress(sqlite3.DatabaseError):
            rowids.extend(i for (i,) in db.execute("SELECT rowid FROM runs"))
        lookups = [(f"{select} WHERE rowid = ?", i) for i in rowids]
        lookups += [(f"{select} WHERE key = ?", k) for k in keys]
        for query, value in lookups:
            try:
                row = db.execute(query, (value,)).fetchone()
            except sqlite3.DatabaseError:
                continue
            if row is not None:
                rows.setdefault(row[0], row)
    finally:
        db.close()
    return rows


def salvage(path: Path, expected: Mapping[str, str] | None = None) -> dict[str, Row]:
    """The rows of a damaged store that can be read and pass their checksum."""
    keys = list(expected or {})
    rows = _read_rows(path, keys)
    if not rows:  # maybe only the file header is garbage
        for size in PAGE_SIZES:
            fixed = _header_fixed(path, size)
            if fixed is None:
                continue
            try:
                rows = _read_rows(fixed, keys)
            finally:
                fixed.unlink(missing_ok=True)
            if rows:
                break
    return {k: r for k, r in rows.items() if _verified(r)}


def _names(keys: Iterable[str], expected: Mapping[str, str], limit: int = 8) -> str:
    names = [expected[k] for k in keys]
    return ", ".join(names[:limit]) + (
        f" and {len(names) - limit} more" if len(names) > limit else ""
    )


def _damage_report(
    path: Path, problem: str, rows: Mapping[str, Row], expected: Mapping[str, str]
) -> str:
    lost = [k for k in expected if k not in rows]
    if expected:
        intact = len(expected) - len(lost)
        what = f"{intact} of the {len(expected)} runs this sweep needs are intact and verified"
        what += f"; lost or failing their checksum: {_names(lost, expected)}" if lost else ""
    else:
        what = f"{len(rows)} rows are intact and verified"
    return (
        f"{path} is damaged ({problem}): {what}. Run again with --repair to keep the verified "
        f"rows and re-run the rest (the damaged file is kept as {path.name}.damaged)."
    )


def _rebuild(path: Path, rows: Mapping[str, Row], expected: Mapping[str, str]) -> str:
    """Replace a damaged store with its verified rows; the damaged file is kept aside."""
    fresh = path.with_name(path.name + ".repair")
    fresh.unlink(missing_ok=True)
    db = sqlite3.connect(fresh)
    try:
        db.executescript(SCHEMA)
        with db:
            db.executemany(f"INSERT INTO runs ({COLUMNS}) VALUES (?,?,?,?,?,?,?,?)", rows.values())
    finally:
        db.close()
    for suffix in ("", "-wal", "-shm"):
        damaged = path.with_name(path.name + suffix)
        if damaged.exists():
            shutil.move(damaged, path.with_name(path.name + ".damaged" + suffix))
    fresh.replace(path)
    lost = [k for k in expected if k not in rows]
    return f"kept {len(rows)} verified rows; {len(lost)} of the runs this sweep needs run again"
