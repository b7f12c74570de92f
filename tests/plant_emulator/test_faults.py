"""Each fault kind alters exactly the frames or values of its window, deterministically."""

from __future__ import annotations

import can
import numpy as np
import pytest

from hil.can.database import load_bus
from hil.can.layout import message_layout
from hil.can.packer import Packer
from hil.can.parser import FrameResult, Parser
from hil.errors import ConfigError
from plant_emulator.faults import (
    FLOOD_DEFAULT_ID,
    NO_END_NS,
    Fault,
    FaultPlan,
    parse_fault,
)

MS = 1_000_000  # ns
PERIOD = 2 * MS
DB = {bus: load_bus(bus) for bus in ("valves", "sensors")}
POS = {"Position": 0.25, "Velocity": 0.5, "Status": 0}


def frames(name: str = "POS_1", n: int = 20, bus: str = "sensors") -> list[can.Message]:
    """``n`` consecutive frames of ``name`` from a fresh packer, one per period."""
    packer = Packer(DB[bus])
    values = POS if name.startswith("POS") else {"StopRequest": 0}
    return [packer.pack(name, values, k * PERIOD) for k in range(n)]


def crc_ok(name: str, msg: can.Message, bus: str = "sensors") -> bool:
    crc = message_layout(DB[bus], DB[bus].get_message_by_name(name)).crc
    assert crc is not None
    return crc.check(msg.data)


def run(
    plan: FaultPlan, msgs: list[can.Message], name: str = "POS_1", bus: str = "sensors"
) -> list[tuple[bytes, ...]]:
    """What goes on the bus at each step: list of tuples of payloads."""
    out = []
    for k, m in enumerate(msgs):
        out.append(tuple(bytes(x.data) for x in plan.tamper(bus, name, m, k * PERIOD)))
    return out


# -- parsing -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("crc:POS_1@0.01-0.02", Fault("crc", "POS_1", 10 * MS, 20 * MS)),
        ("dropout:PRES_2@5", Fault("dropout", "PRES_2", 5_000 * MS, NO_END_NS)),
        ("delay:POS_3=3", Fault("delay", "POS_3", 0, NO_END_NS, 3.0)),
        ("noise:POS_1=0.001", Fault("noise", "POS_1", 0, NO_END_NS, 0.001)),
        ("drift:PRES_2.P1=1e5@1e-3-2", Fault("drift", "PRES_2.P1", MS, 2_000 * MS, 1e5)),
        ("valve_stuck:2", Fault("valve_stuck", "2", 0, NO_END_NS)),
        ("valve_stuck:2=-40@1", Fault("valve_stuck", "2", 1_000 * MS, NO_END_NS, -40.0)),
        ("supply:0.5@1-2", Fault("supply", "", 1_000 * MS, 2_000 * MS, 0.5)),
        ("flood:sensors=2000", Fault("flood", "sensors", 0, NO_END_NS, 2000.0)),
        ("flood:valves.0x001=8000", Fault("flood", "valves.0x001", 0, NO_END_NS, 8000.0)),
        ("estop@3", Fault("estop", "", 3_000 * MS, NO_END_NS)),
    ],
)
def test_parse_fault(text: str, expected: Fault) -> None:
    f = parse_fault(text)
    assert (f.kind, f.target, f.start_ns, f.end_ns, f.value) == (
        expected.kind,
        expected.target,
        expected.start_ns,
        expected.end_ns,
        expected.value,
    )
    assert f.spec == text


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("bogus:POS_1", "unknown kind 'bogus'"),
        ("crc", "needs a target"),
        ("crc:POS_9", "not a frame the emulator sends"),
        ("dropout:VALVE_CMD_1", "not a frame the emulator sends"),
        ("crc:POS_1=3", "takes no value"),
        ("delay:POS_3", "needs a value"),
        ("delay:POS_3=0", "whole number of frames"),
        ("delay:POS_3=1.5", "whole number of frames"),
        ("delay:POS_3=1e300", "whole number of frames 1..10000"),
        ("crc:POS_1@1e300", "window times must be <= 1e+06 s"),
        ("crc:POS_1@1-1e300", "window times must be <= 1e+06 s"),
        ("noise:POS_1.P1=1", "target must be POS_i"),
        ("noise:POS_1=0", "sigma must be > 0"),
        ("drift:PRES_2.P1=nan", "must be finite"),
        ("stuck:5", "leg number 1..4"),
        ("valve_stuck:1=101", "-100..100 %"),
        ("supply:0", "(0, 2]"),
        ("supply:half", "not a number"),
        ("flood:can0=10", "valves or sensors"),
        ("flood:sensors.0x201=10", "0x201 is in the rig's DBCs"),
        ("flood:sensors.0x800=10", "0x000..0x7FF"),
        ("flood:sensors=30000", "(0, 20000]"),
        ("estop:1", "no target"),
        ("status:POS_1", "needs a value"),
        ("status:POS_1=5", "status must be a code 1..4"),
        ("status:PRES_1=4", "status must be a code 1..3"),
        ("status:PRES_1=1.5", "status must be a code 1..3"),
        ("status:VALVE_STATUS_1=1", "target must be POS_i or PRES_i"),
        ("crc:POS_1@2-1", "START < END"),
        ("crc:POS_1@-1", "window must be"),
        ("crc:POS_1@soon", "window must be"),
    ],
)
def test_bad_specs_raise_one_line_config_error_naming_the_spec(text: str, why: str) -> None:
    with pytest.raises(ConfigError) as err:
        FaultPlan.parse([text])
    msg = str(err.value)
    assert f"--fault {text!r}" in msg and why in msg and "\n" not in msg


