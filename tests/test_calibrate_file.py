"""The transition-file format (`core.transition_file`): round trip and refusal of bad files."""

from __future__ import annotations

import numpy as np
import pytest

from dronecoach.core.actions import Action, Outcome
from dronecoach.core.grid import GridMap, load_scenario
from dronecoach.core.transition_file import load_distribution, read_distribution, save_distribution
from dronecoach.core.transitions import build_table
from dronecoach.errors import UserError


@pytest.fixture(scope="module")
def table():
    return build_table(load_scenario("open"))


def deterministic(table, k: int = 1):
    """The table itself as a distribution padded to K entries."""
    shape = (table.n_states, table.n_actions, k)
    next_state = np.zeros(shape, dtype=np.int64)
    outcome = np.zeros(shape, dtype=np.int64)
    prob = np.zeros(shape)
    next_state[:, :, 0] = table.next_state
    outcome[:, :, 0] = table.outcome
    prob[:, :, 0] = 1.0
    return next_state, outcome, prob, np.full(table.next_state.shape, 7, dtype=np.int64)


def two_way(table):
    """A distribution where every forward move from a free cell stalls with probability 0.3."""
    ns, oc, pr, n = deterministic(table, 2)
    f = Action.FORWARD
    for s in range(table.n_states):
        if table.terminal[s] or table.outcome[s, f] == Outcome.COLLISION:
            continue
        ns[s, f, 1] = s
        oc[s, f, 1] = Outcome.FURTHER
        pr[s, f] = (0.7, 0.3)
    return ns, oc, pr, n


def test_round_trip_keeps_every_array_and_the_source(table, tmp_path):
    ns, oc, pr, n = two_way(table)
    path = save_distribution(tmp_path / "t.npz", table, ns, oc, pr, n, "physics:test seed=3")
    f = read_distribution(path, table)
    assert f.source == "physics:test seed=3"
    assert f.scenario == "open"
    for got, want in ((f.next_state, ns), (f.outcome, oc), (f.prob, pr), (f.samples, n)):
        assert got.dtype == want.dtype and np.array_equal(got, want)
    got = load_distribution(path, table)
    assert all(np.array_equal(a, b) for a, b in zip(got, (ns, oc, pr), strict=True))


def test_a_name_without_npz_suffix_is_kept(table, tmp_path):
    path = save_distribution(tmp_path / "cal.bin", table, *deterministic(table), "x")
    assert path.exists() and not (tmp_path / "cal.bin.npz").exists()
    load_distribution(path, table)


def test_file_of_another_map_is_refused(table, tmp_path):
    path = save_distribution(tmp_path / "t.npz", table, *deterministic(table), "x")
    other = build_table(load_scenario("pillars"))
    with pytest.raises(UserError, match="measured on map 'open', which differs from 'pillars'"):
        load_distribution(path, other)


def test_same_size_map_with_other_layout_is_refused(table, tmp_path):
    small = build_table(GridMap.from_text("S..\n...\n..T", name="m"))
    moved = build_table(GridMap.from_text("S..\n...\n.T.", name="m"))
    path = save_distribution(tmp_path / "t.npz", small, *deterministic(small), "x")
    with pytest.raises(UserError, match="differs"):
        load_distribution(path, moved)


def _write_raw(path, table, **override):
    ns, oc, pr, n = deterministic(table)
    arrays = dict(
        next_state=ns,
        outcome=oc,
        prob=pr,
        samples=n,
        map_digest=np.array(table.grid.digest),
        map_text=np.array(table.grid.to_text()),
        scenario=np.array(table.grid.name),
        cells=table.cells,
        source=np.array("raw"),
    )
    arrays.update(override)
    arrays = {k: v for k, v in arrays.items() if v is not None}
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"prob": None}, "lacks prob"),
        ({"next_state": np.zeros((3, 9, 1), dtype=np.int64)}, "next_state has shape"),
        ({"prob": np.full((400, 9, 1), 0.5)}, "sum to 0.5, not 1"),
        ({"prob": np.ones((400, 9, 1), dtype=np.int64)}, "prob must be floating"),
        ({"samples": np.zeros((400, 8), dtype=np.int64)}, "samples has shape"),
        ({"next_state": np.full((400, 9, 1), 400, dtype=np.int64)}, "states outside"),
        ({"outcome": np.full((400, 9, 1), 5, dtype=np.int64)}, "classes outside"),
    ],
)
def test_malformed_files_give_one_clear_error(table, tmp_path, override, message):
    path = _write_raw(tmp_path / "bad.npz", table, **override)
    with pytest.raises(UserError, match=message):
        load_distribution(path, table)


def test_an_outcome_that_does_not_fit_its_move_is_refused(table, tmp_path):
    ns, oc, pr, n = deterministic(table)
    s = table.start_state
    flown = next(a for a in range(9) if table.outcome[s, a] == Outcome.CLOSER)
    oc[s, flown, 0] = Outcome.FURTHER
    path = _write_raw(tmp_path / "bad.npz", table, outcome=oc)
    with pytest.raises(UserError, match=f"state {s} action {flown}: outcome 1 does not fit"):
        load_distribution(path, table)
    with pytest.raises(ValueError, match="does not fit"):
        save_distribution(tmp_path / "x.npz", table, ns, oc, pr, n, "x")


def test_a_terminal_state_that_moves_is_refused(table, tmp_path):
    ns = deterministic(table)[0]
    t = int(np.flatnonzero(table.terminal)[0])
    ns[t, 0, 0] = table.start_state
    path = _write_raw(tmp_path / "bad.npz", table, next_state=ns)
    with pytest.raises(UserError, match=f"terminal state {t} must stay put"):
        load_distribution(path, table)


def test_missing_and_unreadable_files(table, tmp_path):
    with pytest.raises(UserError, match="does not exist"):
        load_distribution(tmp_path / "none.npz", table)
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    with pytest.raises(UserError, match=r"not a readable \.npz"):
        load_distribution(junk, table)
