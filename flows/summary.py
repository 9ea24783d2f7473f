"""The one-screen summary of a run: what was captured, how good it is, where it went.

:func:`describe_session` gathers the facts from the session folder (JSON-ready dict: the flows
return it and ``rtiflow demo --json`` writes it); :func:`format_summary` lays them out for the
terminal; :func:`summary_markdown` for the Prefect artifact.

Examples
--------
>>> print(format_bytes(1536), format_bytes(3 * 1024 * 1024))
1.5 KiB 3.0 MiB
>>> summary = {"session_id": "demo", "frames": 16, "leds": 16, "dead_leds": [],
...            "image_size": [160, 120], "lights_source": "spheres",
...            "calibration_error": {"lights": 16, "mean_deg": 0.8, "max_deg": 2.1, "worst_led": 3},
...            "quality": {"in_sample": {"psnr_mean": 38.2, "ssim_mean": 0.97}, "held_out": None},
...            "bundle": {"type": "rbf", "colorspace": "mrgb", "nplanes": 18, "bytes": 48000,
...                       "files": 7, "path": "c/demo/encoded/rbf"},
...            "published": {"page": "site/demo/index.html", "object_id": "demo", "version": "v0001"},
...            "site": "site", "timings": {"capture": 4.0, "develop": 0.5}}
>>> text = format_summary(summary)
>>> "calibration error" in text and "rtiflow serve site" in text
True
"""

from __future__ import annotations

import json
import shlex
from pathlib import Path

from dome.session import load_session
from encode.bundle import read_info
from flows.truth import calibration_error

__all__ = ["describe_session", "format_bytes", "format_summary", "summary_markdown"]


def format_bytes(count: int) -> str:
    """Human size: ``1.5 KiB``."""
    value = float(count)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{value:.1f} GiB"  # pragma: no cover


def _folder_size(folder: Path) -> tuple[int, int]:
    files = [p for p in Path(folder).rglob("*") if p.is_file()]
    return sum(p.stat().st_size for p in files), len(files)


def describe_session(session, *, bundle, quality, published: dict, site, timings: dict,
                     settings=None) -> dict:
    """Collect the summary of a processed session (JSON-ready)."""
    folder = Path(session)
    data = load_session(folder)
    info = read_info(bundle)
    size, files = _folder_size(Path(bundle))
    document = json.loads(Path(quality).read_text(encoding="utf-8")) if quality else {}
    return {
        "session_id": folder.name,
        "session_dir": str(folder),
        "frames": len(data.get("frames") or []),
        "leds": len(data.get("leds") or []),
        "dead_leds": list(data.get("dead_leds") or []),
        "image_size": [info.width, info.height],
        "lights_source": getattr(settings, "lights", "spheres"),
        "calibration_error": calibration_error(folder),
        "quality": {"in_sample": document.get("in_sample"), "held_out": document.get("held_out")},
        "bundle": {"type": info.type, "colorspace": info.colorspace, "nplanes": info.nplanes,
                   "bytes": size, "files": files, "path": str(bundle)},
        "published": published,
        "site": str(site),
        "timings": {k: round(float(v), 3) for k, v in timings.items()},
    }


def _quality_line(part: dict | None, label: str) -> str | None:
    if not part:
        return None
    ssim = f", SSIM {part['ssim_mean']:.3f}" if part.get("ssim_mean") is not None else ""
    low = f" (worst {part['psnr_min']:.1f} dB)" if part.get("psnr_min") is not None else ""
    return f"{label:<18}{part['psnr_mean']:.2f} dB mean PSNR{low}{ssim}"


def _serve_command(site: str) -> str:
    return f"rtiflow serve {shlex.quote(str(site))}"


def format_summary(summary: dict, *, total_s: float | None = None,
                   prefect_startup_s: float | None = None, api: str | None = None) -> str:
    """The terminal summary of a run (about 20 lines)."""
    width, height = summary["image_size"]
    dead = summary.get("dead_leds") or []
    lines = [f"rtiflow session {summary['session_id']}"]
    frames = f"{summary['frames']} of {summary['leds']} LEDs, {width}x{height}"
    if dead:
        frames += f"; dead LEDs {', '.join(map(str, dead))}"
    lines.append(f"{'frames':<18}{frames}")
    error = summary.get("calibration_error")
    if error:
        lines.append(f"{'calibration error':<18}{error['mean_deg']:.2f} deg mean, {error['max_deg']:.2f} deg max "
                     f"(LED {error['worst_led']}) against the simulator's ground truth")
    else:
        lines.append(f"{'lights':<18}from the {summary.get('lights_source', 'spheres')}")
    quality = summary.get("quality") or {}
    for part, label in ((quality.get("in_sample"), "quality (fit)"), (quality.get("held_out"), "quality (unseen)")):
        line = _quality_line(part, label)
        if line:
            lines.append(line)
    bundle = summary["bundle"]
    lines.append(f"{'bundle':<18}{bundle['type']}/{bundle['colorspace']}, {bundle['nplanes']} planes, "
                 f"{format_bytes(bundle['bytes'])} in {bundle['files']} files")
    timings = summary.get("timings") or {}
    if timings:
        steps = ", ".join(f"{name} {seconds:.1f} s" for name, seconds in timings.items())
        lines.append(f"{'time per step':<18}{steps}")
    if total_s is not None:
        extra = f" (Prefect start-up {prefect_startup_s:.1f} s)" if prefect_startup_s is not None else ""
        lines.append(f"{'total':<18}{total_s:.1f} s{extra}")
    if api:
        lines.append(f"{'orchestration':<18}{api}")
    published = summary["published"]
    lines.append(f"{'published page':<18}{published['page']} ({published.get('version', '')})")
    lines.append(f"{'view it':<18}{_serve_command(summary['site'])}   then open "
                 f"http://127.0.0.1:8000/{published['object_id']}/")
    return "\n".join(lines)


def summary_markdown(summary: dict) -> str:
    """The summary as markdown, for a Prefect artifact."""
    return "```\n" + format_summary(summary) + "\n```"
