"""The rtidome line protocol as a pure codec: bytes in, messages out, no I/O.

The protocol is specified in ``docs/dome-protocol.md``. In short: every host line is
``<rid> <VERB> [<int> ...]\\n``; the dome answers each with exactly one line
``<rid> OK [key=value ...]`` or ``<rid> ERR <code> <text>``; after a reset it sends one banner
``READY key=value ...``.

A dome that speaks another dialect gets its own :class:`Codec` subclass, registered with
:func:`register_codec`; the driver only ever talks in :class:`Request` and :class:`Reply`.

Examples
--------
>>> codec = RtiDomeCodec()
>>> codec.encode(Request(7, "ON", (17, 255)))
b'7 ON 17 255\\n'
>>> codec.decode(b"7 OK led=17 level=255\\n")
Reply(rid=7, ok=True, fields={'led': '17', 'level': '255'}, code=None, text='')
>>> codec.decode(b"8 ERR 20 led 49 out of range 1..48").text
'led 49 out of range 1..48'
>>> codec.decode(b"READY model=RTIDOME fw=1.0.0 leds=48 proto=1").fields["leds"]
'48'
"""

from __future__ import annotations

import abc
import dataclasses
import importlib
import re
from typing import ClassVar

from dome.errors import DomeProtocolError

__all__ = [
    "Banner",
    "Codec",
    "DomeInfo",
    "DomeStatus",
    "Reply",
    "Request",
    "RtiDomeCodec",
    "VERBS",
    "ERROR_CODES",
    "get_codec",
    "register_codec",
]

#: Verbs of the rtidome protocol and how many integer arguments each takes (min, max).
VERBS: dict[str, tuple[int, int]] = {
    "HELLO": (0, 0),
    "ON": (1, 2),
    "OFF": (1, 1),
    "ALLOFF": (0, 0),
    "SHUTTER": (1, 1),
    "STATUS": (0, 0),
    "PING": (0, 0),
    "WATCHDOG": (1, 1),
    "RESET": (0, 0),
}

#: Error codes of ``ERR`` replies.
ERROR_CODES: dict[int, str] = {
    10: "unknown command",
    11: "bad arguments",
    12: "malformed request",
    13: "line too long",
    20: "led out of range",
    21: "level out of range",
    22: "pulse length out of range",
    23: "watchdog period out of range",
    50: "hardware fault",
}

_MAX_RID = 65535
_TOKEN = re.compile(r"[!-~]+")  # printable ASCII without space
_FIELD = re.compile(r"([a-z_][a-z0-9_]*)=([!-~]*)")


@dataclasses.dataclass(frozen=True)
class Request:
    """One host command: request id, verb, integer arguments."""

    rid: int
    verb: str
    args: tuple[int, ...] = ()

    def __str__(self) -> str:
        return " ".join([self.verb, *map(str, self.args)])


@dataclasses.dataclass(frozen=True)
class Reply:
    """One dome reply. ``ok`` replies carry ``fields``; ``ERR`` replies a ``code`` and ``text``."""

    rid: int
    ok: bool
    fields: dict[str, str] = dataclasses.field(default_factory=dict)
    code: int | None = None
    text: str = ""


@dataclasses.dataclass(frozen=True)
class Banner:
    """The unsolicited line a dome sends once it is ready after power-up or reset."""

    fields: dict[str, str]


@dataclasses.dataclass(frozen=True)
class DomeInfo:
    """What the handshake tells about a dome."""

    model: str
    firmware: str
    n_leds: int
    protocol: int = 1
    capabilities: frozenset[str] = frozenset()


@dataclasses.dataclass(frozen=True)
class DomeStatus:
    """A dome's state: lit LEDs ``{index: level}``, shutter count, watchdog period and trips."""

    lit: dict[int, int]
    shots: int
    watchdog_ms: int
    trips: int
    uptime_ms: int = 0


