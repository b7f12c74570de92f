"""``/decoded/<MESSAGE>`` JSON records straight from the payload, without cantools per frame.

The log writer decodes every frame of a bus it was given a DBC for. cantools' ``decode``
(bitstruct unpacking, a dict, a conversion call per signal) and then ``json.dumps`` cost some
15 us per frame. Here each message is compiled once, on its first frame, into

- one expression per signal on the payload read as an integer, ``int.from_bytes(data,
  "little")`` for Intel and ``"big"`` for Motorola signals, with the shifts and masks of
  `hil.can.layout.signal_layout`, sign extension ``(raw ^ s) - s`` and the signal's
  conversion ``raw * scale + offset`` with cantools' own ``scale`` and ``offset`` objects (an
  integer conversion stays integer, as in cantools), and
- a ``%``-template of the whole record with the JSON keys already in place,

so a record costs two ``int.from_bytes``, a tuple of shifts and one ``bytes`` format. Values and
key order are those of ``FrameDecoder.decode`` followed by ``json.dumps`` (the writer's old
path, and what ``hil log decode`` shows); ``repr`` of a float is exactly the text ``json``
writes. Messages this cannot express (multiplexed, float signals) and payloads whose length is
not the DBC's use the cantools path (`compile_message` returns None / the function None).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any, Final

from cantools.database.conversion import BaseConversion

from hil.can.layout import signal_layout
from hil.errors import DbcError

RecordFn = Callable[[int, bytes], "bytes | None"]
"""``(t_ns, payload) -> JSON record``, None when the payload length is not the DBC's."""

_T_NS: Final = '{"t_ns":%d'


def _plain_conversion(signal: Any) -> BaseConversion:
    """The signal's conversion without value table (what ``decode_choices=False`` applies)."""
    conv = signal.conversion
    return BaseConversion.factory(
        scale=conv.scale, offset=conv.offset, choices=None, is_float=conv.is_float
    )


def _value_expr(signal: Any, length: int) -> tuple[str, str]:
    """Python expression of the signal's physical value in ``le`` or ``be`` (the payload read
    as a little- or big-endian integer), and which of the two it uses."""
    lay = signal_layout(signal, length)  # DbcError for float signals
    word = "be" if lay.big_endian else "le"
    raw = f"(({word} >> {lay.shift}) & {lay.mask})" if lay.shift else f"({word} & {lay.mask})"
    if lay.signed:
        s = 1 << (lay.length - 1)
        raw = f"(({raw} ^ {s}) - {s})"
    conv = _plain_conversion(signal)
    if conv.scale == 1 and conv.offset == 0 and isinstance(conv.raw_to_scaled(1, False), int):
        return raw, word  # identity: the raw integer
    scale, offset = conv.scale, conv.offset
    expr = f"{raw} * {scale!r}"
    if not (offset == 0 and isinstance(scale, float) and scale > 0):
        expr += f" + {offset!r}"  # (+ 0.0 only matters for -0.0, from a negative scale)
    if isinstance(conv.raw_to_scaled(1, False), int) or isinstance(scale, float):
        return expr, word  # an int stays int; times a float scale it is a float already
    return f"float({expr})", word


def compile_message(message: Any, bus: str) -> RecordFn | None:
    """The record function of a cantools message decoded on ``bus``, or None if unsupported.

    Parameters
    ----------
    message : cantools.database.can.Message
        The DBC message (not multiplexed, integer signals only).
    bus : str
        Value of the record's ``bus`` field.

    Returns
    -------
    callable or None
        ``f(t_ns, data) -> bytes | None`` giving ``{"t_ns":..,"bus":..,<signals>}``.
    """
    if message.is_multiplexed():
        return None
    length = int(message.length)
    try:
        exprs = [_value_expr(sig, length) for sig in message.signals]
    except DbcError:
        return None
    template = _T_NS + ',"bus":' + json.dumps(bus).replace("%", "%%")
    for sig in message.signals:
        template += "," + json.dumps(sig.name).replace("%", "%%") + ":%r"
    template += "}"
    words = {w for _e, w in exprs}
    lines = [
        "def record(t_ns, data):",
        f"    if len(data) != {length}:",
        "        return None",
    ]
    if "le" in words:
        lines.append('    le = int.from_bytes(data, "little")')
    if "be" in words:
        lines.append('    be = int.from_bytes(data, "big")')
    values = "".join(f", {e}" for e, _w in exprs)
    lines.append(f"    return TEMPLATE % (t_ns{values})")
    # a bytes template: %r of bytes is ascii(), the same text as repr() for ints and floats,
    # and the keys are json.dumps output (ASCII): the record without a str.encode per frame
    scope: dict[str, Any] = {"TEMPLATE": template.encode("ascii")}
    exec("\n".join(lines), scope)  # the source is built above from DBC numbers only
    fn: RecordFn = scope["record"]
    return fn
