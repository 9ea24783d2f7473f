"""Hostile inputs of the acquisition side: ``rtiflow capture``, its ``--resume``, ``develop``, ``dome``.

Each refusal is checked the same way (:func:`hostile_checks.assert_refused`): exit code 2, one
error line naming the file, the field or the option, and nothing written, removed or left
half-made in the session (:func:`hostile_checks.tree` before and after, no hidden temporaries).
Tolerant inputs — a journal torn by a kill, a re-run of develop over another step's files, a
simulated dome that garbles its replies — assert the right result instead.

The damaged captures are real: a copy of a simulated 12-LED session (raw DNGs, a dark frame, its
journal, developed/) whose frames are flipped, cut, replaced or lost; a DNG whose header claims
20000x20000 pixels (400 megapixels); a pty that answers every line with noise.
"""

from __future__ import annotations

import json
import os
import select
import shutil
import struct
import threading
import tty
from pathlib import Path

import numpy as np
import pytest

from dome.dng import encode_dng
from dome.session import new_session, read_journal
from hostile_checks import assert_refused, assert_unchanged, leftovers, tree

# --------------------------------------------------------------------------- builders


def dng(width: int = 96, height: int = 72, level: int = 1500) -> bytes:
    """A real DNG of ``width`` x ``height`` (the simulated camera's black and white levels)."""
    return encode_dng(np.full((height, width), level, np.uint16), black=256, white=4095)


def dng_claiming(width: int, height: int) -> bytes:
    """A real small DNG whose first directory is patched to claim ``width`` x ``height``."""
    data = bytearray(dng(64, 48))
    (ifd,) = struct.unpack_from("<I", data, 4)
    (count,) = struct.unpack_from("<H", data, ifd)
    for i in range(count):
        at = ifd + 2 + 12 * i
        tag, kind = struct.unpack_from("<HH", data, at)
        value = {256: width, 322: width, 257: height, 323: height}.get(tag)
        if value is not None:
            struct.pack_into("<H" if kind == 3 else "<I", data, at + 8, value)
    return bytes(data)


def jpeg_bytes() -> bytes:
    import cv2

    return cv2.imencode(".jpg", np.full((72, 96, 3), 120, np.uint8))[1].tobytes()


def edit_session(session: Path, change) -> None:
    path = session / "session.json"
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))  # NaN is written as NaN: what a careless editor does


def hand_made(tmp_path: Path, session: Path, frames: dict[str, bytes] | None = None) -> Path:
    """A session put together by hand: the frames of ``session`` in raw/, no journal records."""
    folder = new_session(tmp_path / "hand", leds=list(range(1, 13)), session_id="h1")
    for path in sorted((session / "raw").glob("led-*.dng")):
        (folder / "raw" / path.name).write_bytes(path.read_bytes())
    for name, data in (frames or {}).items():
        (folder / "raw" / name).write_bytes(data)
    return folder


