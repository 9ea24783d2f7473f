""".dome and dome-profile files: round trips, malformed files, versions never overwritten."""

import json

import numpy as np
import pytest

from calib.dome import DomeFile, parse_dome, read_dome, spherical_positions, write_dome
from calib.errors import CalibrationFileError
from calib.profile import DomeProfile, add_profile_version, profile_versions, read_profile

DIRECTIONS = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [-0.3, 0.4, np.sqrt(0.75)]])


# ----------------------------------------------------------------------------- .dome


def test_dome_round_trip_with_every_array(tmp_path):
    dome = DomeFile(
        directions=DIRECTIONS,
        positions_sphere=spherical_positions(DIRECTIONS, 500.0, 10.0),
        positions_3d=DIRECTIONS * 240.0,
        led_adjust=np.array([[1.0, 0.9, 1.1]] * 3),
        label="lab", notes="n", image_width_mm=120.0, dome_diameter_mm=500.0, vertical_offset_mm=10.0,
        light_configuration="lights3d",
    )
    write_dome(tmp_path / "a.dome", dome)
    document = json.loads((tmp_path / "a.dome").read_text())
    assert document["lightConfiguration"] == "lights3d" and document["directions"][1] == {"x": 0.6, "y": 0.0, "z": 0.8}
    assert set(document["ledAdjust"][0]) == {"r", "g", "b"}
    back = read_dome(tmp_path / "a.dome")
    assert back.positions_sphere[0] == pytest.approx([0.0, 0.0, 260.0])
    assert back.positions_3d == pytest.approx(dome.positions_3d) and back.led_adjust == pytest.approx(dome.led_adjust)
    assert (back.image_width_mm, back.dome_diameter_mm, back.vertical_offset_mm, back.label) == (120.0, 500.0, 10.0, "lab")


def test_dome_reads_relight_files_without_optional_keys():
    dome = parse_dome('{"directions": [{"x": 0, "y": 0, "z": 1}], "somethingNew": 3}')
    assert len(dome) == 1 and dome.positions_3d is None and dome.extra == {"somethingNew": 3}


@pytest.mark.parametrize(
    "text,message",
    [
        ("not json", "not valid JSON"),
        ("[1, 2]", "JSON object"),
        ('{"lightConfiguration": "laser"}', "lightConfiguration"),
        ('{"directions": {"x": 1}}', "must be a list"),
        ('{"directions": [{"x": 0, "y": 0, "z": "1"}]}', r"directions\[0\]"),
        ('{"directions": [{"x": 0, "y": 0, "z": 0}]}', "zero vector"),
        ('{"imageWidth": "wide"}', "imageWidth"),
        ('{"directions": [{"x": 0, "y": 0, "z": 1}], "ledAdjust": []}', None),
        ('{"directions": [{"x": 0, "y": 0, "z": 1}], "positions3d": [{"x": 0, "y": 0, "z": 1}, {"x": 1, "y": 0, "z": 1}]}', "one length"),
    ],
)
def test_dome_malformed_files(text, message):
    if message is None:
        assert len(parse_dome(text)) == 1  # an empty optional list is fine
        return
    with pytest.raises(CalibrationFileError, match=message):
        parse_dome(text, source="x.dome")


# ----------------------------------------------------------------------------- dome profiles


def _profile(**options):
    return DomeProfile(leds=[3, 7, 9], directions=DIRECTIONS, **options)


def test_profile_versions_are_added_never_overwritten(tmp_path):
    path = tmp_path / "dome.json"
    first = add_profile_version(path, _profile(dome_diameter_mm=500.0, source="cal-1"), label="dome A")
    before = json.loads(path.read_text())["versions"][0]
    second = add_profile_version(path, _profile(gains=[1.0, 0.8, 1.2], positions_mm=DIRECTIONS * 250, source="cal-2"))
    assert (first.version, second.version) == (1, 2) and profile_versions(path) == [1, 2]
    document = json.loads(path.read_text())
    assert document["versions"][0] == before and document["dome"] == "dome A"
    latest = read_profile(path)
    assert latest.version == 2 and latest.source == "cal-2" and latest.created
    assert latest.gains.tolist() == [1.0, 0.8, 1.2] and latest.positions_mm[1] == pytest.approx([150.0, 0.0, 200.0])
    old = read_profile(path, version=1)
    assert old.positions_mm is None and old.dome_diameter_mm == 500.0 and old.gains.tolist() == [1.0] * 3
    assert old.direction(7) == pytest.approx([0.6, 0.0, 0.8])
    with pytest.raises(KeyError, match="LED 4"):
        old.direction(4)
    with pytest.raises(CalibrationFileError, match="no version 5"):
        read_profile(path, version=5)


def test_a_broken_profile_file_is_left_untouched(tmp_path):
    path = tmp_path / "dome.json"
    path.write_text('{"format": "rtiflow-dome-profile", "format_version": 1, "versions": [{"version": 1}]}')
    before = path.read_bytes()
    with pytest.raises(CalibrationFileError, match="leds"):
        read_profile(path)
    path.write_text("{broken")
    before = path.read_bytes()
    with pytest.raises(CalibrationFileError, match="not valid JSON"):
        add_profile_version(path, _profile())
    assert path.read_bytes() == before


