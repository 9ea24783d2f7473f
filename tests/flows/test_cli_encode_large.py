"""``rtiflow encode`` for large captures: ``--tiles``, ``--dask-workers``, ``--tmp-dir``."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from flows.cli import main
from formats.lp import write_lp
from publish.bundle import check_bundle
from test_encode_streaming import write_stack  # tests/encode, on sys.path via the root conftest.py


@pytest.fixture(scope="module")
def stack(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("large") / "in"
    paths, lights = write_stack(folder, 200, 180)
    write_lp(folder / "lights.lp", [p.name for p in paths], lights)
    return folder


def _digest(folder: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            digest.update(str(path.relative_to(folder)).encode() + path.read_bytes())
    return digest.hexdigest()


def test_tiles_and_a_dask_cluster(stack, tmp_path, capsys):
    assert main(["encode", str(stack), "-o", str(tmp_path / "one"), "--planes", "9"]) == 0
    assert main(["encode", str(stack), "-o", str(tmp_path / "dask"), "--planes", "9", "--dask-workers", "2",
                 "--tmp-dir", str(tmp_path)]) == 0
    assert _digest(tmp_path / "one") == _digest(tmp_path / "dask")  # the same bytes as one process
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dask", "one"]  # no temporary left behind
    assert main(["encode", str(stack), "-o", str(tmp_path / "tiled"), "--planes", "9", "--tiles",
                 "--tile-size", "64"]) == 0
    summary = check_bundle(tmp_path / "tiled")
    assert summary.layout == "deepzoom" and len(summary.planes) == 3
    out = capsys.readouterr().out
    assert "tiled: bilinear" in out
    assert main(["relight", str(tmp_path / "tiled"), "--light", "0", "0", "1", "-o", str(tmp_path / "r.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "plane_0.dzi: a DeepZoom bundle (encode --tiles)" in err[0]


@pytest.mark.parametrize("argv, message", [
    (["--tiles", "--codec", "avif"], "--tiles: DeepZoom tiles hold JPEG planes, not --codec avif"),
    (["--tiles", "--tile-size", "8"], "--tile-size: must be in 16..4096, got 8"),
    (["--dask-workers", "0"], "--dask-workers: must be an integer >= 1, got 0"),
    (["--dask-workers", "2", "--dask-address", "tcp://127.0.0.1:8786"], "--dask-address: not allowed with --dask-workers (give one of them)"),
    (["--tmp-dir", "/nonexistent/rtiflow"], "--tmp-dir: /nonexistent/rtiflow is not a folder"),
], ids=["tiles-avif", "tile-size", "dask-workers", "both", "tmp-dir"])
def test_bad_large_capture_options_are_one_line(stack, tmp_path, capsys, argv, message):
    assert main(["encode", str(stack), "-o", str(tmp_path / "out"), *argv]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert err == [f"rtiflow encode: error: {message}"] and not (tmp_path / "out").exists()
