"""``rtiflow relight`` and ``rtiflow evaluate`` through the real dispatcher."""

import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from formats.lp import write_lp
from encode.bundle import read_bundle, write_bundle
from formats.colour import srgb_encode
from encode.render import render, to_uint8
from flows.cli import main
import encode_bundle_builders as builders  # tests/encode, on sys.path via conftest.py


def read_png(path):
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert image is not None and image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    return image[..., ::-1]


@pytest.fixture
def bundle_dir(tmp_path):
    return write_bundle(tmp_path / "bundle", builders.build("rbf", "mrgb", 9).bundle)


def test_relight_writes_the_reference_render(bundle_dir, tmp_path, capsys):
    out = tmp_path / "out" / "r.png"
    assert main(["relight", str(bundle_dir), "--light", "0.5", "0.3", "0.8", "-o", str(out)]) == 0
    expected = to_uint8(render(read_bundle(bundle_dir), [0.5, 0.3, 0.8]))
    np.testing.assert_array_equal(read_png(out), expected)
    assert "rbf/mrgb 56x40" in capsys.readouterr().out
    adaptive = tmp_path / "a.png"
    assert main(["relight", str(bundle_dir), "--light", "0.5", "0.3", "0.8", "-o", str(adaptive),
                 "--kernel", "adaptive"]) == 0
    assert np.abs(read_png(adaptive).astype(int) - expected).mean() > 0.5


