"""``hil log info``: the figures of one log in a single pass.

Duration, topics and counts, frame rate of every (bus, id, direction) against its DBC period
(from the DBCs attached to the log), events (check failures, faults, state changes, drops),
controller mode changes, loop-period statistics, missed loop deadlines (``/controller/loop``)
and the tracking error max/RMS of each leg (from ``/controller/state``: ``e = y_ref - y``).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final

from hil.errors import DbcError, HilError, LogFileError
from hil.logs.dbcs import FrameDecoder, decoder_from_attachments
from hil.logs.reader import LogFile, with_progress
from hil.logs.schemas import (
    CONTROLLER_LOOP_TOPIC,
    CONTROLLER_STATE_TOPIC,
    EVENTS_TOPIC,
    WRITER_STATS_METADATA,
    EventKind,
    LogLevel,
    frame_topic_bus,
    loop_counts,
)

#: A measured period within this fraction of the DBC period counts as on time.
PERIOD_TOLERANCE: Final = 0.10
_DROPPED_RE: Final = re.compile(r"dropped (\d+) items")


@dataclass
class _IdStats:
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0
    max_gap_ns: int = 0

    prev_ns: int = 0

    def add(self, t_ns: int) -> None:
        """One occurrence at ``t_ns`` (file order: mostly, not strictly, time order)."""
        if self.count:
            self.max_gap_ns = max(self.max_gap_ns, t_ns - self.prev_ns)
            self.first_ns = min(self.first_ns, t_ns)
            self.last_ns = max(self.last_ns, t_ns)
        else:
            self.first_ns = self.last_ns = t_ns
        self.prev_ns = t_ns
        self.count += 1


@dataclass
class _LegStats:
    n: int = 0
    sum_sq: float = 0.0
    max_abs: float = 0.0

    def add(self, e: float) -> None:
        if math.isfinite(e):
            self.n += 1
            self.sum_sq += e * e
            self.max_abs = max(self.max_abs, abs(e))


def _level_name(value: Any) -> str:
    try:
        return LogLevel(int(value)).name
    except (TypeError, ValueError):
        return str(value)


def _errors_of(record: dict[str, Any]) -> list[float]:
    if "e" in record:
        return [float(x) if x is not None else math.nan for x in record["e"]]
    if "y_ref" in record and "y" in record:
        return [
            math.nan if r is None or y is None else float(r) - float(y)
            for r, y in zip(record["y_ref"], record["y"], strict=False)
        ]
    return []


class _Accumulator:
    """Running figures over the messages of one log, in log-time order."""

    def __init__(self, start_ns: int, after_ns: int) -> None:
        self.start_ns = start_ns
        self.after_ns = after_ns
        self.ids: dict[tuple[str, int, bool, str], _IdStats] = {}
        self.legs: list[_LegStats] = []
        self.events: dict[str, list[dict[str, Any]]] = {
            "check_failures": [],
            "faults": [],
            "state_changes": [],
            "warnings": [],
        }
        self.level_counts: dict[str, int] = {}
        self.dropped = 0
        self.modes: list[dict[str, Any]] = []
        self.last_mode: object = _NO_MODE
        self.loop = _IdStats()
        self.loop_sum_sq = 0.0
        self.max_lag_ns: int | None = None
        self.overruns: dict[str, Any] | None = None  # from /controller/loop

    def add(self, topic: str, t_ns: int, rec: dict[str, Any]) -> None:
        bus = frame_topic_bus(topic)
        if bus is not None:
            key = (bus, int(rec["id"]), bool(rec.get("extended")), str(rec.get("dir", "rx")))
            stats = self.ids.get(key)
            if stats is None:
                stats = self.ids[key] = _IdStats()
            stats.add(t_ns)
        elif topic == EVENTS_TOPIC:
            self.event(t_ns, rec)
        elif topic == CONTROLLER_STATE_TOPIC:
            self.controller(t_ns, rec)
        elif topic == CONTROLLER_LOOP_TOPIC:
            seen = self.overruns
            missed, counted = loop_counts(rec)
            self.overruns = {
                "missed": missed,
                "max_counted": counted if seen is None else max(seen["max_counted"], counted),
                "last_t_s": (t_ns - self.start_ns) / 1e9,
            }

    def event(self, t_ns: int, rec: dict[str, Any]) -> None:
        level = _level_name(rec.get("level", 0))
        self.level_counts[level] = self.level_counts.get(level, 0) + 1
        kind = rec.get("kind", EventKind.INFO)
        item = {
            "t_s": (t_ns - self.start_ns) / 1e9,
            "level": level,
            "name": str(rec.get("name", "")),
            "message": str(rec.get("message", "")),
        }
        if kind == EventKind.CHECK_FAILURE:
            self.events["check_failures"].append(item)
        elif kind == EventKind.FAULT:
            self.events["faults"].append(item)
        elif kind == EventKind.STATE:
            self.events["state_changes"].append(item)
        elif kind == EventKind.DROP:
            m = _DROPPED_RE.search(str(item["message"]))
            self.dropped += int(m.group(1)) if m else 0
        elif level in ("WARNING", "ERROR", "FATAL"):
            self.events["warnings"].append(item)

    def controller(self, t_ns: int, rec: dict[str, Any]) -> None:
        loop = self.loop
        if loop.count:
            gap = t_ns - loop.prev_ns
            self.loop_sum_sq += float(gap) * gap
        loop.add(t_ns)
        if "lag_ns" in rec:
            lag = int(rec["lag_ns"])
            self.max_lag_ns = lag if self.max_lag_ns is None else max(self.max_lag_ns, lag)
        mode = rec.get("mode", self.last_mode)
        if mode != self.last_mode:
            self.modes.append({"t_s": (t_ns - self.start_ns) / 1e9, "mode": mode})
            self.last_mode = mode
        if t_ns >= self.after_ns:
            errs = _errors_of(rec)
            while len(self.legs) < len(errs):
                self.legs.append(_LegStats())
            for leg, e in zip(self.legs, errs, strict=False):
                leg.add(e)


_NO_MODE: Final = object()


def summarize(
    log: LogFile,
    *,
    decoder: FrameDecoder | None = None,
    after_s: float = 0.0,
    tick: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Figures of ``log`` as a JSON-able dict (see docs/logs.md for the fields).

    Parameters
    ----------
    log : LogFile
        The opened log.
    decoder : FrameDecoder, optional
        DBCs for the frame periods (default: the DBC files attached to the log).
    after_s : float
        Tracking errors only from this time on, relative to the first message [s] (to leave
        out the transient, e.g. 20 for the paper's 20-30 s window).
    tick : callable, optional
        Progress callback (messages read).

    Raises
    ------
    LogFileError
        A record does not have the fields of its topic's schema.
    """
    out: dict[str, Any] = {"file": log.path, "library": log.header.library}
    dbc_error = None
    if decoder is None:
        try:
            decoder = decoder_from_attachments(log.attachments())
        except DbcError as err:
            decoder, dbc_error = FrameDecoder([]), str(err)
    start, end = log.start_ns, log.end_ns
    out["start_ns"], out["end_ns"] = start, end
    out["duration_s"] = (end - start) / 1e9 if log.message_count else 0.0
    out["messages"] = log.message_count
    out["topics"] = [{"topic": t.topic, "schema": t.schema, "count": t.count} for t in log.topics()]
    meta = log.metadata()
    out["metadata"] = meta
    out["attachments"] = [
        {"name": n, "media_type": mt, "bytes": len(d)} for n, mt, d in log.attachments()
    ]
    acc = _Accumulator(start, start + round(after_s * 1e9))
    topic = ""
    try:
        for topic, t_ns, rec in with_progress(log.messages(log_time_order=False), tick):
            acc.add(topic, t_ns, rec)
    except (KeyError, TypeError, ValueError) as err:
        if isinstance(err, HilError):
            raise
        raise LogFileError(f"{log.path}: unexpected record on {topic}: {err!r}") from err

    out["frames"] = _frame_rows(acc.ids, decoder, _loop_period_s(meta))
    out["dbc_error"] = dbc_error
    out["events"] = {"counts_by_level": acc.level_counts, **acc.events}
    stats = meta.get(WRITER_STATS_METADATA, {})
    # the writer's count, when its parent closed the log; else the drop events' sum. A
    # writer whose parent ended without closing (killed) says so instead of a number.
    raw_dropped = str(stats.get("dropped", ""))
    out["dropped"] = int(raw_dropped) if raw_dropped.isdigit() else acc.dropped
    out["writer_closed"] = raw_dropped.isdigit()
    out["mode_changes"] = acc.modes
    out["loop"] = _loop_row(acc.loop, acc.loop_sum_sq, acc.max_lag_ns)
    out["overruns"] = acc.overruns
    out["tracking_after_s"] = after_s
    out["tracking"] = [
        {
            "leg": i + 1,
            "samples": s.n,
            "max_abs_e_m": s.max_abs if s.n else None,
            "rms_e_m": math.sqrt(s.sum_sq / s.n) if s.n else None,
        }
        for i, s in enumerate(acc.legs)
    ]
    return out


