"""fastdecode: records byte-identical to cantools' decode + json.dumps, on every DBC message."""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Any

import pytest

from hil.can.database import shipped_files
from hil.logs.dbcs import FrameDecoder, load_dbc, load_dbc_text
from hil.logs.fastdecode import compile_message

from .conftest import SENSORS_DBC, VALVES_DBC

#: Signals of every kind the compiler handles: Motorola signed, negative and fractional
#: scales, offsets, an integer scale (cantools keeps it int), a value table (ignored, as
#: ``decode_choices=False``), a 29-bit identifier, 64-bit fields.
TRICKY_DBC = """VERSION ""
NS_ :
BS_:
BU_: A B
BO_ 2147484177 TRICKY: 8 A
 SG_ BigSigned : 7|12@0- (0.5,-3) [-1000|1000] "" B
 SG_ NegScale : 11|10@0+ (-0.25,100) [-200|200] "" B
 SG_ IntScale : 24|6@1+ (3,-7) [-7|200] "" B
 SG_ Table : 30|2@1+ (1,0) [0|3] "" B
 SG_ Little : 32|16@1- (0.001,0.5) [-40|40] "" B
 SG_ Top : 48|16@1+ (1.0,0.0) [0|65535] "" B
BO_ 17 WIDE: 8 A
 SG_ All : 0|64@1+ (1,0) [0|0] "" B
BO_ 18 WIDE_BE: 8 A
 SG_ AllBe : 7|64@0- (2.5,0) [0|0] "" B
VAL_ 2147484177 Table 0 "off" 1 "on" 2 "err" 3 "na" ;
"""

UNSUPPORTED_DBC = """VERSION ""
NS_ :
BS_:
BU_: A B
BO_ 32 FLOATY: 4 A
 SG_ F : 0|32@1- (1,0) [0|0] "" B
BO_ 33 MUX: 2 A
 SG_ Sel M : 0|8@1+ (1,0) [0|1] "" B
 SG_ X m0 : 8|8@1+ (1,0) [0|255] "" B
 SG_ Y m1 : 8|8@1+ (1,0) [0|255] "" B
SIG_VALTYPE_ 32 F : 1;
"""


def _databases() -> list[tuple[str, Any]]:
    dbs = [(p.name, load_dbc(p)) for p in [*shipped_files(), VALVES_DBC, SENSORS_DBC]]
    return [*dbs, ("tricky", load_dbc_text("tricky", TRICKY_DBC))]


def _reference(db: Any, msg: Any, bus: str, t_ns: int, data: bytes) -> bytes:
    """The writer's former path: `FrameDecoder.decode`, then json.dumps of the record."""
    decoded = FrameDecoder([(bus, db)]).decode(bus, msg.frame_id, msg.is_extended_frame, data)
    assert decoded is not None
    body = {"t_ns": t_ns, "bus": bus, **decoded.signals}
    return json.dumps(body, separators=(",", ":"), allow_nan=False).encode()


def _payloads(length: int, rnd: random.Random, n: int) -> list[bytes]:
    edge = [bytes(length), b"\xff" * length, bytes([0x80] * length), bytes([0x7F] * length)]
    return edge + [rnd.randbytes(length) for _ in range(n)]


@pytest.mark.parametrize("name, db", _databases(), ids=lambda v: v if isinstance(v, str) else "")
def test_identical_to_cantools_on_every_message(name: str, db: Any) -> None:
    rnd = random.Random(name)
    for msg in db.messages:
        fn = compile_message(msg, "valves")
        assert fn is not None, msg.name
        for data in _payloads(msg.length, rnd, 300):
            t_ns = rnd.randrange(1 << 63)
            assert fn(t_ns, data) == _reference(db, msg, "valves", t_ns, data), (msg.name, data)


def test_integer_conversions_stay_integers() -> None:
    db = load_dbc_text("tricky", TRICKY_DBC)
    fn = compile_message(db.get_message_by_name("TRICKY"), "b")
    assert fn is not None
    record = fn(1, bytes(range(8)))
    assert record is not None
    values = json.loads(record)
    assert isinstance(values["IntScale"], int) and isinstance(values["Table"], int)
    assert isinstance(values["Top"], int)  # (1.0, 0.0) is cantools' identity: the raw int
    assert isinstance(values["BigSigned"], float) and isinstance(values["Little"], float)


def test_other_lengths_and_unsupported_messages_fall_back() -> None:
    db = load_dbc(VALVES_DBC)
    fn = compile_message(db.get_message_by_name("VALVE_CMD"), "valves")
    assert fn is not None
    assert fn(1, b"\x01\x02\x03") is None and fn(1, b"\x01\x02\x03\x04\x05") is None
    odd = load_dbc_text("unsupported", UNSUPPORTED_DBC)
    assert compile_message(odd.get_message_by_name("FLOATY"), "b") is None
    assert compile_message(odd.get_message_by_name("MUX"), "b") is None


def test_bus_name_is_json_escaped(tmp_path: Path) -> None:
    db = load_dbc(VALVES_DBC)
    msg = db.get_message_by_name("VALVE_STATUS")
    fn = compile_message(msg, 'a"b%c')
    assert fn is not None
    assert fn(3, b"\x01\x02") == _reference(db, msg, 'a"b%c', 3, b"\x01\x02")
