"""``rtiflow encode``: success paths, and one clear line (exit 2, no output) for each bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from encode.bundle import read_bundle
from encode.errors import OptionError
from encode.options import EncodeOptions
from encode.render import render
from flows.cli import build_parser, main

N, H, W = 12, 24, 32


def lights(n=N):
    i = np.arange(n) + 0.5
    z = 1 - i / n * 0.7
    r = np.sqrt(1 - z * z)
    phi = i * np.pi * (3 - np.sqrt(5))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def image(i, height=H, width=W):
    y, x = np.mgrid[0:height, 0:width]
    l = lights()[i % N]
    base = 120 + 50 * l[0] * np.sin(x / 5) + 40 * l[1] * np.cos(y / 4) + 30 * l[2]
    return np.stack([base, 0.8 * base, 0.6 * base + 20], -1).clip(0, 255).astype(np.uint8)


def lp_text(names, vectors, *, comma=False):
    rows = [f"{name} {x:.6f} {y:.6f} {z:.6f}" for name, (x, y, z) in zip(names, vectors)]
    text = "\n".join([str(len(names)), *rows]) + "\n"
    return text.replace(".", ",").replace(",png", ".png") if comma else text


def make_input(tmp_path, *, lp_name="lights.lp", names=None):
    folder = tmp_path / "in"
    folder.mkdir()
    files = [f"im{i:02d}.png" for i in range(N)]
    for i, name in enumerate(files):
        cv2.imwrite(str(folder / name), image(i)[..., ::-1])
    (folder / lp_name).write_text(lp_text(names or files, lights()))
    return folder


def run(capsys, *argv):
    code = main(["encode", *map(str, argv)])
    captured = capsys.readouterr()
    return code, captured.out, [line for line in captured.err.splitlines() if line.strip()]


def test_encode_rbf_round_trip(tmp_path, capsys):
    folder = make_input(tmp_path)
    out = tmp_path / "bundle"
    code, stdout, err = run(capsys, folder, "-o", out, "--method", "rbf", "--planes", "9", "--holdout", "4")
    assert code == 0, err
    assert err == []
    assert "rbf/mrgb, 9 planes, 32x24, 9 lights, 3 held out" in stdout
    info = json.loads((out / "info.json").read_text())
    assert info["rtiflow"]["holdout"] == {"every": 4, "indices": [3, 7, 11]}
    assert info["colorprofile"] == "sRGB" and info["rtiflow"]["input_space"] == "srgb"
    bundle = read_bundle(out)
    rendered = np.clip(render(bundle, lights()[0]), 0, 255)
    assert np.abs(rendered - image(0)).mean() < 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bundle", "in"]


def test_overwrite_only_when_asked(tmp_path, capsys):
    folder = make_input(tmp_path)
    out = tmp_path / "bundle"
    assert run(capsys, folder, "-o", out, "--method", "ptm")[0] == 0
    code, _, err = run(capsys, folder, "-o", out, "--method", "hsh")
    assert code == 2 and len(err) == 1 and "already exists (use --overwrite" in err[0]
    assert json.loads((out / "info.json").read_text())["type"] == "ptm"
    assert run(capsys, folder, "-o", out, "--method", "hsh", "--overwrite")[0] == 0
    assert json.loads((out / "info.json").read_text())["type"] == "hsh"


def test_decimal_commas_in_the_lp_are_fine(tmp_path, capsys):
    folder = make_input(tmp_path)
    files = [f"im{i:02d}.png" for i in range(N)]
    (folder / "lights.lp").write_text(lp_text(files, lights(), comma=True))
    assert "0,"[0:2] in (folder / "lights.lp").read_text()
    code, _, err = run(capsys, folder, "-o", tmp_path / "b", "--method", "lptm")
    assert code == 0 and err == []
    np.testing.assert_allclose(read_bundle(tmp_path / "b").info.lights, lights(), atol=1e-5)


def test_unmatched_names_fall_back_to_sorted_order_with_a_note(tmp_path, capsys):
    folder = make_input(tmp_path, names=[f"shot_{i}.jpg" for i in range(N)])
    code, _, err = run(capsys, folder, "-o", tmp_path / "b", "--method", "ptm", "--planes", "9")
    assert code == 0
    assert len(err) == 1 and err[0].startswith("rtiflow encode: note: light names in lights.lp match no image")
    assert "sorted name order (im00.png ... im11.png)" in err[0]


def test_ycc_more_luma_than_chroma_warns(tmp_path, capsys):
    folder = make_input(tmp_path)
    code, stdout, err = run(capsys, folder, "-o", tmp_path / "b", "--method", "ycc", "--ycc-planes", "4,1")
    assert code == 0
    assert err == ["rtiflow encode: warning: ycc layout 4,1 has more luma than chroma planes: OpenLIME "
                   "mis-renders it (use NY = NC, e.g. 2,2)"]
    assert json.loads((tmp_path / "b" / "info.json").read_text())["yccplanes"] == [4, 1, 1]


def test_sixteen_bit_input_is_recorded(tmp_path, capsys):
    folder = make_input(tmp_path)
    for i in range(N):
        cv2.imwrite(str(folder / f"im{i:02d}.png"), image(i)[..., ::-1].astype(np.uint16) * 257)
    code, _, err = run(capsys, folder, "-o", tmp_path / "b", "--method", "bilinear", "--planes", "6")
    assert code == 0, err
    info = json.loads((tmp_path / "b" / "info.json").read_text())
    assert info["colorprofile"] == "sRGB" and info["rtiflow"]["input_space"] == "linear"


def corrupt(folder, name, data):
    (folder / name).write_bytes(data)


def half_jpeg(folder, name):
    path = folder / name
    cv2.imwrite(str(path.with_suffix(".jpg")), np.random.default_rng(0).integers(0, 255, (H, W, 3), dtype=np.uint8))
    data = path.with_suffix(".jpg").read_bytes()
    path.with_suffix(".jpg").unlink()
    path.write_bytes(data[: len(data) // 2])


BAD_INPUTS = {
    "count-mismatch": (
        lambda f: [(f / "lights.lp").write_text(lp_text([f"x{i}" for i in range(N)], lights())), (f / "im03.png").unlink()],
        [], "lists 12 lights but .* holds 11 images",
    ),
    "lp-count-line": (
        lambda f: (f / "lights.lp").write_text("13\n" + "\n".join(lp_text([f"im{i:02d}.png" for i in range(N)], lights()).splitlines()[1:])),
        [], "announces 13 lights but 12 light lines follow",
    ),
    "zero-vector": (
        lambda f: (f / "lights.lp").write_text(lp_text([f"im{i:02d}.png" for i in range(N)], lights()).replace(
            lp_text(["im02.png"], lights()[2:3]).splitlines()[1], "im02.png 0 0 0")),
        [], "lights.lp:4: light vector .* has no direction",
    ),
    "missing-image": (lambda f: (f / "im04.png").unlink(), [], "im04.png: image listed in lights.lp not found"),
    "garbage-image": (lambda f: corrupt(f, "im05.png", b"this is not an image\n" * 4), [], "im05.png: not a JPEG, PNG or TIFF"),
    "truncated-image": (lambda f: half_jpeg(f, "im06.png"), [], "im06.png: truncated JPEG"),
    "corrupt-png": (
        lambda f: corrupt(f, "im07.png", (f / "im07.png").read_bytes()[:60] + b"\0" * 40), [], "im07.png: corrupt or unreadable",
    ),
    "different-sizes": (
        lambda f: cv2.imwrite(str(f / "im08.png"), image(8, H - 4)), [], r"im08.png: image is 32x20 but im00.png is 32x24",
    ),
    "bit-depth-mix": (
        lambda f: cv2.imwrite(str(f / "im09.png"), image(9).astype(np.uint16) * 257), [], "im09.png: 16-bit image but im00.png is 8-bit",
    ),
    "no-lp": (lambda f: (f / "lights.lp").unlink(), [], "no .lp light file in the input folder"),
    "two-lp": (
        lambda f: (f / "other.lp").write_text((f / "lights.lp").read_text()), [], r"2 .lp files \(lights.lp, other.lp\); pass --lp",
    ),
    "empty-folder": (
        lambda f: [p.unlink() for p in f.glob("*.png")], [], "no images \\(JPEG, PNG or TIFF\\)",
    ),
    "bad-planes": (lambda f: None, ["--planes", "10"], "--planes: rbf takes a multiple of 3 from 6 to 36, got 10$"),
    "ycc-planes-and-planes": (
        lambda f: None, ["--ycc-planes", "6,6", "--planes", "9"], "--ycc-planes: 6,6 makes 18 planes, but planes is 9$",
    ),
    "ycc-planes-from-planes": (  # the split is the encoder's, so the option given is to blame
        lambda f: None, ["--planes", "20"], "error: --planes: ycc .*multiple of 3 from 6 to 36.*got 20$",
    ),
    "bad-sigma": (lambda f: None, ["--sigma", "-1"], "--sigma must be a positive number, got -1.0$"),
    "bad-regularisation": (lambda f: None, ["--regularisation", "0"], "--regularisation must be a positive number"),
    "bad-resolution": (lambda f: None, ["--resolution", "2"], "--resolution must be an integer from 3 to 20, got 2$"),
    "bad-workers": (lambda f: None, ["--workers", "0"], "--workers must be a positive integer, got 0$"),
    "bad-ycc-planes": (lambda f: None, ["--ycc-planes", "6"], "--ycc-planes: expected NY,NC"),
    "ycc-planes-order": (lambda f: None, ["--ycc-planes", "3,6"], "--ycc-planes: need 1 <= NC <= NY"),
    "bad-quality": (lambda f: None, ["--quality", "101"], "--quality must be an integer from 1 to 100"),
    "bad-holdout": (lambda f: None, ["--holdout", "1"], "--holdout must be an integer >= 2"),
    "bad-budget": (lambda f: None, ["--sample-budget", "-3"], "--sample-budget must be a positive number"),
    "too-few-lights": (lambda f: None, ["--holdout", "2", "--planes", "36"], "needs at least 12 fit lights, got 6"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_gives_one_line_and_no_output(tmp_path, capsys, case):
    spoil, extra, message = BAD_INPUTS[case]
    folder = make_input(tmp_path)
    spoil(folder)
    method = ["--method", "ycc"] if "ycc" in case else ["--method", "rbf"]
    code, stdout, err = run(capsys, folder, "-o", tmp_path / "out", *method, *extra)
    assert code == 2
    assert len(err) == 1, err
    assert err[0].startswith("rtiflow encode: error: ")
    import re

    assert re.search(message, err[0]), err[0]
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]


def test_missing_input_folder(tmp_path, capsys):
    code, _, err = run(capsys, tmp_path / "nowhere", "-o", tmp_path / "out", "--method", "ptm")
    assert code == 2 and err == [f"rtiflow encode: error: {tmp_path / 'nowhere'}: input folder not found"]


def test_lp_option_chooses_among_several(tmp_path, capsys):
    folder = make_input(tmp_path)
    (folder / "other.lp").write_text((folder / "lights.lp").read_text())
    code, _, err = run(capsys, folder, "-o", tmp_path / "b", "--method", "hsh", "--planes", "12", "--lp", folder / "other.lp")
    assert code == 0 and err == []


def test_defaults_are_the_encode_options_defaults():
    from flows.commands.encode import options_from

    args = build_parser().parse_args(["encode", "in", "-o", "out", "--method", "hsh"])
    assert options_from(args) == EncodeOptions(method="hsh")
    assert (args.quality, args.resolution, args.workers, args.input_space, args.colorprofile) == (
        EncodeOptions.quality, EncodeOptions.resolution, EncodeOptions.workers, EncodeOptions.space,
        EncodeOptions.colorprofile,
    )
    assert EncodeOptions(sample_budget=args.sample_budget).sample_budget == EncodeOptions.sample_budget


def test_pipeline_settings_take_their_encoding_defaults_and_checks_from_encode_options():
    import argparse

    from pydantic import ValidationError

    from flows.launch import add_settings_options, settings_from
    from flows.settings import PipelineSettings

    settings = PipelineSettings()
    assert settings.quality is EncodeOptions.quality is None  # rate control chooses per plane
    assert settings.target_kb is EncodeOptions.target_kb is None
    assert (settings.method, settings.planes, settings.holdout, settings.encode_workers) == (
        EncodeOptions.method, EncodeOptions.planes, EncodeOptions.holdout, EncodeOptions.workers,
    )
    assert settings.encode_options() == EncodeOptions()
    assert PipelineSettings(method="ycc", holdout=6, quality=80).encode_options() == EncodeOptions(
        method="ycc", planes=18, ycc_planes=(6, 6), holdout=6, quality=80,
    )
    parser = argparse.ArgumentParser()
    add_settings_options(parser)
    args = parser.parse_args([])
    assert (args.method, args.quality) == (EncodeOptions.method, EncodeOptions.quality)
    assert settings_from(args).encode_options() == EncodeOptions()
    assert settings_from(parser.parse_args(["--target-kb", "300"])).encode_options() == EncodeOptions(target_kb=300)
    from flows.errors import OptionError as FlagError

    with pytest.raises(FlagError, match="^--target-kb: give only one of") as both:
        settings_from(parser.parse_args(["--quality", "90", "--target-kb", "300"]))
    assert both.value.option == "--target-kb"
    with pytest.raises(ValidationError) as caught:
        PipelineSettings(method="ptm", planes=27)
    error = caught.value.errors()[0]["ctx"]["error"]
    assert isinstance(error, OptionError) and error.option == "planes"

    with pytest.raises(FlagError, match=r"^--planes: ptm takes 9 or 18, got 27$") as flagged:
        settings_from(parser.parse_args(["--method", "ptm", "--planes", "27"]))
    assert (flagged.value.option, flagged.value.problem) == ("--planes", "ptm takes 9 or 18, got 27")
