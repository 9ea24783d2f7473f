"""The viewer in a real browser (Debian Chromium, SwiftShader WebGL) against encode's renderer."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from PIL import Image

from encode.bundle import read_bundle
from encode.render import render
from publish.site import publish_bundle

pytestmark = pytest.mark.browser

LIGHTS = [(0.0, 0.0, 1.0), (0.5, 0.3, 0.8), (-0.6, -0.45, 0.5)]


def _publish(bundle_dir, site, object_id, **options):
    folder, url = site
    result = publish_bundle(bundle_dir, folder, object_id, **options)
    return result, f"{url}{object_id}/"


def _compare(got, ref):
    diff = np.abs(got - np.clip(ref, 0, 255))
    return diff.mean(), diff.max()


def test_every_type_matches_the_reference_renderer(bundle_case, bundle_factory, site, page, goto_viewer, read_canvas):
    kind, space, planes = bundle_case
    bundle_dir = bundle_factory(kind, space, planes)
    bundle = read_bundle(bundle_dir)
    _, url = _publish(bundle_dir, site, f"pix-{bundle_dir.name}")
    goto_viewer(page, url + "index.html")
    h, w = bundle.info.height, bundle.info.width
    frames = []
    for light in LIGHTS:
        page.evaluate("l => window.rtiViewer.setLight(...l)", list(light))
        got = read_canvas(page, w, h)
        ref = render(bundle, light)
        mean, worst = _compare(got, ref)
        assert got.shape == (h, w, 3)
        assert mean <= 1.0 and worst <= 4.0, f"{kind}/{space} at {light}: mean {mean:.3f}, max {worst:.1f} (/255)"
        # The comparison must be about an image, not about a clamped or flat field.
        inside = np.mean((ref > 0.5) & (ref < 254.5))
        assert inside > 0.6 and ref.std() > 5, f"test bundle renders mostly clamped at {light}"
        frames.append(got)
    assert np.abs(frames[0] - frames[2]).mean() > 2, "the light did not change the image"
    assert not page.errors


def test_rbf_uses_sigma_by_default_and_adaptive_on_request(bundle_factory, site, page, goto_viewer, read_canvas):
    bundle_dir = bundle_factory("rbf", "mrgb", 9)
    bundle = read_bundle(bundle_dir)
    _, url = _publish(bundle_dir, site, "rbf-kernels")
    light = (0.35, -0.2, 0.9)
    h, w = bundle.info.height, bundle.info.width
    sigma = render(bundle, light)
    adaptive = render(bundle, light, rbf_kernel="adaptive")
    assert np.abs(np.clip(sigma, 0, 255) - np.clip(adaptive, 0, 255)).mean() > 2, "kernels must differ here"
    goto_viewer(page, url + "index.html", query="view=1:1&light=0.35,-0.2,0.9")
    assert _compare(read_canvas(page, w, h), sigma)[0] <= 1.0
    goto_viewer(page, url + "index.html", query="view=1:1&light=0.35,-0.2,0.9&rbf=adaptive")
    assert _compare(read_canvas(page, w, h), adaptive)[0] <= 1.0


def _icc_linear_srgb() -> bytes:
    """A minimal ICC v2 display profile: sRGB primaries (D50-adapted), gamma 1.0 curves."""
    import struct

    def s15(v):
        return struct.pack(">i", round(v * 65536))

    def xyz(x, y, z):
        return b"XYZ " + b"\0" * 4 + s15(x) + s15(y) + s15(z)

    desc_text = b"linear sRGB test\0"
    desc = b"desc" + b"\0" * 4 + struct.pack(">I", len(desc_text)) + desc_text + b"\0" * (4 + 4 + 2 + 1 + 67)
    curve = b"curv" + b"\0" * 4 + struct.pack(">I", 1) + struct.pack(">H", 256) + b"\0\0"  # gamma 1.0
    tags = [
        (b"desc", desc), (b"wtpt", xyz(0.9642, 1.0, 0.8249)), (b"cprt", b"text\0\0\0\0none\0\0\0\0"),
        (b"rXYZ", xyz(0.4361, 0.2225, 0.0139)), (b"gXYZ", xyz(0.3851, 0.7169, 0.0971)),
        (b"bXYZ", xyz(0.1431, 0.0606, 0.7141)), (b"rTRC", curve), (b"gTRC", curve), (b"bTRC", curve),
    ]
    offset = 128 + 4 + 12 * len(tags)
    table, data = b"", b""
    for sig, body in tags:
        while (offset + len(data)) % 4:
            data += b"\0"
        table += sig + struct.pack(">II", offset + len(data), len(body))
        data += body
    size = offset + len(data)
    header = (struct.pack(">I", size) + b"none" + bytes([2, 0x10, 0, 0]) + b"mntrRGB XYZ " + b"\0" * 12
              + b"acsp" + b"\0" * 28 + s15(0.9642) + s15(1.0) + s15(0.8249) + b"\0" * 48)
    assert len(header) == 128
    return header + struct.pack(">I", len(tags)) + table + data


def test_planes_reach_the_shader_as_decoded_bytes(bundle_factory, site, page, goto_viewer, read_canvas, tmp_path):
    """No colour management: a plane with an ICC profile is used as its raw decoded bytes."""
    source = bundle_factory("bilinear", "mrgb", 9)
    bundle_dir = tmp_path / "icc"
    shutil.copytree(source, bundle_dir)
    profile = _icc_linear_srgb()
    with Image.open(source / "plane_1.jpg") as plane:
        plane.load()
        plane.save(bundle_dir / "plane_1.jpg", format="JPEG", quality=95, subsampling=0, icc_profile=profile)
    _, url = _publish(bundle_dir, site, "icc-plane")
    raw = np.asarray(Image.open(bundle_dir / "plane_1.jpg").convert("RGB")).astype(float)
    h, w = raw.shape[:2]
    # The profile is live: an <img> drawn into a 2D canvas is colour-converted by the browser.
    goto_viewer(page, url + "index.html", query="view=1:1&mode=layer:1")
    managed = np.array(page.evaluate(
        """async (src) => { const img = new Image(); img.src = src; await img.decode();
        const c = document.createElement('canvas'); c.width = img.width; c.height = img.height;
        const g = c.getContext('2d'); g.drawImage(img, 0, 0);
        return Array.from(g.getImageData(0, 0, img.width, img.height).data); }""",
        url + "plane_1.jpg"), dtype=float).reshape(h, w, 4)[..., :3]
    assert np.abs(managed - raw).mean() > 5, "the test profile should change colour-managed pixels"
    np.testing.assert_array_equal(read_canvas(page, w, h), raw)
    for j in (0, 2):
        goto_viewer(page, url + "index.html", query=f"view=1:1&mode=layer:{j}")
        np.testing.assert_array_equal(read_canvas(page, w, h), np.asarray(Image.open(bundle_dir / f"plane_{j}.jpg").convert("RGB")))
    bundle = read_bundle(bundle_dir)
    goto_viewer(page, url + "index.html", query="view=1:1&light=0.2,0.5,0.8")
    assert _compare(read_canvas(page, w, h), render(bundle, (0.2, 0.5, 0.8)))[0] <= 1.0


def test_viewer_opens_a_plain_bundle_folder(bundle_factory, site, page, goto_viewer, read_canvas):
    """Without publish: the viewer's files beside a bundle folder, ?bundle= naming it."""
    from publish.assets import copy_viewer

    folder, url = site
    plain = folder / "plain"
    plain.mkdir()
    copy_viewer(plain)
    source = bundle_factory("bilinear", "mycc", (10, 4, 4))
    shutil.copytree(source, plain / "coin")
    bundle = read_bundle(source)
    goto_viewer(page, f"{url}plain/index.html", query="bundle=coin/&view=1:1&light=-0.3,0.6,0.7")
    assert _compare(read_canvas(page, 160, 120), render(bundle, (-0.3, 0.6, 0.7)))[0] <= 1.0
    page.goto(f"{url}plain/index.html?bundle=http://example.org/coin/")
    message = page.evaluate("window.rtiViewer.ready.then(() => 'resolved', e => e.message)")
    assert "only read from this site" in message


