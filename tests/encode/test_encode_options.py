"""EncodeOptions: the one validated set of encoding options, its defaults and its errors."""

from __future__ import annotations

import dataclasses
import pickle

import pytest

from encode.errors import EncodeError, OptionError
from encode.options import (
    DEFAULT_PLANES,
    DEFAULT_SAMPLE_BUDGET,
    METHODS,
    YCC_BASE,
    EncodeOptions,
    format_sample_budget,
    parse_sample_budget,
)


def test_defaults():
    options = EncodeOptions()
    assert options == EncodeOptions(method="bilinear", planes=12, quality=None, resolution=12, workers=2)
    assert (options.method, options.planes, options.ycc_planes, options.quality) == ("bilinear", 12, None, None)
    assert (options.target_kb, options.target_psnr) == (None, None)
    assert (options.sigma, options.regularisation, options.resolution, options.holdout) == (None, None, 12, None)
    assert (options.space, options.colorprofile, options.sample_budget) == ("auto", "sRGB", DEFAULT_SAMPLE_BUDGET)
    assert (options.workers, options.ycc_base, options.warnings) == (2, YCC_BASE, ())
    # the class attributes are the defaults the command line and the pipeline settings read
    for f in dataclasses.fields(EncodeOptions):
        if f.init:
            assert getattr(EncodeOptions, f.name) == f.default


@pytest.mark.parametrize("method", METHODS)
def test_planes_default_per_method(method):
    assert EncodeOptions(method=method).planes == DEFAULT_PLANES[method]


def test_ycc_planes_come_from_planes_and_give_planes():
    assert EncodeOptions(method="ycc").ycc_planes == (6, 6)
    assert EncodeOptions(method="ycc", planes=27).ycc_planes == (9, 9)
    layout = EncodeOptions(method="ycc", ycc_planes=[10, 4])
    assert (layout.planes, layout.ycc_planes) == (18, (10, 4))
    assert layout.warnings == (
        "ycc layout 10,4 has more luma than chroma planes: OpenLIME mis-renders it (use NY = NC, e.g. 6,6)",
    )
    assert EncodeOptions(method="ycc", ycc_planes=(6, 6)).warnings == ()


def test_values_are_normalised():
    options = EncodeOptions(method="bilinear", planes=12.0, quality=80.0, sigma=1, regularisation=2,
                            resolution=5.0, holdout=6.0, sample_budget="200000px", workers=3.0)
    assert options.planes == 12 and type(options.planes) is int
    assert type(options.quality) is int and type(options.resolution) is int and type(options.workers) is int
    assert options.holdout == 6 and type(options.holdout) is int
    assert options.sigma == 1.0 and type(options.sigma) is float
    assert type(options.regularisation) is float
    assert options.sample_budget == ("px", 200000)
    assert EncodeOptions(sample_budget="48").sample_budget == ("MB", 48.0)


def test_made_again_from_its_fields_it_is_the_same():
    for options in (EncodeOptions(), EncodeOptions(method="ycc", ycc_planes=(10, 4), holdout=6),
                    EncodeOptions(method="hsh", planes=12, regularisation=0.0, sample_budget="300px")):
        again = EncodeOptions(**{name: getattr(options, name) for name in EncodeOptions.names()})
        assert again == options and again.warnings == options.warnings and hash(again) == hash(options)
        assert dataclasses.replace(options) == options


def test_frozen():
    options = EncodeOptions()
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.quality = 80
    assert dataclasses.replace(options, quality=80).quality == 80 and options.quality is None
    assert "warnings" not in EncodeOptions.names()


