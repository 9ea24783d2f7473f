"""Development: linear and stack-consistent, dark frame, flat field, clipped counts, outputs."""

import json
import os

import cv2
import numpy as np
import pytest
import rawpy

from dome import scene
from dome.camera import SimulatedCamera, simulated_leds
from dome.develop import develop_frame, develop_frames, develop_session, flat_gain, stack_white_balance
from dome.dng import encode_dng
from dome.errors import DevelopError, DomeError, SessionError
from dome.session import new_session

LEDS = simulated_leds(8)


def make_session(tmp_path, frames: dict, *, name="s", camera=None, neutral=None):
    """A session whose raw/ holds DNGs of the simulated camera: {"led-001": {led: level}, ...}."""
    cam = camera or SimulatedCamera(tmp_path / "hot", leds=LEDS, size=(160, 120))
    folder = new_session(tmp_path, leds=list(range(1, 9)), session_id=name)
    for stem, lit in frames.items():
        mosaic = cam.render_raw(lit, shot=hash(stem) % 1000)
        (folder / "raw" / f"{stem}.dng").write_bytes(
            encode_dng(mosaic, black=cam.black, white=cam.white, neutral=neutral or cam.neutral))
    return folder


def read16(path):
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert image.dtype == np.uint16 and image.shape[2] == 3
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB).astype(np.float64)


def ratio(bright, dim, full=65535):
    mask = (dim > 0.02 * full) & (bright < 0.98 * full)
    return bright[mask].sum() / dim[mask].sum()


def test_twice_the_light_develops_to_twice_the_value(tmp_path):
    # exposure 1.2: the bright frame's maximum is above 0.75 of white, where LibRaw's default
    # adjust_maximum_thr would rescale that frame alone
    cam = SimulatedCamera(tmp_path / "hot", leds=LEDS, size=(160, 120), exposure=1.2)
    folder = make_session(tmp_path, {"led-001": {3: 254}, "led-002": {3: 127}, "dark": {}}, camera=cam)
    with rawpy.imread(str(folder / "raw" / "led-001.dng")) as raw:
        assert raw.raw_image_visible.max() > 256 + 0.75 * (4095 - 256)
    develop_session(folder, workers=2)
    ours = ratio(read16(folder / "developed" / "led-001.png"), read16(folder / "developed" / "led-002.png"))
    assert abs(ours / 2 - 1) < 0.002, ours
    readme = []  # rawpy's own linear recipe, default adjust_maximum_thr=0.75
    for stem in ("led-001", "led-002"):
        with rawpy.imread(str(folder / "raw" / f"{stem}.dng")) as raw:
            readme.append(raw.postprocess(gamma=(1, 1), no_auto_bright=True, output_bps=16).astype(float))
    theirs = ratio(*readme)
    assert theirs > 2.1, theirs  # the inconsistency the recipe exists to avoid
    print(f"\nbright/dim after develop: rtiflow recipe {ours:.5f}, rawpy README recipe {theirs:.4f}")


def test_dark_frame_subtraction_removes_the_ambient(tmp_path):
    lit_cam = SimulatedCamera(tmp_path / "h1", leds=LEDS, size=(160, 120), noise=False)
    folder = make_session(tmp_path, {"led-001": {2: 255}, "dark": {}}, camera=lit_cam)
    clean = make_session(tmp_path, {"led-001": {2: 255}}, name="clean",
                         camera=SimulatedCamera(tmp_path / "h2", leds=LEDS, size=(160, 120),
                                                noise=False, ambient=0.0))
    develop_session(folder)
    develop_session(clean)
    with_dark = read16(folder / "developed" / "led-001.png")
    no_ambient = read16(clean / "developed" / "led-001.png")
    without = develop_frame(folder / "raw" / "led-001.dng")[0].astype(float)
    ambient = (without - no_ambient).mean()
    assert ambient > 50  # 0.4 % stray light
    assert np.abs(with_dark - no_ambient).mean() < 0.2 * ambient  # what is left: 12-bit rounding
    assert json.loads((folder / "session.json").read_text())["develop"]["dark"] == "dark.dng"


