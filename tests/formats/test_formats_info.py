"""The numbers of ``info.json``: every field checked once, in :func:`formats.info_json.parse_info`."""

import json

import numpy as np
import pytest

from formats.bundle import MAX_COEFFICIENT, BundleInfo, check_info
from formats.errors import BundleFormatError
from formats.images import MAX_PIXELS_ENV
from formats.info_json import format_info, parse_info, read_info


def ptm_data(**changes) -> dict:
    data = json.loads(format_info(BundleInfo(
        type="ptm", colorspace="rgb", width=4, height=3, nplanes=9, scale=np.full(9, 0.5),
        bias=np.full(9, 0.25), lights=np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]]), pixel_size_mm=0.05,
        extra={"holdout": {"every": 2, "indices": [1]}, "fit_lights": 1},
    )))
    data.update(changes)
    return data


def rbf_data() -> dict:
    info = BundleInfo(type="rbf", colorspace="mrgb", width=2, height=2, nplanes=3, scale=np.ones(3),
                      bias=np.zeros(3), lights=np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]]),
                      range=np.full(3, 400.0), basis=np.full((4, 2, 3), 127, np.uint8), sigma=0.2)
    return json.loads(format_info(info))


def refused(data, *, folder="b") -> str:
    with pytest.raises(BundleFormatError) as info:
        parse_info(data, folder=folder)
    text = str(info.value)
    assert text.startswith(f"{folder}/info.json: ") and "\n" not in text
    return text


def test_a_good_info_reads_back():
    info = parse_info(ptm_data(), folder="b")
    assert (info.width, info.height, info.pixel_size_mm, info.extra["fit_lights"]) == (4, 3, 0.05, 1)
    assert parse_info(ptm_data(pixelSizeInMM=0), folder="b").pixel_size_mm is None  # 0: unknown
    assert parse_info(ptm_data(width=4.0), folder="b").width == 4  # an integral float is an integer


def set_material(key, index, value):
    def change(data):
        data["materials"][0][key][index] = value
    return change


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.update(width=float("nan")), "width must be an integer, got nan"),
        (lambda d: d.update(width=float("inf")), "width must be an integer, got inf"),
        (lambda d: d.update(width=10**7), "width must be an integer from 1 to 65535"),
        (lambda d: d.update(height=0), "height must be a positive integer, got 0"),
        (lambda d: d.update(height=True), "height must be an integer, got True"),
        (lambda d: d.update(width=10**300), "width must be an integer from 1 to 65535 (the largest side of a JPEG plane), got 1e+300"),
        (lambda d: d.update(width=60000, height=60000), "width x height is 60000x60000 pixels"),
        (lambda d: d.update(nplanes=10**9), "nplanes must be an integer from 1 to 60"),
        (lambda d: d.update(quality=0), "quality must be an integer in 1..100, got 0"),
        (lambda d: d.update(quality=95.5), "quality must be an integer, got 95.5"),
        (lambda d: d.update(pixelSizeInMM="0.05"), "pixelSizeInMM must be a number"),
        (lambda d: d.update(pixelSizeInMM=-1), "pixelSizeInMM must be a positive number"),
        (lambda d: d.update(pixelSizeInMM=5e3), "pixelSizeInMM must be a positive number"),
        (set_material("scale", 3, 1e308), "materials[0].scale[3] = 1e+308 with bias[3] = 0.25 decodes plane 3 to"),
        (set_material("scale", 3, float("nan")), "materials[0].scale[3] must be a finite number, got nan"),
        (set_material("scale", 0, 0), "materials[0].scale[0] must not be 0"),
        (set_material("scale", 2, None), "'scale' must be a list of numbers: materials[0].scale[2] is None"),
        (set_material("bias", 5, 1e12), "bias[5] = 1e+12 decodes plane 5"),
        (set_material("bias", 5, True), "materials[0].bias[5] is True"),
        (lambda d: d["lights"].__setitem__(4, -1e300), "lights[4] must be a finite number within ±1e+06"),
        (lambda d: d.update(lights=d["lights"][:3] + [0, 0, 0]), "lights[3..5] (light 1) is the zero vector"),
        (lambda d: d.update(lights="up"), "'lights' must be a list of numbers, got 'up'"),
        (lambda d: d.update(colorprofile="AdobeRGB"), "colorprofile must be one of sRGB, RGB, P3"),
        (lambda d: d.update(colorprofile=1), "colorprofile must be a string"),
        (lambda d: d.update(colorspace=3), "colorspace must be a string"),
        (lambda d: d.update(type={"a": 1}), "unknown type {'a': 1}"),
        (lambda d: d.update(rtiflow={"holdout": {"indices": [1, -1]}}), "rtiflow.holdout.indices[1] must be a light index"),
        (lambda d: d.update(rtiflow={"holdout": {"indices": [1, 1]}}), "rtiflow.holdout.indices names a light twice"),
        (lambda d: d.update(rtiflow={"holdout": {"every": 1, "indices": []}}), "rtiflow.holdout.every must be an integer >= 2"),
        (lambda d: d.update(rtiflow={"holdout": "all"}), "rtiflow.holdout must be a list of light indices"),
        (lambda d: d.update(rtiflow={"fit_lights": 2.5}), "rtiflow.fit_lights must be a positive integer"),
    ],
)
def test_every_number_is_checked_and_named(change, message):
    data = ptm_data()
    change(data)
    assert message in refused(data)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.update(sigma=0), "sigma must be a positive number, got 0"),
        (lambda d: d.update(sigma=False), "sigma must be a positive number, got False"),
        (lambda d: d["materials"][0]["range"].__setitem__(1, 1e-300), "materials[0].range[1] must be a number from 1 to 1e+06"),
        (lambda d: d["materials"][0]["range"].__setitem__(1, 1e7), "materials[0].range[1] must be a number from 1 to 1e+06"),
        (lambda d: d["basis"].__setitem__(0, True), "'basis' must be a list of integers 0..255"),
        (lambda d: d.update(yccplanes=[1, True, True], colorspace="mycc"), "'yccplanes' must be [ny, nc, nc]"),
    ],
)
def test_the_pca_fields_are_checked_too(change, message):
    data = rbf_data()
    change(data)
    assert message in refused(data)


