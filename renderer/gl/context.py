"""Headless OpenGL context creation (EGL), shared by every GL pass.

Assumptions and limitations: needs OpenGL ≥ 4.3 (Mesa llvmpipe gives 4.5 through EGL,
as do NVIDIA drivers); float32 colour targets with blending.
"""

from __future__ import annotations

import moderngl

__all__ = ["GLContextError", "create_context"]

_MIN_VERSION = 430


class GLContextError(RuntimeError):
    """No usable OpenGL context could be created."""


def create_context() -> moderngl.Context:
    """A standalone EGL context of OpenGL ≥ 4.3."""
    try:
        ctx = moderngl.create_standalone_context(backend="egl", require=_MIN_VERSION)
    except Exception as err:  # moderngl raises a bare Exception on context failure
        raise GLContextError(
            f"could not create a headless OpenGL {_MIN_VERSION // 100}.{_MIN_VERSION % 100 // 10}"
            f" context through EGL: {err}"
        ) from err
    return ctx
