"""Precomputed bit layouts of DBC messages, shared by the packer and the parser.

Every signal becomes a shift and mask into the payload read as one integer: little-endian
(Intel) signals into ``int.from_bytes(data, "little")``, big-endian (Motorola) signals into
``int.from_bytes(data, "big")``. This replaces cantools' per-call bitstruct work in the hot
path; the tests check it against cantools' own encode/decode.
"""

from __future__ import annotations

from dataclasses import dataclass

from cantools.database.can import Database, Message, Signal

from hil.can.database import (
    COUNTER_SIGNAL,
    CRC_SIGNAL,
    E2E_SIGNALS,
    FrameSpec,
    frame_spec,
    physical_to_raw_bounds,
)
from hil.can.e2e import Profile2Crc
from hil.errors import DbcError


@dataclass(frozen=True, slots=True)
class SignalLayout:
    """Where and how one signal sits in its frame.

    ``phys = raw * scale + offset``; ``raw_min``/``raw_max`` are the DBC's physical limits in
    raw units, ``minimum``/``maximum`` the physical limits in the signal's unit,
    ``field_min``/``field_max`` the raw values its bits can hold (an encoded raw value outside
    them would wrap around: the encoders refuse it; only limits beyond the field get there,
    which `hil dbc check` reports, or those of a signal wider than ~50 bits, which round past
    it as floats).
    """

    name: str
    shift: int
    mask: int
    length: int
    signed: bool
    big_endian: bool
    scale: float
    offset: float
    minimum: float
    maximum: float
    raw_min: int
    raw_max: int
    unit: str
    field_min: int
    field_max: int


@dataclass(frozen=True, slots=True)
class MessageLayout:
    """All signals of one message plus its E2E parameters (``crc`` None when unprotected)."""

    spec: FrameSpec
    signals: tuple[SignalLayout, ...]  # application signals (no CRC/Counter)
    has_big_endian: bool
    crc: Profile2Crc | None


def signal_layout(signal: Signal, length: int) -> SignalLayout:
    """Layout of ``signal`` in a payload of ``length`` bytes."""
    if signal.is_float:
        raise DbcError(f"signal {signal.name}: float signals are not supported")
    big = signal.byte_order == "big_endian"
    if big:
        msb = (signal.start // 8) * 8 + (7 - signal.start % 8)
        shift = length * 8 - (msb + signal.length)
    else:
        shift = signal.start
    if shift < 0 or shift + signal.length > length * 8:
        raise DbcError(f"signal {signal.name}: its bits lie outside the {length}-byte payload")
    raw_min, raw_max = physical_to_raw_bounds(signal)
    lo = signal.minimum if signal.minimum is not None else raw_min * signal.scale + signal.offset
    hi = signal.maximum if signal.maximum is not None else raw_max * signal.scale + signal.offset
    return SignalLayout(
        name=signal.name,
        shift=shift,
        mask=(1 << signal.length) - 1,
        length=signal.length,
        signed=signal.is_signed,
        big_endian=big,
        scale=float(signal.scale),
        offset=float(signal.offset),
        minimum=float(min(lo, hi)),
        maximum=float(max(lo, hi)),
        raw_min=raw_min,
        raw_max=raw_max,
        unit=signal.unit or "",
        field_min=-(1 << (signal.length - 1)) if signal.is_signed else 0,
        field_max=(1 << (signal.length - 1)) - 1 if signal.is_signed else (1 << signal.length) - 1,
    )


def message_layout(db: Database, message: Message) -> MessageLayout:
    """Layout of ``message``; E2E protected messages must follow profile 2's layout.

    Raises
    ------
    DbcError
        Multiplexed message, float signal, or a protected message whose CRC/Counter signals
        are not where profile 2 puts them.
    """
    spec = frame_spec(db, message)
    if message.is_multiplexed():
        raise DbcError(f"message {message.name}: multiplexed frames are not supported")
    crc: Profile2Crc | None = None
    if spec.protected:
        sigs = {s.name: s for s in message.signals}
        c, n = sigs.get(CRC_SIGNAL), sigs.get(COUNTER_SIGNAL)
        if (
            c is None
            or n is None
            or (c.start, c.length, c.byte_order) != (0, 8, "little_endian")
            or (n.start, n.length, n.byte_order) != (8, 4, "little_endian")
            or message.length < 2
        ):
            raise DbcError(
                f"message {message.name}: E2E profile 2 needs CRC at bits 0-7 and Counter at "
                "bits 8-11 (little-endian) and a DLC >= 2"
            )
        crc = Profile2Crc(message.length, spec.e2e_data_id)
    app = tuple(
        signal_layout(s, message.length)
        for s in message.signals
        if not (spec.protected and s.name in E2E_SIGNALS)
    )
    return MessageLayout(
        spec=spec,
        signals=app,
        has_big_endian=any(s.big_endian for s in app),
        crc=crc,
    )
