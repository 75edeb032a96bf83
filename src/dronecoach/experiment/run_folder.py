"""A run's output folder: checked before the work, written as the work goes, resumable.

Before any training `RunFolder.open` checks that `--out` is (or can become) a folder this
process can write, with room for what the run will write, takes the folder's lock, and
refuses a folder that already holds results unless told to `force` (clear them) or `resume`
(finish them). `config.toml` is written first. Each finished agent is appended to
`agents.jsonl` (the journal: every episode's statistics, and the Q-table of unadvised agents,
one checksummed line per agent) and its rows to `episodes.csv`; each trainer is saved as
`trainer_<scenario>.npz` as soon as it is chosen. A run stopped at any point keeps every
finished agent, and `--resume` reruns only the missing ones: agents are seeded by name, so
the finished folder is the one an uninterrupted run writes (wall-time columns aside).

Agents are kept a batch at a time (what one worker chunk returns, `record_batch`): one write
and one fsync of the journal per batch, then the batch's episode rows, formatted once; at the
end `finish_episodes` puts those rows in the table's order by copying them, not formatting
them again.
"""

from __future__ import annotations

import base64
import contextlib
import csv
import dataclasses
import errno
import functools
import hashlib
import io
import json
import math
import operator
import os
import time
import tomllib
import zlib
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dronecoach.errors import UserError
from dronecoach.experiment.config import ExperimentConfig
from dronecoach.experiment.results import EPISODE_COLUMNS, episode_tuples
from dronecoach.experiment.tasks import AgentResult, scenario_label, transition_table
from dronecoach.learning.qlearning import (
    ACTION_CONFUSION,
    EVALUATION_CONFUSION,
    STATS,
    EpisodeStats,
    EpisodeTable,
)
from dronecoach.output_folder import FolderLock, check_writable, disk_error

JOURNAL = "agents.jsonl"
# What a run writes; --force removes exactly these (never other files a user keeps there).
OUTPUT_GLOBS = (
    "config.toml",
    JOURNAL,
    "episodes.csv",
    "summary.csv",
    "summary.json",
    "report.md",
    "trainer_*.npz",
    "*.png",
    "*.svg",
    "*.pdf",
    "*.tmp",
)
MAIN, BASELINE = "main", "baseline"  # the run itself; its direct-channel comparison run
AgentKey = tuple[str, str, int]  # scenario label, condition, agent


def expected_bytes(config: ExperimentConfig) -> int:
    """A generous estimate of what a run writes: journal, tables, trainers, figures."""
    agents = len(config.scenarios) * len(config.conditions) * config.agents
    per_episode = 400  # a journal line's share plus an episodes.csv row (measured: about 230)
    rewards = config.rewards
    q_bytes = max(transition_table(s, rewards).n_states for s in config.scenarios) * 9 * 8
    unadvised = sum(not c.advised for c in config.conditions) * config.agents
    tables = 2 * agents * config.episodes * per_episode  # x2: a table is rewritten atomically
    return tables + unadvised * len(config.scenarios) * q_bytes * 2 + 2_000_000  # + figures


def _existing_outputs(out: Path) -> list[str]:
    return sorted({p.name for g in OUTPUT_GLOBS for p in out.glob(g)})


def _pack(array: np.ndarray) -> dict[str, Any]:
    raw = np.ascontiguousarray(array).tobytes()
    z = base64.b64encode(zlib.compress(raw, 1)).decode()
    return {"dtype": array.dtype.str, "shape": list(array.shape), "z": z}


def _unpack(value: dict[str, Any]) -> np.ndarray:
    raw = zlib.decompress(base64.b64decode(value["z"]))
    return np.frombuffer(raw, dtype=value["dtype"]).reshape(value["shape"]).copy()


_FIELDS = tuple(f.name for f in dataclasses.fields(EpisodeStats))
_CAST = {f.name: f.type for f in dataclasses.fields(EpisodeStats)}


def _columns(episodes: Sequence[EpisodeStats]) -> dict[str, Any]:
    """Episodes field by field (every EpisodeStats field; arrays stacked, floats exact), read
    from the episodes' table: the learners' float vector cast back to each field's type."""
    table = EpisodeTable.of(episodes)
    if not len(table):
        return {name: [] for name in _FIELDS}
    out: dict[str, Any] = {}
    for name in _FIELDS:
        if name == "action_confusion":
            out[name] = _pack(table.action_confusion)
        elif name == "evaluation_confusion":
            out[name] = _pack(table.evaluation_confusion)
        else:
            col = table.stats[:, STATS.index(name)]
            cast = _CAST[name]
            out[name] = (
                col.tolist()
                if cast == "float"
                else (col != 0).tolist()
                if cast == "bool"
                else col.astype(np.int64).tolist()
            )
    return out


