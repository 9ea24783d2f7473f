"""The steps of the pipeline on a session folder, as plain functions (no Prefect).

Each step reads its inputs from the session folder (docs/architecture.md, "Session folder"),
calls the library and writes its outputs back there (or into the site), returning paths. The
order they run in is declared once, in :mod:`flows.pipeline`; the Prefect tasks of
:mod:`flows.tasks` are thin wrappers around these, and ``rtiflow demo --no-prefect`` and the
benchmark run them directly, which is how Prefect's overhead is measured.

===============  ====================================================================  ==================
step             library call                                                          writes
===============  ====================================================================  ==================
capture          :func:`dome.capture.simulate_capture` / ``capture`` / ``resume``       raw/, journal
develop          :func:`dome.develop.develop_session`                                  developed/
calibrate        :func:`calib.calibrate.calibrate`, :func:`calib.outputs.write_calibration`  lights.lp, calib.json
profile lights   :func:`calib.profile.read_profile`                                    lights.lp, lights.json
new profile      :func:`calib.calibrate.calibrate`, then ``add_profile_version``         profile version N
encode           :func:`encode.encoder.encode_folder_to`                               encoded/<method>/
evaluate         :func:`encode.evaluation.evaluate_folder`                             quality.json
publish          :func:`publish.site.publish_bundle`                                   SITE/<object-id>/
record           :func:`flows.fingerprint.write_record`                                published.json
===============  ====================================================================  ==================

A recalibration never loses the lights it replaces: the previous ``lights.lp``, ``calib.json``
and ``lights.json`` are copied to ``calib-history/NNN/`` first.

Examples
--------
>>> object_id_for("captures/coin-17")
'coin-17'
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from calib.calibrate import calibrate
from calib.io import ImageStack, led_indices, list_images
from calib.outputs import write_calibration
from calib.profile import add_profile_version, profile_from_calibration, read_profile
from dome.capture import capture, resume_session, simulate_capture, start_session
from dome.develop import develop_session
from dome.sequencer import CaptureSettings
from dome.session import load_session
from encode.bundle import read_bundle
from encode.encoder import encode_folder_to
from encode.evaluation import evaluate_folder
from encode.images import probe_image
from encode.report import write_quality_json
from flows import fingerprint as fp
from flows.dask import capture_executor
from flows.errors import StepError
from flows.settings import CaptureSpec, PipelineSettings
from formats.durable import write_files
from formats.lp import format_lp, read_lp
from publish.site import publish_bundle, validate_object_id

__all__ = [
    "LIGHTS_FILE",
    "calibrate_step",
    "capture_step",
    "develop_step",
    "encode_step",
    "lit_frames",
    "evaluate_step",
    "object_id_for",
    "profile_lights_step",
    "profile_step",
    "publish_step",
    "record_step",
]

Progress = Callable[[int, int], None] | None

LIGHTS_FILE = "lights.lp"
HISTORY_DIR = "calib-history"


def capture_step(captures, spec: CaptureSpec, *, session_id: str, progress: Progress = None) -> Path:
    """Shoot a session, or the frames it still misses when ``captures/session_id`` exists.

    Parameters
    ----------
    captures : path-like
        Folder of the session folders.
    spec : CaptureSpec
        What to shoot, on the simulated or a real dome.
    session_id : str
        Folder name of the session.
    progress : callable(done, total), optional

    Returns
    -------
    Path
        The session folder.

    Raises
    ------
    StepError
        The session is left incomplete (missing LEDs: run it again to resume).
    """
    folder = Path(captures) / session_id
    if (folder / "session.json").exists():
        result = resume_session(folder, progress=progress, port=spec.port, hot_folder=spec.hot_folder)
    elif spec.simulate:
        result = simulate_capture(
            captures, leds=spec.leds, size=tuple(spec.size), faults=list(spec.faults),
            seed=spec.seed, dark=spec.dark, session_id=session_id, progress=progress,
        )
    else:
        profile = read_profile(spec.profile)
        leds = [int(i) for i in profile.leds]
        timing = {} if spec.frame_timeout_s is None else {"frame_timeout_s": spec.frame_timeout_s}
        folder = start_session(
            captures, leds=leds, port=spec.port, hot_folder=spec.hot_folder, dark=spec.dark,
            settings=CaptureSettings(**timing),
            profile={"id": Path(spec.profile).stem, "path": str(Path(spec.profile).resolve()),
                     "version": profile.version},
            object_name=spec.object_name, operator=spec.operator, session_id=session_id,
        )
        result = capture(folder, progress=progress)
    if result.state != "complete":
        raise StepError(f"{folder}: capture {result.state}: {result.summary()}")
    return Path(result.session_dir)


def develop_step(session_dir, *, workers: int = 2, progress: Progress = None) -> Path:
    """Develop the session's RAW frames into ``developed/``; return that folder."""
    folder = Path(session_dir)
    develop_session(folder, workers=workers, progress=progress)
    return folder / "developed"


