"""The viewer for a first-time visitor, in the real Chromium: the lowest light, Fit, wheel zoom, the index.

The light never drops below the elevation the disc shows (the image would go dark there), by a
drag or by the arrow keys, "Fit"
fits the image into the area the toolbar leaves free, the wheel zooms in proportion to how far
it turned, about the pointer, and the site's index shows its thumbnails with the page.
"""

from __future__ import annotations

import math
import shutil

import pytest

from publish.site import publish_bundle

pytestmark = pytest.mark.browser

MIN_ELEVATION_DEG = 15  # publish/viewer/rti-input.js
NOTCH_LOG = 100 * 0.002  # one 100-pixel wheel notch: WHEEL_ZOOM.perPixel


@pytest.fixture(scope="module")
def viewer_url(bundle_factory, site, tmp_path_factory):
    source = bundle_factory("bilinear", "mrgb", 18, seed=5)
    bundle_dir = tmp_path_factory.mktemp("usability") / "bundle"
    shutil.copytree(source, bundle_dir)
    publish_bundle(bundle_dir, site[0], "usability", title="Usability")
    return f"{site[1]}usability/index.html"


def wait_for_scale(page, scale: float) -> None:
    """Wait, frame by frame, until the view's scale is ``scale`` (the page's CSP forbids eval)."""
    page.evaluate("""(target) => new Promise((done) => {
        const check = () => Math.abs(window.rtiViewer.getView().scale - target) < 1e-6 * target
            ? done() : requestAnimationFrame(check);
        check();
    })""", scale)


def view(page) -> dict:
    return page.evaluate("window.rtiViewer.frame().then(() => window.rtiViewer.getView())")


def test_a_drag_past_the_rim_keeps_the_lowest_light(viewer_url, page, goto_viewer):
    goto_viewer(page, viewer_url, query="view=fit")
    lowest = math.sin(math.radians(MIN_ELEVATION_DEG))
    box = page.locator("#rti-canvas").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + 3 * box["width"], cy, steps=3)
    page.mouse.up()
    x, y, z = page.evaluate("window.rtiViewer.frame()")
    assert z == pytest.approx(lowest, abs=1e-6) and x == pytest.approx(math.cos(math.radians(MIN_ELEVATION_DEG)), abs=1e-6)
    assert y == pytest.approx(0, abs=1e-6)
    # The disc: a drag there stops on the same ring, which the disc draws.
    svg = page.locator("#rti-light svg").bounding_box()
    page.mouse.move(svg["x"] + svg["width"] / 2, svg["y"] + svg["height"] / 2)
    page.mouse.down()
    page.mouse.move(svg["x"] + svg["width"] / 2, svg["y"] - 200, steps=2)  # far above the disc
    page.mouse.up()
    x, y, z = page.evaluate("window.rtiViewer.frame()")
    assert z == pytest.approx(lowest, abs=1e-6) and y > 0.96 and abs(x) < 1e-6
    ring = page.locator("#rti-light .rti-light-limit")
    assert float(ring.get_attribute("r")) == pytest.approx(44 * math.cos(math.radians(MIN_ELEVATION_DEG)), abs=1e-6)
    assert f"{MIN_ELEVATION_DEG}°" in ring.locator("title").text_content()
    dot = page.locator("#rti-light-dot")
    assert float(dot.get_attribute("cy")) == pytest.approx(50 - 44 * y, abs=1e-6)  # the dot sits on the ring
    assert page.errors == []


