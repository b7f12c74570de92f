"""The coupled plant: the platform's rotation about B_5 driven by the four hydraulic legs.

The platform is a rigid body on the passive leg's spherical joint B_5 (paper Section 2); its
state is ``q = (roll, pitch, yaw, omega_x, omega_y, omega_z)`` (rad, rad/s, conventions of
`hil.kinematics`, ``omega`` in the base frame). Each leg keeps the hydraulic state of
`plant_emulator.hydraulics` (chamber pressures of eqs. (3)-(4), spool), but its ``y`` and
``ydot`` now follow from the platform: ``y_i = L_i(rpy) - L_i,neutral``,
``ydot_i = (J_w omega)_i``. The legs push the platform with ``F_i = A6 p1_i - A7 p2_i -
k_f ydot_i`` (eq. (5) without the leg's own mass), so::

    d(rpy)/dt = E(rpy)^-1 omega
    I_w d(omega)/dt = J_w^T F + tau_g - omega x (I_w omega)      (Euler, about B_5, in {A})

with ``I_w = R I_B5 R^T`` and ``tau_g`` the gravity torque of a centre of mass above B_5. The
legs are massless here: the rig's ``M_a`` is not used. ``docs/model.md`` ("## Kinematics and
the coupled platform") derives it and lists the assumptions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt
import scipy.linalg

from hil.config import RigParams
from hil.errors import ConfigError
from hil.kinematics import (
    Geometry,
    distribute_torque,
    jacobian_omega,
    leg_geometry,
    leg_strokes,
    null_vector,
    rotation_matrix,
)
from plant_emulator.hydraulics import (
    N_STATES,
    P1,
    P2,
    XV,
    YDOT,
    CylinderCoefficients,
    FloatArray,
    Y,
    coefficients,
    compliances,
    derivatives,
    steady_pressures,
)
from plant_emulator.integrator import (
    RK4_OSC_SAFETY,
    RK4_REAL_SAFETY,
    _check_legs,
    mode_rates,
    pressure_bounds,
    substeps,
)
from plant_emulator.rk4_adapter import coupled_rk4, scalar_rk4
from plant_emulator.rk4_kernel import LegMotion

N_LEGS: Final = 4
TRAVEL_MARGIN: Final = 1.5
"""`leg_travel` allows for strokes this much beyond the workspace's (``"stroke"`` volumes)."""
PLATFORM_STATE_NAMES: Final = ("roll", "pitch", "yaw", "omega_x", "omega_y", "omega_z")


@dataclass(frozen=True, kw_only=True)
class PlatformParams:
    """Moving platform as a homogeneous box, SI (assumptions: the paper gives none).

    Parameters
    ----------
    mass_kg : float
        Platform mass with its payload, kg.
    size_m : tuple of 3 float
        Box edges along the platform's x, y, z axes, m (default: the paper's 2.4 x 3.6 m
        rectangle, 0.3 m thick).
    com_height_m : float
        Height of the centre of mass above B_5 along the platform's z axis, m (default: a box
        resting on the joint, half its thickness; 0 puts it at B_5, negative below).
    inertia_kgm2 : tuple of 3 float, optional
        Principal moments about the centre of mass along the platform axes, kg m^2, instead of
        the box's ``m (b^2 + c^2) / 12`` etc.
    gravity_mps2 : float
        Gravitational acceleration, m/s^2, along ``-z`` of the base frame (0 turns it off).
    """

    mass_kg: float = 2000.0
    size_m: tuple[float, float, float] = (2.4, 3.6, 0.3)
    com_height_m: float = 0.15
    inertia_kgm2: tuple[float, float, float] | None = None
    gravity_mps2: float = 9.80665

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass_kg) and self.mass_kg > 0):
            raise ConfigError(f"platform.mass_kg: must be > 0 kg, got {self.mass_kg!r}")
        if len(self.size_m) != 3 or not all(math.isfinite(v) and v > 0 for v in self.size_m):
            raise ConfigError(f"platform.size_m: expected 3 lengths > 0 m, got {self.size_m!r}")
        if not math.isfinite(self.com_height_m):
            raise ConfigError(f"platform.com_height_m: must be finite, got {self.com_height_m!r}")
        if not (math.isfinite(self.gravity_mps2) and self.gravity_mps2 >= 0):
            raise ConfigError(f"platform.gravity_mps2: must be >= 0, got {self.gravity_mps2!r}")
        inertia = self.inertia_kgm2
        if inertia is not None and (
            len(inertia) != 3 or not all(math.isfinite(v) and v > 0 for v in inertia)
        ):
            raise ConfigError(f"platform.inertia_kgm2: expected 3 moments > 0, got {inertia!r}")

    @property
    def inertia_com(self) -> FloatArray:
        """Principal moments about the centre of mass, platform axes, kg m^2, shape (3,)."""
        if self.inertia_kgm2 is not None:
            return np.array(self.inertia_kgm2, dtype=float)
        a, b, c = self.size_m
        return self.mass_kg / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])

    @property
    def inertia_b5(self) -> FloatArray:
        """Principal moments about B_5 (parallel axis along z), platform axes, kg m^2."""
        d2 = self.mass_kg * self.com_height_m**2
        out: FloatArray = self.inertia_com + np.array([d2, d2, 0.0])
        return out


