"""Cross-validated kernel widths: leave-one-light-out predicts held-out quality."""

from __future__ import annotations

import numpy as np
import pytest

from encode.resample import resample_matrix
from encode.tuning import (
    KRIGING_LENGTHS,
    KRIGING_MEANS_SCANNED,
    KRIGING_NOISES,
    KRIGING_REGULARISATIONS,
    KRIGING_SMOOTHINGS,
    Tuning,
    choose_bilinear_prior,
    choose_kriging_prior,
    choose_rbf_sigma,
    choose_ridge,
    default_sigma,
    loo_bilinear_weights,
    loo_kriging_weights,
    loo_psnr,
    loo_rbf_weights,
    loo_ridge_weights,
)
from encode.weights import bilinear_weights, rbf_weights


def fibonacci(n, offset=0.5):
    i = np.arange(n) + offset
    z = 1 - i / n * 0.8
    r = np.sqrt(1 - z * z)
    phi = i * np.pi * (3 - np.sqrt(5))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


FIT = fibonacci(40)
TEST = fibonacci(23, offset=0.25) @ np.array([[0.8, -0.6, 0], [0.6, 0.8, 0], [0, 0, 1]])


def shading(lights, count=400, seed=0):
    """Lambertian pixels with random normals and albedos plus a soft highlight: (count, N, 3)."""
    rng = np.random.default_rng(seed)
    n = rng.normal(size=(count, 3)) * [0.4, 0.4, 0]
    n[:, 2] = 1
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    albedo = rng.uniform(80, 220, size=(count, 1, 3))
    dot = np.clip(n @ lights.T, 0, None)[..., None]
    half = lights + [0, 0, 1]
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    spec = np.clip(n @ half.T, 0, None)[..., None] ** 8
    return np.clip(albedo * dot + 30 * spec, 0, 255)


def test_default_sigma_follows_density():
    assert default_sigma(100) == pytest.approx(0.125)
    assert default_sigma(25) == pytest.approx(0.25)
    with pytest.raises(ValueError):
        default_sigma(0)


def test_loo_rbf_weights_exclude_each_light():
    w = loo_rbf_weights(FIT, 0.2)
    assert np.all(np.diag(w) == 0)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    others = np.arange(1, 40)
    np.testing.assert_allclose(w[0, others], rbf_weights(FIT[0], FIT[others], 0.2)[0])


def test_loo_bilinear_weights_predict_constants():
    w = loo_bilinear_weights(FIT, 8, sigma=0.2, regularisation=0.1)
    assert np.all(np.diag(w) == 0)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-9)


def test_loo_psnr_is_the_mean_over_lights():
    x = np.zeros((2, 3, 3))
    x[:, 1] = 25.5  # predicting light 1 from the others errs by 25.5 (20 dB), lights 0 and 2 are exact
    w = np.array([[0, 0, 1.0], [1.0, 0, 0], [1.0, 0, 0]])
    assert loo_psnr(w, x, x) == pytest.approx((20.0 + 2 * 10 * np.log10(255**2 / 1e-6)) / 3)


def test_rbf_sigma_chosen_by_loo_is_near_best_at_new_lights():
    fit, test = shading(FIT), shading(TEST)
    tuning = choose_rbf_sigma(fit, fit, FIT)
    assert isinstance(tuning, Tuning) and tuning.chosen_by == "leave-one-light-out"
    sigmas = [c[0] for c in tuning.candidates]
    assert sigmas[0] < tuning.value[0] < sigmas[-1]

    def test_psnr(sigma):
        pred = np.clip(np.einsum("mn,snk->smk", rbf_weights(TEST, FIT, sigma), fit), 0, 255)
        mse = np.mean((pred - test) ** 2, axis=(0, 2))
        return np.mean(10 * np.log10(255**2 / mse))

    scores = {s: test_psnr(s) for s in sigmas}
    assert scores[tuning.value[0]] > max(scores.values()) - 0.5
    assert scores[tuning.value[0]] > test_psnr(0.06) + 1.0  # a too-narrow kernel is clearly worse
    summary = tuning.as_dict()
    assert summary["loo_psnr"] == pytest.approx(tuning.psnr, abs=1e-3) and len(summary["candidates"]) == 21