def test_leg_beyond_the_rig_is_rejected_by_check_legs() -> None:
    FaultPlan.parse(["stuck:2", "crc:POS_2"]).check_legs(2)
    for text in (
        "stuck:3",
        "valve_stuck:4",
        "noise:PRES_3=1",
        "dropout:VALVE_STATUS_3",
        "status:POS_3=1",
    ):
        with pytest.raises(ConfigError, match="the rig has 2 legs"):
            FaultPlan.parse([text]).check_legs(2)


# -- frames --------------------------------------------------------------------------------
def test_no_fault_leaves_every_frame_alone() -> None:
    msgs = frames()
    clean = [(bytes(m.data),) for m in msgs]
    assert run(FaultPlan.parse(["crc:POS_2", "dropout:PRES_1"]), msgs) == clean
    assert run(FaultPlan(), frames()) == clean


def test_crc_inverts_the_crc_byte_exactly_in_its_window() -> None:
    clean = [bytes(m.data) for m in frames()]
    out = run(FaultPlan.parse(["crc:POS_1@0.01-0.02"]), frames())
    for k, (sent,) in enumerate(out):
        if 5 <= k < 10:  # t = 10, 12, ... 18 ms
            assert sent[0] == clean[k][0] ^ 0xFF and sent[1:] == clean[k][1:]
        else:
            assert sent == clean[k]


def test_dropout_sends_nothing_exactly_in_its_window() -> None:
    out = run(FaultPlan.parse(["dropout:POS_1@0.01-0.02"]), frames())
    assert [k for k, sent in enumerate(out) if not sent] == [5, 6, 7, 8, 9]


def test_frozen_counter_keeps_the_crc_valid_so_the_counter_check_catches_it() -> None:
    msgs = frames()
    out = run(FaultPlan.parse(["counter:POS_1@0.01-0.02"]), msgs)
    sent = [can.Message(arbitration_id=0x201, is_extended_id=False, data=d) for (d,) in out]
    assert all(crc_ok("POS_1", m) for m in sent)
    counters = [m.data[1] & 0x0F for m in sent]
    assert counters == [*range(5), *[5] * 5, *(k % 16 for k in range(10, 20))]
    # only the counter nibble (and so the CRC) differ from the clean frames
    packer_clean = frames()
    for k in range(20):
        assert bytes(sent[k].data[2:]) == bytes(packer_clean[k].data[2:])
        assert sent[k].data[1] & 0xF0 == packer_clean[k].data[1] & 0xF0
    parser = Parser(DB["sensors"], ["POS_1"], loop_period_s=PERIOD / 1e9)
    results, valid = [], []
    for k, m in enumerate(sent):
        results.append(parser.update(m, k * PERIOD))
        valid.append(parser.state("POS_1").valid)
    assert results[:6] == [FrameResult.OK] * 6
    # frame 8 comes 6 ms after the last OK one: past the 5 ms timeout the parser takes any
    # counter (hil/can/parser.py), but the message stays invalid (debounce: 3 OK in a row)
    repeated = FrameResult.COUNTER_REPEATED
    assert results[6:10] == [repeated, repeated, FrameResult.OK, repeated]
    assert valid[2:6] == [True] * 4 and not any(valid[6:13]) and valid[13]
    assert results[10] is FrameResult.COUNTER_SKIPPED  # the packer's counter kept running
    assert FrameResult.CRC not in results


