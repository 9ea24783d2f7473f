"""Session folders: atomic session.json, fsync'd journal, progress from journal + raw/."""

import json

import pytest

from dome.errors import SessionError
from dome.session import (Journal, frame_name, load_session, new_session, read_journal,
                          session_progress, update_session, write_json_atomic)


def test_new_session_layout_and_unique_names(tmp_path):
    a = new_session(tmp_path, leds=[3, 1, 2], session_id="obj")
    b = new_session(tmp_path, leds=[1])
    c = new_session(tmp_path, leds=[1])
    assert a.name == "obj" and b.name != c.name and c.name.startswith(b.name)
    assert sorted(p.name for p in a.iterdir()) == ["journal.jsonl", "raw", "session.json"]
    data = load_session(a)
    assert data["leds"] == [3, 1, 2] and data["state"] == "new" and data["format"] == "rtiflow-session/1"
    with pytest.raises(SessionError, match="already exists"):
        new_session(tmp_path, leds=[1], session_id="obj")


@pytest.mark.parametrize("leds, message", [([], "non-empty"), ([0], "positive"), ([1, 1], "repeat"),
                                           ([True], "positive")])
def test_bad_led_lists(tmp_path, leds, message):
    with pytest.raises(ValueError, match=message):
        new_session(tmp_path, leds=leds)
    assert list(tmp_path.iterdir()) == []  # nothing half-made


def test_bad_session_files(tmp_path):
    with pytest.raises(SessionError, match="not a capture session"):
        load_session(tmp_path)
    (tmp_path / "session.json").write_text("{broken")
    with pytest.raises(SessionError, match="not valid JSON"):
        load_session(tmp_path)
    write_json_atomic(tmp_path / "session.json", {"format": "other"})
    with pytest.raises(SessionError, match="format"):
        load_session(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["session.json"]  # no temporary left


def test_update_is_atomic_and_keeps_other_keys(tmp_path):
    s = new_session(tmp_path, leds=[1, 2])
    update_session(s, state="capturing", extra={"a": 1})
    data = json.loads((s / "session.json").read_text())
    assert data["state"] == "capturing" and data["leds"] == [1, 2] and data["extra"] == {"a": 1}


def test_journal_appends_and_survives_a_torn_line(tmp_path):
    s = new_session(tmp_path, leds=[1])
    with Journal(s) as j:
        j.append("one", n=1)
    with Journal(s) as j:
        j.append("two")
    with open(s / "journal.jsonl", "a") as f:
        f.write('{"event": "thr')  # the process died mid-write
    assert [e["event"] for e in read_journal(s)] == ["one", "two"]
    (s / "journal.jsonl").write_text('{"event": "a"}\nnot json\n{"event": "b"}\n')
    with pytest.raises(SessionError, match="line 2"):
        read_journal(s)


def test_progress_trusts_only_frames_whose_bytes_match(tmp_path):
    import hashlib

    s = new_session(tmp_path, leds=[1, 2, 3, 4, 5], dark=True)
    good = b"frame one"
    (s / "raw" / frame_name(1)).write_bytes(good)
    (s / "raw" / frame_name(2)).write_bytes(b"changed on disk")
    (s / "raw" / frame_name(4)).write_bytes(b"renamed, then the crash")
    with Journal(s) as j:
        j.append("frame", led=1, file="raw/led-001.dng", sha256=hashlib.sha256(good).hexdigest())
        j.append("frame", led=2, file="raw/led-002.dng", sha256="0" * 64)
        j.append("frame", led=3, file="raw/led-003.dng", sha256="1" * 64)  # file lost
        j.append("dead-led", led=5)
    p = session_progress(s)
    assert sorted(p.done) == [1] and sorted(p.unjournaled) == [2, 4]
    assert p.missing == [3] and p.dead == [5] and p.dark_needed and not p.dark_done
    assert not p.complete
    assert session_progress(s, retry_dead=True).missing == [3, 5]
