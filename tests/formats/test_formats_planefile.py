"""The disk-backed plane array: what the bundle writers and the rate control read of it."""

from __future__ import annotations

import numpy as np
import pytest

from formats.planefile import PlaneFile


def test_slices_read_what_was_written(tmp_path):
    data = np.random.default_rng(0).integers(0, 256, (37, 11, 6), dtype=np.uint8)
    with PlaneFile(tmp_path, height=37, width=11, channels=6) as planes:
        for r0 in (20, 0, 7):  # any order, any band height
            planes.write_rows(r0, data[r0 : {0: 7, 7: 20, 20: 37}[r0]])
        np.testing.assert_array_equal(np.asarray(planes), data)
        np.testing.assert_array_equal(planes[3:9, 2:5, 1:4], data[3:9, 2:5, 1:4])
        np.testing.assert_array_equal(planes[..., 4:], data[..., 4:])
        part = planes[0:16, 0:4]
        assert part.base is None  # a tile does not keep the rows it was cut from alive
        with PlaneFile.attach(planes.path, planes.shape) as other:  # as a task in another process does
            other.write_rows(36, np.zeros((1, 11, 6), np.uint8))
        assert planes.path.exists() and not np.asarray(planes)[36].any()
        with pytest.raises(ValueError, match="inside the 37 rows"):
            planes.write_rows(30, data[:10])
        with pytest.raises(TypeError, match="slices only"):
            planes[3]
    assert not planes.path.exists()
