"""AUTOSAR E2E profile 2 protection with cantools' ``cantools.autosar.end_to_end``.

Profile 2 puts a CRC-8 (SAE J1850 polynomial 0x2F, "CRC8H2F") in byte 0 and a 4-bit alive
counter in the low nibble of byte 1; the CRC covers bytes 1..DLC-1 followed by the data ID.
The rig uses one data ID per message for all 16 counter values (the profile's DataIDList
filled with the message's ``E2EDataID``).

The CRC values come from cantools' `compute_profile2_crc`. Calling it costs about 4 us per
frame (crccheck processes bit by bit, more than a whole cantools encode), so `Profile2Crc`
evaluates it only at start-up, on the zero payload and on each single-bit payload, and
combines those answers per frame: a CRC with fixed length, initial value and final XOR is
affine over GF(2), ``crc(a ^ b) = crc(a) ^ crc(b) ^ crc(0)``. The tests compare `Profile2Crc`
with `compute_profile2_crc` on random payloads and every data ID.
"""

from __future__ import annotations

from typing import Final

from cantools.autosar.end_to_end import compute_profile2_crc

#: Profile-2 counter modulus (4-bit counter).
COUNTER_MODULO: Final = 16


def reference_crc(payload: bytes, data_id: int) -> int:
    """Profile-2 CRC of ``payload`` (byte 0 ignored) with ``data_id``, straight from cantools."""
    crc = compute_profile2_crc(bytes(payload), data_id)
    if crc is None:
        raise ValueError(f"E2E profile 2 needs at least 2 bytes, got {len(payload)}")
    return int(crc)


class Profile2Crc:
    """Profile-2 CRC of one message (fixed length and data ID), table-driven.

    Parameters
    ----------
    length : int
        Payload length in bytes (the DLC), at least 2.
    data_id : int
        The message's E2E data ID, 0..255.
    """

    __slots__ = ("_const", "_tables", "data_id", "length")

    def __init__(self, length: int, data_id: int) -> None:
        if length < 2:
            raise ValueError(f"E2E profile 2 needs at least 2 bytes, got {length}")
        if not 0 <= data_id <= 255:
            raise ValueError(f"E2E profile 2 data ID must be 0..255, got {data_id}")
        self.length = length
        self.data_id = data_id
        zero = bytes(length)
        self._const = reference_crc(zero, data_id)
        tables: list[tuple[int, ...]] = []
        for j in range(1, length):
            bit_terms = []
            for b in range(8):
                p = bytearray(length)
                p[j] = 1 << b
                bit_terms.append(reference_crc(bytes(p), data_id) ^ self._const)
            table = [0] * 256
            for v in range(1, 256):
                low = v & -v  # lowest set bit: table[v] = table[v without it] ^ its term
                table[v] = table[v ^ low] ^ bit_terms[low.bit_length() - 1]
            tables.append(tuple(table))
        self._tables = tuple(tables)

    @property
    def constant(self) -> int:
        """CRC of the all-zero payload (the affine part)."""
        return self._const

    @property
    def tables(self) -> tuple[tuple[int, ...], ...]:
        """Per payload byte 1..DLC-1: the CRC contribution of each of its 256 values."""
        return self._tables

    def __call__(self, payload: bytes | bytearray) -> int:
        """CRC of ``payload`` (``length`` bytes; byte 0, the CRC itself, is ignored).

        IndexError when ``payload`` is shorter than ``length``; `check` tests the length.
        """
        crc = self._const
        i = 1
        for table in self._tables:
            crc ^= table[payload[i]]
            i += 1
        return crc

    def check(self, payload: bytes | bytearray) -> bool:
        """True when byte 0 of ``payload`` is its correct CRC."""
        return len(payload) == self.length and payload[0] == self(payload)
