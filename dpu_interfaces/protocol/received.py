"""What a link hands back for one incoming packet, whatever codec made it.

Assumptions and limitations: ``seq_count`` and ``apid`` are None where a codec's format has no
sequence count or no address (a vendor's ASCII lines, say); the link then skips its sequence or
APID accounting for that packet.
"""

from __future__ import annotations

from dataclasses import dataclass

from dpu_interfaces.protocol.messages import Message

__all__ = ["Received"]


@dataclass(frozen=True, slots=True)
class Received:
    """A packet that passed its codec's checks: the message and the header fields links use."""

    message: Message
    seq_count: int | None  # [-] the sender's packet count (CCSDS: 14 bits), None if none
    apid: int | None  # [-] the application process id (or the codec's address), None if none
    raw: bytes  # the whole packet as the codec decoded it (no stream framing)
