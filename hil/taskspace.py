"""Task-space scenarios: an orientation trajectory of the platform turned into leg targets.

The reference is the platform's orientation ``rpy(t)`` (conventions of `hil.kinematics`): a
sum of per-axis sinusoids and jerk-limited steps. For the controller it becomes, per leg and at
the scenario time ``tau``:

- ``y_ref``: the leg strokes of the inverse kinematics, ``y_i = L_i(rpy) - L_i,neutral``;
- ``F_hat``, ``dF_hat``: the load-force model of eq. (12) from the manipulator's inverse
  dynamics. The legs must produce the torque about B_5 (Euler's equation of
  `plant_emulator.platform`)::

      tau_legs = I_w alpha + omega x (I_w omega) - tau_g,   omega = E(rpy) d(rpy)/dt,
      alpha = E d2(rpy)/dt2 + dE/dt d(rpy)/dt,

  distributed over the legs by `hil.kinematics.distribute_torque` (minimum norm plus a
  preload along the internal direction): ``F_i``, the force leg i pushes with. The leg model of
  the controller (eq. 5) reads ``M_a yddot = A6 p1 - A7 p2 - k_f ydot - F_L``, so the load it
  must see for that push is ``F_hat_i = F_i - M_a yddot_ref,i`` (the rig's ``M_a`` is the
  controller's model mass, absent from the massless legs of the coupled plant).

Derivatives of the leg quantities are central differences of step `FD_STEP_S` in time (the
trajectory is smooth; pure functions of ``tau``, no clock). ``docs/model.md`` ("## Task-space
scenarios and the inverse-dynamics load model") has the derivation.
"""

from __future__ import annotations

import math
from collections.abc import Generator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import numpy.typing as npt

from controller import redundancy
from controller.law import ControllerParams, ControllerState, Internals
from controller.law_kernel import Rows, Values
from controller.redundancy import LegMotion, leg_space_inertia
from hil.errors import ConfigError, HilError, KinematicsError
from hil.kinematics import (
    Geometry,
    distribute_torque,
    forward_kinematics,
    jacobian_omega,
    leg_strokes,
    rotation_matrix,
    rpy_rate_matrix,
)
from plant_emulator.platform import PlatformParams, gravity_torque, inertia_world

if TYPE_CHECKING:
    from hil.config import RigParams
    from hil.scenario import Scenario

FloatArray = npt.NDArray[np.float64]

FD_STEP_S: Final = 1.0e-3
"""Central-difference step for the legs' velocity, acceleration and ``dF_hat``, s."""

AXES: Final = ("roll", "pitch", "yaw")

TRACKER_TOL_RAD: Final = 1.0e-8
"""`OrientationTracker`'s Gauss-Newton tolerance, rad. The steps converge quadratically, so the
last step below 1e-8 rad leaves an error far below it: 2 steps a tick instead of 3 at the
default 1e-10, and the 12 s tilt run's orientation errors agree to 1e-13 deg (measured)."""

MOTION_CHUNK: Final = 25
"""Ticks of the reference motion `TaskLaw` computes in one call (50 ms at 500 Hz)."""

CHECK_BLOCK: Final = 5000
"""Ticks per array call in `check_reference` (10 s at 500 Hz)."""

MOTION_STAGES: Final = 5
"""Parts of `LegTargets.motion_stages` (4 pauses)."""

_FD_OFFSETS: Final = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
"""Steps of `FD_STEP_S` at which `LegTargets.motions` evaluates the strokes."""


