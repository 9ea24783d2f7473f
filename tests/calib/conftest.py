"""Synthetic stacks with known lights, rendered once per session by dome.scene."""

import functools

import pytest

from dome.scene import Orthographic, Perspective, default_scene, hemisphere_directions, render


@functools.lru_cache(maxsize=16)
def stack(width=480, height=360, spheres=2, count=12, kind="directional", focal=None, distance_scale=1.0, **scene_options):
    """(scene, lights, frames): lights are directions, or positions in mm for kind='point'."""
    scene = default_scene(width, height, spheres=spheres, **scene_options)
    directions = hemisphere_directions(count, min_elevation_deg=25.0)
    lights = directions if kind == "directional" else directions * scene.dome_radius_mm * distance_scale
    camera = Orthographic() if focal is None else Perspective(focal, 36.0)
    frames = tuple(render(scene, light, kind=kind, camera=camera) for light in lights)
    return scene, lights, frames


@pytest.fixture(scope="session")
def synthetic():
    """The cached stack factory."""
    return stack
