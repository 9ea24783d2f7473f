"""The fast projection path: chunked quantised bands, BLAS thread limit, band-wise stack writes."""

from __future__ import annotations

import functools
import threading

import numpy as np
import pytest
from threadpoolctl import threadpool_info

import encode.fit as fit
from encode.fit import (
    LinearProjector,
    one_blas_thread,
    pca_projector,
    polynomial_projector,
    quantised_band,
    response_operator,
)
from encode.stack import PixelStack, run_parallel
from encode.weights import ptm_weights
import encode_bundle_builders as builders  # tests/encode, on sys.path via conftest.py


dome = functools.partial(builders.dome, 20, seed=0, reach=0.75)

RNG = np.random.default_rng(3)


def reference_quantised(projector, pixels, scale, bias):
    """Pixel-major float64 projection and quantisation, the definition quantised_band implements."""
    x = pixels.reshape(pixels.shape[0], -1).astype(np.float64)
    c = x @ projector.matrix.astype(np.float64) + projector.offset
    return np.floor(np.clip(c / scale + 255.0 * bias + 0.5, 0, 255)).astype(np.uint8)


@pytest.mark.parametrize("npix", [1, 7, 2048, 2049, 5000])
def test_quantised_band_matches_pixel_major_definition_across_chunks(npix, monkeypatch):
    monkeypatch.setattr(fit, "PROJECT_CHUNK", 1024)  # several chunks and a ragged last one
    lights = dome()
    pixels = RNG.integers(0, 256, size=(npix, len(lights), 3), dtype=np.uint8)
    band = np.ascontiguousarray(pixels.transpose(1, 2, 0))  # the stack's (N, 3, npix)
    projector = pca_projector(response_operator(len(lights)), np.full((len(lights), 3), 100.0),
                              RNG.normal(size=(5, len(lights), 3)))
    scale, bias = RNG.uniform(0.02, 0.1, 5), RNG.uniform(0.2, 0.8, 5)
    got = quantised_band(projector, band, scale, bias)
    want = reference_quantised(projector, pixels, scale, bias)
    assert got.shape == (npix, 5) and got.dtype == np.uint8
    diff = np.abs(got.astype(int) - want)
    assert diff.max() <= 1 and (diff > 0).mean() < 0.01  # float32 rounding at .5 boundaries only
    assert (got == 0).any() or (got == 255).any() or npix < 100  # the clamp was exercised


def test_quantised_band_keeps_plane_order_for_polynomials():
    lights = dome()
    coeffs = np.array([120.0, 10.0, -8.0, 3.0, 2.0, -1.0])
    grey = ptm_weights(lights, 6) @ coeffs
    pixels = np.repeat(np.round(grey)[None, :, None], 3, axis=2).astype(np.uint8)
    band = np.ascontiguousarray(pixels.transpose(1, 2, 0))
    q = quantised_band(polynomial_projector(ptm_weights(lights, 6)), band, np.ones(18), np.full(18, 0.3))
    assert q.shape == (1, 18)
    # plane 3·term + channel: each term's three channels agree for a grey pixel
    assert np.all(q[0, 0::3] == q[0, 1::3]) and np.all(q[0, 0::3] == q[0, 2::3])
    assert abs(int(q[0, 0]) - round(120 + 255 * 0.3)) <= 1


def test_quantised_band_empty_band():
    p = LinearProjector(np.ones((6, 4), np.float32), np.zeros(4, np.float32))
    assert quantised_band(p, np.zeros((2, 3, 0), np.uint8), np.ones(4), np.zeros(4)).shape == (0, 4)


def _blas_threads():
    return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]


def test_one_blas_thread_holds_every_blas_library_at_one_thread_from_any_thread():
    assert _blas_threads(), "numpy's BLAS should be visible to threadpoolctl"
    inside = []

    def worker():
        one_blas_thread()
        inside.append(_blas_threads())

    threads = [threading.Thread(target=worker) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert inside and all(v == [1] * len(v) for v in inside)
    assert _blas_threads() == [1] * len(_blas_threads())  # kept: never restored


def test_run_parallel_propagates_the_first_error_and_ticks():
    ticks = []
    run_parallel(lambda i: None, 5, 2, lambda: ticks.append(1))
    assert len(ticks) == 5

    def task(i):
        if i == 2:
            raise ValueError("bad item 2")

    with pytest.raises(ValueError, match="bad item 2"):
        run_parallel(task, 6, 2)


@pytest.mark.parametrize("bgr", [False, True])
def test_stack_band_wise_write_reads_back_every_band(tmp_path, bgr):
    images = RNG.integers(0, 256, size=(3, 11, 5, 3), dtype=np.uint8)
    with PixelStack(tmp_path, count=3, height=11, width=5, band_rows=4) as stack:
        for i, image in enumerate(images):
            stack.write_image(i, image, bgr=bgr)
        rgb = images[..., ::-1] if bgr else images
        for b, (r0, r1) in enumerate(stack.bands):
            band = stack.read_band(b)
            want = rgb[:, r0:r1].reshape(3, -1, 3).transpose(0, 2, 1)  # (N, 3, npix)
            np.testing.assert_array_equal(band, want)
    assert not any(tmp_path.iterdir())  # the stack's folder is gone


def test_stack_reserves_its_file_and_reports_a_full_disk(tmp_path, monkeypatch):
    import errno
    import os

    from encode.errors import EncodeError

    with PixelStack(tmp_path, count=2, height=3, width=4, band_rows=2) as stack:
        assert os.stat(stack.path).st_blocks * 512 >= 2 * 3 * 4 * 3  # reserved, not sparse

    def full(fd, offset, length):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "posix_fallocate", full)
    with pytest.raises(EncodeError, match="no room for the 0 MB pixel stack"):
        PixelStack(tmp_path, count=2, height=3, width=4, band_rows=2)
    assert not any(tmp_path.iterdir())  # nothing left behind

    def unsupported(fd, offset, length):
        raise OSError(errno.EOPNOTSUPP, "Operation not supported")

    monkeypatch.setattr(os, "posix_fallocate", unsupported)
    with PixelStack(tmp_path, count=2, height=3, width=4, band_rows=2) as stack:  # sparse fallback
        stack.write_image(1, np.full((3, 4, 3), 7, np.uint8))
        assert stack.read_band(1)[1].tolist() == [[7] * 4] * 3
