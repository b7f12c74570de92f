"""Preflight of a controller deployment: everything the node needs, checked before it starts.

`run_doctor(config)` returns a `DoctorReport`: one `CheckResult` per check, each ``pass``,
``fail``, ``warn`` (worth a look, does not fail the report) or ``skip`` (could not run because
an earlier check failed). ``hil doctor --config FILE`` prints it and exits non-zero on any
fail; the systemd unit runs it as ``ExecStartPre`` (docs/deploy.md). The checks:

1. the rig file the config names loads (a config that does not load is a `ConfigError`);
2. the DBC files of both buses load and pass `hil.can.database` rules;
3. per bus: for SocketCAN the interface exists and is up (``/sys/class/net/<ch>/operstate``)
   with the config's bit rate and an error-active controller (``ip -details -json link
   show``); for any interface, that the bus opens;
4. every device the controller consumes is heard with valid frames (E2E CRC, alive counter,
   DLC, range, timeouts of the config) over `listen_time_s`; per message: heard, silent or
   invalid with the reason; a pressed E-stop and another controller on the bus fail too;
5. the log folder is writable with at least ``min_free_bytes`` free;
6. the control law's kernel runs compiled (`hil.native`; a warning otherwise);
7. the real-time settings apply (in a child process, so the doctor itself is not changed), the
   kernel's preemption model, and whether the loop's CPUs are isolated.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final, Literal

import can
from cantools.database.can import Database

from hil import native
from hil.can.bus import BusConfig, open_bus
from hil.can.database import frame_spec, load_bus
from hil.can.parser import FrameResult, MessageState, Parser
from hil.config import load_rig
from hil.errors import HilError
from hil.nodeconfig import ROLES, NodeConfig, load_node_config
from hil.runtime.isolation import CpuSharing, cpu_sharing
from hil.runtime.kernel import Preemption, read_preemption
from hil.runtime.loop import close_all

Status = Literal["pass", "fail", "warn", "skip"]
#: Listening time in cycle times of the slowest message: 3 for the parser's debounce of 3
#: OK frames, 2 more for phase and jitter.
LISTEN_CYCLES: Final = 5
DEFAULT_MIN_FREE_BYTES: Final = 1_000_000_000
#: Frames only a controller sends: heard on the valves bus, another controller is running.
CONTROLLER_FRAMES: Final = ("CTRL_HEARTBEAT", "VALVE_CMD_")
_E2E_FAILURES: Final = tuple(
    r for r in FrameResult if r not in (FrameResult.OK, FrameResult.UNKNOWN_ID, FrameResult.TIMEOUT)
)


@dataclass(frozen=True)
class CheckResult:
    """One line of the report: ``name`` (what), ``status``, ``detail`` (one line, why)."""

    name: str
    status: Status
    detail: str


@dataclass(frozen=True)
class DoctorReport:
    """All checks of one configuration file."""

    config: str
    checks: tuple[CheckResult, ...]

    @property
    def ok(self) -> bool:
        """True when no check failed."""
        return all(c.status != "fail" for c in self.checks)

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form (``hil doctor --json``)."""
        return {"config": self.config, "ok": self.ok, "checks": [asdict(c) for c in self.checks]}


# -- messages the controller consumes --------------------------------------------------------
def consumed(n_legs: int) -> dict[str, list[str]]:
    """Messages the controller node needs per bus (as `controller.node.ControllerNode`)."""
    legs = range(1, n_legs + 1)
    return {
        "sensors": [*(f"POS_{i}" for i in legs), *(f"PRES_{i}" for i in legs), "ESTOP"],
        "valves": [*(f"VALVE_STATUS_{i}" for i in legs), "ESTOP"],
    }


def device_name(db: Database, name: str) -> str:
    """``"POS_3 (displacement sensor of leg 3)"`` from the message's DBC comment."""
    comment = db.get_message_by_name(name).comment or ""
    what = comment.split(" ->")[0].split(":")[0].split(",")[0].strip()
    if not what:
        return name
    return f"{name} ({what[0].lower()}{what[1:]})"


