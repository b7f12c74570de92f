"""Typed, unit-checked configuration dataclasses loaded from TOML.

A configuration field is declared with `quantity` (a physical value with its SI unit, the
paper's symbol and where the value comes from) or `setting` (a plain string, number or bool).
`load_dataclass` turns a TOML mapping into the frozen dataclass tree, converting every quantity
written with a unit (``"210 bar"``, ``"3.76e-2 m"``) to SI with pint, and rejecting unknown keys,
wrong dimensions and impossible values with a one-line `ConfigError` that names the key.

A quantity may also declare a plausible range (``plausible=("10 bar", "1000 bar")``): the
magnitudes a real rig can have, generous by an order of magnitude or more. A value outside it
is almost always a unit slip (``"210 Pa"`` meant bar, ``"1000 g"`` meant kg); the error names
the key, the value as written, the range and, when one exists, the unit that would put the
value inside it::

    rig.fluid.supply_pressure = 210 Pa is outside the plausible range 10 bar .. 1000 bar
    (units: did you mean bar?)

(on one line).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from hil.errors import ConfigError

T = TypeVar("T")

Check = Callable[[float], bool]

POSITIVE: Check = lambda x: x > 0  # noqa: E731
NONNEGATIVE: Check = lambda x: x >= 0  # noqa: E731
FRACTION: Check = lambda x: 0 < x <= 1  # noqa: E731

_CHECK_TEXT = {id(POSITIVE): "> 0", id(NONNEGATIVE): ">= 0", id(FRACTION): "in (0, 1]"}

Plausible = tuple[str, str]
"""A plausible range ``(low, high)`` as quantities with units, e.g. ``("10 bar", "1000 bar")``."""

#: Units a value of each SI unit is commonly written in: the candidates of the "did you mean"
#: hint of a value outside its plausible range.
_NEARBY_UNITS: dict[str, tuple[str, ...]] = {
    "Pa": ("Pa", "kPa", "bar", "MPa", "GPa", "psi"),
    "m": ("um", "mm", "cm", "m"),
    "m^2": ("mm^2", "cm^2", "m^2"),
    "m^3": ("cm^3", "l", "m^3"),
    "kg": ("g", "kg", "t"),
    "kg/m^3": ("kg/m^3", "g/cm^3"),
    "Hz": ("mHz", "Hz", "kHz"),
    "s": ("us", "ms", "s", "min"),
    "m/s": ("mm/s", "m/s"),
}
#: Relative slack on the range's ends (a value written as the bound itself stays inside).
_RANGE_SLACK = 1e-9


def quantity(
    unit: str,
    symbol: str,
    source: str,
    *,
    check: Check = POSITIVE,
    default: float | None = None,
    optional: bool = False,
    plausible: Plausible | None = None,
) -> Any:
    """Declare a physical configuration value.

    Parameters
    ----------
    unit : str
        SI unit the value is stored in (pint syntax, e.g. ``"m^3/(s*Pa)"``; ``""`` for none).
    symbol : str
        The paper's symbol, e.g. ``"A_6"``.
    source : str
        Where the value comes from; starts with ``"assumption"`` when the paper does not give it.
    check : callable
        Predicate the SI value must satisfy.
    default : float, optional
        Value used when the file omits the key.
    optional : bool
        With no ``default``: the key may be omitted, and the value is then None.
    plausible : (str, str), optional
        The range ``(low, high)`` of a real rig, quantities with units (``("10 bar",
        "1000 bar")``), both ends included; a file's value outside it is a `ConfigError`.
        Defaults are not checked against it (a test does that once).
    """
    meta = {
        "unit": unit,
        "symbol": symbol,
        "source": source,
        "check": check,
        "plausible": plausible,
    }
    if optional:
        return dataclasses.field(default=default, metadata=meta)
    if default is None:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def is_assumption(field: dataclasses.Field[Any]) -> bool:
    """True when a quantity's value is not given by the paper."""
    return str(field.metadata.get("source", "")).startswith("assumption")