def test_bilinear_prior_chosen_by_loo_is_near_best_at_new_lights():
    fit, test = shading(FIT, 200), shading(TEST, 200)
    factors, regs = (0.5, 1.0, 2.0), (0.01, 0.1, 1.0)
    tuning = choose_bilinear_prior(
        fit, FIT, 8, factors=factors, regularisations=regs, blends=(0.0,), smoothings=(0.0,)
    )
    assert len(tuning.candidates) == 9 and tuning.value[2:] == (0.0, "hsh9", 0.0)

    def test_psnr(sigma, k):
        m = resample_matrix(FIT, 8, sigma=sigma, regularisation=k)
        pred = np.clip(np.einsum("mn,snk->smk", bilinear_weights(TEST, 8) @ m, fit), 0, 255)
        mse = np.mean((pred - test) ** 2, axis=(0, 2))
        return np.mean(10 * np.log10(255**2 / mse))

    scores = {(s, k): test_psnr(s, k) for s, k, *_ in tuning.candidates}
    assert scores[tuning.value[:2]] > max(scores.values()) - 0.5


def _bilinear_test_psnr(fit, test, sigma, k, blend, polynomial, mu):
    m = resample_matrix(FIT, 8, sigma=sigma, regularisation=k, blend=blend, polynomial=polynomial, smoothing=mu)
    pred = np.clip(np.einsum("mn,snk->smk", bilinear_weights(TEST, 8) @ m, fit), 0, 255)
    mse = np.mean((pred - test) ** 2, axis=(0, 2))
    return np.mean(10 * np.log10(255**2 / mse))


def test_bilinear_hsh_prior_and_smoothing_chosen_by_loo_beat_relight_resampling_at_new_lights():
    fit, test = shading(FIT, 200), shading(TEST, 200)
    factors, regs = (0.5, 1.0, 2.0), (0.01, 0.1, 1.0)
    full = choose_bilinear_prior(fit, FIT, 8, factors=factors, regularisations=regs, blends=(0.0, 0.5, 1.0))
    # blend 0: 3 widths; blend ½: 3 widths × 3 polynomials; blend 1: 3 polynomials; × 3 k × 2 μ
    assert len(full.candidates) == (3 + 9 + 3) * 3 * 2
    assert {c[2] for c in full.candidates} == {0.0, 0.5, 1.0} and {c[4] for c in full.candidates} == {0.0, 0.1}
    relight = choose_bilinear_prior(fit, FIT, 8, factors=factors, regularisations=regs, blends=(0.0,), smoothings=(0.0,))
    assert full.psnr > relight.psnr
    chosen = _bilinear_test_psnr(fit, test, *full.value)
    assert chosen > _bilinear_test_psnr(fit, test, *relight.value) + 1.0
    others = [_bilinear_test_psnr(fit, test, *c[:-1]) for c in full.candidates[::7]]
    assert chosen > max(others) - 0.5
    summary = full.as_dict(top=4)
    assert len(summary["candidates"]) == 4 and summary["candidates"][0][-1] == pytest.approx(full.psnr, abs=1e-3)
    assert len(summary["candidates"][0]) == 6 and isinstance(summary["candidates"][0][3], str)


def test_default_bilinear_search_scans_the_gaussian_or_the_hsh_prior_with_and_without_smoothing():
    tuning = choose_bilinear_prior(shading(FIT, 50), FIT, 8, factors=(1.0, 2.0), regularisations=(0.1,))
    assert sorted({(c[2], c[3]) for c in tuning.candidates}) == [
        (0.0, "hsh9"), (1.0, "hsh4"), (1.0, "hsh9"), (1.0, "ptm")
    ]
    assert len(tuning.candidates) == (2 + 3) * 2


