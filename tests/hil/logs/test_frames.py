"""frames: the JSON template gives valid hil.CanFrame records that map back to the message."""

from __future__ import annotations

import json

import can
from hypothesis import given
from hypothesis import strategies as st

from hil.logs import frames


@given(
    ident=st.integers(0, 0x1FFFFFFF),
    data=st.binary(max_size=64),
    flags=st.integers(0, 127),
    t_ns=st.integers(0, 2**63),
    bus=st.sampled_from(["valves", "sensors"]),
    channel=st.text(max_size=8),
)
def test_frame_json_round_trip(
    ident: int, data: bytes, flags: int, t_ns: int, bus: str, channel: str
) -> None:
    if flags & frames.REMOTE:
        data = b""  # a remote frame carries no payload
    record = json.loads(
        frames.frame_json(frames.record_prefix(bus, channel), t_ns, ident, data, flags, len(data))
    )
    assert record["channel"] == channel and record["t_ns"] == t_ns
    msg = frames.frame_from_record(record)
    assert msg.arbitration_id == ident and bytes(msg.data) == data and msg.channel == bus
    assert frames.flags_of(msg) == flags
    assert msg.timestamp == t_ns / 1e9


def test_flags_of_with_rx_override() -> None:
    msg = can.Message(arbitration_id=1, is_extended_id=False, is_rx=True)
    assert frames.flags_of(msg) == 0
    assert frames.flags_of(msg, rx=False) == frames.TX


@given(
    ident=st.integers(0, 0x1FFFFFFF),
    data=st.binary(max_size=64),
    flags=st.integers(-300, 300),
    t_ns=st.integers(0, 2**64 - 1),
    dlc=st.integers(0, 15),
    bus=st.text(max_size=6),
    channel=st.text(max_size=6),
)
def test_frame_template_is_frame_json(
    ident: int, data: bytes, flags: int, t_ns: int, dlc: int, bus: str, channel: str
) -> None:
    prefix = frames.record_prefix(bus, channel)
    template = frames.frame_template(prefix, flags, len(data))
    expected = frames.frame_json(prefix, t_ns, ident, data, flags, dlc)
    assert template % (t_ns, ident, dlc, *data) == expected
