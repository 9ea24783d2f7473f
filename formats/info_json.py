"""The text of ``info.json``: relight's layout out, any relight version's fields in.

:func:`read_info` reads a bundle folder's ``info.json``; :func:`format_info` writes the keys in relight's order (``RtiBuilder::saveJSON``) with floats
that read back exactly; :func:`parse_info` decodes any relight ``info.json``, including the
older ones (shared ``scale``, ``sigma`` on every type, no ``quality``/``colorprofile``, the basis
in ``materials.bin`` beside it).

Examples
--------
>>> import numpy as np
>>> from formats.bundle import BundleInfo
>>> info = BundleInfo(type="ptm", colorspace="rgb", width=2, height=1, nplanes=9,
...                   scale=np.full(9, 0.1), bias=np.zeros(9), lights=np.zeros((0, 3)))
>>> text = format_info(info)
>>> parse_info(json.loads(text), folder=".").scale[0]
np.float64(0.1)
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from formats.bundle import PCA_TYPES, PLANE_FORMATS, TYPES, BundleInfo, check_info
from formats.errors import BundleFormatError
from formats.images import check_pixels
from formats.jsonfile import read_json

__all__ = ["format_info", "parse_info", "read_info", "bundle_folder"]


def _num(value) -> str:
    """Format a float with the shortest text that reads back exactly."""
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"cannot write the non-finite number {number!r} to info.json")
    if number == int(number) and abs(number) < 1e15:
        return str(int(number))
    return repr(number)


def _num_list(values) -> str:
    return ",".join(_num(v) for v in np.asarray(values, dtype=np.float64).ravel())


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"info.extra holds a {type(value).__name__}, which JSON cannot store")


def format_info(info: BundleInfo) -> str:
    """Return the text of ``info.json`` for ``info``, laid out as relight writes it.

    Examples
    --------
    >>> info = BundleInfo(type="ptm", colorspace="rgb", width=2, height=1, nplanes=9,
    ...                   scale=np.full(9, 0.5), bias=np.zeros(9), lights=np.zeros((0, 3)))
    >>> print(format_info(info).splitlines()[3])
    "type":"ptm",
    """
    check_info(info)
    out = ["{", f'"width": {int(info.width)}, "height": {int(info.height)},', f'"format": "{info.format}",']
    if info.pixel_size_mm:
        out.append(f'"pixelSizeInMM": {_num(info.pixel_size_mm)},')
    out.append(f'"type":"{info.type}",')
    if info.type == "bilinear":
        out.append(f'"resolution": {int(info.resolution)},')
    out.append(f'"colorspace":"{info.colorspace}",')
    if info.type == "rbf" and info.sigma is not None:
        out.append(f'"sigma": {_num(info.sigma)},')
    lights = np.asarray(info.lights, dtype=np.float64)
    if lights.size:
        out.append(f'"lights": [{", ".join(_num(v) for v in lights.ravel())}],')
    if info.colorspace == "mycc":
        out.append(f'"yccplanes": [{", ".join(str(int(v)) for v in info.yccplanes)}],')
    else:
        out.append(f'"nplanes": {int(info.nplanes)},')
    out.append(f'"quality": {int(info.quality)},')
    out.append(f'"colorprofile": {json.dumps(info.colorprofile)},')
    if info.type in PCA_TYPES:
        flat = np.asarray(info.basis, dtype=np.uint8).ravel().tolist()
        lines = [",".join(map(str, flat[i : i + 80])) for i in range(0, len(flat), 80)]
        out.append('"basis": [\n' + ",\n".join(lines) + "],")
    material = []
    if info.type in PCA_TYPES:
        material.append(f' "range": [{_num_list(info.range)}]')
    material.append(f' "scale": [{_num_list(info.scale)}]')
    material.append(f' "bias": [{_num_list(info.bias)}] }}')
    out.append('"materials": [\n{\n' + ",\n".join(material) + "\n]" + ("," if info.extra else ""))
    if info.extra:
        out.append('"rtiflow": ' + json.dumps(info.extra, default=_jsonable, allow_nan=False))
    out.append("}")
    return "\n".join(out) + "\n"


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _int_field(data: dict, key: str, source: Path, error, *, default=None):
    value = data.get(key, default)
    if value is None:
        raise error(f"{source}: missing {key!r}")
    if not _is_number(value) or not math.isfinite(value) or int(value) != value:
        raise error(f"{source}: {key} must be an integer, got {_show(value)}")
    return int(value)


def _float_list(value, key: str, source: Path, error, *, where: str | None = None) -> np.ndarray:
    where = where or key
    if not isinstance(value, list):
        raise error(f"{source}: {key!r} must be a list of numbers, got {_show(value)}")
    for i, item in enumerate(value):
        if not _is_number(item):
            raise error(f"{source}: {key!r} must be a list of numbers: {where}[{i}] is {_show(item)}")
    return np.asarray(value, dtype=np.float64)


def _read_basis(data: dict, folder: Path, source: Path, size: int, error) -> np.ndarray:
    if "basis" in data:
        raw = data["basis"]
        if not isinstance(raw, list) or not all(
            isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255 for v in raw
        ):
            raise error(f"{source}: 'basis' must be a list of integers 0..255")
        if len(raw) != size:
            raise error(f"{source}: 'basis' has {len(raw)} values, expected {size}")
        return np.asarray(raw, dtype=np.uint8)
    legacy = folder / "materials.bin"
    if not legacy.is_file():
        raise error(f"{source}: no 'basis' and no materials.bin beside it")
    if legacy.stat().st_size != size:
        raise error(f"{legacy}: has {legacy.stat().st_size} bytes, expected {size}")
    return np.fromfile(legacy, dtype=np.uint8)


def _check_extra(extra, source: Path, error) -> None:
    """Check the fields of rtiflow's own block that its readers use (held-out lights)."""
    if not isinstance(extra, dict):
        raise error(f"{source}: 'rtiflow' must be an object")
    fitted = extra.get("fit_lights")
    if fitted is not None and (not isinstance(fitted, int) or isinstance(fitted, bool) or fitted < 1):
        raise error(f"{source}: rtiflow.fit_lights must be a positive integer, got {_show(fitted)}")
    record = extra.get("holdout")
    if record is None:
        return
    where = "rtiflow.holdout"
    if isinstance(record, dict):
        every = record.get("every")
        if every is not None and (not isinstance(every, int) or isinstance(every, bool) or every < 2):
            raise error(f"{source}: {where}.every must be an integer >= 2, got {_show(every)}")
        record, where = record.get("indices", []), f"{where}.indices"
    if not isinstance(record, list):
        raise error(f"{source}: {where} must be a list of light indices, got {_show(record)}")
    for i, index in enumerate(record):
        if not isinstance(index, int) or isinstance(index, bool) or index < 0:
            raise error(f"{source}: {where}[{i}] must be a light index (an integer >= 0), got {_show(index)}")
    if len(set(record)) != len(record):
        raise error(f"{source}: {where} names a light twice")


