"""Prefect artifacts of a run: the quality table and the link to the published page.

Artifact keys must be lowercase letters, digits and dashes for Prefect to list them on its
Artifacts page; :func:`artifact_key` makes one from a session id.

Examples
--------
>>> artifact_key("quality", "20240517-101500_Coin.2")
'quality-20240517-101500-coin-2'
>>> rows = quality_rows({"lights": [{"index": 0, "name": "led-001.png", "held_out": False,
...                                  "psnr": 38.123, "ssim": 0.97654, "mae": 1.5}]})
>>> rows[0]["psnr_db"], rows[0]["ssim"]
(38.12, 0.9765)
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

__all__ = ["artifact_key", "create_run_artifacts", "quality_rows"]


def artifact_key(kind: str, name: str) -> str:
    """Return a valid Prefect artifact key ``<kind>-<name>``."""
    slug = re.sub(r"[^a-z0-9]+", "-", f"{kind}-{name}".lower()).strip("-")
    return slug[:100] or kind


def _rounded(value, digits: int):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return None if value is None else str(value)
    return round(float(value), digits)


def quality_rows(quality: dict) -> list[dict]:
    """One row per light of a ``quality.json`` document, for a table artifact."""
    rows = []
    for entry in quality.get("lights", []):
        rows.append({
            "light": int(entry.get("index", len(rows))) + 1,
            "image": entry.get("name", ""),
            "held_out": bool(entry.get("held_out", False)),
            "psnr_db": _rounded(entry.get("psnr"), 2),
            "ssim": _rounded(entry.get("ssim"), 4),
        })
    return rows


def create_run_artifacts(session_id: str, *, quality_path=None, page=None, site_dir=None,
                         summary_markdown: str | None = None) -> list[str]:
    """Create the run's artifacts (inside a flow or task run); return their keys.

    Parameters
    ----------
    session_id : str
        Names the artifacts.
    quality_path : path, optional
        ``quality.json``: becomes the quality table.
    page : path, optional
        The published ``index.html``: becomes a link artifact (``file://`` URL).
    site_dir : path, optional
        Named in the markdown with the command that serves it.
    summary_markdown : str, optional
        Extra markdown (the run's summary).
    """
    from prefect.artifacts import (
        create_link_artifact,
        create_markdown_artifact,
        create_table_artifact,
    )

    keys = []
    if quality_path is not None and Path(quality_path).exists():
        quality = json.loads(Path(quality_path).read_text(encoding="utf-8"))
        key = artifact_key("quality", session_id)
        create_table_artifact(table=quality_rows(quality), key=key,
                              description=f"PSNR and SSIM per light, session {session_id}")
        keys.append(key)
    if page is not None:
        key = artifact_key("page", session_id)
        uri = Path(page).resolve().as_uri()
        create_link_artifact(link=uri, link_text=f"published page of {session_id}", key=key,
                             description="The published viewer page (open it through rtiflow serve)")
        keys.append(key)
    lines = []
    if summary_markdown:
        lines.append(summary_markdown)
    if site_dir is not None:
        lines.append(f"View it: `rtiflow serve {site_dir}` then open http://127.0.0.1:8000/")
    if lines:
        key = artifact_key("summary", session_id)
        create_markdown_artifact(markdown="\n\n".join(lines), key=key,
                                 description=f"rtiflow run summary, session {session_id}")
        keys.append(key)
    return keys
