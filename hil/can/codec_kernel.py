"""The frame codec and the receive checks, table-driven and compiled with mypyc.

`MessageState` is each received message's state and its checks (`MessageState.update`: DLC,
CRC, alive counter, raw range, decode, debounce; `MessageState.check`: the timeout), the
hot path of `hil.can.parser.Parser` (whose docstring states the validity contract). Its
decoder and CRC are this module's `Decoder` and `Crc`, or, where this module runs
interpreted, `hil.can.parser`'s wrappers of the straight-line Python of `hil.can.codegen`.

The module imports the standard library only and is written for mypyc (issue #7): native
classes with typed attributes, payload bytes read and written one by one as small ints (no
64-bit payload integers, which mypyc handles as boxed objects). `hil.native` compiles it;
`hil.can.packer` uses `Encoder` only where it runs compiled (`hil.native.is_compiled`), and
otherwise the straight-line Python of `hil.can.codegen`, which is faster than this module
interpreted.

It is a fast path, never an authority: `Encoder.encode` returns None for anything but plain
in-range float or int values (out of range, NaN, a missing signal, another type, a counter
outside 0..255), and the packer then runs the compiled-Python encoder, which returns or raises
exactly what it always did. `Decoder.decode` returns None on a raw value outside its DBC
range, as `hil.can.codegen.decode_values` does. The arithmetic is that of
`hil.can.codegen.encode_values` and `decode_values` in the same order, so every payload and
value is bit-identical; tests/hil/can/test_codec_kernel.py compares them on random values and
payloads of every message of every DBC, compiled and pure (tests/hil/test_native.py).

Bit positions: a signal of ``length`` bits at ``shift`` of the payload read as one
little-endian integer (Intel) sits in bytes ``shift // 8 .. (shift + length - 1) // 8``; at
``shift`` of the payload read big-endian (Motorola) in bytes ``n - 1 - (shift + length - 1) // 8
.. n - 1 - shift // 8``. Either way its raw value is those bytes put together in the word's
order, shifted right by ``shift % 8`` and masked.
"""

from __future__ import annotations

import enum
from math import floor
from typing import Final

MAX_EXACT_INT: Final = 1 << 53
"""Ints up to this magnitude convert to float exactly; larger ones take the packer's slow path."""
COUNTER_MODULO: Final = 16
"""E2E profile 2's alive counter modulus (`hil.can.e2e.COUNTER_MODULO`)."""


class FrameResult(enum.Enum):
    """Classification of one received frame (TIMEOUT only from `MessageState.check`)."""

    OK = "ok"
    UNKNOWN_ID = "unknown_id"  # not a tracked message (also remote and error frames)
    BAD_DLC = "bad_dlc"  # payload length differs from the DBC
    CRC = "crc"  # E2E CRC mismatch (corrupt, or the payload of another data ID)
    COUNTER_REPEATED = "counter_repeated"  # same alive counter as the last frame
    COUNTER_SKIPPED = "counter_skipped"  # counter advanced by more than 1: frames lost
    OUT_OF_RANGE = "out_of_range"  # a decoded value lies outside the DBC's [min, max]
    TIMEOUT = "timeout"  # no OK frame within the timeout (counted by check())


# module constants: an enum member's attribute lookup costs more
_OK: Final = FrameResult.OK
_BAD_DLC: Final = FrameResult.BAD_DLC
_CRC: Final = FrameResult.CRC
_REPEATED: Final = FrameResult.COUNTER_REPEATED
_SKIPPED: Final = FrameResult.COUNTER_SKIPPED
_OUT_OF_RANGE: Final = FrameResult.OUT_OF_RANGE
_TIMEOUT: Final = FrameResult.TIMEOUT


