"""The codec kernel is bit for bit the readable codec (hil.can.codegen), and only a fast path.

tests/hil/test_native.py runs this file again with the other form of the kernel (compiled
or pure), so both are checked.
"""

from __future__ import annotations

import dataclasses
import random

import numpy as np
import pytest
from cantools.database.can import Database

from hil.can import codec_kernel
from hil.can.codegen import (
    decode_values,
    encode_values,
    kernel_crc,
    kernel_decoder,
    kernel_encoder,
)
from hil.can.database import load_dbc
from hil.can.e2e import reference_crc
from hil.can.layout import MessageLayout
from hil.can.packer import Packer
from hil.can.parser import Parser
from hil.native import is_compiled

from .codec_cases import WIDE_DBC, message_layouts, random_values, same


@pytest.fixture
def layouts(valves_db: Database, sensors_db: Database, minimal_db: Database) -> list[MessageLayout]:
    """Every message of every DBC, and each again without E2E protection (no counter, no CRC:
    every DBC message of the rig is protected). ``wide.dbc``: what the rig's DBCs do not have
    (33..64-bit signals of both byte orders, 0-, 1- and 64-byte frames, a negative scale)."""
    out = message_layouts(valves_db, sensors_db, minimal_db, load_dbc(WIDE_DBC))
    assert any(lay.has_big_endian for lay in out)  # the Motorola path is exercised
    assert max(s.length for lay in out for s in lay.signals) == 64
    assert {0, 1, 64} <= {lay.spec.length for lay in out}
    return out + [dataclasses.replace(lay, crc=None) for lay in out if lay.crc is not None]


def test_encoder_is_the_readable_form(layouts: list[MessageLayout]) -> None:
    rng = random.Random(7)
    n_none = n_payload = 0
    for lay in layouts:
        enc = kernel_encoder(lay)
        for _ in range(400):
            values = random_values(rng, lay)
            counter = rng.randrange(16)
            want = encode_values(lay, values, counter)
            got = enc.encode(values, counter)
            assert got == want, (lay.spec.name, values)
            assert got is None or type(got) is bytearray
            n_none += got is None
            n_payload += got is not None
    assert n_none > 0 and n_payload > 1000  # both outcomes were tried


def test_encoder_leaves_everything_else_to_the_slow_path(layouts: list[MessageLayout]) -> None:
    """Not a plain value: None, never a raise or a payload the readable form would not give."""
    lay = next(lay for lay in layouts if lay.crc is not None and lay.signals)
    enc = kernel_encoder(lay)
    base: dict[str, object] = {s.name: s.minimum for s in lay.signals}
    assert enc.encode(base, 3) == encode_values(lay, base, 3)  # type: ignore[arg-type]
    first = lay.signals[0].name
    odd: list[object] = ["1", None, np.int64(0), 10**400, -(10**30), object(), b"\x00"]
    for value in odd:
        assert enc.encode({**base, first: value}, 3) is None, value
    missing = dict(base)
    del missing[first]
    assert enc.encode(missing, 3) is None
    for counter in (-1, 256, 10**30):
        assert enc.encode(base, counter) is None
    # numpy floats are floats: the fast path takes them, with the readable form's result
    as_np = {s.name: np.float64(s.minimum) for s in lay.signals}
    assert enc.encode(as_np, 5) == encode_values(lay, as_np, 5)  # type: ignore[arg-type]


def test_decoder_is_the_readable_form(layouts: list[MessageLayout]) -> None:
    rng = random.Random(11)
    n_none = 0
    for lay in layouts:
        dec = kernel_decoder(lay)
        for _ in range(400):
            data = bytes(rng.randrange(256) for _ in range(lay.spec.length))
            want = decode_values(lay, data)
            got = dec.decode(bytearray(data) if rng.random() < 0.5 else data)
            assert same(got, want), (lay.spec.name, data.hex())
            n_none += got is None
        # in-range payloads as the packer makes them decode to dicts (the middle of each
        # range: in wide.dbc some limits lie beyond their fields, and do not encode)
        middle = {s.name: (s.minimum + s.maximum) / 2 for s in lay.signals}
        payload = encode_values(lay, middle, 0)
        assert payload is not None and dec.decode(payload) is not None
    assert n_none > 0  # out-of-range raw values were tried


