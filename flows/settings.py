"""The settings of the flows: what to capture and how to process a capture.

Both are pydantic models, so Prefect validates them as flow parameters and the UI of a Prefect
server shows them as forms; both turn into plain JSON for the session folder and for the
fingerprint that tells :func:`flows.batch.process_pending` whether a capture is up to date.

Examples
--------
>>> CaptureSpec(leds=16, size=(160, 120)).simulate
True
>>> PipelineSettings(method="ycc").encode_options().ycc_planes
(6, 6)
>>> PipelineSettings().quality == EncodeOptions.quality
True
>>> try:
...     PipelineSettings(lights="profile")
... except ValueError as exc:
...     print(exc.errors()[0]["msg"])
Value error, lights='profile' needs a profile path
"""

from __future__ import annotations

import time
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from encode.options import METHODS, EncodeOptions

__all__ = ["CaptureSpec", "PipelineSettings", "check_session_id", "new_session_id", "parse_size"]


def new_session_id(prefix: str = "") -> str:
    """A session id from the clock: ``[prefix-]YYYYMMDD-HHMMSS``."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return f"{prefix}-{stamp}" if prefix else stamp


def check_session_id(text: str) -> str:
    """Return ``text`` if it can name a session folder (and a site object), else raise ValueError.

    The rule is the session folder's own (:func:`dome.session.check_session_id`).

    Examples
    --------
    >>> check_session_id("coin-17")
    'coin-17'
    """
    from dome.session import check_session_id as session_rule

    return session_rule(text)


def parse_size(text: str) -> tuple[int, int]:
    """Parse ``"WIDTHxHEIGHT"`` into ``(width, height)``; raise ValueError naming the rule.

    Examples
    --------
    >>> parse_size("1024x768")
    (1024, 768)
    """
    from dome.kinds import check_simulated_size

    try:
        width, height = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise ValueError(f"size must look like 1024x768, got {text!r}") from None
    return check_simulated_size((width, height))


class CaptureSpec(BaseModel):
    """How a capture session is shot: on the simulated dome and camera, or on a real dome.

    Parameters
    ----------
    simulate : bool
        Use the pty firmware simulator and the simulated camera (writes ``simulator.json``, the
        ground truth).
    leds : int
        LEDs of the simulated dome (all are shot).
    size : (int, int)
        Simulated image ``(width, height)``.
    seed : int
        Seed of the simulated scene, noise and faults.
    faults : list of str
        Simulated faults (see :data:`dome.capture.ALL_FAULTS`).
    port, hot_folder, profile : str, optional
        A real dome: its serial port, the camera's hot folder, and the dome profile that lists
        the LEDs to shoot.
    dark : bool
        Also shoot a dark frame.
    frame_timeout_s : float, optional
        Real dome: how long to wait for the camera's file after a shot before shooting again
        (default: the sequencer's).
    object_name, operator : str
        Recorded in session.json.
    """

    model_config = ConfigDict(extra="forbid")

    simulate: bool = True
    leds: int = Field(16, ge=1, le=9999)
    size: tuple[int, int] = (160, 120)
    seed: int = 0
    faults: list[str] = Field(default_factory=list)
    port: str | None = None
    hot_folder: str | None = None
    profile: str | None = None
    dark: bool = False
    frame_timeout_s: float | None = Field(None, gt=0)
    object_name: str = ""
    operator: str = ""

    @model_validator(mode="after")
    def _check(self) -> CaptureSpec:
        from dome.kinds import ALL_FAULTS

        unknown = sorted(set(self.faults) - set(ALL_FAULTS))
        if unknown:
            raise ValueError(f"faults must be among {', '.join(ALL_FAULTS)}; got {', '.join(unknown)}")
        if not self.simulate:
            missing = [n for n in ("port", "hot_folder", "profile") if not getattr(self, n)]
            if missing:
                raise ValueError(f"a capture on a real dome needs {', '.join(missing)}")
        from dome.kinds import check_simulated_size

        check_simulated_size(tuple(self.size))
        return self


class PipelineSettings(BaseModel):
    """How a capture becomes a published page: lights, encoding, publication.

    Parameters
    ----------
    lights : {"spheres", "profile"}
        Light directions from the spheres in the frames, or from a dome profile.
    profile : str, optional
        Dome profile file (needed for ``lights="profile"``).
    profile_version : int, optional
        Profile version to use (default: the latest).
    method : str
        Encoder: ptm, lptm, hsh, rbf, bilinear or ycc.
    planes : int, optional
        Coefficient planes (default: the encoder's for the method).
    quality : int, optional
        JPEG quality of every plane image (default: chosen per plane by the rate control).
    target_kb : float, optional
        Size of the bundle in kilobytes, instead of a quality.
    holdout : int, optional
        Hold out every k-th light from the fit, to measure quality at unseen lights.
    develop_workers, encode_workers : int
        Threads of the development and of the encoder inside one task.

    The encoding fields (method, planes, quality, target_kb, holdout, encode_workers) take their defaults
    from :class:`encode.options.EncodeOptions`, which also checks them.
    title : str, optional
        Title of the published page (default: the session's object name or id).
    keep_versions : int
        Published versions kept per object.
    """

    model_config = ConfigDict(extra="forbid")

    lights: Literal["spheres", "profile"] = "spheres"
    profile: str | None = None
    profile_version: int | None = None
    method: Literal[METHODS] = EncodeOptions.method
    planes: int | None = EncodeOptions.planes
    # the encoding fields are checked by EncodeOptions (the model check below): one rule each
    quality: int | None = EncodeOptions.quality
    target_kb: float | None = EncodeOptions.target_kb
    holdout: int | None = EncodeOptions.holdout
    develop_workers: int = Field(2, ge=1)
    encode_workers: int = EncodeOptions.workers
    title: str | None = None
    keep_versions: int = Field(5, ge=1)

    @model_validator(mode="after")
    def _check(self) -> PipelineSettings:
        if self.lights == "profile" and not self.profile:
            raise ValueError("lights='profile' needs a profile path")
        self.encode_options()  # an OptionError (a ValueError) names the option
        return self

    def encode_options(self) -> EncodeOptions:
        """The options of :func:`encode.encoder.encode_folder_to`, the others at their defaults."""
        return EncodeOptions(method=self.method, planes=self.planes, quality=self.quality,
                             target_kb=self.target_kb, holdout=self.holdout, workers=self.encode_workers)

    def fingerprint_fields(self) -> dict:
        """The settings that change what is published (worker counts do not)."""
        return self.model_dump(exclude={"develop_workers", "encode_workers"})