@pytest.mark.parametrize(
    ("options", "option", "message"),
    [
        ({"method": "rbf", "planes": 7}, "planes", "planes: rbf takes a multiple of 3 from 6 to 36, got 7"),
        ({"method": "bilinear", "planes": 39}, "planes", "planes: bilinear takes a multiple of 3"),
        ({"method": "ptm", "planes": 27}, "planes", "planes: ptm takes 9 or 18, got 27"),
        ({"method": "hsh", "planes": 12.5}, "planes", "planes: expected an integer, got 12.5"),
        ({"method": "rbf", "planes": True}, "planes", "planes: expected an integer"),
        ({"method": "ycc", "ycc_planes": (2, 4)}, "ycc_planes", "ycc_planes: need 1 <= NC <= NY"),
        ({"method": "ycc", "ycc_planes": (5, 4)}, "ycc_planes", "ycc_planes: NY + 2·NC must be a multiple of 3 from 6 to 36, got 13"),
        ({"method": "ycc", "ycc_planes": (6, 6), "planes": 9}, "ycc_planes", "ycc_planes: 6,6 makes 18 planes, but planes is 9"),
        ({"method": "ycc", "ycc_planes": "6"}, "ycc_planes", "ycc_planes: expected NY,NC"),
        ({"method": "rbf", "ycc_planes": (6, 6)}, "ycc_planes", "ycc_planes: only for method ycc, not rbf"),
        ({"method": "rbf", "quality": 0}, "quality", "quality must be an integer from 1 to 100, got 0"),
        ({"method": "rbf", "quality": "high"}, "quality", "quality must be an integer"),
        ({"method": "rbf", "sigma": -1.0}, "sigma", "sigma must be a positive number, got -1.0"),
        ({"method": "rbf", "sigma": "wide"}, "sigma", "sigma must be a positive number"),
        ({"method": "bilinear", "regularisation": 0.0}, "regularisation", "regularisation must be a positive number"),
        ({"method": "hsh", "regularisation": -1.0}, "regularisation", "regularisation must be a number >= 0"),
        ({"method": "bilinear", "resolution": 2}, "resolution", "resolution must be an integer from 3 to 20"),
        ({"method": "rbf", "holdout": 1}, "holdout", "holdout must be an integer >= 2, got 1"),
        ({"method": "rbf", "space": "xyz"}, "space", "space must be auto, srgb or linear"),
        ({"method": "rbf", "colorprofile": "P3"}, "colorprofile", "colorprofile must be sRGB or RGB"),
        ({"method": "rbf", "sample_budget": "lots"}, "sample_budget", "sample_budget must be a positive number"),
        ({"method": "rbf", "workers": 0}, "workers", "workers must be a positive integer, got 0"),
        ({"method": "ycc", "ycc_base": "cubic"}, "ycc_base", "ycc_base must be bilinear or rbf"),
        ({"method": "pca"}, "method", "method must be one of ptm, lptm, hsh, rbf, bilinear, ycc, got 'pca'"),
    ],
)
def test_bad_options_name_the_option(options, option, message):
    with pytest.raises(OptionError) as caught:
        EncodeOptions(**options)
    assert caught.value.option == option
    assert str(caught.value).startswith(message)
    assert str(caught.value).startswith(option)


def test_option_error_is_an_encode_error_and_a_value_error():
    with pytest.raises(ValueError, match="planes: rbf takes"):  # what callers of check_options caught
        EncodeOptions(method="rbf", planes=7)
    exc = OptionError("quality", "quality must be an integer from 1 to 100, got 0")
    assert isinstance(exc, EncodeError) and isinstance(exc, ValueError)
    assert exc.renamed("--quality") == "--quality must be an integer from 1 to 100, got 0"
    back = pickle.loads(pickle.dumps(exc))
    assert (type(back), back.option, str(back)) == (OptionError, "quality", str(exc))
    with pytest.raises(ValueError, match="starts with its option"):
        OptionError("planes", "quality must be ...")


def test_sample_budget_text_round_trips():
    for budget in (DEFAULT_SAMPLE_BUDGET, ("px", 200000), ("MB", 1.5)):
        assert parse_sample_budget(format_sample_budget(budget)) == budget
    assert format_sample_budget(DEFAULT_SAMPLE_BUDGET) == "32MB"