class Field:
    """One signal's place in the payload, its limits and its scaling (plain numbers).

    Parameters
    ----------
    name : str
        Signal name (the key of the values).
    shift, length : int
        Bit position in the payload word of its byte order, and width in bits.
    big_endian : bool
        Motorola (big-endian) signal.
    n_bytes : int
        Payload length (DLC) in bytes.
    signed : bool
        Two's complement raw value.
    scale, offset : float
        ``phys = raw * scale + offset`` (encode: ``raw = round((phys - offset) / scale)``).
    factor, divide : float, bool
        The decode's scaling: ``raw / factor`` when ``divide`` (scale 1/k), else ``raw * factor``
        (`hil.can.codegen.scaling`).
    minimum, maximum : float
        Physical limits (encode).
    raw_min, raw_max : int
        Raw limits (decode).
    """

    def __init__(
        self,
        name: str,
        shift: int,
        length: int,
        big_endian: bool,
        n_bytes: int,
        signed: bool,
        scale: float,
        offset: float,
        factor: float,
        divide: bool,
        minimum: float,
        maximum: float,
        raw_min: int,
        raw_max: int,
    ) -> None:
        if length < 1 or shift < 0:
            raise ValueError(f"signal {name}: {length} bits at bit {shift}")
        if big_endian:
            self.first = n_bytes - 1 - (shift + length - 1) // 8
            self.last = n_bytes - 1 - shift // 8
        else:
            self.first = shift // 8
            self.last = (shift + length - 1) // 8
        if not 0 <= self.first <= self.last < n_bytes:
            raise ValueError(f"signal {name}: bits outside the {n_bytes}-byte payload")
        self.name = name
        self.big_endian = big_endian
        self.bit = shift % 8
        self.mask = (1 << length) - 1
        self.sign = 1 << (length - 1) if signed else 0
        # the raw values the bits can hold (the encoder refuses others: they would wrap)
        self.field_min = -(1 << (length - 1)) if signed else 0
        self.field_max = (1 << (length - 1)) - 1 if signed else (1 << length) - 1
        self.scale = scale
        self.offset = offset
        self.factor = factor
        self.divide = divide
        self.minimum = minimum
        self.maximum = maximum
        self.raw_min = raw_min
        self.raw_max = raw_max

    def raw(self, data: bytes) -> int:
        """The signal's raw value in ``data`` (unsigned, masked)."""
        r = 0
        if self.big_endian:
            i = self.first
            while i <= self.last:
                r = (r << 8) | data[i]
                i += 1
        else:
            i = self.last
            while i >= self.first:
                r = (r << 8) | data[i]
                i -= 1
        return (r >> self.bit) & self.mask

    def put(self, buf: list[int], raw: int) -> None:
        """OR the masked ``raw`` into its bytes of ``buf`` (the payload's bytes as ints)."""
        r = (raw & self.mask) << self.bit
        if self.big_endian:
            i = self.last
            while i >= self.first:
                buf[i] |= r & 0xFF
                r >>= 8
                i -= 1
        else:
            i = self.first
            while i <= self.last:
                buf[i] |= r & 0xFF
                r >>= 8
                i += 1


def round_half_even(x: float) -> int:
    """``round(x)`` of a finite float: the nearest int, halves to the even one.

    Exact: ``x - floor(x)`` is exact for every double, so the comparisons with 0.5 are too.
    (Written out because mypyc calls the builtin ``round`` as a Python function.)
    """
    fl = floor(x)
    diff = x - fl
    if diff > 0.5 or (diff == 0.5 and fl & 1):
        return fl + 1
    return fl


