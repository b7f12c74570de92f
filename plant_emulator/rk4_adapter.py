"""`rk4_kernel.ScalarRk4` built from the rig's `hydraulics.CylinderCoefficients`.

The kernel module imports the standard library only (mypyc compiles it, `hil.native`), so it
takes plain numbers; this reads them off the coefficients for `integrator.Plant` and
`platform.CoupledPlant`.
"""

from __future__ import annotations

from plant_emulator.hydraulics import CylinderCoefficients
from plant_emulator.rk4_kernel import ScalarRk4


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
