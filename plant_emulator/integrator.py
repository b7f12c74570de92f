"""Fixed-step RK4 integration of the cylinder model and the `Plant` that holds its state.

`rk4_step` is pure; `stable_step` derives the step from the fastest mode of the model;
`Plant.advance` integrates an exact duration with the command and load held (zero-order
hold), as the emulator does once per CAN cycle. See ``docs/model.md`` ("## Plant").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final

import numpy as np

from hil.config import RigParams
from hil.errors import ConfigError
from plant_emulator.hydraulics import (
    N_STATES,
    P1,
    P2,
    XV,
    XV_DOT,
    YDOT,
    CylinderCoefficients,
    FloatArray,
    coefficients,
    compliances,
    derivatives,
    hydraulic_natural_frequency,
    steady_pressures,
)
from plant_emulator.rk4_adapter import scalar_rk4

RK4_REAL_SAFETY: Final = 2.0
"""``dt * rate`` allowed for the real pressure modes: RK4 is stable to ``dt |lambda| = 2.785``
on the negative real axis, so this keeps a factor 1.39 (these modes are fast transients: they
need stability, not accuracy; ``R(-2) = 0.33`` is still monotone)."""

RK4_OSC_SAFETY: Final = 1.0
"""``dt * omega`` allowed for the oscillatory modes (hydraulic, spool): at least 6.3 steps per
period, a relative RK4 error below ``(omega dt)^5 / 120 < 1 %`` per step and well inside the
stability limit 2.83 on the imaginary axis."""

_INF: Final = math.inf
RELIEF_MARGIN: Final = 0.1
"""Pressures are clamped at ``p_s + RELIEF_MARGIN (p_s - p_0)``: a stand-in relief valve."""


def pressure_bounds(c: CylinderCoefficients) -> tuple[float, float]:
    """Clamp range of the chamber pressures, Pa: ``[p_0, p_s + RELIEF_MARGIN (p_s - p_0)]``.

    The floor is the tank pressure: the model has no cavitation, and the regularised orifice
    (`hydraulics.regularised_sqrt`) refills a chamber from tank below it.
    """
    return c.p_0, c.p_s + RELIEF_MARGIN * (c.p_s - c.p_0)


def mode_rates(c: CylinderCoefficients) -> dict[str, float]:
    """Fastest rate of each mode of the model, 1/s (rad/s for the oscillatory ones).

    - ``"hydraulic"``: `hydraulic_natural_frequency` at the stiffest point of the stroke (the
      ends for ``"stroke"`` volumes, any ``y`` for ``"constant"``).
    - ``"spool"``: ``2 pi f_v`` (``"second_order"`` spool; 0 for ``"ideal"``).
    - ``"pressure_1"``, ``"pressure_2"``: the chamber pressure mode
      ``(dq/dp + 2 C_i + C_e) / xi_min``, with the largest orifice slope
      ``dq/dp = C_d w sqrt(2/rho) x_v,max / sqrt(dp_reg)`` (full spool, zero pressure drop, see
      `hydraulics.regularised_sqrt`) and the smallest compliance over the stroke.
    """
    ys = np.zeros(1) if c.volume_model == "constant" else np.array([-0.5, 0.0, 0.5]) * c.stroke
    xi1, xi2 = compliances(c, ys)
    slope = c.spool_limit / math.sqrt(c.dp_reg)
    leak = 2.0 * c.Ci + c.Ce
    return {
        "hydraulic": float(np.max(hydraulic_natural_frequency(c, ys))),
        "spool": c.omega_v if c.spool_model == "second_order" else 0.0,
        "pressure_1": (c.k5 * slope + leak) / float(np.min(xi1)),
        "pressure_2": (c.k6 * slope + leak) / float(np.min(xi2)),
    }


def stable_step(c: CylinderCoefficients) -> float:
    """Fixed RK4 step, s, from the fastest modes of `mode_rates`.

    ``dt = min(RK4_REAL_SAFETY / max(pressure rates), RK4_OSC_SAFETY / max(omega_h, omega_v))``.
    The rates bound the eigenvalues of the linearised model over every state the integrator
    allows (spool within its limit, ``y`` within the stroke): the modes hardly couple, which
    the tests check on the numerical Jacobian.
    """
    r = mode_rates(c)
    osc = max(r["hydraulic"], r["spool"])
    real = max(r["pressure_1"], r["pressure_2"])
    return min(RK4_REAL_SAFETY / real, RK4_OSC_SAFETY / osc)


def substeps(duration_s: float, dt_max_s: float) -> tuple[float, ...]:
    """RK4 substeps covering exactly ``duration_s``: full ones of ``dt_max_s``, a shorter last.

    The count is ``ceil(duration_s / dt_max_s)`` with a relative tolerance, so 1 ms over
    0.1 ms steps is 10 steps, not 11; none for ``duration_s = 0``.
    """
    n = math.ceil(duration_s / dt_max_s * (1.0 - 1e-12)) if duration_s > 0 else 0
    return (dt_max_s,) * (n - 1) + (duration_s - (n - 1) * dt_max_s,) if n else ()


def _clamp(c: CylinderCoefficients, x: FloatArray, p_lo: float, p_hi: float) -> int:
    """Clamp pressures and the spool of ``x`` in place; return how many values were clamped."""
    n = 0
    pr = x[:, P1 : P2 + 1]
    if pr.min() < p_lo or pr.max() > p_hi:  # else nothing to clamp: the usual case
        n += int(np.count_nonzero((pr < p_lo) | (pr > p_hi)))
        np.clip(pr, p_lo, p_hi, out=pr)
    if c.spool_model == "second_order":
        lim = c.spool_limit
        xv = x[:, XV]
        if np.abs(xv).max() > lim:
            hi = xv > lim
            lo = xv < -lim
            n += int(np.count_nonzero(hi) + np.count_nonzero(lo))
            xv_dot = x[:, XV_DOT]
            # the spool stops at its limit: drop the velocity pointing further out
            xv_dot[(hi & (xv_dot > 0)) | (lo & (xv_dot < 0))] = 0.0
            np.clip(xv, -lim, lim, out=xv)
    return n


def _rk4(
    c: CylinderCoefficients, x: FloatArray, u_cmd: FloatArray, F_L: FloatArray, h: float
) -> FloatArray:
    """One classical RK4 step of `derivatives` (no clamping), a new array."""
    k1 = derivatives(c, x, u_cmd, F_L)
    k2 = derivatives(c, x + (0.5 * h) * k1, u_cmd, F_L)
    k3 = derivatives(c, x + (0.5 * h) * k2, u_cmd, F_L)
    k4 = derivatives(c, x + h * k3, u_cmd, F_L)
    k2 += k3
    k2 *= 2.0
    k1 += k4
    k1 += k2
    k1 *= h / 6.0
    k1 += x
    if c.spool_model == "ideal":
        lim = c.spool_limit
        np.clip(u_cmd, -lim, lim, out=k1[:, XV])
        k1[:, XV_DOT] = 0.0
    return k1


def _check_legs(name: str, a: object, n: int) -> FloatArray:
    arr = np.asarray(a, dtype=float)
    if arr.shape != (n,):
        raise ConfigError(f"{name}: expected shape ({n},), got {arr.shape}")
    if not all(map(math.isfinite, arr.tolist())):  # cheaper than numpy for a few legs
        raise ConfigError(f"{name}: must be finite, got {arr}")
    return arr


def _check_lists(n: int, u_cmd: Sequence[float], F_L: Sequence[float]) -> None:
    """`Plant.advance_lists`' inputs one by one: ConfigError naming the first bad one."""
    for name, values in (("u_cmd", u_cmd), ("F_L", F_L)):
        if len(values) != n:
            raise ConfigError(f"{name}: expected {n} values, got {len(values)}")
        if not all(map(math.isfinite, values)):
            raise ConfigError(f"{name}: must be finite, got {list(values)}")


