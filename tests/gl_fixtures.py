"""One headless GL context for the GL tests, with the GL error state checked around each test.

Import the fixtures into a test module (``from gl_fixtures import gl_renderer, gl_errors``);
tests/conftest.py is not touched. As in moderngl's own tests/conftest.py, the context is
created once per session; here it is Mesa llvmpipe through EGL, so GL tests run, not skip.
"""

from __future__ import annotations

from collections.abc import Iterator

import moderngl
import pytest

from renderer.gl.context import create_context
from renderer.gl.frame import GLRenderer

_STATE: dict[str, object] = {}


def _context() -> moderngl.Context:
    if "ctx" not in _STATE:
        _STATE["ctx"] = create_context()
    ctx = _STATE["ctx"]
    assert isinstance(ctx, moderngl.Context)
    return ctx


@pytest.fixture(scope="session")
def gl_ctx() -> moderngl.Context:
    return _context()


@pytest.fixture(scope="session")
def gl_renderer() -> Iterator[GLRenderer]:
    r = GLRenderer(_context())
    yield r
    r.release()


@pytest.fixture(autouse=True)
def gl_errors() -> Iterator[None]:
    """The GL error flag is clear before the test and still clear after it.

    The session context is made current for the test: other tests in the same process
    (the orchestrator's image chain, the CLI's GL backend) create and release contexts of
    their own, after which no context is current and GL calls would go nowhere.
    """
    ctx = _context()
    with ctx:
        assert ctx.error == "GL_NO_ERROR"
        yield
        assert ctx.error == "GL_NO_ERROR"
