"""Hostile outputs and light files: no command destroys its inputs; every bad .lp or option is one line.

Output paths that would replace, delete or overwrite an input (``encode IN -o IN --overwrite``,
``-o`` set to the input's parent, a link to the input, a site that is the captures folder), bad
light files and bad encoding options: each is refused before any work, in one line naming the
path or the option, and leaves every file as it was.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from hostile_checks import assert_refused, assert_unchanged, leftovers, light_directions, lp_text, tree


def encode_args(folder, out, *extra):
    return ["encode", folder, "-o", out, "--method", "ptm", *extra]


# --- class 1: outputs that would destroy inputs --------------------------------------------------

@pytest.mark.parametrize("where", ["input", "parent", "link-to-input", "link-to-parent"])
def test_encode_overwrite_never_replaces_what_holds_the_input(cli, images, tmp_path, where):
    target = {"input": images, "parent": tmp_path}.get(where)
    if target is None:
        target = tmp_path / "out-link"
        os.symlink(images if where == "link-to-input" else tmp_path, target)
    before = tree(tmp_path)
    result = cli(*encode_args(images, target, "--overwrite"))
    assert_refused(result, str(target), "input", command="encode")
    assert_unchanged(before, tmp_path)


def test_encode_does_not_replace_a_folder_inside_its_input_folder(cli, images, tmp_path):
    (images / "old-bundle").mkdir()
    (images / "old-bundle" / "notes.txt").write_text("mine")
    before = tree(tmp_path)
    result = cli(*encode_args(images, images / "old-bundle", "--overwrite"))
    assert_refused(result, "old-bundle", "lies inside", command="encode")
    assert_unchanged(before, tmp_path)


def test_encode_may_create_a_new_bundle_inside_its_input_folder(cli, images):
    result = cli(*encode_args(images, images / "bundle"))
    assert result.code == 0, result.err
    assert (images / "bundle" / "info.json").is_file()


def test_encode_refuses_a_light_file_inside_the_folder_it_would_replace(cli, images, tmp_path):
    out = tmp_path / "elsewhere"
    out.mkdir()
    (images / "lights.lp").rename(out / "lights.lp")
    before = tree(tmp_path)
    result = cli(*encode_args(images, out, "--overwrite", "--lp", out / "lights.lp"))
    assert_refused(result, str(out), "lights.lp", command="encode")
    assert_unchanged(before, tmp_path)


def test_library_encoder_refuses_too(images, tmp_path):
    from encode.encoder import encode_folder_to
    from formats.overlap import OverlapError

    before = tree(tmp_path)
    paths = sorted(images.glob("im*.png"))
    with pytest.raises(OverlapError, match="holds the input"):
        encode_folder_to(tmp_path, paths, light_directions(), method="ptm", overwrite=True)
    assert_unchanged(before, tmp_path)


@pytest.mark.parametrize("which", ["images", "bundle"])
def test_evaluate_report_folder_is_not_an_input_folder(cli, images, bundle, tmp_path, which):
    target = images if which == "images" else bundle
    before = tree(tmp_path)
    result = cli("evaluate", bundle, images, "-o", target)
    assert_refused(result, str(target), "report folder", command="evaluate")
    assert_unchanged(before, tmp_path)


def test_evaluate_report_does_not_overwrite_an_input_image(cli, images, bundle, tmp_path):
    lp = images / "lights.lp"
    names = [f"im{i:02d}.png" for i in range(12)]
    (images / names[0]).rename(images / "quality.png")
    lp.write_text(lp_text(["quality.png", *names[1:]], light_directions()))
    report = tmp_path / "report"
    report.mkdir()
    (report / "quality.png").symlink_to(images / "quality.png")
    before = tree(tmp_path)
    result = cli("evaluate", bundle, images, "-o", report)
    assert_refused(result, "quality.png", "input", command="evaluate")
    assert_unchanged(before, tmp_path)


def test_calibrate_dome_file_does_not_overwrite_an_image(cli, images, tmp_path):
    target = images / "im03.png"
    before = tree(tmp_path)
    result = cli("calibrate", images, "-o", tmp_path / "lights.lp", "--dome-out", target,
                 "--sphere", "16,12,8", "--no-refine")
    assert_refused(result, "im03.png", command="calibrate")
    assert_unchanged(before, tmp_path)


def test_calibrate_report_dir_is_not_the_image_folder(cli, images, tmp_path):
    before = tree(tmp_path)
    result = cli("calibrate", images, "-o", tmp_path / "lights.lp", "--report-dir", images)
    assert_refused(result, "--report-dir", "image folder", command="calibrate")
    assert_unchanged(before, tmp_path)


@pytest.mark.parametrize("command", ["batch", "demo"])
def test_site_is_not_the_captures_folder(cli, tmp_path, command):
    captures = tmp_path / "captures"
    captures.mkdir()
    (captures / "keep.txt").write_text("x")
    args = ["batch", captures, captures] if command == "batch" else [
        "demo", "--no-prefect", "--site", captures, "--captures", captures]
    before = tree(tmp_path)
    result = cli(*args)
    assert_refused(result, str(captures), "site", command=command)
    assert_unchanged(before, tmp_path)


def test_recalibrate_site_is_not_the_session(cli, session):
    before = tree(session.parent)
    result = cli("recalibrate", session, "--site", session)
    assert_refused(result, str(session), "site", command="recalibrate")
    assert_unchanged(before, session.parent)


# --- class 4: the calibration's report is kept out of the image folder -----------------------

def test_calibrate_into_the_image_folder_keeps_the_report_out_of_it(cli, session):
    developed = session / "developed"
    result = cli("calibrate", developed, "-o", developed / "lights.lp")
    assert result.code == 0, result.err
    assert (developed / "calib" / "calib.json").is_file() and (developed / "calib" / "calib-contact.png").is_file()
    assert not (developed / "calib-contact.png").exists()
    first = (developed / "lights.lp").read_bytes()
    again = cli("calibrate", developed, "-o", developed / "lights.lp")
    assert again.code == 0, again.err
    assert "calibrated" in again.out and "of 12 images" in again.out, "the sheet is not taken for a frame"
    assert (developed / "lights.lp").read_bytes() == first
    encoded = cli("encode", developed, "-o", session / "bundle", "--method", "ptm")
    assert encoded.code == 0, encoded.err


# --- light files -------------------------------------------------------------------------------

NAMES = [f"im{i:02d}.png" for i in range(12)]
GOOD = lp_text(NAMES, light_directions())


def _rows(text):
    return text.splitlines()


BAD_LP = {
    "empty": ("", "lights.lp"),
    "no count": ("\n".join(_rows(GOOD)[1:]) + "\n", "lights.lp:1"),
    "count too big": ("13\n" + "\n".join(_rows(GOOD)[1:]) + "\n", "announces 13"),
    "count negative": ("-3\n" + "\n".join(_rows(GOOD)[1:]) + "\n", "positive"),
    "count huge": ("99999999999999999999\n" + "\n".join(_rows(GOOD)[1:]) + "\n", "lights.lp"),
    "text vector": (GOOD.replace(_rows(GOOD)[3], "im02.png a b c"), "lights.lp:4"),
    "nan vector": (GOOD.replace(_rows(GOOD)[3], "im02.png nan 0 1"), "lights.lp:4"),
    "inf vector": (GOOD.replace(_rows(GOOD)[3], "im02.png 0 inf 1"), "lights.lp:4"),
    "zero vector": (GOOD.replace(_rows(GOOD)[3], "im02.png 0 0 0"), "lights.lp:4"),
    "two numbers": (GOOD.replace(_rows(GOOD)[3], "im02.png 0.1 0.9"), "lights.lp:4"),
    "duplicate name": (GOOD.replace("im02.png", "im01.png"), "twice"),
    "binary garbage": ("\x00\x01\x02\xff" * 50, "lights.lp"),
    "all below the horizon": (lp_text(NAMES, light_directions() * [1, 1, -1]), "horizon"),
    "unknown image": (GOOD.replace("im02.png", "ghost.png"), "ghost.png"),
}


@pytest.mark.parametrize("case", sorted(BAD_LP))
def test_bad_light_file_is_one_line_naming_it(cli, images, tmp_path, case):
    text, expected = BAD_LP[case]
    (images / "lights.lp").write_bytes(text.encode("latin-1"))
    before = tree(tmp_path)
    result = cli(*encode_args(images, tmp_path / "out"))
    assert_refused(result, "lights.lp", expected, command="encode")
    assert_unchanged(before, tmp_path)


def test_lights_a_little_below_the_horizon_are_fitted_with_a_warning(cli, images, tmp_path):
    vectors = light_directions()
    vectors[[2, 7], 2] = -0.02
    (images / "lights.lp").write_text(lp_text(NAMES, vectors))
    result = cli(*encode_args(images, tmp_path / "out"))
    assert result.code == 0, result.err
    warnings = [l for l in result.err if "horizon" in l]
    assert len(warnings) == 1 and "2 of 12" in warnings[0] and "im02.png" in warnings[0]


def test_light_file_with_crlf_decimal_commas_and_latin1_names_is_read(cli, images, tmp_path):
    (images / "im05.png").rename(images / "Münze.png")
    names = [n if n != "im05.png" else "Münze.png" for n in NAMES]
    text = lp_text(names, light_directions()).replace(".", ",").replace(",png", ".png").replace("\n", "\r\n")
    (images / "lights.lp").write_bytes(text.encode("latin-1"))
    result = cli(*encode_args(images, tmp_path / "out"))
    assert result.code == 0, result.err
    assert (tmp_path / "out" / "info.json").is_file()


def test_two_light_files_ask_for_lp(cli, images, tmp_path):
    (images / "other.lp").write_text(GOOD)
    before = tree(tmp_path)
    result = cli(*encode_args(images, tmp_path / "out"))
    assert_refused(result, "--lp", command="encode")
    assert_unchanged(before, tmp_path)


# --- encoding options ---------------------------------------------------------------------------

BAD_OPTIONS = {
    "quality 0": (["--quality", "0"], "--quality"),
    "quality 101": (["--quality", "101"], "--quality"),
    "quality text": (["--quality", "high"], "--quality"),
    "planes 4": (["--planes", "4"], "--planes"),
    "planes -9": (["--planes", "-9"], "--planes"),
    "holdout 1": (["--holdout", "1"], "--holdout"),
    "holdout 0": (["--holdout", "0"], "--holdout"),
    "workers 0": (["--workers", "0"], "--workers"),
    "sample budget nan": (["--sample-budget", "nan"], "--sample-budget"),
    "sample budget negative": (["--sample-budget", "-5MB"], "--sample-budget"),
    "regularisation inf": (["--regularisation", "inf"], "--regularisation"),
    "regularisation negative": (["--regularisation", "-1"], "--regularisation"),
    "unknown method": (["--method", "jpeg2000"], "--method"),
}


@pytest.mark.parametrize("case", sorted(BAD_OPTIONS))
def test_bad_encoding_option_is_one_line_naming_it(cli, images, tmp_path, case):
    extra, flag = BAD_OPTIONS[case]
    before = tree(tmp_path)
    result = cli(*encode_args(images, tmp_path / "out", *extra))
    assert_refused(result, flag, command="encode")
    assert_unchanged(before, tmp_path)
    assert leftovers(tmp_path) == []


def test_an_output_under_a_file_is_one_line(cli, images, tmp_path):
    (tmp_path / "afile").write_text("")
    before = tree(tmp_path)
    result = cli(*encode_args(images, tmp_path / "afile" / "out"))
    assert_refused(result, "afile", command="encode")
    assert_unchanged(before, tmp_path)


def test_a_failed_encode_leaves_nothing(cli, images, tmp_path):
    (images / "im04.png").write_bytes((images / "im04.png").read_bytes()[:200])
    before = tree(tmp_path)
    result = cli(*encode_args(images, tmp_path / "out"))
    assert_refused(result, "im04.png", command="encode")
    assert_unchanged(before, tmp_path)
    assert not np.any([p.name.startswith(".") for p in tmp_path.iterdir()])


def test_an_image_the_light_file_does_not_name_is_left_out_with_one_note(cli, images, tmp_path):
    (images / "im00.png").rename(images / "stray.png")
    (images / "lights.lp").write_text(lp_text(NAMES[1:], light_directions()[1:]))
    result = cli(*encode_args(images, tmp_path / "out"))
    assert result.code == 0, result.err
    notes = [l for l in result.err if "left out" in l]
    assert len(notes) == 1 and "stray.png" in notes[0]
    assert len(__import__("json").loads((tmp_path / "out" / "info.json").read_text())["lights"]) == 3 * 11
