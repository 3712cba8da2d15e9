"""DPU links: serial and CAN backends, a pty null modem, supervision and fault injection.

Backends are imported lazily through ``open_link`` (``registry.py``); the facade re-exports
only what does not pull in pyserial, python-can or can-isotp.

Assumptions and limitations: see each module.
"""

from dpu_interfaces.links.base import DpuLink, LinkStats
from dpu_interfaces.links.faults import FaultInjectingLink, FaultSchedule, corrupt_bytes
from dpu_interfaces.links.registry import (
    BACKENDS,
    open_link,
    open_link_on_port,
    parse_can_spec,
    transport_names,
)
from dpu_interfaces.links.supervision import DpuLostError, SupervisedLink, Watchdog

__all__ = [
    "BACKENDS",
    "DpuLink",
    "DpuLostError",
    "FaultInjectingLink",
    "FaultSchedule",
    "LinkStats",
    "SupervisedLink",
    "Watchdog",
    "corrupt_bytes",
    "open_link",
    "open_link_on_port",
    "parse_can_spec",
    "transport_names",
]
