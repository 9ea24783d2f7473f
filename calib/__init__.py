"""Light calibration from reflective spheres, .dome files, dome profiles (``.lp`` files: :mod:`formats.lp`).

The pipeline (:func:`calibrate`) finds chrome or black glossy spheres in a stack, fits their
silhouettes, finds each frame's highlight (a fitted specular lobe's mirror point on a glossy
sphere), turns it into a light direction (orthographic or perspective camera), combines it
with the Lambertian shading of the disc by their uncertainties (:mod:`calib.cues`) and, with
two spheres or more, triangulates 3D light positions.
Pixel coordinates are ``(row, col)``; lights are unit vectors in the dome frame (x image right,
y image top, z toward the camera).
"""

from calib.calibrate import calibrate
from calib.frames import as_grey
from calib.lights import patch_gains
from calib.combine import average_directions, intersect_rays, light_directions
from calib.direction import Camera, SphereGeometry, fit_cone, highlight_direction, sphere_geometry, upward_mask
from calib.dome import DomeFile, format_dome, parse_dome, read_dome, spherical_positions, write_dome
from calib.errors import (
    CalibrationError,
    CalibrationFileError,
    ImageReadError,
    SphereNotFoundError,
    TooFewLightsError,
)
from calib.geometry import CurveFit, fit_circle, fit_ellipse
from calib.highlight import FailedHighlight, Highlight, find_highlight
from calib.io import ImageStack, led_indices, list_images, read_calib_document, read_image, read_lens
from calib.profile import (
    DomeProfile,
    add_profile_version,
    profile_from_calibration,
    profile_versions,
    read_profile,
)
from calib.report import calibration_document, contact_sheet, contact_sheet_png
from calib.result import Calibration
from calib.silhouette import Sphere, fit_silhouette, refine_on_frames, refine_sphere
from calib.sphere import find_spheres

__all__ = [
    "Calibration",
    "CalibrationError",
    "CalibrationFileError",
    "Camera",
    "CurveFit",
    "DomeFile",
    "DomeProfile",
    "FailedHighlight",
    "Highlight",
    "ImageReadError",
    "ImageStack",
    "Sphere",
    "SphereGeometry",
    "SphereNotFoundError",
    "TooFewLightsError",
    "add_profile_version",
    "as_grey",
    "average_directions",
    "calibrate",
    "calibration_document",
    "contact_sheet",
    "contact_sheet_png",
    "find_highlight",
    "find_spheres",
    "fit_silhouette",
    "fit_circle",
    "fit_cone",
    "fit_ellipse",
    "format_dome",
    "highlight_direction",
    "intersect_rays",
    "light_directions",
    "led_indices",
    "list_images",
    "parse_dome",
    "patch_gains",
    "profile_from_calibration",
    "profile_versions",
    "read_calib_document",
    "read_dome",
    "read_image",
    "read_lens",
    "read_profile",
    "refine_on_frames",
    "refine_sphere",
    "spherical_positions",
    "sphere_geometry",
    "upward_mask",
    "write_dome",
]
