"""The hostile-input corpus: what an attacker or a careless user gives every command.

Each case runs the real command line in-process (``flows.cli.main``) on real files and asserts
the three things a refusal owes its user (:func:`assert_refused`): exit code 2, one error line
that names the file or the option at fault, and nothing written, replaced or left half-made
(:func:`tree` before and after). Tolerant inputs assert the correct result instead.

The inputs are built once per test session (a simulated capture, its developed frames, a small
bundle) and copied into each test's own folder, so a case that damages its copy harms no other.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from flows.cli import main
from hostile_checks import Result, write_image_folder


@pytest.fixture
def cli(capsys):
    """Run ``rtiflow ARGV...`` in this process; return its :class:`Result`."""

    def run(*argv) -> Result:
        capsys.readouterr()
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:  # argparse's own refusals
            code = exc.code if isinstance(exc.code, int) else 2
        captured = capsys.readouterr()
        return Result(code, captured.out, [l for l in captured.err.splitlines() if l.strip()])

    return run


@pytest.fixture(scope="session")
def _built(tmp_path_factory):
    """Inputs built once: an image folder and a bundle encoded from it."""
    root = tmp_path_factory.mktemp("hostile-inputs")
    images = write_image_folder(root / "images")
    code = main(["encode", str(images), "-o", str(root / "bundle"), "--method", "ptm", "--quality", "90"])
    assert code == 0
    return root


@pytest.fixture
def images(_built, tmp_path) -> Path:
    """A fresh copy of a folder of 12 small PNGs and its ``lights.lp``."""
    return Path(shutil.copytree(_built / "images", tmp_path / "images"))


@pytest.fixture
def bundle(_built, tmp_path) -> Path:
    """A fresh copy of a small PTM bundle (info.json + plane JPEGs)."""
    return Path(shutil.copytree(_built / "bundle", tmp_path / "bundle"))


@pytest.fixture(scope="session")
def _session(tmp_path_factory):
    """A simulated capture (12 LEDs, 96x72, a dark frame), developed, built once."""
    from dome.capture import simulate_capture
    from dome.develop import develop_session

    root = tmp_path_factory.mktemp("hostile-session")
    result = simulate_capture(root, leds=12, size=(96, 72), dark=True, session_id="s1")
    assert result.state == "complete"
    develop_session(result.session_dir)
    return Path(result.session_dir)


@pytest.fixture
def session(_session, tmp_path) -> Path:
    """A fresh copy of a developed simulated session folder (``raw/``, ``developed/``, journal)."""
    return Path(shutil.copytree(_session, tmp_path / "captures" / _session.name, symlinks=True))
