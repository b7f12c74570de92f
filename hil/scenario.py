"""Scenarios: what each leg's reference stroke and load force are over a run.

Built-in: ``paper`` — every leg runs the paper's Section 5 experiment (leg 1 of the paper,
``y_r = 2 sin(pi/4 t)`` m against ``F_L = 6000 sin(pi/4 t)`` N; the legs are alike, Sec. 5).
A scenario file (TOML) gives others::

    name = "gentle"
    duration = "20 s"

    [default]                       # every leg not listed under [[legs]]
    reference = { amplitude = "0.5 m", frequency = "0.1 Hz" }
    load = { amplitude = "2000 N", frequency = "0.1 Hz", phase = "90 deg" }

    [[legs]]                        # optional, leg 1, 2, ... in order
    reference = { amplitude = "1 m", frequency = "0.125 Hz", offset = "0.1 m" }

The emulator applies ``load``; the controller compensates with ``load_model`` (default: the
same sinusoid, as in the paper where the load model is exact).

Task-space scenarios (`hil.taskspace`) give the platform's orientation instead of leg strokes
and run on the coupled plant (the legs' loads emerge from the platform's dynamics). Built-in
``tilt``: roll 5 deg sin(2 pi 0.05 t), pitch 3 deg sin(2 pi 0.05 t), from level. In a file::

    name = "tilt-step"
    duration = "30 s"

    [task]
    settle = "10 s"                 # steady-state statistics start here
    preload = "0 N"                 # internal force the load model asks for
    roll = { amplitude = "5 deg", frequency = "0.05 Hz" }
    pitch = { amplitude = "3 deg", frequency = "0.05 Hz", phase = "180 deg" }

    [[task.steps]]                  # jerk-limited steps, added to the sines
    axis = "roll"
    amplitude = "2 deg"
    start = "15 s"
    jerk = "5 deg/s^3"
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from controller.reference import PAPER_LOAD, PAPER_REFERENCE, Sinusoid
from hil.errors import ConfigError
from hil.taskspace import (
    AXES,
    AxisSine,
    JerkLimitedStep,
    OrientationReference,
    TaskSpace,
    tilt_task,
)
from hil.units import NONNEGATIVE, POSITIVE, load_dataclass, quantity, to_si

ANY = lambda x: True  # noqa: E731


#: A run whose scenario could not start (the controller never reached RUNNING) ends this long
#: after the scenario's duration; the emulator allows the same before it stops by itself.
STARTUP_ALLOWANCE_S = 10.0
#: The longest run, s (11.6 days): longer ones overflowed the nanosecond clocks (1e300 s) or
#: allocated arrays of the run's length; a rig run lasts minutes to hours.
MAX_DURATION_S = 1e6


def check_duration_s(dur: float, what: str) -> float:
    """``dur`` if it is a finite run length 0 < dur <= `MAX_DURATION_S`; else `ConfigError`."""
    if not (math.isfinite(dur) and 0 < dur <= MAX_DURATION_S):
        raise ConfigError(f"{what}: must be a time > 0 and <= {MAX_DURATION_S:g} s, got {dur:g}")
    return dur


@dataclass(frozen=True, kw_only=True)
class StrokeSpec:
    """A stroke sinusoid in a scenario file."""

    amplitude: float = quantity("m", "a", "scenario", check=NONNEGATIVE, default=0.0)
    frequency: float = quantity("Hz", "f", "scenario", check=NONNEGATIVE, default=0.0)
    phase: float = quantity("rad", "phi", "scenario", check=ANY, default=0.0)
    offset: float = quantity("m", "y_0", "scenario", check=ANY, default=0.0)

    def sinusoid(self) -> Sinusoid:
        """As a `Sinusoid`."""
        return Sinusoid(self.amplitude, 2 * math.pi * self.frequency, self.phase, self.offset)


@dataclass(frozen=True, kw_only=True)
class ForceSpec:
    """A force sinusoid in a scenario file."""

    amplitude: float = quantity("N", "a", "scenario", check=NONNEGATIVE, default=0.0)
    frequency: float = quantity("Hz", "f", "scenario", check=NONNEGATIVE, default=0.0)
    phase: float = quantity("rad", "phi", "scenario", check=ANY, default=0.0)
    offset: float = quantity("N", "F_0", "scenario", check=ANY, default=0.0)

    def sinusoid(self) -> Sinusoid:
        """As a `Sinusoid`."""
        return Sinusoid(self.amplitude, 2 * math.pi * self.frequency, self.phase, self.offset)


@dataclass(frozen=True, kw_only=True)
class LegSpec:
    """One leg in a scenario file."""

    reference: StrokeSpec = field(default_factory=StrokeSpec)
    load: ForceSpec = field(default_factory=ForceSpec)
    load_model: ForceSpec | None = None


@dataclass(frozen=True)
class LegScenario:
    """Reference and load of one leg."""

    reference: Sinusoid
    load: Sinusoid
    load_model: Sinusoid


@dataclass(frozen=True, kw_only=True)
class AngleSineSpec:
    """An orientation sinusoid in a scenario file's ``[task]``."""

    amplitude: float = quantity("rad", "a", "scenario", check=NONNEGATIVE, default=0.0)
    frequency: float = quantity("Hz", "f", "scenario", check=NONNEGATIVE, default=0.0)
    phase: float = quantity("rad", "phi", "scenario", check=ANY, default=0.0)
    offset: float = quantity("rad", "-", "scenario", check=ANY, default=0.0)


