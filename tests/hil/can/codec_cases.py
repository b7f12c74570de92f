"""Shared cases of the codec tests (test_codegen, test_codec_kernel): layouts of every message,
random values that hit the limits and beyond, and a bit-for-bit comparison."""

from __future__ import annotations

import math
import random
from pathlib import Path
from typing import Any

from cantools.database.can import Database

from hil.can.layout import MessageLayout, message_layout

WIDE_DBC = Path(__file__).resolve().parents[2] / "files" / "dbc" / "wide.dbc"
"""What the rig's DBCs do not have: 33..64-bit signals of both byte orders, 0-, 1- and
64-byte frames, a negative scale, limits beyond their fields."""
EXACT_INT = 1 << 53
"""Int values are drawn within this magnitude (larger ones take the packer's slow path)."""


def message_layouts(*dbs: Database) -> list[MessageLayout]:
    """The layout of every message of ``dbs``."""
    return [message_layout(db, m) for db in dbs for m in db.messages]


def random_values(rng: random.Random, lay: MessageLayout) -> dict[str, Any]:
    """Floats, ints and bools: in range, at the limits, just outside, or not finite."""
    out: dict[str, Any] = {}
    for s in lay.signals:
        pick = rng.random()
        v: object
        if pick < 0.1:
            v = s.minimum
        elif pick < 0.2:
            v = s.maximum
        elif pick < 0.25:
            v = rng.choice([math.nan, math.inf, -math.inf, s.maximum + s.scale, -0.0])
        elif pick < 0.3:
            lo, hi = max(math.ceil(s.minimum), -EXACT_INT), min(math.floor(s.maximum), EXACT_INT)
            v = rng.randint(lo, hi)
        elif pick < 0.32:
            v = rng.choice([True, False])
        else:
            v = rng.uniform(s.minimum, s.maximum)
        out[s.name] = v
    return out


def same(a: object, b: object) -> bool:
    """Equal, and floats bit for bit (also the sign of zero)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return list(a) == list(b) and all(same(a[k], b[k]) for k in a)
    if isinstance(a, float) or isinstance(b, float):
        return type(a) is type(b) and math.copysign(1, a) == math.copysign(1, b) and a == b  # type: ignore[arg-type]
    return a == b