def test_one_white_balance_for_the_whole_stack(tmp_path):
    folder = make_session(tmp_path, {"led-001": {1: 255}}, name="a")
    other = make_session(tmp_path, {"led-001": {1: 255}}, name="b", neutral=(0.9, 1.0, 0.4))
    (folder / "raw" / "led-002.dng").write_bytes((other / "raw" / "led-001.dng").read_bytes())
    result = develop_session(folder)
    assert result.white_balance == pytest.approx([1 / 0.55, 1.0, 1 / 0.75, 1.0], rel=1e-3)
    a, b = (read16(folder / "developed" / f"led-00{i}.png") for i in (1, 2))
    assert np.array_equal(a, b)  # same mosaic: the second file's own as-shot WB is not used
    given = develop_session(folder, wb=[1.0, 1.0, 1.0, 1.0])
    assert given.white_balance == [1.0, 1.0, 1.0, 1.0]


def test_outputs_clipping_and_previews(tmp_path):
    cam = SimulatedCamera(tmp_path / "hot", leds=LEDS, size=(160, 120), exposure=3.0)
    folder = make_session(tmp_path, {"led-001": {1: 255}, "led-017": {5: 40}}, camera=cam)
    seen = []
    result = develop_session(folder, workers=2, progress=lambda d, t: seen.append((d, t)))
    names = sorted(p.name for p in (folder / "developed").iterdir())
    assert names == ["led-001.png", "led-017.png", "previews"]
    assert sorted(p.name for p in (folder / "developed" / "previews").iterdir()) == ["led-001.jpg", "led-017.jpg"]
    preview = cv2.imread(str(folder / "developed" / "previews" / "led-001.jpg"))
    assert preview.dtype == np.uint8 and preview.shape == (120, 160, 3)
    assert result.clipped[1] > 100 and result.clipped[17] == 0
    recorded = json.loads((folder / "session.json").read_text())["develop"]
    assert {f["led"]: f["clipped"] for f in recorded["frames"]} == result.clipped
    assert recorded["recipe"]["adjust_maximum_thr"] == 0.0 and recorded["recipe"]["user_flip"] == 0
    assert seen[-1] == (2, 2)
    first = (folder / "developed" / "led-017.png").read_bytes()
    develop_session(folder, workers=1, fmt="tiff", previews=False)  # developed/ is rebuilt aside
    assert sorted(p.name for p in (folder / "developed").iterdir()) == ["led-001.tiff", "led-017.tiff", "previews"]
    assert np.array_equal(read16(folder / "developed" / "led-017.tiff"),
                          cv2.cvtColor(cv2.imdecode(np.frombuffer(first, np.uint8), -1), cv2.COLOR_BGR2RGB))
    assert not [p for p in folder.iterdir() if p.name.startswith(".developed")]


def test_flat_field_from_a_white_target(tmp_path):
    white = scene.Scene(160, 120, (), pixel_size_mm=100 / 160, background_albedo=0.9)
    cam = SimulatedCamera(tmp_path / "hw", leds=LEDS, size=(160, 120), scene=white, noise=False,
                          ambient=0.0)
    target = make_session(tmp_path, {f"led-00{i}": {i: 255} for i in (2, 7)}, name="white", camera=cam)
    plain = develop_session(target)
    uneven = read16(plain.files[7]).mean(axis=2)
    assert uneven.std() / uneven.mean() > 0.03  # near light: brighter under the LED
    develop_session(target, flat=target)
    even = read16(target / "developed" / "led-007.png").mean(axis=2)
    assert even.std() / even.mean() < 0.005
    assert abs(even[60, 80] / uneven[60, 80] - 1) < 0.01  # the centre keeps its level
    gain = flat_gain(uneven)
    assert gain.shape == (120, 160) and abs(gain[60, 80] - 1) < 0.01
    with pytest.raises(DevelopError, match="no frame for LEDs"):
        develop_session(make_session(tmp_path, {"led-003": {3: 255}}, name="x"), flat=target)


