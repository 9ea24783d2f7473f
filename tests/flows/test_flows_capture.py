"""capture_session on the simulated dome, end to end, on the real Prefect test server."""

from __future__ import annotations

import json

import pytest
from prefect.client.orchestration import get_client
from prefect.client.schemas.filters import ArtifactFilter, ArtifactFilterKey

from flows.capture_flow import capture_session
from flows.fingerprint import pending, read_record
from flows.settings import CaptureSpec, PipelineSettings

SPEC = CaptureSpec(leds=12, size=(160, 120), seed=3)
SETTINGS = PipelineSettings(method="ptm", holdout=6)

pytestmark = pytest.mark.usefixtures("prefect_server")


def test_capture_session_publishes_and_records(tmp_path):
    captures, site = tmp_path / "captures", tmp_path / "site"
    summary = capture_session(str(captures), str(site), SPEC, SETTINGS, session_id="obj-1")

    session = captures / "obj-1"
    assert summary["frames"] == 12 and summary["image_size"] == [160, 120]
    for name in ("raw/led-012.dng", "developed/led-001.png", "lights.lp", "calib.json",
                 "encoded/ptm/info.json", "quality.json", "published.json"):
        assert (session / name).exists(), name
    page = site / "obj-1" / "index.html"
    assert page.exists() and summary["published"]["page"] == str(page)
    assert summary["calibration_error"]["lights"] >= 10
    assert summary["quality"]["in_sample"]["psnr_mean"] > 20
    assert list(summary["timings"]) == ["capture", "develop", "lights", "encode", "evaluate", "publish"]
    assert set(summary["library_s"]) == {"capture", "develop", "lights", "encode", "evaluate", "publish"}
    # the bundle on the site is the one encoded in the session
    info = json.loads((site / "obj-1" / "info.json").read_text())
    assert info["type"] == "ptm"

    # the run's fingerprint makes a batch pass over the same folder a no-op
    record = read_record(session)
    assert record["object_id"] == "obj-1"
    [candidate] = pending(captures, SETTINGS, site_dir=site)
    assert candidate.reason == "up to date"

    # artifacts: the quality table, the link to the page, the summary
    with get_client(sync_client=True) as client:
        keys = ArtifactFilterKey(any_=["quality-obj-1", "page-obj-1", "summary-obj-1"])
        artifacts = client.read_artifacts(artifact_filter=ArtifactFilter(key=keys))
    by_key = {a.key: a for a in artifacts}
    assert set(by_key) == {"quality-obj-1", "page-obj-1", "summary-obj-1"}
    assert by_key["page-obj-1"].type == "markdown" or "index.html" in str(by_key["page-obj-1"].data)
    table = by_key["quality-obj-1"].data
    rows = json.loads(table) if isinstance(table, str) else table
    assert len(rows) == 12 and sum(r["held_out"] for r in rows) == 2
