"""``rtiflow encode`` light models and plane codecs: how the .lp's positions and --codec are taken."""

from __future__ import annotations

import json

import cv2
import numpy as np

from dome.scene import hemisphere_directions, render
from dome.scene.model import default_scene
from flows.cli import main
from formats.colour import srgb_encode

DIRECTIONS = hemisphere_directions(16, min_elevation_deg=25.0)


def make_input(tmp_path, *, radius=None):
    folder = tmp_path / "frames"
    folder.mkdir(parents=True)
    scene = default_scene(64, 48, spheres=0, pixel_size_mm=1.0, dome_radius_mm=radius or 200.0)
    lines = [str(len(DIRECTIONS))]
    for i, d in enumerate(DIRECTIONS):
        light = d * radius if radius else d
        image = render(scene, light, kind="point" if radius else "directional")
        cv2.imwrite(str(folder / f"led-{i:02d}.png"), np.rint(srgb_encode(np.clip(image, 0, 1)) * 255).astype(np.uint8)[..., ::-1])
        lines.append(f"led-{i:02d}.png {light[0]:.5f} {light[1]:.5f} {light[2]:.5f}")
    (folder / "lights.lp").write_text("\n".join(lines) + "\n")
    return folder


def run(capsys, *argv):
    code = main(list(map(str, argv)))
    out, err = capsys.readouterr()
    return code, out, err


def test_positions_with_a_width_mean_near_lights(tmp_path, capsys):
    folder = make_input(tmp_path, radius=200.0)
    code, _, err = run(capsys, "encode", folder, "-o", tmp_path / "near", "--method", "hsh", "--image-width-mm", 64)
    assert code == 0, err
    info = json.loads((tmp_path / "near" / "info.json").read_text())
    assert info["rtiflow"]["light_model"]["model"] == "near" and info["pixelSizeInMM"] == 1.0
    lights = np.array(info["lights"]).reshape(-1, 3)
    np.testing.assert_allclose(np.linalg.norm(lights, axis=1), 1.0, atol=1e-6)  # still a directional bundle
    code, _, err = run(capsys, "encode", folder, "-o", tmp_path / "plain", "--method", "hsh")
    assert code == 0 and "holds LED positions: encoded as the directions from the image centre; give" in err
    assert "light_model" not in json.loads((tmp_path / "plain" / "info.json").read_text())["rtiflow"]


def test_near_needs_positions_and_a_size(tmp_path, capsys):
    folder = make_input(tmp_path)
    code, _, err = run(capsys, "encode", folder, "-o", tmp_path / "b", "--light-model", "near", "--pixel-size-mm", 1)
    assert code == 2 and err.count("\n") == 1 and "--light-model near:" in err and "unit directions" in err
    near = make_input(tmp_path / "positions", radius=200.0)
    code, _, err = run(capsys, "encode", near, "-o", tmp_path / "b", "--light-model", "near")
    assert code == 2 and err.count("\n") == 1 and "--pixel-size-mm: the near light model needs" in err
    assert not (tmp_path / "b").exists()


def test_avif_planes_from_the_command_line(tmp_path, capsys):
    folder = make_input(tmp_path)
    code, out, err = run(capsys, "encode", folder, "-o", tmp_path / "b", "--codec", "avif", "--planes", "6")
    assert code == 0, err
    assert "AVIF qualities" in out
    names = sorted(p.name for p in (tmp_path / "b").iterdir())
    assert names == ["info.json"] + [f"plane_{p // 3}_{p % 3}.avif" for p in range(6)]
