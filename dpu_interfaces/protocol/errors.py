"""Exceptions of the DPU interface, grouped by phase (as python-can's ``can/exceptions.py``).

``DpuInterfaceError`` is the one base class. Decoding bytes raises ``ProtocolError``; the links
(``dpu_interfaces.links``) raise ``LinkInitializationError`` while opening, ``LinkOperationError``
while running, and ``LinkTimeoutError`` (also a built-in ``TimeoutError``) when a deadline passes.

Assumptions and limitations: messages are sentences that say what was expected and what came
instead; the offending bytes or values are attached as attributes where there are any.
"""

from __future__ import annotations

__all__ = [
    "DpuInterfaceError",
    "LinkError",
    "LinkInitializationError",
    "LinkOperationError",
    "LinkTimeoutError",
    "ProtocolError",
]


class DpuInterfaceError(Exception):
    """Base of every error raised by ``dpu_interfaces`` protocol and link code."""


class ProtocolError(DpuInterfaceError, ValueError):
    """Bytes or field values that do not form a valid packet of this protocol.

    ``offset`` is the byte offset in the packet where the problem was found (None for a field
    value rejected before encoding).
    """

    def __init__(self, message: str, offset: int | None = None) -> None:
        super().__init__(message)
        self.offset = offset


class LinkError(DpuInterfaceError):
    """Base of the link errors (serial, CAN, fault-injection and supervised links)."""


class LinkInitializationError(LinkError):
    """The link could not be opened or configured (port missing, bad channel, bad setting)."""


class LinkOperationError(LinkError):
    """The link failed while running (write error, bus-off, peer gone)."""


class LinkTimeoutError(LinkOperationError, TimeoutError):
    """A blocking link operation did not finish before its deadline."""
