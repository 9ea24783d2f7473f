"""The RTI encoder: PTM, LPTM, HSH, RBF, BILINEAR and YCC fits, relight bundles, reference renderer."""

import importlib

#: Where each name of :data:`__all__` lives. The package imports them on first use (PEP 562),
#: so that ``import encode.options`` (the command line's option checks) costs no numpy/OpenCV.
_EXPORTS = {
    "encode.bundle": ("Bundle", "BundleInfo", "read_bundle", "read_info", "write_bundle"),
    "encode.encoder": ("encode_folder_to", "encode_images", "holdout_indices"),
    "encode.errors": ("BundleError", "EncodeError", "InputError", "OptionError"),
    "encode.images": ("MatchedInputs", "match_images", "read_image"),
    "encode.options": ("EncodeOptions",),
    "encode.quality": ("evaluate_bundle", "psnr", "ssim"),
    "encode.render": ("plane_weights", "to_uint8"),
    "encode.report": ("write_quality_json", "write_report"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'encode' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_MODULE_OF})


__all__ = [
    "EncodeError",
    # format side: bundle files, reference renderer, quality
    "BundleError",
    "Bundle",
    "BundleInfo",
    "read_bundle",
    "read_info",
    "write_bundle",
    "plane_weights",
    "to_uint8",
    "psnr",
    "ssim",
    "evaluate_bundle",
    "write_report",
    "write_quality_json",
    # fit side: inputs, encoder
    "InputError",
    "OptionError",
    "EncodeOptions",
    "read_image",
    "match_images",
    "MatchedInputs",
    "encode_images",
    "encode_folder_to",
    "holdout_indices",
]
