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