def test_frozen_estop_counter_is_kept_per_bus() -> None:
    plan = FaultPlan.parse(["counter:ESTOP"])
    valves, sensors = frames("ESTOP", 4, "valves"), frames("ESTOP", 4, "sensors")
    plan.tamper("valves", "ESTOP", valves[1], 0)  # the valves bus freezes at its counter 1
    out_s = [plan.tamper("sensors", "ESTOP", m, 0)[0] for m in sensors]
    out_v = [plan.tamper("valves", "ESTOP", m, 0)[0] for m in valves[2:]]
    assert {m.data[1] & 0x0F for m in out_s} == {0}
    assert {m.data[1] & 0x0F for m in out_v} == {1}
    assert all(crc_ok("ESTOP", m) for m in out_s) and all(
        crc_ok("ESTOP", m, "valves") for m in out_v
    )


def test_delay_sends_each_frame_n_late_in_order_and_flushes_at_the_end() -> None:
    clean = [bytes(m.data) for m in frames()]
    out = run(FaultPlan.parse(["delay:POS_1=3@0.01-0.03"]), frames())
    # steps 0-4 on time, 5-7 silent, 8-14 carry the frames of 5-11, step 15 the held 12-14 + 15
    assert out[:5] == [(c,) for c in clean[:5]]
    assert out[5:8] == [(), (), ()]
    assert out[8:15] == [(clean[k - 3],) for k in range(8, 15)]
    assert out[15] == tuple(clean[12:16])
    assert out[16:] == [(c,) for c in clean[16:]]
    assert [d for step in out for d in step] == clean  # nothing lost, nothing reordered


def test_delay_holds_only_its_message() -> None:
    plan = FaultPlan.parse(["delay:POS_1=2"])
    other = frames("POS_2")
    assert run(plan, other, "POS_2") == [(bytes(m.data),) for m in frames("POS_2")]


# -- sensors -------------------------------------------------------------------------------
X = np.array([[0.1, 0.2, 1e7, 5e6], [0.3, 0.4, 1.1e7, 6e6]])


def test_stuck_repeats_the_values_of_the_windows_start() -> None:
    plan = FaultPlan.parse(["stuck:2@0.01-0.02"])
    for k in range(15):
        x = X + k
        out = plan.measurements(k * PERIOD, x)
        assert np.array_equal(out[0], x[0])
        assert np.array_equal(out[1], (X + 5)[1] if 5 <= k < 10 else x[1])


def test_drift_adds_rate_times_time_since_start_in_its_window_only() -> None:
    plan = FaultPlan.parse(["drift:PRES_2.P1=1e5@0.01-0.02"])
    for k in range(15):
        out = plan.measurements(k * PERIOD, X)
        expected = X.copy()
        if 5 <= k < 10:
            expected[1, 2] += 1e5 * (k * PERIOD - 10 * MS) / 1e9
        assert np.array_equal(out, expected)
    assert np.array_equal(X, np.array([[0.1, 0.2, 1e7, 5e6], [0.3, 0.4, 1.1e7, 6e6]]))


def test_offset_adds_its_value_in_its_window_only() -> None:
    plan = FaultPlan.parse(["offset:POS_1.Position=0.05@0.01-0.02"])
    for k in range(15):
        expected = X.copy()
        if 5 <= k < 10:
            expected[0, 0] += 0.05
        assert np.array_equal(plan.measurements(k * PERIOD, X), expected)
    both = FaultPlan.parse(["offset:PRES_2=-1e5"]).measurements(0, X)  # both chambers
    assert np.array_equal(both[1, 2:], X[1, 2:] - 1e5) and np.array_equal(both[0], X[0])


