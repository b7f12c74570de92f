"""Tests of ``hil doctor`` against the emulator on python-can's virtual bus, in a thread."""

from __future__ import annotations

import json
import os
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from hil.can.bus import BusConfig
from hil.can.database import load_bus
from hil.can.packer import Packer
from hil.can.parser import FrameResult, Parser
from hil.cli.main import main
from hil.config import load_rig
from hil.doctor import (
    CheckResult,
    DoctorReport,
    check_isolation,
    check_kernels,
    check_log,
    check_preemption,
    check_realtime,
    check_socketcan,
    device_name,
    parse_ip_link,
    run_doctor,
)
from hil.nodeconfig import NodeConfig, load_node_config, with_changes
from hil.runtime.isolation import CpuSharing
from hil.runtime.kernel import Preemption
from hil.runtime.loop import close_all, run_realtime
from hil.scenario import load_scenario
from hil.session import open_node_buses
from plant_emulator.faults import FaultPlan
from plant_emulator.node import EmulatorNode

LISTEN_S = 0.3  # longer than the default 50 ms: the emulator thread shares a busy CPU
WARM_UP_STEPS = 100


def write_config(tmp_path: Path, sensors: str = "") -> Path:
    """A config on unique virtual channels; lenient sensor timeout for a loaded test host."""
    tag = f"doctor-{uuid.uuid4().hex[:8]}"
    sensors = sensors or f'interface = "virtual"\nchannel = "{tag}-sensors"'
    p = tmp_path / "node.toml"
    p.write_text(
        f'[buses.valves]\ninterface = "virtual"\nchannel = "{tag}-valves"\n'
        f"[buses.sensors]\n{sensors}\n"
        '[timeouts]\nsensor_timeout = "50 ms"\n'
        f'[log]\ndir = "{tmp_path / "logs"}"\n'
    )
    return p


@contextmanager
def emulator(config: Path, faults: tuple[str, ...] = ()) -> Iterator[EmulatorNode]:
    """The emulator node running in real time in a thread on the config's buses."""
    cfg = load_node_config(config)
    rig = load_rig()
    node = EmulatorNode(
        rig,
        cfg,
        load_scenario("paper", rig.n_legs, 60.0),
        open_node_buses(cfg, "emulator"),
        faults=FaultPlan.parse(list(faults)),
    )
    stop = threading.Event()
    th = threading.Thread(
        target=run_realtime, args=(node, cfg.loop.period_ns), kwargs={"stop": stop}
    )
    th.start()
    try:
        deadline = time.monotonic() + 5.0
        while node.counters.steps < WARM_UP_STEPS and time.monotonic() < deadline:
            time.sleep(0.01)  # past the start-up jitter of the thread
        yield node
    finally:
        stop.set()
        th.join(5)
        close_all(node.buses.values())


def by_name(report: DoctorReport) -> dict[str, CheckResult]:
    return {c.name: c for c in report.checks}


def _only_late(c: CheckResult) -> bool:
    """A row that failed only because frames came later than their timeout."""
    return c.status == "fail" and "invalid (TIMEOUT x" in c.detail


def doctor(config: Path, *, realtime: bool = False) -> DoctorReport:
    """`run_doctor`, repeated (3 times at most) while rows fail only on late frames.

    The emulator runs in a thread of this process on a CPU shared with other work: under
    load it sometimes sends a frame later than the 25 ms ESTOP timeout, which the doctor
    rightly reports; that is the host, not the check under test.
    """
    for _ in range(3):
        report = run_doctor(config, listen_s=LISTEN_S, min_free_bytes=0, realtime=realtime)
        if not any(_only_late(c) for c in report.checks):
            break
    return report


def failed(report: DoctorReport) -> dict[str, str]:
    return {c.name: c.detail for c in report.checks if c.status == "fail"}


def test_doctor_passes_with_the_emulator_running(tmp_path: Path) -> None:
    config = write_config(tmp_path)
    with emulator(config):
        report = doctor(config, realtime=True)
    assert report.ok, failed(report)
    rows = by_name(report)
    # "warn": heard and valid, but one frame was late (the emulator thread shares the CPU)
    for i in range(1, 5):
        assert rows[f"sensors: POS_{i}"].status in ("pass", "warn")
        assert rows[f"sensors: PRES_{i}"].detail.startswith(f"PRES_{i} (chamber pressures")
        # no controller runs: its heartbeat is lost, which the drivers report (expected)
        assert rows[f"valves: VALVE_STATUS_{i}"].detail.endswith("state DISABLED (HEARTBEAT_LOST)")
    assert rows["sensors: ESTOP"].detail.startswith("ESTOP (emergency-stop panel): heard")
    assert rows["log folder"].status == "pass"
    assert any(c.name == "realtime" and c.status == "pass" for c in report.checks)


