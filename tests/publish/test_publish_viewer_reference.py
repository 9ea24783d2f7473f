"""The reference tool's own bundles open in the viewer and match its renders (opt-in: needs datasets).

``../shared/datasets/relight-bundles`` holds bundles written by relight's encoder and relight's
C++ renders of them (``golden/light_N.png``, truncated, at three lights). They are published
here (legacy ``materials.bin`` bases are put inline) and compared in the browser with
``encode.render`` and with the goldens.
"""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from encode.bundle import read_bundle
from encode.render import render
from publish.site import publish_bundle

pytestmark = pytest.mark.browser

GOLDEN_LIGHTS = [(0.0, 0.0, 1.0), (0.5, 0.3, 0.8), (-0.6, 0.2, 0.77)]
NAMES = ["rbf27", "bilinear18", "ycc1044", "ptm", "lptm", "hsh", "demo"]


@pytest.mark.parametrize("name", NAMES)
def test_reference_bundle_matches_relight(name, datasets, site, browser, read_canvas):
    source = datasets / "relight-bundles" / name
    if not (source / "info.json").is_file():
        pytest.skip(f"reference bundles not available ({source} is missing; see shared/datasets/README.md)")
    folder, url = site
    result = publish_bundle(source, folder, f"relight-{name}")
    assert result.manifest["type"] in ("ptm", "hsh", "rbf", "bilinear")
    bundle = read_bundle(source)
    crop = name == "demo"
    context = browser.new_context(viewport={"width": 560, "height": 640}, device_scale_factor=1)
    page = context.new_page()
    page.goto(f"{url}relight-{name}/index.html?view=1:1")
    page.wait_for_function("window.rtiViewer !== undefined")
    page.evaluate("window.rtiViewer.ready", )
    if crop:
        page.evaluate("window.rtiViewer.setView({scale: 1, x: 1100, y: 1100})")
    region = (slice(1100, 1612), slice(1100, 1612)) if crop else None
    for index, light in enumerate(GOLDEN_LIGHTS):
        page.evaluate("l => window.rtiViewer.setLight(...l)", list(light))
        got = read_canvas(page, 512, 512)
        ref = np.clip(render(bundle, light, region=region), 0, 255)
        diff = np.abs(got - ref)
        assert diff.mean() <= 1.0 and diff.max() <= 4.0, f"{name} light {index}: {diff.mean():.3f} / {diff.max():.0f}"
        golden_name = f"light_{index}_crop1100_1100_512.png" if crop else f"light_{index}.png"
        golden = np.asarray(Image.open(source / "golden" / golden_name).convert("RGB")).astype(float)
        gdiff = np.abs(got - golden)
        assert gdiff.mean() <= 1.0, f"{name} light {index} vs relight: mean {gdiff.mean():.3f}"
    context.close()