def test_bilinear_search_rejects_bad_blends():
    with pytest.raises(ValueError, match="blends"):
        choose_bilinear_prior(shading(FIT, 10), FIT, 8, blends=(1.5,))


@pytest.mark.parametrize(
    "shape",
    [
        {},
        {"blend": 0.5, "polynomial": "hsh4", "smoothing": 0.1},
        {"blend": 1.0, "polynomial": "hsh9", "smoothing": 1.0},
        {"blend": 1.0, "polynomial": "ptm", "smoothing": 0.0},
    ],
)
def test_batched_loo_bilinear_equals_refitting_without_each_light(shape):
    w = loo_bilinear_weights(FIT, 6, sigma=0.25, regularisation=0.05, **shape)
    assert np.all(np.diag(w) == 0)
    for j in (0, 17, 39):
        others = np.delete(np.arange(40), j)
        m = resample_matrix(FIT[others], 6, sigma=0.25, regularisation=0.05, **shape)
        np.testing.assert_allclose(w[j, others], bilinear_weights(FIT[j], 6)[0] @ m, atol=1e-10)


def test_closed_form_loo_ridge_equals_refitting():
    from encode.fit import ridge_inverse
    from encode.weights import hsh_weights

    a = hsh_weights(FIT)
    w = loo_ridge_weights(a, 0.0)
    for j in (0, 21):
        others = np.delete(np.arange(40), j)
        np.testing.assert_allclose(w[j, others], a[j] @ ridge_inverse(a[others]), atol=1e-10)
        assert w[j, j] == 0
    # with a ridge the penalty is fixed by the full set: refit with that same penalty
    penalty = np.full(9, 0.05 * np.trace(a.T @ a) / 9)
    penalty[0] = 0
    w = loo_ridge_weights(a, 0.05)
    others = np.delete(np.arange(40), 7)
    refit = np.linalg.solve(a[others].T @ a[others] + np.diag(penalty), a[others].T)
    np.testing.assert_allclose(w[7, others], a[7] @ refit, atol=1e-10)


def test_ridge_is_zero_for_exact_polynomials_and_positive_for_sparse_noisy_lights():
    from encode.weights import hsh_weights

    a = hsh_weights(FIT)
    exact = np.einsum("nt,stk->snk", a, np.random.default_rng(5).normal(size=(300, 9, 3)) * 20 + 100)
    assert choose_ridge(a, exact, exact).value == (0.0,)
    rng = np.random.default_rng(1)
    z = rng.uniform(0.2, 1, 11)  # 11 scattered hand-held lights for 9 terms: plain least squares overfits
    phi = rng.uniform(0, 2 * np.pi, 11)
    sparse = np.stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z], 1)
    shaded = shading(sparse, 300) + rng.normal(scale=6.0, size=(300, 11, 3))
    tuning = choose_ridge(hsh_weights(sparse), shaded, shaded)
    assert tuning.value[0] > 0
    assert tuning.psnr > dict(tuning.candidates)[0.0] + 1.0


# ---- the kriging prior ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "shape",
    [
        {"mean": "none", "length": 0.45, "noise": 0.1, "regularisation": 0.1, "smoothing": 0.1},
        {"mean": "hsh4", "length": 0.3, "noise": 1.0, "regularisation": 1.0, "smoothing": 0.0},
        {"mean": "hsh9", "length": 0.9, "noise": 0.3, "regularisation": 0.1, "smoothing": 0.1},
    ],
)
def test_closed_form_loo_kriging_equals_refitting_without_each_light(shape):
    ell = FIT[:24]
    w = loo_kriging_weights(ell, 6, **shape)
    assert np.all(np.diag(w) == 0)
    for j in range(24):
        others = np.delete(np.arange(24), j)
        m = resample_matrix(ell[others], 6, **shape)
        np.testing.assert_allclose(w[j, others], bilinear_weights(ell[j], 6)[0] @ m, atol=1e-9)