def test_browser_decodes_planes_like_pillow(bundle_factory, site, page, goto_viewer, read_canvas):
    """Plane JPEGs (YCbCr 4:4:4 for rgb types, RGB for the others) decode to the same bytes."""
    for kind, space, planes in (("ptm", "rgb", 9), ("rbf", "mycc", (6, 3, 3))):
        bundle_dir = bundle_factory(kind, space, planes)
        _, url = _publish(bundle_dir, site, f"decode-{kind}-{space}")
        for j in range(3):
            goto_viewer(page, url + "index.html", query=f"view=1:1&mode=layer:{j}")
            expected = np.asarray(Image.open(bundle_dir / f"plane_{j}.jpg").convert("RGB"))
            np.testing.assert_array_equal(read_canvas(page, 160, 120), expected)


def test_missing_plane_is_reported_by_url(bundle_factory, site, page):
    result, url = _publish(bundle_factory("ptm", "rgb", 18), site, "missing-plane")
    (result.version_dir / "plane_4.jpg").unlink()  # damage the published copy
    page.goto(url + "index.html")
    page.wait_for_function("window.rtiViewer !== undefined")
    message = page.evaluate("window.rtiViewer.ready.then(() => 'resolved', e => e.message)")
    assert "plane_4.jpg" in message and "404" in message
    box = page.locator("#rti-error")
    assert box.is_visible()
    assert "plane_4.jpg" in box.text_content()


def test_light_parameter_sets_the_first_frame(bundle_factory, site, page, goto_viewer, read_canvas):
    bundle_dir = bundle_factory("hsh", "rgb", 27)
    bundle = read_bundle(bundle_dir)
    _, url = _publish(bundle_dir, site, "light-param")
    goto_viewer(page, url + "index.html", query="light=1,0.6,1.6&view=1:1")
    light = np.array(page.evaluate("window.rtiViewer.getLight()"))
    np.testing.assert_allclose(light, np.array([1, 0.6, 1.6]) / np.linalg.norm([1, 0.6, 1.6]), atol=1e-9)
    h, w = bundle.info.height, bundle.info.width
    assert _compare(read_canvas(page, w, h), render(bundle, (1, 0.6, 1.6)))[0] <= 1.0


def test_frames_are_drawn_on_demand_only(bundle_factory, site, page, goto_viewer):
    _, url = _publish(bundle_factory("ptm", "lrgb", 9), site, "on-demand")
    goto_viewer(page, url + "index.html")
    page.wait_for_timeout(400)
    before = page.evaluate("window.rtiViewer.stats.draws")
    page.wait_for_timeout(600)
    assert page.evaluate("window.rtiViewer.stats.draws") == before, "the viewer keeps redrawing while idle"
    page.evaluate("window.rtiViewer.setLight(0.3, 0.3, 0.9)")
    after = page.evaluate("window.rtiViewer.stats.draws")
    assert 1 <= after - before <= 2