def gravity_torque(p: PlatformParams, R: FloatArray) -> FloatArray:
    """Gravity torque about B_5 in {A}, N m: ``(R c) x (0, 0, -m g)``, ``c = (0, 0, d)``.

    With the centre of mass above B_5 (``d > 0``) it tips the platform further (``roll > 0``
    gives ``tau_x > 0``): the legs must hold it. ``R`` may be a stack (..., 3, 3): the result is
    (..., 3).
    """
    w = p.mass_kg * p.gravity_mps2 * p.com_height_m
    if R.ndim == 2:
        return np.array([-w * R[1, 2], w * R[0, 2], 0.0])
    out = np.zeros(R.shape[:-1])
    out[..., 0] = -w * R[..., 1, 2]
    out[..., 1] = w * R[..., 0, 2]
    return out


def potential_energy(p: PlatformParams, R: FloatArray) -> float:
    """Gravitational energy ``m g d (R e_z)_z`` relative to B_5's height, J."""
    return float(p.mass_kg * p.gravity_mps2 * p.com_height_m * R[2, 2])


def inertia_world(p: PlatformParams, R: FloatArray) -> FloatArray:
    """Inertia about B_5 in {A}, ``R diag(I_B5) R^T``, kg m^2, shape (3, 3) (or (..., 3, 3)
    for a stack of rotations)."""
    out: FloatArray = (R * p.inertia_b5) @ np.swapaxes(R, -1, -2)
    return out


def _rpy_rates(rpy: FloatArray, w: FloatArray) -> FloatArray:
    """``d(rpy)/dt = E(rpy)^-1 omega`` (`hil.kinematics.rpy_rate_matrix`)."""
    _, pitch, yaw = rpy
    cp, sp, cy, sy = math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    a = (cy * w[0] + sy * w[1]) / cp
    return np.array([a, -sy * w[0] + cy * w[1], w[2] + sp * a])


