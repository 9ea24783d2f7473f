"""Reading image folders and lens metadata; the calib.json document and the contact sheet."""

import json

import cv2
import numpy as np
import pytest
from PIL import Image

from calib import calibrate
from calib.errors import CalibrationError, ImageReadError
from calib.io import ImageStack, led_indices, list_images, read_image, read_lens
from calib.profile import profile_from_calibration
from calib.report import RED, calibration_document, contact_sheet


def test_read_8_and_16_bit_png_tiff_jpeg_and_tga(tmp_path):
    rgb16 = (np.arange(24 * 32 * 3).reshape(24, 32, 3) * 97 % 65536).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "a.png"), rgb16[..., ::-1])
    cv2.imwrite(str(tmp_path / "b.tif"), rgb16[..., ::-1])
    rgb8 = (rgb16 >> 8).astype(np.uint8)
    Image.fromarray(rgb8).save(tmp_path / "c.tga")
    Image.fromarray(rgb8).save(tmp_path / "d.jpg", quality=95)
    assert np.array_equal(read_image(tmp_path / "a.png"), rgb16)
    assert np.array_equal(read_image(tmp_path / "b.tif"), rgb16)
    assert np.array_equal(read_image(tmp_path / "c.tga"), rgb8)
    assert np.abs(read_image(tmp_path / "d.jpg").astype(int) - rgb8).mean() < 6
    assert [p.name for p in list_images(tmp_path, exclude=["*.jpg"])] == ["a.png", "b.tif", "c.tga"]
    stack = ImageStack(list_images(tmp_path))
    assert len(stack) == 4 and stack.names[0] == "a.png" and stack[0].dtype == np.uint16


def test_list_images_orders_numbers_by_value(tmp_path):
    """chrome.2 comes before chrome.10, as a person (and the LED order) expects."""
    for i in (10, 2, 1, 11, 0):
        Image.fromarray(np.zeros((4, 4), np.uint8)).save(tmp_path / f"chrome.{i}.tga")
    assert [p.name for p in list_images(tmp_path)] == [f"chrome.{i}.tga" for i in (0, 1, 2, 10, 11)]


def test_unreadable_images_and_empty_folders(tmp_path):
    (tmp_path / "broken.png").write_bytes(b"not a png")
    with pytest.raises(ImageReadError, match="broken.png"):
        read_image(tmp_path / "broken.png")
    with pytest.raises(CalibrationError, match="no images"):
        list_images(tmp_path, exclude=["*.png"])
    with pytest.raises(CalibrationError, match="not a folder"):
        list_images(tmp_path / "missing")


def test_lens_from_exif(tmp_path):
    image = Image.fromarray(np.zeros((40, 60, 3), np.uint8))
    exif = Image.Exif()
    sub = exif.get_ifd(0x8769)
    sub[0x920A] = 35.0  # FocalLength, mm
    sub[0xA20E] = 60 / 1.5  # FocalPlaneXResolution: 60 px over 1.5 cm
    sub[0xA210] = 3  # unit: cm
    image.save(tmp_path / "lens.jpg", exif=exif)
    focal, width = read_lens(tmp_path / "lens.jpg")
    assert focal == pytest.approx(35.0) and width == pytest.approx(15.0)
    image.save(tmp_path / "plain.jpg")
    assert read_lens(tmp_path / "plain.jpg") is None


def test_led_indices_from_names():
    assert led_indices(["led-001.png", "led-017.png", "led-2.png"]) == [1, 17, 2]
    assert led_indices(["a.png", "b.png"]) == [0, 1]
    assert led_indices(["x1.png", "y1.png"]) == [0, 1]  # duplicates: by position


def test_document_and_contact_sheet(synthetic):
    scene, lights, frames = synthetic()
    frames = list(frames)
    frames[2] = np.zeros_like(frames[2])
    cal = calibrate(frames, pixel_size_mm=scene.pixel_size_mm)
    document = calibration_document(cal, source="shots", lp_name="lights.lp")
    text = json.dumps(document, allow_nan=False)  # no NaN anywhere
    assert json.loads(text)["summary"] == {**document["summary"]}
    assert document["summary"]["valid"] == len(frames) - 1 and document["summary"]["spheres"] == 2
    assert document["rejected"][0]["name"] == "frame-002"
    light = document["lights"][0]
    assert light["valid"] and len(light["spheres"]) == 2 and "highlight_xy" in light["spheres"][0] and "cues" in light["spheres"][0]
    assert document["lights"][2]["spheres"][0]["failed"].startswith("no highlight")
    assert document["spheres"][0]["radius_px"] == pytest.approx(scene.spheres[0].radius, abs=0.2)
    sheet = contact_sheet(cal)
    assert sheet.dtype == np.uint8 and sheet.ndim == 3
    red = np.all(sheet == RED, axis=2) | ((sheet[..., 0] > 200) & (sheet[..., 1] < 90))
    assert red.sum() > 100  # highlight crosses and the failed frame's X
    profile = profile_from_calibration(cal, list(range(10, 10 + len(frames))), source="shots")
    assert 12 not in profile.leds.tolist() and len(profile) == len(frames) - 1