@dataclass(frozen=True, kw_only=True)
class AxisSine:
    """``amplitude sin(2 pi f t + phase) + offset`` on one orientation angle, rad."""

    amplitude_rad: float = 0.0
    frequency_hz: float = 0.0
    phase_rad: float = 0.0
    offset_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude_rad", "frequency_hz", "phase_rad", "offset_rad"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"AxisSine.{name}: must be finite, got {getattr(self, name)!r}")
        if self.frequency_hz < 0 or self.amplitude_rad < 0:
            raise ConfigError(
                f"AxisSine: amplitude and frequency must be >= 0, got "
                f"{self.amplitude_rad!r} rad, {self.frequency_hz!r} Hz"
            )

    @property
    def omega_rad_s(self) -> float:
        """``2 pi f``, rad/s."""
        return 2.0 * math.pi * self.frequency_hz

    def derivatives(self, t_s: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Angle (rad), rate (rad/s) and acceleration (rad/s^2) at ``t_s`` (s, any shape)."""
        w, a = self.omega_rad_s, self.amplitude_rad
        phase = w * np.asarray(t_s, dtype=float) + self.phase_rad
        s, c = np.sin(phase), np.cos(phase)
        return a * s + self.offset_rad, a * w * c, -a * w * w * s


@dataclass(frozen=True, kw_only=True)
class JerkLimitedStep:
    """A step of ``amplitude_rad`` on one axis, starting at ``start_s``, jerk ``+/- jerk_rad_s3``.

    The jerk is ``+j, -j, +j`` over quarters, half and quarter of the duration
    ``T = (32 |A| / j)^(1/3)``: the acceleration is a triangle up then down, the velocity a
    smooth bump, and position, velocity and acceleration are continuous (``A = j T^3 / 32``).
    """

    axis: int = 0
    amplitude_rad: float = 0.0
    start_s: float = 0.0
    jerk_rad_s3: float = 1.0

    def __post_init__(self) -> None:
        if self.axis not in (0, 1, 2):
            raise ConfigError(f"JerkLimitedStep.axis: expected 0, 1 or 2, got {self.axis!r}")
        if not (math.isfinite(self.amplitude_rad) and math.isfinite(self.start_s)):
            raise ConfigError("JerkLimitedStep: amplitude and start must be finite")
        if not (math.isfinite(self.jerk_rad_s3) and self.jerk_rad_s3 > 0):
            raise ConfigError(f"JerkLimitedStep.jerk: must be > 0, got {self.jerk_rad_s3!r}")

    @property
    def duration_s(self) -> float:
        """``T = (32 |A| / j)^(1/3)``, s."""
        return float((32.0 * abs(self.amplitude_rad) / self.jerk_rad_s3) ** (1.0 / 3.0))

    def derivatives(self, t_s: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Angle (rad), rate (rad/s) and acceleration (rad/s^2) added at ``t_s`` (s, any shape)."""
        t = np.asarray(t_s, dtype=float)
        T = self.duration_s
        if T == 0.0:
            return np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
        u = np.clip((t - self.start_s) / T, 0.0, 1.0)  # 0 before the start, 1 after the end
        first, last, done = u < 0.25, u >= 0.75, u >= 1.0
        s = np.where(first, u, np.where(last, u - 0.75, u - 0.25))
        s2, s3 = s * s, s * s * s
        x = np.where(
            first,
            s3 / 6.0,
            np.where(last, 11 / 384 + s / 32 - s2 / 8 + s3 / 6, 1 / 384 + s / 32 + s2 / 8 - s3 / 6),
        )
        v = np.where(
            first, s2 / 2.0, np.where(last, 1 / 32 - s / 4 + s2 / 2, 1 / 32 + s / 4 - s2 / 2)
        )
        a = np.where(first, s, np.where(last, s - 0.25, 0.25 - s))
        k = 32.0 * self.amplitude_rad
        return (
            np.where(done, self.amplitude_rad, k * x),
            np.where(done, 0.0, k * v / T),
            np.where(done, 0.0, k * a / (T * T)),
        )


@dataclass(frozen=True, kw_only=True)
class OrientationReference:
    """``rpy(t)``: per-axis sinusoids (roll, pitch, yaw) plus jerk-limited steps."""

    sines: tuple[AxisSine, AxisSine, AxisSine] = (AxisSine(), AxisSine(), AxisSine())
    steps: tuple[JerkLimitedStep, ...] = ()

    def __post_init__(self) -> None:
        if len(self.sines) != 3:
            raise ConfigError(f"sines: expected one per axis (3), got {len(self.sines)}")

    def evaluate(self, t_s: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``rpy`` (rad), ``d(rpy)/dt`` (rad/s), ``d2(rpy)/dt2`` (rad/s^2) at ``t_s``.

        ``t_s`` is a time (each result shape (3,)) or an array of times (shape ``(*t.shape,
        3)``).
        """
        t = np.asarray(t_s, dtype=float)
        out = np.zeros((3, *t.shape, 3))
        for k, s in enumerate(self.sines):
            if s.amplitude_rad or s.offset_rad:
                out[..., k] = s.derivatives(t)
        for st in self.steps:
            out[..., st.axis] += st.derivatives(t)
        return out[0], out[1], out[2]

    def frequencies_rad_s(self) -> tuple[float, ...]:
        """Distinct non-zero frequencies of the sinusoids with an amplitude, rad/s."""
        ws = {round(s.omega_rad_s, 12) for s in self.sines if s.amplitude_rad > 0}
        return tuple(sorted(w for w in ws if w > 0))


@dataclass(frozen=True, kw_only=True)
class TaskSpace:
    """A task-space scenario's content besides its name and duration.

    Parameters
    ----------
    reference : OrientationReference
    platform : PlatformParams
        The platform the inverse dynamics assumes (the coupled plant's by default).
    preload_n : float
        Internal force the load model asks for along the internal direction, N.
    settle_s : float
        Scenario time after which the orientation error counts as steady state, s.
    """

    reference: OrientationReference
    platform: PlatformParams = field(default_factory=PlatformParams)
    preload_n: float = 0.0
    settle_s: float = 10.0


def tilt_task() -> TaskSpace:
    """Built-in ``tilt``: roll 5 deg sin(2 pi 0.05 t), pitch 3 deg sin(2 pi 0.05 t).

    It starts level, where the platform rests: RUNNING waits until every leg is within
    ``limits.start_tolerance`` of the reference at tau = 0 (until session 11 pitch had a phase
    of pi/2 and began at 3 deg, a step of 62 mm on every leg at the first tick).
    """
    return TaskSpace(
        reference=OrientationReference(
            sines=(
                AxisSine(amplitude_rad=math.radians(5.0), frequency_hz=0.05),
                AxisSine(amplitude_rad=math.radians(3.0), frequency_hz=0.05),
                AxisSine(),
            )
        )
    )


def inverse_dynamics(
    geom: Geometry,
    platform: PlatformParams,
    rpy: npt.ArrayLike,
    rpy_dot: npt.ArrayLike,
    rpy_ddot: npt.ArrayLike,
    preload_n: float = 0.0,
) -> FloatArray:
    """Leg forces (N, pushing, shape (..., 4)) that move the platform along the given motion.

    ``J_w^T F = I_w alpha + omega x (I_w omega) - tau_g`` (Euler about B_5, see
    `plant_emulator.platform`; the right-hand side is `required_torque`), solved by
    `hil.kinematics.distribute_torque` with ``preload_n`` along the internal direction. The
    arguments are shape (3,) for one pose or (..., 3) for several.
    """
    a = np.asarray(rpy, dtype=float)
    return distribute_torque(geom, a, required_torque(platform, a, rpy_dot, rpy_ddot), preload_n)


def required_torque(
    platform: PlatformParams, rpy: npt.ArrayLike, rpy_dot: npt.ArrayLike, rpy_ddot: npt.ArrayLike
) -> FloatArray:
    """``I_w alpha + omega x (I_w omega) - tau_g`` about B_5 in {A}, N m, shape (..., 3).

    ``omega = E(rpy) d(rpy)/dt``, ``alpha = E d2(rpy)/dt2 + dE/dt d(rpy)/dt``: the torque the
    legs must produce for the platform to follow the motion (Euler's equation of
    `plant_emulator.platform`).
    """
    a = np.asarray(rpy, dtype=float)
    rd, rdd = np.asarray(rpy_dot, dtype=float), np.asarray(rpy_ddot, dtype=float)
    E = rpy_rate_matrix(a)
    p, y = a[..., 1], a[..., 2]
    pd, yd = rd[..., 1], rd[..., 2]
    cp, sp, cy, sy = np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    dE = np.zeros((*a.shape, 3))
    dE[..., 0, 0] = -sy * cp * yd - cy * sp * pd
    dE[..., 1, 0] = cy * cp * yd - sy * sp * pd
    dE[..., 2, 0] = -cp * pd
    dE[..., 0, 1] = -cy * yd
    dE[..., 1, 1] = -sy * yd
    w = _apply(E, rd)
    alpha = _apply(E, rdd) + _apply(dE, rd)
    R = rotation_matrix(a)
    Iw = inertia_world(platform, R)
    tau: FloatArray = _apply(Iw, alpha) + np.cross(w, _apply(Iw, w)) - gravity_torque(platform, R)
    return tau


def _apply(M: FloatArray, v: FloatArray) -> FloatArray:
    """``M v`` over stacks: (..., i, j) times (..., j)."""
    out: FloatArray = (M @ v[..., None])[..., 0]
    return out


class LegTargets:
    """Per-leg ``(y_ref, F_hat, dF_hat)`` of a task-space scenario at scenario time ``tau``.

    Parameters
    ----------
    task : TaskSpace
    geom : Geometry
    model_mass_kg : float
        The controller's leg mass ``M_a`` (``F_hat = F - M_a yddot_ref``).
    """

    def __init__(self, task: TaskSpace, geom: Geometry, model_mass_kg: float) -> None:
        self.task, self.geom, self.M_a = task, geom, model_mass_kg

    def strokes(self, tau_s: float) -> FloatArray:
        """``y_ref`` of the inverse kinematics, m, shape (4,)."""
        return leg_strokes(self.geom, self.task.reference.evaluate(tau_s)[0])

    def _load(self, tau_s: float) -> FloatArray:
        h = FD_STEP_S
        rpy, rd, rdd = self.task.reference.evaluate(tau_s)
        F = inverse_dynamics(self.geom, self.task.platform, rpy, rd, rdd, self.task.preload_n)
        y_m, y_0, y_p = (self.strokes(tau_s + k * h) for k in (-1.0, 0.0, 1.0))
        out: FloatArray = F - self.M_a * (y_p - 2.0 * y_0 + y_m) / (h * h)
        return out

    def __call__(self, tau_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``y_ref`` (m), ``F_hat`` (N), ``dF_hat`` (N/s), each shape (4,)."""
        h = FD_STEP_S
        dF = (self._load(tau_s + h) - self._load(tau_s - h)) / (2.0 * h)
        return self.strokes(tau_s), self._load(tau_s), dF

    def motion(self, tau_s: float) -> LegMotion:
        """The reference in leg space for `controller.redundancy.step` at ``tau_s``.

        Strokes and their derivatives up to the jerk (central differences of step
        `FD_STEP_S`), the inverse-dynamics forces and their rate, and the leg-space inertia
        and internal direction at the reference pose: row 0 of `motions` at ``[tau_s]``.
        """
        return self.motions(np.array([tau_s])).at(0)

    def motions(self, tau_s: npt.ArrayLike) -> LegMotion:
        """`motion` at each of the times ``tau_s`` (shape (N,)): a table, each field with a
        leading axis of N (take a row with `LegMotion.at`).

        The differences are taken at ``tau + k h`` for each ``tau`` (``k`` in -2..2), so a row
        depends on its time only, not on the other times in the call.
        """
        stages = self.motion_stages(tau_s)
        while True:
            try:
                next(stages)
            except StopIteration as done:
                table: LegMotion = done.value
                return table

    def motion_stages(self, tau_s: npt.ArrayLike) -> Generator[None, None, LegMotion]:
        """`motions` in `MOTION_STAGES` parts: a generator that pauses between them and
        returns the table; `TaskLaw` runs one part a tick."""
        t = np.asarray(tau_s, dtype=float)
        if t.ndim != 1:
            raise ConfigError(f"motions: expected a 1-d array of times, got shape {t.shape}")
        h, task, geom = FD_STEP_S, self.task, self.geom
        rpy, rd, rdd = task.reference.evaluate(t[:, None] + _FD_OFFSETS * h)  # (N, 5, 3)
        y = leg_strokes(geom, rpy)  # (N, 5, 4)
        yield
        mid = slice(1, 4)  # tau - h, tau, tau + h
        pose = rpy[:, mid]
        torque = required_torque(task.platform, pose, rd[:, mid], rdd[:, mid])
        yield
        F = distribute_torque(geom, pose, torque, task.preload_n)
        yield
        pose = rpy[:, 2]
        I_w = inertia_world(task.platform, rotation_matrix(pose))
        J_w = jacobian_omega(geom, pose)
        yield
        M_inv, M_leg, n = leg_space_inertia(J_w, I_w)
        ym2, ym1, y0, yp1, yp2 = (y[:, k] for k in range(5))
        return LegMotion(
            y=y0,
            yd=(yp1 - ym1) / (2.0 * h),
            ydd=(yp1 - 2.0 * y0 + ym1) / (h * h),
            yddd=(yp2 - 2.0 * yp1 + 2.0 * ym1 - ym2) / (2.0 * h**3),
            F=F[:, 1],
            dF=(F[:, 2] - F[:, 0]) / (2.0 * h),
            M_inv=M_inv,
            M_leg=M_leg,
            n=n,
        )


class OrientationTracker:
    """Orientation tracking from the measured legs: FK vs the reference, degrees.

    ``add`` solves the forward kinematics of the measured strokes (warm-started from the last
    solution, to `TRACKER_TOL_RAD`) and keeps the max and RMS of ``|rpy_ref - rpy_fk|`` per
    axis after ``settle_s``, and the largest FK residual (the sensors' consistency).
    """

    def __init__(self, task: TaskSpace, geom: Geometry) -> None:
        self.task, self.geom = task, geom
        self._rpy = np.zeros(3)
        self.max_abs_deg = np.zeros(3)
        self.sum_sq_deg2 = np.zeros(3)
        self.count = 0
        self.residual_max_m = 0.0
        self.fk_failures = 0

    def add(self, tau_s: float, y_m: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """One sample: returns ``(rpy_ref, rpy_fk)`` in degrees, or None if FK failed."""
        rpy_ref = self.task.reference.evaluate(tau_s)[0]
        try:
            fk = forward_kinematics(
                self.geom, y_m + self.geom.neutral_lengths, self._rpy, tol_rad=TRACKER_TOL_RAD
            )
        except KinematicsError:
            self.fk_failures += 1
            self._rpy = np.zeros(3)
            return None
        self._rpy = fk.rpy
        self.residual_max_m = max(self.residual_max_m, fk.residual_m)
        if tau_s >= self.task.settle_s:
            e = np.degrees(rpy_ref - fk.rpy)
            np.maximum(self.max_abs_deg, np.abs(e), out=self.max_abs_deg)
            self.sum_sq_deg2 += e * e
            self.count += 1
        return np.degrees(rpy_ref), np.degrees(fk.rpy)

    def record(self, tau_s: float, y_m: FloatArray) -> dict[str, Any]:
        """`add` one sample; the fields it adds to ``/controller/state`` (degrees)."""
        out = self.add(tau_s, y_m)
        if out is None:
            return {}
        return {"rpy_ref_deg": out[0].tolist(), "rpy_deg": out[1].tolist()}

    def summary(self) -> dict[str, Any]:
        """JSON-able figures (degrees, m)."""
        rms = np.sqrt(self.sum_sq_deg2 / self.count) if self.count else self.sum_sq_deg2
        return {
            "axes": list(AXES),
            "settle_s": self.task.settle_s,
            "samples": self.count,
            "max_abs_error_deg": self.max_abs_deg.tolist(),
            "rms_error_deg": rms.tolist(),
            "fk_residual_max_m": self.residual_max_m,
            "fk_failures": self.fk_failures,
        }


def command_lead_s(rig: RigParams, params: ControllerParams) -> float:
    """How long after the measurement a command acts on the legs, s.

    The transport delay the design assumes, half a sample of zero-order hold and, for a
    second-order spool, its lag ``2 zeta / omega_v``: `controller.redundancy.step` cancels
    the hydraulic stiffness at the velocity predicted that much later.
    """
    g, va = params.gains, rig.valve
    lag = 0.0
    if va.spool_model == "second_order":
        lag = 2.0 * va.spool_damping / (2.0 * math.pi * va.spool_bandwidth)
    return (g.delay_samples + 0.5) * g.Ts + lag


class TaskLaw:
    """The controller node's law for a task-space scenario (`controller.redundancy`).

    The reference motion is a function of the scenario time alone, and the node's ticks fall
    on ``tau = k Ts``: it is computed `MOTION_CHUNK` ticks at a time (`LegTargets.motions`,
    whose cost is mostly per call, not per time) and each tick takes its row. While a tick
    uses chunk ``c``, it also runs one of the `MOTION_STAGES` parts of chunk ``c + 1``
    (`LegTargets.motion_stages`), then, one more tick, makes its rows for the compiled kernel
    (`controller.redundancy.reference_rows`), so no tick pays for a whole chunk. The node
    runs the law on those rows (`step_rows`, `controller.redundancy.step_rows`); `step` is
    the same law on arrays, the readable form the tests compare it with. Chunk ``c`` always
    holds ticks ``c * MOTION_CHUNK ..`` and a row depends on its time only, so a run and its
    replay see the same rows whatever the order; a jump (a replay from mid-run) computes its
    chunk at once, and a time off the ticks is computed alone (`LegTargets.motion`, the same
    function). Chunk 0 is computed here, before the loop starts.

    Parameters
    ----------
    task : TaskSpace
    geom : Geometry
    params : ControllerParams
        A ``"naive"`` design at the scenario's frequencies (`hil.session.design`).
    lead_s : float
        See `command_lead_s`.
    """

    def __init__(
        self,
        task: TaskSpace,
        geom: Geometry,
        params: ControllerParams,
        lead_s: float,
        period_ns: int | None = None,
    ) -> None:
        self.task, self.params, self.lead_s = task, params, lead_s
        self.targets = LegTargets(task, geom, params.model.M_a)
        self.period_ns = round(params.gains.Ts * 1e9) if period_ns is None else period_ns
        self.chunks_computed = 0
        self.chunks_at_once = 0
        self._chunk = self._whole_chunk(0)
        self._next: _Chunk | None = None
        self._stages: Generator[None, None, LegMotion] | None = None

    def _ticks(self, c: int) -> FloatArray:
        ticks = np.arange(c * MOTION_CHUNK, (c + 1) * MOTION_CHUNK, dtype=np.int64)
        tau: FloatArray = ticks * self.period_ns / 1e9  # as the node computes tau: ns / 1e9
        return tau

    def _whole_chunk(self, c: int) -> _Chunk:
        tau = self._ticks(c)
        self.chunks_computed += 1
        self.chunks_at_once += 1
        try:
            table = _read_only(self.targets.motions(tau))
        except HilError:  # a time of the chunk has no reference: its ticks are computed alone
            return _Chunk(c, tau.tolist(), None, None, failed=True)
        return _Chunk(c, tau.tolist(), table, redundancy.reference_rows(table))

    def _advance_next(self) -> None:
        """One part of the chunk after the current one (begun when there is none): the
        `MOTION_STAGES` parts of the motions, then their rows for the kernel."""
        c = self._chunk.index + 1
        nxt = self._next
        if nxt is None or nxt.index != c:
            tau = self._ticks(c)
            self._next = _Chunk(c, tau.tolist(), None, None)
            self._stages = self.targets.motion_stages(tau)
        elif self._stages is not None:
            try:
                next(self._stages)
            except StopIteration as done:
                self._stages, nxt.table = None, _read_only(done.value)
            except HilError:  # as in `_whole_chunk`: its ticks will be computed alone
                self._stages, nxt.failed = None, True
        elif nxt.rows is None and nxt.table is not None:
            nxt.rows = redundancy.reference_rows(nxt.table)
            self.chunks_computed += 1

    def _chunk_of(self, tau_s: float) -> tuple[_Chunk, int] | None:
        """The chunk holding tick ``tau_s`` and its row (None: ``tau_s`` is no tick time, or
        its chunk could not be computed as a whole: compute it alone)."""
        if not math.isfinite(tau_s):
            raise KinematicsError(f"tau: must be finite, got {tau_s!r}")
        k = round(tau_s * 1e9 / self.period_ns)
        if k * self.period_ns / 1e9 != tau_s:
            return None
        c, i = divmod(k, MOTION_CHUNK)
        if c != self._chunk.index:
            nxt = self._next
            if nxt is not None and nxt.index == c and (nxt.rows is not None or nxt.failed):
                self._chunk, self._next = nxt, None
            else:  # a jump (or the next chunk not ready): compute it now
                self._chunk = self._whole_chunk(c)
        self._advance_next()
        return None if self._chunk.failed else (self._chunk, i)

    def reference(self, tau_s: float) -> LegMotion:
        """The reference motion at ``tau_s`` (the row of its tick, see the class docstring)."""
        at = self._chunk_of(tau_s)
        if at is None:
            return self.targets.motion(tau_s)
        chunk, i = at
        assert chunk.table is not None
        return chunk.table.at(i)

    def reference_rows(self, tau_s: float) -> Rows:
        """`reference` as the kernel's rows (`controller.redundancy.reference_rows`)."""
        at = self._chunk_of(tau_s)
        if at is None:
            return redundancy.reference_rows(self.targets.motions(np.array([tau_s])))[0]
        chunk, i = at
        assert chunk.rows is not None
        return chunk.rows[i]

    def step_rows(
        self, state: Rows, y: Values, ydot: Values, p1: Values, p2: Values, tau_s: float
    ) -> tuple[Rows, Rows, Values]:
        """One tick at scenario time ``tau_s`` on Python floats (`redundancy.step_rows`): the
        new state rows, the ``out`` rows (`law_kernel.OUT_COLUMNS`, ``a_hat`` for ``z3``)
        and the leg references ``y_ref`` (m)."""
        try:
            ref = self.reference_rows(tau_s)
        except HilError as err:
            raise type(err)(f"task reference at tau = {tau_s:.3f} s: {err}") from err
        new, out = redundancy.step_rows(
            self.params,
            state,
            y,
            ydot,
            p1,
            p2,
            ref,
            preload_n=self.task.preload_n,
            lead_s=self.lead_s,
        )
        return new, out, [r[0] for r in ref]

    def step(
        self,
        state: ControllerState,
        y: FloatArray,
        ydot: FloatArray,
        p1: FloatArray,
        p2: FloatArray,
        tau_s: float,
    ) -> tuple[ControllerState, FloatArray, Internals, FloatArray]:
        """`step_rows` in the readable form (`controller.redundancy.step` on arrays): new
        state, spool command (m), internals and the leg references ``y_ref`` (m)."""
        ref = self.reference(tau_s)
        new, u, internals = redundancy.step(
            self.params,
            state,
            y,
            ydot,
            p1,
            p2,
            ref,
            tau_s,
            preload_n=self.task.preload_n,
            lead_s=self.lead_s,
        )
        return new, u, internals, ref.y


@dataclass
class _Chunk:
    """`MOTION_CHUNK` ticks of `TaskLaw`'s reference from tick ``index * MOTION_CHUNK``: their
    times, the motions (None while being computed) and the kernel's rows (None until made);
    ``failed`` when they cannot be computed as a whole (`TaskLaw` then takes each tick alone,
    so the error comes at the first tick that has no reference, as without chunks)."""

    index: int
    tau: list[float]
    table: LegMotion | None
    rows: list[Rows] | None
    failed: bool = False
    """A time of the chunk has no reference (outside the workspace, a singular pose)."""


def _read_only(table: LegMotion) -> LegMotion:
    """``table`` with its arrays made read-only (its rows are handed out as views)."""
    for name in LegMotion.__dataclass_fields__:
        getattr(table, name).setflags(write=False)
    return table


def check_reference(task: TaskSpace, geom: Geometry, duration_s: float, period_ns: int) -> None:
    """Raise `ConfigError` if the orientation reference leaves the workspace within the run.

    Every tick the law runs, ``tau = k period < duration_s`` (the controller node's count),
    with the difference points ``tau + k h`` the leg targets need (`LegTargets.motions`),
    in blocks of `CHECK_BLOCK` ticks: a scenario whose amplitude is too large fails before
    anything moves, with the first time and axis outside, instead of in the middle of the
    run. It checks the ``rpy`` limits only; a singular pose inside them (not in the rig's
    default geometry, whose ``cond(J_w)`` stays below 23 there) faults the run when it comes
    (`controller.node`, `Fault.INTERNAL`). Cost: ~15 ms for a 40 s run, 1.1-1.3 s for 2.4 h
    (measured), linear in the duration.
    """
    n_ticks = -(-round(duration_s * 1e9) // period_ns)  # ceil: the ticks with k P < duration
    lim = np.asarray(geom.rpy_limit_rad) * (1.0 + 1e-12)  # as `hil.kinematics` checks
    for start in range(0, n_ticks, CHECK_BLOCK):
        ticks = np.arange(start, min(start + CHECK_BLOCK, n_ticks), dtype=np.int64)
        t = (ticks * period_ns / 1e9)[:, None] + _FD_OFFSETS * FD_STEP_S
        rpy = task.reference.evaluate(t)[0]
        outside = np.abs(rpy) > lim
        if np.any(outside):
            i, j, axis = (int(v) for v in np.argwhere(outside)[0])
            raise ConfigError(
                f"task reference: {AXES[axis]} = {math.degrees(rpy[i, j, axis]):.3f} deg at "
                f"t = {t[i, j]:.4f} s is outside the workspace +/-"
                f"{math.degrees(geom.rpy_limit_rad[axis]):.3f} deg (amplitudes, offsets or "
                f"steps too large)"
            )


def task_controller(
    rig: RigParams, scenario: Scenario, params: ControllerParams, period_ns: int | None = None
) -> tuple[TaskLaw | None, OrientationTracker | None]:
    """The controller node's task-space law and orientation tracker (None, None: per-leg).

    The reference is checked against the workspace over the scenario's duration first
    (`check_reference`). ``period_ns``: the node's period (default: the design's ``Ts``).
    """
    if scenario.task is None:
        return None, None
    geom = Geometry.from_params(rig.geometry)
    period = round(params.gains.Ts * 1e9) if period_ns is None else period_ns
    check_reference(scenario.task, geom, scenario.duration_s, period)
    law_ = TaskLaw(scenario.task, geom, params, command_lead_s(rig, params), period)
    return law_, OrientationTracker(scenario.task, geom)
