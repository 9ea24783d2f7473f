"""The viewer's rendering modes in a real browser against numpy references of the same formulas.

Each mode (docs/viewer.md "Rendering modes") is computed here from the bundle's planes
(``encode.render.render`` for the relit colour) and its normals image, and compared with the
canvas at 1:1 (one canvas pixel per image pixel). Bundles are 128 × 128 so that the normals'
mip chain (used by unsharp masking) is a plain 2 × 2 box pyramid.
"""

from __future__ import annotations

import numpy as np
import pytest

from encode.bundle import Bundle, BundleInfo, read_bundle, write_bundle
from encode.render import render
from publish.site import publish_bundle

from .conftest import _quantise, build_bundle, dome

pytestmark = pytest.mark.browser

SIZE = 128
LIGHTS = [(0.5, 0.3, 0.8), (-0.6, -0.45, 0.5)]


def surface_normals(size=SIZE, seed=3):
    """Unit normals of a height field with broad bumps and fine ridges, (n + 1)/2 as uint8."""
    y, x = np.mgrid[0:size, 0:size].astype(float)
    rng = np.random.default_rng(seed)
    z = 9 * np.exp(-((x - 40) ** 2 + (y - 70) ** 2) / 600) - 7 * np.exp(-((x - 95) ** 2 + (y - 35) ** 2) / 300)
    z += 1.2 * np.sin(2 * np.pi * x / 9 + 0.5) * np.cos(2 * np.pi * y / 13)
    z += 0.3 * rng.standard_normal((size, size))
    gy, gx = np.gradient(z)
    n = np.dstack([-gx, gy, np.ones_like(z)])  # image rows go down, the .lp y axis goes up
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    return np.rint((n + 1) / 2 * 255).astype(np.uint8)


def unit(v, fallback=(0.0, 0.0, 1.0)):
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(length > 1e-6, v / np.maximum(length, 1e-12), np.asarray(fallback))


def decode_normals(u8):
    return unit(u8.astype(float) / 255 * 2 - 1)


def ptm_bundle(space, normals_u8):
    """A second-degree PTM whose luminance peaks near each pixel's normal (a Lambertian-like fit)."""
    n = decode_normals(normals_u8)
    y, x = np.mgrid[0:SIZE, 0:SIZE].astype(float)
    albedo = np.dstack([150 + 60 * np.sin(x / 17), 140 + 50 * np.cos(y / 21), 120 + 40 * np.sin((x + y) / 25)])
    shape = np.stack([n[..., 2], n[..., 0], n[..., 1], -0.5 * n[..., 2], 0.15 * np.sin(x / 11), -0.45 * n[..., 2]], axis=-1)
    common = dict(type="ptm", width=SIZE, height=SIZE, lights=dome())
    if space == "rgb":
        coeffs = (shape[..., :, None] * albedo[..., None, :]).reshape(SIZE, SIZE, 18)
        q, scale, bias = _quantise(coeffs)
        info = BundleInfo(colorspace="rgb", nplanes=18, scale=scale, bias=bias, **common)
    else:
        q, scale, bias = _quantise(np.concatenate([albedo, 230 * shape], axis=2))
        q[..., :3] = np.rint(albedo).astype(np.uint8)
        scale[:3], bias[:3] = 1.0, 0.0
        info = BundleInfo(colorspace="lrgb", nplanes=9, scale=scale, bias=bias, **common)
    return Bundle(info, q, normals_u8)


@pytest.fixture(scope="module")
def bundles(site, tmp_path_factory):
    """Published bundles: {name: (url, Bundle as read back)}."""
    folder, url = site
    root = tmp_path_factory.mktemp("mode-bundles")
    normals = surface_normals()
    made = {}
    plain = build_bundle("bilinear", "mrgb", 9, width=SIZE, height=SIZE)
    specs = {
        "bilinear": Bundle(plain.info, plain.planes, normals),
        "bare": plain,
        "ptm-rgb": ptm_bundle("rgb", normals),
        "ptm-lrgb": ptm_bundle("lrgb", normals),
    }
    for name, bundle in specs.items():
        path = write_bundle(root / name, bundle)
        publish_bundle(path, folder, f"modes-{name}")
        made[name] = (f"{url}modes-{name}/index.html", read_bundle(path))
    assert made["bilinear"][1].normals is not None and made["bare"][1].normals is None
    return made


