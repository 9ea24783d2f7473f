""".lp light files: round trips, what real files contain, malformed files named line by line."""

import numpy as np
import pytest

from formats.errors import FormatError
from formats.lp import LpFormatError, format_lp, parse_lp, read_lp, write_lp

DIRECTIONS = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [-0.3, 0.4, np.sqrt(0.75)]])


def test_lp_round_trip_keeps_names_with_spaces(tmp_path):
    names = ["led 001.png", "sub/led-002.png", "led-003.png"]
    write_lp(tmp_path / "a.lp", names, DIRECTIONS * 3)
    back = read_lp(tmp_path / "a.lp")
    assert list(back.names) == names
    assert back.directions == pytest.approx(DIRECTIONS)
    assert not list(tmp_path.glob(".a.lp.*"))  # no temporary left behind


@pytest.mark.parametrize(
    "text,message",
    [
        ("", "empty"),
        ("two\na 0 0 1\n", "number of lights"),
        ("0\n", "positive"),
        ("2\na 0 0 1\n", "announces 2"),
        ("1\na 0 0\n", "filename x y z"),
        ("1\na 0 0 0\n", "no direction"),
        ("2\na 0 0 1\na 0 1 1\n", "listed twice"),
    ],
)
def test_lp_malformed_files_name_the_problem(text, message):
    with pytest.raises(LpFormatError, match=message) as info:
        parse_lp(text, source="bad.lp")
    assert str(info.value).startswith("bad.lp")
    assert isinstance(info.value, FormatError) and isinstance(info.value, ValueError)


def test_lp_unreadable_file(tmp_path):
    with pytest.raises(LpFormatError, match="cannot read"):
        read_lp(tmp_path / "missing.lp")
    with pytest.raises(ValueError, match="same length"):
        format_lp(["a"], DIRECTIONS)



def test_lp_tolerates_crlf_blank_lines_decimal_commas_and_latin1(tmp_path):
    path = tmp_path / "real.lp"
    path.write_bytes("2\r\n\r\nl\xe9d 1.jpg 0,6 0 0,8\r\nled 2.jpg 0 0 3\r\n".encode("latin-1"))
    back = read_lp(path)
    assert back.names == ("l\xe9d 1.jpg", "led 2.jpg")
    assert back.directions.tolist() == [[0.6, 0.0, 0.8], [0.0, 0.0, 1.0]]
