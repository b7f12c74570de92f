"""Classifying and decoding received frames; validity is an output of the parser.

`Parser.update` classifies each frame (`FrameResult`), counts the result per message and
stores the decoded physical values of OK frames only. `Parser.check` marks messages stale
whose last OK frame is older than their timeout. Neither raises on bad input nor reads a
clock: time is the ``t_ns`` argument, so a replay of a log gives the same answers.

Validity contract (the controller relies on it; see docs/can.md):

* A message is invalid from the start, after any non-OK frame of its ID (BAD_DLC, CRC,
  COUNTER_REPEATED, COUNTER_SKIPPED, OUT_OF_RANGE) and after a timeout (no OK frame for
  ``timeout_factor`` cycle times). It becomes valid again after ``debounce`` consecutive OK
  frames (default 3).
* After a timeout, or before the first frame, any counter value is accepted; otherwise the
  counter must advance by exactly 1 (modulo 16).
* `Parser.values` returns None for an invalid message: there is no way to read the values
  of an invalid message. `Parser.valid` is True only when every tracked message is valid.
* Call `Parser.check` once per control cycle, before reading values, with the cycle's time.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import can
from cantools.database.can import Database

from hil.can import codec_kernel
from hil.can.codegen import (
    CrcFn,
    DecodeFn,
    compile_crc,
    compile_decoder,
    kernel_crc,
    kernel_decoder,
)
from hil.can.e2e import COUNTER_MODULO
from hil.can.layout import MessageLayout, message_layout
from hil.errors import DbcError
from hil.native import is_compiled

#: The kernel's decoders and CRCs where they are compiled (the same results); interpreted
#: they are slower than the straight-line Python of `hil.can.codegen`, used then.
_FAST = is_compiled(codec_kernel)


class FrameResult(enum.Enum):
    """Classification of one received frame (TIMEOUT only from `Parser.check`)."""

    OK = "ok"
    UNKNOWN_ID = "unknown_id"  # not a tracked message (also remote and error frames)
    BAD_DLC = "bad_dlc"  # payload length differs from the DBC
    CRC = "crc"  # E2E CRC mismatch (corrupt, or the payload of another data ID)
    COUNTER_REPEATED = "counter_repeated"  # same alive counter as the last frame
    COUNTER_SKIPPED = "counter_skipped"  # counter advanced by more than 1: frames lost
    OUT_OF_RANGE = "out_of_range"  # a decoded value lies outside the DBC's [min, max]
    TIMEOUT = "timeout"  # no OK frame within the timeout (counted by check())


@dataclass(slots=True)
class MessageState:
    """Receive state of one tracked message (read it, do not modify it).

    Attributes
    ----------
    name : str
        Message name.
    timeout_ns : int
        Age of the last OK frame at which the message is stale [ns].
    valid : bool
        The message's values may be used.
    last_t_ns : int or None
        Time of the last OK frame [ns].
    last_failure : FrameResult or None
        Most recent non-OK classification (TIMEOUT included).
    counts : dict
        Frames per `FrameResult` (TIMEOUT: number of times it went stale).
    """

    name: str
    timeout_ns: int
    valid: bool = False
    last_t_ns: int | None = None
    last_failure: FrameResult | None = None
    _failures: dict[FrameResult, int] = field(default_factory=lambda: dict.fromkeys(FrameResult, 0))
    _ok: int = 0  # OK frames, an int of its own: the hot path avoids hashing the enum
    _counter: int | None = None
    _fresh: bool = False
    _streak: int = 0
    _values: dict[str, float] | None = None

    @property
    def counts(self) -> dict[FrameResult, int]:
        """Frames per `FrameResult` (a new dict; TIMEOUT: times it went stale)."""
        out = dict(self._failures)
        out[FrameResult.OK] = self._ok
        return out


@dataclass(frozen=True, slots=True)
class _Rx:
    state: MessageState
    layout: MessageLayout
    crc: CrcFn | None  # `hil.can.codec_kernel.Crc.crc` or `hil.can.codegen.compile_crc`
    length: int
    decode: DecodeFn  # `hil.can.codec_kernel.Decoder.decode` or `codegen.compile_decoder`


class Parser:
    """Receiver of a set of messages of one database.

    Parameters
    ----------
    db : cantools.database.can.Database
        The bus database.
    names : iterable of str
        Messages this node consumes, e.g. ``["POS_1", "PRES_1", "ESTOP"]``.
    timeout_factor : float
        A message is stale when its last OK frame is older than this many cycle times.
    timeouts_s : mapping of str to float, optional
        Per-message timeouts [s] overriding ``timeout_factor``.
    debounce : int
        Consecutive OK frames needed to (re)gain validity, >= 1.
    loop_period_s : float, optional
        Control-loop period [s]; replaces the cycle time of ``LoopSynchronous`` messages
        (default: their ``GenMsgCycleTime``).

    Raises
    ------
    DbcError
        Unknown message name, a message without cycle time (and no explicit timeout), or a
        message that cannot be laid out.
    """

    def __init__(
        self,
        db: Database,
        names: Iterable[str],
        *,
        timeout_factor: float = 2.5,
        timeouts_s: Mapping[str, float] | None = None,
        debounce: int = 3,
        loop_period_s: float | None = None,
    ) -> None:
        if debounce < 1:
            raise DbcError(f"debounce must be >= 1, got {debounce}")
        if not timeout_factor > 0:
            raise DbcError(f"timeout_factor must be > 0, got {timeout_factor}")
        self._debounce = debounce
        self._by_id: dict[int, _Rx] = {}
        self._states: dict[str, MessageState] = {}
        timeouts_s = dict(timeouts_s or {})
        for name in names:
            try:
                message = db.get_message_by_name(name)
            except KeyError:
                known = ", ".join(m.name for m in db.messages)
                raise DbcError(f"unknown message {name!r} (known: {known})") from None
            layout = message_layout(db, message)
            period_s = layout.spec.cycle_time_s
            if layout.spec.loop_synchronous and loop_period_s is not None:
                period_s = loop_period_s
            if name in timeouts_s:
                timeout_s = timeouts_s.pop(name)
            elif period_s is not None:
                timeout_s = timeout_factor * period_s
            else:
                raise DbcError(f"message {name}: no GenMsgCycleTime and no explicit timeout")
            state = MessageState(name=name, timeout_ns=round(timeout_s * 1e9))
            self._states[name] = state
            key = self._key(message.frame_id, message.is_extended_frame)
            crc: CrcFn | None = None
            if layout.crc is not None:
                crc = kernel_crc(layout.crc).crc if _FAST else compile_crc(layout.crc)
            decode = kernel_decoder(layout).decode if _FAST else compile_decoder(layout)
            self._by_id[key] = _Rx(state, layout, crc, message.length, decode)
        if timeouts_s:
            raise DbcError(f"timeouts_s names untracked message {sorted(timeouts_s)[0]!r}")
        #: Frames whose ID is not tracked (also remote and error frames).
        self.unknown_count = 0

    @staticmethod
    def _key(frame_id: int, extended: bool) -> int:
        return frame_id | (1 << 31) if extended else frame_id

    @property
    def names(self) -> tuple[str, ...]:
        """The tracked messages."""
        return tuple(self._states)

    @property
    def valid(self) -> bool:
        """True when every tracked message is valid (as of the last update/check)."""
        return all(s.valid for s in self._states.values())

    def state(self, name: str) -> MessageState:
        """Receive state of message ``name`` (KeyError if not tracked)."""
        return self._states[name]

    def invalid_names(self) -> list[str]:
        """Tracked messages that are currently invalid."""
        return [n for n, s in self._states.items() if not s.valid]

    def values(self, name: str) -> Mapping[str, float] | None:
        """Physical values of the last OK frame of ``name``, or None while it is invalid.

        Value-table signals are their raw numbers (no label lookup); CRC and Counter are
        not included. KeyError if ``name`` is not tracked.
        """
        s = self._states[name]
        return s._values if s.valid else None

    def _fail(self, st: MessageState, result: FrameResult) -> FrameResult:
        st._failures[result] += 1
        st.last_failure = result
        st.valid = False
        st._streak = 0
        return result

    def _time_out(self, st: MessageState) -> None:
        st._failures[FrameResult.TIMEOUT] += 1
        st.last_failure = FrameResult.TIMEOUT
        st.valid = False
        st._streak = 0
        st._counter = None
        st._fresh = False

    def update(self, msg: can.Message, t_ns: int) -> FrameResult:
        """Classify one received frame at time ``t_ns`` [ns]; never raises on bad frames."""
        rx = self._by_id.get(
            msg.arbitration_id | (1 << 31) if msg.is_extended_id else msg.arbitration_id
        )
        if rx is None or msg.is_error_frame or msg.is_remote_frame:
            self.unknown_count += 1
            return FrameResult.UNKNOWN_ID
        st = rx.state
        if st._fresh and t_ns - st.last_t_ns > st.timeout_ns:  # type: ignore[operator]
            self._time_out(st)
        data = msg.data
        if data is None or len(data) != rx.length:
            return self._fail(st, FrameResult.BAD_DLC)
        counter = None
        if rx.crc is not None:
            if data[0] != rx.crc(data):
                return self._fail(st, FrameResult.CRC)
            counter = data[1] & 0x0F
            last = st._counter
            if last is not None:
                delta = (counter - last) % COUNTER_MODULO
                if delta != 1:
                    st._counter = counter
                    if delta == 0:
                        return self._fail(st, FrameResult.COUNTER_REPEATED)
                    return self._fail(st, FrameResult.COUNTER_SKIPPED)
            st._counter = counter
        out = rx.decode(data)
        if out is None:
            return self._fail(st, FrameResult.OUT_OF_RANGE)
        st._values = out
        st.last_t_ns = t_ns
        st._fresh = True
        st._ok += 1
        st._streak += 1
        if st._streak >= self._debounce:
            st.valid = True
        return FrameResult.OK

    def check(self, t_ns: int) -> bool:
        """Mark messages stale whose last OK frame is older than their timeout; `valid`."""
        ok = True
        for st in self._states.values():
            if st._fresh and t_ns - st.last_t_ns > st.timeout_ns:  # type: ignore[operator]
                self._time_out(st)
            ok = ok and st.valid
        return ok