def _loop_period_s(meta: dict[str, dict[str, str]]) -> float | None:
    """The recording node's loop period [s] (``loop.rate`` of its config), None without it."""
    try:
        rate = float(json.loads(meta["config"]["node_config"])["loop"]["rate"])
    except (KeyError, TypeError, ValueError):
        return None
    return 1.0 / rate if math.isfinite(rate) and rate > 0 else None


def _loop_synchronous(msg: Any) -> bool:
    """The DBC's ``LoopSynchronous`` attribute of a cantools message (sent once per cycle)."""
    attrs = getattr(getattr(msg, "dbc", None), "attributes", None) or {}
    attr = attrs.get("LoopSynchronous")
    return bool(attr is not None and attr.value)


def _frame_rows(
    ids: dict[tuple[str, int, bool, str], _IdStats],
    decoder: FrameDecoder,
    loop_period_s: float | None = None,
) -> list[dict[str, Any]]:
    """Per identifier and direction: count, rate, and its period against the DBC's (a
    ``LoopSynchronous`` message's period is the recorded loop's, as the nodes send it)."""
    rows = []
    for (bus, ident, ext, direction), s in sorted(ids.items()):
        span_s = (s.last_ns - s.first_ns) / 1e9
        rate = (s.count - 1) / span_s if s.count > 1 and span_s > 0 else None
        msg = decoder.message_for(bus, ident, ext) if decoder else None
        period = msg.cycle_time / 1000.0 if msg is not None and msg.cycle_time else None
        if period is not None and loop_period_s is not None and _loop_synchronous(msg):
            period = loop_period_s
        ratio = (1.0 / rate) / period if rate and period else None
        rows.append(
            {
                "bus": bus,
                "id": ident,
                "id_hex": f"0x{ident:08X}" if ext else f"0x{ident:03X}",
                "extended": ext,
                "dir": direction,
                "message": msg.name if msg is not None else None,
                "count": s.count,
                "rate_hz": rate,
                "max_gap_s": s.max_gap_ns / 1e9 if s.count > 1 else None,
                "dbc_period_s": period,
                "period_ratio": ratio,
                "on_time": None if ratio is None else abs(ratio - 1.0) <= PERIOD_TOLERANCE,
            }
        )
    return rows