@pytest.mark.parametrize(
    "document,message",
    [
        ({"format": "other"}, "not a dome profile"),
        ({"format": "rtiflow-dome-profile", "format_version": 9, "versions": []}, "format_version"),
        ({"format": "rtiflow-dome-profile", "format_version": 1, "versions": []}, "no versions"),
        ({"format": "rtiflow-dome-profile", "format_version": 1, "versions": [{"version": 1}, {"version": 1}]}, "distinct"),
        ({"format": "rtiflow-dome-profile", "format_version": 1,
          "versions": [{"version": 1, "leds": [{"index": 1, "direction": [0, 0]}]}]}, "3 numbers"),
        ({"format": "rtiflow-dome-profile", "format_version": 1,
          "versions": [{"version": 1, "leds": [{"index": 1, "direction": [0, 0, 1], "gain": -1}]}]}, "gains"),
    ],
)
def test_profile_malformed_documents(tmp_path, document, message):
    path = tmp_path / "p.json"
    path.write_text(json.dumps(document))
    with pytest.raises(CalibrationFileError, match=message):
        read_profile(path)


def test_profile_validation():
    with pytest.raises(ValueError, match="repeat"):
        DomeProfile(leds=[1, 1], directions=DIRECTIONS[:2])
    with pytest.raises(ValueError, match="shape"):
        DomeProfile(leds=[1, 2], directions=DIRECTIONS)
    assert np.linalg.norm(DomeProfile(leds=[1], directions=[[0, 0, 2]]).directions) == pytest.approx(1.0)


# ----------------------------------------------------------------------------- JSON that is not JSON


@pytest.mark.parametrize(
    "text, message",
    [
        ('{"directions": [{"x": 0, "y": 0, "z": NaN}]}', r"directions\[0\]\.z is NaN"),
        ('{"directions": [{"x": 0, "y": 0, "z": 1e999}]}', r"directions\[0\]\.z is the number 1e999"),
        ('{"directions": [{"x": 0, "x": 1, "y": 0, "z": 1}]}', r"directions\[0\]\.x appears twice"),
        ('{"notes": ' + "[" * 70 + "]" * 70 + "}", "notes is nested deeper than 64 levels"),
    ],
    ids=["nan", "beyond-double", "duplicate-key", "nesting"],
)
def test_dome_files_that_python_accepts_but_are_not_json(text, message):
    with pytest.raises(CalibrationFileError, match=rf"^x\.dome: not valid JSON \({message}"):
        parse_dome(text, source="x.dome")


def test_a_dome_file_with_a_byte_order_mark_reads(tmp_path):
    assert len(parse_dome('\ufeff{"directions": [{"x": 0, "y": 0, "z": 1}]}')) == 1


def test_a_profile_that_is_not_utf8_names_the_file(tmp_path):
    path = tmp_path / "dome.json"
    path.write_bytes(b'{"format": "rtiflow-dome-profile", "dome": "Salle \xe9"}')
    with pytest.raises(CalibrationFileError, match=r"dome\.json: cannot read it \(not UTF-8 text: byte 0xe9"):
        read_profile(path)


# ----------------------------------------------------------------------------- image stacks, from their headers


def _png(path, image):
    import cv2

    assert cv2.imwrite(str(path), image)
    return path


def test_image_stack_headers_one_size_one_kind_and_the_pixel_limit(tmp_path, monkeypatch):
    from calib.errors import ImageReadError
    from calib.io import ImageStack
    from formats.images import MAX_PIXELS_ENV

    a = _png(tmp_path / "a.png", np.zeros((4, 6, 3), np.uint8))
    b = _png(tmp_path / "b.png", np.zeros((4, 6, 3), np.uint8))
    ImageStack([a, b]).check_headers()
    grey = _png(tmp_path / "g.png", np.zeros((4, 6), np.uint8))
    with pytest.raises(ImageReadError, match=r"g.png: 8-bit grey image but a.png is 8-bit colour: all frames must be of one kind"):
        ImageStack([a, grey]).check_headers()
    deep = _png(tmp_path / "d.png", np.zeros((4, 6, 3), np.uint16))
    with pytest.raises(ImageReadError, match=r"d.png: 16-bit colour image but a.png is 8-bit colour"):
        ImageStack([a, deep]).check_headers()
    small = _png(tmp_path / "s.png", np.zeros((3, 6, 3), np.uint8))
    with pytest.raises(ImageReadError, match=r"s.png: image is 6x3 but a.png is 6x4: all frames must have one size"):
        ImageStack([a, small]).check_headers()
    monkeypatch.setenv(MAX_PIXELS_ENV, "20")
    with pytest.raises(ImageReadError, match=r"a.png: image claims 6x4 pixels"):
        ImageStack([a]).check_headers()


def test_the_frame_reader_checks_an_image_stack_before_its_first_decode(tmp_path):
    from calib.errors import CalibrationError
    from calib.frames import FrameReader
    from calib.io import ImageStack

    a = _png(tmp_path / "a.png", np.zeros((4, 6, 3), np.uint8))
    (tmp_path / "b.png").write_bytes(b"")
    stack = ImageStack([a, tmp_path / "b.png"])
    reader = FrameReader(stack, tuple(stack.names), total=2)
    with pytest.raises(CalibrationError, match=r"b.png: empty or truncated file"):
        reader.read(0)  # frame 0 is fine: the headers of all are checked first
