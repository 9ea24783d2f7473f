"""The DeepZoom writer fed by rows: the tiles of the whole-image pyramid, whatever the bands."""

from __future__ import annotations

import filecmp

import cv2
import numpy as np
import pytest
from PIL import Image

from formats.deepzoom import PyramidWriter, deepzoom_levels, halve_rows


def _reference_levels(image: np.ndarray, tile_size: int) -> list[np.ndarray]:
    """Every level by the textbook formula (clamped taps, [1, 3, 3, 1] on each axis), top first."""
    levels = [image]
    for _ in range(len(deepzoom_levels(image.shape[1], image.shape[0], tile_size)) - 1):
        a = levels[-1].astype(np.int64)
        h, w = a.shape[:2]
        oh, ow = max(1, h // 2), max(1, w // 2)
        out = np.zeros((oh, ow, 3), np.int64)
        for y in range(oh):
            rows = [a[min(max(2 * y + d, 0), h - 1)] for d in (-1, 0, 1, 2)]
            v = rows[0] + 3 * rows[1] + 3 * rows[2] + rows[3]
            cols = [v[np.clip(2 * np.arange(ow) + d, 0, w - 1)] for d in (-1, 0, 1, 2)]
            out[y] = (cols[0] + 3 * cols[1] + 3 * cols[2] + cols[3] + 32) >> 6
        levels.append(out.astype(np.uint8))
    return levels[::-1]


@pytest.mark.parametrize("height, width, tile, overlap, feed", [
    (300, 600, 256, 0, 100), (517, 389, 128, 1, 37), (130, 1000, 64, 2, 1), (5, 3, 256, 0, 2)])
def test_tiles_are_the_reference_pyramids(tmp_path, height, width, tile, overlap, feed):
    noise = np.random.default_rng(height).random((height, width, 3)) * 255
    image = cv2.GaussianBlur(noise.astype(np.uint8), (0, 0), 1.5)
    with PyramidWriter(tmp_path, "p", width, height, tile_size=tile, overlap=overlap, quality=90) as pyramid:
        for r0 in range(0, height, feed):
            pyramid.feed(image[r0 : r0 + feed])
    levels = _reference_levels(image, tile)
    for index, (w, h, cols, rows) in enumerate(deepzoom_levels(width, height, tile)):
        assert levels[index].shape[:2] == (h, w)
        names = sorted(p.name for p in (tmp_path / "p_files" / str(index)).iterdir())
        assert names == sorted(f"{c}_{r}.jpg" for c in range(cols) for r in range(rows))
        for r in range(rows):
            for c in range(cols):
                x0, y0 = max(0, c * tile - overlap), max(0, r * tile - overlap)
                crop = levels[index][y0 : min(h, (r + 1) * tile + overlap), x0 : min(w, (c + 1) * tile + overlap)]
                expected = tmp_path / "expected.jpg"
                Image.fromarray(np.ascontiguousarray(crop)).save(expected, format="JPEG", quality=90, subsampling=0,
                                                                 keep_rgb=True, optimize=True)
                assert filecmp.cmp(expected, tmp_path / "p_files" / str(index) / f"{c}_{r}.jpg", shallow=False)
    assert 'Width="%d"' % width in (tmp_path / "p.dzi").read_text()


def test_missing_rows_or_extra_rows_are_refused(tmp_path):
    pyramid = PyramidWriter(tmp_path, "p", 10, 10)
    pyramid.feed(np.zeros((4, 10, 3), np.uint8))
    with pytest.raises(ValueError, match="more than the 10 rows"):
        pyramid.feed(np.zeros((7, 10, 3), np.uint8))
    with pytest.raises(ValueError, match="4 of the 10 rows"):
        pyramid.close()
    assert not (tmp_path / "p.dzi").exists()


def test_halve_rows_needs_every_tap():
    with pytest.raises(ValueError, match="miss taps"):
        halve_rows(np.zeros((2, 4, 3), np.uint8), 0, 8, 0, 2)
