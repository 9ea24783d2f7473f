"""The encoding pipeline: images and lights in, a relight bundle out, in bounded memory.

1. Check the options (an :class:`encode.options.EncodeOptions`) and every image header (size,
   bit depth) before any work.
2. Decode each fit image once, on ``workers`` threads, into a disk-backed pixel stack
   (:mod:`encode.stack`) and copy a fixed random sample of its pixels (``sample_budget``).
3. Fit the method on the sample (:mod:`encode.fit_bases`): basis, quantisation, and the
   cross-validated kernel widths.
4. Project and quantise the stack band by band on ``workers`` threads into the uint8 planes
   (OpenBLAS held to one thread from step 3 on, for the process: the workers are the
   parallelism, see :func:`encode.fit.one_blas_thread`).

Images above :data:`formats.bands.WHOLE_DECODE_BYTES` are decoded band by band, the planes
go to a disk-backed :class:`formats.planefile.PlaneFile`, and large JPEG plane images are coded
strip by strip (:func:`encode.codecs.write_jpeg_strips`): the peak memory of
:func:`encode_folder_to` is the sample, a few bands per worker and a strip per writer, whatever
the image's size. The stack and plane files live in a temporary folder that is removed at the
end, success or not.

Examples
--------
>>> holdout_indices(14, 6).tolist()
[5, 11]
>>> EncodeOptions(method="ycc", holdout=6).ycc_planes  # what encode_images(..., options) takes
(6, 6)
"""

from __future__ import annotations

import dataclasses
import io
import threading
from pathlib import Path

import numpy as np
from PIL import Image

from encode.bundle import Bundle, BundleInfo, jpeg_count, write_bundle
from encode.errors import InputError
from encode.fit import one_blas_thread
from encode.fit_bases import fit_method
from encode.images import check_images
from encode.nearlight import GRID as NEAR_GRID
from encode.nearlight import NearLights, correct_stack
from encode.normals import normal_maps_from_stack, normals_to_rgb8
from encode.options import (
    DEFAULT_PLANES,
    METHODS,
    YCC_BASE,
    EncodeOptions,
    check_holdout,
    parse_sample_budget,
)
from encode.ratecontrol import RateChoice, choose_rate
from encode.remote import PlanesFile, StackFile, band_groups, decode_image, project_bands, run_tasks
from encode.render import render
from encode.stack import PixelStack, band_rows_for, run_parallel
from formats.bands import decodes_whole, release_free_memory
from formats.bundle import CODECS, NORMALS_FILE
from formats.info_json import format_info
from formats.overlap import check_outside_inputs
from formats.planefile import PlaneFile

__all__ = [
    "METHODS",
    "DEFAULT_PLANES",
    "YCC_BASE",
    "holdout_indices",
    "parse_sample_budget",
    "EncodeOptions",
    "encode_images",
    "encode_folder_to",
]

# METHODS, DEFAULT_PLANES, YCC_BASE and parse_sample_budget are re-exported from encode.options,
# where the options and their defaults live.


def holdout_indices(n: int, k: int | None) -> np.ndarray:
    """Return the lights left out of the fit with ``--holdout k``: indices k−1, 2k−1, ... < n.

    Parameters
    ----------
    n : int
        Number of lights.
    k : int or None
        Every k-th light is held out (k >= 2); None holds out nothing (else
        :class:`encode.errors.OptionError` naming ``holdout``).

    Examples
    --------
    >>> holdout_indices(5, None).tolist(), holdout_indices(7, 3).tolist()
    ([], [2, 5])
    """
    k = check_holdout(k)
    if k is None:
        return np.zeros(0, np.int64)
    return np.arange(k - 1, int(n), k, dtype=np.int64)



