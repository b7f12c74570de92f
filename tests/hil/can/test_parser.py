"""Classification, decoding and validity of received frames (hil/can/parser.py)."""

from __future__ import annotations

import time

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.can.e2e import Profile2Crc
from hil.can.packer import Packer
from hil.can.parser import FrameResult, Parser
from hil.errors import DbcError

MS = 1_000_000
CMD = {"SpoolSetpoint": 12.34, "Enable": 1, "Mode": 1}
POS = {"Position": 0.123456, "Velocity": -0.25, "Status": 0}


def app_signals(m):
    return [s for s in m.signals if s.name not in ("CRC", "Counter")]


def feed(parser, packer, name, values, t0_ns, n, period_ns=2 * MS):
    out = []
    for k in range(n):
        t = t0_ns + k * period_ns
        out.append(parser.update(packer.pack(name, values, t), t))
    return out


@pytest.fixture(scope="module")
def packers(buses):
    return {bus: Packer(db) for bus, db in buses.items()}


@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_round_trip_of_every_message_over_its_range(buses, packers, data):
    bus = data.draw(st.sampled_from(sorted(buses)))
    db = buses[bus]
    m = data.draw(st.sampled_from(db.messages))
    packer, parser = packers[bus], Parser(db, [m.name], debounce=1)
    values = {
        s.name: data.draw(st.floats(s.minimum, s.maximum))
        if s.scale != 1
        else float(data.draw(st.integers(int(s.minimum), int(s.maximum))))
        for s in app_signals(m)
    }
    assert parser.update(packer.pack(m.name, values, 0), 0) is FrameResult.OK
    got = parser.values(m.name)
    assert got is not None and set(got) == set(values)
    for s in app_signals(m):
        assert got[s.name] == pytest.approx(values[s.name], abs=s.scale / 2 * (1 + 1e-9))
        assert s.minimum <= got[s.name] <= s.maximum


def test_decoding_gives_the_decimal_value(sensors_db):
    packer, parser = Packer(sensors_db), Parser(sensors_db, ["POS_1"], debounce=1)
    parser.update(packer.pack("POS_1", {**POS, "Position": 0.2}, 0), 0)
    assert parser.values("POS_1") == {"Status": 0.0, "Position": 0.2, "Velocity": -0.25}


@pytest.fixture(scope="module")
def protected_frames(buses):
    frames = []
    for db in buses.values():
        packer = Packer(db)
        for m in db.messages:
            values = {s.name: float(s.maximum) for s in app_signals(m)}
            frames.append((db, m.name, packer.pack(m.name, values, 0)))
    return frames