def test_jpeg_and_tiff_captures(tmp_path):
    folder = new_session(tmp_path, leds=[1, 2])
    cv2.imwrite(str(folder / "raw" / "led-001.jpg"), np.full((48, 64, 3), 128, np.uint8))
    cv2.imwrite(str(folder / "raw" / "led-002.tif"), np.full((48, 64, 3), 30000, np.uint16))
    result = develop_session(folder)
    jpeg, tiff = read16(result.files[1]), read16(result.files[2])
    assert abs(jpeg.mean() / 65535 - ((128 / 255 + 0.055) / 1.055) ** 2.4) < 0.003  # sRGB decoded
    assert abs(tiff.mean() - 30000) < 1  # 16-bit TIFF taken as linear
    assert result.white_balance == []


def test_develop_errors(tmp_path):
    with pytest.raises(SessionError, match="not a capture session"):
        develop_session(tmp_path)
    empty = new_session(tmp_path, leds=[1])
    with pytest.raises(SessionError, match="no led-NNN frames"):
        develop_session(empty)
    with pytest.raises(ValueError, match="wb must be 4"):
        develop_session(empty, wb=[1, 1, 1])
    with pytest.raises(ValueError, match="workers"):
        develop_session(empty, workers=0)
    (empty / "raw" / "led-001.dng").write_bytes(b"II*\x00 broken")
    with pytest.raises(DevelopError, match="led-001.dng"):
        develop_session(empty)
    assert not (empty / "developed").exists()
    assert not [p for p in empty.iterdir() if p.name.startswith(".developed")]


@pytest.mark.parametrize("keep", [0.6, 0.95])
def test_a_truncated_dng_is_a_develop_error_naming_the_file(tmp_path, keep):
    folder = make_session(tmp_path, {"led-001": {1: 255}, "led-002": {2: 255}})
    path = folder / "raw" / "led-002.dng"
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])  # a copy that stopped part-way
    with rawpy.imread(str(path)) as raw:  # what LibRaw itself says: no file name
        with pytest.raises(rawpy.LibRawError) as raw_error:
            raw.raw_image_visible
    assert str(path.name) not in str(raw_error.value)
    with pytest.raises(DevelopError, match=r"led-002\.dng: .*truncated or damaged") as error:
        develop_frame(path)
    assert isinstance(error.value, DomeError)
    with pytest.raises(DevelopError, match=r"led-002\.dng"):
        develop_session(folder)
    assert not (folder / "developed").exists()  # nothing half-written


def test_develop_frames_in_parts_matches_develop_session(tmp_path):
    folder = make_session(tmp_path, {f"led-{i:03d}": {i: 255} for i in range(1, 5)})
    whole = develop_session(folder, workers=1)
    wb = stack_white_balance(folder)
    assert wb == whole.white_balance
    parts = tmp_path / "parts"
    clipped = {}
    for leds in ([1, 3], [2, 4]):  # as two Dask workers would, each with the stack's wb
        clipped.update(develop_frames(folder, leds, out_dir=parts, wb=wb))
    assert clipped == whole.clipped
    for led in range(1, 5):
        name = f"led-{led:03d}.png"
        assert np.array_equal(read16(parts / name), read16(folder / "developed" / name))
        assert (parts / "previews" / f"led-{led:03d}.jpg").is_file()
    with pytest.raises(SessionError, match=r"no frame for LEDs \[7\]"):
        develop_frames(folder, [1, 7], out_dir=tmp_path / "x", wb=wb)
    assert not (tmp_path / "x").exists()  # checked before anything is written