class Crc:
    """Profile-2 CRC as an XOR of per-byte table lookups (`hil.can.e2e.Profile2Crc`).

    Parameters
    ----------
    constant : int
        CRC of the all-zero payload.
    tables : bytes
        ``256 * (n_bytes - 1)`` bytes: the contribution of each value of payload byte ``j``
        (1..n_bytes-1) at ``256 * (j - 1) + value``.
    n_bytes : int
        Payload length.
    """

    def __init__(self, constant: int, tables: bytes, n_bytes: int) -> None:
        if len(tables) != 256 * (n_bytes - 1):
            raise ValueError(f"CRC tables of {len(tables)} bytes for a {n_bytes}-byte payload")
        self.constant = constant
        self.tables = tables
        self.n_bytes = n_bytes

    def crc(self, data: bytes | bytearray) -> int:
        """CRC of ``data`` (byte 0 ignored); IndexError when shorter than ``n_bytes``."""
        return self.crc_of(bytes(data))

    def crc_of(self, data: bytes) -> int:
        """`crc` of a ``bytes`` payload (mypyc indexes bytes natively, a bytearray not)."""
        c = self.constant
        tables = self.tables
        j = 1
        base = 0
        while j < self.n_bytes:
            c ^= tables[base + data[j]]
            j += 1
            base += 256
        return c

    def crc_of_ints(self, buf: list[int]) -> int:
        """`crc` of a payload given as a list of byte values (the encoder's buffer)."""
        c = self.constant
        tables = self.tables
        j = 1
        base = 0
        while j < self.n_bytes:
            c ^= tables[base + buf[j]]
            j += 1
            base += 256
        return c


class Decoder:
    """Physical values of one message's payload (`hil.can.codegen.decode_values`)."""

    def __init__(self, fields: list[Field]) -> None:
        self.fields = fields

    def decode(self, data: bytes | bytearray) -> dict[str, float] | None:
        """Values by signal name; None when a raw value is outside its DBC range.

        The payload's length is the caller's to check (IndexError when short).
        """
        return self.decode_bytes(bytes(data))  # mypyc indexes bytes natively, a bytearray not

    def decode_bytes(self, data: bytes) -> dict[str, float] | None:
        """`decode` of a ``bytes`` payload."""
        out: dict[str, float] = {}
        for f in self.fields:
            r = f.raw(data)
            if r & f.sign:
                r -= f.sign << 1
            if r < f.raw_min or r > f.raw_max:
                return None
            if f.divide:
                out[f.name] = r / f.factor + f.offset
            else:
                out[f.name] = r * f.factor + f.offset
        return out


class Encoder:
    """Payload of one message (`hil.can.codegen.encode_values`), counter and CRC included.

    Parameters
    ----------
    fields : list of Field
        The application signals.
    n_bytes : int
        Payload length.
    crc : Crc or None
        The message's CRC (then the counter goes in bits 8-11 and the CRC in byte 0).
    """

    def __init__(self, fields: list[Field], n_bytes: int, crc: Crc | None) -> None:
        self.fields = fields
        self.n_bytes = n_bytes
        self.crc = crc

    def encode(self, values: dict[str, object], counter: int) -> bytearray | None:
        """The payload, or None for anything but plain in-range values (the caller's slow
        path then decides: see the module docstring)."""
        buf = [0] * self.n_bytes
        for f in self.fields:
            v = values.get(f.name)
            if isinstance(v, float):
                x: float = v
            elif isinstance(v, int) and -MAX_EXACT_INT <= v <= MAX_EXACT_INT:
                x = float(v)
            else:
                return None
            if not f.minimum <= x <= f.maximum:
                return None
            r = round_half_even((x - f.offset) / f.scale)
            if r < f.field_min or r > f.field_max:  # would wrap (limits beyond the field)
                return None
            f.put(buf, r)
        crc = self.crc
        if crc is not None:
            if not 0 <= counter <= 255:
                return None
            buf[1] |= counter
            buf[0] = crc.crc_of_ints(buf)
        return bytearray(buf)