def _loop_row(loop: _IdStats, sum_sq: float, max_lag_ns: int | None) -> dict[str, Any] | None:
    if loop.count < 2:
        return None
    n = loop.count - 1
    mean = (loop.last_ns - loop.first_ns) / n
    var = max(0.0, sum_sq / n - mean * mean)
    return {
        "samples": loop.count,
        "mean_period_s": mean / 1e9,
        "std_period_s": math.sqrt(var) / 1e9,
        "max_period_s": loop.max_gap_ns / 1e9,
        "max_lag_s": None if max_lag_ns is None else max_lag_ns / 1e9,
    }


def _g(x: float | None, unit: str = "", fmt: str = ".4g") -> str:
    return "-" if x is None else f"{x:{fmt}}{unit}"


def _mm(x_m: float | None) -> str:
    return "-" if x_m is None else f"{x_m * 1e3:.4g} mm"


def format_summary(s: dict[str, Any]) -> str:
    """Human-readable text of `summarize`'s dict."""
    lines = [
        f"file        {s['file']}",
        f"written by  {s['library']}" + ("" if s["writer_closed"] else " (writer not closed)"),
        f"duration    {s['duration_s']:.3f} s, {s['messages']} messages, {s['dropped']} dropped",
        "topics:",
    ]
    lines += [f"  {t['topic']:32s} {t['count']:>10d}  {t['schema']}" for t in s["topics"]]
    if s["attachments"]:
        lines.append("attachments: " + ", ".join(a["name"] for a in s["attachments"]))
    if s["frames"]:
        lines.append("frames:")
        lines.append(
            f"  {'bus':10s} {'id':>10s} {'dir':3s} {'message':18s} {'count':>8s} "
            f"{'rate Hz':>9s} {'DBC Hz':>8s} {'max gap':>9s}"
        )
        for f in s["frames"]:
            dbc_hz = 1.0 / f["dbc_period_s"] if f["dbc_period_s"] else None
            flag = {True: "", False: "  OFF-RATE", None: ""}[f["on_time"]]
            lines.append(
                f"  {f['bus']:10s} {f['id_hex']:>10s} {f['dir']:3s} {f['message'] or '?':18s} "
                f"{f['count']:>8d} {_g(f['rate_hz']):>9s} {_g(dbc_hz):>8s} "
                f"{_g(f['max_gap_s'], ' s'):>9s}{flag}"
            )
    if s["dbc_error"]:
        lines.append(f"attached DBC unreadable: {s['dbc_error']}")
    ev = s["events"]
    counts = ", ".join(f"{k} {v}" for k, v in sorted(ev["counts_by_level"].items()))
    lines.append(f"events: {counts or 'none'}")
    for key, title in (
        ("check_failures", "check failures"),
        ("faults", "faults"),
        ("state_changes", "state changes"),
        ("warnings", "warnings/errors"),
    ):
        if ev[key]:
            lines.append(f"  {title} ({len(ev[key])}):")
            lines += [
                f"    {e['t_s']:10.3f} s  {e['level']:7s} {e['name']}: {e['message']}"
                for e in ev[key][:20]
            ]
            if len(ev[key]) > 20:
                lines.append(f"    ... {len(ev[key]) - 20} more")
    if s["mode_changes"]:
        lines.append(
            "controller modes: "
            + ", ".join(f"{m['mode']} @ {m['t_s']:.3f} s" for m in s["mode_changes"][:20])
        )
    if s["loop"]:
        lp = s["loop"]
        lines.append(
            f"control loop (schedule): {lp['samples']} samples, mean "
            f"{lp['mean_period_s'] * 1e3:.4g} ms, "
            f"std {lp['std_period_s'] * 1e3:.3g} ms, max {lp['max_period_s'] * 1e3:.4g} ms"
            + (f", max lag {lp['max_lag_s'] * 1e3:.3g} ms" if lp["max_lag_s"] is not None else "")
        )
    if s.get("overruns"):
        ov = s["overruns"]
        lines.append(
            f"missed deadlines: {ov['missed']} (last at {ov['last_t_s']:.3f} s; at most "
            f"{ov['max_counted']} counted at once against limits.overrun_budget)"
        )
    if s["tracking"]:
        lines.append(f"tracking error (t >= {s['tracking_after_s']:g} s):")
        for leg in s["tracking"]:
            lines.append(
                f"  leg {leg['leg']}: max |e| {_mm(leg['max_abs_e_m'])}, "
                f"RMS {_mm(leg['rms_e_m'])} ({leg['samples']} samples)"
            )
    return "\n".join(lines)
