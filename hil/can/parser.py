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

import operator
from collections.abc import Iterable, Mapping

import can
from cantools.database.can import Database

from hil.can import codec_kernel
from hil.can.codec_kernel import Crc, Decoder, FrameResult, MessageState, check_all
from hil.can.codegen import (
    CrcFn,
    DecodeFn,
    compile_crc,
    compile_decoder,
    kernel_crc,
    kernel_decoder,
)
from hil.can.layout import message_layout
from hil.errors import DbcError
from hil.native import is_compiled

#: Where the kernel runs compiled, `MessageState` uses its `Decoder` and `Crc`; interpreted,
#: these are slower than the straight-line Python of `hil.can.codegen`, used then instead.
_FAST = is_compiled(codec_kernel)

if not _FAST:  # an interpreted class cannot subclass a compiled one: defined only when pure

    class _GeneratedDecoder(Decoder):
        """`hil.can.codegen.compile_decoder`'s function behind the kernel's `Decoder`."""

        def __init__(self, fn: DecodeFn) -> None:
            super().__init__([])
            self._fn = fn

        def decode_bytes(self, data: bytes) -> dict[str, float] | None:
            return self._fn(data)

    class _GeneratedCrc(Crc):
        """`hil.can.codegen.compile_crc`'s function behind the kernel's `Crc`."""

        def __init__(self, fn: CrcFn, n_bytes: int) -> None:
            super().__init__(0, bytes(256 * (n_bytes - 1)), n_bytes)
            self._fn = fn

        def crc_of(self, data: bytes) -> int:
            return self._fn(data)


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
    accept_fd : bool
        False on a node configured for classic CAN: a CAN FD frame is then not a tracked
        message (UNKNOWN_ID, like an extended-ID frame with a tracked ID's number), whatever
        its ID and payload; no device on a classic bus sends one. True (default) accepts
        both formats, as a CAN FD controller does.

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
        accept_fd: bool = True,
    ) -> None:
        if type(debounce) is not int or debounce < 1:
            raise DbcError(f"debounce must be an int >= 1, got {debounce!r}")
        if not timeout_factor > 0:
            raise DbcError(f"timeout_factor must be > 0, got {timeout_factor}")
        self._by_id: dict[int, MessageState] = {}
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
            crc: Crc | None = None
            if _FAST:
                decoder = kernel_decoder(layout)
                crc = None if layout.crc is None else kernel_crc(layout.crc)
            else:
                decoder = _GeneratedDecoder(compile_decoder(layout))
                if layout.crc is not None:
                    crc = _GeneratedCrc(compile_crc(layout.crc), message.length)
            state = MessageState(
                name, round(timeout_s * 1e9), message.length, debounce, decoder, crc
            )
            self._states[name] = state
            self._by_id[self._key(message.frame_id, message.is_extended_frame)] = state
        if timeouts_s:
            raise DbcError(f"timeouts_s names untracked message {sorted(timeouts_s)[0]!r}")
        self._state_list = list(self._states.values())
        #: Frames whose ID is not tracked (also remote and error frames, and CAN FD frames
        #: when ``accept_fd`` is False).
        self.unknown_count = 0
        self.accept_fd = accept_fd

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

    def update(self, msg: can.Message, t_ns: int) -> FrameResult:
        """Classify one received frame at time ``t_ns`` [ns]; never raises on bad frames.

        ``t_ns`` is an int (or an integer such as ``numpy.int64``; a float raises TypeError,
        in both forms of the kernel). Payloads other than bytes or bytearray (a memoryview, a
        list of ints) are read as bytes; one that cannot be is BAD_DLC.
        """
        st = self._by_id.get(
            msg.arbitration_id | (1 << 31) if msg.is_extended_id else msg.arbitration_id
        )
        if (
            st is None
            or msg.is_error_frame
            or msg.is_remote_frame
            or (msg.is_fd and not self.accept_fd)
        ):
            self.unknown_count += 1
            return FrameResult.UNKNOWN_ID
        data: bytes | bytearray | None = msg.data  # can.Message makes it a bytearray
        if type(data) is not bytearray and type(data) is not bytes and data is not None:
            data = _as_bytes(data)  # the compiled kernel checks the type
        return st.update(data, t_ns if type(t_ns) is int else operator.index(t_ns))

    def check(self, t_ns: int) -> bool:
        """Mark messages stale whose last OK frame is older than their timeout; `valid`.

        Every message is checked, also after an invalid one. ``t_ns`` as for `update`.
        """
        return check_all(self._state_list, t_ns if type(t_ns) is int else operator.index(t_ns))


def _as_bytes(data: object) -> bytes | None:
    """A payload of another type as bytes, or None (then BAD_DLC) if it is not one."""
    try:
        return bytes(data)  # type: ignore[call-overload]
    except (TypeError, ValueError):
        return None


__all__ = ["FrameResult", "MessageState", "Parser"]
