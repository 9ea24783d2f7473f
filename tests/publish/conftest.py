"""Shared fixtures of the publish tests: synthetic bundles of every type, one Chromium per session.

Bundles are built in memory with smooth random coefficient fields and a valid basis, quantised
with ``encode.quantise`` and written with ``encode.bundle.write_bundle`` (the format side's
writer), so the viewer is tested on exactly what rtiflow's encoder writes.
"""

from __future__ import annotations

import base64
import io
import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from encode.bundle import Bundle, BundleInfo, jpeg_count, write_bundle
from encode.quantise import coefficient_range, quantise_basis, quantise_planes, scale_bias

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
]
DATASETS = Path(os.environ.get("RTIFLOW_DATASETS", Path(__file__).resolve().parents[2] / ".." / "shared" / "datasets"))

#: (type, colorspace, nplanes or yccplanes) of every bundle the encoder writes.
CASES = [
    ("ptm", "rgb", 18),
    ("ptm", "rgb", 9),
    ("ptm", "lrgb", 9),
    ("ptm", "lrgb", 6),
    ("hsh", "rgb", 27),
    ("hsh", "rgb", 12),
    ("hsh", "lrgb", 12),
    ("sh", "rgb", 27),
    ("rbf", "mrgb", 18),
    ("rbf", "mycc", (6, 3, 3)),
    ("bilinear", "mrgb", 9),
    ("bilinear", "mycc", (10, 4, 4)),
]


def case_id(case) -> str:
    kind, space, planes = case
    return f"{kind}-{space}-{'-'.join(map(str, planes)) if isinstance(planes, tuple) else planes}"


def dome(count: int = 36) -> np.ndarray:
    """Unit lights on a spiral over the upper hemisphere."""
    i = np.arange(count) + 0.5
    z = 1 - 0.8 * i / count
    phi = i * np.pi * (3 - np.sqrt(5))
    r = np.sqrt(1 - z * z)
    return np.round(np.column_stack([r * np.cos(phi), r * np.sin(phi), z]), 3)


def smooth_fields(shape, count, *, amplitude, offset, seed, texture=0.0) -> np.ndarray:
    """``count`` smooth fields (sums of two low-frequency sines), plus optional fine texture."""
    height, width = shape
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float64)
    amp = np.broadcast_to(np.asarray(amplitude, float), (count,))
    off = np.broadcast_to(np.asarray(offset, float), (count,))
    out = np.empty((height, width, count))
    for p in range(count):
        field = np.zeros((height, width))
        for _ in range(2):
            fy, fx = rng.uniform(0.3, 2.0, 2)
            field += np.sin(2 * np.pi * (fx * cols / width + fy * rows / height) + rng.uniform(0, 2 * np.pi))
        out[..., p] = off[p] + amp[p] * field / 2
        if texture:
            out[..., p] += texture * amp[p] * rng.standard_normal((height, width))
    return out


def _quantise(coeffs):
    lo, hi = coefficient_range(coeffs.reshape(-1, coeffs.shape[-1]), quantile=1.0)
    scale, bias = scale_bias(lo, hi)
    planes = np.zeros(coeffs.shape[:2] + (3 * jpeg_count(coeffs.shape[-1]),), np.uint8)
    planes[..., : coeffs.shape[-1]] = quantise_planes(coeffs, scale, bias)
    return planes, scale, bias


