"""The encoding options: one frozen, validated :class:`EncodeOptions` for the library, the command
line and the pipeline settings, with the one default of each option.

Examples
--------
>>> EncodeOptions.method, EncodeOptions.quality, EncodeOptions().planes, EncodeOptions(method="hsh").planes
('bilinear', None, 12, 27)
>>> parse_sample_budget("200000px"), parse_sample_budget("48"), format_sample_budget(("MB", 32.0))
(('px', 200000), ('MB', 48.0), '32MB')
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, fields

from encode.errors import OptionError
from encode.resample import PRIOR_FAMILIES
from formats.bundle import CODECS

__all__ = [
    "METHODS",
    "DEFAULT_PLANES",
    "YCC_BASE",
    "YCC_BASES",
    "SPACES",
    "COLORPROFILES",
    "DEFAULT_SAMPLE_BUDGET",
    "EncodeOptions",
    "check_holdout",
    "parse_sample_budget",
    "format_sample_budget",
]

METHODS = ("ptm", "lptm", "hsh", "rbf", "bilinear", "ycc")
#: Planes of each method when none are given. The default method, BILINEAR with 12 planes (and
#: the rate control's per-plane qualities), measures best per byte on RealRTI items 3/7/10 with
#: every 6th light held out: 31.5 dB held-out PSNR at 357 KB mean, where HSH 27 at q95 gives
#: 28.4 dB at 468 KB and BILINEAR 18 at q95 with the former prior 30.2 dB at 848 KB
#: (benchmarks/results/encode_quality.md).
DEFAULT_PLANES = {"ptm": 18, "lptm": 9, "hsh": 27, "rbf": 18, "bilinear": 12, "ycc": 18}
_FIXED_PLANES = {"ptm": (9, 18), "lptm": (6, 9), "hsh": (12, 27)}
#: Interpolation of ``ycc`` bundles, chosen by measurement: on RealRTI items 3/7/10 (every 6th
#: light held out, 18 planes) the bilinear base beats the RBF base at held-out lights by 0.2 dB
#: for the (6,6) layout and 0.35 dB for (10,4), at about the same size, and every viewer
#: renders it the same way (OpenLIME ignores an RBF bundle's sigma). See
#: benchmarks/results/encode_quality.md.
YCC_BASE = "bilinear"
YCC_BASES = ("bilinear", "rbf")
#: How the input images are encoded (``auto``: 8-bit sRGB, 16-bit/float linear).
SPACES = ("auto", "srgb", "linear")
#: Space of the planes: sRGB display values or linear RGB.
COLORPROFILES = ("sRGB", "RGB")
#: How the lights are modelled: one direction per image, or LED positions (:mod:`encode.nearlight`).
LIGHT_MODELS = ("directional", "near")
#: Default sample budget: 32 MB of float32 samples (about 58,000 pixels for 48 lights; the
#: RealRTI scores do not change between 16 and 64 MB).
DEFAULT_SAMPLE_BUDGET = ("MB", 32.0)


def check_holdout(k) -> int | None:
    """Return ``k`` as an int (every k-th light held out, k >= 2), or None; OptionError otherwise.

    Examples
    --------
    >>> check_holdout(6), check_holdout(None)
    (6, None)
    """
    if k is None:
        return None
    if isinstance(k, bool) or not _is_integer(k) or k < 2:
        raise OptionError("holdout", f"holdout must be an integer >= 2, got {k!r}")
    return int(k)


def parse_sample_budget(value) -> tuple[str, float | int]:
    """Parse a sample budget: a number of megabytes (``"64"``, ``"64MB"``) or pixels (``"5e5px"``).

    Examples
    --------
    >>> parse_sample_budget("1.5mb"), parse_sample_budget(("px", 10))
    (('MB', 1.5), ('px', 10))
    """
    if isinstance(value, tuple):
        unit, amount = value
    else:
        match = re.fullmatch(r"\s*([0-9.eE+]+)\s*(mb|px|)\s*", str(value).lower())
        try:
            amount = float(match.group(1)) if match else float("nan")
        except ValueError:
            amount = float("nan")
        unit = "px" if match and match.group(2) == "px" else "MB"
    if unit not in ("MB", "px") or not _is_finite(amount) or amount <= 0:
        raise OptionError(
            "sample_budget",
            f"sample_budget must be a positive number of MB or pixels ('200000px'), got {value!r}",
        )
    return (unit, int(amount)) if unit == "px" else (unit, float(amount))


def format_sample_budget(budget) -> str:
    """The text :func:`parse_sample_budget` reads back as ``budget``: ``"32MB"``, ``"200000px"``.

    Examples
    --------
    >>> format_sample_budget(("px", 200000)), format_sample_budget("1.5")
    ('200000px', '1.5MB')
    """
    unit, amount = parse_sample_budget(budget)
    return f"{amount:g}{unit}" if unit == "MB" else f"{amount}{unit}"


def _is_finite(value) -> bool:
    try:
        return math.isfinite(value)
    except TypeError:
        return False


def _is_integer(value) -> bool:
    try:
        return int(value) == value
    except (TypeError, ValueError, OverflowError):
        return False


def _number(name: str, value, *, rule: str) -> float:
    """``value`` as a finite float, or an OptionError saying ``name must be {rule}``."""
    if isinstance(value, bool) or not _is_finite(value):
        raise OptionError(name, f"{name} must be {rule}, got {value!r}")
    return float(value)


def _integer(name: str, value, low: int, high: int | None, *, rule: str) -> int:
    if isinstance(value, bool) or not _is_integer(value) or value < low or (high is not None and value > high):
        raise OptionError(name, f"{name} must be {rule}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class EncodeOptions:
    """How an image stack is encoded: method, planes, JPEG quality, fit and input options.

    Every value is checked, and normalised, when the object is made: a wrong one raises
    :class:`encode.errors.OptionError` (a ``ValueError``) whose ``option`` attribute names the
    field and whose message starts with it. The class attributes are the defaults, the one place
    the library, ``rtiflow encode`` and :class:`flows.settings.PipelineSettings` take them from.

    Parameters
    ----------
    method : {"ptm", "lptm", "hsh", "rbf", "bilinear", "ycc"}
        The encoding.
    planes : int, optional
        Coefficient planes; None: the method's default (:data:`DEFAULT_PLANES`), or
        ``NY + 2·NC`` of ``ycc_planes``. Always an int once made.
    ycc_planes : (int, int), optional
        ``ycc`` only: luma and chroma planes ``(NY, NC)``, 1 <= NC <= NY; None: ``planes`` split
        in three equal parts. Always a tuple for ``ycc`` once made, None otherwise.
    quality : int, optional
        JPEG quality of every plane image, 1 to 100. None (the default): rate control chooses
        one quality per plane image (:mod:`encode.ratecontrol`) so that the JPEGs cost at most
        0.1 dB of in-sample PSNR, or to meet ``target_kb`` / ``target_psnr``.
    target_kb : float, optional
        The bundle's size in kilobytes (info.json included): the best rendering that fits.
    codec : {"jpeg", "webp", "avif"}
        How the plane images are coded (:data:`formats.bundle.CODECS`). ``jpeg``, the default,
        is relight's layout, the one OpenLIME and relight read; ``avif`` and ``webp`` store one
        greyscale image per plane for rtiflow's viewer. At the same rendered error AVIF needs
        0.75 times JPEG's bytes and WebP 1.00-1.19 times (RealRTI items 3/7/10,
        benchmarks/results/encode_codecs.md); AVIF encodes about 10 times slower.
    light_model : {"directional", "near"}
        ``directional``: the lights are directions (or positions, used as the directions from
        the image centre). ``near``: the lights are LED positions in mm (dome frame) and every
        pixel is corrected for its own light directions and the inverse-square falloff before
        the fit (:mod:`encode.nearlight`); needs ``pixel_size_mm``. The bundle records the
        directions from the image centre either way, so every viewer renders it.
    pixel_size_mm : float, optional
        Size of a pixel on the object plane (mm), written as ``pixelSizeInMM``; needed by ``near``.
    normals : bool
        Also compute surface normals by photometric stereo from the same stack (the robust
        method of :mod:`encode.photometric`) and store them in the bundle as ``normals.png``
        (relight-cli's file: 8-bit, (n + 1)/2), which the viewer's normals modes use.
    target_psnr : float, optional
        A held-out PSNR (dB) as the leave-one-light-out cross-validation predicts it: the fewest
        bytes that reach it (the best the fit allows when it cannot). Not with a given ``sigma``
        or ``regularisation``, which skip the cross-validation.
    sigma : float, optional
        RBF kernel / bilinear prior width (None: cross-validated on the lights).
    regularisation : float, optional
        Bilinear Tikhonov weight (> 0), or ptm/lptm/hsh ridge weight (>= 0, 0 is plain least
        squares); None: cross-validated.
    prior : {"kriging", "gaussian"}
        Bilinear (and bilinear-based ``ycc``): the family of resampling prior the
        cross-validation searches. ``kriging`` (the default) beat relight's Gaussian kernel /
        polynomial prior (``gaussian``) by 0.6-1.7 dB held-out on RealRTI items 3/7/10
        (benchmarks/results/encode_quality.md); a given ``sigma`` always means ``gaussian``.
    resolution : int
        Bilinear (and bilinear-based ``ycc``) grid side, 3 to 20. The default 12 (relight's is
        8) was measured with the kriging prior on RealRTI items 3/7/10, 18 planes: 31.90 dB
        held-out PSNR at 12×12 (601 KB), 30.49 at 8×8 (443 KB), 31.81 at 16×16 (705 KB); 12
        planes at 12×12 (357 KB) still score 31.52 (benchmarks/results/encode_quality.md).
    holdout : int, optional
        Leave every k-th light (k >= 2) out of the fit; None: none.
    space : {"auto", "srgb", "linear"}
        How the input images are encoded (auto: 8-bit sRGB, 16-bit/float linear).
    colorprofile : {"sRGB", "RGB"}
        Space of the planes: sRGB display values or linear RGB.
    sample_budget : str or (str, number)
        Pixel sample for the fit: megabytes (``"32"``, ``"32MB"``) or pixels (``"200000px"``);
        always ``("MB", float)`` or ``("px", int)`` once made.
    workers : int
        Threads for decoding and projecting.
    ycc_base : {"bilinear", "rbf"}
        ``ycc``: interpolation of the bundle (see :data:`YCC_BASE`).

    Attributes
    ----------
    warnings : tuple of str
        Notes on a valid but doubtful choice: a ``ycc`` layout with more luma than chroma planes
        (OpenLIME renders only the first luma plane of each luma-only JPEG).

    Notes
    -----
    Pass the object itself to the encoder: ``encode_folder_to(out, paths, lights, o)``.

    Examples
    --------
    >>> options = EncodeOptions(method="ycc", ycc_planes=(10, 4), holdout=6)
    >>> options.planes, options.ycc_planes, options.quality
    (18, (10, 4), None)
    >>> options.warnings[0][:38]
    'ycc layout 10,4 has more luma than chr'
    >>> EncodeOptions(method="ycc") == EncodeOptions(method="ycc", planes=18, ycc_planes=(6, 6))
    True
    >>> EncodeOptions(method="rbf", planes=7)
    Traceback (most recent call last):
    ...
    encode.errors.OptionError: planes: rbf takes a multiple of 3 from 6 to 36, got 7
    >>> try:
    ...     EncodeOptions(quality=101)
    ... except ValueError as exc:
    ...     print(exc.option)
    quality
    """

    method: str = "bilinear"
    planes: int | None = None
    ycc_planes: tuple[int, int] | None = None
    quality: int | None = None
    target_kb: float | None = None
    target_psnr: float | None = None
    codec: str = "jpeg"
    light_model: str = "directional"
    pixel_size_mm: float | None = None
    normals: bool = False
    sigma: float | None = None
    regularisation: float | None = None
    prior: str = "kriging"
    resolution: int = 12
    holdout: int | None = None
    space: str = "auto"
    colorprofile: str = "sRGB"
    sample_budget: tuple[str, float | int] | str = DEFAULT_SAMPLE_BUDGET
    workers: int = 2
    ycc_base: str = YCC_BASE
    warnings: tuple[str, ...] = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        method, planes, ycc_planes = self.method, self.planes, self.ycc_planes
        if method not in METHODS:
            raise OptionError("method", f"method must be one of {', '.join(METHODS)}, got {method!r}")
        warnings: list[str] = []
        if ycc_planes is not None and method != "ycc":
            raise OptionError("ycc_planes", f"ycc_planes: only for method ycc, not {method}")
        if planes is not None and (isinstance(planes, bool) or not _is_integer(planes)):
            raise OptionError("planes", f"planes: expected an integer, got {planes!r}")
        if method == "ycc":
            if ycc_planes is None:
                total = DEFAULT_PLANES["ycc"] if planes is None else int(planes)
                if total % 3 or not 6 <= total <= 36:  # the split is the planes' own: blame them
                    raise OptionError("planes", f"planes: ycc takes a multiple of 3 from 6 to 36 (NY = NC = "
                                      f"planes/3 unless ycc_planes says otherwise), got {total}")
                ycc_planes = (total // 3, total // 3)
            try:
                ny, nc = (int(v) for v in ycc_planes)
            except (TypeError, ValueError):
                raise OptionError("ycc_planes", f"ycc_planes: expected NY,NC, got {ycc_planes!r}") from None
            if nc < 1 or ny < nc:
                raise OptionError("ycc_planes", f"ycc_planes: need 1 <= NC <= NY, got {ny},{nc}")
            total = ny + 2 * nc
            if planes is not None and int(planes) != total:
                raise OptionError(
                    "ycc_planes", f"ycc_planes: {ny},{nc} makes {total} planes, but planes is {planes}"
                )
            planes, ycc_planes = total, (ny, nc)
            if total % 3 or not 6 <= total <= 36:
                raise OptionError(
                    "ycc_planes", f"ycc_planes: NY + 2·NC must be a multiple of 3 from 6 to 36, got {total}"
                )
            if ny > nc:
                warnings.append(
                    f"ycc layout {ny},{nc} has more luma than chroma planes: OpenLIME mis-renders it "
                    f"(use NY = NC, e.g. {total // 3},{total // 3})"
                )
        elif planes is None:
            planes = DEFAULT_PLANES[method]
        planes = int(planes)
        if method in _FIXED_PLANES and planes not in _FIXED_PLANES[method]:
            allowed = " or ".join(map(str, _FIXED_PLANES[method]))
            raise OptionError("planes", f"planes: {method} takes {allowed}, got {planes}")
        if method in ("rbf", "bilinear") and (planes % 3 or not 6 <= planes <= 36):
            raise OptionError("planes", f"planes: {method} takes a multiple of 3 from 6 to 36, got {planes}")
        quality = None if self.quality is None else _integer(
            "quality", self.quality, 1, 100, rule="an integer from 1 to 100")
        target_kb, target_psnr = self.target_kb, self.target_psnr
        given = [n for n, v in (("quality", quality), ("target_kb", target_kb), ("target_psnr", target_psnr))
                 if v is not None]
        if len(given) > 1:
            raise OptionError(given[1], f"{given[1]}: give only one of quality, target_kb and target_psnr")
        if target_kb is not None:
            target_kb = _number("target_kb", target_kb, rule="a number of kilobytes from 1 to 10000000")
            if not 1 <= target_kb <= 1e7:
                raise OptionError("target_kb", f"target_kb must be a number of kilobytes from 1 to 10000000, got {self.target_kb!r}")
        if target_psnr is not None:
            target_psnr = _number("target_psnr", target_psnr, rule="a PSNR in dB from 10 to 80")
            if not 10 <= target_psnr <= 80:
                raise OptionError("target_psnr", f"target_psnr must be a PSNR in dB from 10 to 80, got {self.target_psnr!r}")
            if self.sigma is not None or self.regularisation is not None:
                raise OptionError("target_psnr", "target_psnr: needs the cross-validation, which a given sigma "
                                  "or regularisation skips")
        sigma = self.sigma
        if sigma is not None:
            sigma = _number("sigma", sigma, rule="a positive number")
            if sigma <= 0:
                raise OptionError("sigma", f"sigma must be a positive number, got {self.sigma!r}")
        regularisation = self.regularisation
        if regularisation is not None:
            polynomial = method in _FIXED_PLANES  # a ridge weight, where 0 is plain least squares
            rule = "a number >= 0" if polynomial else "a positive number"
            regularisation = _number("regularisation", regularisation, rule=rule)
            if regularisation < 0 or (regularisation == 0 and not polynomial):
                raise OptionError("regularisation", f"regularisation must be {rule}, got {self.regularisation!r}")
        resolution = _integer("resolution", self.resolution, 3, 20, rule="an integer from 3 to 20")
        holdout = check_holdout(self.holdout)
        if self.light_model not in LIGHT_MODELS:
            raise OptionError("light_model", f"light_model must be directional or near, got {self.light_model!r}")
        pixel_size_mm = self.pixel_size_mm
        if pixel_size_mm is not None:
            pixel_size_mm = _number("pixel_size_mm", pixel_size_mm, rule="a positive number of mm")
            if not 0 < pixel_size_mm <= 1000:
                raise OptionError("pixel_size_mm", f"pixel_size_mm must be a positive number of mm up to 1000, "
                                  f"got {self.pixel_size_mm!r}")
        if self.light_model == "near" and pixel_size_mm is None:
            raise OptionError("pixel_size_mm", "pixel_size_mm: the near light model needs the pixel size on the "
                              "object plane (or the imaged width in mm)")
        if not isinstance(self.normals, bool):
            raise OptionError("normals", f"normals must be True or False, got {self.normals!r}")
        if self.prior not in PRIOR_FAMILIES:
            raise OptionError("prior", f"prior must be kriging or gaussian, got {self.prior!r}")
        if self.codec not in CODECS:
            raise OptionError("codec", f"codec must be one of {', '.join(CODECS)}, got {self.codec!r}")
        if self.space not in SPACES:
            raise OptionError("space", f"space must be auto, srgb or linear, got {self.space!r}")
        if self.colorprofile not in COLORPROFILES:
            raise OptionError("colorprofile", f"colorprofile must be sRGB or RGB, got {self.colorprofile!r}")
        sample_budget = parse_sample_budget(self.sample_budget)
        workers = _integer("workers", self.workers, 1, None, rule="a positive integer")
        if self.ycc_base not in YCC_BASES:
            raise OptionError("ycc_base", f"ycc_base must be bilinear or rbf, got {self.ycc_base!r}")
        for name, value in (
            ("planes", planes),
            ("ycc_planes", ycc_planes),
            ("quality", quality),
            ("target_kb", target_kb),
            ("target_psnr", target_psnr),
            ("sigma", sigma),
            ("regularisation", regularisation),
            ("resolution", resolution),
            ("holdout", holdout),
            ("sample_budget", sample_budget),
            ("pixel_size_mm", pixel_size_mm),
            ("workers", workers),
            ("warnings", tuple(warnings)),
        ):
            object.__setattr__(self, name, value)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The options a caller sets (every field but ``warnings``).

        Examples
        --------
        >>> EncodeOptions.names()[:4]
        ('method', 'planes', 'ycc_planes', 'quality')
        """
        return tuple(f.name for f in fields(cls) if f.init)
