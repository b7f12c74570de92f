"""Process replay (openpilot's idea): run the current controller on a log's recorded inputs.

The controller's MCAP log holds every frame it received and sent, in the order it did so,
each stamped with the cycle time it was handled at. `check_controller` rebuilds the
controller node from the configuration and rig parameters recorded in the log, feeds it the
recorded received frames at their recorded times, runs a cycle wherever the recording shows
the controller sending, and compares what the current code sends with what was recorded. A
real-time log also holds the loop's missed deadlines (``/controller/loop``, written in the
cycles where their total grew); they are noted to the node where it noted them, so the
overrun budget (``CYCLE_OVERRUN``) and the heartbeat's ``CycleOverruns`` replay too.

A change in the control law, the state machine, the checks or the codec shows up as a
difference: exactly equal bytes, or a spool setpoint within ``tolerance_pct`` of the stroke.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
from can import BusABC

from controller.node import ControllerNode
from hil.config import DEFAULT_RIG, RigParams
from hil.errors import LogFileError
from hil.logs.frames import frame_from_record
from hil.logs.reader import LogFile
from hil.logs.schemas import CONTROLLER_LOOP_TOPIC, frame_topic_bus, loop_counts
from hil.nodeconfig import NodeConfig
from hil.units import load_dataclass, merge


class SinkBus(BusABC):
    """A bus that keeps what is sent and never receives (the replayed node's outputs)."""

    def __init__(self, channel: str) -> None:
        self.sent: list[can.Message] = []
        super().__init__(channel=channel)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Keep ``msg``."""
        self.sent.append(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False


@dataclass
class Mismatch:
    """One frame the replayed controller sent differently."""

    t_s: float
    message: str
    recorded: str
    replayed: str


@dataclass
class ReplayReport:
    """Outcome of `check_controller`."""

    cycles: int = 0
    frames: int = 0
    identical: int = 0
    max_spool_diff_pct: float = 0.0
    mismatches: list[Mismatch] = field(default_factory=list)
    tolerance_pct: float = 0.0

    @property
    def ok(self) -> bool:
        """True when every frame matched (bytes, or spool within tolerance)."""
        return self.frames > 0 and not self.mismatches

    def as_dict(self) -> dict[str, Any]:
        """JSON-able figures (first 20 mismatches)."""
        d = dataclasses.asdict(self)
        d["mismatches"] = d["mismatches"][:20]
        d["mismatch_count"] = len(self.mismatches)
        d["ok"] = self.ok
        return d


def _strip_none(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _strip_none(v) for k, v in d.items() if v is not None}
    return d


#: Keys of older logs' node configurations that no longer exist (none changed the run).
_RETIRED_KEYS: tuple[tuple[str, str], ...] = (("loop", "overrun_budget"),)  # never read
#: Keys newer than some logs, with the value that gives what those logs ran under (a log
#: without ``limits.overrun_window`` counted its missed deadlines since the start).
_BEFORE_KEYS: tuple[tuple[str, str, Any], ...] = (("limits", "overrun_window", 0.0),)


def _retired(cfg_data: Any) -> Any:
    """``cfg_data`` without `_RETIRED_KEYS` and with `_BEFORE_KEYS` where missing, so a log
    made before those changes replays as it ran."""
    if not isinstance(cfg_data, dict):
        return cfg_data
    out = dict(cfg_data)
    for section, key in _RETIRED_KEYS:
        if isinstance(out.get(section), dict) and key in out[section]:
            out[section] = {k: v for k, v in out[section].items() if k != key}
    for section, key, value in _BEFORE_KEYS:
        if isinstance(out.get(section), dict) and key not in out[section]:
            out[section] = {**out[section], key: value}
    return out


def recorded_config(log: LogFile) -> tuple[NodeConfig, RigParams]:
    """The node configuration and rig parameters a controller log was made with."""
    meta = log.metadata()
    node = meta.get("run", {}).get("node")
    if node is not None and node != "controller":
        raise LogFileError(
            f"{log.path}: a log of the {node} node; check-controller replays a controller's "
            "log (controller.mcap)"
        )
    try:
        cfg_data = json.loads(meta["config"]["node_config"])
    except (KeyError, json.JSONDecodeError) as err:
        raise LogFileError(f"{log.path}: no recorded node configuration (not a node log?)") from err
    cfg = load_dataclass(NodeConfig, _retired(_strip_none(cfg_data)), "recorded config")
    attachments = {name: data for name, _media, data in log.attachments()}
    if DEFAULT_RIG not in attachments:
        raise LogFileError(f"{log.path}: no rig parameters attached")
    try:
        rig_data = tomllib.loads(attachments[DEFAULT_RIG].decode())
        for name, data in attachments.items():
            if name.startswith("override-"):
                rig_data = merge(rig_data, tomllib.loads(data.decode()))
    except ValueError as err:  # not UTF-8, not TOML, an integer tomllib will not convert
        msg = str(err)[:120]
        raise LogFileError(f"{log.path}: the attached rig parameters do not read: {msg}") from err
    rig = load_dataclass(RigParams, rig_data, "recorded rig")
    return cfg, rig


def recorded_scenario(log: LogFile, name: str) -> str | None:
    """The scenario file a controller log was made with, as the node attached it
    (``scenario-<file name>``, `hil.session.open_log`, whatever its suffix); None for a
    built-in scenario.

    The replay uses this copy, not the file at the recorded path: that may have changed
    since (a false verdict on the controller) or not be there (another folder, machine).
    """
    from hil.scenario import BUILTIN

    if name in BUILTIN:
        return None
    wanted = f"scenario-{Path(name).name}"
    for att_name, _media, data in log.attachments():
        if att_name == wanted:
            try:
                return data.decode("utf-8")
            except UnicodeDecodeError:
                raise LogFileError(f"{log.path}: the attached {wanted} is not UTF-8") from None
    raise LogFileError(f"{log.path}: scenario {name} is not attached (no {wanted})")


def _inputs(log: LogFile) -> Iterator[tuple[str, can.Message | int, int]]:
    """Frames in the order the node handled them (file order), with their cycle times, and
    the loop's overrun totals (``/controller/loop``, an int) where the node noted them."""
    topics = log.frame_topics()
    has_loop = any(t.topic == CONTROLLER_LOOP_TOPIC for t in log.topics())
    for topic, t_ns, record in log.messages(
        [*topics, CONTROLLER_LOOP_TOPIC] if has_loop else topics, log_time_order=False
    ):
        try:
            if topic == CONTROLLER_LOOP_TOPIC:
                item: can.Message | int = loop_counts(record)[0]
            else:
                item = frame_from_record(record)
        except (KeyError, TypeError, ValueError) as err:
            raise LogFileError(
                f"{log.path}: bad record on {topic} at t_ns={t_ns}: {type(err).__name__}: {err}"
            ) from err
        yield (topic if isinstance(item, int) else frame_topic_bus(topic) or ""), item, t_ns


def _decode(db: Any, msg: can.Message) -> dict[str, float]:
    values = db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
    return {k: float(v) for k, v in values.items()}


def check_controller(
    log: LogFile,
    *,
    tolerance_pct: float = 0.0,
    make_params: Callable[[NodeConfig, RigParams], Any] | None = None,
    progress: Callable[[int], None] | None = None,
) -> ReplayReport:
    """Replay the controller log ``log`` through the current controller; compare outputs.

    Parameters
    ----------
    log : LogFile
        A controller's log (``controller.mcap``).
    tolerance_pct : float
        Allowed difference of a ``SpoolSetpoint`` in % of the spool stroke (0: bytes equal).
    make_params : callable, optional
        Builds the control law from (config, rig); default `hil.session.design` for the
        recorded scenario (a task-space scenario has its own design).
    """
    from hil.scenario import load_scenario
    from hil.session import design

    cfg, rig = recorded_config(log)
    scenario = load_scenario(
        cfg.scenario.name,
        rig.n_legs,
        cfg.scenario.duration,
        text=recorded_scenario(log, cfg.scenario.name),
    )
    params = make_params(cfg, rig) if make_params is not None else design(cfg, rig, scenario)
    buses = {"valves": SinkBus("valves"), "sensors": SinkBus("sensors")}
    node = ControllerNode(rig, cfg, scenario, buses, params)
    db = node.db["valves"]
    names = {m.frame_id: m.name for m in db.messages}
    report = ReplayReport(tolerance_pct=tolerance_pct)
    period = cfg.loop.period_ns
    cycled_t: int | None = None
    produced: list[can.Message] = []
    try:
        for n, (bus, msg, t_ns) in enumerate(_inputs(log)):
            if progress is not None and n % 10_000 == 0:
                progress(n)
            if isinstance(msg, int):  # the loop's missed deadlines, noted before the cycle
                node.note_overruns(msg)
                continue
            if msg.is_rx:
                node.on_frame(bus, msg, t_ns)
                continue
            if t_ns != cycled_t:
                buses["valves"].sent.clear()
                node.cycle(round(t_ns / period), t_ns)
                produced = list(buses["valves"].sent)
                cycled_t = t_ns
                report.cycles += 1
            report.frames += 1
            mine = next((m for m in produced if m.arbitration_id == msg.arbitration_id), None)
            name = names.get(msg.arbitration_id, f"0x{msg.arbitration_id:X}")
            if mine is not None:
                produced.remove(mine)
            if mine is not None and bytes(mine.data) == bytes(msg.data):
                report.identical += 1
                continue
            if mine is not None and name.startswith("VALVE_CMD"):
                a = _decode(db, msg)
                b = _decode(db, mine)
                same_rest = all(a[k] == b[k] for k in a if k not in ("SpoolSetpoint", "CRC"))
                diff = abs(a["SpoolSetpoint"] - b["SpoolSetpoint"])
                report.max_spool_diff_pct = max(report.max_spool_diff_pct, diff)
                if same_rest and diff <= tolerance_pct:
                    continue
            report.mismatches.append(
                Mismatch(
                    t_s=t_ns / 1e9,
                    message=name,
                    recorded=bytes(msg.data).hex(),
                    replayed="(not sent)" if mine is None else bytes(mine.data).hex(),
                )
            )
    finally:  # also when a bad record ends the replay
        for sink in buses.values():
            sink.shutdown()
    if report.frames == 0:
        raise LogFileError(f"{log.path}: no frames sent by a controller in this log")
    return report
