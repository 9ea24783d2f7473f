"""Light weights against hand-computed values (reference relight-format.md §2.4, §3.2)."""

import math

import numpy as np
import pytest

from encode.weights import (
    HSH_MAX_THETA,
    adaptive_rbf_weights,
    bilinear_weights,
    hsh_weights,
    octahedral_coords,
    octahedral_directions,
    ptm_weights,
    rbf_weights,
    sh_weights,
)


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def test_ptm_terms_in_relight_order():
    w = ptm_weights([[0.3, -0.4, math.sqrt(0.75)]], 6)
    assert w.shape == (1, 6)
    np.testing.assert_allclose(w[0], [1, 0.3, -0.4, 0.09, -0.12, 0.16])
    np.testing.assert_allclose(ptm_weights([0.3, -0.4, 0.866], 3)[0], [1, 0.3, -0.4])


@pytest.mark.parametrize("nterms", [0, 4, 9])
def test_ptm_rejects_other_term_counts(nterms):
    with pytest.raises(ValueError, match="nterms"):
        ptm_weights([0, 0, 1], nterms)


def test_hsh_at_zenith():
    w = hsh_weights([0.0, 0.0, 1.0])[0]
    expected = np.zeros(9)
    # theta = 0: cos(theta) = 1 and k = sqrt(cT - cT^2) = 0, so only terms 0, 2 and 6 survive.
    expected[0] = 1 / math.sqrt(2 * math.pi)
    expected[2] = math.sqrt(3 / (2 * math.pi))
    expected[6] = math.sqrt(5 / (2 * math.pi))
    np.testing.assert_allclose(w, expected, atol=1e-12)


def test_hsh_at_sixty_degrees_along_x():
    # theta = 60 deg, phi = 0: cT = 1/2, k = 1/2, cos(phi) = 1, sin(phi) = 0.
    light = [math.sin(math.pi / 3), 0.0, math.cos(math.pi / 3)]
    w = hsh_weights(light)[0]
    expected = [
        1 / math.sqrt(2 * math.pi),
        math.sqrt(6 / math.pi) * 0.5,
        0.0,
        0.0,
        math.sqrt(30 / math.pi) * (0.25 - 0.5),
        0.0,
        math.sqrt(5 / (2 * math.pi)) * (1 - 3 + 1.5),
        0.0,
        0.0,
    ]
    np.testing.assert_allclose(w, expected, atol=1e-12)
    np.testing.assert_allclose(hsh_weights(light, 4)[0], expected[:4], atol=1e-12)


def test_hsh_phi_uses_y_and_clamps_grazing_lights():
    # phi = 90 deg puts the first-order term into term 3 (sin phi) instead of term 1.
    w = hsh_weights(unit([0, 1, 1]))[0]
    assert abs(w[1]) < 1e-12 and w[3] > 0.5
    grazing = hsh_weights([1.0, 0.0, 0.0])[0]
    clamped = hsh_weights([math.sin(HSH_MAX_THETA), 0.0, math.cos(HSH_MAX_THETA)])[0]
    np.testing.assert_allclose(grazing, clamped, atol=1e-12)
    openlime = hsh_weights([1.0, 0.0, 0.0], max_theta=math.pi / 2 - 0.15)[0]
    assert not np.allclose(openlime, grazing)


def test_sh_terms():
    x, y, z = unit([0.2, 0.3, 0.9])
    a = 0.5 * math.sqrt(3 / math.pi)
    b = 0.5 * math.sqrt(15 / math.pi)
    expected = [0.5 / math.sqrt(math.pi), a * y, a * z, a * x, b * x * y, b * y * z,
                0.25 * math.sqrt(5 / math.pi) * (3 * z * z - 1), b * x * z,
                0.25 * math.sqrt(15 / math.pi) * (x * x - y * y)]
    np.testing.assert_allclose(sh_weights([x, y, z])[0], expected)


def test_octahedral_map_corners_and_centre():
    res = 9
    coords = octahedral_coords(
        [[0, 0, 1], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], unit([1, 1, 0])], res
    )
    np.testing.assert_allclose(
        coords, [[4, 4], [8, 0], [0, 8], [8, 8], [0, 0], [8, 4]], atol=1e-12
    )


@pytest.mark.parametrize("res", [3, 8, 9])
def test_octahedral_directions_invert_the_map(res):
    directions = octahedral_directions(res)
    assert directions.shape == (res * res, 3)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0)
    assert np.all(directions[:, 2] >= 0)
    y, x = np.divmod(np.arange(res * res), res)
    np.testing.assert_allclose(octahedral_coords(directions, res), np.stack([x, y], 1), atol=1e-9)


