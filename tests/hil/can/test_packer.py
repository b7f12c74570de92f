"""Packing physical values into E2E protected frames (hil/can/packer.py)."""

from __future__ import annotations

import math

import pytest
from cantools.autosar.end_to_end import check_profile2_crc
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.can.database import frame_spec
from hil.can.packer import Packer
from hil.errors import EncodeError

CMD = {"SpoolSetpoint": 12.34, "Enable": 1, "Mode": 1}


def test_frame_fields_and_cantools_decode(valves_db):
    msg = Packer(valves_db).pack("VALVE_CMD_3", CMD, 1_500_000_000)
    assert (msg.arbitration_id, msg.is_extended_id, msg.dlc, msg.is_fd) == (0x103, False, 4, False)
    assert msg.timestamp == pytest.approx(1.5)
    decoded = valves_db.decode_message(0x103, bytes(msg.data), decode_choices=False)
    assert decoded == {"CRC": msg.data[0], "Counter": 0, **CMD}
    assert check_profile2_crc(bytes(msg.data), 0x13)


def test_counter_runs_modulo_16_per_message(valves_db):
    p = Packer(valves_db)
    counters = [p.pack("VALVE_CMD_1", CMD, k).data[1] & 0x0F for k in range(35)]
    assert counters == [k % 16 for k in range(35)]
    assert p.pack("VALVE_CMD_2", CMD, 0).data[1] & 0x0F == 0  # own counter per message
    assert p.counter("VALVE_CMD_1") == 35 % 16


def test_fd_frames(valves_db):
    msg = Packer(valves_db, fd=True).pack("ESTOP", {"StopRequest": 1}, 0)
    assert msg.is_fd and msg.bitrate_switch and msg.dlc == 2


@pytest.fixture(scope="module")
def packers(buses):
    return {bus: Packer(db) for bus, db in buses.items()}


@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_every_message_matches_cantools_over_its_range(buses, packers, data):
    bus = data.draw(st.sampled_from(sorted(buses)))
    db = buses[bus]
    m = data.draw(st.sampled_from(db.messages))
    values = {
        s.name: data.draw(st.floats(s.minimum, s.maximum))
        if s.scale != 1
        else float(data.draw(st.integers(int(s.minimum), int(s.maximum))))
        for s in m.signals
        if s.name not in ("CRC", "Counter")
    }
    frame = packers[bus].pack(m.name, values, 0)
    decoded = m.decode(bytes(frame.data), decode_choices=False, scaling=True)
    for name, v in values.items():
        s = m.get_signal_by_name(name)
        assert decoded[name] == pytest.approx(v, abs=s.scale / 2 * (1 + 1e-9))
    assert check_profile2_crc(bytes(frame.data), frame_spec(db, m).e2e_data_id)


@settings(max_examples=100, deadline=None)
@given(
    level=st.floats(-100, 100),
    temperature=st.floats(-40, 150),
    flag=st.integers(0, 1),
)
def test_big_endian_and_offset_signals_match_cantools(minimal_db, level, temperature, flag):
    p = Packer(minimal_db)
    status = minimal_db.get_message_by_name("STATUS")
    frame = p.pack("STATUS", {"Temperature": temperature, "Flag": flag}, 0)
    ref = status.encode(
        {"CRC": 0, "Counter": 0, "Temperature": temperature, "Flag": flag}, strict=False
    )
    assert frame.data[1:] == ref[1:]
    cmd = minimal_db.get_message_by_name("CMD")
    frame = p.pack("CMD", {"Level": level}, 0)
    assert cmd.decode(bytes(frame.data))["Level"] == pytest.approx(level, abs=0.005 + 1e-12)