def _developed(folder: Path) -> list[Path]:
    paths = list_images(folder / "developed")
    if not paths:
        raise StepError(f"{folder / 'developed'}: no developed frames (run the develop step)")
    return paths


def _archive_lights(folder: Path) -> Path | None:
    """Copy the current lights files into ``calib-history/NNN/``; return that folder."""
    current = [folder / n for n in (LIGHTS_FILE, "calib.json", "calib-contact.png", "lights.json")]
    current = [p for p in current if p.exists()]
    if not current:
        return None
    history = folder / HISTORY_DIR
    history.mkdir(exist_ok=True)
    number = 1 + max((int(p.name) for p in history.iterdir() if p.name.isdigit()), default=0)
    target = history / f"{number:03d}"
    target.mkdir()
    for path in current:
        shutil.copy2(path, target / path.name)
    return target


def _calibrate(folder: Path, spheres, progress: Progress):
    """Calibrate the developed frames of ``folder``; write lights.lp, calib.json, the sheet."""
    paths = _developed(folder)
    stack = ImageStack(paths)
    cal = calibrate(stack, names=stack.names, spheres=spheres, progress=progress)
    _archive_lights(folder)
    (folder / "lights.json").unlink(missing_ok=True)
    write_calibration(folder / LIGHTS_FILE, cal, [f"developed/{p.name}" for p in paths], source="developed")
    return cal, paths


def calibrate_step(session_dir, *, spheres=None, progress: Progress = None) -> Path:
    """Light directions from the spheres in the developed frames: ``lights.lp`` + ``calib.json``.

    Returns the ``.lp`` path. Frames without a usable highlight are left out of the ``.lp``
    (``calib.json`` says why). ``spheres``: optional ``(row, col, radius)`` per sphere.
    """
    folder = Path(session_dir)
    _calibrate(folder, spheres, progress)
    return folder / LIGHTS_FILE


def profile_step(session_dir, profile, *, spheres=None, dome_diameter_mm: float | None = None,
                 progress: Progress = None) -> dict:
    """Calibrate a calibration capture and add the result to a dome profile as a new version.

    The older versions stay in the profile file. Returns ``{"profile", "version", "leds"}``.
    """
    folder = Path(session_dir)
    cal, paths = _calibrate(folder, spheres, progress)
    leds = led_indices([p.name for p in paths])
    version = profile_from_calibration(cal, leds, dome_diameter_mm=dome_diameter_mm,
                                       source=str(folder.resolve()),
                                       notes=f"rtiflow recalibrate from session {folder.name}")
    added = add_profile_version(profile, version, label=f"calibration {folder.name}")
    return {"profile": str(Path(profile).resolve()), "version": int(added.version),
            "leds": int(len(added.leds))}


