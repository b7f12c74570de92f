"""Per-message encode, decode and CRC functions, compiled once from the layout.

`Packer.encode` and `Parser.update` run for every frame of the control loop. Walking a
message's signal table in a loop (tuple unpacking, a branch per byte order, the CRC's table
loop) costs more than the arithmetic itself, so each message is compiled once, in the
packer's and parser's constructors, into straight-line Python:

- `compile_encoder`: ``f(values, counter) -> bytearray | None``. Per signal a range check,
  ``r = round((v - offset) / scale)``, a check that ``r`` fits the signal's bits (only
  limits beyond the field fail it, or those of a signal wider than ~50 bits, which round
  past it as floats) and
  ``(r & mask) << shift``, then the counter in bits 8-11 and the CRC in byte 0. None when a
  value is out of range (also NaN) or does not fit: the packer then takes its readable
  path, which raises the `EncodeError` naming the signal. A missing signal
  raises KeyError and a non-numeric value TypeError, as in the readable path.
- `compile_decoder`: ``f(payload) -> dict | None``. Per signal the shift, mask and sign
  extension, the raw range check (None on a raw value outside the DBC's [min, max]) and
  the scaling ``raw / k + offset`` (scale 1/k) or ``raw * scale + offset``.
- `compile_crc`: ``f(payload) -> int``, the profile-2 CRC as one XOR of table lookups.

The expressions are exactly those of the readable forms, `encode_values` and
`decode_values` (same operations on the same constants, written with ``repr``, which
round-trips floats), so results are bit-identical; the tests compare the compiled and the
readable forms on random values and payloads of every message of every DBC. The sources are
built from DBC numbers only (shifts, masks, limits, scales), never from signal names: names
go in as constants of the function's scope.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from hil.can import codec_kernel
from hil.can.e2e import Profile2Crc
from hil.can.layout import MessageLayout, SignalLayout
from hil.errors import DbcError

EncodeFn = Callable[[Mapping[str, float], int], "bytearray | None"]
DecodeFn = Callable[[bytes | bytearray], "dict[str, float] | None"]
CrcFn = Callable[[bytes | bytearray], int]


def scaling(scale: float) -> tuple[float, bool]:
    """``(factor, divide)``: a scale 1/k with integer k decodes as ``raw / k``.

    Dividing by an exact integer gives the correctly rounded decimal (200000 / 1e6 == 0.2,
    where 200000 * 1e-6 == 0.19999999999999998).
    """
    if 0 < abs(scale) < 1:
        k = 1.0 / scale
        if abs(k - round(k)) < 1e-9 * abs(k):
            return float(round(k)), True
    return float(scale), False


# ------------------------------------------------------------------ readable reference forms
def encode_values(
    layout: MessageLayout, values: Mapping[str, float], counter: int
) -> bytearray | None:
    """Payload of ``values`` (every application signal) with ``counter``; None if a value is
    outside its signal's [minimum, maximum] (or NaN). The readable form of `compile_encoder`."""
    length = layout.spec.length
    le = 0
    be = 0
    for s in layout.signals:
        v = values[s.name]
        if not s.minimum <= v <= s.maximum:
            return None
        r = round((v - s.offset) / s.scale)
        if not s.field_min <= r <= s.field_max:  # would wrap (limits beyond the field)
            return None
        raw = (r & s.mask) << s.shift
        if s.big_endian:
            be |= raw
        else:
            le |= raw
    if layout.crc is not None:
        le |= counter << 8
    data = bytearray(le.to_bytes(length, "little"))
    if layout.has_big_endian:
        data = bytearray((int.from_bytes(data, "big") | be).to_bytes(length, "big"))
    if layout.crc is not None:
        data[0] = layout.crc(data)
    return data


def decode_values(layout: MessageLayout, data: bytes | bytearray) -> dict[str, float] | None:
    """Physical values of a payload of the right length; None if a raw value lies outside
    its signal's DBC range. The readable form of `compile_decoder`."""
    le = int.from_bytes(data, "little")
    be = int.from_bytes(data, "big")
    out: dict[str, float] = {}
    for s in layout.signals:
        raw = ((be if s.big_endian else le) >> s.shift) & s.mask
        sign = 1 << (s.length - 1)
        if s.signed and raw & sign:
            raw -= sign << 1
        if raw < s.raw_min or raw > s.raw_max:
            return None
        factor, divide = scaling(s.scale)
        out[s.name] = (raw / factor if divide else raw * factor) + s.offset
    return out


# ------------------------------------------------------------------------- compiled forms
def _lit(x: float) -> str:
    """A float as a literal of the generated source (``repr`` round-trips it exactly)."""
    if not math.isfinite(x):
        raise DbcError(f"cannot compile a non-finite DBC number {x!r}")
    return repr(float(x))


def _compile(source: list[str], scope: dict[str, Any], name: str) -> Any:
    exec("\n".join(source), scope)  # built from layout numbers only (module docstring)
    return scope[name]


def _crc_expr(crc: Profile2Crc, var: str) -> tuple[str, dict[str, Any]]:
    terms = [repr(crc.constant)]
    scope: dict[str, Any] = {}
    for j, table in enumerate(crc.tables, start=1):
        scope[f"T{j}"] = table
        terms.append(f"T{j}[{var}[{j}]]")
    return " ^ ".join(terms), scope


