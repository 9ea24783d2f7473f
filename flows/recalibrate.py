"""The recalibration flow: new lights, then re-encode and republish what used the old ones.

Two cases, one flow (:func:`recalibrate`):

- **a capture** (no ``profile``): its lights are estimated again from the spheres in its own
  frames (optionally with the spheres given by hand), then it is encoded, evaluated and
  published again. The previous ``lights.lp`` / ``calib.json`` are kept in
  ``calib-history/NNN/`` and the previous published version stays in the site's
  ``_versions/<id>/``.
- **a dome profile** (``profile=PROFILE.json``): the capture is a calibration capture (spheres
  under every LED); its lights become a new version of the profile (older versions are kept in
  the file), and every published session of ``captures`` whose lights came from that profile
  (its ``published.json`` says so, latest version) is processed again with its own recorded
  settings and site.

Both go through the pipeline of :mod:`flows.pipeline`. The flow object is made on first use
(:mod:`flows.deferred`): importing this module does not import Prefect.

Examples
--------
>>> import tempfile
>>> sessions_using_profile(tempfile.mkdtemp(), "dome.json")
[]
"""

import time
from pathlib import Path

from flows import pipeline
from flows.batch import chain_error, submit_pipeline
from flows.deferred import deferred, public_name
from flows.errors import BatchError, FlowsError
from flows.fingerprint import fingerprint, read_record
from flows.lightchange import light_change, lp_lights, profile_lights
from flows.settings import PipelineSettings

__all__ = ["recalibrate", "sessions_using_profile"]


def sessions_using_profile(captures, profile) -> list[tuple[Path, dict]]:
    """Published sessions of ``captures`` whose lights follow the latest version of ``profile``."""
    wanted = str(Path(profile).resolve())
    found = []
    for folder in sorted(p for p in Path(captures).iterdir() if (p / "session.json").is_file()):
        record = read_record(folder)
        recorded = (record or {}).get("settings") or {}
        if (recorded.get("lights") == "profile" and recorded.get("profile_version") is None
                and recorded.get("profile") and str(Path(recorded["profile"]).resolve()) == wanted):
            found.append((folder, record))
    return found


def _recalibrate(
    session: str,
    site: str | None = None,
    settings: PipelineSettings | None = None,
    profile: str | None = None,
    captures: str | None = None,
    spheres: list[tuple[float, float, float]] | None = None,
    dome_diameter_mm: float | None = None,
) -> dict:
    """Recalibrate ``session`` (or a dome profile from it) and republish what used the lights.

    Parameters
    ----------
    session : str
        The capture to recalibrate, or the calibration capture of a dome profile.
    site : str, optional
        Site to republish ``session`` into (capture case; default: the site it was published to).
    settings : PipelineSettings, optional
        Processing settings of the capture case (default: those recorded when it was published).
    profile : str, optional
        Dome profile file: add a version from ``session`` and republish its users in ``captures``.
    captures : str, optional
        Folder of the sessions to republish in the profile case.
    spheres : list of (row, col, radius), optional
        Spheres given by hand, in pixels.
    dome_diameter_mm : float, optional
        Recorded in the new profile version.

    Returns
    -------
    dict
        ``lights`` (the new .lp, or the profile version), ``light_change`` (how far the lights
        moved from the ones they replace: :meth:`flows.lightchange.LightChange.as_dict`, or
        None when there were none) and ``republished``: {session id: page}.

    Raises
    ------
    FlowsError
        A dome profile without ``captures``, or a capture never published and no ``site``.
    BatchError
        Some sessions of the profile failed to republish (the others are republished).
    """
    from flows import tasks

    started = time.perf_counter()
    folder = Path(session)
    if profile is None:
        return _recalibrate_capture(folder, site, settings, spheres, started)
    if captures is None:
        raise FlowsError("recalibrating a dome profile needs captures= (the sessions to republish)")
    if not (folder / "developed").is_dir():
        tasks.develop_task(str(folder))
    before = profile_lights(profile)
    added = tasks.profile_task(str(folder), profile, dome_diameter_mm)
    change = light_change(before, profile_lights(profile, added["version"]))
    chains = {}
    for user, record in sessions_using_profile(captures, profile):
        user_settings = PipelineSettings(**record["settings"])
        user_site = record.get("site") or site
        fp = fingerprint(user, user_settings, site_dir=user_site)
        chains[user.name] = (submit_pipeline(str(user), user_site, user_settings, fingerprint=fp),
                             Path(user_site) / user.name / "index.html")
    return _collect({"lights": added, "light_change": change and change.as_dict()}, chains, started)


def _recalibrate_capture(folder: Path, site, settings, spheres, started) -> dict:
    from flows import tasks

    record = read_record(folder) or {}
    if settings is None:
        settings = PipelineSettings(**record["settings"]) if record.get("settings") else PipelineSettings()
    if settings.lights != "spheres":
        settings = settings.model_copy(update={"lights": "spheres", "profile": None,
                                               "profile_version": None})
    site = site or record.get("site")
    if not site:
        raise FlowsError(f"{folder} was never published: give site=")
    if not (folder / "developed").is_dir():
        tasks.develop_task(str(folder))
    before = lp_lights(folder / "lights.lp")
    done = pipeline.run_tasks(pipeline.session_values(str(folder), str(site), settings, spheres=spheres),
                              skip=("develop",))
    change = light_change(before, lp_lights(done["lights"]))
    return {"lights": done["lights"], "light_change": change and change.as_dict(), "quality": done["quality"],
            "republished": {folder.name: done["published"]["page"]},
            "seconds": round(time.perf_counter() - started, 3)}


def _collect(result: dict, chains: dict, started: float) -> dict:
    republished, failed = {}, {}
    for name, (chain, page) in chains.items():
        error = chain_error(chain)
        if error:
            failed[name] = error
        else:
            republished[name] = str(page)
    result.update(republished=republished, failed=failed,
                  seconds=round(time.perf_counter() - started, 3))
    if failed:
        raise BatchError(f"{len(failed)} of {len(chains)} sessions failed to republish: "
                         + "; ".join(f"{n}: {e}" for n, e in failed.items()))
    return result


def _define() -> dict:
    from prefect import flow

    return {"recalibrate": public_name(flow(name="recalibrate", validate_parameters=True)(_recalibrate),
                                       "recalibrate")}


__getattr__ = deferred(globals(), ("recalibrate",), _define)