def test_dropped_sensor_fails_naming_it(tmp_path: Path) -> None:
    config = write_config(tmp_path)
    with emulator(config, ("dropout:POS_3",)):
        report = doctor(config)
    assert failed(report) == {
        "sensors: POS_3": f"POS_3 (displacement sensor of leg 3): silent (no frame in "
        f"{LISTEN_S * 1e3:.0f} ms)"
    }


def test_table_and_exit_status(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = write_config(tmp_path)
    with emulator(config, ("dropout:PRES_4",)):
        code = main(["doctor", "--config", str(config), "--listen", str(LISTEN_S), "--no-realtime"])
    lines = capsys.readouterr().out.splitlines()
    assert code == 1
    fails = [line for line in lines if line.startswith("FAIL")]
    assert any("PRES_4 (chamber pressures of leg 4): silent" in line for line in fails)
    assert lines[-1].startswith(f"hil doctor {config}: FAIL ({len(fails)} of ")
    assert all(line[:4] in ("PASS", "FAIL", "WARN", "SKIP") for line in lines[:-1])


def test_corrupted_frames_are_invalid_with_the_reason(tmp_path: Path) -> None:
    config = write_config(tmp_path)
    with emulator(config, ("crc:PRES_2",)):
        report = doctor(config)
    (name,) = failed(report)
    assert name == "sensors: PRES_2"
    assert failed(report)[name].startswith("PRES_2 (chamber pressures of leg 2): invalid (CRC x")


def test_a_sensor_whose_own_status_is_not_ok_fails(tmp_path: Path) -> None:
    """A displacement sensor reporting NO_MAGNET, a pressure sensor FAULT: both passed, and
    the controller then never started, naming nothing."""
    config = write_config(tmp_path)
    with emulator(config, ("status:POS_1=2", "status:PRES_3=3")):
        report = doctor(config)
    got = failed(report)
    assert set(got) == {"sensors: POS_1", "sensors: PRES_3"}, got
    assert got["sensors: POS_1"].endswith(", Status NO_MAGNET (the controller will not start)")
    assert got["sensors: PRES_3"].endswith(", Status FAULT (the controller will not start)")


def test_a_valve_enabled_with_no_controller_fails() -> None:
    """`_classify` of a valve status heard ENABLED (no controller runs during the doctor)."""
    from hil.doctor import _classify

    db = load_bus("valves")
    parser, packer = Parser(db, ["VALVE_STATUS_1"]), Packer(db)
    for k in range(3):  # valid: the debounce's 3 OK frames
        frame = packer.pack("VALVE_STATUS_1", {"State": 2, "SpoolActual": 0.0, "FaultCode": 0}, 0)
        assert parser.update(frame, k * 2_000_000) is FrameResult.OK
    st = parser.state("VALVE_STATUS_1")
    status, text = _classify(st, {"State": 2.0, "FaultCode": 0.0}, "50 ms", db)
    assert status == "fail" and text.endswith(
        "state ENABLED (NONE): enabled with no controller running"
    )
    status, text = _classify(st, {"State": 1.0, "FaultCode": 7.0}, "50 ms", db)
    assert status == "warn" and text.endswith("state DISABLED (ESTOP)")


def test_pressed_estop_fails(tmp_path: Path) -> None:
    config = write_config(tmp_path)
    with emulator(config, ("estop",)):
        report = doctor(config)
    assert set(failed(report)) == {"sensors: ESTOP", "valves: ESTOP"}
    assert "STOP requested" in failed(report)["valves: ESTOP"]


def test_missing_socketcan_interface_fails_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = write_config(tmp_path, 'interface = "socketcan"\nchannel = "hilnone7"')
    code = main(["doctor", "--config", str(config), "--json", "--listen", "0.02", "--no-realtime"])
    assert code == 1
    report = json.loads(capsys.readouterr().out)
    rows = {c["name"]: c for c in report["checks"]}
    iface = rows["sensors interface"]
    assert iface["status"] == "fail"
    assert iface["detail"].startswith("no such interface hilnone7 (")
    assert "\n" not in iface["detail"]
    assert rows["sensors devices"]["status"] == "skip"
    assert report["ok"] is False


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[loop\n", "not valid TOML"),
        ('[limits]\nvelocity_max = "3 bar"\n', "limits.velocity_max: expected a value in m/s"),
        ("[buses.valves]\ninterface = 1\n", "buses.valves.interface"),
    ],
)
def test_malformed_config_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    assert main(["doctor", "--config", str(p)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert message in lines[0]


def _sys_net(tmp_path: Path, channel: str, operstate: str, flags: str) -> Path:
    node = tmp_path / "net" / channel
    node.mkdir(parents=True)
    (node / "operstate").write_text(operstate + "\n")
    (node / "flags").write_text(flags + "\n")
    return tmp_path / "net"


def test_socketcan_down_fails_with_the_command_to_bring_it_up(tmp_path: Path) -> None:
    net = _sys_net(tmp_path, "can0", "down", "0x80")
    (row,) = check_socketcan("valves", BusConfig("socketcan", "can0", 500_000), net)
    assert row.status == "fail"
    assert row.detail == "can0 is down: ip link set can0 up type can bitrate 500000"


IP_CAN = [
    {
        "ifname": "can0",
        "operstate": "UP",
        "txqlen": 1000,
        "linkinfo": {
            "info_kind": "can",
            "info_data": {
                "state": "ERROR-ACTIVE",
                "restart_ms": 100,
                "bittiming": {"bitrate": 1000000, "sample_point": "0.875"},
            },
        },
    }
]


def test_ip_link_bitrate_and_state() -> None:
    bus = BusConfig("socketcan", "can0", 1_000_000)
    (ok,) = parse_ip_link(json.dumps(IP_CAN), bus)
    assert (ok.status, ok.detail) == ("pass", "can0: 1000000 bit/s, ERROR-ACTIVE")
    slow = BusConfig("socketcan", "can0", 500_000)
    (bad,) = parse_ip_link(json.dumps(IP_CAN), slow)
    assert bad.status == "fail"
    assert bad.detail == (
        "can0 runs at 1000000 bit/s, the config says 500000: ip link set can0 down; "
        "ip link set can0 type can bitrate 500000; ip link set can0 up"
    )  # an up interface takes no new bit rate (EBUSY): the hint said only `type can bitrate`
    off = json.loads(json.dumps(IP_CAN))
    off[0]["linkinfo"]["info_data"].update(state="BUS-OFF", restart_ms=0)
    statuses = [(r.status, r.detail.split(": ")[1]) for r in parse_ip_link(json.dumps(off), bus)]
    assert statuses == [
        ("fail", "controller state BUS-OFF"),
        ("warn", "restart-ms 0, a bus-off is permanent"),
    ]
    vcan = [{"ifname": "vcan0", "linkinfo": {"info_kind": "vcan"}}]
    assert parse_ip_link(json.dumps(vcan), bus)[0].status == "pass"


def test_log_folder_checks(tmp_path: Path) -> None:
    cfg = load_node_config(write_config(tmp_path))
    ok = check_log(cfg, 0)
    assert ok.status == "pass" and "will be created" in ok.detail
    full = check_log(cfg, 10**18)
    assert full.status == "fail" and "GB free, need" in full.detail
    blocker = tmp_path / "file"
    blocker.write_text("")
    p = tmp_path / "blocked.toml"
    p.write_text(f'[log]\ndir = "{blocker}"\n')
    assert check_log(load_node_config(p), 0).status == "fail"
    off = NodeConfig()
    off_cfg = type(off)(log=type(off.log)(enabled=False))
    assert check_log(off_cfg, 0).status == "skip"


def test_device_names_come_from_the_dbc_comments() -> None:
    sensors, valves = load_bus("sensors"), load_bus("valves")
    assert device_name(sensors, "POS_3") == "POS_3 (displacement sensor of leg 3)"
    assert device_name(valves, "VALVE_STATUS_2") == "VALVE_STATUS_2 (servo-valve driver 2)"
    assert device_name(valves, "ESTOP") == "ESTOP (emergency-stop panel)"


@pytest.mark.parametrize(("law_compiled", "codec_compiled"), [(1, 1), (0, 1), (1, 0), (0, 0)])
def test_kernels_check_warns_when_a_cycle_kernel_runs_pure(
    monkeypatch: pytest.MonkeyPatch, law_compiled: int, codec_compiled: int
) -> None:
    from hil import native

    law = native.KernelStatus("controller.law_kernel", bool(law_compiled), "why law")
    rk4 = native.KernelStatus("plant_emulator.rk4_kernel", False, "not the controller's")
    codec = native.KernelStatus("hil.can.codec_kernel", bool(codec_compiled), "why codec")
    monkeypatch.setattr(native, "status", lambda: [law, rk4, codec])
    row = check_kernels()
    assert row.name == "kernels"
    assert row.status == ("pass" if law_compiled and codec_compiled else "warn")
    pure = [f"{k.module}: {k.reason}" for k in (law, codec) if not k.compiled]
    assert row.detail == "; ".join(
        pure or ["controller.law_kernel: why law", "hil.can.codec_kernel: why codec"]
    )


@pytest.mark.parametrize(
    ("model", "status"),
    [
        ("rt", "pass"),
        ("full", "pass"),
        ("lazy", "pass"),
        ("voluntary", "warn"),
        ("none", "warn"),
        ("unknown", "warn"),
    ],
)
def test_check_preemption_warns_unless_a_fifo_loop_gets_its_cpu_promptly(
    model: str, status: str
) -> None:
    row = check_preemption(Preemption(model, "test"), "6.1.0")
    assert row.status == status and row.name == "realtime: kernel"
    assert row.detail.startswith(f"preemption {model} (test), 6.1.0")
    assert ("boot with preempt=full or use a PREEMPT_RT kernel" in row.detail) == (status == "warn")


def test_check_isolation_passes_an_isolated_cpu_and_warns_otherwise() -> None:
    shared = CpuSharing(1, ("bash[12]",), ("36 virtio1-req.0",))
    rows = check_isolation((0, 1), [CpuSharing(0, (), ()), shared])
    assert [(r.name, r.status) for r in rows] == [
        ("realtime: CPU 0", "pass"),
        ("realtime: CPU 1", "warn"),
    ]
    assert rows[1].detail == (
        "CPU 1: shared with 1 thread (bash[12]) and 1 interrupt (36 virtio1-req.0): isolate "
        "it (tuna --cpus=1 --isolate and the workqueue mask, or boot with isolcpus=managed_irq,"
        "domain,1 irqaffinity=<the other CPUs>; docs/deploy.md, An isolated CPU)"
    )
    (unpinned,) = check_isolation((), [])
    assert unpinned.status == "warn" and unpinned.detail.startswith("no cpu_affinity: the loop")
    (absent,) = check_isolation((9,), [CpuSharing(9, (), (), online=False)])
    assert (absent.status, absent.detail) == ("fail", "CPU 9: not online: cpu_affinity names it")


def test_check_realtime_reports_the_pinned_cpus_sharing(monkeypatch: pytest.MonkeyPatch) -> None:
    """The doctor reads each pinned CPU, leaving its own process out."""
    cpu = min(os.sched_getaffinity(0))
    asked: list[tuple[int, list[int]]] = []

    def sharing(c: int, *, exclude_pids: list[int]) -> CpuSharing:
        asked.append((c, list(exclude_pids)))
        return CpuSharing(c, ("bash[12]",), ())

    monkeypatch.setattr("hil.doctor.cpu_sharing", sharing)
    cfg = with_changes(NodeConfig(), realtime={"cpu_affinity": (cpu,)})
    rows = {r.name: r for r in check_realtime(cfg)}
    assert asked == [(cpu, [os.getpid()])]
    assert rows[f"realtime: CPU {cpu}"].status == "warn"
    assert rows[f"realtime: CPU {cpu}"].detail.startswith(f"CPU {cpu}: shared with 1 thread")
    assert not any(r.name.startswith("realtime: CPU") for r in check_realtime(NodeConfig()))


def test_start_auto_on_a_real_bus_warns() -> None:
    from hil.doctor import check_start

    real = {"valves": BusConfig("socketcan", "can0"), "sensors": BusConfig("socketcan", "can1")}
    auto = with_changes(NodeConfig(), buses=real)
    row = check_start(auto)
    assert row.status == "warn" and row.detail.startswith("auto on socketcan:can0, socketcan:can1")
    assert check_start(with_changes(auto, loop={"start": "operator"})).status == "pass"
    assert check_start(NodeConfig()).status == "pass"  # virtual buses: an emulator's