def profile_lights_step(session_dir, profile, *, version: int | None = None) -> Path:
    """Light directions of the session's LEDs from a dome profile: ``lights.lp`` + ``lights.json``."""
    folder = Path(session_dir)
    paths = _developed(folder)
    chosen = read_profile(profile, version=version)
    leds = led_indices([p.name for p in paths])
    try:
        directions = np.array([chosen.direction(led) for led in leds])
    except (KeyError, ValueError, IndexError) as exc:
        raise StepError(f"{folder}: dome profile {profile} lacks an LED of the session: {exc}") from None
    record = {"source": "profile", "profile": str(Path(profile).resolve()), "version": chosen.version}
    _archive_lights(folder)
    for stale in ("calib.json", "calib-contact.png"):
        (folder / stale).unlink(missing_ok=True)
    write_files([
        (folder / LIGHTS_FILE, format_lp([f"developed/{p.name}" for p in paths], directions).encode()),
        (folder / "lights.json", (json.dumps(record, indent=2) + "\n").encode()),
    ])
    return folder / LIGHTS_FILE


def lit_frames(session_dir) -> tuple[list[Path], np.ndarray]:
    """The frames ``lights.lp`` lists (paths relative to the session) and their unit lights.

    A calibration may leave frames out (no usable highlight): only the listed ones count.
    """
    folder = Path(session_dir)
    light_file = read_lp(folder / LIGHTS_FILE)
    paths = [folder / name for name in light_file.names]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise StepError(f"{folder / LIGHTS_FILE} names frames that do not exist: {missing[:3]}")
    return paths, light_file.directions


def encode_step(session_dir, settings: PipelineSettings, *, progress: Progress = None) -> Path:
    """Encode the developed frames with ``lights.lp`` into ``encoded/<method>/``; return it."""
    folder = Path(session_dir)
    paths, lights = lit_frames(folder)
    out = folder / "encoded" / settings.method
    out.parent.mkdir(exist_ok=True)
    header = probe_image(paths[0]) if paths else None
    pixels = header.width * header.height if header else 0
    with capture_executor(pixels) as executor:  # a large capture on Dask: its bands over the cluster
        return Path(encode_folder_to(out, paths, lights, settings.encode_options(), overwrite=True,
                                     progress=progress, executor=executor))


def evaluate_step(session_dir, bundle_dir, *, progress: Progress = None) -> Path:
    """Compare the bundle's renders with the frames at every light: ``quality.json``."""
    folder = Path(session_dir)
    bundle = read_bundle(bundle_dir)
    paths, lights = lit_frames(folder)
    result = evaluate_folder(bundle, paths, lights, progress=progress)  # the held-out lights it records
    result["bundle"]["path"] = str(bundle_dir)
    return Path(write_quality_json(folder / "quality.json", result))


def object_id_for(session_dir) -> str:
    """The site folder name of a session: its id, checked by :mod:`publish`."""
    return validate_object_id(Path(session_dir).name)


def publish_step(session_dir, bundle_dir, site_dir, settings: PipelineSettings) -> dict:
    """Publish the bundle as ``SITE/<session id>/``; return what was published (JSON-ready)."""
    folder = Path(session_dir)
    data = load_session(folder)
    object_id = object_id_for(folder)
    title = settings.title or data.get("object") or object_id
    metadata = {"title": title, "notes": f"rtiflow session {data.get('id', object_id)}"}
    if data.get("operator"):
        metadata["notes"] += f", operator {data['operator']}"
    result = publish_bundle(bundle_dir, site_dir, object_id, title=title, metadata=metadata,
                            keep=settings.keep_versions)
    return {
        "object_id": result.object_id,
        "page": str(Path(result.object_dir) / "index.html"),
        "version": result.version,
        "version_dir": str(result.version_dir),
        "tiled": bool(result.tiled),
        "published": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def record_step(session_dir, settings: PipelineSettings, site_dir, published: dict, *,
                fingerprint: str | None = None) -> Path:
    """Write ``published.json``: what was published, with the session's fingerprint.

    Parameters
    ----------
    session_dir : path-like
    settings : PipelineSettings
        The settings it was processed with (part of the fingerprint).
    site_dir : path-like
        The site it was published into.
    published : dict
        What :func:`publish_step` returned.
    fingerprint : str, optional
        The fingerprint computed before the work (a batch pass); by default it is computed now.

    Returns
    -------
    Path
        The record's path.
    """
    record = fp.make_record(session_dir, settings, site_dir=site_dir, published=published,
                            fingerprint_hex=fingerprint)
    return fp.write_record(session_dir, record)
