"""Viewer controls in the browser: drag the light, the light widget, zoom, pan, fit, normals, panel."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from PIL import Image

from encode.bundle import read_bundle
from encode.render import render
from publish.site import publish_bundle

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def viewer_url(bundle_factory, site, tmp_path_factory):
    """A bilinear bundle with a normals image and metadata, published once for these tests."""
    source = bundle_factory("bilinear", "mrgb", 18, seed=11)
    bundle_dir = tmp_path_factory.mktemp("controls") / "bundle"
    shutil.copytree(source, bundle_dir)
    rows, cols = np.mgrid[0:120, 0:160]
    normals = np.stack([cols * 255 // 159, rows * 255 // 119, np.full_like(rows, 200)], axis=-1).astype(np.uint8)
    Image.fromarray(normals).save(bundle_dir / "normals.png")
    meta = {"object": "Gold stater", "institution": "Museo Civico", "licence": "CC BY 4.0",
            "capture_date": "2024-05-03", "creator": "Lab team", "inventory": "INV 1234"}
    publish_bundle(bundle_dir, site[0], "controls", title="Stater of Philip II", metadata=meta)
    return f"{site[1]}controls/index.html", bundle_dir, normals


def _canvas_box(page):
    return page.locator("#rti-canvas").bounding_box()


def test_drag_moves_the_light_with_the_pointer(viewer_url, page, goto_viewer, read_canvas):
    url, bundle_dir, _ = viewer_url
    goto_viewer(page, url, query="view=1:1")
    box = _canvas_box(page)
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    radius = min(box["width"], box["height"]) / 2
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + 0.3 * radius, cy - 0.2 * radius, steps=4)
    page.mouse.move(cx + 0.6 * radius, cy + 0.4 * radius, steps=6)  # right and down
    page.mouse.up()
    light = page.evaluate("window.rtiViewer.frame()")
    x, y, z = light
    assert x == pytest.approx(0.6, abs=0.02) and y == pytest.approx(-0.4, abs=0.02)
    assert z == pytest.approx(np.sqrt(1 - 0.36 - 0.16), abs=0.02)
    # The frame shows that light.
    bundle = read_bundle(bundle_dir)
    got = read_canvas(page, 160, 120)
    assert np.abs(got - np.clip(render(bundle, light), 0, 255)).mean() <= 1.0
    # The widget's dot follows: right of and below its centre.
    dot = page.locator("#rti-light-dot")
    assert float(dot.get_attribute("cx")) == pytest.approx(50 + 44 * x, abs=0.01)
    assert float(dot.get_attribute("cy")) == pytest.approx(50 - 44 * y, abs=0.01)
    # Dragging past the rim keeps the light at the lowest elevation, 15° (rti-input.js).
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx - 3 * radius, cy, steps=3)
    page.mouse.up()
    x, y, z = page.evaluate("window.rtiViewer.frame()")
    lowest = np.radians(15)
    assert x == pytest.approx(-np.cos(lowest), abs=1e-6) and abs(y) < 1e-6
    assert z == pytest.approx(np.sin(lowest), abs=1e-6)


def test_light_widget_sets_the_light(viewer_url, page, goto_viewer):
    url, _, _ = viewer_url
    goto_viewer(page, url)
    svg = page.locator("#rti-light svg").bounding_box()
    r = svg["width"] * 0.44
    page.mouse.click(svg["x"] + svg["width"] / 2 - 0.5 * r, svg["y"] + svg["height"] / 2 - 0.5 * r)
    x, y, z = page.evaluate("window.rtiViewer.frame()")
    assert x == pytest.approx(-0.5, abs=0.03) and y == pytest.approx(0.5, abs=0.03)
    assert page.locator("#rti-light").get_attribute("aria-valuetext").startswith("light from the upper left")
    page.keyboard.press("ArrowRight")
    assert page.evaluate("window.rtiViewer.getLight()")[0] == pytest.approx(x + 0.05, abs=1e-6)


def test_wheel_zooms_about_the_pointer_and_shift_drag_pans(viewer_url, page, goto_viewer):
    url, _, _ = viewer_url
    goto_viewer(page, url, query="")  # fit to window
    view = page.evaluate("window.rtiViewer.getView()")
    box = _canvas_box(page)
    cw, ch = page.evaluate("[document.getElementById('rti-canvas').width, document.getElementById('rti-canvas').height]")
    assert view["mode"] == "fit"
    assert view["scale"] == pytest.approx(0.96 * min(cw / 160, ch / 120), rel=1e-6)
    px, py = int(0.6 * cw), int(0.7 * ch)  # canvas pixels, clear of the mode panel (top left)
    under = (view["x"] + px / view["scale"], view["y"] + py / view["scale"])
    page.mouse.move(box["x"] + px, box["y"] + py)
    page.mouse.wheel(0, -300)
    # The wheel's zoom lands on the next animation frame: wait for it there (wait_for_function's
    # string predicates are eval'd, which the page's Content-Security-Policy forbids).
    _wait_in_page(page, f"window.rtiViewer.getView().scale > {view['scale'] * 1.2}")
    zoomed = page.evaluate("window.rtiViewer.frame().then(() => window.rtiViewer.getView())")
    assert zoomed["x"] + px / zoomed["scale"] == pytest.approx(under[0], abs=0.1)
    assert zoomed["y"] + py / zoomed["scale"] == pytest.approx(under[1], abs=0.1)
    light = page.evaluate("window.rtiViewer.getLight()")
    page.keyboard.down("Shift")
    page.mouse.move(box["x"] + 200, box["y"] + 150)
    page.mouse.down()
    page.mouse.move(box["x"] + 240, box["y"] + 130, steps=4)
    page.mouse.up()
    page.keyboard.up("Shift")
    panned = page.evaluate("window.rtiViewer.frame().then(() => window.rtiViewer.getView())")
    assert (panned["x"] - zoomed["x"]) * zoomed["scale"] == pytest.approx(-40, abs=1e-6)
    assert (panned["y"] - zoomed["y"]) * zoomed["scale"] == pytest.approx(20, abs=1e-6)
    assert page.evaluate("window.rtiViewer.getLight()") == light, "panning must not move the light"
    page.click("#rti-fit")
    assert page.evaluate("window.rtiViewer.frame().then(() => window.rtiViewer.getView())")["scale"] == pytest.approx(view["scale"])


def test_normals_view_shows_the_normals_image(viewer_url, page, goto_viewer, read_canvas):
    url, _, normals = viewer_url
    goto_viewer(page, url, query="view=1:1")
    button = page.locator("#rti-normals")
    assert button.is_visible()
    button.click()
    page.evaluate("window.rtiViewer.frame()")
    assert button.get_attribute("aria-pressed") == "true"
    np.testing.assert_array_equal(read_canvas(page, 160, 120), normals)


def test_metadata_panel_shows_the_fields_as_text(viewer_url, page, goto_viewer):
    url, _, _ = viewer_url
    goto_viewer(page, url)
    assert page.locator("#rti-title").text_content() == "Stater of Philip II"
    assert page.title() == "Stater of Philip II — relightable image"
    assert page.locator("#rti-subtitle").text_content() == "Gold stater · Museo Civico"
    assert not page.locator("#rti-info").is_visible()
    page.click("#rti-info-button")
    assert page.locator("#rti-info").is_visible()
    terms = page.locator("#rti-meta dt").all_text_contents()
    values = page.locator("#rti-meta dd").all_text_contents()
    assert dict(zip(terms, values)) == {
        "Object": "Gold stater", "Institution": "Museo Civico", "Creator": "Lab team",
        "Captured": "2024-05-03", "Licence": "CC BY 4.0", "inventory": "INV 1234",
    }
    tech = dict(zip(page.locator("#rti-tech dt").all_text_contents(), page.locator("#rti-tech dd").all_text_contents()))
    assert tech["Encoding"] == "Bilinear · MRGB · 18 planes" and tech["Size"] == "160 × 120 px"


def _wait_in_page(page, condition: str, frames: int = 3000) -> None:
    """Wait, frame by frame, until ``condition`` (JavaScript) holds in the page; fail after ``frames`` frames.

    Playwright's ``wait_for_function`` compiles string predicates with ``eval``, which the page's
    Content-Security-Policy forbids; ``evaluate`` runs this loop without it.
    """
    held = page.evaluate(f"""(frames) => new Promise((done) => {{
        let left = frames;
        const holds = () => {{ try {{ return Boolean({condition}); }} catch (e) {{ return false; }} }};
        const check = () => (holds() ? done(true) : --left <= 0 ? done(false) : requestAnimationFrame(check));
        check();
    }})""", frames)
    assert held, f"{condition} did not hold within {frames} frames"


def test_touch_moves_the_light_and_pinch_zooms(viewer_url, browser):
    url, _, _ = viewer_url
    context = browser.new_context(viewport={"width": 480, "height": 400}, device_scale_factor=1, has_touch=True)
    page = context.new_page()
    page.goto(url)
    _wait_in_page(page, "window.rtiViewer !== undefined")
    page.evaluate("window.rtiViewer.ready")
    cdp = context.new_cdp_session(page)
    box = page.locator("#rti-canvas").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    radius = min(box["width"], box["height"]) / 2

    def touch(kind, *points):
        cdp.send("Input.dispatchTouchEvent", {
            "type": kind, "touchPoints": [{"x": x, "y": y, "id": i} for i, (x, y) in enumerate(points)]})

    # The image's centre is the viewer's, not a panel's (the mode panel is one row on a phone).
    assert page.evaluate(f"document.elementFromPoint({cx}, {cy}).id") == "rti-canvas"
    touch("touchStart", (cx, cy))
    touch("touchMove", (cx - 0.25 * radius, cy - 0.25 * radius))
    touch("touchMove", (cx - 0.5 * radius, cy - 0.3 * radius))
    touch("touchEnd")
    x, y, _ = page.evaluate("window.rtiViewer.frame()")
    assert x == pytest.approx(-0.5, abs=0.03) and y == pytest.approx(0.3, abs=0.03)
    before = page.evaluate("window.rtiViewer.getView()")
    touch("touchStart", (cx - 40, cy), (cx + 40, cy))
    touch("touchMove", (cx - 60, cy), (cx + 60, cy))
    touch("touchMove", (cx - 80, cy), (cx + 80, cy))
    touch("touchEnd")
    after = page.evaluate("window.rtiViewer.frame().then(() => window.rtiViewer.getView())")
    assert after["scale"] == pytest.approx(2 * before["scale"], rel=0.05)
    assert page.evaluate("window.rtiViewer.getLight()")[:2] == pytest.approx([x, y]), "a pinch must not move the light"
    context.close()