def _pixel_size(data: dict, source: Path, error) -> float | None:
    value = data.get("pixelSizeInMM")
    if value is None:
        return None
    if not _is_number(value):
        raise error(f"{source}: pixelSizeInMM must be a number (millimetres per pixel), got {_show(value)}")
    return float(value) if value != 0 else None  # relight writes it only when known (> 0)


def parse_info(data, *, folder, source=None, error: type[Exception] = BundleFormatError) -> BundleInfo:
    """Decode the parsed JSON of an ``info.json`` (``folder`` is where ``materials.bin`` would be).

    Every problem raises ``error`` (a library passes its own type) with a message that names
    ``source`` (default ``folder/info.json``) and the field: a field of the wrong type (a
    boolean is not a number), out of its range (:func:`formats.bundle.check_info` and the
    limits of :mod:`formats.bundle`), or a ``width`` × ``height`` over the pixel limit
    (:func:`formats.images.check_pixels`). ``pixelSizeInMM`` 0 means unknown, as relight
    writes none then.

    Examples
    --------
    >>> data = {"width": 1, "height": 1, "type": "ptm", "colorspace": "rgb", "nplanes": 9,
    ...         "materials": [{"scale": [1] * 9, "bias": [0] * 9}]}
    >>> parse_info(data, folder=".").quality
    95
    >>> data["materials"][0]["scale"][3] = 1e308
    >>> parse_info(data, folder="b")
    Traceback (most recent call last):
    ...
    formats.errors.BundleFormatError: b/info.json: materials[0].scale[3] = 1e+308 with bias[3] = 0 decodes plane 3 to 0..inf, beyond the ±1e+06 a coefficient may reach (0..255 units)
    """
    folder = Path(folder)
    source = Path(source) if source is not None else folder / "info.json"
    if not isinstance(data, dict):
        raise error(f"{source}: the top level must be a JSON object")
    kind = data.get("type")
    if not isinstance(kind, str) or kind not in TYPES:
        raise error(f"{source}: unknown type {_show(kind)} (expected one of {', '.join(TYPES)})")
    colorspace = data.get("colorspace")
    if colorspace is None:
        raise error(f"{source}: missing 'colorspace'")
    if not isinstance(colorspace, str):
        raise error(f"{source}: colorspace must be a string, got {_show(colorspace)}")
    width = _int_field(data, "width", source, error)
    height = _int_field(data, "height", source, error)
    ycc = None
    if "yccplanes" in data:
        raw = data["yccplanes"]
        if not isinstance(raw, list) or len(raw) != 3 or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in raw
        ):
            raise error(f"{source}: 'yccplanes' must be [ny, nc, nc], got {_show(raw)}")
        ycc = tuple(raw)
        nplanes = sum(ycc)
    else:
        nplanes = _int_field(data, "nplanes", source, error)
    materials = data.get("materials")
    if not isinstance(materials, list) or not materials or not isinstance(materials[0], dict):
        raise error(f"{source}: 'materials' must be a list holding one object")
    material = materials[0]
    for key in ("scale", "bias"):
        if key not in material:
            raise error(f"{source}: materials[0] has no {key!r}")
    lights = _float_list(data.get("lights", []), "lights", source, error)
    if lights.size % 3:
        raise error(f"{source}: 'lights' has {lights.size} numbers, not a multiple of 3")
    lights = lights.reshape(-1, 3)
    sigma = data.get("sigma")
    if sigma is not None and not _is_number(sigma):
        raise error(f"{source}: sigma must be a positive number, got {_show(sigma)}")
    resolution = _int_field(data, "resolution", source, error) if "resolution" in data else None
    colorprofile = data.get("colorprofile", "sRGB")
    if not isinstance(colorprofile, str):
        raise error(f"{source}: colorprofile must be a string, got {_show(colorprofile)}")
    plane_format = data.get("format", "jpg")
    if not isinstance(plane_format, str) or plane_format not in PLANE_FORMATS:
        raise error(f"{source}: format must be one of {', '.join(PLANE_FORMATS)} (the plane images' suffix), "
                    f"got {_show(plane_format)}")
    extra = data.get("rtiflow", {})
    _check_extra(extra, source, error)
    info = BundleInfo(
        type=kind,
        colorspace=colorspace,
        width=width,
        height=height,
        nplanes=nplanes,
        scale=_float_list(material["scale"], "scale", source, error, where="materials[0].scale"),
        bias=_float_list(material["bias"], "bias", source, error, where="materials[0].bias"),
        lights=lights,
        range=(_float_list(material["range"], "range", source, error, where="materials[0].range")
               if "range" in material else None),
        sigma=None if sigma is None else float(sigma),
        resolution=resolution,
        yccplanes=ycc,
        quality=_int_field(data, "quality", source, error, default=95),
        colorprofile=colorprofile,
        extra=extra,
        pixel_size_mm=_pixel_size(data, source, error),
        format=plane_format,
    )
    if kind in PCA_TYPES:
        if kind == "bilinear" and resolution is None:
            raise error(f"{source}: bilinear bundle has no 'resolution'")
        if kind == "rbf" and lights.shape[0] == 0:
            raise error(f"{source}: rbf bundle has no 'lights'")
    try:  # sizes and ranges first, so a hostile count never sizes the basis read below
        check_info(info, basis=False)
    except ValueError as exc:
        raise error(f"{source}: {exc}") from exc
    check_pixels(width, height, source, error=error, what="width x height is")
    if kind in PCA_TYPES:
        ndim = info.ndim
        flat = _read_basis(data, folder, source, (nplanes + 1) * ndim * 3, error)
        info.basis = flat.reshape(nplanes + 1, ndim, 3)
    return info


def bundle_folder(path) -> Path:
    """Return the bundle folder of ``path``: the folder itself, or the folder of its ``info.json``."""
    path = Path(path)
    return path.parent if path.name == "info.json" and path.is_file() else path


def read_info(path, *, error: type[Exception] = BundleFormatError) -> BundleInfo:
    """Read and check a bundle's ``info.json``.

    Parameters
    ----------
    path : str or Path
        The bundle folder, or its ``info.json``.
    error : exception class, optional
        What to raise (a library passes its own type).

    Raises
    ------
    error
        Naming ``info.json`` (or ``materials.bin``) and the problem.

    Examples
    --------
    >>> read_info("/nonexistent")
    Traceback (most recent call last):
    ...
    formats.errors.BundleFormatError: /nonexistent/info.json: no such file
    """
    folder = bundle_folder(path)
    source = folder / "info.json"
    data = read_json(source, error=error, what="info.json")
    return parse_info(data, folder=folder, source=source, error=error)
