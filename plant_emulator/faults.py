"""Faults the emulator can inject, each active over a time window of the run.

A fault is written ``KIND[:TARGET][=VALUE][@START[-END]]`` (times in s; END omitted: to the
end of the run; no window: the whole run), e.g. ``crc:POS_1@10-12`` or ``noise:POS_1=0.001@5``.
``MSG`` is a message the emulator sends (``POS_i``, ``PRES_i``, ``VALVE_STATUS_i``, ``ESTOP``
— on both buses), ``LEG`` a leg number 1..4:

- ``crc:MSG`` — the frame's CRC byte is inverted (the E2E check must reject it);
- ``dropout:MSG`` — the frame is not sent (the timeout check must catch it);
- ``counter:MSG`` — the alive counter is frozen at its value in the window's first frame and
  the profile-2 CRC recomputed over the frozen counter, so that the counter check, not the
  CRC check, rejects the repeats (the packer's own counter keeps running: after the window
  the counter jumps);
- ``delay:MSG=N`` — each frame goes out N frames of that message late (N loop cycles for the
  per-cycle ``POS_i``/``PRES_i``/``VALVE_STATUS_i``), in order; the window's first N frames
  leave a gap, and at its end the held frames go out at once, before the current one;
- ``stuck:LEG`` — the leg's sensors repeat the values they had when the fault started;
- ``noise:MSG[.SIG]=SIGMA`` — gaussian noise of standard deviation SIGMA in the signal's
  unit (m, m/s, Pa) on ``Position``/``Velocity`` of ``POS_i`` or ``P1``/``P2`` of ``PRES_i``
  (both signals when ``.SIG`` is omitted); deterministic: drawn from ``(seed, fault, t_ns)``;
- ``drift:MSG[.SIG]=RATE`` — the signal reads ``RATE * (t - START)`` off, RATE in its unit
  per second;
- ``offset:MSG[.SIG]=VALUE`` — the signal reads VALUE off, in its unit (a miscalibrated
  sensor, or, from the controller's side, a leg that stands away from where it reads);
- ``valve_stuck:LEG[=PCT]`` — the valve's spool stops following its setpoint: held at the
  target it had when the fault started, or at PCT % of x_v,max (the driver still reports
  its state, the status frame the real spool position);
- ``supply:FACTOR`` — the supply pressure ``p_s`` is multiplied by FACTOR (0 < FACTOR <= 2);
- ``flood:BUS[.ID]=RATE`` — RATE frames/s (at most 20000) of an 8-byte frame with an ID no
  node consumes (default 0x7FF, lowest priority; e.g. ``flood:valves.0x001=8000`` for a
  highest-priority flood) on ``valves`` or ``sensors``;
- ``status:MSG=CODE`` — the sensor reports its ``Status`` as CODE (``POS_i``: 1 INIT,
  2 NO_MAGNET, 3 OUT_OF_RANGE, 4 FAULT; ``PRES_i``: 1 INIT, 2 OUT_OF_RANGE, 3 FAULT) in
  well-formed frames, its readings unchanged;
- ``estop`` — the E-stop panel requests a stop.

Pure functions of (frame or state, t_ns) apart from the state the kinds name (the frozen
counter, the stuck values, the held frames): the same run with the same plan gives the same
frames. A bad spec raises a one-line `ConfigError` naming it.
"""

from __future__ import annotations

import functools
import math
import re
from collections import deque
from dataclasses import dataclass, field
from typing import Final

import can
import numpy as np

from hil.can.database import load_bus
from hil.can.e2e import Profile2Crc
from hil.can.layout import message_layout
from hil.errors import ConfigError
from hil.scenario import MAX_DURATION_S