def test_loo_kriging_with_a_mean_predicts_constants():
    w = loo_kriging_weights(FIT, 12, mean="hsh4", length=0.45, noise=0.1, regularisation=0.1, smoothing=0.1)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-6)


def test_kriging_search_picks_the_candidate_with_the_best_loo_psnr():
    fit = shading(FIT, 150)
    means, lengths, noises, regs = ("none", "hsh4"), (0.3, 0.9), (0.1, 1.0), (0.1, 1.0)
    tuning = choose_kriging_prior(fit, FIT, 8, means=means, lengths=lengths, noises=noises, regularisations=regs)
    assert len(tuning.candidates) == 2 * 2 * 2 * 2 and tuning.chosen_by == "leave-one-light-out"
    scores = {}
    for m in means:
        for le in lengths:
            for nu in noises:
                for k in regs:
                    w = loo_kriging_weights(FIT, 8, mean=m, length=le, noise=nu, regularisation=k, smoothing=0.1)
                    scores[(m, le, nu, k, 0.1)] = loo_psnr(w, fit, fit)
    for *value, psnr in tuning.candidates:
        assert psnr == pytest.approx(scores[tuple(value)], abs=1e-4)
    assert tuning.value == max(scores, key=scores.get) and tuning.psnr == pytest.approx(max(scores.values()), abs=1e-4)
    summary = tuning.as_dict(top=3)
    assert summary["candidates"][0][:5] == list(tuning.value) and isinstance(summary["candidates"][0][0], str)


def test_default_kriging_search_and_its_gain_over_the_gaussian_prior_at_new_lights():
    fit, test = shading(FIT, 200), shading(TEST, 200)
    tuning = choose_kriging_prior(fit, FIT, 12)
    assert len(tuning.candidates) == (len(KRIGING_MEANS_SCANNED) * len(KRIGING_LENGTHS) * len(KRIGING_NOISES)
                                      * len(KRIGING_REGULARISATIONS) * len(KRIGING_SMOOTHINGS)) == 96
    mean, length, noise, k, mu = tuning.value
    m = resample_matrix(FIT, 12, mean=mean, length=length, noise=noise, regularisation=k, smoothing=mu)
    pred = np.clip(np.einsum("mn,snk->smk", bilinear_weights(TEST, 12) @ m, fit), 0, 255)
    kriging = np.mean(10 * np.log10(255**2 / np.mean((pred - test) ** 2, axis=(0, 2))))
    gauss = choose_bilinear_prior(fit, FIT, 12, factors=(0.72, 1.0, 1.45), regularisations=(0.01, 0.1, 1.0))
    assert tuning.psnr > gauss.psnr
    g = resample_matrix(FIT, 12, sigma=gauss.value[0], regularisation=gauss.value[1], blend=gauss.value[2],
                        polynomial=gauss.value[3], smoothing=gauss.value[4])
    pred = np.clip(np.einsum("mn,snk->smk", bilinear_weights(TEST, 12) @ g, fit), 0, 255)
    assert kriging > np.mean(10 * np.log10(255**2 / np.mean((pred - test) ** 2, axis=(0, 2)))) + 0.5


@pytest.mark.parametrize(
    "kw, match",
    [({"means": ("hsh6",)}, "means"), ({"lengths": (0.0,)}, "lengths"), ({"noises": (-1.0,)}, "noises"),
     ({"regularisations": ()}, "regularisations"), ({"smoothings": (-0.1,)}, "smoothings")],
)
def test_kriging_search_rejects_bad_candidates(kw, match):
    with pytest.raises(ValueError, match=match):
        choose_kriging_prior(shading(FIT, 10), FIT, 8, **kw)