def test_arrow_keys_stop_at_the_lowest_light(viewer_url, page, goto_viewer):
    goto_viewer(page, viewer_url)
    lowest = math.radians(MIN_ELEVATION_DEG)
    page.keyboard.press("r")  # the light from straight above
    for _ in range(6):  # 0.2 a press: 1.2 to the left, past the rim
        page.keyboard.press("Shift+ArrowLeft")
        assert page.evaluate("window.rtiViewer.getLight()")[2] >= math.sin(lowest) - 1e-9
    x, y, z = page.evaluate("window.rtiViewer.frame()")
    assert x == pytest.approx(-math.cos(lowest), abs=1e-6) and abs(y) < 1e-6
    assert z == pytest.approx(math.sin(lowest), abs=1e-6)
    page.keyboard.press("ArrowDown")  # along the ring, not below it
    x, y, z = page.evaluate("window.rtiViewer.frame()")
    assert y < -0.04 and math.hypot(x, y) == pytest.approx(math.cos(lowest), abs=1e-6)
    assert z == pytest.approx(math.sin(lowest), abs=1e-6)
    page.keyboard.press("ArrowRight")  # inside the ring a nudge moves the light freely
    assert page.evaluate("window.rtiViewer.getLight()")[0] == pytest.approx(x + 0.05, abs=1e-6)
    assert page.errors == []


def test_fit_fits_the_image_above_the_toolbar(viewer_url, browser, goto_viewer):
    for width, height in ((900, 500), (480, 700), (360, 640)):  # wide, tall, a phone
        context = browser.new_context(viewport={"width": width, "height": height}, device_scale_factor=1)
        page = context.new_page()
        try:
            goto_viewer(page, viewer_url, query="view=fit")
            v = view(page)
            canvas = page.locator("#rti-canvas").bounding_box()
            toolbar = page.locator(".rti-toolbar").bounding_box()
            image_top = canvas["y"] - v["y"] * v["scale"]
            image_bottom = canvas["y"] + (120 - v["y"]) * v["scale"]
            image_left = canvas["x"] - v["x"] * v["scale"]
            image_right = canvas["x"] + (160 - v["x"]) * v["scale"]
            assert image_bottom <= toolbar["y"], (width, height, image_bottom, toolbar)
            assert image_top >= canvas["y"] and image_left >= canvas["x"] and image_right <= canvas["x"] + canvas["width"]
            # ... and fills it: the image touches two opposite sides of the free area, nearly.
            assert (image_right - image_left) / canvas["width"] > 0.9 or (image_bottom - image_top) / canvas["height"] > 0.9
        finally:
            context.close()


def test_the_wheel_zooms_in_proportion_and_about_the_pointer(viewer_url, page, goto_viewer):
    goto_viewer(page, viewer_url, query="view=fit")
    fit = view(page)
    box = page.locator("#rti-canvas").bounding_box()
    px, py = round(box["width"] * 0.3), round(box["height"] * 0.6)  # whole pixels, as mouse events have
    under = (fit["x"] + px / fit["scale"], fit["y"] + py / fit["scale"])
    page.mouse.move(box["x"] + px, box["y"] + py)
    for _ in range(6):
        page.mouse.wheel(0, -100)
    target = fit["scale"] * math.exp(6 * NOTCH_LOG)  # ×3.3 for six notches, not ×8
    wait_for_scale(page, target)
    zoomed = view(page)
    assert zoomed["x"] + px / zoomed["scale"] == pytest.approx(under[0], abs=0.05)
    assert zoomed["y"] + py / zoomed["scale"] == pytest.approx(under[1], abs=0.05)
    # One enormous wheel event (a page-mode wheel, a flung trackpad) zooms at most x1.5.
    before = zoomed["scale"]
    page.mouse.wheel(0, 5000)
    wait_for_scale(page, before / 1.5)
    assert page.errors == []


def test_the_index_shows_its_thumbnails_with_the_page(viewer_url, site, page):
    page.goto(site[1] + "index.html")  # waits for the load event
    images = page.evaluate("[...document.images].map(i => [i.loading, i.complete, i.naturalWidth])")
    # The first thumbnails (those a visitor sees at once) load with the page; a longer list may
    # load the rest lazily (the session's site holds every test's objects).
    first = images[:12]
    assert first and all(loading == "eager" and complete and w > 0 for loading, complete, w in first), images