@functools.cache
def _registry() -> Any:
    import pint  # imported lazily: only configuration loading needs it

    return pint.UnitRegistry()


def to_si(text: str | float | int, unit: str, key: str) -> float:
    """Convert ``"210 bar"`` (or a bare number already in ``unit``) to the SI magnitude."""
    if isinstance(text, bool):
        raise ConfigError(f"{key}: expected a quantity in {unit or 'no unit'}, got a boolean")
    if isinstance(text, int | float):
        try:
            value = float(text)
        except OverflowError:  # an integer of hundreds of digits
            raise ConfigError(f"{key}: value must be finite, got {str(text)[:40]}...") from None
    elif isinstance(text, str):
        ureg = _registry()
        try:
            q = ureg.Quantity(text)
            target = ureg.Quantity(1.0, unit) if unit else ureg.Quantity(1.0)
            if not q.is_compatible_with(target):
                raise ConfigError(
                    f"{key}: expected a value in {unit or 'no unit'}, got {text!r} "
                    f"({q.dimensionality})"
                )
            value = float(q.to(unit).magnitude) if unit else float(q.to("").magnitude)
        except ConfigError:
            raise
        except Exception as err:
            raise ConfigError(f"{key}: cannot read {text!r} as a quantity ({err})") from err
    else:
        raise ConfigError(f"{key}: expected a quantity in {unit}, got {type(text).__name__}")
    if not math.isfinite(value):
        raise ConfigError(f"{key}: value must be finite, got {text!r}")
    return value


@functools.cache
def plausible_si(plausible: Plausible, unit: str) -> tuple[float, float]:
    """The range ``plausible`` in the SI unit ``unit``.

    Raises
    ------
    ConfigError
        An end is not a quantity of ``unit``'s dimension, or low > high (a declaration bug).
    """
    lo, hi = (to_si(text, unit, f"plausible range {plausible!r}") for text in plausible)
    if not lo <= hi:
        raise ConfigError(f"plausible range {plausible!r}: low end above the high end")
    return lo, hi


def plausible_range(field: dataclasses.Field[Any]) -> Plausible | None:
    """The declared plausible range of a quantity field, or None."""
    value = field.metadata.get("plausible")
    return None if value is None else (str(value[0]), str(value[1]))


def _written(raw: str | float, unit: str) -> str:
    """The value as the file wrote it, with its unit (a bare number is in ``unit``)."""
    if isinstance(raw, str):
        return " ".join(raw.split())
    return f"{raw:g} {unit}".rstrip()


def _unit_hint(raw: str | float, unit: str, lo: float, hi: float) -> str:
    """`` (units: did you mean X?)`` when the number as written, read in another common unit
    X, lies within ``[lo, hi]`` (of several, the one nearest the range's middle on a log
    scale); else ``""``."""
    candidates = _NEARBY_UNITS.get(unit)
    if not candidates:
        return ""
    ureg = _registry()
    if isinstance(raw, str):
        try:
            q = ureg.Quantity(raw)
        except Exception:  # pragma: no cover - to_si has read it already
            return ""
        magnitude, written = float(q.magnitude), q.units
    else:
        magnitude, written = float(raw), ureg.Unit(unit)
    if magnitude == 0:
        return ""
    top = max(abs(lo), abs(hi))
    bottom = min(abs(lo), abs(hi)) if lo > 0 or hi < 0 else top * 1e-3
    middle = 0.5 * (math.log10(bottom) + math.log10(top))
    best: tuple[float, str] | None = None
    for cand in candidates:
        if ureg.Unit(cand) == written:
            continue
        si = float(ureg.Quantity(magnitude, cand).to(unit).magnitude)
        if lo <= si <= hi:
            distance = abs(math.log10(abs(si)) - middle)
            if best is None or distance < best[0]:
                best = (distance, cand)
    if best is None:
        return ""
    bare = "" if isinstance(raw, str) else f"a bare number is in {unit}; "
    return f" (units: {bare}did you mean {best[1]}?)"


