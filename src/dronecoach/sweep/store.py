"""The sweep result store: one SQLite row per finished run, keyed by the run's hash.

Only the driver writes, one transaction per finished chunk, in WAL mode: a run is either
wholly in the store or not at all, and a `kill -9` of the driver loses at most the chunks
still in flight. Keys are content hashes of resolved config and replicate, so re-running a
sweep (or another sweep sharing runs) skips what is done. Failed runs are kept with their
error and retried on the next pass; a successful result replaces a failure, never the reverse.
"""

from __future__ import annotations

import io
import json
import sqlite3
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dronecoach.learning.qlearning import STATS, EpisodeStats

EPISODE_FIELDS = STATS  # the scalar fields of EpisodeStats, in their declared order

SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    key TEXT PRIMARY KEY,
    status TEXT NOT NULL CHECK (status IN ('ok', 'failed')),
    error TEXT,
    episodes TEXT,
    q BLOB,
    wall_seconds REAL,
    finished_at REAL
);
CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT);
"""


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


def encode_episodes(episodes: Iterable[EpisodeStats]) -> str:
    """Episodes as JSON rows of EPISODE_FIELDS (floats round-trip exactly)."""
    return json.dumps([[getattr(e, f) for f in EPISODE_FIELDS] for e in episodes])


def decode_episodes(text: str) -> list[EpisodeStats]:
    return [EpisodeStats.from_record(r) for r in json.loads(text)]


def _q_bytes(q: np.ndarray | None) -> bytes | None:
    if q is None:
        return None
    buf = io.BytesIO()
    np.save(buf, q, allow_pickle=False)
    return buf.getvalue()


class Store:
    """A sweep folder's `store.sqlite`."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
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
        """Record outcomes in one transaction; a failure never overwrites a success."""
        now = time.time()
        with self._db:
            for o in outcomes:
                if o.ok:
                    self._db.execute(
                        "INSERT OR REPLACE INTO runs VALUES (?, 'ok', NULL, ?, ?, ?, ?)",
                        (
                            o.key,
                            o.episodes_json if o.episodes_json is not None else "[]",
                            _q_bytes(o.q),
                            o.wall_seconds,
                            now,
                        ),
                    )
                else:
                    self._db.execute(
                        "INSERT INTO runs VALUES (?, 'failed', ?, NULL, NULL, ?, ?) "
                        "ON CONFLICT(key) DO UPDATE SET error = excluded.error, "
                        "finished_at = excluded.finished_at WHERE status = 'failed'",
                        (o.key, o.error, o.wall_seconds, now),
                    )

    def done(self) -> set[str]:
        """Keys of runs finished successfully."""
        return {k for (k,) in self._db.execute("SELECT key FROM runs WHERE status = 'ok'")}

    def get(self, keys: Iterable[str]) -> dict[str, RunOutcome]:
        """Stored outcomes of the keys that have one."""
        keys = list(keys)
        out: dict[str, RunOutcome] = {}
        for i in range(0, len(keys), 500):
            part = keys[i : i + 500]
            marks = ",".join("?" * len(part))
            for key, status, error, episodes, q, wall in self._db.execute(
                f"SELECT key, status, error, episodes, q, wall_seconds FROM runs WHERE key IN ({marks})",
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
