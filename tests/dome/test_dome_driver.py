"""The driver against scripted byte exchanges: exact bytes out, replies in, nothing left over."""

import inspect

import pytest

from dome.driver import Dome
from dome.errors import (DomeCommandError, DomeDisconnectedError, DomeHandshakeError,
                         DomePortError, DomeProtocolError, DomeResetError, DomeTimeoutError)
from dome.protocol import Banner, Codec, DomeInfo, DomeStatus, Reply
from dome.testing import ScriptedTransport, expected_exchange

HELLO = (b"1 HELLO\n", b"1 OK model=RTIDOME-SIM fw=1.0.0 leds=8 proto=1 caps=level,shutter\n")


def test_every_command_in_domain_terms():
    script = [
        HELLO,
        (b"2 ON 3 200\n", b"2 OK led=3 level=200\n"),
        (b"3 OFF 3\n", b"3 OK led=3\n"),
        (b"4 ALLOFF\n", b"4 OK\n"),
        (b"5 SHUTTER 120\n", b"5 OK shots=7\n"),
        (b"6 STATUS\n", b"6 OK on=2:10,8:255 shots=7 watchdog_ms=3000 trips=1 uptime_ms=99\n"),
        (b"7 PING\n", b"7 OK\n"),
        (b"8 WATCHDOG 3000\n", b"8 OK watchdog_ms=3000\n"),
    ]
    with expected_exchange(script) as dome:
        info = dome.hello()
        dome.led_on(3, level=200)
        dome.led_off(3)
        dome.all_off()
        shots = dome.shutter(pulse_ms=120)
        status = dome.status()
        dome.ping()
        dome.set_watchdog(3000)
    assert info == DomeInfo("RTIDOME-SIM", "1.0.0", 8, 1, frozenset({"level", "shutter"}))
    assert dome.n_leds == 8 and shots == 7 and dome.watchdog_ms == 3000
    assert status == DomeStatus({2: 10, 8: 255}, 7, 3000, 1, 99)


@pytest.mark.parametrize("call, error, message", [
    (lambda d: d.led_on(0), ValueError, "led must be in 1..8, got 0"),
    (lambda d: d.led_on(9), ValueError, "led must be in 1..8, got 9"),
    (lambda d: d.led_on(True), TypeError, "led must be an integer"),
    (lambda d: d.led_on(2, level=0), ValueError, "level must be in 1..255, got 0"),
    (lambda d: d.led_on(2, level=256), ValueError, "level must be in 1..255"),
    (lambda d: d.led_on(2, level=1.5), TypeError, "level must be an integer"),
    (lambda d: d.led_off(12), ValueError, "led must be in 1..8"),
    (lambda d: d.shutter(pulse_ms=0), ValueError, "pulse_ms must be in 1..10000"),
    (lambda d: d.set_watchdog(50), ValueError, "period_ms must be in 100..600000"),
])
def test_bad_arguments_raise_before_any_byte(call, error, message):
    with expected_exchange([], n_leds=8) as dome:  # any write would fail the script
        with pytest.raises(error, match=message):
            call(dome)


def test_led_commands_need_the_led_count():
    with expected_exchange([]) as dome:
        with pytest.raises(DomeHandshakeError, match="handshake"):
            dome.led_on(1)


def test_lost_reply_resends_the_same_request_id():
    script = [(b"1 SHUTTER 50\n", None), (b"1 SHUTTER 50\n", None), (b"1 SHUTTER 50\n", b"1 OK shots=1\n")]
    events = []
    with expected_exchange(script, n_leds=8, on_exchange=lambda e, l: events.append(e)) as dome:
        assert dome.shutter(pulse_ms=50) == 1
    assert events == ["sent", "sent", "sent", "reply"]


def test_noise_and_stale_replies_are_skipped():
    script = [(b"1 PING\n", b"\xff\x13garbage\n0 OK\n" + b"x" * 300 + b"\n1 OK\n")]
    events = []
    with expected_exchange(script, on_exchange=lambda e, l: events.append(e)) as dome:
        dome.ping()
    assert events == ["sent", "garbage", "stale", "garbage", "reply"]


def test_unterminated_junk_cannot_grow_the_buffer():
    transport = ScriptedTransport([(None, b"y" * 1000)])
    lines = [transport.read_line(b"\n", timeout=0.01, max_len=128) for _ in range(8)]
    assert [len(x) for x in lines[:7]] == [128] * 7
    assert lines[7] is None  # 104 bytes wait for their terminator, below the cap


def test_mangled_request_is_resent_at_once():
    script = [(b"1 PING\n", b"0 ERR 12 request id missing\n"), (b"1 PING\n", b"1 OK\n")]
    with expected_exchange(script) as dome:
        dome.ping()


def test_error_reply_is_final():
    script = [(b"1 ON 5 255\n", b"1 ERR 50 LED driver over temperature\n")]
    with expected_exchange(script, n_leds=8) as dome:
        with pytest.raises(DomeCommandError) as info:
            dome.led_on(5)
    assert info.value.code == 50
    assert str(info.value) == "dome refused ON 5 255: ERR 50 LED driver over temperature"


