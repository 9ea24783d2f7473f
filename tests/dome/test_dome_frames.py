"""Frame verification and the hot folder: partial, truncated, wrong-size and duplicate files."""

import time
import types

import cv2
import numpy as np
import pytest

from dome.dng import encode_dng
from dome.frames import FrameError, inspect_frame
from dome.hotfolder import HotFolder


def dng(value=2000, shape=(48, 64)) -> bytes:
    return encode_dng(np.full(shape, value, np.uint16), black=256, white=4095)


def test_raw_frame_info(tmp_path):
    path = tmp_path / "IMG_0001.DNG"
    path.write_bytes(dng(4095))
    info = inspect_frame(path, expected_size=(64, 48))
    assert (info.kind, info.width, info.height, info.clipped) == ("raw", 64, 48, 64 * 48)
    assert info.signal == pytest.approx(1.0) and len(info.sha256) == 64


@pytest.mark.parametrize("name, data, reason", [
    ("a.dng", dng()[:-1], "truncated"),
    ("a.dng", dng()[:100], "truncated"),
    ("a.dng", b"not a dng at all", "unreadable"),
    ("a.nef", b"\x00" * 500, "unreadable"),
    ("a.txt", b"hello", "type"),
    ("a.dng", dng(shape=(32, 48)), "size"),
])
def test_bad_files_are_named_with_a_reason(tmp_path, name, data, reason):
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(FrameError) as info:
        inspect_frame(path, expected_size=(64, 48))
    assert info.value.reason == reason and str(path) in str(info.value)


def test_jpeg_tiff_png_frames(tmp_path):
    image = np.full((48, 64, 3), 128, np.uint8)
    for suffix in (".jpg", ".tif", ".png"):
        path = tmp_path / f"f{suffix}"
        cv2.imwrite(str(path), image)
        info = inspect_frame(path, expected_size=(64, 48))
        assert info.kind == "image" and info.signal == pytest.approx(128 / 255, abs=0.01)
        cut = tmp_path / f"cut{suffix}"
        cut.write_bytes(path.read_bytes()[:-20])
        with pytest.raises(FrameError, match="incomplete|past the end"):
            inspect_frame(cut)
    assert inspect_frame(tmp_path / "f.png").sha256 != inspect_frame(tmp_path / "f.tif").sha256


class FakeClock:
    """``time.monotonic`` for :mod:`dome.hotfolder`, moved on by the test, never by the machine."""

    def __init__(self):
        self.now = 1000.0

    def __call__(self):
        return self.now


@pytest.fixture
def clock(monkeypatch):
    import dome.hotfolder

    fake = FakeClock()
    monkeypatch.setattr(dome.hotfolder, "time", types.SimpleNamespace(monotonic=fake, sleep=time.sleep))
    return fake


def test_hot_folder_waits_for_a_file_to_stop_growing(tmp_path, clock):
    (tmp_path / "IMG_0001.DNG").write_bytes(b"old")
    hot = HotFolder(tmp_path, settle_s=0.15, poll_s=0.01)
    assert hot.snapshot() == 1
    data = dng()
    path = tmp_path / "IMG_0002.DNG"
    with open(path, "wb") as f:  # a copy in 2000-byte steps, 0.1 s apart on the hot folder's clock
        for i in range(0, len(data), 2000):
            f.write(data[i:i + 2000])
            f.flush()
            assert hot.poll() == [] and hot.pending() == 1  # still changing: never reported
            clock.now += 0.1
    assert hot.poll() == []  # complete, but not yet still for settle_s
    clock.now += 0.1
    files = hot.poll()
    assert [p.name for p in files] == ["IMG_0002.DNG"]
    assert files[0].read_bytes() == data  # reported only when complete
    clock.now += 1.0
    assert hot.poll() == [] and hot.pending() == 0


def test_hot_folder_ignores_hidden_and_foreign_files_and_sees_subfolders(tmp_path):
    hot = HotFolder(tmp_path, settle_s=0.0)
    hot.snapshot()
    (tmp_path / ".IMG_0003.DNG.part").write_bytes(b"x")
    (tmp_path / "notes.txt").write_bytes(b"x")
    (tmp_path / "empty.dng").write_bytes(b"")
    (tmp_path / "DCIM" / "100CANON").mkdir(parents=True)
    (tmp_path / "DCIM" / "100CANON" / "IMG_0004.CR2").write_bytes(b"raw")
    ticks = []
    files = hot.wait(timeout=60, tick=lambda: ticks.append(1), tick_every=0.01)
    assert [p.name for p in files] == ["IMG_0004.CR2"]  # at once, long before the timeout

    class Ticked(Exception):
        pass

    def tick():  # the keepalive runs while nothing new comes (the wait ends by it, not by time)
        raise Ticked

    with pytest.raises(Ticked):
        hot.wait(timeout=60, tick=tick, tick_every=0.02)


def test_a_file_that_changes_after_it_was_reported_is_reported_again(tmp_path):
    hot = HotFolder(tmp_path, settle_s=0.0)
    hot.snapshot()
    path = tmp_path / "IMG_0005.DNG"
    path.write_bytes(b"half")
    assert hot.poll() == [path]
    path.write_bytes(b"half and the rest")  # another size: changed, whatever the clock says
    assert hot.poll() == [path]


def test_hot_folder_must_exist(tmp_path):
    with pytest.raises(FileNotFoundError, match="hot folder"):
        HotFolder(tmp_path / "nope")
