"""The RTI encoder: PTM, LPTM, HSH, RBF, BILINEAR and YCC fits, relight bundles, reference renderer."""

from encode.bundle import Bundle, BundleInfo, read_bundle, read_info, write_bundle
from encode.encoder import encode_folder_to, encode_images, holdout_indices
from encode.errors import BundleError, EncodeError, InputError, OptionError
from encode.images import MatchedInputs, match_images, read_image
from encode.options import EncodeOptions
from encode.quality import evaluate_bundle, psnr, ssim
from encode.render import plane_weights, to_uint8
from encode.report import write_quality_json, write_report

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