class MessageState:
    """Receive state of one tracked message, and its checks (read it, do not modify it).

    Parameters
    ----------
    name : str
        Message name.
    timeout_ns : int
        Age of the last OK frame at which the message is stale [ns].
    length : int
        The DBC's payload length (DLC) in bytes.
    debounce : int
        Consecutive OK frames needed to (re)gain validity, >= 1.
    decoder : Decoder
        The message's decoder.
    crc : Crc or None
        Its E2E CRC (then the alive counter is checked too); None when unprotected.

    Attributes
    ----------
    name, timeout_ns
        As given.
    valid : bool
        The message's values may be used.
    last_failure : FrameResult or None
        Most recent non-OK classification (TIMEOUT included).
    """

    def __init__(
        self,
        name: str,
        timeout_ns: int,
        length: int,
        debounce: int,
        decoder: Decoder,
        crc: Crc | None,
    ) -> None:
        self.name = name
        self.timeout_ns = timeout_ns
        self.length = length
        self.debounce = debounce
        self.decoder = decoder
        self.crc = crc
        self.valid = False
        self.last_failure: FrameResult | None = None
        self._failures: dict[FrameResult, int] = {r: 0 for r in FrameResult}
        self._ok = 0  # OK frames, an int of its own: the hot path avoids hashing the enum
        self._last_ns = 0  # time of the last OK frame (when _ok > 0)
        self._counter = -1  # the last alive counter; -1: accept any (start, after a timeout)
        self._fresh = False  # an OK frame since the start or the last timeout
        self._streak = 0
        self._values: dict[str, float] | None = None

    @property
    def last_t_ns(self) -> int | None:
        """Time of the last OK frame [ns], None before the first."""
        return self._last_ns if self._ok else None

    @property
    def counts(self) -> dict[FrameResult, int]:
        """Frames per `FrameResult` (a new dict; TIMEOUT: times it went stale)."""
        out = dict(self._failures)
        out[_OK] = self._ok
        return out

    def _fail(self, result: FrameResult) -> FrameResult:
        self._failures[result] += 1
        self.last_failure = result
        self.valid = False
        self._streak = 0
        return result

    def _time_out(self) -> None:
        self._failures[_TIMEOUT] += 1
        self.last_failure = _TIMEOUT
        self.valid = False
        self._streak = 0
        self._counter = -1
        self._fresh = False

    def update(self, data: bytes | bytearray | None, t_ns: int) -> FrameResult:
        """Classify one frame's payload received at ``t_ns`` [ns]; decoded values of OK
        frames only are kept. Never raises on a bad payload."""
        if self._fresh and t_ns - self._last_ns > self.timeout_ns:
            self._time_out()
        if data is None or len(data) != self.length:
            return self._fail(_BAD_DLC)
        b = bytes(data)  # mypyc indexes bytes natively, a bytearray not
        crc = self.crc
        if crc is not None:
            if b[0] != crc.crc_of(b):
                return self._fail(_CRC)
            counter = b[1] & 0x0F
            last = self._counter
            if last >= 0:
                delta = (counter - last) % COUNTER_MODULO
                if delta != 1:
                    self._counter = counter
                    return self._fail(_REPEATED if delta == 0 else _SKIPPED)
            self._counter = counter
        out = self.decoder.decode_bytes(b)
        if out is None:
            return self._fail(_OUT_OF_RANGE)
        self._values = out
        self._last_ns = t_ns
        self._fresh = True
        self._ok += 1
        self._streak += 1
        if self._streak >= self.debounce:
            self.valid = True
        return _OK

    def check(self, t_ns: int) -> bool:
        """Mark the message stale if its last OK frame is older than its timeout; `valid`."""
        if self._fresh and t_ns - self._last_ns > self.timeout_ns:
            self._time_out()
        return self.valid


def check_all(states: list[MessageState], t_ns: int) -> bool:
    """`MessageState.check` of every state (all of them, always); True if all are valid."""
    ok = True
    for st in states:
        if not st.check(t_ns):
            ok = False
    return ok


__all__ = [
    "COUNTER_MODULO",
    "MAX_EXACT_INT",
    "Crc",
    "Decoder",
    "Encoder",
    "Field",
    "FrameResult",
    "MessageState",
    "check_all",
    "round_half_even",
]