def coupled_derivatives(
    c: CylinderCoefficients,
    geom: Geometry,
    p: PlatformParams,
    q: FloatArray,
    x: FloatArray,
    u_cmd: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Time derivative of the coupled state (the readable reference of `CoupledPlant`).

    Parameters
    ----------
    c : CylinderCoefficients
    geom : Geometry
    p : PlatformParams
    q : ndarray, shape (6,)
        Platform state `PLATFORM_STATE_NAMES` (rad, rad/s).
    x : ndarray, shape (4, 6)
        Leg states (`hydraulics.STATE_NAMES`); columns ``y``, ``ydot`` are ignored (they follow
        from ``q``), ``p1``, ``p2``, ``xv``, ``xv_dot`` are states.
    u_cmd : ndarray, shape (4,)
        Spool commands, m.

    Returns
    -------
    dq : ndarray, shape (6,)
    dx : ndarray, shape (4, 6)
        Pressure and spool columns from `hydraulics.derivatives` with the legs' ``y``,
        ``ydot`` of the pose; ``dx[:, Y]`` is ``ydot`` and ``dx[:, YDOT]`` the leg acceleration
        ``J_w domega + (|omega x r|^2 - ydot^2) / L + u . (omega x (omega x r))``.
    """
    rpy, w = q[:3], q[3:]
    R = rotation_matrix(rpy)
    r, u, L = leg_geometry(geom, R)
    Jw = np.cross(r, u)
    xs = np.array(x, dtype=float)
    xs[:, Y] = L - geom.neutral_lengths
    xs[:, YDOT] = Jw @ w
    dx = derivatives(c, xs, u_cmd, np.zeros(len(xs)))
    F = c.A6 * xs[:, P1] - c.A7 * xs[:, P2] - c.k_f * xs[:, YDOT]
    Iw = inertia_world(p, R)
    tau = Jw.T @ F + gravity_torque(p, R) - np.cross(w, Iw @ w)
    dw = np.linalg.solve(Iw, tau)
    rdot = np.cross(w, r)
    dx[:, Y] = xs[:, YDOT]
    dx[:, YDOT] = (
        Jw @ dw
        + (np.einsum("ij,ij->i", rdot, rdot) - xs[:, YDOT] ** 2) / L
        + np.einsum("ij,ij->i", u, np.cross(w, rdot))
    )
    return np.concatenate([_rpy_rates(rpy, w), dw]), dx


def _workspace_poses(geom: Geometry, n: int = 3) -> FloatArray:
    """An ``n x n x n`` grid of poses over the workspace box (n = 3: corners, edge and face
    centres, centre), shape (n^3, 3)."""
    g = [np.linspace(-lim, lim, n) for lim in geom.rpy_limit_rad]
    return np.stack(np.meshgrid(*g, indexing="ij"), axis=-1).reshape(-1, 3)


def leg_travel(geom: Geometry, margin: float = TRAVEL_MARGIN) -> float:
    """Largest leg stroke ``|y|`` the step rule allows for, m.

    ``margin`` times the largest ``|y_i|`` over a 5 x 5 x 5 grid of the workspace box (0.78 m
    for the paper's geometry and default workspace).
    """
    return margin * float(np.max(np.abs(leg_strokes(geom, _workspace_poses(geom, 5)))))


def platform_mode_rates(
    c: CylinderCoefficients, geom: Geometry, p: PlatformParams, travel_m: float | None = None
) -> dict[str, float]:
    """Fastest rates of the coupled plant's modes over the workspace.

    The legs' strokes stay within ``+/- travel_m`` (default `leg_travel`), so for
    ``"stroke"`` volumes the smallest chamber compliances are those at ``y = +/- travel_m``,
    not at the cylinder's ends as in the single-leg `integrator.mode_rates`.

    - ``"platform"``: the hydraulic oscillation of the platform, rad/s: the largest
      ``sqrt(eig(K, I_w))`` with ``K = J_w^T diag(k_h) J_w`` and the stiffest leg
      ``k_h = A6^2/xi_1 + A7^2/xi_2`` (the single leg's ``omega_h^2 M_a``) over the travel,
      taken over the 27 poses of the workspace box (corners, edge and face centres, centre).
    - ``"platform_damping"``: the largest ``eig(k_f J_w^T J_w, I_w)``, 1/s.
    - ``"pressure_1"``, ``"pressure_2"``: the chamber pressure modes of `integrator.mode_rates`,
      ``(C_d w sqrt(2/rho) x_v,max / sqrt(dp_reg) + 2 C_i + C_e) / xi_min``, with ``xi_min``
      over the travel, 1/s.
    """
    travel = leg_travel(geom) if travel_m is None else travel_m
    if c.volume_model == "constant":
        ys = np.zeros(1)
    else:
        ys = np.array([-1.0, 0.0, 1.0]) * min(travel, 0.5 * c.stroke)
    xi1, xi2 = compliances(c, ys)
    k_h = float(np.max(c.A6**2 / xi1 + c.A7**2 / xi2))
    w2, damp = 0.0, 0.0
    for rpy in _workspace_poses(geom):
        Jw = jacobian_omega(geom, rpy)
        Iw = inertia_world(p, rotation_matrix(rpy))
        JtJ = Jw.T @ Jw
        w2 = max(w2, float(scipy.linalg.eigh(k_h * JtJ, Iw, eigvals_only=True)[-1]))
        damp = max(damp, float(scipy.linalg.eigh(c.k_f * JtJ, Iw, eigvals_only=True)[-1]))
    slope = c.spool_limit / math.sqrt(c.dp_reg)
    leak = 2.0 * c.Ci + c.Ce
    return {
        "platform": math.sqrt(w2),
        "platform_damping": damp,
        "pressure_1": (c.k5 * slope + leak) / float(np.min(xi1)),
        "pressure_2": (c.k6 * slope + leak) / float(np.min(xi2)),
    }


def coupled_stable_step(
    c: CylinderCoefficients, geom: Geometry, p: PlatformParams, travel_m: float | None = None
) -> float:
    """Fixed RK4 step of the coupled plant, s.

    ``dt = min(RK4_REAL_SAFETY / max(pressure_1, pressure_2, platform_damping),
    RK4_OSC_SAFETY / max(platform, spool))`` with the rates of `platform_mode_rates` and the
    spool's ``2 pi f_v`` (`integrator.mode_rates`; its single-leg ``"hydraulic"`` rate, which
    uses ``M_a``, does not apply).
    """
    rp = platform_mode_rates(c, geom, p, travel_m)
    real = max(rp["pressure_1"], rp["pressure_2"], rp["platform_damping"])
    osc = max(rp["platform"], mode_rates(c)["spool"])
    return min(RK4_REAL_SAFETY / real, RK4_OSC_SAFETY / osc)


class CoupledPlant:
    """Four hydraulic legs and the platform, integrated together with RK4 (zero-order hold).

    Same interface as `integrator.Plant` (``advance``, ``x``, ``measurements``) without the
    load input: the legs' loads are the platform's reaction.

    Parameters
    ----------
    rig : RigParams
        Hydraulics and geometry (``rig.n_legs`` must be 4).
    platform : PlatformParams, optional
        Platform mass and inertia (default `PlatformParams()`).
    geometry : Geometry, optional
        Geometry and workspace (default ``Geometry.from_params(rig.geometry)``).
    rpy0 : array_like, shape (3,), optional
        Initial orientation, rad (default 0), inside the workspace.
    omega0 : array_like, shape (3,), optional
        Initial angular velocity in {A}, rad/s (default 0).
    preload_n : float
        Internal leg force of the initial pressures, N (`hil.kinematics.distribute_torque`).

    Attributes
    ----------
    c : CylinderCoefficients
    geom : Geometry
    params : PlatformParams
    x : ndarray, shape (4, 6)
        Leg states, columns `hydraulics.STATE_NAMES`; ``y``, ``ydot`` follow the platform.
    q : ndarray, shape (6,)
        Platform state `PLATFORM_STATE_NAMES`.
    t_s : float
        Integrated time, s.
    clamp_events : int
        Clamped pressure and spool values so far (`integrator.rk4_step`).
    dt_max_s : float
        Largest substep, `coupled_stable_step`.
    travel_m : float
        Leg stroke ``|y|`` the step is sized for (`leg_travel`), m.
    travel_events : int
        `advance` calls that ended with a leg beyond ``travel_m``: the platform left the
        workspace by more than the margin and, with ``"stroke"`` volumes, the step may be too
        long there. Nothing else checks the workspace while integrating (no end stops).

    Notes
    -----
    The start is at rest and in static equilibrium: the leg forces are the torque distribution
    of ``-tau_g`` plus ``preload_n``, and each leg has the null-valve pressures of that force
    (`hydraulics.steady_pressures`).
    """

    def __init__(
        self,
        rig: RigParams,
        platform: PlatformParams | None = None,
        *,
        geometry: Geometry | None = None,
        rpy0: npt.ArrayLike | None = None,
        omega0: npt.ArrayLike | None = None,
        preload_n: float = 0.0,
    ) -> None:
        if rig.n_legs != N_LEGS:
            raise ConfigError(f"n_legs: the coupled plant has {N_LEGS} legs, got {rig.n_legs}")
        self.c = coefficients(rig)
        self.geom = Geometry.from_params(rig.geometry) if geometry is None else geometry
        self.params = PlatformParams() if platform is None else platform
        rpy = np.zeros(3) if rpy0 is None else np.asarray(rpy0, dtype=float)
        w = np.zeros(3) if omega0 is None else np.asarray(omega0, dtype=float)
        if w.shape != (3,) or not np.all(np.isfinite(w)):
            raise ConfigError(f"omega0: expected 3 finite rates in rad/s, got {w!r}")
        R = rotation_matrix(rpy)
        F0 = distribute_torque(self.geom, rpy, -gravity_torque(self.params, R), preload_n)
        p1, p2 = steady_pressures(self.c, F0)
        self.q: FloatArray = np.concatenate([rpy, w])
        self.x: FloatArray = np.zeros((N_LEGS, N_STATES))
        self.x[:, P1] = p1
        self.x[:, P2] = p2
        self.n_legs = N_LEGS
        self.t_s = 0.0
        self.clamp_events = 0
        self.travel_m = leg_travel(self.geom)
        self.travel_events = 0
        self.dt_max_s = coupled_stable_step(self.c, self.geom, self.params, self.travel_m)
        self._setup_fast_path()
        self._set_leg_motion()

    # --- fast right-hand side ----------------------------------------------------------------

    def _setup_fast_path(self) -> None:
        """The compiled kernel of the RK4 substeps and the legs' kinematics (`rk4_kernel`)."""
        self._kernel = coupled_rk4(
            self.geom, self.params, scalar_rk4(self.c, *pressure_bounds(self.c))
        )

    def _legs(self) -> tuple[LegMotion, LegMotion, LegMotion, LegMotion]:
        """Each leg's ``(y, ydot, J_w row)`` at the platform state `q` (`CoupledRk4.motion`).

        ``y_i = L_i - L_i,neutral`` with ``L_i = |R b_i + d_i|``, ``J_w,i = (r_i x d_i) / L_i``
        (``r_i = R b_i``; `hil.kinematics.jacobian_omega`), ``ydot_i = J_w,i . omega``.
        """
        roll, pitch, yaw, wx, wy, wz = self.q.tolist()
        return self._kernel.motion((roll, pitch, yaw, wx, wy, wz))

    def _set_leg_motion(self) -> None:
        """Write the legs' ``y``, ``ydot`` of the platform state into `x`."""
        self.x[:, Y : YDOT + 1] = [leg[:2] for leg in self._legs()]

    # --- public ------------------------------------------------------------------------------

    def advance(self, u_cmd: FloatArray, duration_s: float) -> FloatArray:
        """Integrate exactly ``duration_s`` with the spool commands ``u_cmd`` held.

        Full substeps of `dt_max_s` and a shortened last one; `x` and `q` are updated in
        place, `t_s`, `clamp_events` and `travel_events` advance.

        Parameters
        ----------
        u_cmd : ndarray, shape (4,)
            Spool commands, m (saturated at the spool limit).
        duration_s : float
            Time to integrate, s (>= 0).

        Returns
        -------
        ndarray, shape (4, 6)
            A copy of the new leg states.

        Raises
        ------
        ConfigError
            Wrong shape, non-finite command or a negative duration.
        """
        u = _check_legs("u_cmd", u_cmd, N_LEGS)
        if not (math.isfinite(duration_s) and duration_s >= 0):
            raise ConfigError(f"duration_s: must be finite and >= 0 s, got {duration_s!r}")
        steps = substeps(duration_s, self.dt_max_s)
        if steps:
            self._integrate(u.tolist(), steps)
        else:
            self._set_leg_motion()
        if np.abs(self.x[:, Y]).max() > self.travel_m:
            self.travel_events += 1
        self.t_s += duration_s
        return self.x.copy()

    def _integrate(self, u_cmd: list[float], steps_s: tuple[float, ...]) -> None:
        """RK4 substeps over floats, clamping each leg after each one (`CoupledRk4`), and the
        legs' ``y``, ``ydot`` of the new pose."""
        q, rows = self.q.tolist(), self.x.tolist()
        self.clamp_events += self._kernel.advance_rows(q, rows, u_cmd, steps_s)
        self.q[:] = q
        self.x[:] = rows

    @property
    def rpy(self) -> FloatArray:
        """Orientation (roll, pitch, yaw), rad, a copy."""
        return self.q[:3].copy()

    @property
    def omega(self) -> FloatArray:
        """Angular velocity in {A}, rad/s, a copy."""
        return self.q[3:].copy()

    def jacobian_omega(self) -> FloatArray:
        """``J_w`` at the current pose (no workspace check), shape (4, 3), a new array."""
        return np.array([leg[2:] for leg in self._legs()])

    def leg_forces(self) -> FloatArray:
        """Forces of the legs on the platform, ``A6 p1 - A7 p2 - k_f ydot``, N, shape (4,).

        Leg by leg over floats (the operations of the column expression, without numpy's
        per-call overhead).
        """
        c = self.c
        A6, A7, k_f = c.A6, c.A7, c.k_f
        return np.array([A6 * p1 - A7 * p2 - k_f * v for _, v, p1, p2, _, _ in self.x.tolist()])

    def internal_force(self, forces: Sequence[float] | None = None) -> float:
        """Internal (force-fighting) component of `leg_forces`, N (`hil.kinematics`).

        ``n . F`` with ``n`` the unit null vector of ``J_w^T``, ``sum(n) > 0``; computed at the
        current pose without the workspace check. ``forces`` are the legs' ``F`` (N) if
        already at hand, the values of `leg_forces` (default: computed here).
        """
        n = null_vector([leg[2:] for leg in self._legs()])
        F = self.leg_forces().tolist() if forces is None else forces
        return float(sum(ni * Fi for ni, Fi in zip(n, F, strict=True)))

    def measurements(self) -> dict[str, FloatArray]:
        """What the leg sensors see, as copies (the keys of `integrator.Plant.measurements`).

        Returns
        -------
        dict of ndarray, shape (4,)
            ``y`` (m), ``ydot`` (m/s), ``p1``, ``p2`` (Pa), ``xv`` (m).
        """
        x = self.x
        return {
            "y": x[:, Y].copy(),
            "ydot": x[:, YDOT].copy(),
            "p1": x[:, P1].copy(),
            "p2": x[:, P2].copy(),
            "xv": x[:, XV].copy(),
        }
