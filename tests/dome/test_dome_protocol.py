"""The rtidome codec on its own: frames from docs/dome-protocol.md, round trips, bad lines."""

import pytest

from dome.errors import DomeProtocolError
from dome.protocol import (Banner, Codec, DomeInfo, Reply, Request, RtiDomeCodec, VERBS,
                           get_codec, register_codec)

codec = RtiDomeCodec()


@pytest.mark.parametrize("request_, wire", [
    (Request(1, "HELLO"), bytes.fromhex("31 20 48 45 4c 4c 4f 0a")),           # "1 HELLO\n"
    (Request(4103, "ON", (17, 255)), b"4103 ON 17 255\n"),
    (Request(65535, "SHUTTER", (100,)), b"65535 SHUTTER 100\n"),
    (Request(9, "ALLOFF"), b"9 ALLOFF\n"),
    (Request(10, "WATCHDOG", (3000,)), b"10 WATCHDOG 3000\n"),
])
def test_encode_matches_the_spec_and_round_trips(request_, wire):
    assert codec.encode(request_) == wire
    assert codec.decode_request(wire) == request_


@pytest.mark.parametrize("bad, message", [
    (Request(0, "PING"), "request id"),
    (Request(70000, "PING"), "request id"),
    (Request(1, "BLINK"), "verb"),
    (Request(1, "ON", ()), "arguments"),
    (Request(1, "OFF", (1, 2)), "arguments"),
    (Request(1, "ON", (1, "x")), "integers"),
])
def test_encode_refuses_bad_requests(bad, message):
    with pytest.raises(ValueError, match=message):
        codec.encode(bad)


@pytest.mark.parametrize("line, expected", [
    (b"4103 OK led=17 level=255\n", Reply(4103, True, {"led": "17", "level": "255"})),
    (b"4103 OK led=17 level=255\r\n", Reply(4103, True, {"led": "17", "level": "255"})),
    (b"9 OK", Reply(9, True, {})),
    (b"4107 ERR 20 led 99 out of range 1..48\n", Reply(4107, False, code=20, text="led 99 out of range 1..48")),
    (b"0 ERR 12 request id missing\n", Reply(0, False, code=12, text="request id missing")),
])
def test_decode_replies(line, expected):
    assert codec.decode(line) == expected
    assert codec.decode(codec.encode_reply(expected)) == expected


def test_banner_round_trip_and_info():
    info = DomeInfo("RTIDOME-SIM", "1.0.0", 48, 1, frozenset({"shutter", "level"}))
    line = codec.encode_banner(info)
    assert line == b"READY model=RTIDOME-SIM fw=1.0.0 leds=48 proto=1 caps=level,shutter\n"
    banner = codec.decode(line)
    assert isinstance(banner, Banner)
    assert codec.parse_info(banner.fields) == info


@pytest.mark.parametrize("garbage", [
    b"\xff\xfe\x00garbage\n", b"\n", b"OK 12\n", b"12 MAYBE\n", b"12 ERR x\n", b"12 OK led:3\n",
    b"99999999 OK\n", b"12 OK led=3 \x07\n",
])
def test_decode_rejects_line_noise(garbage):
    with pytest.raises(DomeProtocolError):
        codec.decode(garbage)


@pytest.mark.parametrize("line, code, rid", [
    (b"HELLO\n", 12, 0),
    (b"\xff\xff\n", 12, 0),
    (b"5 BLINK 3\n", 10, 5),
    (b"5 ON\n", 11, 5),
    (b"5 ON 3 x\n", 11, 5),
    (b"5 ON 1 2 3\n", 11, 5),
])
def test_firmware_side_decode_errors_carry_code_and_rid(line, code, rid):
    with pytest.raises(DomeProtocolError) as info:
        codec.decode_request(line)
    assert (info.value.code, info.value.rid) == (code, rid)


def test_status_parsing():
    status = codec.parse_status(codec.decode(b"3 OK on=- shots=0 watchdog_ms=5000 trips=2 uptime_ms=17"))
    assert (status.lit, status.shots, status.watchdog_ms, status.trips, status.uptime_ms) == ({}, 0, 5000, 2, 17)
    with pytest.raises(DomeProtocolError, match="shots"):
        codec.parse_status(codec.decode(b"3 OK on=- watchdog_ms=5000 trips=2"))
    with pytest.raises(DomeProtocolError, match="led"):
        codec.parse_status(codec.decode(b"3 OK on=3-4 shots=0 watchdog_ms=5000 trips=0"))


def test_handshake_fields_checked():
    with pytest.raises(DomeProtocolError, match="leds"):
        codec.parse_info({"model": "X", "fw": "1"})
    with pytest.raises(DomeProtocolError, match="at least 1"):
        codec.parse_info({"model": "X", "fw": "1", "leds": "0"})


def test_every_verb_is_documented():
    doc = (__import__("pathlib").Path(__file__).resolve().parents[2] / "docs" / "dome-protocol.md").read_text()
    for verb in VERBS:
        assert f"`{verb}" in doc, f"{verb} missing from docs/dome-protocol.md"


def test_codec_registry():
    class Other(RtiDomeCodec):
        name = "other-test-dialect"

    assert register_codec(Other) is Other
    assert isinstance(get_codec("other-test-dialect"), Other)
    assert isinstance(get_codec(None), RtiDomeCodec)
    with pytest.raises(ValueError, match="codec must be one of"):
        get_codec("nope")
    with pytest.raises(ValueError):
        register_codec(Codec)  # abstract, no name
