"""Configuration of the controller and emulator nodes (TOML -> typed, frozen dataclasses).

One file describes a deployment: the bus of each role, the loop, timeouts, the scenario,
logging and real-time settings. ``hil controller --config FILE`` and ``hil emulator --config
FILE`` read it; ``hil run`` builds one from its flags. Unknown keys, wrong units and impossible
values are rejected with a one-line `ConfigError` naming the key. See ``deploy/`` for an
example and ``docs/deploy.md`` for every key.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Literal

from hil.can.bus import BusConfig
from hil.errors import ConfigError
from hil.units import NONNEGATIVE, Check, load_dataclass, quantity

TimingMode = Literal["realtime", "lockstep"]
#: How a run starts: ``auto`` READY as soon as every device is valid; ``operator`` only on a
#: press of the reset button (``CTRL_RESET``) then, at the rig.
StartMode = Literal["auto", "operator"]
ROLES: tuple[str, ...] = ("valves", "sensors")
_ANY: Check = lambda x: True  # noqa: E731  (signed quantities)
MAX_OVERRUN_WINDOW_S = 1e6
"""Longest ``limits.overrun_window`` (s, about 11.6 days); 0 counts since the start."""


@dataclass(frozen=True, kw_only=True)
class BusesSection:
    """The two buses of the rig (docs/can.md): valves and sensors."""

    valves: BusConfig = field(default_factory=lambda: BusConfig("virtual", "valves"))
    sensors: BusConfig = field(default_factory=lambda: BusConfig("virtual", "sensors"))


#: Lowest loop rate [Hz]: the 10 ms frames (CTRL_HEARTBEAT, ESTOP) go out once per cycle at
#: most, and must at their DBC cycle time.
MIN_RATE_HZ: Final = 100.0


@dataclass(frozen=True, kw_only=True)
class LoopSection:
    """The control loop."""

    # the range `validate` enforces (also on --rate); here it gives the unit hint ("0.5 Hz");
    # below 100 Hz the nodes cannot send their 10 ms frames (CTRL_HEARTBEAT, the emulated
    # panel's ESTOP: one per cycle at most) within the receivers' 25 ms timeout (2.5 x the
    # DBC cycle time): at 38 Hz every one arrived stale and the run never started
    rate: float = quantity(
        "Hz",
        "f_s",
        "docs/can.md: 500 Hz fits two classic buses",
        default=500.0,
        plausible=("100 Hz", "10 kHz"),
    )
    mode: TimingMode = "realtime"
    # a peer's step takes microseconds to seconds (slow VMs: tens of ms); an hour is no wait
    lockstep_timeout: float = quantity(
        "s",
        "-",
        "wall-clock wait for the peer in lockstep before stepping on",
        default=2.0,
        plausible=("1 ms", "1 h"),
    )
    # a peer started by hand may take minutes to appear
    lockstep_start_timeout: float = quantity(
        "s",
        "-",
        "lockstep: wall-clock wait for a peer never heard yet (start-up)",
        default=60.0,
        plausible=("1 ms", "1 d"),
    )
    transport_delay: int = 1
    start: StartMode = "auto"

    def validate(self) -> None:
        """The rate must give an integer number of microseconds per period."""
        if not MIN_RATE_HZ <= self.rate <= 10_000.0:
            raise ConfigError(
                f"rate: must be 100 Hz .. 10 kHz (the 10 ms frames go out once per cycle at "
                f"most), got {self.rate:g} Hz"
            )
        if self.transport_delay not in (0, 1, 2):
            raise ConfigError(f"transport_delay: must be 0, 1 or 2, got {self.transport_delay}")

    @property
    def period_ns(self) -> int:
        """Loop period in ns."""
        return round(1e9 / self.rate)


@dataclass(frozen=True, kw_only=True)
class TimeoutSection:
    """Timeouts of the checks (multiples of a message's cycle time, or absolute)."""

    # a few loop periods (0.1..100 ms at 10 kHz..10 Hz): a reading 1 s old is no measurement
    sensor_timeout: float = quantity(
        "s", "-", "frames older than this are stale", default=0.005, plausible=("0.1 ms", "1 s")
    )
    # as sensor_timeout: the valve commands come every loop period
    valve_watchdog: float = quantity(
        "s",
        "-",
        "valve nulls its spool without a valid command",
        default=0.010,
        plausible=("0.1 ms", "1 s"),
    )
    # a few heartbeat periods (10 ms in the shipped DBC)
    heartbeat_timeout: float = quantity(
        "s", "-", "controller heartbeat lost", default=0.050, plausible=("1 ms", "10 s")
    )
    # the drivers answer an enable within a cycle or two; a second is an operator's wait
    enable_timeout: float = quantity(
        "s",
        "-",
        "READY: every valve reports ENABLED within this, or VALVE_FAULT",
        default=0.200,
        plausible=("10 ms", "10 s"),
    )


@dataclass(frozen=True, kw_only=True)
class ScenarioSection:
    """Which reference the controller follows."""

    name: str = "paper"
    duration: float | None = quantity(
        "s", "-", "run length; none: the scenario's own (40 s for the built-ins)", optional=True
    )


@dataclass(frozen=True, kw_only=True)
class LogSection:
    """MCAP logging."""

    dir: str = "logs"
    enabled: bool = True


@dataclass(frozen=True, kw_only=True)
class RealtimeSection:
    """Linux real-time settings (``fifo_priority = 0`` means off)."""

    fifo_priority: int = 0
    cpu_affinity: tuple[int, ...] = ()
    lock_memory: bool = False
    freeze_gc: bool = True

    def validate(self) -> None:
        """Linux's ranges: SCHED_FIFO priorities 1..99 (0: off), CPUs 0..1023."""
        if not 0 <= self.fifo_priority <= 99:
            raise ConfigError(
                f"fifo_priority: must be 0 (off) or 1..99, got {str(self.fifo_priority)[:40]}"
            )
        bad = next((c for c in self.cpu_affinity if not 0 <= c <= 1023), None)
        if bad is not None:
            raise ConfigError(f"cpu_affinity: CPUs are 0..1023, got {str(bad)[:40]}")


@dataclass(frozen=True, kw_only=True)
class Limits:
    """Safety limits checked every cycle by `controller.safety.check` (``[limits]``).

    The defaults pass the paper scenario (+/-2 m at 0.785 rad/s, 21 MPa supply, 500 Hz) with
    margin (docs/deploy.md gives the measured peaks); the stroke is the shipped rig's assumed
    4.4 m cylinder (``cylinder.stroke``), y measured from mid-stroke: on a real rig set it to
    the cylinder's. The spool limits are in % of the valve's spool stroke x_v,max, the unit
    of ``VALVE_CMD_i.SpoolSetpoint``.
    """

    # cylinder ends from mid-stroke: as the rig's cylinder.stroke (at most 20 m)
    stroke_min: float = quantity(
        "m",
        "y_min",
        "assumption: end of the 4.4 m stroke",
        check=_ANY,
        default=-2.2,
        plausible=("-20 m", "20 m"),
    )
    stroke_max: float = quantity(
        "m",
        "y_max",
        "assumption: end of the 4.4 m stroke",
        check=_ANY,
        default=2.2,
        plausible=("-20 m", "20 m"),
    )
    # a few cm; `validate` checks it leaves a soft window
    stroke_margin: float = quantity(
        "m",
        "-",
        "soft limits sit this far inside the stroke",
        check=NONNEGATIVE,
        default=0.05,
        plausible=("0 m", "10 m"),
    )
    # hydraulic cylinders move at most a few m/s
    velocity_max: float = quantity(
        "m/s", "-", "largest allowed |ydot|", default=2.5, plausible=("1 mm/s", "50 m/s")
    )
    # as fluid.supply_pressure's range, with the margin above p_s
    pressure_max: float = quantity(
        "Pa",
        "-",
        "largest allowed p1, p2 (p_s + 10 %)",
        default=23e6,
        plausible=("10 bar", "2000 bar"),
    )
    # gauge pressure: the chambers hold at least tank pressure (>= 0); a reading below it is a
    # transducer's broken wire or supply (the DBC's floor is -1 bar) and would drive the law
    # full stroke the wrong way
    pressure_min: float = quantity(
        "Pa",
        "-",
        "smallest allowed p1, p2 (below tank pressure: a failed transducer)",
        check=lambda x: True,  # any sign: gauge pressure; the range and `validate` bound it
        default=-0.5e5,
        plausible=("-1 bar", "100 bar"),
    )
    # no plausible range: `validate` bounds it to (0, 100] %
    spool_max: float = quantity(
        "percent", "-", "command saturation, % of x_v,max (at most 100)", default=100.0
    )
    spool_step_max: float = quantity(
        "percent", "-", "rate limit: largest spool change per cycle, % of x_v,max", default=10.0
    )
    overrun_budget: int = 50
    overrun_window: float = quantity(
        "s",
        "-",
        "CYCLE_OVERRUN: overrun_budget counts the misses within this much schedule time "
        "(0: since the start)",
        check=NONNEGATIVE,
        default=10.0,
    )
    # a few loop periods to a few seconds
    stuck_time: float = quantity(
        "s",
        "-",
        "a displacement reading frozen this long while it says the leg moves",
        default=0.05,
        plausible=("1 ms", "10 s"),
    )
    # a few resolution steps of the position signal (1 um in the shipped DBC)
    stuck_motion: float = quantity(
        "m",
        "-",
        "... by at least this much over stuck_time (|velocity| x stuck_time)",
        default=5e-6,
        plausible=("0.01 um", "10 mm"),
    )

    # the legs of the 4-SPS/S platform pushing against each other (n . F, hil.kinematics):
    # tens of N in the tilt scenario, 267 kN for a leg-space one on the platform (equal strokes
    # the platform cannot take); a bench of independent cylinders sees its loads here (~12 kN
    # in the paper scenario); one leg's reading within pressure_max alone gives at most
    # n_i A6 pressure_max = 73 kN, so 100 kN takes two legs (a failed transducer stays a
    # PRESSURE_LIMIT): 0 turns the check off
    internal_force_max: float = quantity(
        "N",
        "-",
        "largest |n . F| of the leg forces A6 p1 - A7 p2 along the platform's internal "
        "direction at level (FORCE_LIMIT above; 0: not checked)",
        check=NONNEGATIVE,
        default=100e3,
        plausible=("0 N", "100 MN"),
    )
    # a leg farther than this from where the scenario starts it would see a step of the
    # whole difference at RUNNING's first tick: the start (and a reset's restart) waits
    start_tolerance: float = quantity(
        "m",
        "-",
        "largest |y - y_ref(0)| of a leg at the start (the scenario restarts after a reset)",
        default=0.01,
        plausible=("0.1 mm", "20 m"),
    )

    def validate(self) -> None:
        """The soft stroke window must be non-empty; spool limits within the stroke."""
        lo, hi = self.stroke_min + self.stroke_margin, self.stroke_max - self.stroke_margin
        if not lo < hi:
            raise ConfigError(
                f"stroke_margin: soft limits [{lo:g}, {hi:g}] m are empty (stroke_min "
                f"{self.stroke_min:g} m, stroke_max {self.stroke_max:g} m)"
            )
        if not self.pressure_min < self.pressure_max:
            raise ConfigError(
                f"pressure_min: must be below pressure_max ({self.pressure_max / 1e5:g} bar), "
                f"got {self.pressure_min / 1e5:g} bar"
            )
        if self.spool_max > 100.0:
            raise ConfigError(f"spool_max: must be <= 100 %, got {self.spool_max:g} %")
        if self.overrun_budget < 0:
            raise ConfigError(f"overrun_budget: must be >= 0, got {self.overrun_budget}")


@dataclass(frozen=True, kw_only=True)
class NodeConfig:
    """Everything a node needs besides the rig parameters."""

    buses: BusesSection = field(default_factory=BusesSection)
    loop: LoopSection = field(default_factory=LoopSection)
    timeouts: TimeoutSection = field(default_factory=TimeoutSection)
    scenario: ScenarioSection = field(default_factory=ScenarioSection)
    log: LogSection = field(default_factory=LogSection)
    realtime: RealtimeSection = field(default_factory=RealtimeSection)
    limits: Limits = field(default_factory=Limits)
    rig: str = ""
    design: Literal["discrete", "naive"] = "discrete"
    delay_compensation: int = 1
    plant: Literal["legs", "coupled"] = "legs"
    """``"legs"``: independent legs with the scenario's loads; ``"coupled"``: the platform
    driven by the four legs (`plant_emulator.platform`), loads from its dynamics (a task-space
    scenario always runs coupled)."""

    def validate(self) -> None:
        """Checks across sections: `check_overrun_limits`, `check_timeouts`; the delay
        compensation's range."""
        check_overrun_limits(self.limits, self.loop.rate)
        check_timeouts(self.timeouts, self.loop.rate)
        if not 0 <= self.delay_compensation <= MAX_DELAY_COMPENSATION:
            raise ConfigError(
                f"delay_compensation: must be 0..{MAX_DELAY_COMPENSATION} samples, "
                f"got {self.delay_compensation}"
            )


#: As `controller.discrete.MAX_DELAY_SAMPLES` (not imported: the config loads without the
#: control stack).
MAX_DELAY_COMPENSATION = 10


def check_timeouts(timeouts: TimeoutSection, rate_hz: float) -> None:
    """The timeouts against the loop period: ``sensor_timeout`` and ``valve_watchdog`` longer
    than one period (the frames they judge come once a period: shorter, every frame is stale
    before the next), ``enable_timeout`` at least two (the drivers answer within one).

    Raises
    ------
    ConfigError
        Naming the key, its value, the period and the rate.
    """
    period_s = 1.0 / rate_hz
    rules = (
        ("sensor_timeout", timeouts.sensor_timeout, 1.0),
        ("valve_watchdog", timeouts.valve_watchdog, 1.0),
        ("enable_timeout", timeouts.enable_timeout, 2.0),
    )
    for key, value_s, periods in rules:
        if not value_s > periods * period_s:
            need = "longer than the loop period" if periods == 1.0 else "over two loop periods"
            raise ConfigError(
                f"timeouts.{key}: {value_s * 1e3:g} ms is not {need} ({period_s * 1e3:g} ms "
                f"at {rate_hz:g} Hz); set a few periods, e.g. {2.5 * periods * period_s * 1e3:g} ms"
            )


def check_overrun_limits(limits: Limits, rate_hz: float) -> None:
    """``limits.overrun_window`` must be 0 or 1 us .. `MAX_OVERRUN_WINDOW_S`, and the
    ``CYCLE_OVERRUN`` budget reachable within it.

    The loop counts at most one overrun per cycle (a stall counts once), so a window of
    ``overrun_window * rate <= overrun_budget`` cycles could never exceed the budget.

    Raises
    ------
    ConfigError
        Naming ``limits.overrun_window``.
    """
    window = limits.overrun_window
    if not (window == 0 or 1e-6 <= window <= MAX_OVERRUN_WINDOW_S):
        raise ConfigError(
            f"limits.overrun_window: must be 0 (since start) or 1 us .. "
            f"{MAX_OVERRUN_WINDOW_S:g} s, got {window:g} s"
        )
    if window and window * rate_hz <= limits.overrun_budget:
        raise ConfigError(
            f"limits.overrun_window: {window:g} s holds {window * rate_hz:g} cycles at "
            f"{rate_hz:g} Hz, not more than overrun_budget ({limits.overrun_budget}): "
            "CYCLE_OVERRUN could never fire"
        )


def load_node_config(path: str | Path) -> NodeConfig:
    """Read and validate a node configuration TOML file."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as err:
        raise ConfigError(f"{p}: no such file") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{p}: not valid TOML ({err})") from err
    except UnicodeDecodeError as err:
        raise ConfigError(f"{p}: not UTF-8 text (TOML files are UTF-8)") from err
    except ValueError as err:  # tomllib's own: an integer of over 4300 digits
        raise ConfigError(f"{p}: not valid TOML ({str(err)[:120]})") from err
    except OSError as err:
        raise ConfigError(f"{p}: cannot read ({err.strerror})") from err
    return load_dataclass(NodeConfig, data, p.name)


def with_changes(cfg: NodeConfig, **sections: Any) -> NodeConfig:
    """Copy of ``cfg`` with fields of named sections replaced (CLI flags over the file)."""
    updates: dict[str, Any] = {}
    for name, changes in sections.items():
        current = getattr(cfg, name)
        if dataclasses.is_dataclass(current):
            updates[name] = dataclasses.replace(current, **changes)  # type: ignore[type-var]
        else:
            updates[name] = changes
    return dataclasses.replace(cfg, **updates)


__all__ = [
    "ROLES",
    "BusesSection",
    "Limits",
    "LoopSection",
    "NodeConfig",
    "check_overrun_limits",
    "check_timeouts",
    "load_node_config",
    "with_changes",
]