def test_relight_encodes_linear_bundles_for_display(tmp_path):
    case = builders.build("ptm", "rgb", 18)
    case.bundle.info.colorprofile = "RGB"
    folder = write_bundle(tmp_path / "lin", case.bundle)
    out = tmp_path / "r.png"
    assert main(["relight", str(folder), "--light", "0", "0", "1", "-o", str(out)]) == 0
    linear = np.clip(render(read_bundle(folder), [0, 0, 1]), 0, 255) / 255
    np.testing.assert_array_equal(read_png(out), to_uint8(srgb_encode(linear) * 255))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--light", "0", "0", "0", "-o", "r.png"], "--light: needs a non-zero finite direction, got 0.0 0.0 0.0"),
        (["--light", "nan", "0", "1", "-o", "r.png"], "--light: needs a non-zero finite direction, got nan 0.0 1.0"),
        (["--light", "0", "0", "-1", "-o", "r.png"], "--light: points 90.0° below the horizon (z < 0)"),
        (["--light", "0", "1", "-0.1", "-o", "r.png"], "--light: points 5.7° below the horizon"),
        (["--light", "0", "0", "1", "-o", "r.jpg"], "-o: the output must be a .png file"),
    ],
)
def test_relight_bad_arguments_give_one_line_and_exit_2(bundle_dir, tmp_path, capsys, argv, message):
    argv = [a if a not in ("r.png", "r.jpg") else str(tmp_path / a) for a in argv]
    assert main(["relight", str(bundle_dir), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rtiflow relight: error: ") and message in err
    assert not list(tmp_path.glob("r.*"))


def test_relight_renders_a_light_just_below_the_horizon_with_a_warning(bundle_dir, tmp_path, capsys):
    out = tmp_path / "r.png"
    assert main(["relight", str(bundle_dir), "--light", "1", "0", "-0.08", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rtiflow relight: warning: --light: points 4.6° below")
    np.testing.assert_array_equal(read_png(out), to_uint8(render(read_bundle(bundle_dir), [1, 0, -0.08])))


@pytest.mark.parametrize("name", ["plane_0.jpg", "info.json", "render.png"])
def test_relight_never_writes_into_the_bundle(bundle_dir, capsys, name):
    before = _tree(bundle_dir)
    assert main(["relight", str(bundle_dir), "--light", "0", "0", "1", "-o", str(bundle_dir / name)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"rtiflow relight: error: -o: {bundle_dir / name} is ")
    assert "write the render outside the bundle" in err and _tree(bundle_dir) == before


def test_relight_refuses_a_scale_that_would_render_black(bundle_dir, tmp_path, capsys):
    data = json.loads((bundle_dir / "info.json").read_text())
    data["materials"][0]["scale"][3] = 1e308
    (bundle_dir / "info.json").write_text(json.dumps(data))
    assert main(["relight", str(bundle_dir), "--light", "0", "0", "1", "-o", str(tmp_path / "r.png")]) == 2
    err = capsys.readouterr().err
    assert f"{bundle_dir / 'info.json'}: materials[0].scale[3] = 1e+308" in err and not (tmp_path / "r.png").exists()


def test_relight_missing_bundle(tmp_path, capsys):
    assert main(["relight", str(tmp_path / "nope"), "--light", "0", "0", "1", "-o", str(tmp_path / "r.png")]) == 2
    assert "nope/info.json: no such file" in capsys.readouterr().err


def make_inputs(folder: Path, bundle, lights, *, perturb=()):
    """Write the bundle's own renders at ``lights`` as PNGs plus an .lp; perturb some images."""
    folder.mkdir(parents=True)
    names = []
    for i, light in enumerate(lights):
        image = to_uint8(render(bundle, light)).astype(np.int16)
        if i in perturb:
            image = np.clip(image + 25, 0, 255)
        name = f"led-{i:03d}.png"
        cv2.imwrite(str(folder / name), image.astype(np.uint8)[..., ::-1])
        names.append(name)
    write_lp(folder / "lights.lp", names, lights)
    return names


def test_evaluate_uses_the_recorded_holdout_and_writes_the_report(tmp_path, capsys):
    case = builders.build("bilinear", "mrgb", 12)
    lights = builders.dome(10)
    case.bundle.info.extra = {"method": "bilinear", "holdout": {"every": 4, "indices": [3, 7]}}
    folder = write_bundle(tmp_path / "bundle", case.bundle)
    bundle = read_bundle(folder)
    make_inputs(tmp_path / "in", bundle, lights, perturb={7})
    report_dir = tmp_path / "report"
    assert main(["evaluate", str(folder), str(tmp_path / "in"), "-o", str(report_dir)]) == 0
    out = capsys.readouterr().out
    assert "in-sample" in out and "held out" in out and "led-007.png" in out
    result = json.loads((report_dir / "quality.json").read_text())
    rows = result["lights"]
    assert [r["held_out"] for r in rows] == [i in (3, 7) for i in range(10)]
    assert result["worst"] == 7 and rows[7]["psnr"] < 25
    assert rows[0]["psnr"] is None  # identical images: infinite PSNR is written as null
    assert result["in_sample"]["count"] == 8 and result["held_out"]["count"] == 2
    assert result["input"]["lights"].endswith("lights.lp")
    png = read_png(report_dir / "quality.png")
    assert png.shape == (720, 1280, 3) and png.std() > 20


def test_evaluate_holdout_option_when_the_bundle_records_none(tmp_path, capsys):
    case = builders.build("ptm", "rgb", 18)
    folder = write_bundle(tmp_path / "bundle", case.bundle)
    make_inputs(tmp_path / "in", read_bundle(folder), builders.dome(9))
    assert main(["evaluate", str(folder), str(tmp_path / "in"), "--holdout", "3", "-o", str(tmp_path / "r")]) == 0
    result = json.loads((tmp_path / "r" / "quality.json").read_text())
    assert [r["index"] for r in result["lights"] if r["held_out"]] == [2, 5, 8]


def test_evaluate_bad_inputs_give_one_line_and_exit_2(tmp_path, capsys):
    case = builders.build("ptm", "rgb", 9)
    folder = write_bundle(tmp_path / "bundle", case.bundle)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["evaluate", str(folder), str(empty)]) == 2
    assert "no .lp light file" in capsys.readouterr().err
    small = tmp_path / "small"
    small.mkdir()
    cv2.imwrite(str(small / "a.png"), np.zeros((4, 4, 3), np.uint8))
    write_lp(small / "l.lp", ["a.png"], [[0, 0, 1]])
    assert main(["evaluate", str(folder), str(small), "-o", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a.png: has shape (4, 4, 3)" in err
    assert not (tmp_path / "r").exists()
    assert main(["evaluate", str(folder), str(small), "--holdout", "1"]) == 2
    assert "rtiflow evaluate: error: --holdout: must be an integer >= 2, got 1" in capsys.readouterr().err


def test_evaluate_refuses_a_light_file_that_does_not_fit_the_bundle(tmp_path, capsys):
    case = builders.build("ptm", "rgb", 9)
    case.bundle.info.extra = {"fit_lights": 8, "holdout": {"every": 5, "indices": [4, 9]}}
    folder = write_bundle(tmp_path / "bundle", case.bundle)
    make_inputs(tmp_path / "in", read_bundle(folder), builders.dome(7))
    assert main(["evaluate", str(folder), str(tmp_path / "in"), "-o", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "was fitted on 8 lights with 2 held out" in err and "lists 7 lights" in err


def _tree(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_relight_into_a_file_in_place_of_a_folder_is_one_line_and_exit_2(bundle_dir, tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    before = _tree(tmp_path)
    assert main(["relight", str(bundle_dir), "--light", "0", "0", "1", "-o", str(afile / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rtiflow relight: error: ")
    assert f"{afile}: is a file, not a folder" in err and "Traceback" not in err
    assert _tree(tmp_path) == before and afile.read_text() == "not a folder"  # nothing written


def test_evaluate_into_a_file_in_place_of_a_folder_is_one_line_and_exit_2(tmp_path, capsys):
    case = builders.build("ptm", "rgb", 9)
    folder = write_bundle(tmp_path / "bundle", case.bundle)
    make_inputs(tmp_path / "in", read_bundle(folder), builders.dome(9))
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    before = _tree(tmp_path)
    assert main(["evaluate", str(folder), str(tmp_path / "in"), "-o", str(afile / "q")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rtiflow evaluate: error: ")
    assert f"{afile}: is a file, so the folder {afile / 'q'} cannot be made" in err
    assert _tree(tmp_path) == before and afile.read_text() == "not a folder"  # nothing written


def test_an_unwritable_output_file_is_one_line_naming_it(bundle_dir, tmp_path, capsys):
    out = tmp_path / "taken.png"
    out.mkdir()  # a folder where the PNG should go: the rename into place fails
    before = _tree(tmp_path)
    assert main(["relight", str(bundle_dir), "--light", "0", "0", "1", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rtiflow relight: error: ")
    assert f"{out}: Is a directory" in err
    assert _tree(tmp_path) == before  # no temporary file left behind
