"""The values the command line shows before any library is loaded: choices, defaults, limits.

``rtiflow --help``, ``--version`` and an argument error must answer at once, so building the
parser imports no library package (each one's ``__init__`` loads numpy, OpenCV or SciPy). The few
library constants a parser needs for its choices and help are repeated here, and
``tests/flows/test_cli_light.py`` checks every one against its source, so they cannot drift: the
library stays the one place that decides, this module only names the value for ``--help``.

The defaults that belong to the command line itself (the simulated dome's LED count and frame
size) are decided here, once, for every command that has the option.

Examples
--------
>>> METHOD in METHODS, DEFAULT_PLANES[METHOD]
(True, 12)
>>> plane_defaults()
'ptm 18, lptm 9, hsh 27, rbf 18, bilinear 12, ycc 18'
"""

from __future__ import annotations

__all__ = [
    "CODEC",
    "CODECS",
    "COLORPROFILE",
    "COLORPROFILES",
    "DEFAULT_PLANES",
    "ENCODE_WORKERS",
    "LEDS",
    "MAX_KEEP",
    "MAX_TITLE_CHARS",
    "METHOD",
    "METHODS",
    "RBF_KERNELS",
    "RESOLUTION",
    "SAMPLE_BUDGET",
    "SIZE",
    "SPACE",
    "SPACES",
    "TONE",
    "TONES",
    "plane_defaults",
    "ycc_split_problem",
]

#: ``encode.options.METHODS``: the encodings, in the order ``--help`` lists them.
METHODS = ("ptm", "lptm", "hsh", "rbf", "bilinear", "ycc")
#: ``encode.options.EncodeOptions.method``: the method that measures best per byte.
METHOD = "bilinear"
#: ``encode.options.DEFAULT_PLANES``: coefficient planes of each method when ``--planes`` is not given.
DEFAULT_PLANES = {"ptm": 18, "lptm": 9, "hsh": 27, "rbf": 18, "bilinear": 12, "ycc": 18}
#: ``encode.options.SPACES`` and ``EncodeOptions.space``: how input images are encoded.
SPACES = ("auto", "srgb", "linear")
SPACE = "auto"
#: ``encode.options.COLORPROFILES`` and ``EncodeOptions.colorprofile``: the space of the planes.
COLORPROFILES = ("sRGB", "RGB")
COLORPROFILE = "sRGB"
#: ``EncodeOptions.resolution``: the bilinear grid side.
RESOLUTION = 12
#: ``EncodeOptions.sample_budget`` as ``encode.options.format_sample_budget`` writes it.
SAMPLE_BUDGET = "32MB"
#: ``EncodeOptions.workers``: threads for decoding and projecting.
ENCODE_WORKERS = 2
#: ``encode.render.RBF_KERNELS``: RBF interpolation kernels of the reference renderer.
RBF_KERNELS = ("sigma", "adaptive")
CODECS = ("jpeg", "webp", "avif")
CODEC = "jpeg"
TONES = ("linear", "srgb")
TONE = "linear"
#: ``publish.metadata.MAX_TITLE_CHARS`` and ``publish.site.MAX_KEEP``.
MAX_TITLE_CHARS = 500
MAX_KEEP = 1000

#: The simulated dome's LED count and the simulated camera's frame size, in every command that
#: simulates (``demo``, ``capture --simulate``, ``dome simulate``): a frame size the viewer shows
#: sharply and keeps the demo to about 140 MB (1024x768 wrote 320 MB).
LEDS = 48
SIZE = "640x480"


def plane_defaults() -> str:
    """The planes of each method as ``--help`` shows them: ``ptm 18, lptm 9, ...``."""
    return ", ".join(f"{method} {DEFAULT_PLANES[method]}" for method in METHODS)


def ycc_split_problem(planes: int, *, split_option: bool = True) -> str:
    """What is wrong when ``ycc`` gets ``planes`` without its own split (``--ycc-planes``).

    The encoder splits ``planes`` in three equal parts (luma, two chroma) and reports the split
    it could not make; the user gave ``--planes``, so the message speaks of that.
    ``split_option``: the command also has ``--ycc-planes`` (``encode``; not ``demo``, ``batch``).

    Examples
    --------
    >>> ycc_split_problem(20)
    'ycc splits the planes in three equal parts: give a multiple of 3 from 6 to 36 (or --ycc-planes NY,NC), got 20'
    >>> ycc_split_problem(40, split_option=False)
    'ycc splits the planes in three equal parts: give a multiple of 3 from 6 to 36, got 40'
    """
    other = " (or --ycc-planes NY,NC)" if split_option else ""
    return f"ycc splits the planes in three equal parts: give a multiple of 3 from 6 to 36{other}, got {planes}"
