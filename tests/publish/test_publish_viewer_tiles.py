"""A tiled (DeepZoom) bundle in the browser: only the visible tiles of the right level load."""

from __future__ import annotations

import re

import numpy as np
import pytest
from PIL import Image

from encode.bundle import Bundle, read_info
from encode.render import render
from publish.site import publish_bundle
from publish.tiles import deepzoom_levels

pytestmark = pytest.mark.browser

TILE = re.compile(r"/plane_(\d+)_files/(\d+)/(\d+)_(\d+)\.jpg$")
WIDTH, HEIGHT = 1100, 700


@pytest.fixture(scope="module")
def tiled(bundle_factory, site):
    bundle_dir = bundle_factory("bilinear", "mrgb", 9, width=WIDTH, height=HEIGHT, seed=3, texture=0.05)
    folder, url = site
    result = publish_bundle(bundle_dir, folder, "tiled", tiles=True, tile_size=256)
    assert result.tiled and result.manifest["layout"] == "deepzoom"
    return result, f"{url}tiled/index.html", bundle_dir, folder


def _expected(level, x0, y0, x1, y1, planes=3):
    """Tiles (plane, level, col, row) of ``level`` covering the image box [x0, x1) × [y0, y1)."""
    levels = deepzoom_levels(WIDTH, HEIGHT, 256)
    w, h, cols, rows = levels[level]
    factor = 2 ** (len(levels) - 1 - level)
    c0, c1 = int(x0 // factor // 256), min(cols - 1, int(np.ceil(min(x1, WIDTH) / factor / 256)) - 1)
    r0, r1 = int(y0 // factor // 256), min(rows - 1, int(np.ceil(min(y1, HEIGHT) / factor / 256)) - 1)
    return {(p, level, c, r) for p in range(planes) for c in range(c0, c1 + 1) for r in range(r0, r1 + 1)}


def _tiles(urls):
    out = set()
    for url in urls:
        match = TILE.search(url)
        if match:
            out.add(tuple(int(v) for v in match.groups()))
    return out


def test_viewer_loads_only_visible_tiles_of_the_right_level(tiled, browser, read_canvas):
    result, url, bundle_dir, site_folder = tiled
    context = browser.new_context(viewport={"width": 640, "height": 480}, device_scale_factor=1)
    page = context.new_page()
    requests = []
    page.on("request", lambda r: requests.append(r.url))
    page.goto(url + "?view=1:1&light=0.3,0.4,0.85")
    page.wait_for_function("window.rtiViewer !== undefined")
    page.evaluate("window.rtiViewer.ready")
    cw, ch = page.evaluate("[document.getElementById('rti-canvas').width, document.getElementById('rti-canvas').height]")
    top = len(deepzoom_levels(WIDTH, HEIGHT, 256)) - 1
    first = _tiles(requests)
    assert len(first) >= 3 * 4 and {t[1] for t in first} == {top}
    assert first == _expected(top, 0, 0, cw, ch), "1:1 view must load exactly the full-resolution tiles it shows"

    # Pixels: the canvas equals the reference renderer on the planes as the tiles hold them.
    info = read_info(result.version_dir)
    planes = np.zeros((HEIGHT, WIDTH, 9), np.uint8)
    for j in range(3):
        for col in range(5):
            for row in range(3):
                tile = np.asarray(Image.open(result.version_dir / f"plane_{j}_files/{top}/{col}_{row}.jpg").convert("RGB"))
                planes[row * 256 : row * 256 + tile.shape[0], col * 256 : col * 256 + tile.shape[1], 3 * j : 3 * j + 3] = tile
    ref = np.clip(render(Bundle(info, planes), (0.3, 0.4, 0.85)), 0, 255)[:ch, :cw]
    got = read_canvas(page, cw, ch)[: ref.shape[0], : ref.shape[1]]
    diff = np.abs(got - ref)
    assert diff.mean() <= 1.0 and diff.max() <= 4.0, (diff.mean(), diff.max())

    # Zoomed out to half size: the whole image at the level below, nothing else.
    requests.clear()
    page.evaluate("window.rtiViewer.setView({scale: 0.5, x: 0, y: 0})")
    assert _tiles(requests) == _expected(top - 1, 0, 0, WIDTH, HEIGHT)

    # Zoomed in on the lower right: only the full-resolution tiles not loaded yet.
    requests.clear()
    page.evaluate("window.rtiViewer.setView({scale: 2, x: 700, y: 400})")
    shown = _expected(top, 700, 400, 700 + cw / 2, 400 + ch / 2)
    assert shown - first
    assert _tiles(requests) == shown - first
    assert page.evaluate("window.rtiViewer.getView().scale") == 2

    # One page stays on one version: after a newer publication, new tiles still come from the
    # version the page started with (kept by --keep), never mixed with the new one.
    assert all("/_versions/tiled/v0001/" in u for u in requests if TILE.search(u))
    newer = publish_bundle(bundle_dir, site_folder, "tiled", tiles=True, tile_size=256)
    assert newer.version == "v0002"
    requests.clear()
    page.evaluate("window.rtiViewer.setView({scale: 1, x: 0, y: 300})")
    fresh = [u for u in requests if TILE.search(u)]
    assert fresh and all("/_versions/tiled/v0001/" in u for u in fresh)
    context.close()
