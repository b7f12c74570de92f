"""``hil log replay``: put recorded frames back on one bus, or each recorded bus on its own.

Frame ``i`` is sent at ``start + (t_i - t_0) / speed`` on the monotonic clock, ``t_0`` being
the first frame sent and ``start`` the moment it is: one fixed schedule for every
destination, in log order across buses (so delays do not accumulate and the buses keep their
interleaving); the clock and sleep are injectable for tests. Frames can be limited to one
direction of the logging node (``tx``: what it sent, e.g. to stand in for the controller
with a controller log; ``rx``: what it received), taken from the record's ``dir``
(``msg.is_rx``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from contextlib import ExitStack
from dataclasses import dataclass, field
from typing import Any, Final, Literal

import can

from hil.errors import BusError, LogFileError

Direction = Literal["tx", "rx", "both"]
DIRECTIONS: Final = ("tx", "rx", "both")


@dataclass
class BusReplay:
    """What happened to the frames of one recorded bus.

    ``channel`` is the destination (None: not mapped, every frame counted in ``unmapped``);
    ``other_direction`` counts the frames left out by the direction filter and
    ``error_frames`` the error frames not sent (without ``error_frames=True``).
    """

    channel: str | None = None
    sent: int = 0
    unmapped: int = 0
    other_direction: int = 0
    error_frames: int = 0


@dataclass
class ReplayReport:
    """What `replay` / `replay_buses` sent; ``skipped`` counts the error frames not sent."""

    sent: int = 0
    skipped: int = 0
    max_late_s: float = 0.0
    direction: Direction = "both"
    buses: dict[str, BusReplay] = field(default_factory=dict)

    @property
    def unmapped(self) -> int:
        """Frames of recorded buses without a destination."""
        return sum(b.unmapped for b in self.buses.values())

    @property
    def other_direction(self) -> int:
        """Frames left out by the direction filter."""
        return sum(b.other_direction for b in self.buses.values())

    def nothing_sent(self, buses: str = "mapped buses") -> str | None:
        """Why no frame was sent, naming the filter that left nothing; None if one was.

        Parameters
        ----------
        buses : str
            What the destinations' buses are called in the message (``"mapped buses"``
            for ``--bus BUS=CHANNEL``).

        Returns
        -------
        str or None
            E.g. ``"the log has no tx frames on the mapped buses (sensors)"``: every frame
            of those buses was left out by the direction filter; or they were all error
            frames (give ``--error-frames``), or there were none.
        """
        if self.sent:
            return None
        read = {n: b for n, b in self.buses.items() if b.channel is not None}
        if not read:
            return "the log has no raw frames"
        seen = [n for n, b in read.items() if b.other_direction or b.error_frames]
        names = f"{buses} ({', '.join(seen or read)})"
        which = "" if self.direction == "both" else f"{self.direction} "
        errors = sum(b.error_frames for b in read.values())
        if errors:
            return (
                f"the {which}frames on the {names} are all error frames ({errors}); "
                "give --error-frames to send them"
            )
        if self.other_direction:
            return f"the log has no {which}frames on the {names}"
        return f"the log has no frames on the {names}"

    def as_dict(self) -> dict[str, Any]:
        """JSON figures (``max_late_s`` in seconds)."""
        return {
            "sent": self.sent,
            "skipped": self.skipped,
            "unmapped": self.unmapped,
            "other_direction": self.other_direction,
            "direction": self.direction,
            "max_late_s": self.max_late_s,
            "buses": {
                name: {
                    "channel": b.channel,
                    "sent": b.sent,
                    "unmapped": b.unmapped,
                    "other_direction": b.other_direction,
                    "error_frames": b.error_frames,
                }
                for name, b in self.buses.items()
            },
        }


def replay(
    frames: Iterable[can.Message],
    bus: can.BusABC,
    *,
    speed: float = 1.0,
    error_frames: bool = False,
    direction: Direction = "both",
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> ReplayReport:
    """Send ``frames`` (``timestamp`` in seconds) on ``bus`` at their timing scaled by ``speed``.

    Every frame goes to ``bus`` whatever its ``channel``; the report's per-bus counts are by
    ``msg.channel`` (the recorded bus of `LogFile.frames`). See `replay_buses`.
    """
    pairs = ((str(m.channel) if m.channel is not None else "", m) for m in frames)
    return replay_buses(
        pairs,
        bus,
        speed=speed,
        error_frames=error_frames,
        direction=direction,
        clock=clock,
        sleep=sleep,
    )


def replay_buses(
    frames: Iterable[tuple[str, can.Message]],
    routes: can.BusABC | Mapping[str, can.BusABC],
    *,
    speed: float = 1.0,
    error_frames: bool = False,
    direction: Direction = "both",
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    channels: Mapping[str, str] | None = None,
) -> ReplayReport:
    """Send recorded ``(bus, frame)`` pairs, each to its bus's destination, on one schedule.

    Parameters
    ----------
    frames : iterable of (str, can.Message)
        Recorded bus name and frame (``timestamp`` [s]), in log order across buses.
    routes : can.BusABC or mapping of str to can.BusABC
        One destination for every frame, or one per recorded bus (several buses may share a
        destination); the frames of a bus not in the mapping are counted, not sent.
    speed : float
        Time scale (2 = twice as fast); ``inf`` sends as fast as possible.
    error_frames : bool
        Also send error frames (skipped by default).
    direction : {"both", "tx", "rx"}
        Only the frames the logging node sent (``tx``) or received (``rx``).
    clock, sleep : callable
        Monotonic clock [s] and sleep [s].
    channels : mapping of str to str, optional
        Destination name per recorded bus, for the report (default: the bus's
        ``channel_info``).

    Raises
    ------
    LogFileError
        ``speed`` is not positive, or ``direction`` is none of tx, rx, both.
    BusError
        A destination refuses a frame.
    """
    if not speed > 0:
        raise LogFileError(f"replay: speed must be > 0, got {speed}")
    if direction not in DIRECTIONS:
        raise LogFileError(f"replay: direction must be tx, rx or both, got {direction!r}")
    single: can.BusABC | None
    mapping: Mapping[str, can.BusABC]
    if isinstance(routes, can.BusABC):
        single, mapping = routes, {}
    else:
        single, mapping = None, routes
    report = ReplayReport(direction=direction)

    def counts_of(name: str, dst: can.BusABC | None) -> BusReplay:
        counts = report.buses.get(name)
        if counts is None:
            label = (channels or {}).get(name)
            if label is None and dst is not None:
                label = str(dst.channel_info)
            counts = report.buses[name] = BusReplay(channel=label)
        return counts

    for name, mapped in mapping.items():  # mapped buses are reported even without frames
        counts_of(name, mapped)
    t_first: float | None = None
    start = 0.0
    for name, msg in frames:
        dst = single if single is not None else mapping.get(name)
        counts = counts_of(name, dst)
        if dst is None:
            counts.unmapped += 1
            continue
        if (direction == "tx" and msg.is_rx) or (direction == "rx" and not msg.is_rx):
            counts.other_direction += 1
            continue
        if msg.is_error_frame and not error_frames:
            counts.error_frames += 1
            report.skipped += 1
            continue
        if t_first is None:  # the schedule starts when the first frame to send is found
            t_first, start = msg.timestamp, clock()
        due = start + (msg.timestamp - t_first) / speed
        wait = due - clock()
        if wait > 0:
            sleep(wait)
        else:
            report.max_late_s = max(report.max_late_s, -wait)
        out = can.Message(
            arbitration_id=msg.arbitration_id,
            is_extended_id=msg.is_extended_id,
            is_remote_frame=msg.is_remote_frame,
            is_error_frame=msg.is_error_frame,
            is_fd=msg.is_fd,
            bitrate_switch=msg.bitrate_switch,
            error_state_indicator=msg.error_state_indicator,
            dlc=msg.dlc,
            data=msg.data,
            check=False,
        )
        try:
            dst.send(out)
        except can.CanError as err:
            raise BusError(
                f"replay: cannot send frame 0x{msg.arbitration_id:X} of bus {name} "
                f"to {counts.channel}: {err}"
            ) from err
        counts.sent += 1
        report.sent += 1
    return report


def parse_bus_args(specs: Iterable[str]) -> str | dict[str, str]:
    """``--bus`` arguments: one ``CHANNEL`` (every frame there) or ``BUS=CHANNEL`` pairs.

    Returns
    -------
    str or dict of str to str
        The one channel, or the destination channel of each recorded bus.

    Raises
    ------
    LogFileError
        No argument, both forms, two plain channels, an empty (or blank) part or a bus
        given twice.
    """
    specs = list(specs)
    if not specs:
        raise LogFileError("--bus: give CHANNEL, or BUS=CHANNEL for each recorded bus")
    pairs = [s.partition("=") for s in specs]
    mapped = [sep for _b, sep, _c in pairs if sep]
    if mapped and len(mapped) != len(specs):
        raise LogFileError(
            f"--bus {' '.join(specs)}: either one CHANNEL for every frame or BUS=CHANNEL "
            "for each bus, not both"
        )
    if not mapped:
        if len(specs) > 1:
            raise LogFileError(
                f"--bus {' '.join(specs)}: one CHANNEL only; to send each recorded bus to "
                "its own channel give BUS=CHANNEL"
            )
        if not specs[0].strip():
            raise LogFileError("--bus: empty channel")
        return specs[0].strip()
    out: dict[str, str] = {}
    for spec, (raw_bus, _sep, raw_channel) in zip(specs, pairs, strict=True):
        bus, channel = raw_bus.strip(), raw_channel.strip()
        if not bus or not channel:
            raise LogFileError(f"--bus {spec}: expected BUS=CHANNEL, e.g. valves=vcan0")
        if bus in out:
            raise LogFileError(f"--bus {spec}: bus {bus} given twice")
        out[bus] = channel
    return out


def open_bus(channel: str, interface: str) -> can.BusABC:
    """Open the destination bus; failures -> `BusError`."""
    try:
        return can.Bus(channel=channel, interface=interface)
    except (can.CanError, OSError, ValueError, ImportError) as err:
        raise BusError(f"cannot open CAN bus {interface}:{channel}: {err}") from err


def open_buses(
    channels: Mapping[str, str], interface: str, stack: ExitStack
) -> dict[str, can.BusABC]:
    """One python-can bus per distinct channel of ``channels`` (recorded bus -> channel).

    The buses are shut down when ``stack`` closes (also when opening a later one fails).

    Returns
    -------
    dict of str to can.BusABC
        The destination of each recorded bus.
    """
    opened: dict[str, can.BusABC] = {}
    for channel in dict.fromkeys(channels.values()):
        opened[channel] = stack.enter_context(open_bus(channel, interface))
    return {bus: opened[channel] for bus, channel in channels.items()}
