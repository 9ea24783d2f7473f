"""encode.evaluation: a bundle measured against its image files, as the encoder read them."""

import cv2
import numpy as np
import pytest

from encode.bundle import read_bundle, write_bundle
from encode.errors import InputError
from encode.evaluation import choose_holdout, evaluate_folder, image_loader, recorded_holdout, worst_error_map
from encode.images import read_image
from encode.quality import evaluate_bundle
from encode.render import render, to_uint8
from encode.report import error_map
from formats.colour import srgb_decode
import encode_bundle_builders as builders  # tests/encode, on sys.path via conftest.py

LIGHTS = builders.dome(8)


def write_frames(folder, bundle, lights, *, bits=8):
    """The bundle's own renders as PNG files (brightened a little, so PSNR is finite)."""
    folder.mkdir()
    paths = []
    for i, light in enumerate(lights):
        image = np.clip(to_uint8(render(bundle, light)).astype(np.float64) + 3 + i, 0, 255)
        data = image.astype(np.uint8) if bits == 8 else np.round(image * 257).astype(np.uint16)
        path = folder / f"led-{i:03d}.png"
        cv2.imwrite(str(path), data[..., ::-1])
        paths.append(path)
    return paths


def the_old_loader(bundle, paths):
    """What flows/steps.py and flows/commands/evaluate.py each did before encode.evaluation."""
    linear = bundle.info.colorprofile == "RGB"
    space = bundle.info.extra.get("input_space", "auto")
    space = space if space in ("srgb", "linear") else "auto"

    def load(i):
        image = read_image(paths[i], space=space)
        return srgb_decode(image / np.float32(255)) * np.float32(255) if linear else image

    return load


@pytest.mark.parametrize("colorprofile, space, bits", [("sRGB", None, 8), ("RGB", "srgb", 8), ("RGB", "linear", 16)])
def test_results_are_those_of_the_old_loader(tmp_path, colorprofile, space, bits):
    case = builders.build("ptm", "rgb", 18)
    case.bundle.info.colorprofile = colorprofile
    case.bundle.info.extra = {"holdout": {"every": 4, "indices": [3, 7]}}
    if space is not None:
        case.bundle.info.extra["input_space"] = space
    bundle = read_bundle(write_bundle(tmp_path / "bundle", case.bundle))
    paths = write_frames(tmp_path / "in", bundle, LIGHTS, bits=bits)

    result = evaluate_folder(bundle, paths, LIGHTS)
    expected = evaluate_bundle(bundle, the_old_loader(bundle, paths), LIGHTS, names=[p.name for p in paths],
                               holdout=[3, 7])
    assert result == expected
    assert [r["held_out"] for r in result["lights"]] == [i in (3, 7) for i in range(8)]
    error = worst_error_map(bundle, paths, LIGHTS, result)
    worst = result["worst"]
    np.testing.assert_array_equal(error, error_map(bundle, the_old_loader(bundle, paths)(worst), LIGHTS[worst]))


def test_linear_planes_compare_linearised_images(tmp_path):
    case = builders.build("ptm", "rgb", 18)
    case.bundle.info.colorprofile = "RGB"
    bundle = read_bundle(write_bundle(tmp_path / "bundle", case.bundle))
    [path] = write_frames(tmp_path / "in", bundle, LIGHTS[:1])
    loaded = image_loader(bundle, [path])(0)
    np.testing.assert_allclose(loaded, srgb_decode(read_image(path) / 255) * 255, rtol=1e-6)
    assert np.abs(loaded - read_image(path)).max() > 5  # really not the sRGB values


def test_recorded_holdout_forms():
    assert recorded_holdout({"holdout": {"every": 3, "indices": [2, 5]}}) == [2, 5]
    assert recorded_holdout({"holdout": [1, 4]}) == [1, 4]
    assert recorded_holdout({"holdout": {"every": 3}}) is None
    assert recorded_holdout({}) is None and recorded_holdout(None) is None


def test_choose_holdout(tmp_path):
    case = builders.build("ptm", "rgb", 9)
    bundle = read_bundle(write_bundle(tmp_path / "plain", case.bundle))
    assert choose_holdout(bundle, 9, every=3) == ([2, 5, 8], None)
    assert choose_holdout(bundle, 9) == ([], None)

    case.bundle.info.extra = {"fit_lights": 7, "holdout": {"every": 4, "indices": [3, 7]}}
    recorded = read_bundle(write_bundle(tmp_path / "recorded", case.bundle))
    held = choose_holdout(recorded, 9, every=3)
    assert held.indices == [3, 7] and "records" in held.note
    assert choose_holdout(recorded, 9, every=4) == ([3, 7], None)
    with pytest.raises(InputError, match=r"b: was fitted on 7 lights with 2 held out, but l\.lp lists 8 lights"):
        choose_holdout(recorded, 8, bundle_name="b", lights_name="l.lp")


@pytest.mark.parametrize("colorprofile, space", [("sRGB", None), ("sRGB", "srgb"), ("RGB", None), ("RGB", "linear")])
def test_the_loader_gives_read_images_values_exactly(tmp_path, colorprofile, space):
    """8- and 16-bit frames go through a table of every stored value, float TIFFs straight: all
    three give :func:`encode.images.read_image`'s values (and its linearisation) bit for bit."""
    case = builders.build("ptm", "rgb", 9)
    case.bundle.info.colorprofile = colorprofile
    case.bundle.info.extra = {} if space is None else {"input_space": space}
    rng = np.random.default_rng(3)
    paths = []
    for name, data in [("a.png", rng.integers(0, 256, (6, 5, 3), dtype=np.uint8)),
                       ("b.png", rng.integers(0, 65536, (6, 5, 3), dtype=np.uint16)),
                       ("c.tif", rng.uniform(-0.1, 1.1, (6, 5, 3)).astype(np.float32)),
                       ("d.png", rng.integers(0, 65536, (6, 5), dtype=np.uint16))]:  # grey
        paths.append(tmp_path / name)
        assert cv2.imwrite(str(paths[-1]), data)
    new, old = image_loader(case.bundle, paths), the_old_loader(case.bundle, paths)
    for i in range(len(paths)):
        got, want = new(i), old(i)
        assert got.dtype == want.dtype == np.float32 and got.shape == want.shape == (6, 5, 3)
        np.testing.assert_array_equal(got, want)


def test_workers_change_nothing_but_the_time(tmp_path):
    case = builders.build("rbf", "mrgb", 9)
    bundle = read_bundle(write_bundle(tmp_path / "bundle", case.bundle))
    paths = write_frames(tmp_path / "in", bundle, LIGHTS, bits=16)
    ticks = []
    one = evaluate_folder(bundle, paths, LIGHTS, workers=1)
    three = evaluate_folder(bundle, paths, LIGHTS, workers=3, progress=lambda d, t: ticks.append((d, t)))
    assert one == three
    assert ticks == [(d, 8) for d in range(1, 9)]  # from the calling thread, in order
    with pytest.raises(ValueError, match="workers"):
        evaluate_folder(bundle, paths, LIGHTS, workers=0)