def test_bilinear_weights_hit_nodes_and_interpolate_linear_functions():
    res = 8
    nodes = octahedral_directions(res)
    np.testing.assert_allclose(bilinear_weights(nodes, res), np.eye(res * res), atol=1e-9)
    rng = np.random.default_rng(1)
    lights = np.column_stack([rng.uniform(-0.7, 0.7, (50, 2)), np.ones(50)])
    lights /= np.linalg.norm(lights, axis=1, keepdims=True)
    w = bilinear_weights(lights, res)
    assert (np.count_nonzero(w, axis=1) <= 4).all()
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    # A function linear in the grid coordinates is reproduced exactly by bilinear weights.
    y, x = np.divmod(np.arange(res * res), res)
    node_values = 2.0 * x - 0.5 * y + 3.0
    g = octahedral_coords(lights, res)
    np.testing.assert_allclose(w @ node_values, 2.0 * g[:, 0] - 0.5 * g[:, 1] + 3.0, atol=1e-9)


def test_bilinear_weights_hand_computed():
    # Light at (gx, gy) = (1.25, 0.5) on a 3x3 grid: u = 2*1.25/2 - 1 = 0.25, v = -0.5.
    u, v = 0.25, -0.5
    lx, ly = (u - v) / 2, (u + v) / 2  # inverse of u = lx + ly, v = ly - lx on the |.|=1 plane
    light = [lx, ly, 1 - abs(lx) - abs(ly)]
    w = bilinear_weights(light, 3)[0]
    expected = np.zeros(9)
    expected[1 + 0 * 3] = 0.75 * 0.5  # (sx, sy) = (1, 0), dx = 0.25, dy = 0.5
    expected[2 + 0 * 3] = 0.25 * 0.5
    expected[1 + 1 * 3] = 0.75 * 0.5
    expected[2 + 1 * 3] = 0.25 * 0.5
    np.testing.assert_allclose(w, expected, atol=1e-12)


def test_rbf_weights_hand_computed_with_cutoff():
    lights = np.array([[0, 0, 1], unit([0.1, 0, 1]), unit([0.5, 0, 1])])
    sigma = 0.125
    w = rbf_weights([0, 0, 1], lights, sigma)[0]
    d2 = ((lights - [0, 0, 1]) ** 2).sum(axis=1)
    raw = np.exp(-d2 / sigma**2)
    raw /= raw.sum()
    assert raw[2] < 0.001  # the far light falls under the cut-off ...
    kept = np.where(raw > 0.001, raw, 0.0)
    np.testing.assert_allclose(w, kept / kept.sum())
    assert w[2] == 0.0  # ... and the others are renormalised
    wide = rbf_weights([0, 0, 1], lights, 1.0, cutoff=0.0)[0]
    assert (wide > 0).all()


def test_rbf_weights_many_queries_and_no_underflow():
    rng = np.random.default_rng(2)
    lights = rng.normal(size=(30, 3))
    lights[:, 2] = np.abs(lights[:, 2])
    lights /= np.linalg.norm(lights, axis=1, keepdims=True)
    w = rbf_weights(lights[:5], lights, 0.01)
    np.testing.assert_allclose(w[:, :5], np.eye(5), atol=1e-12)
    far = rbf_weights([0, 0, -1], lights, 0.001)  # exp(-d^2/sigma^2) underflows in float64
    assert np.isfinite(far).all() and far.sum() == pytest.approx(1.0)


def test_adaptive_rbf_weights_follow_openlime_formula():
    lights = np.array([[0, 0, 1], unit([0.3, 0, 1]), unit([0, 0.6, 1]), unit([-0.8, 0.1, 1])])
    q = unit([0.1, 0.1, 1])
    d = np.linalg.norm(lights - q, axis=1)
    m = (d * np.exp(-2 * d)).sum() / np.exp(-2 * d).sum()
    raw = np.exp(-(8 / m) * d * d)
    np.testing.assert_allclose(adaptive_rbf_weights(q, lights)[0], raw / raw.sum())
    assert not np.allclose(adaptive_rbf_weights(q, lights)[0], rbf_weights(q, lights, 0.125)[0])


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: rbf_weights([0, 0, 1], [[0, 0, 1]], 0.0), "sigma"),
        (lambda: rbf_weights([0, 0], [[0, 0, 1]], 0.1), "query"),
        (lambda: rbf_weights([0, 0, 1], np.zeros((0, 3)), 0.1), "at least one"),
        (lambda: bilinear_weights([0, 0, 1], 1), "resolution"),
        (lambda: octahedral_coords([0, 0, 0], 8), "zero"),
        (lambda: hsh_weights([0, 0, np.nan]), "finite"),
    ],
)
def test_bad_arguments_name_the_parameter(call, match):
    with pytest.raises(ValueError, match=match):
        call()
