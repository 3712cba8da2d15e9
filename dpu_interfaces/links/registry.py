"""Transports by name, imported only when asked (as python-can's ``can/interfaces``).

Built in: ``serial``, ``can`` and ``faulty``; a lab adds its own from its own package by an
entry point in the group ``comet_hil.transports`` naming a ``DpuLink`` subclass
(``dpu_interfaces.plugins``). ``open_link`` opens one with its own keywords;
``open_link_on_port`` opens one on an end of a pty null modem, as the harness and the sim-DPU
process do (the transport's ``on_port``), with the codec named by ``dpu.codec``.

Assumptions and limitations: a backend's constructor keywords are its own (see each class);
``open_link`` only looks the class up and reports an unknown name or a failed import.
"""

from __future__ import annotations

from dpu_interfaces.codecs import DEFAULT_CODEC, Codec
from dpu_interfaces.links.base import DpuLink
from dpu_interfaces.plugins import PluginError, load_plugin, plugin_names
from dpu_interfaces.protocol import LinkInitializationError

__all__ = [
    "BACKENDS",
    "TRANSPORT_GROUP",
    "open_link",
    "open_link_on_port",
    "parse_can_spec",
    "transport_names",
]

TRANSPORT_GROUP = "comet_hil.transports"
BACKENDS: dict[str, tuple[str, str]] = {
    "serial": ("dpu_interfaces.links.serial_link", "SerialLink"),
    "can": ("dpu_interfaces.links.can_link", "CanLink"),
    "faulty": ("dpu_interfaces.links.faults", "FaultInjectingLink"),
}


def transport_names() -> list[str]:
    """The registered transport names: built-in and by entry point."""
    return plugin_names(BACKENDS, TRANSPORT_GROUP)


def _backend_class(kind: str) -> type[DpuLink]:
    try:
        return load_plugin(BACKENDS, TRANSPORT_GROUP, kind, "link kind", DpuLink)
    except PluginError as err:
        raise LinkInitializationError(str(err)) from err


def open_link(kind: str, **kwargs: object) -> DpuLink:
    """Open a link: ``open_link("serial", port="/dev/ttyUSB0")``,
    ``open_link("can", interface="socketcan", channel="can0", codec="pus")``."""
    return _backend_class(kind)(**kwargs)


def open_link_on_port(
    kind: str, port: str, role: str, codec: Codec | str = DEFAULT_CODEC,
    log_path: str | None = None,
) -> DpuLink:
    """The transport ``kind`` on the pty end ``port``, as ``role`` ("harness" or "dpu")."""
    if role not in ("harness", "dpu"):
        raise ValueError(f"role must be 'harness' or 'dpu', got {role!r}")
    return _backend_class(kind).on_port(port, role=role, codec=codec, log_path=log_path)


def parse_can_spec(spec: str) -> tuple[str, str]:
    """``"INTERFACE:CHANNEL"`` → (interface, channel); the channel may contain colons."""
    interface, sep, channel = spec.partition(":")
    if not sep or not interface or not channel:
        raise LinkInitializationError(
            f"A CAN link is given as INTERFACE:CHANNEL (e.g. socketcan:can0, "
            f"serial:/dev/pts/3), got {spec!r}"
        )
    return interface, channel
