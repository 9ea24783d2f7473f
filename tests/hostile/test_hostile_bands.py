"""The corrupt-image corpus again, with every image decoded band by band (large captures).

Images above ``formats.bands.WHOLE_DECODE_BYTES`` are read by :func:`formats.bands.read_bands`
(libvips, sequential), not by the whole-image reader; the threshold is set to 0 here so the
small corpus takes that path. A refusal must read exactly as it does for a whole image: exit 2,
one line naming the file and the problem, nothing written. A good stack decodes to the very same
bundle.
"""

from __future__ import annotations

import numpy as np
import pytest

import formats.bands
from encode.bundle import read_bundle
from hostile_checks import assert_refused, leftovers, tree
from test_hostile_files import BAD_IMAGES


@pytest.fixture
def banded(monkeypatch):
    monkeypatch.setattr(formats.bands, "WHOLE_DECODE_BYTES", 0)


@pytest.mark.parametrize("make, word", BAD_IMAGES.values(), ids=BAD_IMAGES.keys())
def test_encode_refuses_a_bad_image_read_in_bands(cli, images, tmp_path, banded, make, word):
    name = make(images)
    before = tree(tmp_path)
    result = cli("encode", images, "-o", tmp_path / "out", "--method", "ptm")
    assert_refused(result, images / name, word, command="encode")
    assert tree(tmp_path) == before and leftovers(tmp_path) == []


def test_a_stack_read_in_bands_gives_the_bundle_of_whole_images(cli, images, bundle, tmp_path, banded):
    assert cli("encode", images, "-o", tmp_path / "out", "--method", "ptm", "--quality", "90").code == 0
    np.testing.assert_array_equal(read_bundle(tmp_path / "out").planes, read_bundle(bundle).planes)
