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
from hil.units import FRACTION, NONNEGATIVE, load_dataclass, merge, quantity

VolumeModel = Literal["constant", "stroke"]
SpoolModel = Literal["ideal", "second_order"]


@dataclass(frozen=True, kw_only=True)
class FluidParams:
    """Oil and supply, eqs. (1)-(4)."""

    rho: float = quantity("kg/m^3", "rho", "paper Sec. 5")
    bulk_modulus: float = quantity("Pa", "E_5", "paper Sec. 5")
    supply_pressure: float = quantity("Pa", "p_s", "assumption: 210 bar servo supply (NOTES.md)")
    tank_pressure: float = quantity(
        "Pa", "p_0", "paper Sec. 3 (p_0 = 0)", check=NONNEGATIVE, default=0.0
    )


@dataclass(frozen=True, kw_only=True)
class ValveParams:
    """Servo valve, eqs. (1)-(2), with the spool limits and dynamics the paper omits."""

    discharge_coefficient: float = quantity("", "C_d", "paper Sec. 5", check=FRACTION)
    w1: float = quantity("m", "w_1 = w_2", "paper Sec. 5")
    w3: float = quantity("m", "w_3 = w_4", "paper Sec. 5")
    spool_limit: float = quantity("m", "x_v,max", "assumption: +/-4 mm spool stroke (NOTES.md)")
    spool_model: SpoolModel = "second_order"
    spool_bandwidth: float = quantity("Hz", "f_v", "assumption: 100 Hz servo valve (NOTES.md)")
    spool_damping: float = quantity("", "zeta_v", "assumption: damping 0.8 (NOTES.md)")


@dataclass(frozen=True, kw_only=True)
class CylinderParams:
    """Asymmetric cylinder and its load, eqs. (3)-(5)."""

    A6: float = quantity("m^2", "A_6", "paper Sec. 5")
    A7: float = quantity("m^2", "A_7", "paper Sec. 5")
    V01: float = quantity("m^3", "V_01", "paper Sec. 5")
    V02: float = quantity(
        "m^3", "V_02", "paper Sec. 5 as printed (5.893e-3 likely intended, NOTES.md)"
    )
    Ci: float = quantity("m^3/(s*Pa)", "C_i", "paper Sec. 5", check=NONNEGATIVE)
    Ce: float = quantity("m^3/(s*Pa)", "C_e", "paper Sec. 5", check=NONNEGATIVE)
    k_f: float = quantity("N*s/m", "k_f", "paper Sec. 5", check=NONNEGATIVE)
    M_a: float = quantity("kg", "M_a", "assumption: 1000 kg moving mass (NOTES.md)")
    volume_model: VolumeModel = "constant"
    stroke: float = quantity("m", "L", "assumption: stroke for volume_model = 'stroke'")
    dead_volume_1: float = quantity(
        "m^3", "V_d1", "assumption: dead volume of chamber 1 at full retraction"
    )
    dead_volume_2: float = quantity(
        "m^3", "V_d2", "assumption: dead volume of chamber 2 at full extension"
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

    l9: float = quantity(
        "m", "l_9", "assumption: hoses neglected (paper Sec. 4)", check=NONNEGATIVE
    )
    l10: float = quantity(
        "m", "l_10", "assumption: hoses neglected (paper Sec. 4)", check=NONNEGATIVE
    )
    D1: float = quantity("m", "D_1", "assumption: 12.7 mm hose bore")
    h3: float = quantity("m", "h_3", "assumption: 4 mm hose wall")
    E6: float = quantity("Pa", "E_6", "assumption: hose wall modulus")


@dataclass(frozen=True, kw_only=True)
class GeometryParams:
    """Manipulator geometry of Section 2."""

    l1: float = quantity("m", "l_1", "paper Sec. 5")
    l2: float = quantity("m", "l_2", "paper Sec. 5")
    l3: float = quantity("m", "l_3", "paper Sec. 5")
    l4: float = quantity("m", "l_4", "paper Sec. 5")
    h: float = quantity("m", "h", "paper Sec. 5")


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


def describe(rig: RigParams) -> list[tuple[str, str, float, str, str]]:
    """Rows ``(key, symbol, value, unit, source)`` of every quantity, for docs and ``hil rig``."""
    rows: list[tuple[str, str, float, str, str]] = []
    for section in dataclasses.fields(rig):
        obj = getattr(rig, section.name)
        if not dataclasses.is_dataclass(obj):
            continue
        for f in dataclasses.fields(obj):
            if "unit" in f.metadata:
                src = f.metadata["source"]
                rows.append(
                    (
                        f"{section.name}.{f.name}",
                        f.metadata["symbol"],
                        getattr(obj, f.name),
                        f.metadata["unit"],
                        src,
                    )
                )
    return rows
