"""The README's step-by-step block, run verbatim in a shell, then run again step by step.

Every line of the block is run as written, in an empty folder, with the installed ``rtiflow``
(only the serve line's port is swapped for a free one, so that a busy port 8000 on the test
machine cannot fail the run). Then the steps are run a second time, to show that each can be
re-run without destroying another step's output.
"""

from __future__ import annotations

import json
import re
import socket
import subprocess
import urllib.request
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[2] / "README.md"
STEP_TIMEOUT_S = 900  # an upper bound that only a hung step reaches


def readme_block(heading: str) -> list[str]:
    """The command lines of the first ``bash`` block after ``heading`` (comments kept)."""
    text = README.read_text(encoding="utf-8")
    section = text[text.index(heading):]
    block = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
    return [line for line in block.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def shell(line: str, cwd: Path) -> subprocess.CompletedProcess:
    done = subprocess.run(["bash", "-c", line], cwd=cwd, capture_output=True, text=True, timeout=STEP_TIMEOUT_S)
    assert done.returncode == 0, f"{line}\n--- stderr ---\n{done.stderr[-3000:]}"
    return done


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def walked(tmp_path_factory):
    """The folder after the block ran once (all lines but serve), and the lines."""
    lines = readme_block("## Step by step")
    assert lines[-1].startswith("rtiflow serve site"), lines[-1]
    root = tmp_path_factory.mktemp("readme-steps")
    for line in lines[:-1]:
        shell(line, root)
    return root, lines


def test_every_step_leaves_its_outputs(walked):
    root, _ = walked
    session = root / "captures" / "coin-17"
    assert len(list((session / "raw").glob("led-*.dng"))) == 24
    assert len(list((session / "developed").glob("led-*.png"))) == 24
    assert (session / "lights.lp").read_text().splitlines()[0] == "24"
    assert {p.name for p in (session / "developed").iterdir() if p.is_file()} == {
        f"led-{i:03d}.png" for i in range(1, 25)}, "only frames in the image folder"
    assert (session / "calib.json").is_file() and (session / "calib-contact.png").is_file()
    info = json.loads((root / "bundles" / "coin" / "info.json").read_text())
    assert info["type"] == "bilinear" and info["nplanes"] == 12 and info["rtiflow"]["rate"]["mode"] == "auto"
    quality = json.loads((root / "bundles" / "coin-quality" / "quality.json").read_text())
    assert quality["held_out"]["count"] == 4 and quality["held_out"]["psnr_mean"] > 22
    assert (root / "coin.png").stat().st_size > 0
    assert (root / "site" / "coin" / "index.html").is_file()


def test_serve_line_serves_the_published_page(walked):
    root, lines = walked
    port = free_port()
    line = lines[-1].split("#")[0].replace("--port 8000", f"--port {port}")
    server = subprocess.Popen(["bash", "-c", f"exec {line}"], cwd=root, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        server.stdout.readline()  # the server says where it listens once it does
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/coin/", timeout=60) as answer:
            assert answer.status == 200 and b"<canvas" in answer.read()
    finally:
        server.terminate()
        server.wait(timeout=60)


def test_steps_run_again_keep_each_others_outputs(walked):
    root, lines = walked
    session = root / "captures" / "coin-17"
    lights = (session / "lights.lp").read_bytes()
    report = (session / "calib.json").read_bytes()
    shell(next(l for l in lines if l.startswith("rtiflow develop")), root)
    assert (session / "lights.lp").read_bytes() == lights and (session / "calib.json").read_bytes() == report
    shell(next(l for l in lines if l.startswith("rtiflow calibrate")), root)
    assert (session / "lights.lp").read_bytes() == lights, "the same frames give the same lights"
    encode = next(l for l in lines if l.startswith("rtiflow encode"))
    refused = subprocess.run(["bash", "-c", encode], cwd=root, capture_output=True, text=True, timeout=STEP_TIMEOUT_S)
    assert refused.returncode == 2 and "--overwrite" in refused.stderr
    shell(encode + " --overwrite", root)
    assert (root / "bundles" / "coin" / "info.json").is_file()