KINDS: Final = (
    "crc",
    "dropout",
    "counter",
    "delay",
    "stuck",
    "noise",
    "drift",
    "offset",
    "valve_stuck",
    "supply",
    "flood",
    "status",
    "estop",
)
_FRAME_KINDS: Final = ("crc", "dropout", "counter", "delay")
_LEG_KINDS: Final = ("stuck", "valve_stuck")
_SIGNAL_KINDS: Final = ("noise", "drift", "offset")
#: Columns of the emulator's measurement array ``(y, ydot, p1, p2)`` per sensor signal.
SIGNAL_COLUMNS: Final = {
    "POS": {"Position": 0, "Velocity": 1},
    "PRES": {"P1": 2, "P2": 3},
}
FLOOD_DEFAULT_ID: Final = 0x7FF
#: The most frames a ``delay`` fault holds back (10 s of a 1 ms message).
MAX_DELAY_FRAMES: Final = 10_000
FLOOD_MAX_RATE_HZ: Final = 20_000.0
SUPPLY_MAX_FACTOR: Final = 2.0
NO_END_NS: Final = 2**62

_FLOAT = r"(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_WINDOW = re.compile(rf"({_FLOAT})(?:-({_FLOAT}))?")


@dataclass(frozen=True)
class Fault:
    """One injected fault over ``[start_ns, end_ns)``.

    Attributes
    ----------
    kind : str
        One of `KINDS`.
    target : str
        Message, ``MSG.SIG``, leg number, ``BUS.ID`` or "" (see the module docstring).
    start_ns, end_ns : int
        Window [ns]; ``end_ns`` is `NO_END_NS` for "to the end of the run".
    value : float or None
        The number after ``=`` (for ``supply``: the factor), None when absent.
    spec : str
        The text it was parsed from.
    """

    kind: str
    target: str
    start_ns: int
    end_ns: int
    value: float | None = None
    spec: str = ""

    def active(self, t_ns: int) -> bool:
        """True while the fault is injected."""
        return self.start_ns <= t_ns < self.end_ns


@functools.cache
def _sent_messages() -> dict[str, tuple[str, ...]]:
    """Messages the emulator sends (its devices' frames) and the buses they go on."""
    out: dict[str, tuple[str, ...]] = {}
    for bus in ("valves", "sensors"):
        for m in load_bus(bus).messages:
            if m.senders and "CTRL" not in m.senders and m.name != "CTRL_RESET":
                out[m.name] = (*out.get(m.name, ()), bus)
    return out


@functools.cache
def _crc(name: str) -> Profile2Crc | None:
    """The profile-2 CRC of message ``name`` (None when unprotected), as the packer uses it."""
    bus = _sent_messages()[name][0]
    db = load_bus(bus)
    return message_layout(db, db.get_message_by_name(name)).crc


@functools.cache
def _consumed_ids() -> frozenset[int]:
    """Every frame ID of either bus's database (a flood must use none of them)."""
    return frozenset(m.frame_id for bus in ("valves", "sensors") for m in load_bus(bus).messages)


def _window(text: str, window: str) -> tuple[int, int]:
    if not window:
        return 0, NO_END_NS
    m = _WINDOW.fullmatch(window)
    if m is None:
        raise ConfigError(f"--fault {text!r}: window must be @START[-END] in s, got {window!r}")
    start_s = float(m.group(1))
    end_s = float(m.group(2)) if m.group(2) else math.inf
    if not end_s > start_s:
        raise ConfigError(f"--fault {text!r}: window must have START < END")
    if start_s > MAX_DURATION_S or (m.group(2) and end_s > MAX_DURATION_S):
        raise ConfigError(f"--fault {text!r}: window times must be <= {MAX_DURATION_S:g} s")
    return round(start_s * 1e9), NO_END_NS if math.isinf(end_s) else round(end_s * 1e9)


def _number(text: str, raw: str) -> float:
    try:
        v = float(raw)
    except ValueError:
        raise ConfigError(f"--fault {text!r}: {raw!r} is not a number") from None
    if not math.isfinite(v):
        raise ConfigError(f"--fault {text!r}: value must be finite, got {raw!r}")
    return v


def _leg(text: str, target: str) -> None:
    if not target.isdigit() or f"POS_{target}" not in _sent_messages():
        raise ConfigError(f"--fault {text!r}: target must be a leg number 1..4, got {target!r}")


