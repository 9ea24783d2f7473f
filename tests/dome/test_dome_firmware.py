"""The firmware state machine with time passed in: no threads, no sleeping."""

import pytest

from dome.firmware import DEFAULT_WATCHDOG_MS, Firmware


def booted(**kw) -> Firmware:
    fw = Firmware(n_leds=kw.pop("n_leds", 8), boot_s=0.0, **kw)
    assert fw.boot(now=0.0).startswith(b"READY ")  # no boot time: the banner comes at once
    return fw


def test_lines_while_booting_are_lost_and_the_banner_follows():
    fw = Firmware(n_leds=8, boot_s=0.5)
    assert fw.boot(now=10.0) is None
    assert fw.handle(b"1 ON 1 255\n", now=10.2) is None
    assert fw.lit == {}
    assert fw.poll(now=10.6).startswith(b"READY model=RTIDOME-SIM")
    assert fw.handle(b"2 ON 1 255\n", now=10.7) == (b"2 OK led=1 level=255\n", 0.0)


@pytest.mark.parametrize("line, reply", [
    (b"3 ON 9 255\n", b"3 ERR 20 led 9 out of range 1..8\n"),
    (b"3 ON 0\n", b"3 ERR 20 led 0 out of range 1..8\n"),
    (b"3 ON 2 0\n", b"3 ERR 21 level 0 out of range 1..255\n"),
    (b"3 SHUTTER 0\n", b"3 ERR 22 pulse 0 ms out of range 1..10000\n"),
    (b"3 WATCHDOG 99\n", b"3 ERR 23 watchdog 99 ms out of range 100..600000\n"),
    (b"3 FLASH\n", b"3 ERR 10 unknown command 'FLASH'\n"),
    (b"ON 2\n", b"0 ERR 12 request id missing\n"),
    (b"4 ON " + b"1" * 200 + b"\n", b"0 ERR 13 line too long\n"),
])
def test_error_replies(line, reply):
    assert booted().handle(line, now=1.0)[0] == reply


def test_repeated_request_is_answered_from_memory_not_executed():
    shots = []
    fw = booted(on_shutter=lambda lit, ms: shots.append((lit, ms)))
    fw.handle(b"1 ON 2 50\n", now=1.0)
    assert fw.handle(b"2 SHUTTER 30\n", now=1.1) == (b"2 OK shots=1\n", 0.03)
    assert fw.handle(b"2 SHUTTER 30\n", now=1.2) == (b"2 OK shots=1\n", 0.0)
    assert fw.handle(b"3 SHUTTER 30\n", now=1.3) == (b"3 OK shots=2\n", 0.03)
    assert shots == [({2: 50}, 30), ({2: 50}, 30)]


def test_watchdog_switches_off_only_after_silence():
    fw = booted()
    fw.handle(b"1 WATCHDOG 1000\n", now=1.0)
    fw.handle(b"2 ON 5 255\n", now=1.0)
    fw.poll(now=1.9)
    assert fw.lit == {5: 255}
    fw.handle(b"3 PING\n", now=1.9)  # any line feeds it
    fw.poll(now=2.8)
    assert fw.lit == {5: 255} and fw.trips == 0
    fw.poll(now=3.0)
    assert fw.lit == {} and fw.trips == 1
    status = fw.handle(b"4 STATUS\n", now=3.1)[0]
    assert b"on=- " in status and b"trips=1" in status and b"watchdog_ms=1000" in status


def test_reset_restores_defaults_and_dead_leds_give_no_light():
    lit = []
    fw = booted(dead_leds=[3], on_shutter=lambda emitting, ms: lit.append(emitting))
    fw.handle(b"1 WATCHDOG 800\n", now=1.0)
    fw.handle(b"2 ON 3 255\n", now=1.0)
    fw.handle(b"3 ON 4 10\n", now=1.0)
    fw.handle(b"4 SHUTTER 5\n", now=1.0)
    assert lit == [{4: 10}] and fw.lit == {3: 255, 4: 10}
    assert fw.handle(b"5 RESET\n", now=1.1) == (b"5 OK\n", 0.0)
    assert fw.take_reset_request() and not fw.take_reset_request()
    fw.boot(now=1.2)
    assert fw.lit == {} and fw.shots == 0 and fw.watchdog_ms == DEFAULT_WATCHDOG_MS
    assert fw.handle(b"5 RESET\n", now=1.3)[0] == b"5 OK\n"  # memory was cleared by the boot


def test_bad_construction():
    with pytest.raises(ValueError, match="n_leds"):
        Firmware(n_leds=0)