def _episodes(columns: dict[str, Any]) -> EpisodeTable:
    if set(columns) == set(_FIELDS) and all(isinstance(columns[n], list) for n in STATS):
        n = len(columns[STATS[0]])
        if n == 0:
            return EpisodeTable(np.zeros((0, len(STATS))))
        stats = np.array([columns[name] for name in STATS], np.float64).T
        return EpisodeTable(
            stats, _unpack(columns["action_confusion"]), _unpack(columns["evaluation_confusion"])
        )
    values = {k: (_unpack(v) if isinstance(v, dict) else v) for k, v in columns.items()}
    n = len(next(iter(values.values()))) if values else 0
    return EpisodeTable.of([EpisodeStats(**{k: v[i] for k, v in values.items()}) for i in range(n)])


def journal_line(phase: str, agent: AgentResult, keep_q: bool) -> str:
    """One agent as a checksummed journal line (every EpisodeStats field, floats exact)."""
    body = {
        "phase": phase,
        "scenario": agent.scenario,
        "condition": agent.condition,
        "agent": agent.agent,
        "episodes": _columns(agent.episodes),
        "wall_seconds": [float(w) for w in agent.wall_seconds],
        "q": _pack(agent.q) if keep_q else None,
    }
    text = json.dumps(body, separators=(",", ":"))
    return f"{hashlib.sha256(text.encode()).hexdigest()} {text}\n"


def episode_text(agents: Iterable[AgentResult]) -> list[str]:
    """Each agent's episodes.csv rows as one text, formatted as write_csv's DictWriter writes
    them (without its per-cell checks)."""
    out = []
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    for agent in agents:
        writer.writerows(episode_tuples([agent]))
        out.append(buffer.getvalue())
        buffer.seek(0)
        buffer.truncate()
    return out


# --- The same text built by hand for the fixed schema ---------------------------------------
# journal_line (json.dumps) and episode_text (the csv writer) are the general formatters. For
# the learners' EpisodeTable with ordinary values, `agent_text` builds the same bytes straight
# from the arrays: each float (returns, wall times) is repr'd once for both texts, as json and
# csv both write a finite float, and each integer once. Anything unusual (non-finite or huge
# values, other types, mismatched lengths, a schema that is not the one below) goes through
# the general formatters instead. tests/test_journal_text.py holds the two to the same bytes.
_RETURN_SLOTS = [STATS.index("env_return"), STATS.index("received_return")]
_REACHED = STATS.index("reached")
_FAST = (
    _FIELDS[: len(STATS)] == STATS
    and _FIELDS[len(STATS) :] == ("action_confusion", "evaluation_confusion")
    and [_CAST[n] for n in STATS]
    == ["float", "float"] + ["bool" if n == "reached" else "int" for n in STATS[2:]]
    and EPISODE_COLUMNS[4:6] == ("return", "received_return")
    and EPISODE_COLUMNS[6:15] == STATS[2:]
    and EPISODE_COLUMNS[15:]
    == (
        "advice_intended",
        "advice_delivered",
        "advice_different",
        "advice_misheard",
        "advice_rejected",
        "wall_seconds",
    )
)
_KEYS = [json.dumps(name) + ":" for name in _FIELDS]
_N_INTS = len(STATS) - 2 + 5  # episodes.csv's integer columns: the stats', then five sums
_SAFE = 2.0**53  # below this every float stat casts to int64 exactly


@functools.lru_cache(maxsize=64)
def _zero_pack(shape: tuple[int, ...]) -> str:
    """The packed JSON of an all-zero int64 confusion stack (an unadvised agent's)."""
    return json.dumps(_pack(np.zeros(shape, np.int64)), separators=(",", ":"))


@functools.lru_cache(maxsize=256)
def _head(scenario: str, condition: str) -> tuple[str, str]:
    """(the journal's scenario and condition members, episodes.csv's first two fields)."""
    buffer = io.StringIO()
    csv.writer(buffer).writerow([scenario, condition, ""])
    return (
        f'"scenario":{json.dumps(scenario)},"condition":{json.dumps(condition)}',
        buffer.getvalue()[: -len("\r\n")],  # "scenario,condition," as the writer quotes them
    )


def _plain_walls(walls) -> list[float] | None:
    if isinstance(walls, np.ndarray):
        return walls.tolist() if walls.dtype == np.float64 and walls.ndim == 1 else None
    if isinstance(walls, list) and all(type(w) is float for w in walls):
        return walls
    return None


