"""A large DeepZoom bundle in Chromium: only the visible tiles load, the tile cache stays bounded.

The bundle is 4096 × 2048 (five levels of 256-pixel tiles), a two-JPEG PTM (lrgb, 6 planes)
made procedurally with per-pixel texture so that every level differs from the next, written by
the encoder's bundle writer and cut into tiles by ``publish_bundle``. The viewer opens it with
``cache=24`` (a 24 MiB texture budget: 35 tiles of two layers), and a tour at full resolution
asks for more tiles than that, so the cache must evict; the pixels of a spot whose tiles were
evicted and loaded again must still be those of the published tiles (docs/viewer.md "Tiles").
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from PIL import Image

from encode.bundle import Bundle, BundleInfo, read_info, write_bundle
from encode.render import render
from publish.site import publish_bundle
from publish.tiles import deepzoom_levels

pytestmark = pytest.mark.browser

WIDTH, HEIGHT, TILE = 4096, 2048, 256
CACHE_MIB = 24
LIGHT = (0.3, 0.4, 0.866)
TILE_URL = re.compile(r"/plane_(\d+)_files/(\d+)/(\d+)_(\d+)\.jpg$")
LEVELS = deepzoom_levels(WIDTH, HEIGHT, TILE)
TOP = len(LEVELS) - 1


def procedural_planes(width: int, height: int) -> np.ndarray:
    """Six uint8 planes: a raw base colour (0–2) and the luminance terms a0, a1, a2 (3–5).

    Smooth waves plus a per-pixel hash texture of ±12 levels (so that a coarser level shown in
    place of the full-resolution one would not match the tiles).
    """
    y, x = np.mgrid[0:height, 0:width].astype(np.float32)
    xi, yi = x.astype(np.uint32), y.astype(np.uint32)
    noise = (((xi * np.uint32(73856093)) ^ (yi * np.uint32(19349663))) >> np.uint32(7)) % np.uint32(25)
    noise = noise.astype(np.float32) - 12
    planes = np.empty((height, width, 6), np.uint8)
    fields = [
        128 + 80 * np.sin(x / 53) * np.cos(y / 71) + noise,
        128 + 80 * np.sin((x + y) / 97) - noise,
        100 + 60 * np.cos(x / 29 - y / 43) + noise,
        180 + 40 * np.sin(x / 211 + y / 157),
        128 + 40 * np.sin(y / 89) + noise / 2,
        128 + 40 * np.cos(x / 131) - noise / 2,
    ]
    for p, field in enumerate(fields):
        planes[..., p] = np.clip(np.rint(field), 0, 255).astype(np.uint8)
    return planes


@pytest.fixture(scope="module")
def large(site, tmp_path_factory):
    info = BundleInfo(type="ptm", colorspace="lrgb", width=WIDTH, height=HEIGHT, nplanes=6,
                      scale=np.array([1, 1, 1, 1, 2, 2], float), bias=np.array([0, 0, 0, 0, 0.5, 0.5]),
                      lights=np.array([[0.0, 0.0, 1.0]]))
    bundle_dir = write_bundle(tmp_path_factory.mktemp("gigapixel") / "bundle", Bundle(info, procedural_planes(WIDTH, HEIGHT)))
    folder, url = site
    result = publish_bundle(bundle_dir, folder, "large", tiles=True, tile_size=TILE)
    assert result.tiled and len(LEVELS) == 5
    return result, f"{url}large/index.html"


@pytest.fixture
def open_page(browser):
    contexts = []

    def make(url, query):
        context = browser.new_context(viewport={"width": 640, "height": 480}, device_scale_factor=1)
        contexts.append(context)
        page = context.new_page()
        page.errors = []
        page.on("pageerror", lambda exc: page.errors.append(str(exc)))
        page.requests = []
        page.on("request", lambda r: page.requests.append(r.url))
        page.goto(f"{url}?{query}")
        page.wait_for_function("window.rtiViewer !== undefined")
        page.evaluate("window.rtiViewer.ready")
        return page

    yield make
    for context in contexts:
        context.close()


def _tile_requests(urls) -> list[tuple[int, int, int, int]]:
    """(plane, level, col, row) of every tile request, in order, duplicates kept."""
    return [tuple(int(v) for v in m.groups()) for m in map(TILE_URL.search, urls) if m]


def _covering(level, x0, y0, x1, y1, planes=2) -> set:
    """Tiles (plane, level, col, row) of ``level`` that intersect the image box [x0, x1) × [y0, y1)."""
    w, h, cols, rows = LEVELS[level]
    factor = 2 ** (TOP - level)
    x0, y0, x1, y1 = max(0, x0), max(0, y0), min(WIDTH, x1), min(HEIGHT, y1)
    c0, c1 = int(x0 // factor // TILE), min(cols - 1, math.ceil(x1 / factor / TILE) - 1)
    r0, r1 = int(y0 // factor // TILE), min(rows - 1, math.ceil(y1 / factor / TILE) - 1)
    return {(p, level, c, r) for p in range(planes) for c in range(c0, c1 + 1) for r in range(r0, r1 + 1)}


def _canvas_size(page) -> tuple[int, int]:
    return tuple(page.evaluate("[document.getElementById('rti-canvas').width, document.getElementById('rti-canvas').height]"))


def _reference(version_dir, x0, y0, width, height) -> np.ndarray:
    """The relit colour of the image box at ``LIGHT``, from the published full-resolution tiles."""
    planes = np.zeros((height, width, 6), np.uint8)
    for c in range(x0 // TILE, (x0 + width - 1) // TILE + 1):
        for r in range(y0 // TILE, (y0 + height - 1) // TILE + 1):
            for j in range(2):
                with Image.open(version_dir / f"plane_{j}_files/{TOP}/{c}_{r}.jpg") as tile:
                    data = np.asarray(tile.convert("RGB"))
                tx, ty = c * TILE, r * TILE
                ax0, ay0 = max(x0, tx), max(y0, ty)
                ax1, ay1 = min(x0 + width, tx + data.shape[1]), min(y0 + height, ty + data.shape[0])
                planes[ay0 - y0 : ay1 - y0, ax0 - x0 : ax1 - x0, 3 * j : 3 * j + 3] = data[ay0 - ty : ay1 - ty, ax0 - tx : ax1 - tx]
    info = dataclasses.replace(read_info(version_dir), width=width, height=height)
    return np.clip(render(Bundle(info, planes), LIGHT), 0, 255)


def test_first_frame_fetches_only_the_visible_tiles_of_one_level(large, open_page):
    result, url = large
    # Fit: the whole image, at the coarsest level whose pixels are no larger than the screen's.
    page = open_page(url, "light=0.3,0.4,0.866")
    cw, ch = _canvas_size(page)
    scale = page.evaluate("window.rtiViewer.getView().scale")
    level = TOP - math.floor(math.log2(1 / scale) + 1e-9)
    assert 0 < level < TOP - 1, "the fit view must need a level well below full resolution"
    first = _tile_requests(page.requests)
    assert set(first) == _covering(level, 0, 0, WIDTH, HEIGHT)
    assert len(first) == len(set(first)) == page.evaluate("window.rtiViewer.tileRequests"), "each tile once"
    # 1:1: only the full-resolution tiles under the canvas (a 4096 × 2048 image has 16 × 8 of them).
    page = open_page(url, "view=1:1&light=0.3,0.4,0.866")
    cw, ch = _canvas_size(page)
    first = _tile_requests(page.requests)
    expected = _covering(TOP, 0, 0, cw, ch)
    assert set(first) == expected and len(first) == len(expected) <= 2 * 4 * 3
    stats = page.evaluate("window.rtiViewer.tileStats")
    assert stats["textures"] == stats["gpuTextures"] == len(expected) // 2
    assert stats["byLevel"] == {str(TOP): len(expected) // 2}
    assert not page.errors


def test_tour_keeps_the_tile_cache_within_its_budget_and_reloads_exactly(large, open_page, read_canvas):
    result, url = large
    page = open_page(url, f"view=1:1&light=0.3,0.4,0.866&cache={CACHE_MIB}")
    cw, ch = _canvas_size(page)
    stats = page.evaluate("window.rtiViewer.tileStats")
    assert stats["budgetBytes"] == CACHE_MIB << 20
    budget = stats["maxTiles"]
    assert budget == (CACHE_MIB << 20) // stats["tileBytes"] == 35  # 256² texels × 2 layers × 4 B × 4/3

    # A spot at full resolution, away from tile edges' alignment with the canvas.
    spot = {"scale": 1, "x": 9 * TILE + 37, "y": 3 * TILE + 11}
    page.evaluate("(v) => window.rtiViewer.setView(v)", spot)
    before = read_canvas(page, cw, ch)
    ref = _reference(result.version_dir, spot["x"], spot["y"], cw, ch)
    diff = np.abs(before - ref)
    assert diff.mean() <= 1.0 and diff.max() <= 4.0, (diff.mean(), diff.max())
    spot_tiles = {f"{lv}/{c}/{r}" for _, lv, c, r in _covering(TOP, spot["x"], spot["y"], spot["x"] + cw, spot["y"] + ch)}
    assert spot_tiles <= set(page.evaluate("window.rtiViewer.liveTiles()"))

    # A tour: across the image at full resolution (never over the spot again), zoomed in, out, to fit.
    tour = [{"scale": 1, "x": x, "y": y} for x, y in [(0, 0), (1200, 300), (3400, 100), (3400, 1200), (2400, 1500),
                                                      (1400, 1600), (200, 1500), (300, 700)]]
    tour += [{"scale": 2, "x": 3900, "y": 100}, {"scale": 0.5, "x": 1000, "y": 800}, {"scale": 0.25, "x": 0, "y": 0},
             "fit", {"scale": 1, "x": 3700, "y": 1600}, {"scale": 1.5, "x": 2000, "y": 1300}]
    peak = 0
    for view in tour:
        page.evaluate("(v) => window.rtiViewer.setView(v)", view)
        stats = page.evaluate("window.rtiViewer.tileStats")
        assert stats["textures"] == stats["gpuTextures"], "every texture the cache dropped was deleted"
        assert stats["textures"] <= budget, (view, stats)
        peak = max(peak, stats["textures"])
    assert stats["peakTextures"] <= budget and peak <= budget
    assert stats["evicted"] > 0 and stats["created"] > budget, stats
    assert stats["closed"] == stats["requested"] - stats["inFlight"], "every decoded image closed"
    full_res = {t for t in _tile_requests(page.requests) if t[1] == TOP}
    assert len(full_res) // 2 > budget, "the tour must ask for more full-resolution tiles than the cache holds"
    assert not spot_tiles & set(page.evaluate("window.rtiViewer.liveTiles()")), "the spot's tiles must have been evicted"

    # Back to the spot: its tiles are fetched again and the frame is the same, pixel for pixel.
    page.requests.clear()
    page.evaluate("(v) => window.rtiViewer.setView(v)", spot)
    again = {(lv, c, r) for _, lv, c, r in _tile_requests(page.requests) if lv == TOP}
    assert {f"{lv}/{c}/{r}" for lv, c, r in again} == spot_tiles
    after = read_canvas(page, cw, ch)
    assert np.array_equal(after, before)
    assert page.evaluate("window.rtiViewer.tileStats.textures") <= budget
    assert not page.errors


def test_pan_asks_for_coarser_ancestors_first_only_with_fallback(large, open_page):
    _, url = large
    target = {"scale": 1, "x": 8 * TILE + 13, "y": 6 * TILE + 7}  # a region the first frame did not show
    for fallback in (None, 2):
        page = open_page(url, "view=1:1" + (f"&fallback={fallback}" if fallback else ""))
        cw, ch = _canvas_size(page)
        page.requests.clear()
        page.evaluate("(v) => window.rtiViewer.setView(v)", target)
        got = _tile_requests(page.requests)
        shown = _covering(TOP, target["x"], target["y"], target["x"] + cw, target["y"] + ch)
        assert {t for t in got if t[1] == TOP} == shown
        coarse = [t for t in got if t[1] != TOP]
        if fallback is None:
            assert not coarse, "by default a pan asks for the visible tiles only"
        else:
            ancestors = {(p, TOP - 2, c >> 2, r >> 2) for p, _, c, r in shown}
            assert set(coarse) == ancestors
            assert max(got.index(t) for t in coarse) < min(got.index(t) for t in shown), "ancestors first"
        assert not page.errors