def build_bundle(kind, space, planes, *, width=160, height=120, seed=0, texture=0.0) -> Bundle:
    """A bundle of the given type with smooth random planes and a valid basis."""
    shape = (height, width)
    lights = dome()
    common = dict(type=kind, colorspace=space, width=width, height=height, lights=lights)
    if space in ("rgb", "lrgb"):
        if space == "rgb":
            nterms = planes // 3
            first = {"ptm": 120.0, "hsh": 300.0, "sh": 260.0}[kind]
            amp = np.repeat([50.0] + [35.0] * (nterms - 1), 3)
            off = np.repeat([first] + [0.0] * (nterms - 1), 3)
            coeffs = smooth_fields(shape, planes, amplitude=amp, offset=off, seed=seed, texture=texture)
            q, scale, bias = _quantise(coeffs)
        else:
            nterms = planes - 3
            first = {"ptm": 200.0, "hsh": 480.0}[kind]
            base = np.clip(smooth_fields(shape, 3, amplitude=70.0, offset=150.0, seed=seed, texture=texture), 0, 255)
            lum = smooth_fields(shape, nterms, amplitude=[50.0] + [40.0] * (nterms - 1),
                                offset=[first] + [0.0] * (nterms - 1), seed=seed + 1, texture=texture)
            q, scale, bias = _quantise(np.concatenate([base, lum], axis=2))
            q[..., :3] = np.rint(base).astype(np.uint8)  # the base colour is stored raw
            scale[:3], bias[:3] = 1.0, 0.0
        return Bundle(BundleInfo(nplanes=planes, scale=scale, bias=bias, **common), q)
    rng = np.random.default_rng(seed + 7)
    ndim = lights.shape[0] if kind == "rbf" else 64
    if space == "mycc":
        ny, nc, _ = planes
        nplanes = ny + 2 * nc
        mean = np.column_stack([rng.uniform(70, 190, ndim), rng.uniform(5, 40, ndim), rng.uniform(5, 30, ndim)])
        vectors = np.zeros((nplanes, ndim, 3))
        for p in range(nplanes):
            vectors[p, :, p % 3 if p < 3 * nc else 0] = rng.normal(size=ndim)
    else:
        nplanes = planes
        mean = rng.uniform(50, 200, (ndim, 3))
        vectors = rng.normal(size=(nplanes, ndim, 3))
    vectors /= np.linalg.norm(vectors.reshape(nplanes, -1), axis=1)[:, None, None]
    basis, multipliers = quantise_basis(mean, vectors)
    coeffs = smooth_fields(shape, nplanes, amplitude=[320.0 / (1 + p) for p in range(nplanes)], offset=0.0,
                           seed=seed, texture=texture)
    q, scale, bias = _quantise(coeffs)
    info = BundleInfo(nplanes=nplanes, scale=scale, bias=bias, range=multipliers, basis=basis,
                      sigma=0.25 if kind == "rbf" else None, resolution=8 if kind == "bilinear" else None,
                      yccplanes=tuple(planes) if space == "mycc" else None, **common)
    return Bundle(info, q)


@pytest.fixture(scope="session")
def bundle_factory(tmp_path_factory):
    """Write (and cache) synthetic bundles: ``bundle_factory(kind, space, planes, **options)``."""
    root = tmp_path_factory.mktemp("bundles")
    made = {}

    def make(kind, space, planes, **options):
        key = (kind, space, planes, tuple(sorted(options.items())))
        if key not in made:
            name = f"{case_id((kind, space, planes))}-{len(made)}"
            made[key] = write_bundle(root / name, build_bundle(kind, space, planes, **options))
        return made[key]

    return make


# ------------------------------------------------------------------ browser


@pytest.fixture(scope="session")
def browser():
    """One headless Debian Chromium for the whole session (SwiftShader WebGL)."""
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: install Debian's chromium package (never `playwright install`)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield chromium
        chromium.close()


@pytest.fixture(scope="session")
def site(tmp_path_factory):
    """A site folder served on 127.0.0.1 for the session: ``(path, url)``."""
    from publish.server import serve_site

    folder = tmp_path_factory.mktemp("site")
    with serve_site(folder) as (_server, url):
        yield folder, url


@pytest.fixture
def page(browser):
    """A fresh page at device pixel ratio 1 that records console errors and dialogs."""
    context = browser.new_context(viewport={"width": 480, "height": 400}, device_scale_factor=1)
    tab = context.new_page()
    tab.errors = []
    tab.dialogs = []
    tab.on("pageerror", lambda exc: tab.errors.append(str(exc)))

    def on_dialog(dialog):
        tab.dialogs.append(dialog.message)
        dialog.dismiss()

    tab.on("dialog", on_dialog)
    yield tab
    context.close()


def canvas_pixels(tab, width=None, height=None) -> np.ndarray:
    """Read the viewer canvas exactly (toDataURL of a preserveDrawingBuffer context) as RGB floats."""
    data = tab.evaluate("document.getElementById('rti-canvas').toDataURL('image/png')")
    image = np.asarray(Image.open(io.BytesIO(base64.b64decode(data.split(",", 1)[1]))).convert("RGB"))
    return image[:height, :width].astype(np.float64)


def open_viewer(tab, url, *, query="view=1:1", timeout=30000):
    """Navigate to a viewer page and wait for its first complete frame."""
    tab.goto(f"{url}?{query}" if query else url)
    tab.wait_for_function("window.rtiViewer !== undefined", timeout=timeout)
    tab.evaluate("window.rtiViewer.ready")


def pytest_generate_tests(metafunc):
    if "bundle_case" in metafunc.fixturenames:
        metafunc.parametrize("bundle_case", CASES, ids=[case_id(c) for c in CASES])


@pytest.fixture
def read_canvas():
    """``read_canvas(page, width, height)``: the canvas pixels, RGB float64."""
    return canvas_pixels


@pytest.fixture
def goto_viewer():
    """``goto_viewer(page, url, query="view=1:1")``: navigate and wait for the first frame."""
    return open_viewer


@pytest.fixture
def datasets():
    """The shared datasets folder (tests using it skip when it is absent)."""
    return DATASETS
