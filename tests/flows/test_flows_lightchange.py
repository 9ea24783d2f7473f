"""flows.lightchange: how far the lights moved between two calibrations."""

import numpy as np
import pytest

from calib.profile import DomeProfile, add_profile_version
from flows.lightchange import angles_deg, describe, light_change, lp_lights, profile_lights
from formats.lp import write_lp


def tilted(direction, degrees):
    """``direction`` turned by ``degrees`` about an axis at right angles to it."""
    d = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    axis = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    axis /= np.linalg.norm(axis)
    t = np.radians(degrees)
    return d * np.cos(t) + np.cross(axis, d) * np.sin(t)


def test_angles_are_exact_from_thousandths_of_a_degree_to_half_a_turn():
    rng = np.random.default_rng(5)
    dirs = rng.normal(size=(6, 3))
    wanted = np.array([0.001, 0.05, 1.0, 10.0, 90.0, 179.0])
    moved = np.array([tilted(d, a) for d, a in zip(dirs, wanted)]) * 3.0  # length does not count
    np.testing.assert_allclose(angles_deg(dirs, moved), wanted, rtol=1e-9)


def test_change_between_two_lp_files_names_the_light_that_moved_most(tmp_path):
    rng = np.random.default_rng(7)
    old = rng.normal(size=(5, 3))
    old[:, 2] = np.abs(old[:, 2]) + 0.5
    moves = [0.1, 0.3, 2.5, 0.3, 0.6]
    new = np.array([tilted(d, a) for d, a in zip(old, moves)])
    names = [f"developed/led-{i:03d}.png" for i in range(1, 6)]
    write_lp(tmp_path / "old.lp", names, old)
    write_lp(tmp_path / "new.lp", names[:4] + ["developed/led-009.png"], new)

    change = light_change(lp_lights(tmp_path / "old.lp"), lp_lights(tmp_path / "new.lp"))
    assert change.count == 4 and change.only_old == 1 and change.only_new == 1
    assert change.worst == "led-003.png"
    assert change.max_deg == pytest.approx(2.5, abs=1e-5)
    assert change.mean_deg == pytest.approx(np.mean(moves[:4]), abs=1e-5)
    assert describe(change) == ("lights moved 0.80 deg mean, 2.50 deg max (led-003.png), over 4 lights "
                                "(1 only in the old lights, 1 only in the new lights)")
    assert light_change({}, lp_lights(tmp_path / "new.lp")) is None
    assert lp_lights(tmp_path / "missing.lp") == {}


def test_change_between_two_profile_versions_is_per_led(tmp_path):
    profile = tmp_path / "dome.json"
    assert profile_lights(profile) == {}
    first = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.6, 0.8]])
    add_profile_version(profile, DomeProfile(leds=[1, 2, 3], directions=first), label="nominal")
    second = np.array([first[0], tilted(first[1], 1.5), first[2]])
    add_profile_version(profile, DomeProfile(leds=[1, 2, 3], directions=second))

    change = light_change(profile_lights(profile, 1), profile_lights(profile))
    assert (change.count, change.worst) == (3, "LED 2")
    assert change.max_deg == pytest.approx(1.5, abs=1e-6)
    assert change.as_dict()["mean_deg"] == pytest.approx(0.5, abs=1e-6)
