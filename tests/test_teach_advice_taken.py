"""`teach --advice actions|evaluations`: a session that takes one kind of advice, as the
paper's policy shaping and reward shaping conditions give a trainer. The other kind is refused
with a reason, speech is judged as the kind taken, and the study keeps the two apart."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("fastapi")
from starlette.testclient import TestClient
from teach_helpers import AUTH, TOKEN, spoken, wav_bytes

from dronecoach.errors import UserError
from dronecoach.speech.dictionary import COMMANDS, kind_of, load_dictionary
from dronecoach.teach.listen import Listener
from dronecoach.teach.report import write_report
from dronecoach.teach.server import allowed_hosts, create_app
from dronecoach.teach.session import ADVICE_TAKEN, ADVICE_TAKEN_AS, open_session
from dronecoach.teach.study import participant_curves, participant_table, read_session


@pytest.fixture(scope="module")
def listener():  # issue 10's pipeline: hears the synthesised test clips in well under a second
    return Listener(load_dictionary(), recognizer="pocketsphinx")


def test_a_session_that_takes_actions_refuses_evaluations(tmp_path):
    s = open_session("open", "grid", tmp_path, "en", advice="actions")
    try:
        no = s.advise("perfect", "button")
        assert no.status == "rejected" and "takes actions only" in no.reason
        assert "--advice actions" in no.reason
        yes = s.advise("turn_left", "key")
        assert yes.status == "queued"
        snap = s.snapshot()
        assert snap["advice_taken"] == "actions"
        assert snap["waiting"]["actions"] == ["turn_left"]
        assert snap["advice_counts"]["rejected"] == 1
    finally:
        s.close()
    meta = json.loads((s.folder / "session.json").read_text())
    assert meta["advice_taken"] == "actions"
    log = [json.loads(line) for line in (s.folder / "advice.jsonl").read_text().splitlines()]
    assert any(e["command"] == "perfect" and e["status"] == "rejected" for e in log)


def test_the_report_names_the_paper_condition_the_session_was(tmp_path):
    assert set(ADVICE_TAKEN_AS) == set(ADVICE_TAKEN)
    s = open_session("open", "grid", tmp_path, "en", advice="evaluations")
    s.close()
    text = write_report(s).read_text()
    assert "Advice taken: evaluations only (the paper's reward shaping condition)." in text


@pytest.fixture(scope="module")
def one_kind_sessions(tmp_path_factory):
    out = tmp_path_factory.mktemp("kinds")
    sessions = {a: open_session("open", "grid", out, "en", advice=a) for a in ADVICE_TAKEN}
    yield sessions
    for s in sessions.values():
        s.close()


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(sorted(ADVICE_TAKEN)), st.sampled_from(COMMANDS), st.sampled_from(
    ["button", "key", "voice", "api"]))  # fmt: skip
def test_advice_is_refused_exactly_when_its_kind_is_not_taken(one_kind_sessions, advice, c, src):
    s = one_kind_sessions[advice]
    event = s.advise(c, src)
    taken = ADVICE_TAKEN[advice]
    refused = event.status == "rejected" and "takes" in (event.reason or "")
    assert refused == (taken is not None and kind_of(c) != taken)
    s.advisor.actions.clear()  # room for the next example (at most 4 actions wait)


def test_a_bad_setting_is_refused_before_any_folder(tmp_path):
    with pytest.raises(UserError, match="both, actions, evaluations"):
        open_session("open", "grid", tmp_path / "sessions", "en", advice="policy")
    assert not (tmp_path / "sessions").exists()


def test_the_command_line_offers_what_a_session_takes(capsys):
    from dronecoach.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["teach"]).advice == "both"
    for advice in ADVICE_TAKEN:
        assert parser.parse_args(["teach", "--advice", advice]).advice == advice
    with pytest.raises(SystemExit):
        parser.parse_args(["teach", "--advice", "policy"])
    assert "invalid choice: 'policy'" in capsys.readouterr().err


def test_speech_and_browser_text_are_judged_as_the_kind_taken(tmp_path, listener):
    session = open_session("open", "grid", tmp_path / "sessions", "en", advice="evaluations")
    session.start()
    asgi = create_app(session, listener, load_dictionary(), "en", TOKEN,
                      allowed_hosts("127.0.0.1", 8765), tmp_path / "rec")  # fmt: skip
    try:
        with TestClient(asgi, base_url="http://127.0.0.1:8765") as client:
            clip, _ = spoken("turn right", tail_seconds=0.3)
            r = client.post("/api/speech", content=wav_bytes(clip),
                            headers={**AUTH, "Content-Type": "audio/wav"})  # fmt: skip
            assert r.status_code == 200, r.text
            heard = r.json()["command"]
            assert heard != "turn_right" and (heard is None or kind_of(heard) == "evaluation")
            r = client.post("/api/hypothesis", json={"text": "turn right", "lang": "en"},
                            headers=AUTH)  # fmt: skip
            heard = r.json()["command"]
            assert heard != "turn_right" and (heard is None or kind_of(heard) == "evaluation")
            r = client.post("/api/hypothesis", json={"text": "perfect", "lang": "en"},
                            headers=AUTH)  # fmt: skip
            assert r.json()["command"] == "perfect"
    finally:
        session.close()
    # the same words on a session that takes both are the action
    assert listener.hear(wav_bytes(clip), "en")["command"] == "turn_right"
    assert listener.hear_text("turn right", "en")["command"] == "turn_right"


def test_the_study_keeps_what_each_session_took_apart(tmp_path):
    def folder(name, **meta):
        f = tmp_path / name
        f.mkdir()
        (f / "session.json").write_text(json.dumps({"participant": "P01", "scenario": "open",
                                                    "backend": "grid", **meta}))  # fmt: skip
        (f / "episodes.csv").write_text("return,received_return,steps,reached\n10,12,30,1\n")
        return read_session(f)

    old = folder("a")  # a session from before teach --advice
    rows = participant_table([old, folder("b", advice_taken="actions"), folder("c")])
    assert old.advice_taken == "both"
    by = {r["advice_taken"]: r for r in rows}
    assert set(by) == {"both", "actions"}
    assert by["both"]["sessions"] == 2 and by["actions"]["sessions"] == 1
    sessions = [old, read_session(tmp_path / "b"), read_session(tmp_path / "c")]
    assert participant_curves(sessions, "open") == {"P01": [10.0, 10.0], "P01 (actions)": [10.0]}