def _check(text: str, kind: str, target: str, value: float | None) -> None:
    """Raise `ConfigError` unless ``target`` and ``value`` suit ``kind``."""
    sent = _sent_messages()
    needs_value = kind in ("delay", "noise", "drift", "offset", "supply", "flood", "status")
    if needs_value and value is None:
        raise ConfigError(f"--fault {text!r}: {kind} needs a value (see `hil emulator --help`)")
    if not needs_value and kind != "valve_stuck" and value is not None:
        raise ConfigError(f"--fault {text!r}: {kind} takes no value")
    if kind in _FRAME_KINDS:
        if target not in sent:
            raise ConfigError(
                f"--fault {text!r}: {target!r} is not a frame the emulator sends "
                f"(known: {', '.join(sorted(sent))})"
            )
        if kind == "delay" and (
            value is None or value != int(value) or not 1 <= value <= MAX_DELAY_FRAMES
        ):
            raise ConfigError(
                f"--fault {text!r}: delay must be a whole number of frames 1..{MAX_DELAY_FRAMES}"
            )
    elif kind in _LEG_KINDS:
        _leg(text, target)
        if value is not None and not -100.0 <= value <= 100.0:
            raise ConfigError(f"--fault {text!r}: spool position must be -100..100 %")
    elif kind in _SIGNAL_KINDS:
        name, _, sig = target.partition(".")
        family = SIGNAL_COLUMNS.get(name.rsplit("_", 1)[0]) if name in sent else None
        if family is None or (sig and sig not in family):
            raise ConfigError(
                f"--fault {text!r}: target must be POS_i[.Position|.Velocity] or "
                f"PRES_i[.P1|.P2], got {target!r}"
            )
        if kind == "noise" and not (value is not None and value > 0):
            raise ConfigError(f"--fault {text!r}: noise sigma must be > 0")
    elif kind == "status":
        top = {"POS": 4, "PRES": 3}.get(target.rsplit("_", 1)[0]) if target in sent else None
        if top is None:
            raise ConfigError(f"--fault {text!r}: target must be POS_i or PRES_i, got {target!r}")
        if value is None or value != int(value) or not 1 <= value <= top:
            raise ConfigError(f"--fault {text!r}: {target} status must be a code 1..{top}")
    elif kind == "supply":
        if not (value is not None and 0 < value <= SUPPLY_MAX_FACTOR):
            raise ConfigError(f"--fault {text!r}: supply factor must be in (0, 2]")
    elif kind == "flood":
        bus, _, fid = target.partition(".")
        if bus not in ("valves", "sensors"):
            raise ConfigError(f"--fault {text!r}: flood needs a bus, valves or sensors")
        if fid:
            _flood_id(text, fid)
        if not (value is not None and 0 < value <= FLOOD_MAX_RATE_HZ):
            raise ConfigError(f"--fault {text!r}: flood rate must be in (0, 20000] frames/s")


def _flood_id(text: str, fid: str) -> int:
    try:
        frame_id = int(fid, 0)
    except ValueError:
        raise ConfigError(f"--fault {text!r}: frame ID {fid!r} is not a number") from None
    if not 0 <= frame_id <= 0x7FF:
        raise ConfigError(f"--fault {text!r}: frame ID must be 0x000..0x7FF")
    if frame_id in _consumed_ids():
        raise ConfigError(f"--fault {text!r}: frame ID 0x{frame_id:03X} is in the rig's DBCs")
    return frame_id


def parse_fault(text: str) -> Fault:
    """Parse ``KIND[:TARGET][=VALUE][@START[-END]]`` (see the module docstring).

    Raises
    ------
    ConfigError
        Unknown kind, a target or value the kind does not take, or a bad window.
    """
    spec, _, window = text.strip().partition("@")
    head, _, raw_value = spec.partition("=")
    kind, _, target = head.partition(":")
    if kind not in KINDS:
        raise ConfigError(f"--fault {text!r}: unknown kind {kind!r} (known: {', '.join(KINDS)})")
    if kind == "supply":  # supply:FACTOR: the target is the value
        target, raw_value = "", raw_value or target
    value = _number(text, raw_value) if raw_value else None
    if kind not in ("estop", "supply") and not target:
        raise ConfigError(f"--fault {text!r}: {kind} needs a target, e.g. {kind}:POS_1")
    if kind == "estop" and target:
        raise ConfigError(f"--fault {text!r}: estop takes no target")
    _check(text, kind, target, value)
    start_ns, end_ns = _window(text, window)
    return Fault(kind, target, start_ns, end_ns, value, text)


