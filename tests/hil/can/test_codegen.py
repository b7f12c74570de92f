"""The compiled codec functions are bit for bit their readable forms (hil.can.codegen)."""

from __future__ import annotations

import math
import random

import pytest
from cantools.database.can import Database

from hil.can.codegen import (
    compile_crc,
    compile_decoder,
    compile_encoder,
    decode_values,
    encode_values,
)
from hil.can.database import load_dbc
from hil.can.e2e import reference_crc
from hil.can.layout import MessageLayout, message_layout
from hil.errors import DbcError

from .codec_cases import WIDE_DBC, message_layouts, random_values, same


def test_encoder_is_the_readable_form(
    valves_db: Database, sensors_db: Database, minimal_db: Database
) -> None:
    rng = random.Random(7)
    layouts = message_layouts(valves_db, sensors_db, minimal_db, load_dbc(WIDE_DBC))
    assert any(lay.has_big_endian for lay in layouts)  # the Motorola path is exercised
    n_none = 0
    for lay in layouts:
        fast = compile_encoder(lay)
        for _ in range(400):
            values = random_values(rng, lay)
            counter = rng.randrange(16)
            want = encode_values(lay, values, counter)
            got = fast(values, counter)
            assert got == want, (lay.spec.name, values)
            n_none += got is None
    assert n_none > 0  # out-of-range values were tried


def test_decoder_is_the_readable_form(
    valves_db: Database, sensors_db: Database, minimal_db: Database
) -> None:
    rng = random.Random(11)
    n_none = 0
    for lay in message_layouts(valves_db, sensors_db, minimal_db, load_dbc(WIDE_DBC)):
        fast = compile_decoder(lay)
        for _ in range(400):
            data = bytes(rng.randrange(256) for _ in range(lay.spec.length))
            want = decode_values(lay, data)
            got = fast(bytearray(data) if rng.random() < 0.5 else data)
            assert same(got, want), (lay.spec.name, data.hex())
            n_none += got is None
        # in-range payloads as the packer makes them decode to dicts (mid-range: some of
        # wide.dbc's limits lie beyond their fields and do not encode)
        values = {s.name: (s.minimum + s.maximum) / 2 for s in lay.signals}
        payload = encode_values(lay, values, 0)
        assert payload is not None
        assert fast(payload) is not None
    assert n_none > 0  # out-of-range raw values were tried


def test_decoder_matches_cantools(
    valves_db: Database, sensors_db: Database, minimal_db: Database
) -> None:
    rng = random.Random(3)
    for db in (valves_db, sensors_db, minimal_db):
        for m in db.messages:
            lay = message_layout(db, m)
            fast = compile_decoder(lay)
            for _ in range(50):
                values = random_values(rng, lay)
                values = {
                    k: v if s.minimum <= v <= s.maximum else s.minimum
                    for (k, v), s in zip(values.items(), lay.signals, strict=True)
                }
                payload = encode_values(lay, values, 0)
                assert payload is not None
                got = fast(payload)
                ref = m.decode(bytes(payload), decode_choices=False)
                assert got is not None and isinstance(ref, dict)
                for s in lay.signals:
                    assert got[s.name] == pytest.approx(ref[s.name], rel=1e-12, abs=1e-12)


def test_crc_is_the_table_crc_and_cantools(valves_db: Database, sensors_db: Database) -> None:
    rng = random.Random(5)
    for lay in message_layouts(valves_db, sensors_db):
        if lay.crc is None:
            continue
        fast = compile_crc(lay.crc)
        for _ in range(100):
            data = bytes(rng.randrange(256) for _ in range(lay.spec.length))
            assert fast(data) == lay.crc(data) == reference_crc(data, lay.crc.data_id)


def test_non_finite_numbers_are_not_compiled(minimal_db: Database) -> None:
    lay = message_layout(minimal_db, minimal_db.get_message_by_name("CMD"))
    sig = lay.signals[0]
    bad = MessageLayout(
        spec=lay.spec,
        signals=(
            type(sig)(**{**{f: getattr(sig, f) for f in sig.__slots__}, "maximum": math.inf}),
        ),
        has_big_endian=False,
        crc=lay.crc,
    )
    with pytest.raises(DbcError, match="non-finite DBC number inf"):
        compile_encoder(bad)