def compile_crc(crc: Profile2Crc) -> CrcFn:
    """``crc(payload)`` as one expression (IndexError for a payload shorter than the DLC)."""
    expr, scope = _crc_expr(crc, "p")
    fn: CrcFn = _compile(["def crc(p):", f"    return {expr}"], scope, "crc")
    return fn


def _raw_expr(s: SignalLayout, word: str) -> str:
    return f"(({word} >> {s.shift}) & {s.mask})" if s.shift else f"({word} & {s.mask})"


def compile_encoder(layout: MessageLayout) -> EncodeFn:
    """`encode_values` for ``layout`` compiled to straight-line code (same results)."""
    scope: dict[str, Any] = {}
    lines = ["def encode(values, counter):"]
    le_terms: list[str] = []
    be_terms: list[str] = []
    for i, s in enumerate(layout.signals):
        scope[f"N{i}"] = s.name
        lines.append(f"    v{i} = values[N{i}]")
        lines.append(f"    if not {_lit(s.minimum)} <= v{i} <= {_lit(s.maximum)}:")
        lines.append("        return None")
        lines.append(f"    r{i} = round((v{i} - {_lit(s.offset)}) / {_lit(s.scale)})")
        lines.append(f"    if not {s.field_min} <= r{i} <= {s.field_max}:")
        lines.append("        return None")
        term = f"((r{i} & {s.mask}) << {s.shift})"
        (be_terms if s.big_endian else le_terms).append(term)
    if layout.crc is not None:
        le_terms.append("(counter << 8)")
    length = layout.spec.length
    lines.append(f"    le = {' | '.join(le_terms) or '0'}")
    lines.append(f'    data = bytearray(le.to_bytes({length}, "little"))')
    if layout.has_big_endian:
        be = " | ".join(be_terms)
        lines.append(
            f'    data = bytearray((int.from_bytes(data, "big") | {be}).to_bytes({length}, "big"))'
        )
    if layout.crc is not None:
        expr, crc_scope = _crc_expr(layout.crc, "data")
        scope.update(crc_scope)
        lines.append(f"    data[0] = {expr}")
    lines.append("    return data")
    fn: EncodeFn = _compile(lines, scope, "encode")
    return fn


def compile_decoder(layout: MessageLayout) -> DecodeFn:
    """`decode_values` for ``layout`` compiled to straight-line code (same results).

    The payload's length is the caller's to check (the parser's BAD_DLC).
    """
    scope: dict[str, Any] = {}
    lines = ["def decode(data):"]
    words = {s.big_endian for s in layout.signals}
    if False in words:
        lines.append('    le = int.from_bytes(data, "little")')
    if True in words:
        lines.append('    be = int.from_bytes(data, "big")')
    items = []
    for i, s in enumerate(layout.signals):
        scope[f"N{i}"] = s.name
        lines.append(f"    r{i} = {_raw_expr(s, 'be' if s.big_endian else 'le')}")
        if s.signed:
            sign = 1 << (s.length - 1)
            lines.append(f"    if r{i} & {sign}:")
            lines.append(f"        r{i} -= {sign << 1}")
        lines.append(f"    if r{i} < {s.raw_min} or r{i} > {s.raw_max}:")
        lines.append("        return None")
        factor, divide = scaling(s.scale)
        op = "/" if divide else "*"
        items.append(f"N{i}: (r{i} {op} {_lit(factor)}) + {_lit(s.offset)}")
    lines.append("    return {" + ", ".join(items) + "}")
    fn: DecodeFn = _compile(lines, scope, "decode")
    return fn


# ------------------------------------------------------ the table-driven kernel (mypyc)
def kernel_fields(layout: MessageLayout) -> list[codec_kernel.Field]:
    """The `hil.can.codec_kernel.Field` of each application signal of ``layout``."""
    out = []
    for s in layout.signals:
        factor, divide = scaling(s.scale)
        try:
            field = codec_kernel.Field(
                s.name,
                s.shift,
                s.length,
                s.big_endian,
                layout.spec.length,
                s.signed,
                s.scale,
                s.offset,
                factor,
                divide,
                s.minimum,
                s.maximum,
                s.raw_min,
                s.raw_max,
            )
        except ValueError as err:
            raise DbcError(f"message {layout.spec.name}: {err}") from None
        out.append(field)
    return out


def kernel_crc(crc: Profile2Crc) -> codec_kernel.Crc:
    """`Profile2Crc` as a `hil.can.codec_kernel.Crc` (the same tables, as bytes)."""
    return codec_kernel.Crc(crc.constant, b"".join(bytes(t) for t in crc.tables), crc.length)


def kernel_encoder(layout: MessageLayout) -> codec_kernel.Encoder:
    """The kernel's encoder of ``layout`` (a fast path: see `hil.can.codec_kernel`)."""
    crc = None if layout.crc is None else kernel_crc(layout.crc)
    return codec_kernel.Encoder(kernel_fields(layout), layout.spec.length, crc)


def kernel_decoder(layout: MessageLayout) -> codec_kernel.Decoder:
    """The kernel's decoder of ``layout`` (`decode_values`, table-driven)."""
    return codec_kernel.Decoder(kernel_fields(layout))


__all__ = [
    "CrcFn",
    "DecodeFn",
    "EncodeFn",
    "compile_crc",
    "compile_decoder",
    "compile_encoder",
    "decode_values",
    "encode_values",
    "kernel_crc",
    "kernel_decoder",
    "kernel_encoder",
    "kernel_fields",
    "scaling",
]
