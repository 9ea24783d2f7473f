"""Checks and input builders of the hostile-input corpus (see ``conftest.py`` of this folder)."""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

N_LIGHTS, HEIGHT, WIDTH = 12, 24, 32


@dataclass
class Result:
    """What a command did: its exit code, its standard output and its error lines."""

    code: int
    out: str
    err: list[str]

    @property
    def message(self) -> list[str]:
        """The error lines without argparse's usage block."""
        lines, in_usage = [], False
        for line in self.err:
            if line.startswith("usage:"):
                in_usage = True
                continue
            if in_usage and line.startswith(" "):
                continue
            in_usage = False
            lines.append(line)
        return lines


def tree(root) -> dict[str, str]:
    """Every entry below ``root``: relative path -> sha256 of a file, the target of a link, or "dir"."""
    root = Path(root)
    entries = {}
    for path in sorted(root.rglob("*")):
        key = path.relative_to(root).as_posix()
        if path.is_symlink():
            entries[key] = "link:" + os.readlink(path)
        elif path.is_dir():
            entries[key] = "dir"
        elif not path.is_file():  # a FIFO or a device: reading it would block
            entries[key] = "special"
        else:
            entries[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    return entries


def assert_refused(result: Result, *names: str, command: str | None = None) -> str:
    """Exit 2 and one error line naming each of ``names``; return that line."""
    assert result.code == 2, (result.code, result.err, result.out[-500:])
    lines = result.message
    assert len(lines) == 1, lines
    line = lines[0]
    prefix = f"rtiflow {command}: error: " if command else "rtiflow "
    assert line.startswith(prefix) and ": error: " in line, line
    assert "Traceback" not in "\n".join(result.err)
    for name in names:
        assert str(name) in line, (name, line)
    return line


def assert_unchanged(before: dict[str, str], root) -> None:
    """Nothing below ``root`` was added, removed or changed since ``before = tree(root)``."""
    after = tree(root)
    added = sorted(set(after) - set(before))
    removed = sorted(set(before) - set(after))
    changed = sorted(k for k in set(before) & set(after) if before[k] != after[k])
    assert not (added or removed or changed), {"added": added, "removed": removed, "changed": changed}


TEMP_NAME = re.compile(r"(^|/)\.[^/]*(tmp|staging|partial|part)[^/]*$|\.tmp$|\.partial$", re.I)


def leftovers(root) -> list[str]:
    """Temporary files or folders below ``root`` (hidden staging names, ``*.tmp``, ``*.partial``)."""
    return [k for k in tree(root) if TEMP_NAME.search(k)]


# --- inputs ---------------------------------------------------------------------------------------

def light_directions(n: int = N_LIGHTS) -> np.ndarray:
    """``n`` unit directions spread over the upper hemisphere (a Fibonacci spiral)."""
    i = np.arange(n) + 0.5
    z = 1 - i / n * 0.7
    r = np.sqrt(1 - z * z)
    phi = i * np.pi * (3 - np.sqrt(5))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def shaded_image(i: int, height: int = HEIGHT, width: int = WIDTH) -> np.ndarray:
    """An 8-bit RGB image whose shading follows light ``i``."""
    y, x = np.mgrid[0:height, 0:width]
    l = light_directions()[i % N_LIGHTS]
    base = 120 + 50 * l[0] * np.sin(x / 5) + 40 * l[1] * np.cos(y / 4) + 30 * l[2]
    return np.stack([base, 0.8 * base, 0.6 * base + 20], -1).clip(0, 255).astype(np.uint8)


def lp_text(names, vectors) -> str:
    rows = [f"{name} {x:.6f} {y:.6f} {z:.6f}" for name, (x, y, z) in zip(names, vectors)]
    return "\n".join([str(len(names)), *rows]) + "\n"


def write_image_folder(folder: Path, *, count: int = N_LIGHTS) -> Path:
    """``folder`` with ``count`` PNGs ``im00.png ...`` and ``lights.lp``; return it."""
    folder.mkdir(parents=True, exist_ok=True)
    names = [f"im{i:02d}.png" for i in range(count)]
    for i, name in enumerate(names):
        cv2.imwrite(str(folder / name), shaded_image(i)[..., ::-1])
    (folder / "lights.lp").write_text(lp_text(names, light_directions(count)))
    return folder
