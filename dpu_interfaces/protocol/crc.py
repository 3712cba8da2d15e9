"""CRC-16-CCITT of the packet trailer: poly 0x1021, init 0xFFFF, no reflection, no final XOR.

This is the CRC the ECSS PUS standard and CCSDS 132/133 call CRC-16-CCITT (catalogued as
CRC-16/IBM-3740, formerly "CCITT-FALSE"; check value 0x29B1 for ASCII "123456789").

The computation is ``fastcrc.crc16.ibm_3740`` (a compiled library that ``spacepackets`` already
depends on and uses for the same PUS CRC), so no second CRC package is needed at run time and
the fuzz test's 10^5 streams stay fast. The tests check it against the pure-Python ``crc``
package and the standard check value.

Assumptions and limitations: with no final XOR, the CRC over ``data + crc(data)`` (big-endian)
is 0, which the decoder uses to check a packet in one call.
"""

from __future__ import annotations

from fastcrc import crc16 as _fastcrc16

__all__ = ["CRC16_CHECK_VALUE", "crc16_ccitt"]

CRC16_CHECK_VALUE = 0x29B1  # CRC of b"123456789" (Greg Cook's CRC catalogue, CRC-16/IBM-3740)


def crc16_ccitt(data: bytes | bytearray | memoryview) -> int:
    """CRC-16-CCITT (poly 0x1021, init 0xFFFF) of ``data`` as an int in [0, 0xFFFF].

    >>> hex(crc16_ccitt(b"123456789"))
    '0x29b1'
    """
    return _fastcrc16.ibm_3740(bytes(data))
