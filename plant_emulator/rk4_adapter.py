"""The `rk4_kernel` classes built from the rig's coefficients, geometry and platform.

The kernel module imports the standard library only (mypyc compiles it, `hil.native`), so it
takes plain numbers; this reads them off `hydraulics.CylinderCoefficients` for
`integrator.Plant` and `platform.CoupledPlant` (`scalar_rk4`), and off the geometry and the
platform for `platform.CoupledPlant` (`coupled_rk4`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hil.kinematics import Geometry
from plant_emulator.hydraulics import CylinderCoefficients
from plant_emulator.rk4_kernel import CoupledRk4, LegConstants, ScalarRk4

if TYPE_CHECKING:  # platform imports this module
    from plant_emulator.platform import PlatformParams


def scalar_rk4(c: CylinderCoefficients, p_lo: float, p_hi: float) -> ScalarRk4:
    """The RK4 kernel of the legs with coefficients ``c``.

    Parameters
    ----------
    c : CylinderCoefficients
    p_lo, p_hi : float
        Clamp range of the chamber pressures, Pa (`integrator.pressure_bounds`).

    Returns
    -------
    ScalarRk4
    """
    return ScalarRk4(
        A6=c.A6,
        A7=c.A7,
        k_f=c.k_f,
        M_a=c.M_a,
        Ci=c.Ci,
        Ce=c.Ce,
        p_0=c.p_0,
        p_s=c.p_s,
        k5=c.k5,
        k6=c.k6,
        dp_reg=c.dp_reg,
        E=c.E,
        V01=c.V01,
        V02=c.V02,
        stroke=c.stroke,
        V_d1=c.V_d1,
        V_d2=c.V_d2,
        hose1=c.hose1,
        hose2=c.hose2,
        spool_limit=c.spool_limit,
        omega_v=c.omega_v,
        zeta_v=c.zeta_v,
        ideal_spool=c.spool_model == "ideal",
        stroke_volumes=c.volume_model == "stroke",
        p_lo=p_lo,
        p_hi=p_hi,
    )


def coupled_rk4(geom: Geometry, platform: PlatformParams, hydraulics: ScalarRk4) -> CoupledRk4:
    """The RK4 kernel of the coupled plant (`platform.CoupledPlant`).

    Parameters
    ----------
    geom : Geometry
        The four legs' platform joints, base joints and neutral lengths, and B_5.
    platform : PlatformParams
        Inertia about B_5 and the gravity torque's ``m g d``.
    hydraulics : ScalarRk4
        The legs' hydraulics (`scalar_rk4`).

    Returns
    -------
    CoupledRk4
    """
    b, d = geom.platform_joints.tolist(), (geom.centre - geom.base_joints).tolist()
    L0 = np.asarray(geom.neutral_lengths, dtype=float).tolist()
    legs: list[LegConstants] = [
        (bi[0], bi[1], bi[2], di[0], di[1], di[2], Li) for bi, di, Li in zip(b, d, L0, strict=True)
    ]
    Ix, Iy, Iz = (float(v) for v in platform.inertia_b5)
    return CoupledRk4(
        legs=(legs[0], legs[1], legs[2], legs[3]),
        inertia=(Ix, Iy, Iz),
        w_g=platform.mass_kg * platform.gravity_mps2 * platform.com_height_m,
        hydraulics=hydraulics,
    )