# episodes.csv's integer columns from the stats' (steps .. reward_advice_different): the same
# nine, then advice intended, delivered, different (twice: also misheard) and rejected
_SUMS = np.zeros((len(STATS) - 2, _N_INTS), np.int64)
_SUMS[np.arange(len(STATS) - 2), np.arange(len(STATS) - 2)] = 1
for _col, _terms in enumerate(((3, 6), (4, 7), (5, 8), (5, 8), (3, 6)), start=len(STATS) - 2):
    _SUMS[list(_terms), _col] = 1
_SUMS[[4, 7], _N_INTS - 1] = -1  # rejected = intended - delivered
_INT_TEXT = tuple(str(i) for i in range(1 << 12))  # small counts, as str() writes them
_FLOAT_TEXT: dict[int, str] = {}  # repr of a return by its bits (-0.0 is not 0.0)
_BOOL_TEXT = ("false", "true")


def _ints(ints: np.ndarray) -> list[str] | tuple[str, ...]:
    """str of each integer of `ints` column after column (small ones looked up)."""
    values = ints.T.ravel().tolist()
    if len(values) > 1 and ints.min() >= 0 and ints.max() < len(_INT_TEXT):
        return operator.itemgetter(*values)(_INT_TEXT)
    return list(map(str, values))


def _returns_text(column: np.ndarray) -> list[str]:
    """repr of each float of a return column, remembered by bit pattern (returns repeat)."""
    if len(_FLOAT_TEXT) > 100_000:
        _FLOAT_TEXT.clear()
    known = _FLOAT_TEXT
    out = []
    for bits, value in zip(column.view(np.int64).tolist(), column.tolist(), strict=True):
        text = known.get(bits)
        if text is None:
            text = known[bits] = repr(value)
        out.append(text)
    return out


def _packed(array: np.ndarray) -> str:
    """json.dumps(_pack(array), separators=(",", ":")), by hand (base64 needs no escaping)."""
    raw = np.ascontiguousarray(array).tobytes()
    z = base64.b64encode(zlib.compress(raw, 1)).decode()
    shape = ",".join(map(str, array.shape))
    return f'{{"dtype":{json.dumps(array.dtype.str)},"shape":[{shape}],"z":"{z}"}}'


def _confusion_packs(table: EpisodeTable, n: int) -> tuple[str, str]:
    """The packed JSON of an agent's action and evaluation confusion stacks (an unadvised
    agent's all-zero ones remembered)."""
    action = (
        _zero_pack((n, *ACTION_CONFUSION))
        if table._action is None
        else _packed(table.action_confusion)
    )
    evaluation = (
        _zero_pack((n, *EVALUATION_CONFUSION))
        if table._evaluation is None
        else _packed(table.evaluation_confusion)
    )
    return action, evaluation


def agent_text(
    phase: str, agent: AgentResult, keep_q: bool, rows: bool = True
) -> tuple[str, str | None]:
    """One agent's journal line (journal_line's bytes) and, with `rows`, its episodes.csv rows
    (episode_text's bytes), built by hand from the arrays; the general formatters where a
    value is unusual."""
    table = EpisodeTable.of(agent.episodes)
    stats = table.stats
    n = len(stats)
    walls = _plain_walls(agent.wall_seconds)
    if (
        not _FAST
        or n == 0
        or walls is None
        or len(walls) != n
        or type(agent.agent) is not int
        or type(phase) is not str
        or type(agent.scenario) is not str
        or type(agent.condition) is not str
        or not np.abs(stats).max() < _SAFE  # also for NaN
        or not math.isfinite(sum(walls))  # also for inf, NaN and a huge sum
    ):
        line = journal_line(phase, agent, keep_q)
        return line, (episode_text([agent])[0] if rows else None)
    env = _returns_text(stats[:, _RETURN_SLOTS[0]])
    received = _returns_text(stats[:, _RETURN_SLOTS[1]])
    wall = list(map(repr, walls))
    ints = stats[:, 2:].astype(np.int64) @ _SUMS  # exact: small integers
    cells = _ints(ints)  # column after column, n each
    columns = [cells[j * n : (j + 1) * n] for j in range(_N_INTS)]
    cols = [",".join(c) for c in columns[: len(STATS) - 2]]
    reached = (stats[:, _REACHED] != 0).tolist()
    cols[_REACHED - 2] = ",".join([_BOOL_TEXT[r] for r in reached])
    action, evaluation = _confusion_packs(table, n)
    members, fields = _head(agent.scenario, agent.condition)
    episodes = ",".join(
        [
            _KEYS[0] + "[" + ",".join(env) + "]",
            _KEYS[1] + "[" + ",".join(received) + "]",
            *(key + "[" + col + "]" for key, col in zip(_KEYS[2 : len(STATS)], cols, strict=True)),
            _KEYS[len(STATS)] + action,
            _KEYS[len(STATS) + 1] + evaluation,
        ]
    )
    q = _packed(agent.q) if keep_q else "null"
    text = (
        f'{{"phase":{json.dumps(phase)},{members},"agent":{agent.agent},'
        f'"episodes":{{{episodes}}},"wall_seconds":[{",".join(wall)}],"q":{q}}}'
    )
    line = f"{hashlib.sha256(text.encode()).hexdigest()} {text}\n"
    if not rows:
        return line, None
    # Row e: scenario,condition,agent,e,return,received,<_N_INTS integers>,wall
    head = f"{fields}{agent.agent},"
    out = [
        f"{head}{e},{env[e]},{received[e]},{','.join(c)},{wall[e]}\r\n"
        for e, c in enumerate(zip(*columns, strict=True))
    ]
    return line, "".join(out)