def relit(bundle, light):
    return np.clip(render(bundle, light).astype(np.float64) / 255, 0, 1)


def check(got, ref, what, *, mean_max=1.0, worst_max=4.0):
    diff = np.abs(got - np.clip(ref, 0, 1) * 255)
    assert diff.mean() <= mean_max and diff.max() <= worst_max, f"{what}: mean {diff.mean():.3f}, max {diff.max():.1f} (/255)"


def show(page, goto_viewer, read_canvas, url, query, light):
    goto_viewer(page, url, query=f"view=1:1&light={','.join(map(str, light))}&{query}")
    page.evaluate("l => window.rtiViewer.setLight(...l)", list(light))
    return read_canvas(page, SIZE, SIZE)


def norm(light):
    return np.asarray(light, float) / np.linalg.norm(light)


# ------------------------------------------------------------------ references


def relief_ref(normals, light):
    return np.repeat(np.maximum(0, decode_normals(normals) @ norm(light))[..., None], 3, axis=2)


def specular_ref(bundle, light, ks, exponent):
    n = decode_normals(bundle.normals)
    h = unit(norm(light) + [0, 0, 1])
    return relit(bundle, light) + (ks * np.maximum(0, n @ h) ** exponent)[..., None]


def normals_gain_ref(bundle, light, g):
    n = decode_normals(bundle.normals)
    l = norm(light)
    ng = unit(np.dstack([g * n[..., 0], g * n[..., 1], n[..., 2]]))
    f = np.clip(np.maximum(0, ng @ l) / np.maximum(0.05, n @ l), 0, 4)
    return relit(bundle, light) * f[..., None]


def ptm_peak(a1, a2, a3, a4, a5):
    d = 4 * a3 * a5 - a4 * a4
    ok = np.abs(d) > 1e-8
    safe = np.where(ok, d, 1)
    p = np.where(ok[..., None], np.stack([a4 * a2 - 2 * a5 * a1, a4 * a1 - 2 * a3 * a2], axis=-1) / safe[..., None], 0)
    r = np.linalg.norm(p, axis=-1, keepdims=True)
    return np.where(r > 1, p / np.maximum(r, 1e-12), p)


def ptm_gain_ref(bundle, light, g):
    """Malzbender's diffuse gain: L(l) − (1 − g)·Q(l − p0), for the term order 1, lx, ly, lx², lx·ly, ly²."""
    info = bundle.info
    t = bundle.planes[..., : info.nplanes].astype(np.float64) / 255
    c = (t - np.asarray(info.bias)) * np.asarray(info.scale)
    l = norm(light)
    raw = render(bundle, light).astype(np.float64) / 255
    if info.colorspace == "rgb":
        terms = c.reshape(SIZE, SIZE, 6, 3)
        lum = terms.mean(axis=3)
        p0 = ptm_peak(*(lum[..., k] for k in range(1, 6)))
        d = l[:2] - p0
        q = terms[..., 3, :] * (d[..., :1] ** 2) + terms[..., 4, :] * (d[..., :1] * d[..., 1:]) + terms[..., 5, :] * (d[..., 1:] ** 2)
        return raw - (1 - g) * q
    lum = c[..., 3:9]
    p0 = ptm_peak(*(lum[..., k] for k in range(1, 6)))
    d = l[:2] - p0
    q = lum[..., 3] * d[..., 0] ** 2 + lum[..., 4] * d[..., 0] * d[..., 1] + lum[..., 5] * d[..., 1] ** 2
    base = bundle.planes[..., :3].astype(np.float64) / 255
    return raw - (1 - g) * q[..., None] * base


def mip_chain(u8, count):
    levels = [u8.astype(np.float64)]
    for _ in range(count):
        a = levels[-1]
        # SwiftShader keeps the box averages unrounded (rounding them to bytes doubles the error).
        levels.append((a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2]) / 4)
    return [level / 255 for level in levels]


def bilinear(img, u, v):
    h, w = img.shape[:2]
    x, y = u * w - 0.5, v * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    xi = [np.clip(x0 + k, 0, w - 1).astype(int) for k in (0, 1)]
    yi = [np.clip(y0 + k, 0, h - 1).astype(int) for k in (0, 1)]
    top = img[yi[0], xi[0]] * (1 - fx) + img[yi[0], xi[1]] * fx
    bottom = img[yi[1], xi[0]] * (1 - fx) + img[yi[1], xi[1]] * fx
    return top * (1 - fy) + bottom * fy