def test_every_single_bit_flip_is_detected(protected_frames):
    for db, name, good in protected_frames:
        for bit in range(8 * len(good.data)):
            parser = Parser(db, [name], debounce=1)
            bad = bytearray(good.data)
            bad[bit // 8] ^= 1 << (bit % 8)
            msg = can.Message(arbitration_id=good.arbitration_id, data=bad, is_extended_id=False)
            result = parser.update(msg, 0)
            assert result is FrameResult.CRC, (name, bit, result)
            assert parser.values(name) is None


def test_dlc_errors_and_unknown_ids_never_raise(protected_frames):
    for db, name, good in protected_frames:
        parser = Parser(db, [name], debounce=1)
        for n in range(0, 9):
            if n == len(good.data):
                continue
            data = (bytes(good.data) + bytes(8))[:n]
            msg = can.Message(arbitration_id=good.arbitration_id, data=data, is_extended_id=False)
            assert parser.update(msg, 0) is FrameResult.BAD_DLC
        assert parser.state(name).counts[FrameResult.BAD_DLC] == 8
        other = can.Message(arbitration_id=0x7FF, data=bytes(good.data), is_extended_id=False)
        ext = can.Message(arbitration_id=good.arbitration_id, data=good.data, is_extended_id=True)
        remote = can.Message(arbitration_id=good.arbitration_id, is_remote_frame=True, dlc=2)
        error = can.Message(arbitration_id=good.arbitration_id, is_error_frame=True)
        for msg in (other, ext, remote, error):
            assert parser.update(msg, 0) is FrameResult.UNKNOWN_ID
        assert parser.unknown_count == 4
        assert parser.update(good, 0) is FrameResult.OK


def test_an_fd_frame_is_not_a_tracked_message_on_a_classic_node(protected_frames):
    """With ``accept_fd=False`` (a node configured for classic CAN) a CAN FD frame with a
    tracked ID and a payload that passes every check is UNKNOWN_ID and changes nothing; the
    default accepts it, as a CAN FD controller does."""
    for db, name, good in protected_frames:
        fd = can.Message(
            arbitration_id=good.arbitration_id, data=good.data, is_extended_id=False, is_fd=True
        )
        classic = Parser(db, [name], debounce=1, accept_fd=False)
        assert classic.update(fd, 0) is FrameResult.UNKNOWN_ID
        assert classic.unknown_count == 1 and classic.values(name) is None
        assert classic.update(good, 0) is FrameResult.OK
        assert Parser(db, [name], debounce=1).update(fd, 0) is FrameResult.OK


def test_payload_of_another_message_is_a_crc_failure(valves_db):
    """Same layout, other data ID: a frame on the wrong ID (masquerade) is rejected."""
    packer, parser = Packer(valves_db), Parser(valves_db, ["VALVE_CMD_2"], debounce=1)
    frame = packer.pack("VALVE_CMD_1", CMD, 0)
    frame.arbitration_id = 0x102
    assert parser.update(frame, 0) is FrameResult.CRC


def test_repeated_skipped_and_recovered_counters(valves_db):
    packer, parser = Packer(valves_db), Parser(valves_db, ["VALVE_CMD_1"], debounce=3)
    first = packer.pack("VALVE_CMD_1", CMD, 0)
    assert parser.update(first, 0) is FrameResult.OK
    assert parser.update(first, 1 * MS) is FrameResult.COUNTER_REPEATED
    packer.pack("VALVE_CMD_1", CMD, 2 * MS)  # lost on the bus
    skipped = packer.pack("VALVE_CMD_1", CMD, 3 * MS)
    assert parser.update(skipped, 3 * MS) is FrameResult.COUNTER_SKIPPED
    st_ = parser.state("VALVE_CMD_1")
    assert st_.last_failure is FrameResult.COUNTER_SKIPPED and not st_.valid
    # resynchronised on the skipped frame's counter: the next ones are OK
    assert feed(parser, packer, "VALVE_CMD_1", CMD, 4 * MS, 2, MS) == [FrameResult.OK] * 2
    assert not parser.valid and parser.values("VALVE_CMD_1") is None  # 2 < debounce
    assert feed(parser, packer, "VALVE_CMD_1", CMD, 6 * MS, 1) == [FrameResult.OK]
    assert parser.valid and parser.values("VALVE_CMD_1") == CMD
    counts = st_.counts
    assert (counts[FrameResult.OK], counts[FrameResult.COUNTER_REPEATED]) == (4, 1)
    assert (counts[FrameResult.COUNTER_SKIPPED], counts[FrameResult.TIMEOUT]) == (1, 0)


def test_stuck_sender_never_becomes_valid(valves_db):
    """Repeated frames are no fresh data: the message times out, and stays invalid."""
    packer, parser = Packer(valves_db), Parser(valves_db, ["VALVE_CMD_1"], debounce=2)
    frame = packer.pack("VALVE_CMD_1", CMD, 0)
    results = [parser.update(frame, k * 2 * MS) for k in range(20)]
    assert FrameResult.COUNTER_REPEATED in results and not parser.valid
    assert parser.state("VALVE_CMD_1").counts[FrameResult.TIMEOUT] >= 1


def test_counter_wraps_from_15_to_0(valves_db):
    packer, parser = Packer(valves_db), Parser(valves_db, ["VALVE_CMD_1"], debounce=1)
    results = feed(parser, packer, "VALVE_CMD_1", CMD, 0, 40)
    assert results == [FrameResult.OK] * 40


def test_stale_messages_time_out_and_need_debounce_again(sensors_db):
    packer = Packer(sensors_db)
    parser = Parser(sensors_db, ["POS_1", "ESTOP"], debounce=2)
    assert not parser.check(0)  # nothing received yet
    feed(parser, packer, "POS_1", POS, 0, 2)
    feed(parser, packer, "ESTOP", {"StopRequest": 0}, 0, 2, MS)
    assert parser.check(4 * MS) and parser.valid
    # POS_1: 2 ms cycle, timeout 2.5 x 2 ms = 5 ms after its last OK frame at 2 ms
    assert parser.check(7 * MS)
    assert not parser.check(7 * MS + 1)
    st_ = parser.state("POS_1")
    assert st_.last_failure is FrameResult.TIMEOUT and st_.counts[FrameResult.TIMEOUT] == 1
    assert parser.values("POS_1") is None and parser.invalid_names() == ["POS_1"]
    assert not parser.check(9 * MS) and st_.counts[FrameResult.TIMEOUT] == 1  # counted once
    # after a timeout any counter is accepted; validity needs `debounce` good frames again
    packer.pack("POS_1", POS, 0)
    assert feed(parser, packer, "POS_1", POS, 20 * MS, 1) == [FrameResult.OK]
    assert not parser.state("POS_1").valid
    assert feed(parser, packer, "POS_1", POS, 22 * MS, 1) == [FrameResult.OK]
    assert parser.state("POS_1").valid and parser.state("ESTOP").valid


def test_check_times_out_every_message_even_after_an_invalid_one(sensors_db):
    packer, parser = Packer(sensors_db), Parser(sensors_db, ["POS_1", "ESTOP"], debounce=1)
    parser.update(packer.pack("ESTOP", {"StopRequest": 0}, 0), 0)  # POS_1 (first) never heard
    assert parser.state("ESTOP").valid
    assert not parser.check(10**9)
    st_ = parser.state("ESTOP")
    assert not st_.valid and st_.counts[FrameResult.TIMEOUT] == 1
    assert parser.values("ESTOP") is None


def test_a_frame_exactly_at_the_timeout_is_still_in_time(sensors_db):
    packer, parser = Packer(sensors_db), Parser(sensors_db, ["POS_1"], debounce=1)
    timeout = parser.state("POS_1").timeout_ns
    feed(parser, packer, "POS_1", POS, 0, 1)
    assert feed(parser, packer, "POS_1", POS, timeout, 1) == [FrameResult.OK]
    assert parser.state("POS_1").counts[FrameResult.TIMEOUT] == 0
    assert feed(parser, packer, "POS_1", POS, 2 * timeout + 1, 1) == [FrameResult.OK]
    assert parser.state("POS_1").counts[FrameResult.TIMEOUT] == 1


def test_payload_types_and_integer_times(sensors_db):
    """Other payload types are read as bytes (or BAD_DLC); numpy ints are times; floats not."""
    packer, parser = Packer(sensors_db), Parser(sensors_db, ["POS_1"], debounce=1)
    for k, wrap in enumerate((bytes, memoryview, list, tuple)):
        msg = packer.pack("POS_1", POS, 0)
        msg.data = wrap(msg.data)
        assert parser.update(msg, np.int64(k * MS)) is FrameResult.OK, wrap  # type: ignore[arg-type]
    assert parser.check(np.int64(4 * MS))  # type: ignore[arg-type]
    assert parser.state("POS_1").last_t_ns == 3 * MS
    for bad in ([1, 2, 300, 4, 5, 6, 7], ["a"] * 7, object()):
        msg = packer.pack("POS_1", POS, 0)
        msg.data = bad  # type: ignore[assignment]
        assert parser.update(msg, 5 * MS) is FrameResult.BAD_DLC
    with pytest.raises(TypeError):
        parser.update(packer.pack("POS_1", POS, 0), 6e6)  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        parser.check(6e6)  # type: ignore[arg-type]


def test_late_frame_counts_as_timeout_even_without_check(sensors_db):
    packer, parser = Packer(sensors_db), Parser(sensors_db, ["POS_1"], debounce=1)
    feed(parser, packer, "POS_1", POS, 0, 1)
    packer.pack("POS_1", POS, 0)  # a lost frame: the counter jumps, but after a timeout
    assert feed(parser, packer, "POS_1", POS, 50 * MS, 1) == [FrameResult.OK]
    assert parser.state("POS_1").counts[FrameResult.TIMEOUT] == 1


def test_timeouts_from_loop_period_and_overrides(sensors_db):
    parser = Parser(
        sensors_db, ["POS_1", "PRES_1", "ESTOP"], loop_period_s=0.004, timeouts_s={"PRES_1": 0.1}
    )
    assert parser.state("POS_1").timeout_ns == 10 * MS  # 2.5 x the 4 ms loop period
    assert parser.state("PRES_1").timeout_ns == 100 * MS
    assert parser.state("ESTOP").timeout_ns == 25 * MS  # not loop-synchronous: 2.5 x 10 ms


def test_out_of_range_frame_is_rejected(valves_db):
    """A correctly protected frame carrying 200 % spool is not stored."""
    parser = Parser(valves_db, ["VALVE_CMD_1"], debounce=1)
    data = bytearray(4)
    data[1] = 0x00 | 1 << 4 | 1 << 5  # counter 0, Enable 1, Mode 1
    data[2:4] = (20000).to_bytes(2, "little", signed=True)
    data[0] = Profile2Crc(4, 0x11)(data)
    msg = can.Message(arbitration_id=0x101, data=data, is_extended_id=False)
    assert parser.update(msg, 0) is FrameResult.OUT_OF_RANGE
    assert parser.values("VALVE_CMD_1") is None
    assert parser.state("VALVE_CMD_1").counts[FrameResult.OUT_OF_RANGE] == 1


def test_constructor_rejects_bad_arguments(valves_db):
    with pytest.raises(DbcError, match="unknown message 'POS_1'"):
        Parser(valves_db, ["POS_1"])
    for bad in (0, 2.0, True):
        with pytest.raises(DbcError, match="debounce must be an int >= 1"):
            Parser(valves_db, ["ESTOP"], debounce=bad)  # type: ignore[arg-type]
    with pytest.raises(DbcError, match="untracked message 'VALVE_CMD_2'"):
        Parser(valves_db, ["ESTOP"], timeouts_s={"VALVE_CMD_2": 1.0})


def test_parser_and_packer_never_read_a_clock(valves_db, monkeypatch):
    def clock():
        raise AssertionError("clock read")

    packer, parser = Packer(valves_db), Parser(valves_db, ["VALVE_CMD_1"])
    for name in ("time", "monotonic", "monotonic_ns", "perf_counter", "perf_counter_ns", "time_ns"):
        monkeypatch.setattr(time, name, clock)
    for k in range(5):
        parser.update(packer.pack("VALVE_CMD_1", CMD, k * 2 * MS), k * 2 * MS)
        parser.check(k * 2 * MS)
    assert parser.valid
