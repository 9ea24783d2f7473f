"""Near lights: per-pixel light directions and inverse-square falloff, corrected before the fit.

A dome is not at infinity. An LED at position ``P_i`` (mm, dome frame: origin at the image
centre on the object plane, x right, y up, z toward the camera) lights the object-plane point
``X`` of a pixel from the direction ``l_i(X) = (P_i − X)/|P_i − X|``, with an irradiance that
falls as ``1/|P_i − X|²``. Every fit of :mod:`encode.fit_bases` assumes one direction and one
intensity per image, so the stack is first brought to that model, pixel by pixel, in linear
light (reference ``relight-format.md`` §2.9 for relight's version of the same idea):

1. **Intensity**: each sample is multiplied by ``|P_i − X|² / |P_i|²``, so every pixel sees
   each LED as bright as the image centre does.
2. **Direction**: the pixel's N samples, taken at its own directions ``l_i(X)``, are resampled
   to the nominal directions ``l_i⁰ = P_i/|P_i|`` (the directions from the image centre, which
   the bundle records) by universal kriging in light space (:func:`encode.resample.kriging_weights`,
   HSH-4 mean, length :data:`LENGTH`, nugget :data:`NUGGET`): a smooth function of the light
   direction is moved to where the bundle says the light is.

The resampling matrices are computed on a :data:`GRID` × :data:`GRID` lattice of image
positions and blended bilinearly per pixel, as relight blends its 15 × 15 maps. The corrected
stack is then an ordinary directional stack, so every method fits it unchanged and the bundle
stays a directional relightable image that any viewer renders.

Examples
--------
>>> near = NearLights(np.array([[0.0, 0.0, 100.0], [60.0, 0.0, 80.0]]), pixel_size_mm=0.5)
>>> near.directions.round(3).tolist()
[[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]]
>>> directions, gain = light_geometry(near, plane_points([0], [0], width=201, height=101, pixel_size_mm=0.5))
>>> directions[0, 0].round(3).tolist(), gain[0].round(3).tolist()   # the top-left pixel: 50 mm left, 25 mm up
([0.436, -0.218, 0.873], [1.312, 1.912])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from encode.errors import InputError
from encode.resample import kriging_weights
from encode.stack import PixelStack, run_parallel
from formats.colour import srgb_decode, srgb_encode

__all__ = ["NearLights", "GRID", "LENGTH", "NUGGET", "plane_points", "light_geometry", "correction_grid",
           "correct_stack"]

#: Side of the lattice of image positions at which the resampling matrices are computed.
GRID = 9
#: Kriging length and nugget of the direction resampling (unit directions; the nugget is
#: relative to the kernel's 1 on the diagonal: enough to keep near-duplicate lights stable).
LENGTH = 0.5
NUGGET = 1e-4


@dataclass(frozen=True)
class NearLights:
    """LED positions and the scale that puts pixels on the object plane.

    Attributes
    ----------
    positions_mm : ndarray of shape (N, 3)
        LED positions in mm, dome frame (z > 0: above the object plane).
    pixel_size_mm : float
        Size of one pixel on the object plane.
    """

    positions_mm: np.ndarray
    pixel_size_mm: float

    def __post_init__(self) -> None:
        positions = np.asarray(self.positions_mm, dtype=np.float64)
        if positions.ndim != 2 or positions.shape[1] != 3 or not np.all(np.isfinite(positions)):
            raise InputError(f"light positions must be finite with shape (N, 3), got {positions.shape}")
        if np.any(positions[:, 2] <= 0):
            bad = int(np.flatnonzero(positions[:, 2] <= 0)[0])
            raise InputError(f"light {bad + 1} is at z = {positions[bad, 2]:g} mm, not above the object plane")
        size = float(self.pixel_size_mm)
        if not (np.isfinite(size) and size > 0):
            raise InputError(f"the pixel size must be a positive number of mm, got {self.pixel_size_mm!r}")
        object.__setattr__(self, "positions_mm", positions)
        object.__setattr__(self, "pixel_size_mm", size)

    @property
    def directions(self) -> np.ndarray:
        """Get the nominal light directions, from the image centre (N, 3)."""
        return self.positions_mm / np.linalg.norm(self.positions_mm, axis=1, keepdims=True)


def plane_points(rows, cols, *, width: int, height: int, pixel_size_mm: float) -> np.ndarray:
    """Object-plane points (mm, z = 0) of pixel centres; the image centre ``((H−1)/2, (W−1)/2)`` is the origin."""
    rows = np.asarray(rows, dtype=np.float64).reshape(-1)
    cols = np.asarray(cols, dtype=np.float64).reshape(-1)
    x = (cols - (width - 1) / 2.0) * pixel_size_mm
    y = ((height - 1) / 2.0 - rows) * pixel_size_mm
    return np.stack([x, y, np.zeros_like(x)], axis=1)


def light_geometry(near: NearLights, points) -> tuple[np.ndarray, np.ndarray]:
    """Per point and light: the unit direction to the LED (P, N, 3) and the intensity gain (P, N).

    The gain ``|P_i − X|²/|P_i|²`` undoes the inverse-square falloff relative to the image centre.
    """
    to_light = near.positions_mm[None, :, :] - np.asarray(points, dtype=np.float64)[:, None, :]
    distance2 = (to_light ** 2).sum(axis=2)
    directions = to_light / np.sqrt(distance2)[..., None]
    return directions, distance2 / (near.positions_mm ** 2).sum(axis=1)[None, :]


def correction_grid(near: NearLights, width: int, height: int, *, grid: int = GRID) -> np.ndarray:
    """The resampling matrices (grid, grid, N, N), float32, at a lattice of image positions.

    Node ``(gy, gx)`` sits at row ``gy·(H−1)/(grid−1)``, column ``gx·(W−1)/(grid−1)``; its matrix
    maps samples taken at that point's own light directions to the nominal directions.
    """
    nodes_r = np.linspace(0, height - 1, grid)
    nodes_c = np.linspace(0, width - 1, grid)
    rr, cc = np.meshgrid(nodes_r, nodes_c, indexing="ij")
    points = plane_points(rr, cc, width=width, height=height, pixel_size_mm=near.pixel_size_mm)
    directions, _ = light_geometry(near, points)
    nominal = near.directions
    out = np.empty((grid * grid, len(nominal), len(nominal)), np.float32)
    for k, dirs in enumerate(directions):
        out[k] = kriging_weights(nominal, dirs, length=LENGTH, noise=NUGGET, mean="hsh4")
    return out.reshape(grid, grid, len(nominal), len(nominal))


def _tables(stored: str) -> tuple[np.ndarray, callable]:
    codes = np.arange(256, dtype=np.float64) / 255.0
    if stored == "linear":
        return codes.astype(np.float32), lambda v: v
    return srgb_decode(codes).astype(np.float32), srgb_encode


def _blend(grid_size: int, width: int, height: int, rows: np.ndarray, cols: np.ndarray):
    """For pixels (rows, cols): the lattice cell (gy, gx) and the four bilinear weights."""
    fy = rows * (grid_size - 1) / max(height - 1, 1)
    fx = cols * (grid_size - 1) / max(width - 1, 1)
    gy = np.minimum(fy.astype(np.int64), grid_size - 2)
    gx = np.minimum(fx.astype(np.int64), grid_size - 2)
    ty, tx = fy - gy, fx - gx
    weights = np.stack([(1 - ty) * (1 - tx), (1 - ty) * tx, ty * (1 - tx), ty * tx]).astype(np.float32)
    return gy, gx, weights


def correct_stack(stack: PixelStack, near: NearLights, *, stored: str = "srgb", workers: int = 2,
                  tick=None) -> None:
    """Bring every pixel of ``stack`` to the nominal directions and the centre's intensity, in place.

    Parameters
    ----------
    stack : PixelStack
        The N images, one per light of ``near`` (uint8; sRGB unless ``stored="linear"``).
    near : NearLights
    stored : {"srgb", "linear"}
        How the stack's bytes encode intensity; the correction is done in linear light.
    workers : int
        Threads, one band each.
    tick : callable, optional
        Called after each band.
    """
    if len(near.positions_mm) != stack.count:
        raise InputError(f"{len(near.positions_mm)} light positions for {stack.count} images")
    grid_size = GRID
    matrices = correction_grid(near, stack.width, stack.height, grid=grid_size)
    decode, encode = _tables(stored)
    n, width = stack.count, stack.width

    def one(b: int) -> None:
        r0, r1 = stack.bands[b]
        data = stack.read_band(b)  # (N, 3, npix)
        rows, cols = np.divmod(np.arange((r1 - r0) * width), width)
        rows = rows + r0
        values = decode[data]  # linear, (N, 3, npix)
        _, gain = light_geometry(near, plane_points(rows, cols, width=width, height=stack.height,
                                                    pixel_size_mm=near.pixel_size_mm))
        values *= gain.T[:, None, :].astype(np.float32)
        gy, gx, weights = _blend(grid_size, width, stack.height, rows, cols)
        out = np.zeros_like(values)
        for cell in np.unique(gy * grid_size + gx):
            y, x = divmod(int(cell), grid_size)
            here = np.flatnonzero((gy == y) & (gx == x))
            block = values[:, :, here].reshape(n, -1)
            for k, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
                moved = (matrices[y + dy, x + dx] @ block).reshape(n, 3, -1)
                out[:, :, here] += weights[k, here] * moved
        coded = encode(np.clip(out, 0.0, 1.0)) * 255.0
        stack.write_band(b, np.rint(coded).astype(np.uint8))

    run_parallel(one, len(stack.bands), workers, tick)