# --- A batch's numbers in one compiled pass -------------------------------------------------
_MEMBER_KEYS = "".join(_KEYS[: len(STATS)]).encode()
_MEMBER_AT = np.cumsum([0, *(len(k) for k in _KEYS[: len(STATS)])]).astype(np.int64)


def batch_text(
    phase: str, agents: Sequence[AgentResult], keep: set[int], rows: bool = True
) -> list[tuple[str, str | None]]:
    """`agent_text` of each agent (its Q-table kept where its id is in `keep`): the bytes are
    agent_text's, but for the batch's ordinary agents (halves for returns, a float64 array of
    wall times, ASCII names, one episode count) the numbers are written for all of them in one
    compiled pass (`batch_text.write_batch`), about a third of agent_text's time."""
    texts: list[tuple[str, str | None] | None] = [None] * len(agents)
    chosen = _ordinary(agents) if _FAST else []
    if len(chosen) > 1:
        _write_ordinary(phase, [agents[i] for i in chosen], keep, rows, chosen, texts)
    return [
        t if t is not None else agent_text(phase, a, id(a) in keep, rows)
        for t, a in zip(texts, agents, strict=True)
    ]


def _ordinary(agents: Sequence[AgentResult]) -> list[int]:
    """The places of the agents whose values `write_batch` can write (checked by type here,
    by value in `_write_ordinary`)."""
    chosen, n = [], None
    for i, a in enumerate(agents):
        table, walls = a.episodes, a.wall_seconds
        if (
            type(table) is EpisodeTable
            and type(walls) is np.ndarray
            and walls.dtype == np.float64
            and walls.ndim == 1
            and len(walls) == len(table) > 0
            and (n is None or len(walls) == n)
            and type(a.agent) is int
            and type(a.scenario) is str
            and type(a.condition) is str
            and a.scenario.isascii()
            and a.condition.isascii()
        ):
            chosen.append(i)
            n = len(walls)
    return chosen


