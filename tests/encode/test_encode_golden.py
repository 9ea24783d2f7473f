"""Opt-in: our reader and renderer against relight's own C++ renders of its own bundles.

Needs the reference bundles of ``../shared/datasets/relight-bundles`` (or ``$RTIFLOW_DATASETS``);
skips with the reason when they are absent. Each bundle's ``golden/light_{0,1,2}.png`` is relight's
render (truncated to 8 bits) at the lights below, normalised; for ``demo`` only the 512×512 crop at
rows/cols 1100..1611 is kept. The mean absolute difference must stay within 1/255.
"""

import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from encode.bundle import read_bundle
from encode.render import render, to_uint8

GOLDEN_LIGHTS = [(0.0, 0.0, 1.0), (0.5, 0.3, 0.8), (-0.6, 0.2, 0.77)]
BUNDLES = ["rbf27", "bilinear18", "ycc1044", "ptm", "lptm", "hsh", "demo"]
DEMO_CROP = (slice(1100, 1612), slice(1100, 1612))


def bundles_root() -> Path:
    env = os.environ.get("RTIFLOW_DATASETS")
    datasets = Path(env) if env else Path(__file__).resolve().parents[2] / ".." / "shared" / "datasets"
    return datasets / "relight-bundles"


@pytest.fixture(scope="module", params=BUNDLES)
def reference(request):
    folder = bundles_root() / request.param
    if not (folder / "info.json").is_file():
        pytest.skip(f"relight reference bundle not found at {folder} (set RTIFLOW_DATASETS)")
    return request.param, folder, read_bundle(folder)


@pytest.mark.parametrize("index", range(3))
def test_render_matches_relight_within_one_level(reference, index):
    name, folder, bundle = reference
    if name == "demo":
        golden_path = folder / "golden" / f"light_{index}_crop1100_1100_512.png"
        region = DEMO_CROP
    else:
        golden_path = folder / "golden" / f"light_{index}.png"
        region = None
    golden = np.asarray(Image.open(golden_path).convert("RGB")).astype(np.int16)
    ours = to_uint8(render(bundle, GOLDEN_LIGHTS[index], region=region), truncate=True)
    diff = np.abs(ours.astype(np.int16) - golden)
    print(f"{name} light {index}: mean |diff| {diff.mean():.4f}, max {diff.max()}")
    assert ours.shape == golden.shape
    assert diff.mean() <= 1.0, f"{name} light {index}: mean |diff| {diff.mean():.3f} > 1/255"
    assert diff.max() <= 2, f"{name} light {index}: max |diff| {diff.max()}"
