"""Bad stacks through the library: each error names the file, and nothing is left behind."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from formats.errors import LpFormatError
from formats.lp import read_lp
from encode.encoder import encode_folder_to
from encode.errors import EncodeError, InputError
from encode.images import match_images

N, H, W = 10, 20, 28


def lights(n=N):
    i = np.arange(n) + 0.5
    z = 1 - i / n * 0.7
    r = np.sqrt(1 - z * z)
    phi = i * np.pi * (3 - np.sqrt(5))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def picture(i, height=H, width=W):
    y, x = np.mgrid[0:height, 0:width]
    value = 100 + 60 * lights()[i % N, 0] * np.sin(x / 4) + 40 * np.cos(y / 3)
    return np.repeat(value[..., None], 3, axis=2).clip(0, 255).astype(np.uint8)


def make(tmp_path, exts=None):
    folder = tmp_path / "in"
    folder.mkdir()
    exts = exts or [".png"] * N
    names = [f"im{i:02d}{ext}" for i, ext in enumerate(exts)]
    for i, name in enumerate(names):
        assert cv2.imwrite(str(folder / name), picture(i))
    rows = [f"{n} {x:.5f} {y:.5f} {z:.5f}" for n, (x, y, z) in zip(names, lights())]
    (folder / "dirs.lp").write_text("\n".join([str(N), *rows]) + "\n")
    return folder


def pipeline(folder, out, scratch, **options):
    light_file = read_lp(folder / "dirs.lp")
    matched = match_images(folder, light_file.names, light_file.vectors, source="dirs.lp")
    return encode_folder_to(out, matched.paths, matched.lights, tmp_dir=scratch, **options)


def test_mixed_formats_of_one_depth_encode(tmp_path):
    folder = make(tmp_path, exts=[".png", ".jpg", ".tif", ".jpeg", ".PNG"] * 2)
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    out = pipeline(folder, tmp_path / "out", scratch, method="ptm")
    assert (out / "info.json").is_file()
    assert list(scratch.iterdir()) == []


CASES = {
    "zero-vector": (lambda f: (f / "dirs.lp").write_text((f / "dirs.lp").read_text().replace(
        (f / "dirs.lp").read_text().splitlines()[3], "im02.png 0 0 0")), LpFormatError, "dirs.lp:4: light vector"),
    "bad-lp-line": (lambda f: (f / "dirs.lp").write_text("10\nim00.png 1 2\n"), LpFormatError, "dirs.lp"),
    "missing": (lambda f: (f / "im03.png").unlink(), InputError, "im03.png: image listed in dirs.lp not found"),
    "garbage": (lambda f: (f / "im04.png").write_bytes(b"\x00" * 100), InputError, "im04.png: not a JPEG, PNG or TIFF"),
    "empty-file": (lambda f: (f / "im05.png").write_bytes(b""), InputError, "im05.png: empty"),
    "corrupt-body": (lambda f: (f / "im06.png").write_bytes((f / "im06.png").read_bytes()[:50] + b"\xff" * 50),
                     InputError, "im06.png: corrupt or unreadable"),
    "size": (lambda f: cv2.imwrite(str(f / "im07.png"), picture(7, width=W + 2)), InputError, "im07.png: image is 30x20"),
    "depth": (lambda f: cv2.imwrite(str(f / "im08.png"), picture(8).astype(np.uint16)), InputError, "im08.png: 16-bit"),
    "no-images": (lambda f: [p.unlink() for p in f.glob("*.png")], InputError, "no images"),
    "renamed-all": (lambda f: [p.rename(p.with_name("x" + p.name)) for p in list(f.glob("*.png"))[:N - 1]],
                    InputError, "image listed in dirs.lp not found"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_stack(tmp_path, case):
    spoil, kind, message = CASES[case]
    folder = make(tmp_path)
    spoil(folder)
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    with pytest.raises(kind, match=message):
        pipeline(folder, tmp_path / "out", scratch, method="rbf", planes=6)
    assert not (tmp_path / "out").exists()
    assert list(scratch.iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in", "scratch"]


def test_errors_are_encode_errors():
    assert issubclass(InputError, EncodeError)


def test_bad_option_raises_before_any_work(tmp_path):
    folder = make(tmp_path)
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    (folder / "im01.png").unlink()  # would fail later: the option error must come first
    light_file = read_lp(folder / "dirs.lp")
    with pytest.raises(ValueError, match="planes: rbf takes"):
        encode_folder_to(tmp_path / "out", [folder / n for n in light_file.names], light_file.directions,
                         method="rbf", planes=5, tmp_dir=scratch)
    assert list(scratch.iterdir()) == [] and not (tmp_path / "out").exists()