class Codec(abc.ABC):
    """A dome dialect: turns :class:`Request` into bytes and received lines into messages.

    Subclasses set :attr:`name` and :attr:`terminator` and implement :meth:`encode`,
    :meth:`decode`, :meth:`parse_info` and :meth:`parse_status`. A dialect without request ids
    returns replies with ``rid == 0`` and sets ``uses_request_ids = False``: the driver then
    takes any reply as the answer to its one pending command.
    """

    name: ClassVar[str] = ""
    terminator: ClassVar[bytes] = b"\n"
    uses_request_ids: ClassVar[bool] = True
    max_line: ClassVar[int] = 256
    #: The verbs the dialect can send; the driver skips PING and WATCHDOG when they are missing.
    verbs: ClassVar[frozenset[str]] = frozenset(VERBS)
    #: Line speed the dialect's firmware expects.
    baudrate: ClassVar[int] = 115200
    #: True when an LED goes off by itself after a while (the sequencer switches it on per shot).
    self_timed_leds: ClassVar[bool] = False

    @property
    def terminators(self) -> tuple[bytes, ...]:
        """Get the byte strings that end a received message (default: :attr:`terminator`)."""
        return (self.terminator,)

    def expects_reply(self, request: Request) -> bool:
        """Return False for a command the dome never answers (the driver then only writes it)."""
        return True

    def resend_safe(self, request: Request) -> bool:
        """Return whether resending ``request`` after a lost reply is harmless.

        A dialect with request ids answers a repeated id from its cache without executing it
        again. Without ids every line is executed: switching an LED on or off twice is harmless,
        but a second SHUTTER fires the camera again (and a second RUN queues a whole run), so
        the driver sends those once and lets the caller find out from the camera's files.
        """
        return self.uses_request_ids or request.verb not in ("SHUTTER", "RUN")

    def answers(self, request: Request, message: Reply) -> bool:
        """Return whether ``message`` is the reply that completes ``request``."""
        return not self.uses_request_ids or message.rid == request.rid

    def reply_wait(self, request: Request) -> float:
        """Return the seconds the firmware itself takes before it answers ``request``."""
        return 0.0

    def busy_after(self, request: Request) -> float:
        """Return the seconds after the reply during which the firmware reads nothing."""
        return 0.0

    def setup_bytes(self) -> bytes:
        """Return bytes to write after every successful handshake (port directions...)."""
        return b""

    @abc.abstractmethod
    def encode(self, request: Request) -> bytes:
        """Return the bytes (terminator included) that send ``request``."""

    @abc.abstractmethod
    def decode(self, line: bytes) -> Reply | Banner:
        """Parse one received line (terminator optional); raise DomeProtocolError if invalid."""

    @abc.abstractmethod
    def parse_info(self, fields: dict[str, str]) -> DomeInfo:
        """Return the :class:`DomeInfo` in a handshake reply's or banner's fields."""

    @abc.abstractmethod
    def parse_status(self, reply: Reply) -> DomeStatus:
        """Return the :class:`DomeStatus` in a STATUS reply."""


def _text(line: bytes) -> str:
    if line.endswith(b"\n"):
        line = line[:-1]
    if line.endswith(b"\r"):
        line = line[:-1]
    try:
        text = line.decode("ascii")
    except UnicodeDecodeError:
        raise DomeProtocolError(f"non-ASCII bytes in line {line[:40]!r}") from None
    if not text or not all(" " <= ch <= "~" for ch in text):
        raise DomeProtocolError(f"empty line or control bytes in {line[:40]!r}")
    return text


def _fields(tokens: list[str], line: str) -> dict[str, str]:
    fields = {}
    for token in tokens:
        match = _FIELD.fullmatch(token)
        if match is None:
            raise DomeProtocolError(f"field {token!r} is not key=value in {line!r}")
        fields[match.group(1)] = match.group(2)
    return fields


def _int(fields: dict[str, str], key: str, line: object) -> int:
    try:
        return int(fields[key])
    except (KeyError, ValueError):
        raise DomeProtocolError(f"field {key}=<int> missing or not an integer in {line}") from None


