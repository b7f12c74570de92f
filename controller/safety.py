"""The safety supervisor: last check of every cycle's measurements and spool commands.

Separate from the control law (`controller.law`) and pure: `check` looks at this cycle's
measurements and the commands about to be sent and returns a `SafetyVerdict` with the fault
code (`Fault.NONE` when all is well) and the commands that may go on the bus. It runs after
the law, right before ``VALVE_CMD_i`` is packed, on the bus unit of ``SpoolSetpoint``
(% of the valve's spool stroke x_v,max). Limits: `hil.nodeconfig.Limits` (``[limits]``).

Every fault has the same reaction: spool setpoint 0 and valves disabled (``Enable = 0``,
``Mode = DISABLED``) from the cycle it is detected, latched in `Mode.FAULT` until a
``CTRL_RESET`` press (a valid ``ResetRequest = 0``, then a valid 1) arrives with the cause
gone (`controller.states.transition`; ``hil reset`` presses it; the measurement limits here
are checked on the press too). Faults only latch in READY and
RUNNING (the E-stop and a valve driver that ignores the disable commands in any state); in
the other states the valves are disabled anyway.

======================  ====  ====================================================  =========
Fault                   code  condition                                             where
======================  ====  ====================================================  =========
SENSOR_TIMEOUT          1     ``POS_i``/``PRES_i`` without an OK frame within       node [1]_
                              ``timeouts.sensor_timeout`` (or none yet)
SENSOR_INVALID          2     ``POS_i``/``PRES_i`` frame failed its E2E CRC, alive  node [1]_
                              counter, DLC or DBC range check
VALVE_TIMEOUT           3     ``VALVE_STATUS_i`` lost or invalid while RUNNING      node [1]_
VALVE_FAULT             4     a valve reports a state other than ENABLED while      node
                              RUNNING, is not ENABLED ``enable_timeout`` after
                              READY, or still is that long after the disable
                              commands began (any state)
ESTOP                   5     ``ESTOP.StopRequest = 1`` on either bus               node
TRACKING_ERROR          6     only at the start: a leg farther than twice           node
                              ``start_tolerance`` from y_ref(0) in READY (while
                              RUNNING not checked: the paper's start transient
                              alone reaches 1.9 m of error)
STROKE_LIMIT            7     ``y`` outside ``[stroke_min + stroke_margin,          `check`
                              stroke_max - stroke_margin]``, or
                              ``|ydot| > velocity_max``
PRESSURE_LIMIT          8     ``p1`` or ``p2 > pressure_max``, or                   `check`
                              ``< pressure_min`` (a failed transducer)
CYCLE_OVERRUN           9     more than ``overrun_budget`` missed deadlines within  `check`
                              the last ``overrun_window`` of schedule time (0:
                              since start; `hil.runtime.overruns`)
INTERNAL                10    a non-finite measurement, command or previous         node,
                              command; the control law raising a `HilError` (a      `check`
                              task reference with no answer, a singular pose)
FORCE_LIMIT             12    the legs' internal force ``n . F`` (``A6 p1 - A7 p2``  node
                              along the platform's internal direction at level)
                              over ``internal_force_max``, READY or RUNNING
======================  ====  ====================================================  =========

.. [1] from the validity the parsers output (`hil.can.parser.Parser`).

Two limiters shape the command without a fault: saturation at ``+/- spool_max`` and the rate
limit ``|u - u_prev| <= spool_step_max`` per cycle (``u_prev``: what was sent last cycle). The
law's own saturation (``u_limit_m``) and smooth output keep both inactive in normal running;
the law is not told when they act.

Order of the checks: non-finite values first (INTERNAL: a NaN compares false with every
limit), then CYCLE_OVERRUN, STROKE_LIMIT (position, then velocity), PRESSURE_LIMIT (above,
then below, reading by reading); the first failing one is reported, for the lowest leg. A
value exactly at a limit passes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from math import isfinite
from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

from controller.states import Fault
from hil.nodeconfig import Limits

FloatArray = NDArray[np.float64]
#: One value per leg: a sequence of floats (the node's lists) or an array of shape (N,).
PerLeg: TypeAlias = Sequence[float] | FloatArray
#: ``(y, ydot, p1, p2)``: stroke (m), velocity (m/s), chamber pressures (Pa), one per leg.
Measurements: TypeAlias = tuple[PerLeg, PerLeg, PerLeg, PerLeg]


@dataclass(frozen=True, slots=True)
class SafetyVerdict:
    """Outcome of one `check`.

    Attributes
    ----------
    fault : Fault
        `Fault.NONE`, or the first fault found.
    detail : str
        One line naming the leg, the value and the limit ("" without a fault).
    u_safe : tuple of float, one per leg
        Spool setpoints to send, % of x_v,max: saturated and rate limited, zeros on a fault.
    """

    fault: Fault
    detail: str
    u_safe: tuple[float, ...]


def _first_nonfinite(values: list[float]) -> int | None:
    for i, v in enumerate(values):
        if not isfinite(v):
            return i
    return None


def _first_fault(
    limits: Limits,
    y: list[float],
    ydot: list[float],
    p1: list[float],
    p2: list[float],
    u: list[float],
    prev: list[float],
    overruns: int,
) -> tuple[Fault, str] | None:
    """The first failing check of `check` in its order, with its detail (without the time)."""
    for name, arr in (("y", y), ("ydot", ydot), ("p1", p1), ("p2", p2)):
        if (i := _first_nonfinite(arr)) is not None:
            return Fault.INTERNAL, f"leg {i + 1}: non-finite measurement {name}"
    for name, arr in (("spool command", u), ("previous spool command", prev)):
        if (i := _first_nonfinite(arr)) is not None:
            return Fault.INTERNAL, f"leg {i + 1}: non-finite {name}"
    if overruns > limits.overrun_budget:
        window = limits.overrun_window
        within = f"within {window:g} s" if window else "since start"
        return (
            Fault.CYCLE_OVERRUN,
            f"{overruns} missed deadlines {within}, budget {limits.overrun_budget}",
        )
    lo = limits.stroke_min + limits.stroke_margin
    hi = limits.stroke_max - limits.stroke_margin
    for i, v in enumerate(y):
        if v < lo or v > hi:
            return (
                Fault.STROKE_LIMIT,
                f"leg {i + 1}: stroke {v:.4f} m outside the soft limits [{lo:g}, {hi:g}] m",
            )
    v_max = limits.velocity_max
    for i, v in enumerate(ydot):
        if abs(v) > v_max:
            return (
                Fault.STROKE_LIMIT,
                f"leg {i + 1}: velocity {v:.4f} m/s beyond +/-{v_max:g} m/s",
            )
    p_max, p_min = limits.pressure_max, limits.pressure_min
    for name, arr in (("p1", p1), ("p2", p2)):
        for i, v in enumerate(arr):
            if v > p_max:
                return (
                    Fault.PRESSURE_LIMIT,
                    f"leg {i + 1}: {name} {v / 1e6:.3f} MPa above {p_max / 1e6:g} MPa",
                )
            if v < p_min:
                return (
                    Fault.PRESSURE_LIMIT,
                    f"leg {i + 1}: {name} {v / 1e6:.3f} MPa below {p_min / 1e6:g} MPa "
                    "(a failed transducer?)",
                )
    return None


def _floats(a: PerLeg) -> list[float] | None:
    """``a`` as a list of floats (the list itself if it is one); None for an array not 1-D."""
    if isinstance(a, np.ndarray):
        if a.ndim != 1:
            return None
        out: list[float] = a.astype(float, copy=False).tolist()
        return out
    return a if type(a) is list else list(a)


def check(
    limits: Limits,
    meas: Measurements,
    u_cmd: PerLeg,
    u_prev: PerLeg,
    overruns: int,
    t_ns: int,
) -> SafetyVerdict:
    """Check one cycle and limit its spool commands.

    Parameters
    ----------
    limits : Limits
        The ``[limits]`` section.
    meas : tuple of 4 sequences of float (or arrays of shape (N,))
        ``(y, ydot, p1, p2)`` of every leg: stroke from mid-stroke (m), velocity (m/s),
        chamber pressures (Pa), from valid sensor frames.
    u_cmd : sequence of float, one per leg (or an array of shape (N,))
        Spool setpoints the law asks for, % of x_v,max.
    u_prev : sequence of float, one per leg (or an array of shape (N,))
        Setpoints sent in the previous cycle (``u_safe`` of the last verdict; 0 after a
        start or a fault), % of x_v,max.
    overruns : int
        Missed loop deadlines within ``limits.overrun_window`` (since start when it is 0),
        as `hil.runtime.overruns.OverrunWindow` counts them.
    t_ns : int
        The cycle's time (ns); only for the detail line.

    Returns
    -------
    SafetyVerdict

    Raises
    ------
    ValueError
        The inputs do not all have one value per leg (N values like ``u_cmd``).

    Notes
    -----
    The checks run on Python floats leg by leg (four legs: a few microseconds, where numpy's
    per-call overhead made it tens); the results are the same as elementwise numpy. Lists are
    read as they are (the controller node's path, no conversion); arrays via ``tolist()``.
    """
    # lists as they are (the node's path, without a call each), the rest through `_floats`
    cols = [a if type(a) is list else _floats(a) for a in (u_cmd, *meas, u_prev)]
    u, y, ydot, p1, p2, prev = cols
    n = -1 if u is None else len(u)
    for col in cols:
        if col is None or len(col) != n:
            raise ValueError(f"check: every array must have shape ({n},) like u_cmd")
    assert u is not None and y is not None and ydot is not None  # checked above (for mypy)
    assert p1 is not None and p2 is not None and prev is not None
    lo = limits.stroke_min + limits.stroke_margin
    hi = limits.stroke_max - limits.stroke_margin
    v_max, p_max, p_min = limits.velocity_max, limits.pressure_max, limits.pressure_min
    # all well, shown with a few builtin calls per input (a sum is finite only if every term
    # is); otherwise the checks one by one, which find and name the first failing one
    if not (
        n > 0
        and isfinite(sum(y) + sum(ydot) + sum(p1) + sum(p2) + sum(u) + sum(prev))
        and overruns <= limits.overrun_budget
        and min(y) >= lo
        and max(y) <= hi
        and min(ydot) >= -v_max
        and max(ydot) <= v_max
        and max(p1) <= p_max
        and max(p2) <= p_max
        and min(p1) >= p_min
        and min(p2) >= p_min
    ):
        found = _first_fault(limits, y, ydot, p1, p2, u, prev, overruns)
        if found is not None:
            code, text = found
            return SafetyVerdict(code, f"{text} at t = {t_ns / 1e9:.3f} s", (0.0,) * n)
    step = limits.spool_step_max
    s_max = limits.spool_max
    neg = -s_max
    # min(max(min(max(u, prev - step), prev + step), -spool_max), spool_max) leg by leg (as
    # np.clip twice), written out: max(a, b) is b only if b > a, min(a, b) b only if b < a
    u_safe = []
    for ui, pi in zip(u, prev, strict=True):
        x = pi - step
        if not x > ui:
            x = ui
        c = pi + step
        if c < x:
            x = c
        if neg > x:
            x = neg
        if s_max < x:
            x = s_max
        u_safe.append(float(x))
    return SafetyVerdict(Fault.NONE, "", tuple(u_safe))


__all__ = ["Measurements", "PerLeg", "SafetyVerdict", "check"]