@pytest.mark.parametrize(
    ("values", "match"),
    [
        (
            {**CMD, "SpoolSetpoint": 100.5},
            r"VALVE_CMD_1: signal SpoolSetpoint = 100.5 % is "
            r"outside \[-100, 100\] %",
        ),
        ({**CMD, "SpoolSetpoint": -101.0}, r"SpoolSetpoint = -101.0 %"),
        ({**CMD, "SpoolSetpoint": math.nan}, r"SpoolSetpoint = nan %"),
        ({**CMD, "SpoolSetpoint": math.inf}, r"SpoolSetpoint = inf %"),
        ({**CMD, "Mode": 3}, r"signal Mode = 3 is outside \[0, 2\]$"),
        ({"SpoolSetpoint": 1.0, "Enable": 1}, "missing value for signal Mode"),
        ({**CMD, "Speed": 1.0}, "signal Speed is unknown"),
        ({**CMD, "Counter": 3}, "signal Counter is filled by the packer"),
        ({**CMD, "Mode": "HOLD"}, "non-numeric value"),
    ],
)
def test_bad_values_raise_encode_error_naming_them(valves_db, values, match):
    p = Packer(valves_db)
    with pytest.raises(EncodeError, match=match):
        p.pack("VALVE_CMD_1", values, 0)
    assert p.counter("VALVE_CMD_1") == 0  # a rejected frame does not consume a counter


def test_unknown_message(valves_db):
    with pytest.raises(EncodeError, match="unknown message 'POS_1'"):
        Packer(valves_db).pack("POS_1", {}, 0)


def test_limits_themselves_are_accepted(sensors_db):
    p = Packer(sensors_db)
    for pos, vel in ((8.0, 3.2), (-8.0, -3.2)):
        frame = p.pack("POS_1", {"Position": pos, "Velocity": vel, "Status": 4}, 0)
        d = sensors_db.decode_message(0x201, bytes(frame.data))
        assert d["Position"] == pytest.approx(pos) and d["Velocity"] == pytest.approx(vel)


def test_refresher_repacks_in_place(valves_db):
    p = Packer(valves_db)
    msg = p.pack("ESTOP", {"StopRequest": 0}, 0)
    state = {"StopRequest": 0}
    refresh = p.refresher("ESTOP", lambda: state)
    state["StopRequest"] = 1
    refresh(msg)
    d = valves_db.decode_message(0x010, bytes(msg.data), decode_choices=False)
    assert (d["Counter"], d["StopRequest"]) == (1, 1)
    assert check_profile2_crc(bytes(msg.data), 0x01)
    with pytest.raises(EncodeError, match="unknown message"):
        p.refresher("NOPE", dict)


def test_a_value_whose_raw_does_not_fit_its_bits_is_refused() -> None:
    """A 64-bit signal's float maximum (2**64) rounds past its field: no wrapped payload.

    Every encoder (readable, straight-line, kernel) refuses it, and the packer names it.
    """
    from pathlib import Path

    from hil.can.database import load_dbc

    db = load_dbc(Path(__file__).resolve().parents[2] / "files" / "dbc" / "wide.dbc")
    p = Packer(db)
    top = db.get_message_by_name("U64").signals[0].maximum
    assert top is not None
    with pytest.raises(EncodeError, match=r"signal A = .* encodes to raw 18446744073709551616"):
        p.pack("U64", {"A": top}, 0)
    with pytest.raises(EncodeError, match="which its 64 bits cannot hold"):
        p.pack("U64", {"A": float(top)}, 0)
    assert p.pack("U64", {"A": 2.0**63}, 0).data == bytearray((2**63).to_bytes(8, "little"))
    # limits one raw step beyond a 5-bit field (negative scale): the minimum would wrap to
    # the raw value of the maximum. `hil dbc check` flags such limits; the packer refuses.
    with pytest.raises(EncodeError, match="signal A = -3 encodes to raw 16, which its 5 bits"):
        p.pack("ONE", {"A": -3, "B": 0}, 0)
    assert p.pack("ONE", {"A": 1.25, "B": 0}, 0).data == bytearray([0xF8])


def test_a_frame_not_sent_gives_its_counter_back() -> None:
    from hil.can.database import load_bus
    from hil.can.packer import Packer

    p = Packer(load_bus("valves"))
    values = {"SpoolSetpoint": 0.0, "Enable": 0, "Mode": 0}
    p.pack("VALVE_CMD_1", values, 0)
    before = p.counter("VALVE_CMD_1")
    p.pack("VALVE_CMD_1", values, 1)
    p.not_sent("VALVE_CMD_1")
    assert p.counter("VALVE_CMD_1") == before
    for _ in range(20):  # and around the wrap
        p.pack("VALVE_CMD_1", values, 2)
        c = p.counter("VALVE_CMD_1")
        p.pack("VALVE_CMD_1", values, 3)
        p.not_sent("VALVE_CMD_1")
        assert p.counter("VALVE_CMD_1") == c