def test_a_huge_resolution_is_refused_before_the_basis_is_sized(tmp_path):
    data = json.loads(format_info(BundleInfo(
        type="bilinear", colorspace="mrgb", width=2, height=2, nplanes=3, scale=np.ones(3), bias=np.zeros(3),
        lights=np.zeros((0, 3)), resolution=2, range=np.ones(3), basis=np.full((4, 4, 3), 127, np.uint8))))
    data["resolution"] = 10**6
    assert "resolution from 2 to 64, got 1000000" in refused(data)
    data["resolution"], data["nplanes"] = 2, 10**8
    del data["basis"]
    (tmp_path / "materials.bin").write_bytes(b"\0" * 10)
    with pytest.raises(BundleFormatError, match="nplanes must be an integer from 1 to 60"):
        parse_info(data, folder=tmp_path)


def test_coefficient_limit_allows_near_constant_planes():
    """relight's narrowest range (hi = lo + 1e-6) gives a tiny scale and a huge bias: that is fine."""
    lo = 200.0
    scale, bias = 1e-6 / 255, -lo / 1e-6
    info = parse_info(ptm_data(materials=[{"scale": [scale] * 9, "bias": [bias] * 9}]), folder="b")
    assert info.bias[0] == bias
    assert MAX_COEFFICIENT == 1e6


def test_the_pixel_limit_of_info_json_follows_the_environment(monkeypatch):
    monkeypatch.setenv(MAX_PIXELS_ENV, "11")
    assert "width x height is 4x3 pixels" in refused(ptm_data())
    monkeypatch.setenv(MAX_PIXELS_ENV, "12")
    assert parse_info(ptm_data(), folder="b").width == 4


def test_check_info_names_the_json_fields():
    info = parse_info(ptm_data(), folder="b")
    info.lights = np.array([[0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match=r"lights\[0\.\.2\] \(light 0\) is the zero vector"):
        check_info(info)


@pytest.mark.parametrize(
    "text, message",
    [
        ('{"width": NaN}', "width is NaN, which JSON has no number for"),
        ('{"width": 1, "width": 2}', "width appears twice in its object"),
        ('{"a": ' + "[" * 80 + "]" * 80 + "}", "a is nested deeper than 64 levels"),
        ('{"a": ' + "[" * 50000 + "]" * 50000 + "}", "nested deeper than 64 levels"),
    ],
)
def test_read_info_refuses_json_that_is_not_json(tmp_path, text, message):
    (tmp_path / "info.json").write_text(text)
    with pytest.raises(BundleFormatError) as info:
        read_info(tmp_path)
    assert str(info.value).startswith(f"{tmp_path / 'info.json'}: not valid JSON (") and message in str(info.value)


def test_read_info_skips_a_byte_order_mark(tmp_path):
    (tmp_path / "info.json").write_bytes(b"\xef\xbb\xbf" + json.dumps(ptm_data()).encode())
    assert read_info(tmp_path).width == 4
