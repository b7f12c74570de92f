"""Packing physical values into E2E protected CAN frames.

The application passes physical values only; the `Packer` owns each message's alive counter
(0..15, +1 per packed frame) and fills the AUTOSAR E2E profile 2 CRC. Values outside the DBC's
[min, max] raise `EncodeError` (no silent clipping). Layouts, CRC tables and each message's
compiled encoder (`hil.can.codegen`) are built once per message in the constructor, so a bad
database fails at start-up, not in the control loop.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import can
from cantools.database.can import Database

from hil.can import codec_kernel
from hil.can.codegen import compile_encoder, kernel_encoder
from hil.can.database import E2E_SIGNALS
from hil.can.e2e import COUNTER_MODULO
from hil.can.layout import MessageLayout, message_layout
from hil.errors import EncodeError
from hil.native import is_compiled

#: The kernel's encoders run where they are compiled; interpreted they are slower than the
#: straight-line Python of `hil.can.codegen`, which is then the only encoder.
_FAST = is_compiled(codec_kernel)


class _Tx:
    """Per-message encode state: the layout, its encoders and the alive counter.

    ``encode`` (`hil.can.codegen.compile_encoder`) is the authority: it returns or raises what
    the readable form does. ``fast`` (`hil.can.codec_kernel.Encoder`, where compiled) gives
    the same payloads for plain in-range values and None for everything else.
    """

    __slots__ = (
        "counter",
        "crc",
        "encode",
        "extended",
        "fast",
        "frame_id",
        "layout",
        "n_signals",
    )

    def __init__(self, layout: MessageLayout) -> None:
        self.layout = layout
        self.n_signals = len(layout.signals)
        self.crc = layout.crc
        self.frame_id = layout.spec.frame_id
        self.extended = layout.spec.is_extended
        self.counter = 0
        self.encode = compile_encoder(layout)
        self.fast = kernel_encoder(layout) if _FAST else None


class Packer:
    """Encoder of all messages of a database (not thread-safe per message).

    Parameters
    ----------
    db : cantools.database.can.Database
        The bus database (`hil.can.database.load_bus`).
    fd : bool
        Send as CAN FD frames with bit-rate switch (same DLCs; see docs/can.md).

    Raises
    ------
    DbcError
        A message cannot be laid out (multiplexed, float signal, bad E2E layout).
    """

    def __init__(self, db: Database, *, fd: bool = False) -> None:
        self._fd = fd
        self._layouts: dict[str, MessageLayout] = {
            m.name: message_layout(db, m) for m in db.messages
        }
        self._tx: dict[str, _Tx] = {name: _Tx(lay) for name, lay in self._layouts.items()}

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the messages this packer encodes."""
        return tuple(self._layouts)

    def counter(self, name: str) -> int:
        """The alive counter the next `pack` of ``name`` will send."""
        return self._tx[name].counter

    def not_sent(self, name: str) -> None:
        """The last frame packed for ``name`` did not go out (the bus's ``send`` raised): its
        alive counter value is used again by the next `pack`, so the receiver sees no gap
        (a skipped counter would make it reject the next frame, a disable command included).
        """
        tx = self._tx[name]
        if tx.crc is not None:
            tx.counter = (tx.counter - 1) % COUNTER_MODULO

    def encode(self, name: str, values: Mapping[str, float]) -> bytearray:
        """Payload of message ``name`` (counter advanced, CRC applied), without a frame.

        Raises
        ------
        EncodeError
            Unknown message, missing or unknown signal, non-numeric or out-of-range value.
        """
        tx = self._tx.get(name)
        if tx is None:
            raise EncodeError(f"unknown message {name!r}")
        fast = tx.fast
        data = None
        if fast is not None and type(values) is dict:  # plain dicts (the nodes'), else slow
            data = fast.encode(values, tx.counter)
        if data is None:
            try:
                data = tx.encode(values, tx.counter)
            except KeyError as err:
                raise EncodeError(
                    f"message {name}: missing value for signal {err.args[0]}"
                ) from err
            except TypeError as err:
                raise EncodeError(f"message {name}: non-numeric value ({err})") from err
            if data is None:
                self._out_of_range(name, tx.layout, values)
        if len(values) != tx.n_signals:
            self._reject_extra(name, tx.layout, values)
        if tx.crc is not None:
            tx.counter = (tx.counter + 1) % COUNTER_MODULO
        return data  # type: ignore[return-value]  # _out_of_range raised on None

    def pack(self, name: str, values: Mapping[str, float], t_ns: int) -> can.Message:
        """Frame of message ``name`` with physical ``values``, time-stamped ``t_ns``.

        Parameters
        ----------
        name : str
            Message name, e.g. ``"VALVE_CMD_1"``.
        values : mapping of str to float
            Every application signal of the message in its DBC unit (not CRC/Counter);
            value-table signals as their raw numbers.
        t_ns : int
            Time of the frame [ns] (monotonic clock of the caller), stored as
            ``Message.timestamp`` in seconds.

        Raises
        ------
        EncodeError
            See `encode`.
        """
        data = self.encode(name, values)
        tx = self._tx[name]
        return can.Message(
            timestamp=t_ns * 1e-9,
            arbitration_id=tx.frame_id,
            is_extended_id=tx.extended,
            data=data,
            is_fd=self._fd,
            bitrate_switch=self._fd,
            check=False,
        )

    def refresher(
        self, name: str, values: Callable[[], Mapping[str, float]]
    ) -> Callable[[can.Message], None]:
        """A ``modifier_callback`` for `hil.can.bus.start_periodic` re-packing ``name``.

        Before each periodic send the callback re-encodes the frame in place from
        ``values()``, so the counter advances and the CRC is right on every repetition.
        The packer must not pack ``name`` elsewhere while the task runs.
        """
        if name not in self._layouts:
            raise EncodeError(f"unknown message {name!r}")

        def modify(msg: can.Message) -> None:
            msg.data = self.encode(name, values())

        return modify

    @staticmethod
    def _out_of_range(name: str, layout: MessageLayout, values: Mapping[str, float]) -> None:
        """Raise the EncodeError of the first signal outside its [minimum, maximum], or
        else of the first whose raw value does not fit its bits."""
        for s in layout.signals:
            value = values[s.name]
            unit = f" {s.unit}" if s.unit else ""
            if not s.minimum <= value <= s.maximum:
                raise EncodeError(
                    f"message {name}: signal {s.name} = {value!r}{unit} is outside "
                    f"[{s.minimum:g}, {s.maximum:g}]{unit}"
                )
            raw = round((value - s.offset) / s.scale)
            if not s.field_min <= raw <= s.field_max:
                raise EncodeError(
                    f"message {name}: signal {s.name} = {value!r}{unit} encodes to raw {raw}, "
                    f"which its {s.length} bits cannot hold (limits beyond the field, or "
                    "rounded past it as floats)"
                )
        raise AssertionError("the encoder refused values that are all in range")

    @staticmethod
    def _reject_extra(name: str, layout: MessageLayout, values: Mapping[str, float]) -> None:
        known = {s.name for s in layout.signals}
        extra = sorted(set(values) - known)
        if extra:
            what = "is filled by the packer" if extra[0] in E2E_SIGNALS else "is unknown"
            raise EncodeError(
                f"message {name}: signal {extra[0]} {what} (expected: {', '.join(sorted(known))})"
            )