def check_plausible(
    key: str, raw: str | float, value: float, unit: str, plausible: Plausible
) -> None:
    """Reject a value outside its plausible range with a one-line `ConfigError`.

    Parameters
    ----------
    key : str
        The key with its section, e.g. ``"rig.fluid.supply_pressure"``.
    raw : str or float
        The value as the file wrote it.
    value : float
        ``raw`` in SI (``unit``).
    unit : str
        The field's SI unit.
    plausible : (str, str)
        The declared range.
    """
    lo, hi = plausible_si(plausible, unit)
    if lo - _RANGE_SLACK * abs(lo) <= value <= hi + _RANGE_SLACK * abs(hi):
        return
    raise ConfigError(
        f"{key} = {_written(raw, unit)} is outside the plausible range "
        f"{plausible[0]} .. {plausible[1]}{_unit_hint(raw, unit, lo, hi)}"
    )


def _resolve_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def load_dataclass(cls: type[T], data: Mapping[str, Any], where: str) -> T:
    """Build the frozen dataclass ``cls`` from a TOML mapping.

    Nested dataclass fields are TOML tables. ``where`` prefixes every key in error messages
    (for example the file name).
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a table, got {type(data).__name__}")
    hints = _resolve_types(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(fields)})")
    values: dict[str, Any] = {}
    for name, f in fields.items():
        key = f"{where}.{name}"
        hint = hints[name]
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{key}: missing")
            continue
        raw = data[name]
        if dataclasses.is_dataclass(hint):
            values[name] = load_dataclass(hint, raw, key)  # type: ignore[arg-type]
        elif "unit" in f.metadata:
            value = to_si(raw, f.metadata["unit"], key)
            check: Check = f.metadata["check"]
            if not check(value):
                rule = _CHECK_TEXT.get(id(check), "within its allowed range")
                raise ConfigError(f"{key}: must be {rule}, got {raw!r}")
            plausible = plausible_range(f)
            if plausible is not None:
                check_plausible(key, raw, value, f.metadata["unit"], plausible)
            values[name] = value
        else:
            values[name] = _plain(raw, hint, key)
    obj = cls(**values)
    validate = getattr(obj, "validate", None)
    if callable(validate):
        try:
            validate()
        except ConfigError as err:  # validate() names the field; add where it sits
            raise ConfigError(f"{where}.{err}") from err
    return obj


def _plain(raw: Any, hint: Any, key: str) -> Any:
    origin = typing.get_origin(hint)
    if origin is typing.Literal:
        allowed = typing.get_args(hint)
        if raw not in allowed:
            raise ConfigError(f"{key}: must be one of {', '.join(map(repr, allowed))}, got {raw!r}")
        return raw
    if origin in (types.UnionType, typing.Union):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        return _plain(raw, args[0], key)
    if origin is tuple:
        if not isinstance(raw, list):
            raise ConfigError(f"{key}: expected a list, got {raw!r}")
        (item,) = typing.get_args(hint)[:1]
        return tuple(_plain(r, item, key) for r in raw)
    if hint is bool:
        if not isinstance(raw, bool):
            raise ConfigError(f"{key}: expected true or false, got {raw!r}")
        return raw
    if hint is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise ConfigError(f"{key}: expected an integer, got {raw!r}")
        return raw
    if hint is float:
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ConfigError(f"{key}: expected a number, got {raw!r}")
        return float(raw)
    if hint is str:
        if not isinstance(raw, str):
            raise ConfigError(f"{key}: expected a string, got {raw!r}")
        return raw
    return raw


def merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """Recursively overlay ``override`` on ``base`` (tables merge, values replace)."""
    out = dict(base)
    for k, v in override.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out
