"""The RTI encoder: PTM, LPTM, HSH, RBF, BILINEAR and YCC fits, relight bundles, reference renderer."""

from encode.bundle import Bundle, BundleInfo, read_bundle, read_info, write_bundle
from encode.errors import BundleError, EncodeError

__all__ = [
    "EncodeError",
    # format side: bundle files, reference renderer, quality
    "BundleError",
    "Bundle",
    "BundleInfo",
    "read_bundle",
    "read_info",
    "write_bundle",
]
