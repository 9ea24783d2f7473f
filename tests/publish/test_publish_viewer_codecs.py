"""WebP and AVIF plane bundles in a real browser: the planes reach the shader as decoded, exactly.

A ``webp``/``avif`` bundle holds one greyscale image per coefficient plane (``plane_J_C``); the
viewer packs them into the same texture layers as relight's three-planes-per-JPEG layout. The
layers must come out as the greyscale images' bytes, and the relit image within 1/255 (mean) of
encode's reference renderer, as for JPEG planes.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from PIL import Image

from encode.bundle import read_bundle, write_bundle
from encode.render import render
from publish.site import publish_bundle

from .conftest import build_bundle

pytestmark = pytest.mark.browser

LIGHTS = [(0.0, 0.0, 1.0), (-0.6, -0.45, 0.5)]


@pytest.mark.parametrize("fmt", ["avif", "webp"])
def test_greyscale_planes_render_like_the_reference(fmt, site, page, goto_viewer, read_canvas, tmp_path):
    made = build_bundle("bilinear", "mrgb", 9, texture=0.5)
    info = dataclasses.replace(made.info, format=fmt, quality=90)
    bundle_dir = write_bundle(tmp_path / fmt, dataclasses.replace(made, info=info))
    assert sorted(p.name for p in bundle_dir.iterdir())[:3] == ["info.json", f"plane_0_0.{fmt}", f"plane_0_1.{fmt}"]
    bundle = read_bundle(bundle_dir)
    folder, url = site
    publish_bundle(bundle_dir, folder, f"codec-{fmt}")
    page_url = f"{url}codec-{fmt}/index.html"
    h, w = info.height, info.width
    for j in range(3):
        goto_viewer(page, page_url, query=f"view=1:1&mode=layer:{j}")
        expected = np.stack([np.asarray(Image.open(bundle_dir / f"plane_{j}_{c}.{fmt}").convert("RGB"))[..., 0]
                             for c in range(3)], axis=2)
        np.testing.assert_array_equal(read_canvas(page, w, h), expected)
        np.testing.assert_array_equal(expected, bundle.planes[..., 3 * j : 3 * j + 3])
    for light in LIGHTS:
        goto_viewer(page, page_url, query="view=1:1&light={:g},{:g},{:g}".format(*light))
        got, ref = read_canvas(page, w, h), np.clip(render(bundle, light), 0, 255)
        diff = np.abs(got - ref)
        assert diff.mean() <= 1.0 and diff.max() <= 4.0, f"{fmt} at {light}: mean {diff.mean():.3f}, max {diff.max():.1f}"
        assert ref.std() > 5, "the test bundle should render an image, not a flat field"
    assert not page.errors
