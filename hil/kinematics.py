"""Kinematics and statics of the 4-SPS/S manipulator of paper Section 2.

Shared by the controller (desired leg strokes from a desired orientation, torque distribution)
and the plant emulator (leg motion from the platform's motion). Plain functions on arrays; the
geometry is a frozen `Geometry` built from ``RigParams.geometry``. ``docs/model.md``
("## Kinematics and the coupled platform") has the derivations.

Frames and conventions
----------------------
- Base frame {A}: origin at A_5 (centre of the base rectangle, where the passive leg's flange
  sits), z up along the passive leg, x along A_1A_2, y along A_2A_3.
- Platform frame {B}: origin at B_5 (centre of the platform rectangle, the passive leg's
  spherical joint, fixed at ``(0, 0, h)`` in {A}); axes parallel to {A} at the neutral pose.
- Orientation ``rpy = (roll, pitch, yaw)`` in rad, ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (fixed
  axes x, then y, then z of {A}); the platform rotates about B_5, so ``B_i = B_5 + R b_i``.
- Legs, numbered counter-clockwise seen from above starting at the (-x, -y) corner::

      i   A_i (base, z = 0)       b_i (platform frame, z = 0)
      1   (-l3/2, -l4/2)          (-l1/2, -l2/2)
      2   (+l3/2, -l4/2)          (+l1/2, -l2/2)
      3   (+l3/2, +l4/2)          (+l1/2, +l2/2)
      4   (-l3/2, +l4/2)          (-l1/2, +l2/2)

  so A_1A_2 = l_3, A_2A_3 = l_4, B_1B_2 = l_1, B_2B_3 = l_2 as in Section 2, and leg i joins the
  corners of the same quadrant.
- Leg length ``L_i = |B_i - A_i| > 0``, unit vector ``u_i = (B_i - A_i) / L_i`` (from base to
  platform). Leg stroke ``y_i = L_i - L_i,neutral`` (``y = 0`` at ``rpy = 0``, mid-stroke of
  the cylinder), positive extending: the ``y`` of eqs. (1)-(6).
- Leg force ``F_i`` in N, positive pushing (extending): the leg pushes the platform at B_i along
  ``+u_i``. Torque ``tau`` in N m about B_5, in {A}.

Jacobians: `jacobian` gives ``dL = J d(rpy)``; `jacobian_omega` gives ``dL/dt = J_w omega``
with ``omega`` the platform's angular velocity in {A}; row i of ``J_w`` is ``(R b_i x u_i)^T``
and ``J = J_w E(rpy)`` (`rpy_rate_matrix`). Statics by virtual work: ``tau = J_w^T F``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final, NamedTuple

import numpy as np
import numpy.typing as npt

from hil.config import GeometryParams
from hil.errors import ConfigError, KinematicsError

FloatArray = npt.NDArray[np.float64]

ANGLE_NAMES: Final = ("roll", "pitch", "yaw")
N_LEGS: Final = 4

DEFAULT_RPY_LIMIT_RAD: Final = (math.radians(15.0), math.radians(15.0), math.radians(10.0))
"""Workspace ``|roll|, |pitch|, |yaw|`` limits, rad (assumption: the paper gives none)."""

DEFAULT_COND_MAX: Final = 1.0e3
"""Largest condition number of ``J_w`` accepted before a pose counts as singular."""

FK_TOL_RAD: Final = 1.0e-10
"""Gauss-Newton stops when its largest angle step is below this, rad."""

FK_MAX_ITERATIONS: Final = 20
"""Gauss-Newton gives up (`KinematicsError`) after this many steps."""

_SIGNS: Final = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def _readonly(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, kw_only=True)
class Geometry:
    """Geometry of Section 2 and the workspace, SI.

    Parameters
    ----------
    l1, l2 : float
        Platform rectangle sides B_1B_2 (along x) and B_2B_3 (along y), m.
    l3, l4 : float
        Base rectangle sides A_1A_2 (along x) and A_2A_3 (along y), m.
    h : float
        Length of the passive leg A_5B_5, perpendicular to the base, m.
    rpy_limit_rad : tuple of 3 float
        Workspace: ``|roll|, |pitch|, |yaw|`` at most these, rad, each in ``(0, pi/2)``.
    cond_max : float
        Poses where ``cond(J_w)`` exceeds this are singular (`KinematicsError`).

    Attributes
    ----------
    base_joints : ndarray, shape (4, 3)
        A_i in {A}, m.
    platform_joints : ndarray, shape (4, 3)
        b_i, i.e. B_i in {B}, m.
    centre : ndarray, shape (3,)
        B_5 in {A}, ``(0, 0, h)``, m.
    neutral_lengths : ndarray, shape (4,)
        ``L_i`` at ``rpy = 0``, m.
    """

    l1: float
    l2: float
    l3: float
    l4: float
    h: float
    rpy_limit_rad: tuple[float, float, float] = DEFAULT_RPY_LIMIT_RAD
    cond_max: float = DEFAULT_COND_MAX
    base_joints: FloatArray = field(init=False, repr=False, compare=False)
    platform_joints: FloatArray = field(init=False, repr=False, compare=False)
    centre: FloatArray = field(init=False, repr=False, compare=False)
    neutral_lengths: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("l1", "l2", "l3", "l4", "h"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"geometry.{name}: must be a finite length > 0 m, got {v!r}")
        if len(self.rpy_limit_rad) != 3:
            raise ConfigError(f"rpy_limit_rad: expected 3 angles, got {self.rpy_limit_rad!r}")
        for name, lim in zip(ANGLE_NAMES, self.rpy_limit_rad, strict=True):
            if not 0 < lim < math.pi / 2:
                raise ConfigError(f"rpy_limit_rad: {name} limit must be in (0, pi/2), got {lim!r}")
        if not (math.isfinite(self.cond_max) and self.cond_max > 1):
            raise ConfigError(f"cond_max: must be finite and > 1, got {self.cond_max!r}")
        z = np.zeros((N_LEGS, 1))
        a = np.hstack([_SIGNS * [0.5 * self.l3, 0.5 * self.l4], z])
        b = np.hstack([_SIGNS * [0.5 * self.l1, 0.5 * self.l2], z])
        centre = np.array([0.0, 0.0, self.h])
        set_ = object.__setattr__
        set_(self, "base_joints", _readonly(a))
        set_(self, "platform_joints", _readonly(b))
        set_(self, "centre", _readonly(centre))
        set_(self, "neutral_lengths", _readonly(np.linalg.norm(centre + b - a, axis=1)))

    @classmethod
    def from_params(
        cls,
        params: GeometryParams,
        *,
        rpy_limit_rad: tuple[float, float, float] = DEFAULT_RPY_LIMIT_RAD,
        cond_max: float = DEFAULT_COND_MAX,
    ) -> Geometry:
        """The geometry of ``rig.geometry`` with the given workspace."""
        return cls(
            l1=params.l1,
            l2=params.l2,
            l3=params.l3,
            l4=params.l4,
            h=params.h,
            rpy_limit_rad=rpy_limit_rad,
            cond_max=cond_max,
        )


class FkResult(NamedTuple):
    """Result of `forward_kinematics`."""

    rpy: FloatArray
    """Orientation (roll, pitch, yaw), rad, shape (3,)."""
    residual_m: float
    """RMS of ``L(rpy) - L_measured`` over the four legs, m: the sensors' inconsistency."""
    iterations: int
    """Gauss-Newton steps taken."""