@dataclass(frozen=True, kw_only=True)
class StepSpec:
    """A jerk-limited orientation step in ``[[task.steps]]`` (``axis`` is read separately)."""

    amplitude: float = quantity("rad", "A", "scenario", check=ANY, default=0.0)
    start: float = quantity("s", "t_0", "scenario", check=NONNEGATIVE, default=0.0)
    jerk: float = quantity("rad/s^3", "j", "scenario", check=POSITIVE, default=1.0)


@dataclass(frozen=True, kw_only=True)
class TaskSpec:
    """``[task]`` of a scenario file (``steps`` are read separately)."""

    roll: AngleSineSpec = field(default_factory=AngleSineSpec)
    pitch: AngleSineSpec = field(default_factory=AngleSineSpec)
    yaw: AngleSineSpec = field(default_factory=AngleSineSpec)
    settle: float = quantity("s", "-", "scenario", check=NONNEGATIVE, default=10.0)
    preload: float = quantity("N", "-", "scenario", check=ANY, default=0.0)


@dataclass(frozen=True)
class Scenario:
    """A named run: its length and one `LegScenario` per leg.

    ``task`` is set for a task-space scenario: the controller then takes its leg references and
    load model from `hil.taskspace.LegTargets` and the ``legs`` are unused placeholders (zero).
    """

    name: str
    duration_s: float
    legs: tuple[LegScenario, ...]
    task: TaskSpace | None = None

    def design_frequencies_rad_s(self) -> tuple[float, ...]:
        """Frequencies the law's internal model needs, rad/s (empty: the paper's default)."""
        if self.task is not None:
            return self.task.reference.frequencies_rad_s()
        if self.name == "paper":
            return ()
        ws = {round(leg.reference.omega_rad_s, 12) for leg in self.legs}
        return tuple(sorted(w for w in ws if w > 0))


def paper_scenario(n_legs: int = 4, duration_s: float = 40.0) -> Scenario:
    """The paper's Section 5 experiment on every leg."""
    leg = LegScenario(PAPER_REFERENCE, PAPER_LOAD, PAPER_LOAD)
    return Scenario("paper", duration_s, (leg,) * n_legs)


def task_scenario(name: str, duration_s: float, task: TaskSpace, n_legs: int = 4) -> Scenario:
    """A task-space scenario (zero placeholder legs)."""
    zero = Sinusoid(0.0, 0.0)
    return Scenario(name, duration_s, (LegScenario(zero, zero, zero),) * n_legs, task)


BUILTIN = ("paper", "tilt")


