"""calib.outputs: the .lp, calib.json, contact sheet and .dome of a calibration, written together."""

import json

import numpy as np
import pytest

from calib.calibrate import calibrate
from calib.dome import read_dome, spherical_positions
from calib.outputs import dome_file, lp_names, write_calibration
from calib.report import calibration_document, contact_sheet_png
from formats.lp import format_lp, read_lp


def _calibration(synthetic):
    """A two-sphere calibration of 12 frames, one of them black (rejected), with mm positions."""
    scene, lights, frames = synthetic()
    frames = list(frames)
    frames[3] = np.zeros_like(frames[3])
    return calibrate(frames, pixel_size_mm=scene.pixel_size_mm), scene


def _without_time(document: dict) -> dict:
    return {k: v for k, v in document.items() if k != "created"}


def test_files_are_those_the_steps_wrote_before(synthetic, tmp_path):
    cal, _ = _calibration(synthetic)
    names = [f"developed/led-{i + 1:03d}.png" for i in range(len(cal.names))]
    written = write_calibration(tmp_path / "lights.lp", cal, names, source="developed")

    assert [p.name for p in written.paths] == ["lights.lp", "calib.json", "calib-contact.png"]
    keep = cal.valid
    assert not keep[3] and keep.sum() == len(names) - 1
    expected_lp = format_lp([n for n, k in zip(names, keep) if k], cal.directions[keep]).encode("utf-8")
    assert (tmp_path / "lights.lp").read_bytes() == expected_lp
    text = (tmp_path / "calib.json").read_text(encoding="utf-8")
    assert text.endswith("}\n") and text.startswith('{\n  "format": "rtiflow-calib"')
    expected = calibration_document(cal, source="developed", lp_name="lights.lp")
    assert _without_time(json.loads(text)) == _without_time(expected)
    assert json.dumps(json.loads(text), indent=2) + "\n" == text  # indent 2, as before
    assert (tmp_path / "calib-contact.png").read_bytes() == contact_sheet_png(cal)
    assert written.document["summary"]["valid"] == len(names) - 1
    assert list(read_lp(tmp_path / "lights.lp").names) == [n for n, k in zip(names, keep) if k]


def test_camera_source_and_dome_file(synthetic, tmp_path):
    cal, scene = _calibration(synthetic)
    dome = dome_file(cal, dome_diameter_mm=500.0, image_width_mm=60.0, label="lights", notes="n")
    lp = tmp_path / "out" / "lights.lp"  # the folder is made
    write_calibration(lp, cal, [f"f{i}.png" for i in range(len(cal.names))], source="shots",
                      camera_source="command line", dome=(tmp_path / "domes" / "lab.dome", dome))
    document = json.loads((tmp_path / "out" / "calib.json").read_text())
    assert document["camera"]["source"] == "command line" and document["source"] == "shots"
    back = read_dome(tmp_path / "domes" / "lab.dome")
    keep = cal.valid
    assert len(back) == keep.sum() and back.dome_diameter_mm == 500.0 and back.image_width_mm == 60.0
    assert back.directions == pytest.approx(cal.directions[keep])
    assert back.positions_sphere == pytest.approx(spherical_positions(cal.directions[keep], 500.0))
    positions = cal.positions_mm[keep]
    if np.isfinite(positions).all():  # triangulated positions only when every kept frame has one
        assert back.positions_3d == pytest.approx(positions)
    else:
        assert back.positions_3d is None


def test_a_file_that_cannot_be_written_replaces_nothing(synthetic, tmp_path):
    cal, _ = _calibration(synthetic)
    names = [f"f{i}.png" for i in range(len(cal.names))]
    (tmp_path / "lights.lp").write_text("old lights\n")
    (tmp_path / "afile").write_text("")  # the .dome's folder is a file: it cannot be written
    with pytest.raises(OSError):
        write_calibration(tmp_path / "lights.lp", cal, names, dome=(tmp_path / "afile" / "lab.dome", dome_file(cal)))
    assert (tmp_path / "lights.lp").read_text() == "old lights\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "lights.lp"]  # no temporary file either


def test_names_must_match_the_frames(synthetic, tmp_path):
    cal, _ = _calibration(synthetic)
    with pytest.raises(ValueError, match="one name per frame"):
        write_calibration(tmp_path / "lights.lp", cal, ["a.png"])
    assert list(tmp_path.iterdir()) == []


def test_lp_names_are_relative_below_the_lp_folder(tmp_path):
    (tmp_path / "shots").mkdir()
    outside = tmp_path.parent / "elsewhere.png"
    names = lp_names([tmp_path / "shots" / "a.png", outside], tmp_path / "lights.lp")
    assert names == ["shots/a.png", outside.resolve().as_posix()]


def test_dome_positions_only_when_every_kept_frame_has_one():
    from types import SimpleNamespace

    directions = np.array([[0.0, 0.0, 1.0], [np.nan] * 3, [0.6, 0.0, 0.8]])
    positions = np.array([[0.0, 0.0, 250.0], [np.nan] * 3, [150.0, 0.0, 200.0]])
    cal = SimpleNamespace(valid=np.array([True, False, True]), directions=directions, positions_mm=positions)
    dome = dome_file(cal, label="x")
    assert dome.positions_3d.tolist() == [[0.0, 0.0, 250.0], [150.0, 0.0, 200.0]]
    assert dome.positions_sphere is None and dome.dome_diameter_mm == 0.0 and dome.label == "x"
    positions[2, 0] = np.nan
    assert dome_file(cal).positions_3d is None