def trilinear(levels, u, v, lod):
    if lod <= 0:
        return bilinear(levels[0], u, v)
    k = int(np.floor(lod))
    f = lod - k
    lo = bilinear(levels[min(k, len(levels) - 1)], u, v)
    hi = bilinear(levels[min(k + 1, len(levels) - 1)], u, v)
    return lo * (1 - f) + hi * f


def unsharp_ref(bundle, light, amount, radius):
    n = decode_normals(bundle.normals)
    levels = mip_chain(bundle.normals, 7)
    y, x = np.mgrid[0:SIZE, 0:SIZE].astype(float)
    u, v = (x + 0.5) / SIZE, (y + 0.5) / SIZE
    total = np.zeros((SIZE, SIZE, 3))
    for a in (-1, 0, 1):
        for b in (-1, 0, 1):
            w = (2 - abs(a)) * (2 - abs(b)) / 16
            total += w * trilinear(levels, u + a * radius / SIZE, v + b * radius / SIZE, np.log2(radius))
    nb = unit(total * 2 - 1)
    l = norm(light)
    detail = np.maximum(0, n @ l) - np.maximum(0, nb @ l)
    return np.clip(relit(bundle, light), 0, 1) + amount * detail[..., None]


# ------------------------------------------------------------------ tests


def test_relief_is_the_lambertian_shading_of_the_normals(bundles, page, goto_viewer, read_canvas):
    url, bundle = bundles["bilinear"]
    for light in LIGHTS:
        got = show(page, goto_viewer, read_canvas, url, "mode=relief", light)
        ref = relief_ref(bundle.normals, light)
        assert ref.std() > 0.05
        check(got, ref, f"relief at {light}")
        assert np.abs(got[..., 0] - got[..., 2]).max() == 0, "relief must be grey"
    assert not page.errors


def test_specular_adds_a_blinn_phong_lobe_on_the_normals(bundles, page, goto_viewer, read_canvas):
    url, bundle = bundles["bilinear"]
    light = LIGHTS[0]
    got = show(page, goto_viewer, read_canvas, url, "mode=specular&ks=0.8&exp=12", light)
    ref = specular_ref(bundle, light, 0.8, 12)
    assert np.abs(np.clip(ref, 0, 1) - relit(bundle, light)).mean() > 0.05, "the lobe must show"
    check(got, ref, "specular ks 0.8 exp 12")
    page.evaluate("window.rtiViewer.setModeParams({ks: 0.5, exp: 40})")
    page.evaluate("l => window.rtiViewer.setLight(...l)", list(LIGHTS[1]))
    check(read_canvas(page, SIZE, SIZE), specular_ref(bundle, LIGHTS[1], 0.5, 40), "specular ks 0.5 exp 40")
    assert not page.errors


@pytest.mark.parametrize("name", ["ptm-rgb", "ptm-lrgb"])
def test_ptm_diffuse_gain_is_malzbenders(name, bundles, page, goto_viewer, read_canvas):
    url, bundle = bundles[name]
    light = LIGHTS[1]
    got = show(page, goto_viewer, read_canvas, url, "mode=gain&gain=3", light)
    ref = ptm_gain_ref(bundle, light, 3.0)
    assert np.abs(np.clip(ref, 0, 1) - relit(bundle, light)).mean() > 0.02, "the gain must change the image"
    check(got, ref, f"{name} gain 3")
    # Gain 1 is the plain relit image.
    page.evaluate("window.rtiViewer.setModeParams({gain: 1})")
    check(read_canvas(page, SIZE, SIZE), relit(bundle, light), f"{name} gain 1")
    assert not page.errors


def test_diffuse_gain_of_other_types_goes_through_the_normals(bundles, page, goto_viewer, read_canvas):
    url, bundle = bundles["bilinear"]
    for light, g in [(LIGHTS[0], 2.5), (LIGHTS[1], 0.4)]:
        got = show(page, goto_viewer, read_canvas, url, f"mode=gain&gain={g}", light)
        ref = normals_gain_ref(bundle, light, g)
        assert np.abs(np.clip(ref, 0, 1) - relit(bundle, light)).mean() > 0.02
        check(got, ref, f"normals gain {g} at {light}")
    assert not page.errors


