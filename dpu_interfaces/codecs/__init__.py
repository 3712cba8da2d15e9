"""Codecs by name: messages ↔ bytes, apart from the transports (``dpu_interfaces.links``).

Built in: ``ccsds`` (the default; ``dpu_interfaces/PROTOCOL.md``) and ``pus`` (ECSS PUS-C
services in CCSDS space packets, ``pus.py``). A lab adds its own from its own package with an
entry point in the group ``comet_hil.codecs`` (see ``dpu_interfaces.plugins`` and
PROTOCOL.md, "Writing an adapter for your DPU"); the scenario key ``dpu.codec`` and
``comet-hil sim-dpu --codec`` pick one by name.

Assumptions and limitations: codec modules are imported only when their name is used.
"""

from __future__ import annotations

from dpu_interfaces.codecs.base import Codec, DecoderCounts, StreamDecoding
from dpu_interfaces.plugins import PluginError, load_plugin, plugin_names
from dpu_interfaces.protocol.packet import APID_DPU

__all__ = [
    "CODECS",
    "CODEC_GROUP",
    "DEFAULT_CODEC",
    "Codec",
    "DecoderCounts",
    "StreamDecoding",
    "UnknownCodecError",
    "codec_names",
    "make_codec",
]

CODEC_GROUP = "comet_hil.codecs"
DEFAULT_CODEC = "ccsds"
CODECS: dict[str, tuple[str, str]] = {
    "ccsds": ("dpu_interfaces.codecs.ccsds", "CcsdsCodec"),
    "pus": ("dpu_interfaces.codecs.pus", "PusCodec"),
}


class UnknownCodecError(PluginError, ValueError):
    """No codec of that name is registered (or it failed to import, or is not a Codec)."""


def codec_names() -> list[str]:
    """The registered codec names: built-in and by entry point."""
    return plugin_names(CODECS, CODEC_GROUP)


def make_codec(name: str | Codec = DEFAULT_CODEC, apid: int = APID_DPU) -> Codec:
    """A codec instance by registry name (a ``Codec`` instance is returned as it is)."""
    if isinstance(name, Codec):
        return name
    try:
        cls = load_plugin(CODECS, CODEC_GROUP, name, "codec", Codec)
    except PluginError as err:
        raise UnknownCodecError(str(err)) from err
    return cls(apid=apid)