class RtiDomeCodec(Codec):
    """The rtidome dialect, version 1 (``docs/dome-protocol.md``), both sides of the line.

    The host side is :meth:`encode` / :meth:`decode`; the firmware side (used by the simulator
    and by firmware tests) is :meth:`decode_request` / :meth:`encode_reply` /
    :meth:`encode_banner`.

    Examples
    --------
    >>> codec = RtiDomeCodec()
    >>> codec.decode_request(b"12 SHUTTER 120\\n")
    Request(rid=12, verb='SHUTTER', args=(120,))
    >>> codec.encode_reply(Reply(12, True, {"shots": "3"}))
    b'12 OK shots=3\\n'
    >>> codec.parse_status(codec.decode(b"4 OK on=3:255,9:40 shots=2 watchdog_ms=5000 trips=0")).lit
    {3: 255, 9: 40}
    """

    name = "rtidome"
    terminator = b"\n"
    max_line = 128

    # -- host side -------------------------------------------------------------------------------
    def encode(self, request: Request) -> bytes:
        if not 1 <= request.rid <= _MAX_RID:
            raise ValueError(f"request id must be in 1..{_MAX_RID}, got {request.rid}")
        if request.verb not in VERBS:
            raise ValueError(f"verb must be one of {sorted(VERBS)}, got {request.verb!r}")
        low, high = VERBS[request.verb]
        if not low <= len(request.args) <= high:
            raise ValueError(f"{request.verb} takes {low}..{high} arguments, got {len(request.args)}")
        if any(not isinstance(a, int) or isinstance(a, bool) for a in request.args):
            raise ValueError(f"arguments of {request.verb} must be integers, got {request.args}")
        return " ".join([str(request.rid), str(request)]).encode("ascii") + self.terminator

    def decode(self, line: bytes) -> Reply | Banner:
        text = _text(line)
        tokens = text.split(" ")
        if tokens[0] == "READY":
            return Banner(_fields(tokens[1:], text))
        if len(tokens) < 2 or not tokens[0].isdigit() or int(tokens[0]) > _MAX_RID:
            raise DomeProtocolError(f"reply does not start with a request id and OK/ERR: {text!r}")
        rid = int(tokens[0])
        if tokens[1] == "OK":
            return Reply(rid, True, _fields(tokens[2:], text))
        if tokens[1] == "ERR" and len(tokens) >= 3 and tokens[2].isdigit():
            return Reply(rid, False, code=int(tokens[2]), text=" ".join(tokens[3:]))
        raise DomeProtocolError(f"reply is neither OK nor ERR <code>: {text!r}")

    def parse_info(self, fields: dict[str, str]) -> DomeInfo:
        for key in ("model", "fw", "leds"):
            if key not in fields:
                raise DomeProtocolError(f"handshake lacks {key}=: {fields}")
        n_leds = _int(fields, "leds", fields)
        if n_leds < 1:
            raise DomeProtocolError(f"handshake reports leds={n_leds}, need at least 1")
        caps = frozenset(c for c in fields.get("caps", "").split(",") if c)
        proto = _int(fields, "proto", fields) if "proto" in fields else 1
        return DomeInfo(fields["model"], fields["fw"], n_leds, proto, caps)

    def parse_status(self, reply: Reply) -> DomeStatus:
        f = reply.fields
        lit = {}
        for item in f.get("on", "-").split(","):
            if item in ("-", ""):
                continue
            led, _, level = item.partition(":")
            if not (led.isdigit() and level.isdigit()):
                raise DomeProtocolError(f"STATUS on= item {item!r} is not <led>:<level>")
            lit[int(led)] = int(level)
        return DomeStatus(lit, _int(f, "shots", f), _int(f, "watchdog_ms", f), _int(f, "trips", f),
                          int(f.get("uptime_ms", "0")) if f.get("uptime_ms", "0").isdigit() else 0)

    # -- firmware side ---------------------------------------------------------------------------
    def decode_request(self, line: bytes) -> Request:
        """Parse a host line; raise DomeProtocolError (with ``.code``) if it is not a request."""
        try:
            text = _text(line)
        except DomeProtocolError as exc:
            raise _coded(12, str(exc)) from None
        tokens = text.split(" ")
        if not tokens[0].isdigit() or not 1 <= int(tokens[0]) <= _MAX_RID:
            raise _coded(12, "request id missing")
        rid = int(tokens[0])
        if len(tokens) < 2 or tokens[1] not in VERBS:
            verb = tokens[1] if len(tokens) > 1 else ""
            raise _coded(10, f"unknown command {verb[:16]!r}", rid)
        low, high = VERBS[tokens[1]]
        args = tokens[2:]
        if not low <= len(args) <= high or not all(a.isdigit() and len(a) <= 9 for a in args):
            raise _coded(11, f"{tokens[1]} takes {low}..{high} integer arguments", rid)
        return Request(rid, tokens[1], tuple(int(a) for a in args))

    def encode_reply(self, reply: Reply) -> bytes:
        """Return the line that sends ``reply``."""
        if reply.ok:
            parts = [str(reply.rid), "OK", *(f"{k}={v}" for k, v in reply.fields.items())]
        else:
            parts = [str(reply.rid), "ERR", str(reply.code), reply.text]
        return " ".join(p for p in parts if p).encode("ascii") + self.terminator

    def encode_banner(self, info: DomeInfo) -> bytes:
        """Return the ready banner announcing ``info``."""
        caps = ",".join(sorted(info.capabilities))
        text = f"READY model={info.model} fw={info.firmware} leds={info.n_leds} proto={info.protocol}"
        return (text + (f" caps={caps}" if caps else "")).encode("ascii") + self.terminator


def _coded(code: int, text: str, rid: int = 0) -> DomeProtocolError:
    exc = DomeProtocolError(text)
    exc.code = code  # type: ignore[attr-defined]
    exc.rid = rid  # type: ignore[attr-defined]
    return exc


_CODECS: dict[str, type[Codec]] = {}


def register_codec(cls: type[Codec]) -> type[Codec]:
    """Register a :class:`Codec` subclass under its ``name`` (usable as a class decorator).

    Examples
    --------
    >>> get_codec("rtidome").name
    'rtidome'
    """
    if not (isinstance(cls, type) and issubclass(cls, Codec)) or not cls.name:
        raise ValueError("codec must be a Codec subclass with a non-empty name")
    _CODECS[cls.name] = cls
    return cls


def get_codec(codec: str | Codec | None = None) -> Codec:
    """Return a codec instance: ``None`` gives rtidome, a name is looked up, an instance passes."""
    if codec is None:
        return RtiDomeCodec()
    if isinstance(codec, Codec):
        return codec
    if codec not in _CODECS:
        try:  # the open controllers' dialects register themselves on first use
            importlib.import_module("dome.dialects").load(codec)
        except ValueError:
            pass
    if codec not in _CODECS:
        raise ValueError(f"codec must be one of {sorted(_CODECS)}, got {codec!r}")
    return _CODECS[codec]()


register_codec(RtiDomeCodec)