def _write_ordinary(phase, agents, keep, rows, places, texts) -> None:
    from dronecoach.experiment.batch_text import HALF_LIMIT, wall_nanoseconds, write_batch

    stats = np.stack([a.episodes.stats for a in agents])  # (agents, episodes, stats)
    walls = np.stack([a.wall_seconds for a in agents])
    returns = stats[:, :, _RETURN_SLOTS]
    with np.errstate(over="ignore", invalid="ignore"):  # hostile values are only tested here
        twice = 2.0 * returns
        ok = (np.abs(stats) < _SAFE).all(axis=(1, 2))  # also for NaN
        ok &= ((np.abs(returns) < HALF_LIMIT) & (np.rint(twice) == twice)).all(axis=(1, 2))
        ok &= (np.abs(walls) < 1e300).all(axis=1)  # finite, and so is their sum (agent_text's)
    if not ok.all():  # the others take agent_text
        keep_rows = np.flatnonzero(ok)
        agents = [agents[k] for k in keep_rows]
        places = [places[k] for k in keep_rows]
        stats, walls, returns = stats[keep_rows], walls[keep_rows], returns[keep_rows]
        if len(agents) < 2:
            return
    n = stats.shape[1]
    ints = stats[:, :, 2:].astype(np.int64) @ _SUMS  # exact: small integers
    reached = stats[:, :, _REACHED] != 0
    wall_ns = wall_nanoseconds(walls)  # the learners' (whole nanoseconds): written compiled
    wall_at = np.zeros(walls.size + 1, np.int64)
    wall_text = ""
    if (wall_ns < 0).any():  # the others as repr writes them
        other = np.flatnonzero(wall_ns.ravel() < 0)
        reprs = list(map(repr, walls.ravel()[other].tolist()))
        lengths = np.zeros(walls.size, np.int64)
        lengths[other] = np.fromiter(map(len, reprs), np.int64, len(reprs))
        np.cumsum(lengths, out=wall_at[1:])
        wall_text = "".join(reprs)
    heads = [_head(a.scenario, a.condition) for a in agents]
    head_bytes = [fields.encode() for _, fields in heads]
    head_at = np.zeros(len(agents) + 1, np.int64)
    np.cumsum(np.fromiter(map(len, head_bytes), np.int64, len(agents)), out=head_at[1:])
    buf, at = write_batch(
        np.ascontiguousarray(returns),
        ints,
        reached,
        _REACHED,
        np.array([a.agent for a in agents], np.int64),
        np.frombuffer(_MEMBER_KEYS, np.uint8),
        _MEMBER_AT,
        np.frombuffer(b"".join(head_bytes), np.uint8),
        head_at,
        wall_ns,
        np.frombuffer(wall_text.encode(), np.uint8),
        wall_at,
    )
    text = buf.tobytes().decode("ascii")
    at = at.tolist()
    phase_json = json.dumps(phase)
    action_key, evaluation_key = _KEYS[len(STATS)], _KEYS[len(STATS) + 1]
    for a, place, (members_at, walls_at, rows_at, end), (members, _) in zip(
        agents, places, at, heads, strict=True
    ):
        action, evaluation = _confusion_packs(a.episodes, n)
        q = _packed(a.q) if id(a) in keep else "null"
        line = (
            f'{{"phase":{phase_json},{members},"agent":{a.agent},"episodes":{{'
            f"{text[members_at:walls_at]},{action_key}{action},{evaluation_key}{evaluation}}},"
            f'"wall_seconds":[{text[walls_at:rows_at]}],"q":{q}}}'
        )
        line = f"{hashlib.sha256(line.encode()).hexdigest()} {line}\n"
        texts[place] = (line, text[rows_at:end] if rows else None)


class Batch(list):
    """The agents of one worker chunk with their journal lines and (main run) episode rows,
    formatted on the worker that trained them (`pack_batch`): `record_batch` then only writes
    the text, so the run's own process spends a write per chunk, not a format per agent."""

    phase: str = MAIN
    journal: str | None = None
    rows: list[str] | None = None
    seconds: float = 0.0  # the worker's time formatting them

    def __reduce__(self):
        # What travels back from a worker: the learners' agents as a few stacked arrays
        # (stats, wall times) instead of several small objects per agent, which cost about
        # 60 us an agent to pickle and unpickle; anything else as it is.
        extra = (self.phase, self.journal, self.rows, self.seconds)
        packed = _stack_agents(self)
        if packed is None:
            return _batch_of, (list(self), *extra)
        return _unstack_batch, (packed, *extra)


_NO_Q = np.zeros((0, 0))


def _stack_agents(agents: Sequence[AgentResult]) -> tuple | None:
    """A batch's agents as (names, stats, walls, Q-tables, confusion stacks), where each is
    an AgentResult of the learners (an EpisodeTable, float64 wall times of its length, a
    Q-table or none); None otherwise."""
    if not agents:
        return None
    n = len(agents[0].wall_seconds)
    tables, walls = [], []
    for a in agents:
        t, w = a.episodes, a.wall_seconds
        if (
            type(a) is not AgentResult
            or type(t) is not EpisodeTable
            or len(t) != n
            or type(w) is not np.ndarray
            or w.dtype != np.float64
            or w.shape != (n,)
            or type(a.q) is not np.ndarray
        ):
            return None
        tables.append(t)
        walls.append(w)
    names = [(a.scenario, a.condition, a.agent) for a in agents]
    qs = {i: a.q for i, a in enumerate(agents) if a.q.shape != (0, 0) or a.q.dtype != np.float64}
    confusion = [(t._action, t._evaluation) for t in tables]
    return names, np.stack([t.stats for t in tables]), np.stack(walls), qs, confusion


def _batch_of(agents: list, phase: str, journal, rows, seconds: float) -> Batch:
    batch = Batch(agents)
    batch.phase, batch.journal, batch.rows, batch.seconds = phase, journal, rows, seconds
    return batch


def _unstack_batch(packed: tuple, phase: str, journal, rows, seconds: float) -> Batch:
    names, stats, walls, qs, confusion = packed
    agents = [
        AgentResult(s, c, i, EpisodeTable(stats[k], *confusion[k]), walls[k], qs.get(k, _NO_Q))
        for k, (s, c, i) in enumerate(names)
    ]
    return _batch_of(agents, phase, journal, rows, seconds)