def test_timeout_after_the_retries():
    script = [(b"1 PING\n", None)] * 3
    with expected_exchange(script, retries=2) as dome:
        with pytest.raises(DomeTimeoutError, match="no reply to PING .* after 3 tries"):
            dome.ping()


def test_banner_while_waiting_means_reset():
    script = [(b"1 ON 2 255\n", b"READY model=X fw=1 leds=8 proto=1\n")]
    with expected_exchange(script, n_leds=8) as dome:
        with pytest.raises(DomeResetError, match="rebooted while ON 2 255"):
            dome.led_on(2)
    assert dome.resets == 1


def test_handshake_waits_through_boot():
    script = [(b"1 HELLO\n", None), (b"1 HELLO\n", b"READY model=X fw=1 leds=4 proto=1\n"),
              (b"2 HELLO\n", b"2 OK model=X fw=1 leds=4 proto=1\n")]
    with expected_exchange(script, retries=1) as dome:
        assert dome.handshake(ready_timeout=2.0).n_leds == 4


@pytest.mark.parametrize("reply, message", [
    (b"1 ERR 10 unknown command 'HELLO'\n", "refused the handshake"),
    (b"1 OK model=X fw=9 leds=4 proto=2\n", "protocol 2"),
])
def test_handshake_refused(reply, message):
    with expected_exchange([(b"1 HELLO\n", reply)]) as dome:
        with pytest.raises(DomeHandshakeError, match=message):
            dome.handshake(ready_timeout=0.1)


def test_leaving_the_context_switches_everything_off_even_on_error():
    transport = ScriptedTransport([(b"1 ON 2 255\n", b"1 OK led=2 level=255\n"),
                                   (b"2 ALLOFF\n", b"2 OK\n")])
    with pytest.raises(RuntimeError):
        with Dome(transport, n_leds=4, first_rid=1, timeout=0.05) as dome:
            dome.led_on(2)
            raise RuntimeError("operator pressed stop")
    transport.check_done()
    dome.close()  # a second close sends nothing
    with pytest.raises(DomeDisconnectedError, match="closed"):
        dome.ping()


def test_close_survives_a_dead_link(caplog):
    transport = ScriptedTransport([(b"1 ALLOFF\n", None)] * 2)
    dome = Dome(transport, first_rid=1, timeout=0.01, retries=1)
    dome.close()
    assert "could not switch the LEDs off" in caplog.text


def test_reconnect_without_a_way_to_reopen():
    with expected_exchange([]) as dome:
        with pytest.raises(DomeDisconnectedError, match="cannot be reopened"):
            dome.reconnect(timeout=0.1)


def test_open_refuses_a_missing_port_and_a_silent_one(tmp_path):
    with pytest.raises(DomePortError, match="cannot open dome port"):
        Dome.open(str(tmp_path / "ttyNOPE"))
    with pytest.raises(DomeHandshakeError, match="no dome answers the handshake on loop://"):
        Dome.open("loop://", timeout=0.05, retries=0, ready_timeout=0.3)  # echoes its own lines


def test_property_docstrings_use_the_house_verbs():
    for name, member in inspect.getmembers(Dome, lambda m: isinstance(m, property)):
        first = (member.__doc__ or "").split()[0]
        assert first in ("Get", "Set", "Control", "Measure"), f"Dome.{name}: {member.__doc__!r}"


class AngleBracketCodec(Codec):
    """A dialect without request ids: ``<3,17>`` frames, replies ``<text>`` (Nab's sketch style)."""

    name = "angle-test"
    terminator = b">\n"
    uses_request_ids = False
    codes = {"HELLO": "9", "ON": "3", "ALLOFF": "0", "SHUTTER": "6"}

    def encode(self, request):
        return ("<" + ",".join([self.codes[request.verb], *map(str, request.args[:1])]) + ">").encode()

    def decode(self, line):
        text = line.decode("ascii", "replace").strip()
        if not (text.startswith("<") and text.endswith(">")):
            raise DomeProtocolError(f"not a frame: {text!r}")
        body = text[1:-1]
        if body.startswith("RTI"):
            return Reply(0, True, {"model": "RTI", "fw": body.split()[-1], "leds": "64"})
        return Reply(0, not body.startswith("INCORRECT"), {}, code=None if "INCORRECT" not in body else 10, text=body)

    def parse_info(self, fields):
        return DomeInfo(fields["model"], fields["fw"], int(fields["leds"]))

    def parse_status(self, reply):
        raise NotImplementedError


def test_a_lab_dialect_plugs_in():
    script = [(b"<9>", b"<RTI v1.0>\n"), (b"<3,17>", b"<Single LED turned on, number: 17>\n"),
              (b"<6,50>", b"<Shutter>\n")]
    with expected_exchange(script, codec=AngleBracketCodec()) as dome:
        assert dome.hello().n_leds == 64
        dome.led_on(17)
        dome.shutter(pulse_ms=50)
    assert isinstance(AngleBracketCodec().decode(b"<x>"), Reply)
    assert not isinstance(AngleBracketCodec().decode(b"<x>"), Banner)
