"""Transports on pyserial's own test links: loop:// and socket:// (a firmware behind TCP)."""

import socket
import threading

import pytest
import serial

from dome.driver import Dome
from dome.errors import DomeDisconnectedError, DomePortError
from dome.firmware import Firmware
from dome.transport import SerialTransport, open_transport


def test_loop_lines_and_partial_lines():
    t = SerialTransport("loop://", timeout=0.01)
    t.write(b"1 OK\n2 O")
    assert t.read_line(b"\n", timeout=0.5) == b"1 OK\n"
    assert t.read_line(b"\n", timeout=0.05) is None  # half a line waits
    t.write(b"K\n")
    assert t.read_line(b"\n", timeout=0.5) == b"2 OK\n"
    t.write(b"junk\n")
    t.reset_input()
    assert t.read_line(b"\n", timeout=0.05) is None
    t.close()


def test_an_open_serial_object_is_accepted_and_owned():
    link = serial.serial_for_url("loop://", timeout=0.01)
    t = open_transport(link)
    assert isinstance(t, SerialTransport) and t.is_open and open_transport(t) is t
    t.write(b"x\n")
    assert t.read_line(b"\n", timeout=0.5) == b"x\n"
    t.close()
    assert not link.is_open
    with pytest.raises(DomeDisconnectedError, match="write to"):
        t.write(b"y\n")


def test_bad_ports():
    with pytest.raises(TypeError, match="port must be"):
        SerialTransport(42)
    with pytest.raises(DomePortError, match="nosuchscheme"):
        SerialTransport("nosuchscheme://x")
    with pytest.raises(ValueError, match="timeout"):
        SerialTransport("loop://", timeout=0)


@pytest.fixture
def firmware_over_tcp():
    """A Firmware served on a TCP socket on 127.0.0.1 (one connection)."""
    server = socket.create_server(("127.0.0.1", 0))
    fw = Firmware(n_leds=6, boot_s=0.0)
    fw.boot(now=0.0)
    stop = threading.Event()

    def serve():
        server.settimeout(5)
        try:
            conn, _ = server.accept()
        except OSError:
            return
        conn.settimeout(0.05)
        buffer = b""
        with conn:
            while not stop.is_set():
                try:
                    chunk = conn.recv(1024)
                except socket.timeout:
                    continue
                if not chunk:
                    return
                buffer += chunk
                while b"\n" in buffer:
                    line, _, buffer = buffer.partition(b"\n")
                    result = fw.handle(line + b"\n", now=1.0)
                    if result:
                        conn.sendall(result[0])

    thread = threading.Thread(target=serve, name="rtiflow-test-tcp")
    thread.start()
    yield f"socket://127.0.0.1:{server.getsockname()[1]}", fw
    stop.set()
    server.close()
    thread.join(timeout=5)


def test_driver_over_a_socket_url(firmware_over_tcp):
    url, fw = firmware_over_tcp
    with Dome.open(url, timeout=0.5) as dome:
        assert dome.info.n_leds == 6
        dome.led_on(4, level=9)
        assert fw.lit == {4: 9}
    assert fw.lit == {}  # leaving the context sent ALLOFF
