"""Link backends by name, imported only when asked (as python-can's ``can/interfaces``).

Assumptions and limitations: a backend's constructor keywords are its own (see each class);
``open_link`` only looks the class up and reports an unknown name or a failed import.
"""

from __future__ import annotations

import importlib

from dpu_interfaces.links.base import DpuLink
from dpu_interfaces.protocol import LinkInitializationError

__all__ = ["BACKENDS", "open_link", "parse_can_spec"]

BACKENDS: dict[str, tuple[str, str]] = {
    "serial": ("dpu_interfaces.links.serial_link", "SerialLink"),
    "can": ("dpu_interfaces.links.can_link", "CanLink"),
    "faulty": ("dpu_interfaces.links.faults", "FaultInjectingLink"),
}


def _backend_class(kind: str) -> type[DpuLink]:
    try:
        module_name, class_name = BACKENDS[kind]
    except KeyError as err:
        raise LinkInitializationError(
            f"Unknown link kind {kind!r}; expected one of {sorted(BACKENDS)}"
        ) from err
    try:
        return getattr(importlib.import_module(module_name), class_name)
    except (ImportError, AttributeError) as err:
        raise LinkInitializationError(
            f"Link kind {kind!r} needs {module_name}.{class_name}, which failed to import: {err}"
        ) from err


def open_link(kind: str, **kwargs: object) -> DpuLink:
    """Open a link: ``open_link("serial", port="/dev/ttyUSB0")``,
    ``open_link("can", interface="socketcan", channel="can0")``."""
    return _backend_class(kind)(**kwargs)


def parse_can_spec(spec: str) -> tuple[str, str]:
    """``"INTERFACE:CHANNEL"`` → (interface, channel); the channel may contain colons."""
    interface, sep, channel = spec.partition(":")
    if not sep or not interface or not channel:
        raise LinkInitializationError(
            f"A CAN link is given as INTERFACE:CHANNEL (e.g. socketcan:can0, "
            f"serial:/dev/pts/3), got {spec!r}"
        )
    return interface, channel