def listen_time_s(
    db: Mapping[str, Database], names: Mapping[str, list[str]], period_s: float
) -> float:
    """`LISTEN_CYCLES` times the longest cycle time of the consumed messages, s."""
    longest = period_s
    for bus, msgs in names.items():
        for name in msgs:
            spec = frame_spec(db[bus], db[bus].get_message_by_name(name))
            cycle_s = period_s if spec.loop_synchronous else (spec.cycle_time_s or 0.0)
            longest = max(longest, cycle_s)
    return LISTEN_CYCLES * longest


# -- single checks ---------------------------------------------------------------------------
def check_rig(cfg: NodeConfig) -> tuple[CheckResult, int]:
    """The rig file loads; returns the result and the number of legs (4 if it does not)."""
    where = cfg.rig or "shipped rig parameters"
    try:
        rig = load_rig(cfg.rig or None)
    except HilError as err:
        return CheckResult("rig", "fail", str(err)), 4
    return CheckResult("rig", "pass", f"{where}: {rig.n_legs} legs"), rig.n_legs


def check_dbc() -> tuple[list[CheckResult], dict[str, Database]]:
    """Load and rule-check the DBC files of every bus."""
    out: list[CheckResult] = []
    dbs: dict[str, Database] = {}
    for role in ROLES:
        try:
            dbs[role] = load_bus(role)
        except HilError as err:
            out.append(CheckResult(f"dbc {role}", "fail", str(err)))
            continue
        out.append(CheckResult(f"dbc {role}", "pass", f"{len(dbs[role].messages)} messages"))
    return out, dbs


def _relink(channel: str, settings: str) -> str:
    """The commands that change a CAN interface's settings: the kernel refuses them (EBUSY)
    while it is up, so down, set, up."""
    return f"ip link set {channel} down; ip link set {channel} type can {settings}; " + (
        f"ip link set {channel} up"
    )


def parse_ip_link(text: str, bus: BusConfig) -> list[CheckResult]:
    """Bit rate and controller state of a SocketCAN channel from ``ip -details -json link``."""
    name = f"{bus.channel} link"
    try:
        info = json.loads(text)[0]
    except (ValueError, IndexError, KeyError, TypeError):
        return [CheckResult(name, "warn", "cannot read `ip -details -json link show` output")]
    kind = info.get("linkinfo", {}).get("info_kind", "")
    data = info.get("linkinfo", {}).get("info_data", {})
    if kind == "vcan":
        return [CheckResult(name, "pass", f"{bus.channel}: virtual CAN (no bit timing)")]
    if kind != "can":
        return [CheckResult(name, "fail", f"{bus.channel}: not a CAN interface (kind {kind!r})")]
    out: list[CheckResult] = []
    bitrate = data.get("bittiming", {}).get("bitrate")
    if bitrate != bus.bitrate:
        out.append(
            CheckResult(
                name,
                "fail",
                f"{bus.channel} runs at {bitrate} bit/s, the config says {bus.bitrate}: "
                f"{_relink(bus.channel, f'bitrate {bus.bitrate}')}",
            )
        )
    if bus.fd and bus.data_bitrate is not None:
        dbitrate = data.get("data_bittiming", {}).get("bitrate")
        if dbitrate != bus.data_bitrate:
            out.append(
                CheckResult(
                    name,
                    "fail",
                    f"{bus.channel} data phase at {dbitrate} bit/s, the config says "
                    f"{bus.data_bitrate}",
                )
            )
    state = str(data.get("state", "?"))
    if state in ("BUS-OFF", "STOPPED", "SLEEPING"):
        out.append(CheckResult(name, "fail", f"{bus.channel}: controller state {state}"))
    elif state != "ERROR-ACTIVE":
        out.append(CheckResult(name, "warn", f"{bus.channel}: controller state {state}"))
    if not data.get("restart_ms"):
        out.append(
            CheckResult(
                name,
                "warn",
                f"{bus.channel}: restart-ms 0, a bus-off is permanent: "
                f"{_relink(bus.channel, f'bitrate {bus.bitrate} restart-ms 100')}",
            )
        )
    if not out:
        out.append(CheckResult(name, "pass", f"{bus.channel}: {bitrate} bit/s, {state}"))
    return out


