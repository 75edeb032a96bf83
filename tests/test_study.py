"""`teach --participant` and `dronecoach study`: sessions made through the real teach server
(HTTP API, real recogniser on a spoken clip) gathered into one study."""

from __future__ import annotations

import csv
import json
import time

import pytest

pytest.importorskip("fastapi")
from starlette.testclient import TestClient
from teach_helpers import OUT_OF_DOMAIN, TOKEN, spoken, wav_bytes

from dronecoach.cli import main
from dronecoach.errors import UserError
from dronecoach.speech.dictionary import load_dictionary
from dronecoach.teach.listen import Listener
from dronecoach.teach.server import allowed_hosts, create_app
from dronecoach.teach.session import check_participant, open_session

BASE = "http://127.0.0.1:8765"
AUTH = {"X-Dronecoach-Token": TOKEN}


@pytest.fixture(scope="module")
def listener():
    return Listener(load_dictionary(), recognizer="pocketsphinx")


def taught(tmp_path, listener, participant, voice: bool, episodes: int = 3):
    """A session on a small map, taught through the HTTP API until `episodes` episodes end."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    arena = tmp_path / "corridor.txt"
    arena.write_text("S..\n._.\n..T\n")
    session = open_session(
        arena,
        "grid",
        tmp_path / "sessions",
        "en",
        seed=1,
        speed=1000.0,
        max_steps=30,
        participant=participant,
    )
    app = create_app(
        session,
        listener,
        load_dictionary(),
        "en",
        TOKEN,
        allowed_hosts("127.0.0.1", 8765),
        tmp_path / "rec",
    )
    session.start()
    with TestClient(app, base_url=BASE) as client:
        client.post("/api/advice", json={"command": "right", "source": "button"}, headers=AUTH)
        client.post("/api/advice", json={"command": "forward", "source": "key"}, headers=AUTH)
        if voice:
            for phrase in ("right", OUT_OF_DOMAIN):
                clip, _ = spoken(phrase)
                r = client.post(
                    "/api/speech",
                    content=wav_bytes(clip),
                    headers={**AUTH, "Content-Type": "audio/wav"},
                )
                assert r.status_code == 200, r.text
        client.post("/api/control", json={"action": "resume"}, headers=AUTH)
        t0 = time.monotonic()
        while client.get("/api/state", headers=AUTH).json()["episode"] < episodes:
            assert time.monotonic() - t0 < 60
            time.sleep(0.05)
        client.post("/api/control", json={"action": "pause"}, headers=AUTH)
        assert client.post("/api/save", headers=AUTH).status_code == 200
    session.close()
    return session.folder


def test_participant_names_the_session_and_nothing_else(tmp_path, listener):
    folder = taught(tmp_path, listener, "P01", voice=False, episodes=1)
    assert folder.name.startswith("P01-")
    meta = json.loads((folder / "session.json").read_text())
    assert meta["participant"] == "P01"
    for bad in ("", "Jane Doe", "x" * 41, "../etc", "-P"):
        with pytest.raises(UserError, match="participant"):
            check_participant(bad)


def test_study_of_two_participants(tmp_path, listener):
    a = taught(tmp_path / "a", listener, "P01", voice=True)
    b = taught(tmp_path / "b", listener, "P02", voice=False)
    out = tmp_path / "study"
    # a session folder and a teach --out folder holding sessions both work
    assert main(["study", str(a), str(b.parent), "--out", str(out)]) == 0
    people = {r["participant"]: r for r in csv.DictReader((out / "participants.csv").open())}
    assert set(people) == {"P01", "P02"}
    p1 = people["P01"]
    assert int(p1["episodes"]) >= 3 and int(p1["sessions"]) == 1
    assert int(p1["advice_button"]) == 1 and int(p1["advice_key"]) == 1
    assert int(p1["voice_accepted"]) == 1 and int(p1["voice_rejected"]) == 1
    assert int(people["P02"]["voice_accepted"]) == int(people["P02"]["advice_voice"]) == 0
    tidy = list(csv.DictReader((out / "study_episodes.csv").open()))
    assert {r["participant"] for r in tidy} == {"P01", "P02"}
    assert len(tidy) == int(p1["episodes"]) + int(people["P02"]["episodes"])
    own = list(csv.DictReader((a / "episodes.csv").open()))
    assert [float(r["return"]) for r in tidy if r["participant"] == "P01"] == [
        float(r["return"]) for r in own
    ]
    report = (out / "study.md").read_text()
    assert "participants needed" in report and "P02" in report
    assert (out / "learning_curves_corridor.png").stat().st_size > 10_000
    assert (out / "power_corridor.png").stat().st_size > 10_000


def test_study_refuses_a_folder_without_sessions(tmp_path):
    (tmp_path / "empty").mkdir()
    out = tmp_path / "out"
    assert main(["study", str(tmp_path / "empty"), "--out", str(out)]) == 2
    assert not out.exists()