@dataclass
class FaultPlan:
    """The faults of a run; the emulator asks it at each step.

    Parameters
    ----------
    faults : tuple of Fault
    seed : int
        Seed of the ``noise`` faults (with the fault's index and ``t_ns``).
    """

    faults: tuple[Fault, ...] = ()
    seed: int = 0
    _frozen_counter: dict[tuple[str, str], int] = field(default_factory=dict)
    _stuck: dict[int, np.ndarray] = field(default_factory=dict)
    _valve_held: dict[int, float] = field(default_factory=dict)
    _held: dict[tuple[str, str], deque[can.Message]] = field(default_factory=dict)
    _was_active: frozenset[int] = frozenset()

    @classmethod
    def parse(cls, texts: list[str] | tuple[str, ...], seed: int = 0) -> FaultPlan:
        """From command-line fault specs."""
        return cls(tuple(parse_fault(t) for t in texts), seed)

    def _find(self, kind: str, t_ns: int, target: str | None = None) -> Fault | None:
        for f in self.faults:
            if f.kind == kind and f.active(t_ns) and (target is None or f.target == target):
                return f
        return None

    def _active(self, kind: str, t_ns: int, target: str | None = None) -> bool:
        return self._find(kind, t_ns, target) is not None

    def check_legs(self, n_legs: int) -> None:
        """Raise `ConfigError` if a leg fault names a leg beyond the rig's ``n_legs``."""
        for f in self.faults:
            if f.kind in _LEG_KINDS and int(f.target) > n_legs:
                raise ConfigError(f"--fault {f.spec!r}: the rig has {n_legs} legs")
            if f.kind in (*_FRAME_KINDS, *_SIGNAL_KINDS, "status"):
                name = f.target.partition(".")[0]
                if name[-1].isdigit() and int(name.rsplit("_", 1)[1]) > n_legs:
                    raise ConfigError(f"--fault {f.spec!r}: the rig has {n_legs} legs")

    def changes(self, t_ns: int) -> list[str]:
        """Faults that started or ended since the last call, one line each (for the log)."""
        if not self.faults:
            return []
        now = frozenset(i for i, f in enumerate(self.faults) if f.active(t_ns))
        out = [f"fault injected: {self.faults[i].spec}" for i in sorted(now - self._was_active)]
        out += [f"fault cleared: {self.faults[i].spec}" for i in sorted(self._was_active - now)]
        self._was_active = now
        return out

    # -- frames -----------------------------------------------------------------------------
    def tamper(self, bus: str, name: str, msg: can.Message, t_ns: int) -> tuple[can.Message, ...]:
        """The frames that go on ``bus`` when ``msg`` (message ``name``) is sent at ``t_ns``.

        ``()`` when dropped or held back (``delay``); the frame itself, altered or not; or,
        when a ``delay`` window has ended, the held frames followed by this one.
        """
        if not self.faults:
            return (msg,)
        if self._active("dropout", t_ns, name):
            return ()
        key = (bus, name)
        if self._active("counter", t_ns, name):
            frozen = self._frozen_counter.setdefault(key, msg.data[1] & 0x0F)
            msg.data[1] = (msg.data[1] & 0xF0) | frozen
            crc = _crc(name)
            if crc is not None:
                msg.data[0] = crc(msg.data)
        else:
            self._frozen_counter.pop(key, None)
        if self._active("crc", t_ns, name):
            msg.data[0] ^= 0xFF
        delay = self._find("delay", t_ns, name)
        held = self._held.get(key)
        if delay is not None:
            assert delay.value is not None  # checked by parse_fault
            if held is None:
                held = self._held[key] = deque()
            held.append(msg)
            return (held.popleft(),) if len(held) > int(delay.value) else ()
        if held is not None:
            del self._held[key]
            return (*held, msg)
        return (msg,)

    def extra_frames(self, t_ns: int, period_ns: int) -> list[tuple[str, can.Message]]:
        """``(bus, frame)`` of the ``flood`` faults for the period ``[t_ns - period_ns, t_ns)``.

        The count is ``floor(t RATE) - floor((t - T) RATE)``, so over a run it is RATE per
        second exactly; the payload is the frame's running number (8 bytes, little-endian).
        """
        out: list[tuple[str, can.Message]] = []
        if not self.faults:
            return out
        for f in self.faults:
            if f.kind != "flood" or not f.active(t_ns) or t_ns < period_ns:
                continue
            assert f.value is not None  # checked by parse_fault
            bus, _, fid = f.target.partition(".")
            frame_id = _flood_id(f.spec, fid) if fid else FLOOD_DEFAULT_ID
            first = math.floor((t_ns - period_ns) * f.value / 1e9)
            last = math.floor(t_ns * f.value / 1e9)
            for k in range(first, last):
                data = bytearray((k & (2**64 - 1)).to_bytes(8, "little"))
                msg = can.Message(
                    timestamp=t_ns * 1e-9,
                    arbitration_id=frame_id,
                    is_extended_id=False,
                    data=data,
                    check=False,
                )
                out.append((bus, msg))
        return out

    # -- plant and sensors ------------------------------------------------------------------
    def measurements(self, t_ns: int, x: np.ndarray) -> np.ndarray:
        """Sensor values, shape ``(n_legs, 4)`` of (y, ydot, p1, p2), as the sensors report them.

        ``stuck`` first, then ``drift``, ``offset`` and ``noise`` in the plan's order; the input
        is not modified.
        """
        if not self.faults:
            return x
        out = x.copy()
        for leg in range(x.shape[0]):
            if self._active("stuck", t_ns, str(leg + 1)):
                out[leg] = self._stuck.setdefault(leg, x[leg].copy())
            else:
                self._stuck.pop(leg, None)
        for i, f in enumerate(self.faults):
            if f.kind not in _SIGNAL_KINDS or not f.active(t_ns):
                continue
            assert f.value is not None  # checked by parse_fault
            name, _, sig = f.target.partition(".")
            family, leg_text = name.rsplit("_", 1)
            leg = int(leg_text) - 1
            if leg >= x.shape[0]:
                continue
            cols = SIGNAL_COLUMNS[family]
            idx = [cols[sig]] if sig else list(cols.values())
            if f.kind == "drift":
                out[leg, idx] += f.value * (t_ns - f.start_ns) / 1e9
            elif f.kind == "offset":
                out[leg, idx] += f.value
            else:
                rng = np.random.default_rng([self.seed, i, t_ns])
                out[leg, idx] += f.value * rng.standard_normal(len(idx))
        return out

    def valve_targets(self, t_ns: int, targets: np.ndarray, spool_limit_m: float) -> np.ndarray:
        """Spool targets (m, shape ``(n_legs,)``) as the valves follow them (``valve_stuck``)."""
        if not self.faults:
            return targets
        out = targets.copy()
        for leg in range(targets.shape[0]):
            f = self._find("valve_stuck", t_ns, str(leg + 1))
            if f is None:
                self._valve_held.pop(leg, None)
                continue
            if f.value is not None:
                out[leg] = f.value / 100.0 * spool_limit_m
            else:
                out[leg] = self._valve_held.setdefault(leg, float(targets[leg]))
        return out

    def supply_factor(self, t_ns: int) -> float:
        """Factor on the supply pressure at ``t_ns`` (1 without a ``supply`` fault)."""
        f = self._find("supply", t_ns)
        return 1.0 if f is None or f.value is None else f.value

    def status(self, name: str, t_ns: int) -> int:
        """The ``Status`` sensor ``name`` reports at ``t_ns`` (0, OK, without a fault)."""
        f = self._find("status", t_ns, name)
        return 0 if f is None or f.value is None else int(f.value)

    def estop(self, t_ns: int) -> bool:
        """True while the E-stop panel requests a stop."""
        return self._active("estop", t_ns)


__all__ = ["KINDS", "Fault", "FaultPlan", "parse_fault"]