def test_decoder_needs_the_whole_payload(layouts: list[MessageLayout]) -> None:
    lay = next(lay for lay in layouts if lay.signals)
    with pytest.raises(IndexError):
        kernel_decoder(lay).decode(b"")


def test_crc_is_the_table_crc_and_cantools(layouts: list[MessageLayout]) -> None:
    rng = random.Random(5)
    n = 0
    for lay in layouts:
        if lay.crc is None:
            continue
        crc = kernel_crc(lay.crc)
        for _ in range(100):
            data = bytes(rng.randrange(256) for _ in range(lay.spec.length))
            assert crc.crc(bytearray(data)) == lay.crc(data) == reference_crc(data, lay.crc.data_id)
            n += 1
    assert n > 0


def test_crc_refuses_tables_of_another_length() -> None:
    with pytest.raises(ValueError, match="CRC tables of 10 bytes for a 3-byte payload"):
        codec_kernel.Crc(0, bytes(10), 3)


def test_round_half_even_is_round() -> None:
    rng = random.Random(13)
    xs = [0.5, 1.5, 2.5, -0.5, -1.5, -2.5, 0.49999999999999994, -0.49999999999999994, 0.0, -0.0]
    xs += [2.0**52 + 1, 2.0**53, -(2.0**60), 1e300, -1e300, 4503599627370495.5]
    xs += [rng.uniform(-1e6, 1e6) for _ in range(2000)]
    xs += [rng.randint(-(10**6), 10**6) + 0.5 for _ in range(500)]
    for x in xs:
        got = codec_kernel.round_half_even(x)
        assert got == round(x) and type(got) is int, x


def test_the_kernel_counts_the_e2e_counter_as_the_packer_does() -> None:
    from hil.can import e2e, parser

    assert codec_kernel.COUNTER_MODULO == e2e.COUNTER_MODULO
    assert parser.FrameResult is codec_kernel.FrameResult  # one enum, re-exported
    assert parser.MessageState is codec_kernel.MessageState


def test_a_state_without_a_payload_is_bad_dlc(layouts: list[MessageLayout]) -> None:
    lay = next(lay for lay in layouts if lay.crc is not None)
    st = codec_kernel.MessageState("X", 10, lay.spec.length, 1, kernel_decoder(lay), None)
    assert st.update(None, 0) is codec_kernel.FrameResult.BAD_DLC
    assert not st.valid and st.last_failure is codec_kernel.FrameResult.BAD_DLC
    assert st.last_t_ns is None and st.counts[codec_kernel.FrameResult.BAD_DLC] == 1


def test_fields_stay_inside_the_payload() -> None:
    with pytest.raises(ValueError, match="signal A: bits outside the 2-byte payload"):
        codec_kernel.Field("A", 10, 8, False, 2, False, 1.0, 0.0, 1.0, False, 0.0, 255.0, 0, 255)
    with pytest.raises(ValueError, match="signal A: 0 bits at bit 0"):
        codec_kernel.Field("A", 0, 0, False, 2, False, 1.0, 0.0, 1.0, False, 0.0, 0.0, 0, 0)


def test_packer_and_parser_use_the_kernel_where_it_is_compiled(valves_db: Database) -> None:
    """Compiled: the kernel's encoder, decoder and CRC; interpreted: codegen's functions."""
    compiled = is_compiled(codec_kernel)
    packer = Packer(valves_db)
    assert all((tx.fast is not None) == compiled for tx in packer._tx.values())
    parser = Parser(valves_db, ["VALVE_CMD_1"])
    st = parser.state("VALVE_CMD_1")
    assert (type(st.decoder) is codec_kernel.Decoder) == compiled
    assert (type(st.crc) is codec_kernel.Crc) == compiled
