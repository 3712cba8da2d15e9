"""Named plug-ins: built-ins by (module, class), a lab's own by entry point, imported when asked.

As python-can's ``can/interfaces/__init__.py``: a name maps to a ``(module, attribute)`` pair
that is imported only when that name is used, and a distribution extends the table by
declaring an entry point in a group (``comet_hil.codecs``, ``comet_hil.transports``) — in its
``pyproject.toml``::

    [project.entry-points."comet_hil.codecs"]
    mydpu = "mylab.dpu_codec:MyDpuCodec"

Assumptions and limitations: a built-in name wins over an entry point of the same name (a lab
cannot shadow ``ccsds`` by accident); entry points are read from the installed distributions'
metadata (``importlib.metadata``) at each look-up, so one installed after start-up is found.
"""

from __future__ import annotations

import importlib
from importlib import metadata

__all__ = ["PluginError", "load_plugin", "plugin_names"]


class PluginError(LookupError):
    """A plug-in name is not registered, or its module failed to import."""


def _entry_points(group: str) -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=group)}


def plugin_names(builtins: dict[str, tuple[str, str]], group: str) -> list[str]:
    """Every name registered: the built-ins and the group's entry points, sorted."""
    return sorted(set(builtins) | set(_entry_points(group)))


def load_plugin(
    builtins: dict[str, tuple[str, str]], group: str, name: str, what: str, base: type
) -> type:
    """The subclass of ``base`` registered as ``name`` (``what`` names the kind in errors,
    e.g. "codec")."""
    try:
        if name in builtins:
            module_name, attr = builtins[name]
            return _checked(getattr(importlib.import_module(module_name), attr), base, name, what)
        points = _entry_points(group)
        if name in points:
            return _checked(points[name].load(), base, name, what)
    except (ImportError, AttributeError) as err:
        raise PluginError(f"The {what} {name!r} is registered but failed to import: {err}") from err
    raise PluginError(
        f"Unknown {what} {name!r}; expected one of the registered names: "
        f"{', '.join(plugin_names(builtins, group))} (a lab adds its own by an entry point "
        f"in the group {group!r})"
    )


def _checked(obj: object, base: type, name: str, what: str) -> type:
    if not (isinstance(obj, type) and issubclass(obj, base)):
        raise PluginError(
            f"The {what} {name!r} must name a subclass of {base.__module__}.{base.__name__}, "
            f"got {obj!r}"
        )
    return obj
