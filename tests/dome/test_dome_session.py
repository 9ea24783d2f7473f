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
    assert sorted(p.done) == [1] and sorted(p.unjournaled) == [4]
    assert p.changed == {"LED 2": s / "raw" / "led-002.dng"}  # journaled, then changed on disk
    assert p.missing == [2, 3] and p.dead == [5] and p.dark_needed and not p.dark_done
    assert not p.complete
    with pytest.raises(SessionError, match=r"led-002\.dng: its sha256 no longer matches the journal"):
        p.check_unchanged()
    assert session_progress(s, retry_dead=True).missing == [2, 3, 5]


@pytest.mark.parametrize("session_id", ["../x", "..", ".", "a/b", "x\ny", ".hidden", "", "a" * 101,
                                        None, 7])
def test_a_session_id_is_one_plain_folder_name(tmp_path, session_id):
    from dome.session import check_session_id

    with pytest.raises(ValueError, match="one plain folder name"):
        check_session_id(session_id)
    if isinstance(session_id, str):
        with pytest.raises(ValueError, match="one plain folder name"):
            new_session(tmp_path / "c", leds=[1], session_id=session_id)
    assert not (tmp_path / "c").exists()
    assert check_session_id("a" * 100) == "a" * 100


def test_captures_under_a_file_is_refused_before_anything_is_made(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(SessionError, match="is not a folder"):
        new_session(tmp_path / "file" / "captures", leds=[1])
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


@pytest.mark.parametrize("change, message", [
    (lambda d: d.pop("dark"), "'dark' is missing"),
    (lambda d: d.update(dark="yes"), "'dark' must be true or false"),
    (lambda d: d.update(leds=[1, 1]), "repeats"),
    (lambda d: d.update(leds=[1, 10000]), "1..9999"),
    (lambda d: d.update(runs=-1), "'runs' must be >= 0"),
    (lambda d: d.update(runs=True), "'runs' must be an integer"),
    (lambda d: d["settings"].update(capture={"level": 0}), "settings.capture: level must be in"),
    (lambda d: d["settings"].update(capture={"drain_s": 1e300}), "settings.capture: drain_s"),
    (lambda d: d["settings"].update(port=5), "'settings.port' must be a string"),
    (lambda d: d["settings"].update(simulate=True), "'settings.simulate' must be an object"),
])
def test_session_json_fields_are_checked(tmp_path, change, message):
    folder = new_session(tmp_path, leds=[1, 2])
    data = json.loads((folder / "session.json").read_text())
    change(data)
    (folder / "session.json").write_text(json.dumps(data))
    with pytest.raises(SessionError, match=message):
        load_session(folder)


def test_a_nan_anywhere_in_session_json_is_named():
    from dome.session import check_session_data

    data = {"format": "rtiflow-session/1", "leds": [1], "dark": False,
            "settings": {"simulate": {"config": {"camera_delay_s": [0.1, float("inf")]}}}}
    with pytest.raises(SessionError, match=r"settings\.simulate\.config\.camera_delay_s\[1\] is inf"):
        check_session_data(data, "s/session.json")


def test_capture_settings_refuse_nan_infinity_and_wrong_types():
    from dome.settings import CaptureSettings

    for field, value in [("frame_timeout_s", float("nan")), ("frame_timeout_s", float("inf")),
                         ("drain_s", float("nan")), ("keepalive_s", 1e9),
                         ("min_signal", float("nan")), ("level", 2.5), ("level", "255"),
                         ("max_shots", 0), ("watchdog_ms", 50), ("expected_size", (0, 10))]:
        with pytest.raises(ValueError, match=field):
            CaptureSettings(**{field: value})
    with pytest.raises(ValueError, match="expected_size"):
        CaptureSettings.from_json({"expected_size": 5})


def test_a_journal_with_a_damaged_middle_line_is_refused_and_left_alone(tmp_path):
    s = new_session(tmp_path, leds=[1])
    data = b'{"event":"a"}\n\xff\xfe{"event":"b"}\n{"event":"c"}\n'
    (s / "journal.jsonl").write_bytes(data)
    with pytest.raises(SessionError, match="line 2 is not UTF-8"):
        read_journal(s)
    (s / "journal.jsonl").write_bytes(b'{"event":"a"}\n[1, 2]\n{"event":"c"}\n')
    with pytest.raises(SessionError, match="line 2 is not a JSON object"):
        read_journal(s)
    (s / "journal.jsonl").write_bytes(
        b'{"event":"frame","led":1,"file":"raw/../../etc/x.dng","sha256":"' + b"0" * 64 + b'"}\n')
    with pytest.raises(SessionError, match=r"line 1: 'file' must be raw/led-001"):
        session_progress(s)


def test_the_torn_bytes_of_a_crash_are_kept_once(tmp_path):
    from dome.session import repair_journal

    s = new_session(tmp_path, leds=[1])
    (s / "journal.jsonl").write_bytes(b'{"event":"a"}\n{"event":"b"}\n{"ev')
    (s / "journal.jsonl.torn-1").write_bytes(b'{"ev')  # saved by a run killed before the cut
    assert repair_journal(s).name == "journal.jsonl.torn-1"
    assert (s / "journal.jsonl").read_bytes() == b'{"event":"a"}\n{"event":"b"}\n'
    (s / "journal.jsonl").write_bytes(b'{"event":"a"}\n{"event":"b"}\n{"other')
    assert repair_journal(s).name == "journal.jsonl.torn-2"
    assert (s / "journal.jsonl.torn-2").read_bytes() == b'{"other'
    assert repair_journal(s) is None  # nothing torn now
    (s / "journal.jsonl").write_bytes(b'{"event":"a"}\nnot json at the end\n')  # what the reader skips
    assert repair_journal(s).read_bytes() == b"not json at the end\n"
    assert [e["event"] for e in read_journal(s)] == ["a"]
    assert not [p for p in s.iterdir() if p.name.startswith(".")]