def journaled_session(tmp_path, frames: dict, **kwargs):
    """:func:`make_session` with every frame journaled (led, file, sha256), as a capture does."""
    import hashlib

    from dome.session import Journal

    folder = make_session(tmp_path, frames, **kwargs)
    with Journal(folder) as journal:
        for path in sorted((folder / "raw").iterdir()):
            sha = hashlib.sha256(path.read_bytes()).hexdigest()
            if path.stem == "dark":
                journal.append("dark-frame", file=f"raw/{path.name}", sha256=sha)
            else:
                journal.append("frame", led=int(path.stem[4:]), file=f"raw/{path.name}", sha256=sha)
    return folder


OTHER_STEPS = {"lights.lp": b"2\nled-001.png 0 0 1\nled-002.png 0.5 0 0.866\n",
               "calib.json": b'{"spheres": [], "rejected": []}\n',
               "calib-contact.png": cv2.imencode(".png", np.zeros((8, 8, 3), np.uint8))[1].tobytes()}


def test_developing_again_keeps_the_files_of_the_other_steps(tmp_path):
    folder = journaled_session(tmp_path, {"led-001": {1: 255}, "led-002": {2: 255}})
    develop_session(folder)
    for name, data in OTHER_STEPS.items():
        (folder / "developed" / name).write_bytes(data)
    frame = (folder / "developed" / "led-001.png").read_bytes()
    develop_session(folder, workers=1)
    for name, data in OTHER_STEPS.items():
        assert (folder / "developed" / name).read_bytes() == data, name  # byte for byte
    assert (folder / "developed" / "led-001.png").read_bytes() == frame  # the same development
    assert sorted(p.name for p in folder.iterdir()) == ["developed", "journal.jsonl", "raw",
                                                        "session.json"]


def test_developing_again_without_an_atomic_exchange_keeps_them_too(tmp_path, monkeypatch):
    import dome.developed

    monkeypatch.setattr(dome.developed, "_exchange", lambda a, b: False)  # two renames instead
    folder = journaled_session(tmp_path, {"led-001": {1: 255}})
    develop_session(folder)
    (folder / "developed" / "lights.lp").write_bytes(OTHER_STEPS["lights.lp"])
    develop_session(folder, fmt="tiff")
    assert sorted(p.name for p in (folder / "developed").iterdir()) == \
        ["led-001.tiff", "lights.lp", "previews"]
    assert not [p for p in folder.iterdir() if p.name.startswith(".")]


def test_a_develop_that_fails_midway_leaves_the_old_folder_whole(tmp_path, monkeypatch):
    import dome.develop

    folder = journaled_session(tmp_path, {f"led-00{i}": {i: 255} for i in (1, 2, 3)})
    develop_session(folder)
    (folder / "developed" / "calib.json").write_bytes(OTHER_STEPS["calib.json"])
    before = {p.relative_to(folder).as_posix(): p.read_bytes()
              for p in (folder / "developed").rglob("*") if p.is_file()}
    real = dome.develop._write
    calls = []

    def dies_on_the_third_file(path, rgb):  # a crash (power cut, kill) part-way through
        calls.append(path)
        if len(calls) == 3:
            raise KeyboardInterrupt
        real(path, rgb)

    monkeypatch.setattr(dome.develop, "_write", dies_on_the_third_file)
    with pytest.raises(KeyboardInterrupt):
        develop_session(folder, workers=1, fmt="tiff")
    after = {p.relative_to(folder).as_posix(): p.read_bytes()
             for p in (folder / "developed").rglob("*") if p.is_file()}
    assert after == before
    assert not [p for p in folder.iterdir() if p.name.startswith(".")]