# --- checks ----------------------------------------------------------------------------------


def _poses(rpy: npt.ArrayLike) -> FloatArray:
    a = np.asarray(rpy, dtype=float)
    if a.ndim == 0 or a.shape[-1] != 3:
        raise KinematicsError(f"rpy: expected shape (..., 3) (roll, pitch, yaw), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise KinematicsError("rpy: must be finite")
    return a


def _in_workspace(geom: Geometry, rpy: npt.ArrayLike) -> FloatArray:
    """``rpy`` as an array, checked against the workspace."""
    a = _poses(rpy)
    lim = np.asarray(geom.rpy_limit_rad)
    out = np.abs(a) > lim * (1.0 + 1e-12)
    if np.any(out):
        idx = np.argwhere(out)[0]
        k = int(idx[-1])
        raise KinematicsError(
            f"rpy: {ANGLE_NAMES[k]} = {math.degrees(a[tuple(idx)]):.3f} deg is outside the "
            f"workspace +/-{math.degrees(lim[k]):.3f} deg"
        )
    return a


def _single(geom: Geometry, rpy: npt.ArrayLike) -> FloatArray:
    a = _in_workspace(geom, rpy)
    if a.shape != (3,):
        raise KinematicsError(f"rpy: expected shape (3,) for one pose, got {a.shape}")
    return a


def _check_cond(geom: Geometry, cond: FloatArray, rpy: FloatArray) -> None:
    """Reject poses whose Jacobian condition number ``cond`` (shape (...)) exceeds ``cond_max``.

    ``rpy`` (shape (..., 3)) names the first such pose in the message.
    """
    bad = ~(cond <= geom.cond_max)
    if np.any(bad):
        idx = tuple(np.argwhere(bad)[0]) if bad.ndim else ()
        deg = ", ".join(f"{math.degrees(v):.3f}" for v in rpy[idx])
        raise KinematicsError(
            f"rpy = ({deg}) deg: singular pose, Jacobian condition number {cond[idx]:.3g} "
            f"exceeds {geom.cond_max:.3g} (rank-deficient: the legs do not control every "
            f"rotation)"
        )


def _cond_of_singular_values(s: FloatArray) -> FloatArray:
    """``s_max / s_min`` of descending singular values (..., k); ``inf`` where ``s_min == 0``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        out: FloatArray = np.where(s[..., -1] > 0, s[..., 0] / s[..., -1], np.inf)
    return out


# --- poses -----------------------------------------------------------------------------------


def rotation_matrix(rpy: npt.ArrayLike) -> FloatArray:
    """``R = Rz(yaw) Ry(pitch) Rx(roll)``: platform axes in {A}.

    Parameters
    ----------
    rpy : array_like, shape (..., 3)
        Roll, pitch, yaw, rad.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    return _rotation(_poses(rpy))


def _rotation(a: FloatArray) -> FloatArray:
    cr, cp, cy = np.cos(a[..., 0]), np.cos(a[..., 1]), np.cos(a[..., 2])
    sr, sp, sy = np.sin(a[..., 0]), np.sin(a[..., 1]), np.sin(a[..., 2])
    R = np.empty((*a.shape[:-1], 3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


def rpy_rate_matrix(rpy: npt.ArrayLike) -> FloatArray:
    """``E(rpy)`` with ``omega = E d(rpy)/dt`` (``omega`` in {A}).

    Columns: the roll axis ``Rz Ry e_x``, the pitch axis ``Rz e_y`` and the yaw axis ``e_z``.
    Singular at ``pitch = +/-pi/2``, outside every allowed workspace.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    return _rate_matrix(_poses(rpy))


def _rate_matrix(a: FloatArray) -> FloatArray:
    cp, cy = np.cos(a[..., 1]), np.cos(a[..., 2])
    sp, sy = np.sin(a[..., 1]), np.sin(a[..., 2])
    E = np.zeros((*a.shape[:-1], 3, 3))
    E[..., 0, 0] = cy * cp
    E[..., 1, 0] = sy * cp
    E[..., 2, 0] = -sp
    E[..., 0, 1] = -sy
    E[..., 1, 1] = cy
    E[..., 2, 2] = 1.0
    return E


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a x b`` over the last axis (``np.cross`` costs three times more on small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def leg_geometry(geom: Geometry, R: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Leg vectors for given rotation matrices, without workspace checks.

    Parameters
    ----------
    geom : Geometry
    R : ndarray, shape (..., 3, 3)
        Rotation matrices (`rotation_matrix`).

    Returns
    -------
    r : ndarray, shape (..., 4, 3)
        ``R b_i``: B_i relative to B_5 in {A}, m.
    u : ndarray, shape (..., 4, 3)
        Leg unit vectors, A_i to B_i.
    L : ndarray, shape (..., 4)
        Leg lengths, m.
    """
    r = geom.platform_joints @ np.swapaxes(R, -1, -2)  # R b_i for each row i
    v = r + (geom.centre - geom.base_joints)
    L = np.sqrt(np.einsum("...ij,...ij->...i", v, v))
    return r, v / L[..., None], L


def inverse_kinematics(geom: Geometry, rpy: npt.ArrayLike) -> FloatArray:
    """Leg lengths ``L_i = |B_5 + R b_i - A_i|`` of the orientation ``rpy``.

    Parameters
    ----------
    geom : Geometry
    rpy : array_like, shape (..., 3)
        Roll, pitch, yaw, rad, inside the workspace.

    Returns
    -------
    ndarray, shape (..., 4)
        Leg lengths, m (the strokes are ``L - geom.neutral_lengths``, `leg_strokes`).

    Raises
    ------
    KinematicsError
        Wrong shape, non-finite, or an angle beyond ``geom.rpy_limit_rad``.
    """
    a = _in_workspace(geom, rpy)
    return leg_geometry(geom, _rotation(a))[2]


def leg_strokes(geom: Geometry, rpy: npt.ArrayLike) -> FloatArray:
    """Leg strokes ``y_i = L_i - L_i,neutral``, m, shape (..., 4) (the cylinders' ``y``)."""
    return inverse_kinematics(geom, rpy) - geom.neutral_lengths


def leg_unit_vectors(geom: Geometry, rpy: npt.ArrayLike) -> FloatArray:
    """Unit vectors ``u_i`` from A_i to B_i in {A}, shape (..., 4, 3)."""
    a = _in_workspace(geom, rpy)
    return leg_geometry(geom, _rotation(a))[1]


def jacobian_omega(geom: Geometry, rpy: npt.ArrayLike) -> FloatArray:
    """``J_w`` with ``dL/dt = J_w omega``, ``omega`` the angular velocity in {A}.

    Row i is ``(R b_i x u_i)^T`` (``dB_i/dt = omega x R b_i``, projected on ``u_i``), in m/rad;
    its transpose maps leg forces to the torque about B_5, ``tau = J_w^T F``.

    Returns
    -------
    ndarray, shape (..., 4, 3)
    """
    a = _in_workspace(geom, rpy)
    r, u, _ = leg_geometry(geom, _rotation(a))
    return _cross(r, u)


def jacobian(geom: Geometry, rpy: npt.ArrayLike) -> FloatArray:
    """``J = dL/d(rpy) = J_w E(rpy)``, m/rad, shape (..., 4, 3): ``dL = J d(rpy)``."""
    a = _in_workspace(geom, rpy)
    out: FloatArray = jacobian_omega(geom, a) @ _rate_matrix(a)
    return out


def condition_number(geom: Geometry, rpy: npt.ArrayLike) -> float:
    """Condition number of ``J_w`` at one pose (``inf`` if rank-deficient)."""
    return float(condition_numbers(jacobian_omega(geom, _single(geom, rpy))))


def forward_kinematics(
    geom: Geometry,
    L_measured: npt.ArrayLike,
    rpy0: npt.ArrayLike | None = None,
    *,
    tol_rad: float = FK_TOL_RAD,
    max_iterations: int = FK_MAX_ITERATIONS,
    residual_max_m: float | None = None,
) -> FkResult:
    """Orientation from four measured leg lengths by Gauss-Newton least squares.

    Minimises ``|L(rpy) - L_measured|^2`` over the three angles; the fourth (redundant) leg
    makes it overdetermined, and the RMS residual at the optimum is a sensor-consistency figure:
    it sees the part of the length errors along the internal direction `internal_direction`
    (a single leg off by ``e`` gives about ``|n_i e| / 2``, i.e. ``|e| / 4`` near neutral), the
    rest is indistinguishable from a pose change. Each step solves ``J d = -(L - L_measured)``
    in the least-squares sense (normal equations of `jacobian` in scalars, `_least_squares_step`;
    the rank checked by ``cond(J)``); it stops when ``max |d| < tol_rad``
    (quadratic convergence for consistent lengths: at most 6 steps from ``rpy = 0`` over the
    workspace).

    Parameters
    ----------
    geom : Geometry
    L_measured : array_like, shape (4,)
        Measured leg lengths, m (strokes plus ``geom.neutral_lengths``).
    rpy0 : array_like, shape (3,), optional
        Initial guess, rad (default 0; the previous solution in a loop).
    tol_rad : float
        Convergence tolerance on the step, rad.
    max_iterations : int
        Most Gauss-Newton steps.
    residual_max_m : float, optional
        If given, an RMS residual above it raises (inconsistent or unreachable lengths).

    Returns
    -------
    FkResult
        ``(rpy, residual_m, iterations)``.

    Raises
    ------
    KinematicsError
        Bad lengths, a singular pose on the way, no convergence, a solution outside the
        workspace, or a residual above ``residual_max_m``.
    """
    Lm = np.asarray(L_measured, dtype=float)
    if Lm.shape != (N_LEGS,):
        raise KinematicsError(f"L_measured: expected shape ({N_LEGS},), got {Lm.shape}")
    Lm_ = Lm.tolist()
    if not all(math.isfinite(v) and v > 0 for v in Lm_):
        raise KinematicsError(f"L_measured: leg lengths must be finite and > 0 m, got {Lm}")
    if not (math.isfinite(tol_rad) and tol_rad > 0) or max_iterations < 1:
        raise KinematicsError(
            f"tol_rad must be > 0 and max_iterations >= 1, got {tol_rad!r}, {max_iterations!r}"
        )
    rpy = [0.0, 0.0, 0.0] if rpy0 is None else _pose_list(geom, rpy0)
    legs = _legs(geom)
    iterations = 0
    step = math.inf
    while step >= tol_rad:
        if iterations == max_iterations:
            raise KinematicsError(
                f"forward kinematics did not converge in {max_iterations} iterations "
                f"(last step {step:.3g} rad > {tol_rad:.3g})"
            )
        iterations += 1
        L, J = _lengths_and_jacobian(legs, rpy)
        d, cond = _least_squares_step(J, [Li - Lmi for Li, Lmi in zip(L, Lm_, strict=True)])
        if not cond <= geom.cond_max:
            _check_cond(geom, np.asarray(cond), np.asarray(rpy))
        rpy = [a - da for a, da in zip(rpy, d, strict=True)]
        step = max(abs(d[0]), abs(d[1]), abs(d[2]))
        if not all(abs(a) < 0.5 * math.pi - 1e-3 for a in rpy):
            raise KinematicsError(
                f"forward kinematics diverged (|angle| reached 90 deg) for L = {Lm} m"
            )
    out = np.array(rpy)
    if not _inside(geom, rpy):
        try:
            _in_workspace(geom, out)
        except KinematicsError as err:
            raise KinematicsError(f"unreachable leg lengths {Lm} m: {err}") from err
    L = _lengths_and_jacobian(legs, rpy)[0]
    residual = math.sqrt(sum((Li - Lmi) ** 2 for Li, Lmi in zip(L, Lm_, strict=True)) / N_LEGS)
    if residual_max_m is not None and not residual <= residual_max_m:
        raise KinematicsError(
            f"L_measured: inconsistent leg lengths, RMS residual {residual:.3g} m exceeds "
            f"{residual_max_m:.3g} m"
        )
    return FkResult(out, residual, iterations)


# The forward kinematics works on one pose, so its Gauss-Newton steps are scalar Python: a
# dozen numpy calls on (4, 3) arrays cost more than the arithmetic (~4x, measured in
# docs/performance.md). `leg_geometry` and `jacobian` are the array forms they are tested
# against.


def _inside(geom: Geometry, rpy: list[float]) -> bool:
    """`_in_workspace` for one pose as a list, in scalars (True: it would pass)."""
    return all(
        math.isfinite(a) and abs(a) <= lim * (1.0 + 1e-12)
        for a, lim in zip(rpy, geom.rpy_limit_rad, strict=True)
    )


def _pose_list(geom: Geometry, rpy: npt.ArrayLike) -> list[float]:
    """One checked pose as a list (`_single`, its messages, when the scalar check fails)."""
    if isinstance(rpy, np.ndarray) and rpy.shape == (3,):
        out: list[float] = rpy.astype(float).tolist()
        if _inside(geom, out):
            return out
    pose: list[float] = _single(geom, rpy).tolist()
    return pose


Leg = tuple[float, float, float, float, float]


def _legs(geom: Geometry) -> list[Leg]:
    """Per leg ``(b_x, b_y, c_x, c_y, c_z)``: the platform joint ``b_i`` in {B} (z = 0) and
    ``c = B_5 - A_i`` in {A}."""
    b, a = geom.platform_joints.tolist(), geom.base_joints.tolist()
    return [(bi[0], bi[1], -ai[0], -ai[1], geom.h - ai[2]) for bi, ai in zip(b, a, strict=True)]


def _lengths_and_jacobian(
    legs: list[Leg], rpy: list[float]
) -> tuple[list[float], list[tuple[float, float, float]]]:
    """Leg lengths ``L_i`` and the rows of ``J = J_w E`` at ``rpy`` (one pose, scalar).

    ``r = R b_i``, ``v = r + B_5 - A_i``, ``u = v / L``, the row of ``J_w`` is ``r x u``, and
    ``E``'s columns are the roll, pitch and yaw axes (`rpy_rate_matrix`).
    """
    cr, sr = math.cos(rpy[0]), math.sin(rpy[0])
    cp, sp = math.cos(rpy[1]), math.sin(rpy[1])
    cy, sy = math.cos(rpy[2]), math.sin(rpy[2])
    R00, R01 = cy * cp, cy * sp * sr - sy * cr
    R10, R11 = sy * cp, sy * sp * sr + cy * cr
    R20, R21 = -sp, cp * sr
    e0x, e0y, e0z = cy * cp, sy * cp, -sp  # roll axis; pitch axis (-sy, cy, 0); yaw axis e_z
    lengths: list[float] = []
    rows: list[tuple[float, float, float]] = []
    for bx, by, cx, cy_, cz in legs:
        rx, ry, rz = R00 * bx + R01 * by, R10 * bx + R11 * by, R20 * bx + R21 * by
        vx, vy, vz = rx + cx, ry + cy_, rz + cz
        L = math.sqrt(vx * vx + vy * vy + vz * vz)
        ux, uy, uz = vx / L, vy / L, vz / L
        jx, jy, jz = ry * uz - rz * uy, rz * ux - rx * uz, rx * uy - ry * ux
        lengths.append(L)
        rows.append((jx * e0x + jy * e0y + jz * e0z, -jx * sy + jy * cy, jz))
    return lengths, rows


def _least_squares_step(
    J: list[tuple[float, float, float]], r: list[float]
) -> tuple[tuple[float, float, float], float]:
    """``d`` minimising ``|J d - r|`` (normal equations, the 3 x 3 inverse in closed form) and
    ``cond(J)`` (from the Gram matrix's extreme eigenvalues; ``inf`` when singular)."""
    a00 = a01 = a02 = a11 = a12 = a22 = g0 = g1 = g2 = 0.0
    for (j0, j1, j2), ri in zip(J, r, strict=True):
        a00 += j0 * j0
        a01 += j0 * j1
        a02 += j0 * j2
        a11 += j1 * j1
        a12 += j1 * j2
        a22 += j2 * j2
        g0 += j0 * ri
        g1 += j1 * ri
        g2 += j2 * ri
    lo, hi = _sym3_eigenvalue_range(a00, a01, a02, a11, a12, a22)
    cond = math.sqrt(hi / lo) if lo > 0 else math.inf
    c00, c01, c02 = a11 * a22 - a12 * a12, a02 * a12 - a01 * a22, a01 * a12 - a02 * a11
    c11, c12, c22 = a00 * a22 - a02 * a02, a01 * a02 - a00 * a12, a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    if not (cond < math.inf and det != 0.0):
        return (0.0, 0.0, 0.0), math.inf
    return (
        (c00 * g0 + c01 * g1 + c02 * g2) / det,
        (c01 * g0 + c11 * g1 + c12 * g2) / det,
        (c02 * g0 + c12 * g1 + c22 * g2) / det,
    ), cond


def _sym3_eigenvalue_range(
    a00: float, a01: float, a02: float, a11: float, a12: float, a22: float
) -> tuple[float, float]:
    """Smallest and largest eigenvalue of a symmetric 3 x 3 matrix (closed form, Smith 1961)."""
    q = (a00 + a11 + a22) / 3.0
    off = a01 * a01 + a02 * a02 + a12 * a12
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0)
    if p == 0.0:
        return q, q
    det_b = (
        b00 * (b11 * b22 - a12 * a12)
        - a01 * (a01 * b22 - a12 * a02)
        + a02 * (a01 * a12 - b11 * a02)
    )
    half = max(-1.0, min(1.0, det_b / (2.0 * p * p * p)))
    phi = math.acos(half) / 3.0
    return q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0), q + 2.0 * p * math.cos(phi)


# --- statics ---------------------------------------------------------------------------------


def _sym3_inverse(G: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Inverses and determinants of symmetric 3 x 3 matrices (..., 3, 3), by the adjugate
    (closed form: a stack costs a few array operations, not a LAPACK call per matrix)."""
    a, b, c = G[..., 0, 0], G[..., 0, 1], G[..., 0, 2]
    d, e, f = G[..., 1, 1], G[..., 1, 2], G[..., 2, 2]
    C = np.empty(G.shape)
    C[..., 0, 0] = d * f - e * e
    C[..., 0, 1] = C[..., 1, 0] = c * e - b * f
    C[..., 0, 2] = C[..., 2, 0] = b * e - c * d
    C[..., 1, 1] = a * f - c * c
    C[..., 1, 2] = C[..., 2, 1] = b * c - a * e
    C[..., 2, 2] = a * d - b * b
    det = a * C[..., 0, 0] + b * C[..., 0, 1] + c * C[..., 0, 2]
    out: FloatArray = C / det[..., None, None]
    return out, det


BOUND_TRUSTED: Final = 1.0e6
"""`leg_statics`' bound of ``cond`` decides alone only below this; above it, the SVD does."""

_MINOR_ROWS: Final = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
_COFACTOR_SIGNS: Final = np.array([1.0, -1.0, 1.0, -1.0])


def leg_statics(J_w: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Pseudo-inverse, internal direction and a bound of the condition number of ``J_w``.

    For ``J_w`` of shape (..., 4, 3): ``J_w^+ = (J_w^T J_w)^-1 J_w^T`` (the inverse of the
    3 x 3 Gram matrix ``G`` in closed form), the unit null vector ``n`` of ``J_w^T`` from the
    cofactors of ``J_w``'s rows (``n_i = (-1)^i det(J_w without row i)``, oriented with
    ``sum(n) >= 0``), and ``sqrt(tr(G)^3 / det(G))``, an upper bound of ``cond(J_w) =
    sqrt(lambda_max / lambda_min)`` (``lambda_min >= det / tr^2``; ``inf`` when singular;
    2.6 times ``cond`` over the rig's default workspace, measured), so that a stack is checked
    without a LAPACK call per matrix (`condition_numbers` then gives the exact figure where the
    bound is too high). The bound holds only while ``det`` is more than rounding noise: up to
    `BOUND_TRUSTED`; above it, only the SVD decides (a rank-2 matrix's rounded ``det`` can make
    the bound ~4e8).
    Accurate to ``~cond^2`` rounding units, i.e. 1e-10 at the largest ``cond_max`` that makes
    sense (1e3); poses are checked against ``cond_max`` before the result is used.

    Returns
    -------
    J_pinv : ndarray, shape (..., 3, 4)
    n : ndarray, shape (..., 4)
    cond_bound : ndarray, shape (...)
    """
    # each matrix scaled by a power of two near 1 / max|J_w| (exact: the same bits after), so
    # that the Gram matrix's determinant (~|J_w|^6) neither underflows nor overflows
    e = np.frexp(np.abs(J_w).max(axis=(-2, -1)))[1]
    k = np.ldexp(1.0, np.clip(-e, -1000, 1000))[..., None, None]  # no inf for a subnormal J_w
    Js = J_w * k
    J_T = np.swapaxes(Js, -1, -2)
    G = J_T @ Js
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        G_inv, det = _sym3_inverse(G)
        tr = G[..., 0, 0] + G[..., 1, 1] + G[..., 2, 2]
        bound = np.where(det > 0, np.sqrt(tr * tr * tr / det), np.inf)
        J_pinv: FloatArray = (G_inv @ J_T) * k
    # cofactor i: det of the rows other than i, (j, k, l) = _MINOR_ROWS[i]: r_j . (r_k x r_l)
    rows = [Js[..., _MINOR_ROWS[:, m], :] for m in range(3)]  # each (..., 4, 3)
    n = (rows[0] * _cross(rows[1], rows[2])).sum(axis=-1) * _COFACTOR_SIGNS
    norm = np.sqrt(np.einsum("...i,...i->...", n, n))
    sign = np.where(n.sum(axis=-1) >= 0, 1.0, -1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        n = n * (sign / norm)[..., None]
    return J_pinv, n, bound


def condition_numbers(J: FloatArray) -> FloatArray:
    """``cond`` of each matrix of a stack (..., m, k) by SVD (``inf`` where rank-deficient)."""
    return _cond_of_singular_values(np.asarray(np.linalg.svd(J, compute_uv=False), dtype=float))


def null_vector(rows: Sequence[Sequence[float]]) -> tuple[float, float, float, float]:
    """`leg_statics`' ``n`` for one pose, in scalars: the unit null vector of ``J_w^T`` from
    the four rows of ``J_w`` (``n_i = (-1)^i det(J_w without row i)``), ``sum(n) >= 0``."""

    def det(r: Sequence[float], s: Sequence[float], t: Sequence[float]) -> float:
        return (
            r[0] * (s[1] * t[2] - s[2] * t[1])
            - r[1] * (s[0] * t[2] - s[2] * t[0])
            + r[2] * (s[0] * t[1] - s[1] * t[0])
        )

    A, B, C, D = rows
    n = (det(B, C, D), -det(A, C, D), det(A, B, D), -det(A, B, C))
    norm = math.sqrt(sum(v * v for v in n))
    if not norm > 0:
        raise KinematicsError("null_vector: J_w is rank-deficient (all its 3 x 3 minors are 0)")
    k = (1.0 if sum(n) >= 0 else -1.0) / norm
    return n[0] * k, n[1] * k, n[2] * k, n[3] * k


def _statics(geom: Geometry, a: FloatArray) -> tuple[FloatArray, FloatArray]:
    """`leg_statics` of ``J_w`` at checked poses ``a`` (..., 3): ``J_w^+`` and ``n``."""
    J_w = _cross(*leg_geometry(geom, _rotation(a))[:2])
    J_pinv, n, bound = leg_statics(J_w)
    if not np.all(bound <= min(geom.cond_max, BOUND_TRUSTED)):
        _check_cond(geom, condition_numbers(J_w), a)
    return J_pinv, n


def internal_direction(geom: Geometry, rpy: npt.ArrayLike) -> FloatArray:
    """Unit vector ``n`` spanning the null space of ``J_w^T``, oriented with ``sum(n) > 0``.

    Leg forces ``F = f n`` make no torque about B_5: the legs fight each other and the passive
    leg takes their resultant. ``n = (1, 1, 1, 1) / 2`` at ``rpy = 0`` (all legs push for
    ``f > 0``); its components stay in [0.41, 0.57] for ``|roll|, |pitch| <= 10 deg`` at zero
    yaw, but a yaw skews it (one component reaches -0.16 at the corners of the default
    workspace).

    Returns
    -------
    ndarray, shape (4,)
    """
    return _statics(geom, _single(geom, rpy))[1]


def distribute_torque(
    geom: Geometry, rpy: npt.ArrayLike, torque: npt.ArrayLike, preload: float = 0.0
) -> FloatArray:
    """Leg forces producing ``torque`` about B_5: ``J_w^T F = torque``, minimum norm + preload.

    ``F = pinv(J_w^T) torque + preload n``: the first term is the minimum-norm solution (it lies
    in the range of ``J_w``), the second the internal force along `internal_direction` ``n``,
    which adds no torque. ``internal_force(geom, rpy, F) == preload``.

    Parameters
    ----------
    geom : Geometry
    rpy : array_like, shape (..., 3)
        Orientations, rad.
    torque : array_like, shape like ``rpy``
        Torque on the platform about B_5 in {A} at each pose, N m.
    preload : float
        Internal force along ``n``, N (``preload / 2`` per leg near neutral).

    Returns
    -------
    ndarray, shape (..., 4)
        Leg forces, N, positive pushing.

    Raises
    ------
    KinematicsError
        Bad shapes, a pose outside the workspace or singular.
    """
    a = _in_workspace(geom, rpy)
    tau = np.asarray(torque, dtype=float)
    if tau.shape != a.shape or not np.all(np.isfinite(tau)):
        raise KinematicsError(
            f"torque: expected finite values in N m of shape {a.shape} (one 3-vector per pose), "
            f"got shape {tau.shape}"
        )
    if not math.isfinite(preload):
        raise KinematicsError(f"preload: must be finite, got {preload!r}")
    J_pinv, n = _statics(geom, a)
    out: FloatArray = (tau[..., None, :] @ J_pinv)[..., 0, :] + preload * n
    return out


def internal_force(geom: Geometry, rpy: npt.ArrayLike, F: npt.ArrayLike) -> float:
    """The component ``n . F`` of leg forces ``F`` (N) along `internal_direction`, N.

    The force-fighting between the legs: zero for the minimum-norm distribution of any torque.
    """
    f = np.asarray(F, dtype=float)
    if f.shape != (N_LEGS,) or not np.all(np.isfinite(f)):
        raise KinematicsError(f"F: expected {N_LEGS} finite leg forces in N, got shape {f.shape}")
    return float(internal_direction(geom, rpy) @ f)
