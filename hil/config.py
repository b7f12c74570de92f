"""Rig parameters of the 4-SPS/S manipulator's hydraulic legs (paper Section 5).

Every value is a typed, immutable dataclass field in SI units carrying the paper's symbol and
its source; values the paper does not give are marked ``assumption`` (see
``shared/paper/NOTES.md`` and ``docs/model.md``). The shipped values live in
``hil/data/rig_paper.toml``; ``load_rig(path)`` overlays a user's file on them.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from hil.errors import ConfigError
from hil.units import (
    FRACTION,
    NONNEGATIVE,
    Plausible,
    load_dataclass,
    merge,
    plausible_range,
    quantity,
)

VolumeModel = Literal["constant", "stroke"]
SpoolModel = Literal["ideal", "second_order"]


@dataclass(frozen=True, kw_only=True)
class FluidParams:
    """Oil and supply, eqs. (1)-(4)."""

    # hydraulic fluids are 800..1200 kg/m^3 (mineral oil, water glycol, phosphate ester)
    rho: float = quantity("kg/m^3", "rho", "paper Sec. 5", plausible=("100 kg/m^3", "10000 kg/m^3"))
    # effective oil bulk modulus: ~0.1 GPa with much entrained air to ~2 GPa (water 2.2 GPa)
    bulk_modulus: float = quantity("Pa", "E_5", "paper Sec. 5", plausible=("10 MPa", "10 GPa"))
    # industrial hydraulics run 50..350 bar, a few presses up to 700 bar
    supply_pressure: float = quantity(
        "Pa",
        "p_s",
        "assumption: 210 bar servo supply (NOTES.md)",
        plausible=("10 bar", "1000 bar"),
    )
    # return lines hold 0..10 bar of back pressure
    tank_pressure: float = quantity(
        "Pa",
        "p_0",
        "paper Sec. 3 (p_0 = 0)",
        check=NONNEGATIVE,
        default=0.0,
        plausible=("0 bar", "100 bar"),
    )


@dataclass(frozen=True, kw_only=True)
class ValveParams:
    """Servo valve, eqs. (1)-(2), with the spool limits and dynamics the paper omits."""

    # sharp-edged spool orifices have 0.6..0.7
    discharge_coefficient: float = quantity(
        "", "C_d", "paper Sec. 5", check=FRACTION, plausible=("0.1", "1")
    )
    # area gradients: full-periphery ports of 2..50 mm spools are pi d = 6..160 mm
    w1: float = quantity("m", "w_1 = w_2", "paper Sec. 5", plausible=("0.1 mm", "1 m"))
    w3: float = quantity("m", "w_3 = w_4", "paper Sec. 5", plausible=("0.1 mm", "1 m"))
    # spool strokes of servo and proportional valves are 0.2..10 mm
    spool_limit: float = quantity(
        "m",
        "x_v,max",
        "assumption: +/-4 mm spool stroke (NOTES.md)",
        plausible=("0.05 mm", "50 mm"),
    )
    spool_model: SpoolModel = "second_order"
    # valve bandwidths: 10 Hz (large proportional valves) .. 500 Hz (high-response servo valves)
    spool_bandwidth: float = quantity(
        "Hz", "f_v", "assumption: 100 Hz servo valve (NOTES.md)", plausible=("1 Hz", "5 kHz")
    )
    # spool damping ratios are 0.3..1.5
    spool_damping: float = quantity(
        "", "zeta_v", "assumption: damping 0.8 (NOTES.md)", plausible=("0.05", "10")
    )


@dataclass(frozen=True, kw_only=True)
class CylinderParams:
    """Asymmetric cylinder and its load, eqs. (3)-(5)."""

    # piston and annulus areas: ISO 3320 bores of 25..320 mm are 4.9 cm^2 .. 0.08 m^2
    A6: float = quantity("m^2", "A_6", "paper Sec. 5", plausible=("0.1 cm^2", "1 m^2"))
    A7: float = quantity("m^2", "A_7", "paper Sec. 5", plausible=("0.1 cm^2", "1 m^2"))
    # chamber and line volumes: 0.01..100 l (the paper's 11 l and 59 l)
    V01: float = quantity("m^3", "V_01", "paper Sec. 5", plausible=("0.1 cm^3", "1 m^3"))
    V02: float = quantity(
        "m^3",
        "V_02",
        "paper Sec. 5 as printed (5.893e-3 likely intended, NOTES.md)",
        plausible=("0.1 cm^3", "1 m^3"),
    )
    # leakage coefficients are 1e-14..1e-11 m^3/(s Pa); 1e-10 leaks 60 l/min at 100 bar
    Ci: float = quantity(
        "m^3/(s*Pa)",
        "C_i",
        "paper Sec. 5",
        check=NONNEGATIVE,
        plausible=("0 m^3/(s*Pa)", "1e-10 m^3/(s*Pa)"),
    )
    Ce: float = quantity(
        "m^3/(s*Pa)",
        "C_e",
        "paper Sec. 5",
        check=NONNEGATIVE,
        plausible=("0 m^3/(s*Pa)", "1e-10 m^3/(s*Pa)"),
    )
    # viscous friction of cylinders is 1e2..1e5 N s/m
    k_f: float = quantity(
        "N*s/m", "k_f", "paper Sec. 5", check=NONNEGATIVE, plausible=("0 N*s/m", "1e6 N*s/m")
    )
    # a leg's share of a platform that moves tonnes (NOTES.md tests 200..3000 kg)
    M_a: float = quantity(
        "kg", "M_a", "assumption: 1000 kg moving mass (NOTES.md)", plausible=("10 kg", "100 t")
    )
    volume_model: VolumeModel = "constant"
    # cylinder strokes are 0.05..6 m
    stroke: float = quantity(
        "m", "L", "assumption: stroke for volume_model = 'stroke'", plausible=("1 cm", "20 m")
    )
    # dead volumes: fittings and end-cap volumes, 0.01..10 l
    dead_volume_1: float = quantity(
        "m^3",
        "V_d1",
        "assumption: dead volume of chamber 1 at full retraction",
        plausible=("0.1 cm^3", "1 m^3"),
    )
    dead_volume_2: float = quantity(
        "m^3",
        "V_d2",
        "assumption: dead volume of chamber 2 at full extension",
        plausible=("0.1 cm^3", "1 m^3"),
    )

    def validate(self) -> None:
        """Reject geometries the model cannot run (area ratio m_0 of Sec. 3 must be in (0, 1])."""
        if not 0 < self.A7 / self.A6 <= 1:
            raise ConfigError(
                f"A7: area ratio m_0 = A7/A6 must be in (0, 1], got {self.A7 / self.A6:g}"
            )


@dataclass(frozen=True, kw_only=True)
class HoseParams:
    """Flexible hoses of eqs. (3)-(4); Section 4 neglects them (lengths 0)."""

    # hose lengths are 0..10 m between valve and cylinder; 0 neglects them
    l9: float = quantity(
        "m",
        "l_9",
        "assumption: hoses neglected (paper Sec. 4)",
        check=NONNEGATIVE,
        plausible=("0 m", "100 m"),
    )
    l10: float = quantity(
        "m",
        "l_10",
        "assumption: hoses neglected (paper Sec. 4)",
        check=NONNEGATIVE,
        plausible=("0 m", "100 m"),
    )
    # hydraulic hose bores are DN4..DN51 (4..51 mm)
    D1: float = quantity("m", "D_1", "assumption: 12.7 mm hose bore", plausible=("1 mm", "0.5 m"))
    # hose walls are 2..15 mm
    h3: float = quantity("m", "h_3", "assumption: 4 mm hose wall", plausible=("0.1 mm", "100 mm"))
    # effective wall moduli: braided rubber hose ~0.1..5 GPa, steel pipe 210 GPa
    E6: float = quantity(
        "Pa", "E_6", "assumption: hose wall modulus", plausible=("10 MPa", "500 GPa")
    )


@dataclass(frozen=True, kw_only=True)
class GeometryParams:
    """Manipulator geometry of Section 2."""

    # platform and base rectangles, height: manipulators of 0.5..10 m (the paper's 1.8..4.7 m)
    l1: float = quantity("m", "l_1", "paper Sec. 5", plausible=("10 cm", "50 m"))
    l2: float = quantity("m", "l_2", "paper Sec. 5", plausible=("10 cm", "50 m"))
    l3: float = quantity("m", "l_3", "paper Sec. 5", plausible=("10 cm", "50 m"))
    l4: float = quantity("m", "l_4", "paper Sec. 5", plausible=("10 cm", "50 m"))
    h: float = quantity("m", "h", "paper Sec. 5", plausible=("10 cm", "50 m"))


@dataclass(frozen=True, kw_only=True)
class RigParams:
    """All rig parameters; each of the ``n_legs`` legs has the same hydraulics (paper Sec. 5)."""

    fluid: FluidParams
    valve: ValveParams
    cylinder: CylinderParams
    hoses: HoseParams
    geometry: GeometryParams
    n_legs: int = 4

    def validate(self) -> None:
        """Cross-field checks."""
        if self.n_legs < 1:
            raise ConfigError(f"n_legs: must be >= 1, got {self.n_legs}")
        if self.fluid.tank_pressure >= self.fluid.supply_pressure:
            raise ConfigError("fluid.tank_pressure: must be below fluid.supply_pressure")

    @property
    def m0(self) -> float:
        """Area ratio m_0 = A_7 / A_6 (Sec. 3)."""
        return self.cylinder.A7 / self.cylinder.A6

    @property
    def n0(self) -> float:
        """Window ratio n_0 = w_3 / w_1 (Sec. 3)."""
        return self.valve.w3 / self.valve.w1

    @property
    def hose_compliance(self) -> tuple[float, float]:
        """Hose terms of xi_1, xi_2 in eqs. (3)-(4): l pi D1^2/4 (1/E_5 + D_1/(h_3 E_6)), m^3/Pa."""
        h = self.hoses
        c = math.pi * h.D1**2 / 4 * (1 / self.fluid.bulk_modulus + h.D1 / (h.h3 * h.E6))
        return h.l9 * c, h.l10 * c


DEFAULT_RIG = "rig_paper.toml"


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError as err:
        raise ConfigError(f"{path}: no such file") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML ({err})") from err
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not UTF-8 text (TOML files are UTF-8)") from err
    except ValueError as err:  # tomllib's own: an integer of over 4300 digits
        raise ConfigError(f"{path}: not valid TOML ({str(err)[:120]})") from err
    except OSError as err:
        raise ConfigError(f"{path}: cannot read ({err.strerror})") from err


def default_rig_bytes() -> bytes:
    """The shipped rig file, as bytes (attached to every log)."""
    return resources.files("hil").joinpath("data", DEFAULT_RIG).read_bytes()


def default_rig_data() -> dict[str, Any]:
    """The shipped rig file as a TOML mapping."""
    return tomllib.loads(default_rig_bytes().decode())


def load_rig(path: str | Path | None = None) -> RigParams:
    """Load the shipped rig parameters, overlaid with the TOML file ``path`` if given.

    Raises
    ------
    ConfigError
        Unknown key, wrong unit, impossible value; the message names the key.
    """
    data = default_rig_data()
    where = "rig"
    if path is not None:
        p = Path(path)
        data = merge(data, _read_toml(p))
        where = p.name
    return load_dataclass(RigParams, data, where)


def describe(rig: RigParams) -> list[tuple[str, str, float, str, str, Plausible | None]]:
    """Rows ``(key, symbol, value, unit, source, plausible)`` of every quantity, for docs and
    ``hil rig``; ``plausible`` is the declared range ``(low, high)`` (quantities with units)."""
    rows: list[tuple[str, str, float, str, str, Plausible | None]] = []
    for section in dataclasses.fields(rig):
        obj = getattr(rig, section.name)
        if not dataclasses.is_dataclass(obj):
            continue
        for f in dataclasses.fields(obj):
            if "unit" in f.metadata:
                rows.append(
                    (
                        f"{section.name}.{f.name}",
                        f.metadata["symbol"],
                        getattr(obj, f.name),
                        f.metadata["unit"],
                        f.metadata["source"],
                        plausible_range(f),
                    )
                )
    return rows
