"""Bit layouts of DBC messages (hil/can/layout.py)."""

from __future__ import annotations

import cantools
import pytest
from cantools.database.can import Database

from hil.can.layout import message_layout
from hil.errors import DbcError

_OUTSIDE = """VERSION ""
BO_ 1 M: 2 X
 SG_ A : {start}|8@{order}+ (1,0) [0|255] "" X
"""


@pytest.mark.parametrize(("start", "order"), [(12, 1), (23, 0)])
def test_a_signal_outside_the_payload_is_refused(start: int, order: int) -> None:
    """Only a database loaded without cantools' strict checks can have one."""
    db = cantools.database.load_string(_OUTSIDE.format(start=start, order=order), strict=False)
    assert isinstance(db, Database)
    with pytest.raises(DbcError, match="signal A: its bits lie outside the 2-byte payload"):
        message_layout(db, db.get_message_by_name("M"))


@pytest.mark.parametrize(
    ("scale", "match"),
    [("1e-300", "limits \\[0, 1e\\+10\\] are no finite raw value"), ("0", "scale 0")],
)
def test_limits_without_a_finite_raw_value_are_a_dbc_error(scale: str, match: str) -> None:
    """Not an OverflowError (or ZeroDivisionError) traceback: a one-line DbcError."""
    text = f'VERSION ""\nBO_ 1 M: 2 X\n SG_ A : 0|16@1+ ({scale},0) [0|1e10] "m" X\n'
    db = cantools.database.load_string(text, strict=False)
    assert isinstance(db, Database)
    with pytest.raises(DbcError, match=match):
        message_layout(db, db.get_message_by_name("M"))
