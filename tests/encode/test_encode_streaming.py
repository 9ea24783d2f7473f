"""Large captures: strips, band decoding, tasks on other processes and tiles give the same bundle.

The memory these paths save is measured by ``benchmarks/bench_encode_gigapixel.py``; here the
thresholds that select them are lowered so that a small stack takes them, and each must give
what the whole-image path gives: the same pixels, and where the coder is the same the same bytes.
"""

from __future__ import annotations

import filecmp
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest

import encode.bundle
import formats.bands
from encode.bundle import read_bundle
from encode.codecs import decode_plane_image, encode_plane_image, write_jpeg_strips
from encode.encoder import encode_folder_to, encode_images
from formats.lp import read_lp
from publish.bundle import check_bundle

N = 12


def write_stack(folder: Path, height: int = 300, width: int = 260) -> tuple[list[Path], np.ndarray]:
    """``N`` JPEGs of a shaded, textured relief and their lights."""
    folder.mkdir(parents=True, exist_ok=True)
    i = np.arange(N) + 0.5
    z = 1 - i / N * 0.7
    lights = np.stack([np.sqrt(1 - z * z) * np.cos(i * 2.4), np.sqrt(1 - z * z) * np.sin(i * 2.4), z], 1)
    y, x = np.mgrid[0:height, 0:width] / 40.0
    normal = np.dstack([0.3 * np.cos(x + y), 0.3 * np.sin(2 * y), np.ones_like(x)])
    normal /= np.linalg.norm(normal, axis=2, keepdims=True)
    texture = cv2.GaussianBlur(np.random.default_rng(1).random((height, width)).astype(np.float32), (0, 0), 2)
    paths = []
    for k, light in enumerate(lights):
        shade = np.clip(normal @ light, 0, None) * (0.6 + 0.8 * texture)
        image = np.clip(np.dstack([200 * shade, 160 * shade, 120 * shade + 10]), 0, 255).astype(np.uint8)
        paths.append(folder / f"led-{k:02d}.jpg")
        cv2.imwrite(str(paths[-1]), image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 92])
    return paths, lights


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    return write_stack(tmp_path_factory.mktemp("stack") / "in")


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("height, width, keep_rgb", [(300, 260, True), (300, 260, False), (256, 64, True),
                                                     (579, 33, True), (7, 500, False)])
def test_strips_decode_to_the_whole_image_jpeg(tmp_path, height, width, keep_rgb):
    plane = cv2.GaussianBlur(np.random.default_rng(height).integers(0, 256, (height, width, 3), dtype=np.uint8),
                             (0, 0), 2)
    path = tmp_path / "p.jpg"
    write_jpeg_strips(path, lambda r0, r1: plane[r0:r1], height, width, 85, keep_rgb=keep_rgb)
    whole = decode_plane_image(encode_plane_image(plane, "jpg", 85, keep_rgb=keep_rgb), "jpg", 3)
    np.testing.assert_array_equal(decode_plane_image(path, "jpg", 3), whole)  # Pillow
    np.testing.assert_array_equal(cv2.imread(str(path))[..., ::-1], whole)  # and OpenCV


def test_large_paths_give_the_planes_of_the_whole_image_path(stack, tmp_path, monkeypatch):
    paths, lights = stack
    whole = encode_folder_to(tmp_path / "whole", paths, lights, method="bilinear", planes=9, quality=90)
    monkeypatch.setattr(formats.bands, "WHOLE_DECODE_BYTES", 0)  # every image decoded in bands
    monkeypatch.setattr(encode.bundle, "STRIP_PIXELS", 0)  # every plane image written in strips
    large = encode_folder_to(tmp_path / "large", paths, lights, method="bilinear", planes=9, quality=90)
    a, b = read_bundle(whole), read_bundle(large)
    np.testing.assert_array_equal(a.planes, b.planes)
    assert (a.info.scale == b.info.scale).all() and (a.info.bias == b.info.bias).all()
    assert b"\xff\xdd" in (large / "plane_0.jpg").read_bytes()  # the strips' restart interval (DRI)


def test_tasks_on_other_processes_give_the_same_bytes(stack, tmp_path, monkeypatch):
    """The decode and the projection as tasks (what a Dask cluster runs): a byte-identical bundle."""
    paths, lights = stack
    monkeypatch.setattr(formats.bands, "WHOLE_DECODE_BYTES", 0)  # the band path (the tasks are told)
    one = encode_folder_to(tmp_path / "one", paths, lights, method="rbf", planes=9, band_bytes=64 << 10)
    # spawn, as Dask's workers: forking a process that runs threads (libvips', OpenBLAS's) can deadlock
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        two = encode_folder_to(tmp_path / "two", paths, lights, method="rbf", planes=9, band_bytes=64 << 10,
                               executor=pool)
    assert _files(one) == _files(two)


def test_a_tiled_bundle_is_published_as_it_is(stack, tmp_path):
    paths, lights = stack
    flat = encode_folder_to(tmp_path / "flat", paths, lights, method="bilinear", planes=9, quality=92)
    tiled = encode_folder_to(tmp_path / "tiled", paths, lights, method="bilinear", planes=9, quality=92,
                             tile_size=128)
    summary = check_bundle(tiled)
    assert summary.layout == "deepzoom" and summary.planes == ["plane_0.dzi", "plane_1.dzi", "plane_2.dzi"]
    assert filecmp.cmp(flat / "info.json", tiled / "info.json", shallow=False)
    top = tiled / "plane_1_files" / "2"  # 300x260 at 128: levels 0..2, the top one full size
    rows = [np.hstack([cv2.imread(str(top / f"{c}_{r}.jpg"))[..., ::-1] for c in range(3)]) for r in range(3)]
    mosaic = np.vstack(rows)
    planes = encode_images(paths, lights, method="bilinear", planes=9, quality=92).planes[..., 3:6]
    flat_pixels = cv2.imread(str(flat / "plane_1.jpg"))[..., ::-1]
    assert mosaic.shape == planes.shape
    # One JPEG generation from the same planes at the same quality, a tile coded on its own: the
    # error of the flat plane image, give or take the tiles' edges.
    tile_error = np.abs(mosaic.astype(int) - planes).mean()
    flat_error = np.abs(flat_pixels.astype(int) - planes).mean()
    assert 0 < tile_error <= 1.1 * flat_error, (tile_error, flat_error)
