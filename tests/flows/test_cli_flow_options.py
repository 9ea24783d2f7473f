"""The option errors of ``rtiflow demo``, ``batch`` and ``recalibrate``: one line naming the flag.

Each bad option is refused before Prefect is prepared or any work starts, so these run in this
process without a Prefect server: exit code 2 and one line ``rtiflow CMD: error: --flag: ...``.
"""

from __future__ import annotations

import argparse

import pytest

from flows import runtime
from flows.cli import main
from flows.errors import OptionError
from flows.launch import (
    SETTINGS_FLAGS,
    add_prefect_options,
    add_settings_options,
    check_api_url,
    runner_choice,
    settings_from,
)


def one_error_line(capsys, argv) -> str:
    """Run ``rtiflow *argv``; check exit code 2, no stdout, one stderr line; return it."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert code == 2, err
    assert out == "" and len(lines) == 1, err
    return lines[0]


@pytest.fixture
def folders(tmp_path, monkeypatch):
    """An empty captures folder, a site path, and a session folder (``session.json`` only)."""
    monkeypatch.chdir(tmp_path)  # a Prefect home that a regression would make lands here
    captures = tmp_path / "captures"
    captures.mkdir()
    session = captures / "s1"
    session.mkdir()
    (session / "session.json").write_text("{}\n")
    return captures, tmp_path / "site", session


BATCH_CASES = {
    "quality": (["--quality", "0"], "--quality: ", "must be an integer from 1 to 100, got 0"),
    "quality-high": (["--quality", "101"], "--quality: ", "must be an integer from 1 to 100, got 101"),
    "holdout": (["--holdout", "1"], "--holdout: ", "must be an integer >= 2, got 1"),
    "planes": (["--method", "ptm", "--planes", "27"], "--planes: ", "ptm takes 9 or 18, got 27"),
    "ycc-planes": (["--method", "ycc", "--planes", "7"], "--planes: ", "multiple of 3 from 6 to 36"),
    "lights-profile": (["--lights", "profile"], "--profile: ", "--lights profile needs"),
    "dask-workers": (["--dask-workers", "0"], "--dask-workers: ", "got 0"),
    "dask-address": (["--dask-address", "localhost"], "--dask-address: ", "tcp://HOST:PORT, got 'localhost'"),
    "api-url": (["--api-url", "notaurl"], "--api-url: ", "http:// or https:// URL"),
    "api-url-no-host": (["--api-url", "http://"], "--api-url: ", "got 'http://'"),
    "api-url-bad-port": (["--api-url", "http://localhost:port/api"], "--api-url: ", "got 'http://localhost:port/api'"),
}


@pytest.mark.parametrize("case", sorted(BATCH_CASES))
def test_batch_names_the_bad_option(folders, capsys, case):
    captures, site, _ = folders
    extra, flag, fragment = BATCH_CASES[case]
    before = runtime.current()
    line = one_error_line(capsys, ["batch", captures, site, *extra])
    assert line.startswith(f"rtiflow batch: error: {flag}"), line
    assert fragment in line and "Value error" not in line, line
    assert runtime.current() is before  # refused before Prefect was prepared
    assert not site.exists()


DEMO_CASES = {
    "dask-workers": (["--dask-workers", "0"], "--dask-workers: ", "got 0"),
    "dask-address": (["--dask-address", "tcp://"], "--dask-address: ", "tcp://HOST:PORT"),
    "api-url": (["--api-url", "notaurl"], "--api-url: ", "got 'notaurl'"),
    "ycc-planes": (["--method", "ycc", "--planes", "7"], "--planes: ", "multiple of 3 from 6 to 36"),
    "planes": (["--method", "hsh", "--planes", "9"], "--planes: ", "hsh takes 12 or 27, got 9"),
}


@pytest.mark.parametrize("case", sorted(DEMO_CASES))
def test_demo_names_the_bad_option(folders, capsys, case):
    captures, site, _ = folders
    extra, flag, fragment = DEMO_CASES[case]
    before = runtime.current()
    line = one_error_line(capsys, ["demo", "--captures", captures / "demo", "--site", site, *extra])
    assert line.startswith(f"rtiflow demo: error: {flag}"), line
    assert fragment in line, line
    assert runtime.current() is before
    assert not site.exists() and not (captures / "demo").exists()


def test_recalibrate_names_a_bad_api_url(folders, capsys):
    _, _, session = folders
    before = runtime.current()
    line = one_error_line(capsys, ["recalibrate", session, "--api-url", "localhost:4200"])
    assert line.startswith("rtiflow recalibrate: error: --api-url: "), line
    assert "got 'localhost:4200'" in line
    assert runtime.current() is before


def settings_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    add_settings_options(parser)
    add_prefect_options(parser)
    return parser


@pytest.mark.parametrize("argv, option", [
    (["--quality", "0"], "--quality"),
    (["--holdout", "1"], "--holdout"),
    (["--method", "lptm", "--planes", "18"], "--planes"),
    (["--lights", "profile"], "--profile"),
])
def test_settings_errors_carry_the_flag_as_data(argv, option):
    with pytest.raises(OptionError) as caught:
        settings_from(settings_parser().parse_args(argv))
    assert caught.value.option == option
    assert str(caught.value) == f"{option}: {caught.value.problem}"
    assert not caught.value.problem.startswith((option, "Value error"))


def test_every_settings_option_has_its_flag():
    parser = settings_parser()
    flags = {flag for action in parser._actions for flag in action.option_strings}
    assert {"--lights", "--profile", "--method", "--planes", "--quality", "--holdout"} <= set(SETTINGS_FLAGS.values())
    assert set(SETTINGS_FLAGS.values()) <= flags
    settings = settings_from(parser.parse_args(["--lights", "profile", "--profile", "dome.json", "--quality", "80"]))
    assert (settings.lights, settings.profile, settings.quality) == ("profile", "dome.json", 80)


def test_runner_choice_names_each_option():
    with pytest.raises(OptionError) as caught:
        runner_choice(argparse.Namespace(dask_workers=-1, dask_address=None))
    assert caught.value.option == "--dask-workers"
    with pytest.raises(OptionError) as caught:
        runner_choice(argparse.Namespace(dask_workers=None, dask_address="10.0.0.5:8786"))
    assert caught.value.option == "--dask-address"
    with pytest.raises(OptionError) as caught:
        runner_choice(argparse.Namespace(dask_workers=2, dask_address="tcp://10.0.0.5:8786"))
    assert caught.value.option == "--dask-address" and "--dask-workers" in caught.value.problem
    assert runner_choice(argparse.Namespace(dask_workers=None, dask_address="tcp://10.0.0.5:8786")).uses_dask
    assert not runner_choice(argparse.Namespace()).uses_dask


@pytest.mark.parametrize("url", ["http://127.0.0.1:4200/api", "https://prefect.example.org/api", None])
def test_good_api_urls_pass(url):
    assert check_api_url(url) == url


@pytest.mark.parametrize("url", ["notaurl", "localhost:4200", "ftp://host/api", "http://", "http://[::1/api"])
def test_bad_api_urls_name_the_option(url):
    with pytest.raises(OptionError) as caught:
        check_api_url(url)
    assert caught.value.option == "--api-url" and repr(url) in caught.value.problem