def check_socketcan(
    role: str, bus: BusConfig, sys_net: Path = Path("/sys/class/net")
) -> list[CheckResult]:
    """A SocketCAN channel exists, is up and has the config's bit rate."""
    name = f"{role} interface"
    ch = bus.channel
    node = sys_net / ch
    if not node.exists():
        hint = "see `ip link show`; a USB adapter: plugged in? a PCI card: driver loaded?"
        return [CheckResult(name, "fail", f"no such interface {ch} ({hint})")]
    try:
        operstate = (node / "operstate").read_text().strip()
        flags = int((node / "flags").read_text().strip(), 16)
    except (OSError, ValueError) as err:
        return [CheckResult(name, "fail", f"{ch}: cannot read its state ({err})")]
    up = operstate == "up" or (operstate == "unknown" and flags & 0x1)
    if not up:
        return [
            CheckResult(
                name,
                "fail",
                f"{ch} is {operstate}: ip link set {ch} up type can bitrate {bus.bitrate}",
            )
        ]
    out = [CheckResult(name, "pass", f"{ch} is up")]
    try:
        proc = subprocess.run(
            ["ip", "-details", "-json", "link", "show", ch],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as err:
        out.append(CheckResult(f"{ch} link", "warn", f"cannot run `ip` ({err})"))
        return out
    if proc.returncode != 0:
        out.append(CheckResult(f"{ch} link", "warn", f"`ip link show {ch}` failed"))
        return out
    return out + parse_ip_link(proc.stdout, bus)


def _reported_signals(name: str) -> tuple[str, ...]:
    """The signals of a message the report judges (E-stop request, valve state and fault
    code, a sensor's own Status)."""
    if name == "ESTOP":
        return ("StopRequest",)
    if name.startswith("VALVE_STATUS_"):
        return ("State", "FaultCode")
    if name.startswith(("POS_", "PRES_")):
        return ("Status",)
    return ()


def _stamp_ns(msg: can.Message) -> int:
    """The frame's reception time on the epoch clock (the driver's, if it is one), ns."""
    now = time.time_ns()
    t = msg.timestamp
    if t and abs(t * 1e9 - now) < 1e9:  # SocketCAN and virtual stamp frames on the epoch clock
        return round(t * 1e9)
    return now


def listen(
    buses: Mapping[str, can.BusABC],
    parsers: Mapping[str, Parser],
    dbs: Mapping[str, Database],
    duration_s: float,
    now_ns: Callable[[], int] = time.time_ns,
) -> tuple[dict[str, dict[str, dict[str, float]]], dict[str, set[str]]]:
    """Feed every frame of ``buses`` to its parser for ``duration_s``.

    Returns the last values of the `_reported_signals` per message (of its last valid
    frame) and the controller-only frames heard per bus (another controller is running).
    """
    last: dict[str, dict[str, dict[str, float]]] = {bus: {} for bus in buses}
    foreign: dict[str, set[str]] = {bus: set() for bus in buses}
    names = {bus: {m.frame_id: m.name for m in db.messages} for bus, db in dbs.items()}
    deadline = time.monotonic() + duration_s
    while True:
        final = time.monotonic() >= deadline
        for bus_name, bus in buses.items():
            while (msg := bus.recv(0.0)) is not None:
                name = names[bus_name].get(msg.arbitration_id, "?")
                if name.startswith(CONTROLLER_FRAMES):
                    foreign[bus_name].add(name)
                    continue
                p = parsers[bus_name]
                if p.update(msg, _stamp_ns(msg)) is not FrameResult.OK:
                    continue
                signals = _reported_signals(name)
                if signals and (v := p.values(name)) is not None:
                    last[bus_name][name] = {sig: float(v[sig]) for sig in signals}
        if final:
            break
        time.sleep(0.0005)
    t_end = now_ns()
    for p in parsers.values():
        p.check(t_end)
    return last, foreign


def _label(db: Database, message: str, signal: str, value: float) -> str:
    """The DBC's name of a value-table signal's value (the number if it has none)."""
    choices = db.get_message_by_name(message).get_signal_by_name(signal).choices
    if not choices or int(value) not in choices:
        return f"{value:g}"
    return str(choices[int(value)])


def _classify(
    st: MessageState, values: Mapping[str, float] | None, window: str, db: Database
) -> tuple[Status, str]:
    """Status and text of one consumed message after listening (see `device_results`)."""
    ok = st.counts[FrameResult.OK]
    bad = {r.name: n for r in _E2E_FAILURES if (n := st.counts[r])}
    late = st.counts[FrameResult.TIMEOUT]
    if not ok and not bad:
        return "fail", f"silent (no frame in {window})"
    if bad or not st.valid:
        reasons = {**bad, "TIMEOUT": late} if late else bad
        why = ", ".join(f"{k} x{v}" for k, v in reasons.items()) or "too few frames"
        return "fail", f"invalid ({why}; {ok} frames OK in {window})"
    status: Status = "warn" if late else "pass"
    text = f"heard, {ok} frames" + (f", {late}x later than its timeout" if late else "")
    if values is None:
        return status, text
    if st.name == "ESTOP" and values["StopRequest"]:
        return "fail", f"{text}, STOP requested (release it)"
    if values.get("Status"):  # the sensor says: not to be used
        label = _label(db, st.name, "Status", values["Status"])
        return "fail", f"{text}, Status {label} (the controller will not start)"
    if st.name.startswith("VALVE_STATUS_"):
        state = _label(db, st.name, "State", values["State"])
        code = _label(db, st.name, "FaultCode", values["FaultCode"])
        text += f", state {state} ({code})"
        if state == "ENABLED":  # no controller runs yet: nothing may have enabled it
            return "fail", f"{text}: enabled with no controller running"
        # without a controller its heartbeat is lost: that code is expected
        if state in ("FAULT", "SAFE") or code not in ("NONE", "HEARTBEAT_LOST"):
            status = "warn"
    return status, text


def device_results(
    bus: str,
    parser: Parser,
    db: Database,
    last: Mapping[str, Mapping[str, float]],
    duration_s: float,
) -> list[CheckResult]:
    """Per consumed message of one bus: heard, silent or invalid with the reason.

    Invalid: any frame failed its E2E CRC, alive counter, DLC or range check, or the message
    is not valid at the end (too few frames for the debounce, or gone stale). A message that
    was late once but is valid at the end is a warning; so is a valve in FAULT or SAFE.
    """
    window = f"{duration_s * 1e3:.0f} ms"
    out: list[CheckResult] = []
    for name in parser.names:
        status, text = _classify(parser.state(name), last.get(name), window, db)
        out.append(CheckResult(f"{bus}: {name}", status, f"{device_name(db, name)}: {text}"))
    return out


def check_devices(
    cfg: NodeConfig,
    dbs: Mapping[str, Database],
    n_legs: int,
    available: Mapping[str, bool],
    listen_s: float | None,
) -> list[CheckResult]:
    """Open the available buses and classify every consumed message heard on them."""
    names = consumed(n_legs)
    period_s = cfg.loop.period_ns / 1e9
    duration = listen_s if listen_s is not None else listen_time_s(dbs, names, period_s)
    out: list[CheckResult] = []
    buses: dict[str, can.BusABC] = {}
    parsers: dict[str, Parser] = {}
    try:
        for role in ROLES:
            bus_cfg: BusConfig = getattr(cfg.buses, role)
            if not available.get(role) or role not in dbs:
                out.append(
                    CheckResult(f"{role} devices", "skip", f"bus {bus_cfg.name} not available")
                )
                continue
            db = dbs[role]
            timed = [n for n in names[role] if n != "ESTOP"]
            parsers[role] = Parser(
                db,
                names[role],
                timeouts_s=dict.fromkeys(timed, cfg.timeouts.sensor_timeout),
                loop_period_s=period_s,
                accept_fd=bus_cfg.fd,  # as the controller's own parsers
            )
            ids = {m.frame_id for m in db.messages}
            try:
                buses[role] = open_bus(bus_cfg, ids)
            except HilError as err:
                out.append(CheckResult(f"{role} open", "fail", str(err)))
                del parsers[role]
                continue
            out.append(CheckResult(f"{role} open", "pass", f"{bus_cfg.name} opened"))
        if not buses:
            return out
        last, foreign = listen(buses, parsers, dbs, duration)
    finally:
        close_all(buses.values())
    for role in buses:
        out.extend(device_results(role, parsers[role], dbs[role], last[role], duration))
        if foreign[role]:
            heard = ", ".join(sorted(foreign[role]))
            out.append(
                CheckResult(
                    f"{role}: other controller",
                    "fail",
                    f"{heard} heard: another controller is transmitting on {role}",
                )
            )
    return out


def check_log(cfg: NodeConfig, min_free_bytes: int) -> CheckResult:
    """The log folder (or its nearest existing parent) is writable with enough free space."""
    d = Path(cfg.log.dir)
    if not cfg.log.enabled:
        return CheckResult("log folder", "skip", "logging disabled ([log] enabled = false)")
    existing = d
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        return CheckResult("log folder", "fail", f"{existing} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=existing, prefix=".hil-doctor-")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        return CheckResult("log folder", "fail", f"{existing}: not writable ({err.strerror})")
    free = shutil.disk_usage(existing).free
    if free < min_free_bytes:
        return CheckResult(
            "log folder",
            "fail",
            f"{existing}: {free / 1e9:.2f} GB free, need {min_free_bytes / 1e9:.2f} GB",
        )
    created = "" if d.exists() else f" (will be created under {existing})"
    return CheckResult("log folder", "pass", f"{d}: writable, {free / 1e9:.1f} GB free{created}")


_CHILD = """
import json, sys
from dataclasses import asdict
from hil.runtime.realtime import RealtimeSettings, apply_realtime
s = json.loads(sys.argv[1])
s["cpu_affinity"] = tuple(s["cpu_affinity"]) if s["cpu_affinity"] else None
print(json.dumps([asdict(r) for r in apply_realtime(RealtimeSettings(**s))]))
"""


def check_realtime(cfg: NodeConfig) -> list[CheckResult]:
    """Apply the ``[realtime]`` settings in a child process; one row per setting."""
    r = cfg.realtime
    settings = {  # as hil.session.realtime_settings
        "fifo_priority": r.fifo_priority or None,
        "cpu_affinity": list(r.cpu_affinity) or None,
        "lock_memory": r.lock_memory,
        "freeze_gc": r.freeze_gc,
    }
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _CHILD, json.dumps(settings)],
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
        reports = json.loads(proc.stdout)
    except (OSError, subprocess.TimeoutExpired, ValueError) as err:
        return [CheckResult("realtime", "fail", f"the settings child process failed ({err})")]
    out = [
        CheckResult(
            "realtime", "pass" if rep["applied"] else "fail", f"{rep['setting']}: {rep['detail']}"
        )
        for rep in reports
    ]
    if not out:
        out.append(CheckResult("realtime", "pass", "nothing requested"))
    if r.fifo_priority:
        out.append(check_preemption(read_preemption(), os.uname().release))
    if r.fifo_priority or r.cpu_affinity:
        mine = [os.getpid()]  # the doctor itself is not there when the node runs
        sharing = [cpu_sharing(c, exclude_pids=mine) for c in r.cpu_affinity]
        out.extend(check_isolation(r.cpu_affinity, sharing))
    return out


def check_isolation(cpus: tuple[int, ...], sharing: list[CpuSharing]) -> list[CheckResult]:
    """The loop's CPUs (``[realtime] cpu_affinity``, `hil.runtime.isolation`): pass for an
    isolated CPU, warn for one that other threads or interrupts share (the doctor's own
    process left out: the node runs after it) and for a loop that is not pinned at all; fail
    for a CPU that is not online."""
    if not cpus:
        return [
            CheckResult(
                "realtime: CPU",
                "warn",
                "no cpu_affinity: the loop shares every CPU with the rest of the system; pin it "
                "to an isolated CPU (docs/deploy.md, An isolated CPU)",
            )
        ]
    rows = []
    for s in sharing:
        name = f"realtime: CPU {s.cpu}"
        if not s.online:
            rows.append(CheckResult(name, "fail", f"{s.describe()}: cpu_affinity names it"))
        elif s.isolated:
            rows.append(CheckResult(name, "pass", s.describe()))
        else:
            how = (
                f"isolate it (tuna --cpus={s.cpu} --isolate and the workqueue mask, or boot "
                f"with isolcpus=managed_irq,domain,{s.cpu} irqaffinity=<the other CPUs>; "
                "docs/deploy.md, An isolated CPU)"
            )
            rows.append(CheckResult(name, "warn", f"{s.describe()}: {how}"))
    return rows


def check_preemption(p: Preemption, release: str) -> CheckResult:
    """The kernel's preemption model for a SCHED_FIFO loop (`hil.runtime.kernel`): pass for
    PREEMPT_RT and full/lazy preemption, warn for voluntary, none or unknown."""
    if p.prompt:
        return CheckResult("realtime: kernel", "pass", f"preemption {p.describe()}, {release}")
    return CheckResult(
        "realtime: kernel",
        "warn",
        f"preemption {p.describe()}, {release}: a woken SCHED_FIFO loop waits while other "
        "tasks run kernel code (ms stalls); boot with preempt=full or use a PREEMPT_RT kernel",
    )


def check_start(cfg: NodeConfig) -> CheckResult:
    """``loop.start``: on a real bus (not python-can's virtual one, not a vcan), ``auto``
    warns: the controller would start the rig by itself once every device is valid."""
    buses = (cfg.buses.valves, cfg.buses.sensors)
    real = [b.name for b in buses if b.interface != "virtual" and not b.channel.startswith("vcan")]
    if cfg.loop.start == "operator":
        return CheckResult("start", "pass", "operator: RUNNING only on a reset press at the rig")
    if not real:
        return CheckResult("start", "pass", "auto (virtual buses)")
    return CheckResult(
        "start",
        "warn",
        f"auto on {', '.join(real)}: the controller starts the rig by itself once every device "
        'is valid; set [loop] start = "operator"',
    )


def check_kernels() -> CheckResult:
    """The compiled kernels of the controller's cycle run (`hil.native`): the control law's
    and the codec's. A warning if either is pure Python.

    Pure Python computes the same commands and frames bit for bit, with less of the cycle's
    margin.
    """
    wanted = ("controller.law_kernel", "hil.can.codec_kernel")
    rows = [s for s in native.status() if s.module in wanted]
    pure = [s for s in rows if not s.compiled]
    shown = pure or rows
    detail = "; ".join(f"{s.module}: {s.reason}" for s in shown)
    return CheckResult("kernels", "warn" if pure else "pass", detail)


# -- all together ----------------------------------------------------------------------------
def run_doctor(
    config: str | Path,
    *,
    listen_s: float | None = None,
    min_free_bytes: int = DEFAULT_MIN_FREE_BYTES,
    realtime: bool = True,
) -> DoctorReport:
    """Run every check of the module docstring on a node configuration file.

    Parameters
    ----------
    config : path
        Node configuration TOML (`hil.nodeconfig.load_node_config`).
    listen_s : float, optional
        How long to listen for the devices, s (default: `listen_time_s`).
    min_free_bytes : int
        Free space the log folder needs, bytes.
    realtime : bool
        Also try the real-time settings (in a child process).

    Raises
    ------
    ConfigError
        The configuration file does not load (nothing else can be checked).
    """
    cfg = load_node_config(config)
    checks = [CheckResult("config", "pass", f"{config} loaded")]
    rig_result, n_legs = check_rig(cfg)
    checks.append(rig_result)
    dbc_results, dbs = check_dbc()
    checks.extend(dbc_results)
    available: dict[str, bool] = {}
    for role in ROLES:
        bus: BusConfig = getattr(cfg.buses, role)
        if bus.interface == "socketcan":
            rows = check_socketcan(role, bus)
            checks.extend(rows)
            available[role] = rows[0].status == "pass"
        else:
            available[role] = True  # the open in check_devices is the check
    checks.extend(check_devices(cfg, dbs, n_legs, available, listen_s))
    checks.append(check_log(cfg, min_free_bytes))
    checks.append(check_start(cfg))
    checks.append(check_kernels())
    if realtime:
        checks.extend(check_realtime(cfg))
    return DoctorReport(str(config), tuple(checks))


__all__ = [
    "CheckResult",
    "DoctorReport",
    "check_isolation",
    "check_kernels",
    "check_log",
    "check_preemption",
    "check_realtime",
    "check_socketcan",
    "consumed",
    "device_name",
    "parse_ip_link",
    "run_doctor",
]
