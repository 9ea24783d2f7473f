"""Light calibration from reflective spheres, .lp and .dome files, dome profiles."""

from calib.errors import CalibrationError

__all__ = ["CalibrationError"]
