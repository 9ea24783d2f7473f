"""DeepZoom pyramids: OpenLIME's level count, tile geometry, RGB 4:4:4 tiles, bounded memory."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from PIL import Image, JpegImagePlugin

from publish.bundle import read_dzi
from publish.tiles import deepzoom_level_count, deepzoom_levels, downsample_half, write_pyramid


@pytest.mark.parametrize(
    ("width", "height", "tile", "levels"),
    [(256, 256, 256, 1), (100, 3, 256, 1), (257, 10, 256, 2), (512, 512, 256, 2), (513, 200, 256, 3),
     (2696, 2672, 256, 5), (4097, 100, 256, 6), (1, 9000, 254, 7)],
)
def test_level_count_is_openlimes_ceil_log(width, height, tile, levels):
    assert deepzoom_level_count(width, height, tile) == levels
    if max(width, height) > tile:
        assert levels == math.ceil(math.log2(max(width, height) / tile)) + 1
    sizes = deepzoom_levels(width, height, tile)
    assert sizes[-1][:2] == (width, height)
    assert sizes[0][2:] == (1, 1), "level 0 must be a single tile"
    for (w, h, cols, rows), (w2, h2, _, _) in zip(sizes, sizes[1:]):
        assert (w, h) == (max(1, w2 >> 1), max(1, h2 >> 1))
        assert (cols, rows) == (-(-w // tile), -(-h // tile))


def test_downsample_is_the_centred_binomial_filter():
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, (37, 50, 3), dtype=np.uint8)
    out = downsample_half(image)
    assert out.shape == (18, 25, 3)
    f = image.astype(np.float64)
    rows = np.clip(np.arange(-1, 37), 0, 36)
    cols = np.clip(np.arange(-1, 51), 0, 49)
    padded = f[rows][:, cols]  # padded[i + 1] is row i (edges repeated)
    k = np.array([1, 3, 3, 1]) / 8
    ref = np.zeros((18, 25, 3))
    for a in range(4):
        for b in range(4):
            ref += k[a] * k[b] * padded[2 * np.arange(18)[:, None] + a, 2 * np.arange(25)[None, :] + b]
    assert np.abs(out - ref).max() <= 0.5 + 1e-9
    # The mean is preserved (no shift of intensity), a constant stays constant.
    assert downsample_half(np.full((9, 9, 1), 77, np.uint8)).tolist() == np.full((4, 4, 1), 77).tolist()
    # Bands: a tiny band budget gives the same result.
    import publish.tiles as tiles

    old = tiles.BAND_BYTES
    tiles.BAND_BYTES = 1
    try:
        np.testing.assert_array_equal(downsample_half(image), out)
    finally:
        tiles.BAND_BYTES = old


def test_pyramid_files_and_tiles(tmp_path):
    rng = np.random.default_rng(2)
    image = rng.integers(0, 256, (300, 530, 3), dtype=np.uint8)
    dzi = write_pyramid(image, tmp_path, "plane_0", tile_size=128, overlap=1, quality=90)
    assert read_dzi(dzi) == {"width": 530, "height": 300, "tile_size": 128, "overlap": 1, "format": "jpg"}
    levels = deepzoom_levels(530, 300, 128)
    folders = sorted(int(p.name) for p in (tmp_path / "plane_0_files").iterdir())
    assert folders == list(range(len(levels)))
    for level, (w, h, cols, rows) in enumerate(levels):
        names = {p.name for p in (tmp_path / "plane_0_files" / str(level)).iterdir()}
        assert names == {f"{c}_{r}.jpg" for c in range(cols) for r in range(rows)}
        for c in range(cols):
            for r in range(rows):
                with Image.open(tmp_path / "plane_0_files" / str(level) / f"{c}_{r}.jpg") as tile:
                    x0, x1 = max(0, c * 128 - 1), min(w, (c + 1) * 128 + 1)
                    y0, y1 = max(0, r * 128 - 1), min(h, (r + 1) * 128 + 1)
                    assert tile.size == (x1 - x0, y1 - y0)
                    assert tile.mode == "RGB" and "icc_profile" not in tile.info and "exif" not in tile.info
                    assert JpegImagePlugin.get_sampling(tile) == 0, "tiles must be 4:4:4"
                    assert tile.info.get("adobe_transform") == 0, "tiles must be stored as RGB"
    # Full-resolution tiles hold the plane (up to JPEG loss at quality 90).
    with Image.open(tmp_path / "plane_0_files" / str(len(levels) - 1) / "1_1.jpg") as tile:
        got = np.asarray(tile).astype(int)
    expected = image[127:257, 127:257].astype(int)
    assert got.shape == expected.shape and np.abs(got - expected).mean() < 8


def test_tiling_memory_stays_near_one_plane(tmp_path):
    """Peak memory of tiling a 5000 × 3000 plane stays under 1.9 times its size at 3 bytes per pixel."""
    rows = np.linspace(0, 255, 3000, dtype=np.uint8)[:, None, None]
    cols = np.linspace(0, 255, 5000, dtype=np.uint8)[None, :, None]
    Image.fromarray(np.broadcast_to(rows ^ cols, (3000, 5000, 3)).copy()).save(tmp_path / "plane_0.jpg", quality=90)
    script = textwrap.dedent(
        """
        import sys
        from pathlib import Path
        from publish.tiles import tile_image_file
        def peak():  # this process's resident high-water mark, in kB (reset by exec, unlike ru_maxrss)
            for line in open("/proc/self/status"):
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
        out = Path(sys.argv[1])
        before = peak()
        tile_image_file(out / "plane_0.jpg", out, tile_size=512, quality=80)
        print(before, peak())
        """
    )
    run = subprocess.run([sys.executable, "-c", script, str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    before, after = (int(v) * 1024 for v in run.stdout.split())
    plane = 5000 * 3000 * 3
    assert after - before < 1.9 * plane, f"tiling took {(after - before) / plane:.2f} planes of memory"
    assert len(list((tmp_path / "plane_0_files").iterdir())) == deepzoom_level_count(5000, 3000, 512)