def _sample_size(budget, npix: int, nlights: int, resolution: int, method: str) -> int:
    unit, amount = budget
    if unit == "px":
        return int(min(npix, amount))
    dim = max(nlights, resolution**2 if method in ("bilinear", "ycc") else 0)
    return int(max(1, min(npix, amount * 2**20 // (12 * dim))))


def _sample_pixels(npix: int, count: int) -> np.ndarray:
    if count >= npix:
        return np.arange(npix, dtype=np.int64)
    rng = np.random.default_rng(0)
    picked = np.unique(rng.integers(0, npix, size=count + count // 4 + 16))
    if picked.size < count:
        picked = np.union1d(picked, np.linspace(0, npix - 1, count, dtype=np.int64))
    return np.sort(rng.choice(picked, size=count, replace=False))


def _check_lights(lights, n: int) -> np.ndarray:
    ell = np.asarray(lights, dtype=np.float64)
    if ell.shape != (n, 3) or not np.all(np.isfinite(ell)):
        raise ValueError(f"lights must be finite with shape ({n}, 3), got {np.shape(lights)}")
    norms = np.linalg.norm(ell, axis=1)
    if np.any(norms < 1e-6):
        raise InputError(f"light {int(np.argmin(norms)) + 1} is a zero vector")
    return ell / norms[:, None]


def _min_lights(options: EncodeOptions) -> int:
    method, planes = options.method, options.planes
    if method in ("ptm", "hsh"):
        return planes // 3
    if method == "lptm":
        return planes - 3
    if method == "rbf":  # the basis cannot have more components than 3 × lights
        return max(3, -(-planes // 3))
    return 3


def _project(stack: PixelStack, fitted, nplanes: int, workers: int, tick, out: PlaneFile,
             rate_pick: np.ndarray, executor=None) -> np.ndarray:
    """Project and quantise every band of ``stack`` into the planes ``out``, on ``workers``
    threads or as tasks on ``executor`` (:mod:`encode.remote`).

    Returns the planes of the pixels ``rate_pick`` (sorted flat indices), which the rate control
    measures the fit's own error on.
    """
    rate_planes = np.zeros((rate_pick.size, out.shape[2]), np.uint8)
    if executor is not None:
        groups = band_groups(stack.bands, stack.count, stack.width)

        def done_group() -> None:
            for _ in range(len(groups[done_group.count])):
                tick()
            done_group.count += 1

        done_group.count = 0
        jobs = [(StackFile.of(stack), group) for group in groups]
        results = run_tasks(executor, project_bands, jobs, (fitted, nplanes, PlanesFile.of(out), rate_pick), done_group)
        for lo, hi, rows in results:
            rate_planes[lo:hi] = rows
        return rate_planes
    buffers = threading.local()  # one reusable read buffer per worker

    def project(band: int) -> None:
        lo, hi, rows = project_bands(stack, [band], fitted, nplanes, out, rate_pick, getattr(buffers, "data", None))
        rate_planes[lo:hi] = rows

    run_parallel(project, len(stack.bands), workers, tick)
    return rate_planes


#: Sample pixels on which the fit's own error is measured for the rate control.
RATE_PIXELS = 65536


def _rate_rows(count: int) -> np.ndarray:
    """Which of the ``count`` sampled pixels the rate control measures the fit's error on."""
    return np.linspace(0, count - 1, min(count, RATE_PIXELS)).astype(np.int64)


def _light_errors(info: BundleInfo, rate_planes: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per fit light, the squared error of the unquantised-by-JPEG bundle on the pixel sample."""
    tiny = Bundle(dataclasses.replace(info, width=1, height=len(rate_planes)), rate_planes[:, None, :])
    truth = truth.astype(np.float32)
    return np.array([float(np.mean((np.clip(render(tiny, light)[:, 0], 0, 255) - truth[:, j]) ** 2))
                     for j, light in enumerate(info.lights)])


def _gather_sample(stack: PixelStack, pick: np.ndarray, sample: np.ndarray) -> None:
    """Fill ``sample`` (S, N, 3) with the stack's pixels ``pick`` (sorted flat indices), band by band."""
    for b, (r0, r1) in enumerate(stack.bands):
        lo, hi = np.searchsorted(pick, [r0 * stack.width, r1 * stack.width])
        if hi > lo:
            data = stack.read_band(b)
            sample[lo:hi] = data[:, :, pick[lo:hi] - r0 * stack.width].transpose(2, 0, 1)


def _cv_psnr(extra: dict) -> float | None:
    """The leave-one-light-out PSNR the fit's tuning measured, if it ran."""
    for key in ("prior", "sigma", "ridge"):
        value = (extra.get(key) or {}).get("loo_psnr")
        if value is not None:
            return float(value)
    return None


def _rate(info: BundleInfo, planes: PlaneFile, opts: EncodeOptions, rate_planes, truth, fit_extra: dict,
          normals: np.ndarray | None) -> RateChoice:
    """The plane images' qualities (:mod:`encode.ratecontrol`) for ``opts``."""
    if opts.quality is not None:
        return choose_rate(planes, info, quality=opts.quality)
    overhead = len(format_info(info))  # the bytes that do not depend on the qualities
    if normals is not None:
        buffer = io.BytesIO()
        Image.fromarray(normals, "RGB").save(buffer, format="PNG")
        overhead += len(buffer.getvalue())
    return choose_rate(planes, info, target_kb=opts.target_kb, target_psnr=opts.target_psnr,
                       light_mse=_light_errors(info, rate_planes, truth), cv_psnr=_cv_psnr(fit_extra),
                       overhead=overhead)


def _options(options: EncodeOptions | None, keywords: dict) -> EncodeOptions:
    """``options``, or an :class:`EncodeOptions` made of the keyword options (not both)."""
    if options is None:
        return EncodeOptions(**keywords)
    if keywords:
        raise TypeError(f"pass an EncodeOptions or keyword options, not both (got {', '.join(keywords)})")
    if not isinstance(options, EncodeOptions):
        raise TypeError(f"options must be an EncodeOptions, got {type(options).__name__}")
    return options


def encode_images(
    paths,
    lights,
    options: EncodeOptions | None = None,
    *,
    progress=None,
    tmp_dir=None,
    band_bytes: int = 4 << 20,
    planes_on_disk: bool = False,
    executor=None,
    **keywords,
) -> Bundle:
    """Encode an image stack into an in-memory bundle.

    Parameters
    ----------
    paths : sequence of path-like
        One image per light.
    lights : array_like of shape (N, 3)
        Light directions (normalised here).
    options : EncodeOptions, optional
        The method and its options (default: ``EncodeOptions(**keywords)``).
    progress : callable(done, total), optional
        Called after each decoded image and each projected band.
    tmp_dir : path-like, optional
        Where the temporary pixel stack goes (default: the system's temporary folder).
    band_bytes : int, optional
        Size of one band of the stack (N images × rows × width × 3 bytes); each worker holds a
        few times this in memory.
    planes_on_disk : bool, optional
        Return the planes as a :class:`formats.planefile.PlaneFile` in ``tmp_dir`` (the caller
        closes it) instead of an ndarray: what :func:`encode_folder_to` does, so that no
        whole-image buffer is ever held.
    executor : optional
        Run the decode and the projection as tasks on it (a Dask ``distributed.Client``, a
        process pool: :mod:`encode.remote`) instead of on ``workers`` threads; its workers must
        see ``tmp_dir``. The bundle is byte-identical.
    **keywords
        Instead of ``options``: the fields of :class:`EncodeOptions` (``method="ptm"``, ...).

    Returns
    -------
    Bundle
        ``info.extra`` records the method, held-out lights, input space, sample, chosen kernel
        widths and any warnings.

    Raises
    ------
    encode.errors.OptionError
        An option out of its range (a ValueError).
    encode.errors.InputError
        Images or lights that cannot be encoded.
    """
    opts = _options(options, keywords)
    method = opts.method
    paths = [Path(p) for p in paths]
    near = None
    if opts.light_model == "near":  # lights are LED positions in mm; the bundle keeps their directions
        near = NearLights(np.asarray(lights, dtype=np.float64), opts.pixel_size_mm)
        lights = near.directions
    ell = _check_lights(lights, len(paths))
    held = holdout_indices(len(paths), opts.holdout)
    fit = np.setdiff1d(np.arange(len(paths)), held)
    if fit.size < _min_lights(opts):
        raise InputError(
            f"{method} with {opts.planes} planes needs at least {_min_lights(opts)} fit lights, "
            f"got {fit.size}"
        )
    header = check_images(paths)
    height, width = header.height, header.width
    npix, nfit = height * width, int(fit.size)
    linear = header.bits > 8 if opts.space == "auto" else opts.space == "linear"
    count = _sample_size(opts.sample_budget, npix, nfit, opts.resolution, method)
    pick = _sample_pixels(npix, count)
    sample = np.empty((pick.size, nfit, 3), np.uint8)
    band_rows = band_rows_for(width, nfit, band_bytes=band_bytes)
    stack = PixelStack(tmp_dir, count=nfit, height=height, width=width, band_rows=band_rows)
    total = nfit + len(stack.bands) * (1 + bool(opts.normals) + (near is not None))
    done = [0]

    def tick() -> None:
        done[0] += 1
        if progress is not None:
            progress(done[0], total)

    whole = decodes_whole(width, height, header.bits)
    planes = None
    try:
        decode_args = (opts.space, opts.colorprofile, whole, pick)
        if executor is not None:
            jobs = [(StackFile.of(stack), slot, str(paths[fit[slot]])) for slot in range(nfit)]
            for slot, pixels in enumerate(run_tasks(executor, decode_image, jobs, decode_args, tick)):
                sample[:, slot, :] = pixels
        else:
            def load(slot: int) -> None:
                sample[:, slot, :] = decode_image(stack, slot, paths[fit[slot]], *decode_args)

            run_parallel(load, nfit, opts.workers, tick)
        if not whole:
            release_free_memory()  # the decoders' free heap fragments, before the fit allocates
        one_blas_thread()  # the workers are the parallelism: one BLAS thread each
        if near is not None:
            fit_near = NearLights(near.positions_mm[fit], near.pixel_size_mm)
            correct_stack(stack, fit_near, stored="linear" if opts.colorprofile == "RGB" else "srgb",
                          workers=opts.workers, tick=tick)
            _gather_sample(stack, pick, sample)
        fitted = fit_method(
            sample,
            ell[fit],
            method=method,
            planes=opts.planes,
            ycc_planes=opts.ycc_planes,
            ycc_base=opts.ycc_base,
            sigma=opts.sigma,
            regularisation=opts.regularisation,
            resolution=opts.resolution,
            prior=opts.prior,
        )
        nplanes = opts.planes
        planes = PlaneFile(tmp_dir, height=height, width=width, channels=3 * jpeg_count(nplanes))
        rate_rows = _rate_rows(pick.size)
        rate_planes = _project(stack, fitted, nplanes, opts.workers, tick, planes, pick[rate_rows], executor)
        normals = None
        if opts.normals:  # photometric stereo on the same stack: nothing is decoded twice
            maps = normal_maps_from_stack(stack, ell[fit], stored="linear" if opts.colorprofile == "RGB" else "srgb",
                                          workers=opts.workers, tick=tick)
            normals = normals_to_rgb8(maps.normals)
    except BaseException:
        if planes is not None:
            planes.close()
        raise
    finally:
        stack.close()
    extra = {
        "method": method,
        "input_space": "linear" if linear else "srgb",
        "input_bits": header.bits,
        "holdout": None if opts.holdout is None else {"every": opts.holdout, "indices": held.tolist()},
        "fit_lights": nfit,
        "sample_pixels": int(pick.size),
        **fitted.extra,
    }
    if method == "ycc":
        extra["ycc_base"] = opts.ycc_base
    if opts.warnings:
        extra["warnings"] = list(opts.warnings)
    if near is not None:
        extra["light_model"] = {"model": "near", "positions_mm": near.positions_mm[fit].round(3).tolist(),
                                "pixel_size_mm": near.pixel_size_mm, "grid": NEAR_GRID}
    if normals is not None:
        extra["normals"] = {"file": NORMALS_FILE, "method": maps.method, "fit_lights": nfit}
    info = BundleInfo(
        width=width,
        height=height,
        nplanes=nplanes,
        scale=fitted.scale,
        bias=fitted.bias,
        lights=ell[fit],
        quality=95 if opts.quality is None else opts.quality,  # the rate control sets it
        colorprofile=opts.colorprofile,
        format=CODECS[opts.codec],
        pixel_size_mm=opts.pixel_size_mm,
        extra=extra,
        **fitted.info,
    )
    try:
        rate = _rate(info, planes, opts, rate_planes, sample[rate_rows], fitted.extra, normals)
        sample = None  # the pixel sample is no longer needed
        extra["rate"] = rate.record()
        info = dataclasses.replace(info, quality=max(rate.qualities), extra=extra)
        if planes_on_disk:
            return Bundle(info, planes, normals)
        in_memory = np.asarray(planes)
    finally:
        if not planes_on_disk:
            planes.close()
    return Bundle(info, in_memory, normals)


def encode_folder_to(
    out_dir,
    paths,
    lights,
    options: EncodeOptions | None = None,
    *,
    overwrite: bool = False,
    progress=None,
    tmp_dir=None,
    band_bytes: int = 4 << 20,
    executor=None,
    tile_size: int | None = None,
    **keywords,
) -> Path:
    """Encode and write the bundle to ``out_dir`` atomically; return the folder.

    ``out_dir`` is checked first: an existing one is an :class:`InputError` unless
    ``overwrite``, one that holds or lies inside an input is an
    :class:`formats.overlap.OverlapError`, and it is replaced only once the new bundle is complete.
    ``tile_size``: write DeepZoom pyramids of that tile side instead of flat plane images
    (:func:`encode.bundle.write_bundle`). Other parameters as :func:`encode_images`.
    """
    out = Path(out_dir)
    if out.exists() and not overwrite:
        raise InputError(f"{out}: output folder already exists (use --overwrite to replace it)")
    paths = list(paths)
    check_outside_inputs(out, paths, replacing=overwrite)
    opts = _options(options, keywords)
    bundle = encode_images(paths, lights, opts, progress=progress, tmp_dir=tmp_dir, band_bytes=band_bytes,
                           planes_on_disk=True, executor=executor)
    try:
        written = write_bundle(out, bundle, overwrite=overwrite, tile_size=tile_size)
        reachable = "smallest_kb" not in bundle.info.extra["rate"]["predicted"]
        for _ in range(TARGET_TRIES if opts.target_kb is not None and reachable else 0):
            size = folder_bytes(written)
            if abs(size / (1024 * opts.target_kb) - 1) <= TARGET_TOLERANCE:
                break
            bundle = retarget(bundle, 1024 * opts.target_kb * (1024 * opts.target_kb) / size)
            written = write_bundle(out, bundle, overwrite=True, tile_size=tile_size)
    finally:
        bundle.planes.close()
    return written


#: How close ``target_kb`` must come (a fraction), and how many rewrites may get it there.
TARGET_TOLERANCE = 0.03
TARGET_TRIES = 3


def folder_bytes(folder) -> int:
    """Bytes of the files of a bundle folder (its tiles too)."""
    return sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file())


def retarget(bundle: Bundle, target_bytes: float) -> Bundle:
    """``bundle`` with plane qualities chosen again for a corrected byte estimate."""
    from encode.ratecontrol import choose_qualities, measure_curves

    info = bundle.info
    curves = measure_curves(bundle.planes, info, overhead=len(format_info(info)))
    chosen = choose_qualities(curves, target_bytes=target_bytes)
    rate = {**info.extra["rate"], "plane_quality": list(chosen)}
    return dataclasses.replace(bundle, info=dataclasses.replace(info, quality=max(chosen), extra={**info.extra, "rate": rate}))