def _kept_q(q_conditions: frozenset[str], agents: Sequence[AgentResult]) -> set[int]:
    """The ids of a batch's agents whose Q-table the journal keeps. Of the trainer pool's
    conditions (`q_conditions`) only the batch's best agent per scenario (pick_trainer's
    choice) keeps its Q-table: the best of any
    set of journalled agents is the best of its own batch, so a resume that picks the trainer
    again always finds its table, and the other pool agents' tables (28.8 KB each on the
    paper's maps) are neither formatted nor written."""
    from dronecoach.experiment.protocol import pick_trainer

    pools: dict[tuple[str, str], list[AgentResult]] = {}
    for a in agents:
        if a.condition in q_conditions and a.q.size:
            pools.setdefault((a.scenario, a.condition), []).append(a)
    keep = {id(pick_trainer(pool)) for pool in pools.values()}
    return keep


def batch_lines(phase: str, q_conditions: frozenset[str], agents: Sequence[AgentResult]) -> str:
    """A batch's journal lines; of the trainer pool only the batch's best agent per scenario
    keeps its Q-table (`_kept_q`)."""
    keep = _kept_q(q_conditions, agents)
    return "".join(line for line, _ in batch_text(phase, agents, keep, rows=False))


def pack_batch(phase: str, q_conditions: frozenset[str], agents: list[AgentResult]) -> Batch:
    """A chunk's journal text (`batch_lines`) and rows; runs on a worker (`RunFolder.packer`),
    the same text `record_batch` would format."""
    t0 = time.perf_counter()
    batch = Batch(agents)
    batch.phase = phase
    keep = _kept_q(q_conditions, agents)
    texts = batch_text(phase, agents, keep, rows=phase == MAIN)
    batch.journal = "".join(line for line, _ in texts)
    batch.rows = [rows for _, rows in texts] if phase == MAIN else None
    batch.seconds = time.perf_counter() - t0
    return batch


def read_journal(path: Path) -> tuple[dict[str, dict[AgentKey, AgentResult]], int]:
    """Agents of a journal by phase, and how many lines failed their checksum (a line torn by
    a kill or a full disk, or edited): those agents are simply run again."""
    phases: dict[str, dict[AgentKey, AgentResult]] = {MAIN: {}, BASELINE: {}}
    bad = 0
    if not path.exists():
        return phases, 0
    for line in path.read_text(errors="replace").splitlines():
        digest, _, text = line.partition(" ")
        if hashlib.sha256(text.encode()).hexdigest() != digest:
            bad += 1
            continue
        body = json.loads(text)
        episodes = _episodes(body["episodes"])
        q = _unpack(body["q"]) if body["q"] is not None else np.zeros((0, 0))
        agent = AgentResult(
            body["scenario"], body["condition"], body["agent"], episodes, body["wall_seconds"], q
        )
        phases.setdefault(body["phase"], {})[(agent.scenario, agent.condition, agent.agent)] = agent
    return phases, bad


def _config_differences(saved: str, config: ExperimentConfig) -> list[str]:
    try:
        old = tomllib.loads(saved)
    except tomllib.TOMLDecodeError:
        return ["(config.toml is not valid TOML)"]
    new = tomllib.loads(config.to_toml())
    return sorted(k for k in old.keys() | new.keys() if old.get(k) != new.get(k))