def test_unsharp_masking_uses_the_blurred_normals_from_the_mip_levels(bundles, page, goto_viewer, read_canvas):
    url, bundle = bundles["bilinear"]
    light = LIGHTS[1]
    got = show(page, goto_viewer, read_canvas, url, "mode=unsharp&amount=3&radius=2", light)
    ref = unsharp_ref(bundle, light, 3.0, 2.0)
    assert np.abs(np.clip(ref, 0, 1) - relit(bundle, light)).mean() > 0.02
    check(got, ref, "unsharp amount 3 radius 2", worst_max=5.0)
    page.evaluate("window.rtiViewer.setModeParams({amount: 4, radius: 5})")  # a fractional mip level
    check(read_canvas(page, SIZE, SIZE), unsharp_ref(bundle, light, 4.0, 5.0), "unsharp amount 4 radius 5", worst_max=5.0)
    assert not page.errors


def test_modes_without_normals_are_disabled_and_hostile_urls_are_harmless(bundles, page, goto_viewer, read_canvas):
    url, bundle = bundles["bare"]
    got = show(page, goto_viewer, read_canvas, url, "mode=specular&ks=2", LIGHTS[0])
    check(got, relit(bundle, LIGHTS[0]), "a mode needing normals falls back to the relit image")
    assert page.evaluate("window.rtiViewer.getMode()") == "light"
    for mode in ("normals", "specular", "gain", "unsharp", "relief"):
        button = page.locator(f'.rti-mode[data-mode="{mode}"]')
        assert button.is_disabled(), mode
        assert "needs normals: encode with --normals" in button.get_attribute("title")
    assert page.locator('.rti-mode[data-mode="light"]').is_enabled()
    error = page.evaluate("window.rtiViewer.setMode('relief').then(() => 'drawn', e => e.message)")
    assert "needs normals" in error
    url, _ = bundles["bilinear"]
    hostile = "mode=specular&ks=1e999&exp=-5&gain=<img src=x onerror=alert(1)>&amount=NaN&radius=400"
    goto_viewer(page, url, query=f"view=1:1&{hostile}")
    values = page.evaluate("window.rtiViewer.getModeParams()")
    assert values == {"ks": 0.6, "exp": 1, "gain": 2, "amount": 2, "radius": 32}
    goto_viewer(page, url, query="view=1:1&mode=%3Cscript%3E")
    assert page.evaluate("window.rtiViewer.getMode()") == "light"
    assert page.evaluate("window.rtiViewer.setMode('constructor').then(() => 'drawn', e => 'refused')") == "refused"
    assert not page.errors and not page.dialogs


def test_keys_buttons_and_sliders_drive_the_modes(bundles, page, goto_viewer, read_canvas):
    url, bundle = bundles["bilinear"]
    light = LIGHTS[0]
    goto_viewer(page, url, query=f"view=1:1&light={','.join(map(str, light))}")
    page.locator("#rti-canvas").focus()
    page.keyboard.press("h")
    page.evaluate("window.rtiViewer.frame()")
    assert page.evaluate("window.rtiViewer.getMode()") == "relief"
    check(read_canvas(page, SIZE, SIZE), relief_ref(bundle.normals, light), "relief by key")
    assert page.locator('.rti-mode[data-mode="relief"]').get_attribute("aria-pressed") == "true"
    page.keyboard.press("h")
    assert page.evaluate("window.rtiViewer.getMode()") == "light"
    page.locator('.rti-mode[data-mode="specular"]').click()
    assert page.evaluate("window.rtiViewer.getMode()") == "specular"
    page.keyboard.press("]")
    page.keyboard.press("}")
    values = page.evaluate("window.rtiViewer.getModeParams()")
    assert values["ks"] == pytest.approx(0.7) and values["exp"] == pytest.approx(37.5)
    page.locator("#rti-param-ks").fill("1.5")
    page.evaluate("window.rtiViewer.frame()")
    assert page.evaluate("window.rtiViewer.getModeParams()")["ks"] == 1.5
    assert page.locator("#rti-modes output").first.text_content() == "1.50"
    check(read_canvas(page, SIZE, SIZE), specular_ref(bundle, light, 1.5, 37.5), "specular from the slider")
    # The slider's own arrow keys do not move the light.
    before = page.evaluate("window.rtiViewer.getLight()")
    page.locator("#rti-param-ks").press("ArrowLeft")
    assert page.evaluate("window.rtiViewer.getLight()") == before
    assert not page.errors
