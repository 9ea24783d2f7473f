"""The RTI encoder: PTM, LPTM, HSH, RBF, BILINEAR and YCC fits, relight bundles, reference renderer."""

from encode.errors import EncodeError

__all__ = ["EncodeError"]