@pytest.fixture
def nonsense_port():
    """A pty whose other end answers every line with noise (a device that is no dome)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    stop = threading.Event()

    def talk():
        while not stop.is_set():
            ready, _, _ = select.select([master], [], [], 0.05)
            if not ready:
                continue
            try:
                data = os.read(master, 4096)
                os.write(master, b"\x07?? ~~ RDY\xff\xfe 42\n" * max(1, data.count(b"\n")))
            except OSError:
                return

    thread = threading.Thread(target=talk, daemon=True)
    thread.start()
    try:
        yield os.ttyname(slave)
    finally:
        stop.set()
        thread.join(10)
        os.close(master)
        os.close(slave)


def refused_unchanged(cli, root: Path, *argv, names=(), command: str) -> str:
    """Run ``rtiflow argv``; assert a one-line refusal naming ``names`` and ``root`` untouched."""
    before = tree(root) if root.exists() else None
    result = cli(*argv)
    line = assert_refused(result, *names, command=command)
    if before is None:
        assert not root.exists(), f"{root} was made"
    else:
        assert_unchanged(before, root)
        assert leftovers(root) == []
    return line


# --------------------------------------------------------------------------- capture options


@pytest.mark.parametrize("session_id", ["../x", "..", ".", "a/b", "/abs", "x\ny", "x\x00y",
                                        ".hidden", "", "é" * 3, "a" * 101])
def test_session_id_must_be_one_plain_folder_name(cli, tmp_path, session_id):
    out = tmp_path / "captures"
    refused_unchanged(cli, out, "capture", "--simulate", "--out", out, "--session-id", session_id,
                      names=["--session-id"], command="capture")


@pytest.mark.parametrize("size", ["100000x100000", "8194x32", "4096x4096", "31x32", "0x0",
                                  "-64x48", "64x", "1e3x64"])
def test_size_is_checked_before_anything_is_made(cli, tmp_path, size):
    out = tmp_path / "captures"
    refused_unchanged(cli, out, "capture", "--simulate", "--out", out, "--size", size,
                      names=["--size"], command="capture")


@pytest.mark.parametrize("option, value", [
    ("--leds", "0"), ("--leds", "-1"), ("--leds", "100000"),
    ("--seed", "-1"), ("--seed", str(2**40)),
    ("--faults", "meteor"), ("--faults", "garbage,,fire"),
    ("--frame-timeout", "nan"), ("--frame-timeout", "inf"), ("--frame-timeout", "-1"),
    ("--level", "0"), ("--level", "256"), ("--pulse-ms", "0"), ("--pulse-ms", "100000"),
    ("--object", "two\nlines"), ("--operator", "x" * 201),
])
def test_numbers_and_names_of_a_simulated_capture(cli, tmp_path, option, value):
    out = tmp_path / "captures"
    refused_unchanged(cli, out, "capture", "--simulate", "--out", out, option, value,
                      names=[option], command="capture")


def test_out_is_a_file(cli, tmp_path):
    out = tmp_path / "captures"
    out.write_text("not a folder")
    refused_unchanged(cli, tmp_path, "capture", "--simulate", "--out", out,
                      names=["--out", str(out)], command="capture")
    refused_unchanged(cli, tmp_path, "capture", "--simulate", "--out", out / "sub",
                      names=["--out", str(out)], command="capture")


def test_hot_folder_missing_or_a_file(cli, tmp_path):
    hot = tmp_path / "hot"
    for make in (lambda: None, lambda: hot.write_text("x")):
        make()
        refused_unchanged(cli, tmp_path, "capture", "--port", "loop://", "--profile",
                          tmp_path / "p.json", "--hot-folder", hot, "--out", tmp_path / "c",
                          names=["--hot-folder", str(hot)], command="capture")


@pytest.mark.parametrize("kind", ["regular file", "folder", "nonsense URL", "empty"])
def test_port_that_is_no_serial_device(cli, tmp_path, kind):
    port = {"regular file": tmp_path / "ttyUSB0", "folder": tmp_path,
            "nonsense URL": "meteor://dome", "empty": " "}[kind]
    if kind == "regular file":
        port.write_text("not a tty")
    (tmp_path / "hot").mkdir()
    refused_unchanged(cli, tmp_path, "capture", "--port", port, "--profile", tmp_path / "p.json",
                      "--hot-folder", tmp_path / "hot", "--out", tmp_path / "c",
                      names=["--port"], command="capture")


def test_a_device_that_talks_nonsense_is_refused_before_a_session_is_made(cli, tmp_path,
                                                                           nonsense_port):
    from calib.profile import DomeProfile, add_profile_version

    profile = tmp_path / "p.json"
    add_profile_version(profile, DomeProfile(leds=[1, 2], directions=[[0, 0, 1]] * 2))
    (tmp_path / "hot").mkdir()
    line = refused_unchanged(cli, tmp_path, "capture", "--port", nonsense_port, "--profile",
                             profile, "--hot-folder", tmp_path / "hot", "--out", tmp_path / "c",
                             names=[nonsense_port], command="capture")
    assert "handshake" in line
    line = refused_unchanged(cli, tmp_path, "dome", "ping", "--port", nonsense_port,
                             names=[nonsense_port], command="dome")
    assert "handshake" in line


# --------------------------------------------------------------------------- --resume


def test_resume_on_a_folder_that_is_no_session(cli, tmp_path):
    (tmp_path / "notes").mkdir()
    refused_unchanged(cli, tmp_path, "capture", "--simulate", "--resume", tmp_path / "notes",
                      names=["session.json"], command="capture")
    (tmp_path / "file").write_text("x")
    refused_unchanged(cli, tmp_path, "capture", "--resume", tmp_path / "file",
                      names=["--resume"], command="capture")


@pytest.mark.parametrize("content", [b"{broken", b'{"format": "rtiflow-session/1", "leds": \xff}',
                                     b"[1, 2]", b""])
def test_resume_with_session_json_corrupt_or_not_utf8(cli, session, content):
    (session / "session.json").write_bytes(content)
    refused_unchanged(cli, session, "capture", "--simulate", "--resume", session,
                      names=[str(session / "session.json")], command="capture")


@pytest.mark.parametrize("field, change", [
    ("'dark' is missing", lambda d: d.pop("dark")),
    ("'leds'", lambda d: d.update(leds=["1", 2])),
    ("'runs'", lambda d: d.update(runs="many")),
    ("'settings'", lambda d: d.update(settings=[])),
    ("settings.simulate.seed", lambda d: d["settings"]["simulate"].pop("seed")),
    ("settings.simulate.config.late_s", lambda d: d["settings"]["simulate"]["config"].update(late_s=float("nan"))),
    ("settings.capture.frame_timeout_s", lambda d: d["settings"]["capture"].update(frame_timeout_s=float("inf"))),
    ("settings.capture", lambda d: d["settings"]["capture"].update(level="255")),
    ("settings.simulate", lambda d: d["settings"]["simulate"].update(size=[100000, 100000])),
    ("settings.simulate.config", lambda d: d["settings"]["simulate"]["config"].update(meteor=1)),
])
def test_resume_with_session_json_fields_missing_wrong_or_nan(cli, session, field, change):
    edit_session(session, change)
    refused_unchanged(cli, session, "capture", "--simulate", "--resume", session,
                      names=["session.json", field], command="capture")


def test_resume_after_a_kill_mid_append_repairs_the_journal(cli, session):
    journal = session / "journal.jsonl"
    data = journal.read_bytes()
    torn = b'{"t":"2026-01-01T00:00:00.000+00:00","event":"shot","le'
    journal.write_bytes(data + torn)  # the process was killed in the middle of a write
    result = cli("capture", "--simulate", "--resume", session)
    assert result.code == 0, result.err
    assert (session / "journal.jsonl.torn-1").read_bytes() == torn  # kept, never lost
    events = read_journal(session)  # every line whole again
    assert journal.read_bytes().startswith(data)
    repaired = [e for e in events if e["event"] == "journal-repaired"]
    assert len(repaired) == 1 and repaired[0]["torn_file"] == "journal.jsonl.torn-1"
    assert [e["event"] for e in events].count("run-start") == 2
    assert leftovers(session) == []
    again = cli("capture", "--simulate", "--resume", session)  # and it resumes again, cleanly
    assert again.code == 0 and not (session / "journal.jsonl.torn-2").exists()


@pytest.mark.parametrize("damage", ["garbage line", "not UTF-8", "frame outside raw/"])
def test_resume_with_a_damaged_journal(cli, session, damage):
    journal = session / "journal.jsonl"
    lines = journal.read_bytes().split(b"\n")
    if damage == "garbage line":
        lines.insert(5, b"\x1b[2J}{ not json")
        number = 6
    elif damage == "not UTF-8":
        lines[5] = lines[5].replace(b'"event"', b'"ev\xffent"')
        number = 6
    else:
        number = next(i for i, line in enumerate(lines, 1) if b'"event":"frame"' in line)
        lines[number - 1] = lines[number - 1].replace(b'"file":"raw/led-', b'"file":"../../led-')
    journal.write_bytes(b"\n".join(lines))
    for argv in (("capture", "--simulate", "--resume", session), ("develop", session)):
        refused_unchanged(cli, session, *argv, names=["journal.jsonl", f"line {number}"],
                          command=argv[0])


def test_resume_refuses_a_captured_frame_that_changed(cli, session):
    path = session / "raw" / "led-004.dng"
    data = bytearray(path.read_bytes())
    data[-200] ^= 0xFF
    path.write_bytes(bytes(data))
    line = refused_unchanged(cli, session, "capture", "--simulate", "--resume", session,
                             names=[str(path), "sha256"], command="capture")
    assert "journal" in line


def test_resume_of_a_real_dome_session_with_a_missing_hot_folder(cli, tmp_path, session):
    edit_session(session, lambda d: d["settings"].update(simulate=None, port="loop://",
                                                         hot_folder=str(tmp_path / "gone")))
    refused_unchanged(cli, session, "capture", "--resume", session,
                      names=[str(tmp_path / "gone")], command="capture")


# --------------------------------------------------------------------------- develop


def test_develop_refuses_a_raw_frame_whose_sha256_changed(cli, session):
    path = session / "raw" / "led-003.dng"
    data = bytearray(path.read_bytes())
    data[-100] ^= 0xFF  # one pixel: LibRaw would develop it without a word
    path.write_bytes(bytes(data))
    refused_unchanged(cli, session, "develop", session, names=[str(path), "sha256"],
                      command="develop")


@pytest.mark.parametrize("replacement", ["truncated", "zero bytes", "a JPEG", "another DNG"])
def test_develop_refuses_a_raw_frame_replaced(cli, session, replacement):
    path = session / "raw" / "led-007.dng"
    data = path.read_bytes()
    path.write_bytes({"truncated": data[: len(data) // 2], "zero bytes": b"",
                      "a JPEG": jpeg_bytes(), "another DNG": dng()}[replacement])
    refused_unchanged(cli, session, "develop", session, names=[str(path)], command="develop")


def test_develop_refuses_a_journaled_frame_that_is_missing(cli, session):
    path = session / "raw" / "led-005.dng"
    path.unlink()
    line = refused_unchanged(cli, session, "develop", session, names=[str(path), "missing"],
                             command="develop")
    assert "--resume" in line


def test_develop_refuses_a_frame_swapped_for_a_jpeg_or_doubled(cli, session):
    (session / "raw" / "led-006.jpg").write_bytes(jpeg_bytes())  # beside led-006.dng
    refused_unchanged(cli, session, "develop", session,
                      names=["led-006.dng", "led-006.jpg", "LED 6"], command="develop")
    (session / "raw" / "led-006.dng").unlink()  # instead of it
    refused_unchanged(cli, session, "develop", session, names=["led-006.dng", "missing"],
                      command="develop")


def test_develop_refuses_a_dark_frame_of_another_size(cli, tmp_path, session):
    (session / "raw" / "dark.dng").write_bytes(dng(64, 48, level=300))
    refused_unchanged(cli, session, "develop", session, names=["dark.dng"], command="develop")
    folder = hand_made(tmp_path, session, {"dark.dng": dng(64, 48, level=300)})  # no journal
    line = refused_unchanged(cli, folder, "develop", folder, names=["dark.dng"], command="develop")
    assert "(48, 64)" in line and "(72, 96)" in line


@pytest.mark.parametrize("name, data, words", [
    ("led-002.dng", b"", "led-002.dng"),
    ("led-002.dng", b"II*\x00" + b"\x00" * 60, "led-002.dng"),
    ("led-002.dng", "truncated", "led-002.dng"),
    ("led-002.dng", "giant", "20000x20000"),
])
def test_develop_a_hand_made_session_with_a_broken_or_giant_raw(cli, tmp_path, session, name,
                                                                data, words):
    if data == "truncated":
        whole = (session / "raw" / name).read_bytes()
        data = whole[: int(len(whole) * 0.7)]
    elif data == "giant":
        data = dng_claiming(20000, 20000)
    folder = hand_made(tmp_path, session, {name: data})
    refused_unchanged(cli, folder, "develop", folder, names=[str(folder / "raw" / name), words],
                      command="develop")


def test_develop_refuses_developed_being_a_file_or_a_link(cli, tmp_path, session):
    shutil.rmtree(session / "developed")
    (session / "developed").write_text("a file where the folder goes")
    refused_unchanged(cli, session, "develop", session, names=[str(session / "developed")],
                      command="develop")
    (session / "developed").unlink()
    (tmp_path / "elsewhere").mkdir()
    (session / "developed").symlink_to(tmp_path / "elsewhere")
    refused_unchanged(cli, session, "develop", session, names=[str(session / "developed")],
                      command="develop")


def test_develop_again_keeps_the_files_of_the_other_steps(cli, session):
    developed = session / "developed"
    others = {"lights.lp": b"12\nled-001.png 0 0 1\n", "calib.json": b'{"spheres": []}\n',
              "calib-contact.png": jpeg_bytes(), "notes/operator.txt": b"sphere moved at LED 7\n",
              "previews/annotated.jpg": jpeg_bytes()}
    for name, data in others.items():
        (developed / name).parent.mkdir(exist_ok=True)
        (developed / name).write_bytes(data)
    (developed / "led-099.png").write_bytes(b"a stale frame of an LED the session has not")
    before = tree(session)
    result = cli("develop", session)
    assert result.code == 0, result.err
    after = tree(session)
    for name, data in others.items():
        assert (developed / name).read_bytes() == data, name
    assert not (developed / "led-099.png").exists()
    frames = sorted(p.name for p in developed.glob("led-*.png"))
    assert frames == [f"led-{i:03d}.png" for i in range(1, 13)]
    changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
    assert changed == ["developed/led-099.png", "session.json"]  # the frames develop the same
    assert leftovers(session) == []


@pytest.mark.parametrize("wb", ["nan,1,1", "inf,1,1", "1,-1,1", "0,1,1", "1,1,1e9", "1,1",
                                "1,1,1,1,1", "1,,1"])
def test_develop_white_balance_must_be_finite_positive_numbers(cli, session, wb):
    refused_unchanged(cli, session, "develop", session, "--wb", wb, names=["--wb"],
                      command="develop")


@pytest.mark.parametrize("workers", ["0", "-3", "100000"])
def test_develop_workers(cli, session, workers):
    refused_unchanged(cli, session, "develop", session, "--workers", workers, names=["--workers"],
                      command="develop")


def test_develop_a_session_whose_session_json_holds_nan(cli, session):
    edit_session(session, lambda d: d.update(frames=[{"led": 1, "signal": float("nan")}]))
    refused_unchanged(cli, session, "develop", session, names=["session.json", "frames[0].signal"],
                      command="develop")


def test_develop_flat_that_is_no_session(cli, tmp_path, session):
    refused_unchanged(cli, session, "develop", session, "--flat", tmp_path / "nowhere",
                      names=["session.json", "nowhere"], command="develop")


# --------------------------------------------------------------------------- dome


@pytest.mark.parametrize("argv, option", [
    (["dome", "on", "0", "--port", "loop://"], "N"),
    (["dome", "on", "1", "--port", "loop://", "--level", "0"], "--level"),
    (["dome", "on", "1", "--port", "loop://", "--hold", "inf"], "--hold"),
    (["dome", "on", "1", "--port", "loop://", "--hold", "nan"], "--hold"),
    (["dome", "on", "1", "--port", "loop://", "--hold", "-1"], "--hold"),
    (["dome", "simulate", "--duration", "nan"], "--duration"),
    (["dome", "simulate", "--duration", "inf"], "--duration"),
    (["dome", "simulate", "--duration", "0"], "--duration"),
    (["dome", "simulate", "--seed", "-1"], "--seed"),
    (["dome", "simulate", "--leds", "0"], "--leds"),
    (["dome", "simulate", "--size", "100000x100000", "--hot-folder", "hot"], "--size"),
])
def test_dome_command_numbers(cli, tmp_path, monkeypatch, argv, option):
    monkeypatch.chdir(tmp_path)
    refused_unchanged(cli, tmp_path, *argv, names=[option], command="dome")


def test_dome_ping_on_a_regular_file(cli, tmp_path):
    port = tmp_path / "ttyACM0"
    port.write_text("")
    refused_unchanged(cli, tmp_path, "dome", "ping", "--port", port, names=["--port", str(port)],
                      command="dome")


# --------------------------------------------------------------------------- tolerated


def test_a_dome_that_garbles_and_drops_replies_still_gives_a_whole_session(cli, tmp_path):
    result = cli("capture", "--simulate", "--leds", "4", "--size", "64x48", "--seed", "2",
                 "--faults", "garbage,drop-reply,duplicate", "--out", tmp_path)
    assert result.code == 0, result.err
    folder = Path(result.out.strip())
    assert sorted(p.name for p in (folder / "raw").glob("led-*.dng")) == \
        [f"led-{i:03d}.dng" for i in range(1, 5)]
    assert leftovers(folder) == []