def _check_duration(duration_s: float) -> None:
    if not (math.isfinite(duration_s) and duration_s >= 0):
        raise ConfigError(f"duration_s: must be finite and >= 0 s, got {duration_s!r}")


def rk4_step(
    c: CylinderCoefficients, x: FloatArray, u_cmd: FloatArray, F_L: FloatArray, dt_s: float
) -> tuple[FloatArray, int]:
    """One RK4 step of length ``dt_s`` with ``u_cmd`` and ``F_L`` held, then clamping.

    Pressures are clamped to `pressure_bounds`, the ``"second_order"`` spool to
    ``+/- spool_limit`` (its outward velocity zeroed); an ``"ideal"`` spool is set to
    ``clip(u_cmd)``. The input ``x`` is not modified.

    Parameters
    ----------
    c : CylinderCoefficients
    x : ndarray, shape (N, 6)
    u_cmd, F_L : ndarray, shape (N,)
        Spool command (m) and load force (N).
    dt_s : float
        Step, s (> 0; keep it at most `stable_step`).

    Returns
    -------
    x_new : ndarray, shape (N, 6)
    n_clamped : int
        Number of state values that were clamped.

    Raises
    ------
    ConfigError
        Wrong shapes, non-finite inputs or a non-positive step.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != N_STATES:
        raise ConfigError(f"x: expected shape (N, {N_STATES}), got {x.shape}")
    n = x.shape[0]
    u = _check_legs("u_cmd", u_cmd, n)
    f = _check_legs("F_L", F_L, n)
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise ConfigError(f"dt_s: must be a finite step > 0 s, got {dt_s!r}")
    x_new = _rk4(c, x, u, f, dt_s)
    p_lo, p_hi = pressure_bounds(c)
    return x_new, _clamp(c, x_new, p_lo, p_hi)


class Plant:
    """The N cylinders of the rig, integrated with RK4 under a zero-order hold.

    Parameters
    ----------
    rig : RigParams
    n_legs : int, optional
        Number of legs (default ``rig.n_legs``).
    y0 : ndarray, shape (n_legs,), optional
        Initial piston positions, m (default 0: mid-stroke).
    F_L0 : ndarray, shape (n_legs,), optional
        Load the initial pressures balance, N (default 0); see `steady_pressures`.

    Attributes
    ----------
    c : CylinderCoefficients
    x : ndarray, shape (n_legs, 6)
        State, columns `hydraulics.STATE_NAMES`; starts at rest.
    t_s : float
        Integrated time, s.
    clamp_events : int
        Total number of clamped state values so far (see `rk4_step`).
    dt_max_s : float
        Largest substep, `stable_step`.
    """

    def __init__(
        self,
        rig: RigParams,
        n_legs: int | None = None,
        y0: FloatArray | None = None,
        F_L0: FloatArray | None = None,
    ) -> None:
        n = rig.n_legs if n_legs is None else n_legs
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ConfigError(f"n_legs: must be an integer >= 1, got {n!r}")
        n = int(n)
        self.c = coefficients(rig)
        y = np.zeros(n) if y0 is None else _check_legs("y0", y0, n)
        if self.c.volume_model == "stroke" and np.any(np.abs(y) > 0.5 * self.c.stroke):
            raise ConfigError(
                f"y0: must lie within the stroke +/-{0.5 * self.c.stroke:g} m "
                f"(y measured from mid-stroke), got {y}"
            )
        f = np.zeros(n) if F_L0 is None else _check_legs("F_L0", F_L0, n)
        p1, p2 = steady_pressures(self.c, f)
        self.x: FloatArray = np.zeros((n, N_STATES))
        self.x[:, 0] = y
        self.x[:, P1] = p1
        self.x[:, P2] = p2
        self.n_legs = n
        self.t_s = 0.0
        self.clamp_events = 0
        self.dt_max_s = stable_step(self.c)
        self._kernel = scalar_rk4(self.c, *pressure_bounds(self.c))
        self._steps: tuple[float, tuple[float, ...]] = (0.0, ())

    def _substeps(self, duration_s: float) -> tuple[float, ...]:
        """`substeps` of ``duration_s``, s (the last duration's are kept)."""
        if duration_s != self._steps[0]:
            self._steps = (duration_s, substeps(duration_s, self.dt_max_s))
        return self._steps[1]

    def advance(self, u_cmd: FloatArray, F_L: FloatArray, duration_s: float) -> FloatArray:
        """Integrate exactly ``duration_s`` with ``u_cmd`` and ``F_L`` held constant.

        Full substeps of `dt_max_s` and a shortened last one, each `rk4_step` with its
        clamping (computed by `rk4_kernel.ScalarRk4`); `x` is updated in place (its array
        object stays the same), `t_s` and `clamp_events` advance.

        Parameters
        ----------
        u_cmd : ndarray, shape (n_legs,)
            Spool command, m (saturated at the spool limit).
        F_L : ndarray, shape (n_legs,)
            Load force, N.
        duration_s : float
            Time to integrate, s (>= 0).

        Returns
        -------
        ndarray, shape (n_legs, 6)
            A copy of the new state.

        Raises
        ------
        ConfigError
            Wrong shapes, non-finite inputs or a negative duration.
        """
        u = _check_legs("u_cmd", u_cmd, self.n_legs)
        f = _check_legs("F_L", F_L, self.n_legs)
        _check_duration(duration_s)
        self._advance(u.tolist(), f.tolist(), duration_s)
        return self.x.copy()

    def advance_lists(
        self, u_cmd: Sequence[float], F_L: Sequence[float], duration_s: float
    ) -> list[list[float]]:
        """`advance` with the inputs as Python floats, returning the new state as rows.

        The same integration as `advance` (which is built on it), for a caller that holds
        its numbers as floats (the emulator's cycle): no array in or out, the finiteness
        checked with one sum of both inputs (finite only if every value is; the inputs value
        by value only when it is not, which also names the bad one).

        Parameters
        ----------
        u_cmd : sequence of float, length n_legs
            Spool command, m (saturated at the spool limit).
        F_L : sequence of float, length n_legs
            Load force, N.
        duration_s : float
            Time to integrate, s (>= 0).

        Returns
        -------
        list of n_legs lists of 6 floats
            The new state, ``x.tolist()`` (new lists: later steps do not modify them).

        Raises
        ------
        ConfigError
            Wrong lengths, non-finite inputs or a negative duration.
        """
        n = self.n_legs
        if len(u_cmd) != n or len(F_L) != n or not math.isfinite(sum(u_cmd) + sum(F_L)):
            _check_lists(n, u_cmd, F_L)  # raises unless the sum only overflowed
        if not 0.0 <= duration_s < _INF:  # also NaN
            _check_duration(duration_s)
        return self._advance(u_cmd, F_L, duration_s)

    def _advance(
        self, u_cmd: Sequence[float], F_L: Sequence[float], duration_s: float
    ) -> list[list[float]]:
        """`advance` on checked inputs: `x` updated in place; the new state as rows."""
        rows = self.x.tolist()
        last_s, steps = self._steps
        if duration_s != last_s:
            steps = self._substeps(duration_s)
        if steps:
            u = u_cmd if isinstance(u_cmd, list) else list(u_cmd)  # the kernel takes lists
            f = F_L if isinstance(F_L, list) else list(F_L)
            self.clamp_events += self._kernel.advance_rows(rows, u, f, steps)
            self.x[:] = rows
        self.t_s += duration_s
        return rows

    def measurements(self) -> dict[str, FloatArray]:
        """What the sensors see, as copies.

        Returns
        -------
        dict of ndarray, shape (n_legs,)
            ``y`` (m), ``ydot`` (m/s), ``p1``, ``p2`` (Pa), ``xv`` (m).
        """
        x = self.x
        return {
            "y": x[:, 0].copy(),
            "ydot": x[:, YDOT].copy(),
            "p1": x[:, P1].copy(),
            "p2": x[:, P2].copy(),
            "xv": x[:, XV].copy(),
        }
