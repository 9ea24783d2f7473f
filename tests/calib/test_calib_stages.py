"""The stages of calib.calibrate.calibrate, one at a time, then calibrate as their sequence."""

import numpy as np
import pytest

from calib.calibrate import calibrate, fit_guess, refine_spheres
from calib.lights import FrameHighlights, find_highlights, lens_warnings, patch_gains, solve_lights
from calib.direction import Camera
from calib.errors import CalibrationError, SphereNotFoundError, TooFewLightsError
from calib.frames import FrameReader, SphereCrop, as_grey, check_arguments, check_frame, check_white_patch
from calib.frames import crop_boxes, detect_spheres, patch_mean, read_crops, sphere_guesses, user_sphere
from calib.geometry import CurveFit
from calib.highlight import FailedHighlight, Highlight
from calib.result import Thumbnail
from calib.silhouette import Sphere
from dome.scene import highlight_truth


class Lazy:
    """A frame sequence that counts how often each frame is read."""

    def __init__(self, frames):
        self.frames = list(frames)
        self.reads = [0] * len(self.frames)

    def __len__(self):
        return len(self.frames)

    def __getitem__(self, i):
        self.reads[i] += 1
        return self.frames[i]


def reader(frames, *, given=True, progress=None):
    names = tuple(f"f{i:02d}" for i in range(len(frames)))
    return FrameReader(frames, names, total=len(frames) * (1 if given else 2), progress=progress)


def truths(scene):
    return [user_sphere((*s.center, s.radius)) for s in scene.spheres]


def disc_stack(center=(45.3, 50.6), radius=30.0, shape=(90, 100), count=3):
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    disc = np.where((rows - center[0]) ** 2 + (cols - center[1]) ** 2 < radius**2, 0.05, 0.6)
    return np.array([disc] * count, np.float32)