def test_the_hidden_folder_of_a_killed_develop_is_removed_by_the_next(tmp_path):
    import subprocess
    import sys

    folder = journaled_session(tmp_path, {"led-001": {1: 255}})
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = folder / f".developed.{dead.pid}-0123abcd.tmp"
    stale.mkdir()
    (stale / "led-001.png").write_bytes(b"half")
    alive = folder / f".developed.{os.getpid()}-0123abcd.tmp"  # a develop still running
    alive.mkdir()
    develop_session(folder)
    assert not stale.exists() and alive.exists()


def test_a_frame_changed_after_the_capture_is_refused(tmp_path):
    folder = journaled_session(tmp_path, {"led-001": {1: 255}, "led-002": {2: 255}, "dark": {}})
    develop_session(folder)
    old = {p.name: p.read_bytes() for p in (folder / "developed").glob("*.png")}
    for name in ("led-002.dng", "dark.dng"):
        path = folder / "raw" / name
        good = path.read_bytes()
        path.write_bytes(good[:-64] + bytes(64))  # the last rows zeroed: LibRaw reads it fine
        with pytest.raises(DevelopError, match=rf"{name}: its sha256 no longer matches the journal"):
            develop_session(folder)
        path.write_bytes(good)
    (folder / "raw" / "led-002.dng").unlink()
    with pytest.raises(DevelopError, match=r"led-002\.dng: missing, but the journal records it"):
        develop_session(folder)
    assert {p.name: p.read_bytes() for p in (folder / "developed").glob("*.png")} == old


def test_a_raw_header_claiming_a_giant_image_is_refused_before_it_is_read(tmp_path, monkeypatch):
    import struct

    from dome.frames import FrameError, inspect_frame
    from formats.images import MAX_PIXELS_ENV

    data = bytearray(encode_dng(np.full((48, 64), 1000, np.uint16), black=256, white=4095))
    (ifd,) = struct.unpack_from("<I", data, 4)
    for i in range(struct.unpack_from("<H", data, ifd)[0]):
        at = ifd + 2 + 12 * i
        tag, kind = struct.unpack_from("<HH", data, at)
        if tag in (256, 257, 322, 323):
            struct.pack_into("<H" if kind == 3 else "<I", data, at + 8, 20000)
    path = tmp_path / "led-001.dng"
    path.write_bytes(bytes(data))
    with pytest.raises(DevelopError, match=r"led-001\.dng: RAW header claims 20000x20000 pixels"):
        develop_frame(path)
    with pytest.raises(FrameError, match="20000x20000") as error:
        inspect_frame(path)
    assert error.value.reason == "size"
    monkeypatch.setenv(MAX_PIXELS_ENV, "1000")  # the limit is formats.images.max_pixels()
    small = tmp_path / "led-002.dng"
    small.write_bytes(encode_dng(np.full((48, 64), 1000, np.uint16), black=256, white=4095))
    with pytest.raises(DevelopError, match="64x48 pixels"):
        develop_frame(small)


@pytest.mark.parametrize("wb", [[float("nan"), 1, 1, 1], [float("inf"), 1, 1, 1], [1, 1, 1e9, 1],
                                [1, 0, 1, 1], ["x", 1, 1, 1]])
def test_white_balance_must_be_finite_and_positive(tmp_path, wb):
    folder = make_session(tmp_path, {"led-001": {1: 255}})
    with pytest.raises(ValueError, match="wb must be 4 positive multipliers"):
        develop_session(folder, wb=wb)
    assert not (folder / "developed").exists()


def test_developed_that_is_a_file_or_two_frames_of_one_led_are_refused(tmp_path):
    folder = make_session(tmp_path, {"led-001": {1: 255}})
    (folder / "developed").write_text("not a folder")
    with pytest.raises(DevelopError, match="developed is a file, not a folder"):
        develop_session(folder)
    assert (folder / "developed").read_text() == "not a folder"
    (folder / "developed").unlink()
    cv2.imwrite(str(folder / "raw" / "led-001.png"), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(DevelopError, match="two frames for LED 1, led-001.dng and led-001.png"):
        develop_session(folder)
    assert not (folder / "developed").exists()