def test_noise_is_gaussian_with_the_given_sigma_deterministic_and_only_on_its_target() -> None:
    t = np.arange(4000) * PERIOD
    plan = FaultPlan.parse(["noise:POS_1=0.001@0-10"])
    outs = np.array([plan.measurements(int(tk), X) for tk in t])
    d = outs - X
    assert np.all(d[:, 1, :] == 0) and np.all(d[:, 0, 2:] == 0)  # leg 2 and PRES untouched
    for col in (0, 1):  # Position and Velocity, each with sigma 0.001 in its unit
        assert abs(np.mean(d[:, 0, col])) < 4 * 0.001 / np.sqrt(len(t))
        assert np.std(d[:, 0, col]) == pytest.approx(0.001, rel=0.05)
    assert abs(np.corrcoef(d[:, 0, 0], d[:, 0, 1])[0, 1]) < 0.1
    again = FaultPlan.parse(["noise:POS_1=0.001@0-10"])
    assert np.array_equal(again.measurements(int(t[7]), X), outs[7])  # same (seed, t): same
    other_seed = FaultPlan.parse(["noise:POS_1=0.001@0-10"], seed=1)
    assert not np.array_equal(other_seed.measurements(int(t[7]), X), outs[7])


def test_noise_on_one_signal_and_outside_its_window() -> None:
    plan = FaultPlan.parse(["noise:PRES_1.P2=1000@0.01-0.02"])
    for k in range(15):
        d = plan.measurements(k * PERIOD, X) - X
        changed = np.argwhere(d != 0).tolist()
        assert changed == ([[0, 3]] if 5 <= k < 10 else [])


# -- valves, supply, flood, E-stop ---------------------------------------------------------
def test_valve_stuck_holds_the_target_of_the_windows_start() -> None:
    plan = FaultPlan.parse(["valve_stuck:2@0.01-0.02"])
    for k in range(15):
        targets = np.array([1e-3, 2e-3]) * k
        out = plan.valve_targets(k * PERIOD, targets, 4e-3)
        assert out[0] == targets[0]
        assert out[1] == (10e-3 if 5 <= k < 10 else targets[1])


def test_valve_stuck_at_a_given_spool_position() -> None:
    plan = FaultPlan.parse(["valve_stuck:1=-50@0.01"])
    assert plan.valve_targets(0, np.array([1e-3]), 4e-3)[0] == 1e-3
    assert plan.valve_targets(10 * MS, np.array([1e-3]), 4e-3)[0] == -2e-3


def test_supply_factor_in_its_window_only() -> None:
    plan = FaultPlan.parse(["supply:0.5@0.01-0.02"])
    assert [plan.supply_factor(k * PERIOD) for k in (0, 4, 5, 9, 10)] == [1, 1, 0.5, 0.5, 1]


def test_flood_sends_rate_frames_per_second_of_an_unconsumed_id() -> None:
    plan = FaultPlan.parse(["flood:sensors=2000@0.1-0.6", "flood:valves.0x001=300@0.1-0.6"])
    steps = [plan.extra_frames(k * PERIOD, PERIOD) for k in range(500)]  # 1 s at 500 Hz
    by_bus: dict[tuple[str, int], int] = {}
    for k, out in enumerate(steps):
        if not 50 <= k < 300:
            assert out == []
        for bus, msg in out:
            key = (bus, msg.arbitration_id)
            by_bus[key] = by_bus.get(key, 0) + 1
            assert len(msg.data) == 8 and not msg.is_extended_id
    assert by_bus == {("sensors", FLOOD_DEFAULT_ID): 1000, ("valves", 0x001): 150}
    assert all(sum(b == "sensors" for b, _ in s) == 4 for s in steps[50:300])  # 4 per 2 ms


def test_estop_in_its_window_only() -> None:
    plan = FaultPlan.parse(["estop@0.01-0.02"])
    assert [plan.estop(k * PERIOD) for k in (0, 4, 5, 9, 10)] == [False, False, True, True, False]


def test_changes_name_each_fault_once_when_it_starts_and_ends() -> None:
    plan = FaultPlan.parse(["crc:POS_1@0.004-0.008", "estop@0.006"])
    log = {k: plan.changes(k * PERIOD) for k in range(6)}
    assert log == {
        0: [],
        1: [],
        2: ["fault injected: crc:POS_1@0.004-0.008"],
        3: ["fault injected: estop@0.006"],
        4: ["fault cleared: crc:POS_1@0.004-0.008"],
        5: [],
    }
