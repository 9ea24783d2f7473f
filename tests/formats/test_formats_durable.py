"""Durable writes: complete or untouched, never a temporary left, captured data never replaced."""

import os

import pytest

from formats.durable import staged_folder, write_bytes, write_files, write_json, write_new


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_write_bytes_replaces_atomically_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "lights.lp"
    target.write_text("old")
    write_bytes(target, b"new")
    assert target.read_bytes() == b"new"
    assert _names(tmp_path) == ["lights.lp"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "calib.json"
    target.write_text('{"old": true}')
    with pytest.raises(ValueError, match="not JSON compliant"):
        write_json(target, {"psnr": float("nan")})
    assert target.read_text() == '{"old": true}'
    assert _names(tmp_path) == ["calib.json"]


def test_write_files_replaces_none_when_one_cannot_be_staged(tmp_path):
    first, second = tmp_path / "lights.lp", tmp_path / "missing-folder" / "calib.json"
    first.write_text("old")
    with pytest.raises(FileNotFoundError):
        write_files([(first, b"new"), (second, b"{}")])
    assert first.read_text() == "old"
    assert _names(tmp_path) == ["lights.lp"]


def test_write_new_never_replaces_a_captured_frame(tmp_path):
    frame = tmp_path / "led-001.dng"
    write_new(frame, b"frame one")
    with pytest.raises(FileExistsError, match="never overwritten"):
        write_new(frame, b"frame two")
    assert frame.read_bytes() == b"frame one"
    assert _names(tmp_path) == ["led-001.dng"]


def test_staged_folder_swaps_in_a_whole_folder_or_nothing(tmp_path):
    target = tmp_path / "bundle"
    with staged_folder(target) as work:
        (work / "info.json").write_text("{}")
        assert not target.exists()  # nothing visible before the block ends
    assert _names(target) == ["info.json"]
    with pytest.raises(RuntimeError), staged_folder(target, overwrite=True) as work:
        (work / "plane_0.jpg").write_bytes(b"half")
        raise RuntimeError("encoder died")
    assert _names(target) == ["info.json"] and _names(tmp_path) == ["bundle"]
    with pytest.raises(FileExistsError):
        with staged_folder(target):
            pass
    with staged_folder(target, overwrite=True) as work:
        (work / "plane_0.jpg").write_bytes(b"whole")
    assert _names(target) == ["plane_0.jpg"] and _names(tmp_path) == ["bundle"]


def test_files_keep_the_usual_permissions(tmp_path):
    path = write_bytes(tmp_path / "site.css", b"body{}")
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
