"""``rtiflow normals``: the four maps end to end, the convention, and one clear line for bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dome.scene import Scene, hemisphere_directions, render
from encode.normals import FILES, read_normal_map
from encode.photometric import angular_error
from flows.cli import main

N, SIZE = 12, 16
LIGHTS = hemisphere_directions(N, min_elevation_deg=30.0)
TILT = np.array([np.sin(np.radians(25)), 0.0, np.cos(np.radians(25))])  # tilted toward +x


def rotation_to_z(normal):
    v = np.cross(normal, [0.0, 0.0, 1.0])
    s, c = np.linalg.norm(v), normal[2]
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / s
    return np.eye(3) + s * k + (1 - c) * k @ k


def make_input(tmp_path, *, names=None):
    """A plane tilted toward +x (dome.scene's flat plane under the rotated lights), 16-bit PNGs."""
    folder = tmp_path / "in"
    folder.mkdir()
    scene = Scene(SIZE, SIZE, background_albedo=0.6)
    rotate = rotation_to_z(TILT)
    files = [f"led-{i + 1:03d}.png" for i in range(N)]
    for name, light in zip(files, LIGHTS):
        image = render(scene, rotate @ light)
        cv2.imwrite(str(folder / name), np.round(np.clip(image, 0, 1) * 65535).astype(np.uint16)[..., ::-1])
    rows = [f"{name} {x:.6f} {y:.6f} {z:.6f}" for name, (x, y, z) in zip(names or files, LIGHTS)]
    (folder / "lights.lp").write_text("\n".join([str(N), *rows]) + "\n")
    return folder


def run(capsys, *argv):
    code = main(["normals", *map(str, argv)])
    captured = capsys.readouterr()
    return code, captured.out, [line for line in captured.err.splitlines() if line.strip()]


@pytest.mark.parametrize("method", ["robust", "lsq"])
def test_normals_end_to_end(tmp_path, capsys, method):
    folder = make_input(tmp_path)
    out = tmp_path / "maps"
    code, stdout, err = run(capsys, folder, "-o", out, "--fit", method)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted(FILES)
    assert "normals.png" in stdout and "100.0% of the pixels fitted" in stdout
    normals = cv2.imread(str(out / "normals.png"), cv2.IMREAD_UNCHANGED)[..., ::-1]
    assert normals.dtype == np.uint16 and normals.shape == (SIZE, SIZE, 3)
    rgb = normals / 65535.0
    assert rgb[..., 0].min() > 0.6  # the surface is tilted to +x: red above one half
    assert abs(rgb[..., 1] - 0.5).max() < 0.01 and rgb[..., 2].min() > 0.9
    assert angular_error(read_normal_map(out / "normals.png"), TILT).max() < 0.5
    albedo = cv2.imread(str(out / "albedo.png"), cv2.IMREAD_UNCHANGED)
    assert albedo.dtype == np.uint8 and abs(int(albedo[8, 8, 0]) - 203) <= 2  # sRGB of 0.6
    for name in ("mean.png", "median.png"):
        assert cv2.imread(str(out / name), cv2.IMREAD_UNCHANGED).shape == (SIZE, SIZE, 3)


def test_mask_selects_the_fitted_pixels(tmp_path, capsys):
    folder = make_input(tmp_path)
    mask = np.zeros((SIZE, SIZE), np.uint8)
    mask[:, : SIZE // 2] = 255
    cv2.imwrite(str(tmp_path / "mask.png"), mask)
    code, stdout, err = run(capsys, folder, "-o", tmp_path / "maps", "--mask", tmp_path / "mask.png")
    assert code == 0, err
    assert "50.0% of the pixels fitted" in stdout
    normals = read_normal_map(tmp_path / "maps" / "normals.png")
    assert normals[:, : SIZE // 2, 0].min() > 0.3 and np.abs(normals[:, SIZE // 2 :] - [0, 0, 1]).max() < 1e-3


def test_existing_maps_need_overwrite(tmp_path, capsys):
    folder = make_input(tmp_path)
    out = tmp_path / "maps"
    out.mkdir()
    (out / "normals.png").write_bytes(b"old")
    (out / "notes.txt").write_text("kept")
    code, _, err = run(capsys, folder, "-o", out)
    assert code == 2 and err == [f"rtiflow normals: error: {out / 'normals.png'}: already exists "
                                 "(use --overwrite to replace the normal maps)"]
    assert (out / "normals.png").read_bytes() == b"old"
    code, _, err = run(capsys, folder, "-o", out, "--overwrite")
    assert code == 0, err
    assert (out / "notes.txt").read_text() == "kept"
    assert cv2.imread(str(out / "normals.png"), cv2.IMREAD_UNCHANGED).dtype == np.uint16


def bad_cases(tmp_path):
    folder = make_input(tmp_path)
    (tmp_path / "small.png").write_bytes(cv2.imencode(".png", np.full((4, 4), 255, np.uint8))[1].tobytes())
    lp = folder / "lights.lp"
    return folder, {
        "no input": ([tmp_path / "nowhere", "-o", tmp_path / "o1", "--lp", lp], "input folder not found"),
        "output is the input": ([folder, "-o", folder], "the output folder is the input folder"),
        "mask missing": ([folder, "-o", tmp_path / "o2", "--mask", tmp_path / "nomask.png"], "mask not found"),
        "mask size": ([folder, "-o", tmp_path / "o3", "--mask", tmp_path / "small.png"],
                      "the mask is 4x4 but the images are 16x16"),
        "lp missing": ([folder, "-o", tmp_path / "o4", "--lp", tmp_path / "none.lp"], "light file not found"),
    }


@pytest.mark.parametrize("case", ["no input", "output is the input", "mask missing", "mask size", "lp missing"])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, case):
    folder, cases = bad_cases(tmp_path)
    argv, message = cases[case]
    code, stdout, err = run(capsys, *argv)
    assert code == 2 and len(err) == 1 and err[0].startswith("rtiflow normals: error: "), err
    assert message in err[0]
    assert not list(tmp_path.glob("o*")), "nothing is written on an error"
    inputs = [f"led-{i + 1:03d}.png" for i in range(N)] + ["lights.lp"]
    assert sorted(p.name for p in folder.iterdir()) == sorted(inputs)


def test_an_output_file_that_is_an_input_is_refused(tmp_path, capsys):
    folder = make_input(tmp_path)
    out = tmp_path / "maps"
    out.mkdir()
    mask = np.full((SIZE, SIZE), 255, np.uint8)
    cv2.imwrite(str(out / "normals.png"), mask)
    code, _, err = run(capsys, folder, "-o", out, "--mask", out / "normals.png", "--overwrite")
    assert code == 2 and "is the input" in err[0], err
    assert cv2.imread(str(out / "normals.png"), cv2.IMREAD_UNCHANGED).dtype == np.uint8  # untouched


def test_unmatched_light_names_are_refused_by_name(tmp_path, capsys):
    names = [f"led-{i + 1:03d}.png" for i in range(N)]
    names[3] = "missing.png"
    folder = make_input(tmp_path, names=names)
    code, _, err = run(capsys, folder, "-o", tmp_path / "maps")
    assert code == 2 and "missing.png: image listed in lights.lp not found" in err[0], err