def _runs(spans: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Spans merged where each begins where the one before it ends (a worker chunk's agents
    lie together in the file and in the table): one copy per run, not per agent."""
    out: list[list[int]] = []
    for offset, size in spans:
        if out and out[-1][0] + out[-1][1] == offset:
            out[-1][1] += size
        else:
            out.append([offset, size])
    return [(o, n) for o, n in out]


def _copy_span(src: int, dst: int, offset: int, size: int) -> None:
    """`size` bytes of `src` from `offset` appended to `dst`: in the kernel where it can
    (copy_file_range: no pass through Python's memory), else read and written."""
    copy = getattr(os, "copy_file_range", None)
    while size > 0 and copy is not None:
        try:
            n = copy(src, dst, size, offset)
        except OSError as exc:  # another file system, or none: copy the bytes ourselves
            if exc.errno not in (errno.EXDEV, errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
                raise
            break
        if n == 0:
            raise OSError(errno.EIO, f"episodes.csv ends before byte {offset + size}")
        offset, size = offset + n, size - n
    while size > 0:
        data = os.pread(src, min(size, 1 << 24), offset)
        if not data:
            raise OSError(errno.EIO, f"episodes.csv ends before byte {offset + size}")
        os.write(dst, data)  # a regular file: written whole
        offset, size = offset + len(data), size - len(data)


def _consecutive(spans: list[tuple[int, int]], start: int) -> list[tuple[int, int]]:
    out = []
    for _, size in spans:
        out.append((start, size))
        start += size
    return out


class RunFolder:
    """The folder of one `dronecoach run`; use as a context manager (it holds the lock)."""

    def __init__(self, out: Path, config: ExperimentConfig):
        self.out = Path(out)
        self.config = config
        self.done: dict[str, dict[AgentKey, AgentResult]] = {MAIN: {}, BASELINE: {}}
        self.resumed = 0  # agents taken from an earlier pass
        self.torn = 0  # journal lines that failed their checksum
        self.recorded = 0  # agents finished in this pass
        self._lock = FolderLock(self.out, "run")
        self.stale_lock_pid: int | None = None
        self._journal = None
        self._episodes = None
        self._rows_at = self._header_bytes = 0  # next rows' offset in episodes.csv; header's size
        self._rows: dict[AgentKey, tuple[int, int]] = {}  # an agent's rows: offset, length
        self.fsyncs = 0  # journal fsyncs in this pass (one per batch)

    @classmethod
    def open(
        cls, out: Path, config: ExperimentConfig, *, force: bool = False, resume: bool = False
    ) -> RunFolder:
        """Check and lock `out`, then clear it (force), load it (resume) or refuse it."""
        if force and resume:
            raise UserError("--force starts over and --resume continues: give one of them")
        folder = cls(out, config)
        check_writable(folder.out, expected_bytes(config))
        folder._lock.__enter__()
        folder.stale_lock_pid = folder._lock.stale_pid
        try:
            folder._prepare(force, resume)
        except BaseException:
            folder._lock.__exit__(None, None, None)
            raise
        return folder

    def _prepare(self, force: bool, resume: bool) -> None:
        out = self.out
        if (out / "store.sqlite").exists():
            raise UserError(f"{out} holds a sweep (store.sqlite), not a run; choose another --out")
        existing = _existing_outputs(out)
        if existing and not (force or resume):
            shown = ", ".join(existing[:5]) + (", ..." if len(existing) > 5 else "")
            raise UserError(
                f"{out} already holds a run ({shown}); pass --resume to finish it, --force to "
                "replace it, or choose another --out"
            )
        saved = out / "config.toml"
        if resume and saved.exists():
            differs = _config_differences(saved.read_text(), self.config)
            if differs:
                raise UserError(
                    f"{out} holds a run of a different config (differs in: {', '.join(differs)}); "
                    "resume with the same experiment and options, or pass --force to replace it"
                )
            self.done, self.torn = read_journal(out / JOURNAL)
            self.resumed = sum(len(d) for d in self.done.values())
        elif resume and existing:
            raise UserError(
                f"{out} has outputs but no config.toml, so there is nothing to resume safely; "
                "pass --force to replace them"
            )
        if force or (resume and not saved.exists()):
            for name in existing:
                (out / name).unlink()
        self._write(saved, self.config.to_toml())
        # Start the journal and the episode table from the verified agents only, so a line
        # torn by the interruption never survives into the finished folder.
        keep_q = self._keeps_q
        lines = [
            agent_text(phase, a, keep_q(a.condition) and a.q.size > 0, rows=False)[0]
            for phase, d in self.done.items()
            for a in d.values()
        ]
        self._write(out / JOURNAL, "".join(lines))
        header = io.StringIO()
        csv.writer(header).writerow(EPISODE_COLUMNS)
        self._write(out / "episodes.csv", header.getvalue())
        try:
            self._journal = (out / JOURNAL).open("a")
            self._episodes = (out / "episodes.csv").open("a", newline="")
            self._rows_at = self._header_bytes = self._episodes.tell()
            self._append_rows(list(self.done[MAIN].values()))
        except OSError as exc:
            raise self.failure(exc) from None

    def _keeps_q(self, condition: str) -> bool:
        """Unadvised agents keep their Q-table in the journal when one of them may become the
        trainer (a resumed run chooses among them again)."""
        cfg = self.config
        if cfg.trainer.source != "best_autonomous" or not any(c.advised for c in cfg.conditions):
            return False
        return not next(c for c in cfg.conditions if c.name == condition).advised

    def _write(self, path: Path, text: str) -> None:
        tmp = path.with_suffix(path.suffix + ".tmp")
        try:
            tmp.write_text(text)
            tmp.replace(path)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise self.failure(exc) from None

    def packer(self, phase: str = MAIN):
        """What a worker applies to its chunk (picklable): `pack_batch` for this run. Its
        compiled part is made ready here first, before the run forks its workers."""
        from dronecoach.experiment.batch_text import warm_up

        warm_up()
        return functools.partial(pack_batch, phase, self._q_conditions())

    def _q_conditions(self) -> frozenset[str]:
        return frozenset(c.name for c in self.config.conditions if self._keeps_q(c.name))

    def record(self, agent: AgentResult, phase: str = MAIN) -> None:
        """Keep one finished agent (a batch of one)."""
        self.record_batch([agent], phase)

    def record_batch(self, agents: Sequence[AgentResult], phase: str = MAIN) -> None:
        """Keep finished agents: their journal lines in one write and one fsync, then (main
        run) their episode rows, formatted once. On return they are on disk and count done."""
        if not agents:
            return
        packed = isinstance(agents, Batch) and agents.phase == phase and agents.journal is not None
        if packed:  # formatted on the worker
            text, rows = agents.journal, agents.rows
        else:
            text, rows = batch_lines(phase, self._q_conditions(), agents), None
        try:
            self._journal.write(text)
            self._journal.flush()
            os.fsync(self._journal.fileno())
            self.fsyncs += 1
            if phase == MAIN:
                self._append_rows(agents, rows)
        except OSError as exc:
            raise self.failure(exc) from None
        if packed:
            agents.journal = agents.rows = None  # on disk now: the text need not stay in memory
        done = self.done.setdefault(phase, {})
        for a in agents:
            done[(a.scenario, a.condition, a.agent)] = a
        self.recorded += len(agents)

    def _append_rows(self, agents: Sequence[AgentResult], texts: list[str] | None = None) -> None:
        """Append agents' episode rows (`texts`: already formatted) and remember where each
        agent's rows lie."""
        if texts is None:
            texts = [agent_text(MAIN, a, False)[1] for a in agents]
        at = self._rows_at
        for agent, t in zip(agents, texts, strict=True):
            size = len(t.encode(self._episodes.encoding))
            self._rows[(agent.scenario, agent.condition, agent.agent)] = (at, size)
            at += size
        self._episodes.write("".join(texts))
        self._episodes.flush()
        self._rows_at = at

    def finish_episodes(self, agents: Sequence[AgentResult]) -> Path:
        """episodes.csv in the order of `agents` (the result's), from the rows already written:
        copied where they lie out of order, never formatted again."""
        path = self.out / "episodes.csv"
        keys = [(a.scenario, a.condition, a.agent) for a in agents]
        try:
            self._episodes.flush()
            spans = [self._rows[k] for k in keys]
            header = self._header_bytes
            if (
                _consecutive(spans, header) == spans
                and header + sum(size for _, size in spans) == self._rows_at
            ):
                return path  # already the table: nothing to move
            tmp = path.with_suffix(".csv.tmp")
            with path.open("rb") as src, tmp.open("wb") as dst:
                for offset, size in _runs([(0, header), *spans]):
                    _copy_span(src.fileno(), dst.fileno(), offset, size)
            tmp.replace(path)
        except OSError as exc:
            raise self.failure(exc) from None
        self._episodes.close()
        self._episodes = path.open("a", newline="")
        self._rows = {k: s for k, s in zip(keys, _consecutive(spans, header), strict=True)}
        self._rows_at = self._episodes.tell()
        return path

    def save_trainer(self, label: str, q: np.ndarray) -> None:
        """Save a scenario's trainer as soon as it is chosen."""
        from dronecoach.learning.trainer import save_q

        scenario = next(s for s in self.config.scenarios if scenario_label(s) == label)
        table = transition_table(scenario, self.config.rewards)
        path = self.out / f"trainer_{label}.npz"
        tmp = self.out / f"trainer_{label}.tmp.npz"
        try:
            save_q(tmp, q, table)
            tmp.replace(path)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise self.failure(exc) from None

    def failure(self, exc: OSError) -> UserError:
        """A disk error during the run, as a UserError that says what is kept (half-written
        temporary files are removed: the journal has everything they held)."""
        for tmp in self.out.glob("*.tmp"):
            with contextlib.suppress(OSError):
                tmp.unlink()
        why = disk_error(exc) or str(exc)
        return UserError(f"cannot write {self.out}: {why}. {self.kept()}")

    def kept(self) -> str:
        """What an interrupted or failed run leaves behind, and how to go on."""
        n = sum(len(d) for d in self.done.values())
        return (
            f"{n} finished agents are kept in {self.out / JOURNAL} (rows in episodes.csv); run "
            "the same command with --resume to finish the rest"
        )

    def close(self) -> None:
        for f in (self._journal, self._episodes):
            if f is not None:
                with contextlib.suppress(OSError):
                    f.close()
        self._journal = self._episodes = None
        self._lock.__exit__(None, None, None)

    def __enter__(self) -> RunFolder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