def angles_deg(a, b):
    cos = np.sum(a * b, axis=-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


# --------------------------------------------------------------------------- 1. arguments, frames


def test_check_arguments_names_and_given_spheres():
    names, given = check_arguments(3, spheres=[(10, 20.5, 8), Sphere((1.0, 2.0), 5.0, source="auto")])
    assert names == ("frame-000", "frame-001", "frame-002")
    assert (given[0].center, given[0].radius, given[0].source, given[0].ellipse) == ((10.0, 20.5), 8.0, "user", None)
    assert given[1].source == "auto"  # a Sphere object is taken as it is
    assert check_arguments(2, names=iter(["a", "b"])) == (("a", "b"), None)


@pytest.mark.parametrize(
    "count, options, error, message",
    [
        (0, dict(min_lights=0), CalibrationError, "no frames to calibrate"),  # the first check wins
        (2, dict(min_lights=0), ValueError, "min_lights must be at least 1, not 0"),
        (2, dict(pixel_size_mm=float("nan")), ValueError, "pixel_size_mm must be a positive number, not nan"),
        (2, dict(dome_radius_mm=0.0), ValueError, "dome_radius_mm must be a positive number, not 0.0"),
        (2, dict(dome_radius_mm=250.0), ValueError, "dome_radius_mm needs pixel_size_mm"),
        (2, dict(names=["a"]), ValueError, r"names \(1\) and frames \(2\) must have the same length"),
        (2, dict(spheres=[(1, 2)]), ValueError, r"\(row, col, radius\) triples, not \(1, 2\)"),
        (2, dict(spheres=[(1, 2, 2)]), ValueError, "sphere radius must be larger than 2 pixels, not 2.0"),
        (2, dict(spheres=[]), ValueError, "spheres must not be empty"),
    ],
)
def test_check_arguments_errors(count, options, error, message):
    with pytest.raises(error, match=message) as info:
        check_arguments(count, **options)
    assert type(info.value) is error


def test_check_frame():
    assert check_frame(np.zeros((4, 6)), "a") == (4, 6)
    assert check_frame(np.zeros((4, 6, 3)), "a", (4, 6)) == (4, 6)
    with pytest.raises(CalibrationError, match=r"frame 'b' is not an image \(array of shape \(4,\)\)"):
        check_frame(np.zeros(4), "b")
    with pytest.raises(CalibrationError, match="frame 'c' is 6x5 but the first frame is 6x4: all frames must have one size"):
        check_frame(np.zeros((5, 6)), "c", (4, 6))


def test_frame_reader_checks_against_the_first_frame_and_counts_reports():
    seen = []
    frames = Lazy([np.zeros((4, 6)), np.zeros((4, 6, 3)), np.zeros((5, 6))])
    r = reader(frames, given=False, progress=lambda d, t: seen.append((d, t)))
    assert r.shape is None and r.count == 3
    assert r.read(1).shape == (4, 6, 3) and r.shape == (4, 6)
    r.read(0)
    with pytest.raises(CalibrationError, match="frame 'f02' is 6x5 but the first frame is 6x4"):
        r.read(2)
    assert seen == [] and r.done == 0  # reading is not reporting
    r.report()
    r.report()
    assert seen == [(1, 6), (2, 6)] and r.done == 2
    assert frames.reads == [1, 1, 1]
    r.progress = None
    r.report()
    assert r.done == 3 and len(seen) == 2


def test_read_crops_keeps_float16_crops_and_patch_means(synthetic):
    scene, _, frames = synthetic()
    lazy = Lazy(frames)
    r = reader(lazy)
    guesses = truths(scene)
    patch = scene.white_patch
    crops = read_crops(r, guesses, patch)
    assert crops.image_shape == (scene.height, scene.width) and r.done == len(frames)
    assert lazy.reads == [1] * len(frames)
    assert [c.box for c in crops.spheres] == [g.box(crops.image_shape, margin=1.3) for g in guesses]
    for crop, guess in zip(crops.spheres, guesses):
        r0, c0, r1, c1 = crop.box
        assert crop.sphere is guess and crop.geometry is None and crop.origin == (r0, c0)
        assert crop.stack.dtype == np.float32 and crop.stack.shape == (len(frames), r1 - r0, c1 - c0)
        expected = np.array([as_grey(f[r0:r1, c0:c1]).astype(np.float16) for f in frames], np.float32)
        assert np.array_equal(crop.stack, expected)
        assert crop.local.center == (guess.center[0] - r0, guess.center[1] - c0)
    assert crops.patch_means == tuple(patch_mean(f, patch) for f in frames)
    assert read_crops(reader(frames), guesses).patch_means is None


def test_read_crops_stops_early_on_bad_input(synthetic):
    scene, _, frames = synthetic()
    lazy = Lazy(frames)
    with pytest.raises(ValueError, match="white_patch must be"):
        read_crops(reader(lazy), truths(scene), (10, 10, 5, 20))
    assert sum(lazy.reads) == 0  # checked before any frame is read
    r = reader(lazy)
    with pytest.raises(SphereNotFoundError, match=r"radius 40.0 is cut by the frame \(480x360 pixels\)"):
        read_crops(r, [user_sphere((100.0, 20.0, 40.0))])
    assert sum(lazy.reads) == 1 and r.done == 0
    auto = Sphere((100.0, 20.0), 40.0)  # a found sphere cut by the frame is cropped (and dropped later)
    assert crop_boxes([auto], (360, 480)) == [auto.box((360, 480), margin=1.3)]


def test_white_patch_checks():
    assert check_white_patch((1.9, 2, 3, 4)) == (1, 2, 3, 4)
    with pytest.raises(ValueError, match=r"row0 < row1, col0 < col1, not \(3, 0, 3, 4\)"):
        check_white_patch((3, 0, 3, 4))
    frame = np.full((10, 12), 0.25, np.float64)
    frame[2:4, 3:5] = 0.75
    assert patch_mean(frame, (2, 3, 4, 5)) == 0.75 and patch_mean(frame, (0, 0, 10, 12)) == pytest.approx(32 / 120, abs=1e-6)
    with pytest.raises(CalibrationError, match=r"white_patch \(20, 0, 30, 4\) lies outside the 12x10 frame"):
        patch_mean(frame, (20, 0, 30, 4))


# --------------------------------------------------------------------------- 2. the spheres


@pytest.mark.parametrize("detect_size", [1024, 300])  # 480x360 frames, then halved
def test_detect_spheres_finds_the_scene_spheres(synthetic, detect_size):
    scene, _, frames = synthetic()
    lazy = Lazy(frames)
    r = reader(lazy, given=False)
    found = detect_spheres(r, detect_size)
    assert len(found) == 2 and lazy.reads == [1] * len(frames) and r.done == len(frames)
    assert r.shape == (scene.height, scene.width)
    for sphere, truth in zip(found, scene.spheres):
        assert sphere.source == "auto"
        assert np.hypot(*np.subtract(sphere.center, truth.center)) < 0.5  # full-size coordinates
        assert abs(sphere.radius - truth.radius) < 0.5


def test_detect_spheres_on_dark_frames_is_an_error(synthetic):
    _, _, frames = synthetic()
    with pytest.raises(SphereNotFoundError, match="dark"):
        detect_spheres(reader([np.zeros_like(f) for f in frames], given=False))


def test_sphere_guesses_takes_the_given_spheres_without_reading(synthetic):
    scene, _, frames = synthetic()
    lazy = Lazy(frames)
    given = truths(scene)
    assert sphere_guesses(reader(lazy), given) is given and sum(lazy.reads) == 0
    assert len(sphere_guesses(reader(lazy, given=False), None)) == 2 and lazy.reads == [1] * len(frames)


# --------------------------------------------------------------------------- 3. silhouettes


def test_fit_guess_refines_a_rough_user_circle(synthetic):
    scene, _, frames = synthetic()
    rough = [user_sphere((s.center[0] + 1.5, s.center[1] - 2.0, s.radius * 1.06)) for s in scene.spheres]
    crops = read_crops(reader(frames), rough)
    for crop, truth in zip(crops.spheres, scene.spheres):
        fitted = fit_guess(crop)
        assert fitted.source == "user-refined" and len(fitted.edge_points) > 50
        assert np.hypot(*np.subtract(fitted.center, truth.center)) < 0.3
        assert abs(fitted.radius - truth.radius) < 0.3
        assert fit_guess(crop, refine=False) is crop.sphere


def test_fit_guess_keeps_a_user_guess_it_cannot_trust():
    stack = disc_stack()
    far = Sphere((45.0, 51.0), 20.0, source="user")  # a third too small: no fit near it is trusted
    assert fit_guess(SphereCrop(far, (0, 0, 90, 100), stack)) is far
    auto = Sphere((45.0, 51.0), 29.0)
    assert fit_guess(SphereCrop(auto, (0, 0, 90, 100), np.full_like(stack, 0.3))) is None  # nothing to fit
    fitted = fit_guess(SphereCrop(Sphere((55.0, 71.0), 29.0), (10, 20, 100, 120), stack))  # crop at (10, 20)
    assert fitted.source == "auto" and np.allclose(fitted.center, (55.3, 70.6), atol=0.1)


def test_refine_spheres_drops_found_spheres_and_places_the_rest():
    stack = disc_stack()
    good = SphereCrop(Sphere((45.0, 51.0), 29.0), (0, 0, 90, 100), stack)
    cut = SphereCrop(Sphere((195.0, 51.0), 29.0), (150, 0, 240, 100), stack)
    blank = SphereCrop(Sphere((45.0, 151.0), 29.0), (0, 100, 90, 200), np.full_like(stack, 0.3))
    kept, dropped = refine_spheres([cut, good, blank], (200, 200), Camera())
    assert [k.box for k in kept] == [good.box] and kept[0].stack is stack
    assert dropped == ["sphere at row 195, col 51 is cut by the frame",
                       "the silhouette at row 45, col 151 could not be fitted"]
    assert kept[0].geometry.radius == pytest.approx(kept[0].sphere.radius)
    assert np.allclose(kept[0].sphere.center, (45.3, 50.6), atol=0.1)


def test_refine_spheres_errors():
    stack = disc_stack()
    user = SphereCrop(Sphere((195.0, 51.0), 29.0, source="user"), (150, 0, 240, 100), stack)
    message = r"^sphere at row 195.3, col 50.6, radius 30.0 is cut by the frame \(200x200 pixels\)$"
    with pytest.raises(SphereNotFoundError, match=message):
        refine_spheres([user], (200, 200))
    given = Sphere((45.0, 51.0), 29.0, source="user")
    kept, _ = refine_spheres([SphereCrop(given, (0, 0, 90, 100), stack)], (200, 200), refine=False)
    assert kept[0].sphere is given  # kept as given
    blank = SphereCrop(Sphere((45.0, 51.0), 29.0), (0, 0, 90, 100), np.full_like(stack, 0.3))
    with pytest.raises(SphereNotFoundError, match=r"^no usable sphere: the silhouette at row 45, col 51 could not be fitted$"):
        refine_spheres([blank], (200, 200))


# --------------------------------------------------------------------------- 4. highlights


def test_find_highlights_match_the_rendered_truth(synthetic):
    scene, lights, frames = synthetic()
    frames = list(frames)
    frames[2] = np.zeros_like(frames[2])  # the LED did not fire
    crops = read_crops(reader(frames), truths(scene))
    kept, _ = refine_spheres(crops.spheres, crops.image_shape)
    found = find_highlights(kept, Camera(), crops.image_shape)
    n = len(frames)
    assert found.directions.shape == (2, n, 3) and found.points.shape == (2, n, 3) and found.weights.shape == (2, n)
    assert len(found.highlights) == n and all(len(h) == 2 for h in found.highlights)
    for s, crop in enumerate(kept):
        for i in range(n):
            tile = found.thumbnails[i][s]
            assert isinstance(tile, Thumbnail) and tile.origin == crop.origin
            h = found.highlights[i][s]
            if i == 2:
                assert isinstance(h, FailedHighlight) and "no highlight" in h.reason
                assert np.isnan(found.directions[s, i]).all() and found.weights[s, i] == 0
                continue
            truth = highlight_truth(scene, lights[i])[s]
            assert isinstance(h, Highlight)
            assert np.hypot(*np.subtract(h.position, truth.position)) < 0.5  # image coordinates
            assert angles_deg(found.directions[s, i], truth.direction) < 0.5
            assert found.weights[s, i] > 0


def test_find_highlights_narrower_max_radius_rejects_rim_highlights(synthetic):
    scene, _, frames = synthetic()
    crops = read_crops(reader(frames), truths(scene))
    kept, _ = refine_spheres(crops.spheres, crops.image_shape)
    wide = find_highlights(kept, Camera(), crops.image_shape)
    narrow = find_highlights(kept, Camera(), crops.image_shape, max_radius=0.3)
    fractions = np.array([[h.radius_fraction for h in row] for row in wide.highlights])
    assert (fractions > 0.3).any()
    kept_narrow = np.array([[bool(h) for h in row] for row in narrow.highlights])
    assert np.array_equal(kept_narrow, fractions <= 0.3)


# --------------------------------------------------------------------------- 5. directions


def highlights_table(directions, highlights, weights=None, points=None):
    directions = np.asarray(directions, np.float64)
    s, n = directions.shape[:2]
    return FrameHighlights(
        tuple(tuple(row) for row in highlights), ((None,) * s,) * n, directions,
        np.zeros((s, n, 3)) if points is None else np.asarray(points, np.float64),
        np.ones((s, n)) if weights is None else np.asarray(weights, np.float64),
    )


def test_solve_lights_rejected_reasons():
    nan = [np.nan] * 3
    ok = Highlight((1.0, 1.0), 1.0, 0.5, 3, False, 0.1, 0.2)
    found = highlights_table(
        [[[0, 0, 1.0], nan, nan, nan], [[0, 0, 1.0], nan, nan, [0, 0.6, 0.8]]],
        [[ok, ok], [FailedHighlight("dark"), FailedHighlight("dark")], [FailedHighlight("rim"), FailedHighlight("dark")],
         [FailedHighlight("rim"), ok]],
        weights=[[1, 0, 0, 0], [1, 0, 0, 1]],
    )
    lights = solve_lights(found, ("a", "b", "c", "d"), min_lights=2)
    assert lights.sources == ("mean", "rejected", "rejected", "mean")
    assert lights.rejected == {"b": "dark", "c": "rim; dark"}
    assert np.allclose(lights.directions[3], (0, 0.6, 0.8)) and np.isnan(lights.directions[1]).all()
    assert lights.positions is not None and lights.positions.shape == (4, 3)  # two spheres: triangulated
    with pytest.raises(TooFewLightsError, match=r"^only 2 of 4 frames gave a usable highlight, 3 needed \(most often: dark\)$"):
        solve_lights(found, ("a", "b", "c", "d"))
    no_reason = highlights_table([[nan]], [[ok]], weights=[[0.0]])
    assert solve_lights(no_reason, ("x",), min_lights=0).rejected == {"x": "no direction"}
    with pytest.raises(TooFewLightsError, match=r"^only 1 of 1 frames gave a usable highlight, 2 needed$"):
        solve_lights(highlights_table([[[0, 0, 1.0]]], [[ok]]), ("x",), min_lights=2)


def test_solve_lights_places_a_one_sphere_light_on_the_dome():
    light = np.array([30.0, 40.0, 100.0])
    point = np.array([[[-50.0, 0.0, 10.0]]])
    ray = (light - point) / np.linalg.norm(light - point)
    found = highlights_table(ray, [[None]], points=point)
    at_sphere = solve_lights(found, ("x",), min_lights=1)
    assert at_sphere.sources == ("mean",) and np.allclose(at_sphere.directions[0], ray[0, 0])
    for pixel_size_mm in (None, 2.0):  # the dome needs both
        assert solve_lights(found, ("x",), min_lights=1, pixel_size_mm=pixel_size_mm).sources == ("mean",)
    radius_px = np.linalg.norm(light)
    on_dome = solve_lights(found, ("x",), min_lights=1, pixel_size_mm=2.0, dome_radius_mm=2.0 * radius_px)
    assert on_dome.sources == ("dome",) and angles_deg(on_dome.directions[0], light) < 1e-6


def test_lens_warnings():
    wide = Sphere((50.0, 50.0), 30.0, CurveFit((50.0, 50.0), (31.0, 29.0), 0.0, 0.1, 100))
    round_enough = Sphere((50.0, 50.0), 30.0, CurveFit((50.0, 50.0), (30.1, 29.9), 0.0, 0.1, 100))
    [warning] = lens_warnings([round_enough, wide, Sphere((5.0, 5.0), 3.0)], Camera())
    assert warning.startswith("sphere 2's silhouette is elliptical (axes ratio 0.935)")
    assert lens_warnings([wide], Camera.from_lens(28.0, 36.0, 480)) == []


# --------------------------------------------------------------------------- 6. gains


def test_patch_gains():
    gains = patch_gains([0.5, 1.0, 0.5, 0.7, 0.3], [[0, 0, 1], [0, 0, 1], [0, 0.6, 0.8], [0.995, 0, 0.0999], [np.nan] * 3])
    assert gains[:3] == pytest.approx([0.8, 1.6, 1.0])  # 0.5/0.8 = 0.625 is the median
    assert np.isnan(gains[3:]).all()  # grazing (cos < 0.1), no direction
    assert np.isnan(patch_gains([0.5, 0.5], [[0, 0, 1]] * 2, min_cosine=1.1)).all()  # none usable: no median


# --------------------------------------------------------------------------- the whole


def assert_same(a, b):
    """Equal bit for bit: arrays (NaNs equal), dataclasses, tuples, dicts."""
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    elif hasattr(a, "__dataclass_fields__"):
        for field in a.__dataclass_fields__:
            assert_same(getattr(a, field), getattr(b, field))
    elif isinstance(a, (tuple, list)):
        assert type(a) is type(b) and len(a) == len(b)
        for x, y in zip(a, b):
            assert_same(x, y)
    else:
        assert a == b


def test_the_reader_keeps_frames_up_to_its_budget_and_reads_the_rest_again():
    frames = [np.full((8, 10), i, np.uint16) for i in range(5)]
    lazy = Lazy(frames)
    r = FrameReader(lazy, tuple("abcde"), total=10, keep_bytes=2 * frames[0].nbytes)
    for _ in range(2):
        assert [int(r.read(i)[0, 0]) for i in range(5)] == [0, 1, 2, 3, 4]
    assert lazy.reads == [1, 1, 2, 2, 2]
    assert sorted(r.kept) == [0, 1]


@pytest.mark.parametrize("given", [False, True])
def test_calibrate_is_the_sequence_of_its_stages(synthetic, given):
    scene, _, frames = synthetic()
    patch = scene.white_patch
    seen, lazy = [], Lazy(frames)
    spheres = [(*s.center, s.radius) for s in scene.spheres] if given else None
    cal = calibrate(lazy, spheres=spheres, white_patch=patch, progress=lambda d, t: seen.append((d, t)))
    n, passes = len(frames), 1 if given else 2
    assert lazy.reads == [1] * n  # a small stack is decoded once, kept for the second pass
    assert seen == [(k, passes * n) for k in range(1, passes * n + 1)]

    names, guesses = check_arguments(n, spheres=spheres)
    r = FrameReader(frames, names, total=passes * n)
    crops = read_crops(r, sphere_guesses(r, guesses), patch)
    kept, dropped = refine_spheres(crops.spheres, crops.image_shape)
    found = find_highlights(kept, Camera(), crops.image_shape)
    lights = solve_lights(found, names)
    assert cal.names == names and cal.image_shape == crops.image_shape and not dropped
    assert_same(cal.spheres, tuple(k.sphere for k in kept))
    assert_same(cal.geometries, tuple(k.geometry for k in kept))
    assert_same(cal.highlights, found.highlights)
    assert_same(cal.thumbnails, found.thumbnails)
    assert_same(cal.sphere_directions, found.directions)
    assert_same(cal.reflection_points, found.points)
    assert_same(cal.directions, lights.directions)
    assert_same(cal.spread_deg, lights.spread_deg)
    assert_same(cal.positions, lights.positions)
    assert cal.direction_sources == lights.sources and cal.rejected == lights.rejected
    assert_same(cal.gains, patch_gains(crops.patch_means, lights.directions))
    assert {s.source for s in cal.spheres} == ({"user-refined"} if given else {"auto"})