def _task(data: object, where: str) -> TaskSpace:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a table")
    body = {k: v for k, v in data.items() if k != "steps"}
    spec = load_dataclass(TaskSpec, body, where)
    steps_data = data.get("steps", [])
    if not isinstance(steps_data, list):
        raise ConfigError(f"{where}.steps: expected [[task.steps]] tables")
    steps = []
    for i, d in enumerate(steps_data):
        w = f"{where}.steps[{i + 1}]"
        if not isinstance(d, dict):
            raise ConfigError(f"{w}: expected a table")
        axis = d.get("axis", "roll")
        if axis not in AXES:
            raise ConfigError(f"{w}.axis: expected one of {', '.join(AXES)}, got {axis!r}")
        st = load_dataclass(StepSpec, {k: v for k, v in d.items() if k != "axis"}, w)
        steps.append(
            JerkLimitedStep(
                axis=AXES.index(axis),
                amplitude_rad=st.amplitude,
                start_s=st.start,
                jerk_rad_s3=st.jerk,
            )
        )
    sines = tuple(
        AxisSine(
            amplitude_rad=a.amplitude,
            frequency_hz=a.frequency,
            phase_rad=a.phase,
            offset_rad=a.offset,
        )
        for a in (spec.roll, spec.pitch, spec.yaw)
    )
    ref = OrientationReference(sines=(sines[0], sines[1], sines[2]), steps=tuple(steps))
    return TaskSpace(reference=ref, preload_n=spec.preload, settle_s=spec.settle)


def _leg(spec: LegSpec) -> LegScenario:
    load = spec.load.sinusoid()
    model = spec.load_model.sinusoid() if spec.load_model is not None else load
    return LegScenario(spec.reference.sinusoid(), load, model)


def load_scenario(
    name_or_path: str,
    n_legs: int = 4,
    duration_s: float | None = None,
    *,
    text: str | None = None,
) -> Scenario:
    """A built-in scenario by name, or one read from a TOML file.

    ``duration_s`` (if given) overrides the scenario's own duration. ``text``: the file's
    contents, read elsewhere (a log's ``scenario-<file>`` attachment); ``name_or_path`` then
    only names it (and gives the default name, its stem).
    """
    if duration_s is not None:
        check_duration_s(duration_s, "scenario.duration")
    if name_or_path == "paper":
        return paper_scenario(n_legs, 40.0 if duration_s is None else duration_s)
    if name_or_path == "tilt":
        return task_scenario(
            "tilt", 40.0 if duration_s is None else duration_s, tilt_task(), n_legs
        )
    p = Path(name_or_path)
    if not p.suffix:
        raise ConfigError(
            f"scenario {name_or_path!r}: unknown (built-in: {', '.join(BUILTIN)}; or a .toml file)"
        )
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8") if text is None else text)
    except FileNotFoundError as err:
        raise ConfigError(f"{p}: no such scenario file") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{p}: not valid TOML ({err})") from err
    except UnicodeDecodeError as err:
        raise ConfigError(f"{p}: not UTF-8 text (TOML files are UTF-8)") from err
    except ValueError as err:  # tomllib's own: an integer of over 4300 digits
        raise ConfigError(f"{p}: not valid TOML ({str(err)[:120]})") from err
    where = p.name
    known = {"name", "duration", "default", "legs", "task"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})"
        )
    if "task" in data:
        if "legs" in data or "default" in data:
            raise ConfigError(
                f"{where}: [task] replaces [default] and [[legs]]; give one or the other"
            )
        dur_t = data.get("duration", "40 s")
        dur = to_si(dur_t, "s", f"{where}.duration") if duration_s is None else duration_s
        check_duration_s(dur, f"{where}.duration")
        name = data.get("name", p.stem)
        if not isinstance(name, str):
            raise ConfigError(f"{where}.name: expected a string")
        return task_scenario(name, dur, _task(data["task"], f"{where}.task"), n_legs)
    default = load_dataclass(LegSpec, data.get("default", {}), f"{where}.default")
    legs_data = data.get("legs", [])
    if not isinstance(legs_data, list) or len(legs_data) > n_legs:
        raise ConfigError(f"{where}.legs: expected at most {n_legs} [[legs]] tables")
    specs = [load_dataclass(LegSpec, d, f"{where}.legs[{i + 1}]") for i, d in enumerate(legs_data)]
    specs += [default] * (n_legs - len(specs))
    duration = data.get("duration", "40 s")
    dur = to_si(duration, "s", f"{where}.duration") if duration_s is None else duration_s
    check_duration_s(dur, f"{where}.duration")
    name = data.get("name", p.stem)
    if not isinstance(name, str):
        raise ConfigError(f"{where}.name: expected a string")
    return Scenario(name, dur, tuple(_leg(s) for s in specs))
