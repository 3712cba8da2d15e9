"""The HDMI path: drive levels shown full-screen on a chosen monitor (glfw + moderngl).

The frame is uploaded as an unsigned-integer texture (R16UI) and drawn by a fragment shader
that ``texelFetch``es exactly one texel per screen pixel (no filtering, no scaling), writing
``d / (2^bits − 1)`` to a framebuffer of the same bit depth, where the conversion back to an
integer is exact (GL 4.6 §2.3.5.2: unsigned normalised fixed-point conversion). The shown
picture is read back as the X server holds it after the swap — an X screenshot
(``XGetImage`` of the root window, through ctypes on glfw's own X connection) — so a test
compares what is on the screen, not what GL thinks it drew. (Mesa's software GLX keeps no
readable front buffer, so ``glReadBuffer(GL_FRONT)`` would read zeros.)

The window's GL context is an EGL one (glfw's EGL context API on X11), as the renderer's
headless context is: a GLX and an EGL context in one process fight over the GL dispatch
(GLX BadAccess on make-current, a black read-back), so the loop could not render and show
in one process otherwise.

Assumptions and limitations: X11 — glfw is initialised for the X11 platform, which also
covers Xvfb; the monitor's video mode must have the display model's size and at least
its bit depth per channel (a 10/12-bit panel needs a deep-colour visual; otherwise the sink
refuses to start rather than dropping bits silently); grey drive on all three channels.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import shutil
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
from numpy.typing import NDArray

from harness.display.model import DisplayError, DisplayModel

__all__ = ["WindowSink", "xvfb_screen"]

_XVFB_START_S = 10.0  # [s] for a private Xvfb to open its socket
_ALL_PLANES = ctypes.c_ulong(0xFFFFFFFFFFFFFFFF)
_Z_PIXMAP = 2


class _XImage(ctypes.Structure):
    """The leading fields of Xlib's XImage (X11/Xlib.h), up to the colour masks."""

    _fields_ = [
        ("width", ctypes.c_int),
        ("height", ctypes.c_int),
        ("xoffset", ctypes.c_int),
        ("format", ctypes.c_int),
        ("data", ctypes.c_void_p),
        ("byte_order", ctypes.c_int),
        ("bitmap_unit", ctypes.c_int),
        ("bitmap_bit_order", ctypes.c_int),
        ("bitmap_pad", ctypes.c_int),
        ("depth", ctypes.c_int),
        ("bytes_per_line", ctypes.c_int),
        ("bits_per_pixel", ctypes.c_int),
        ("red_mask", ctypes.c_ulong),
        ("green_mask", ctypes.c_ulong),
        ("blue_mask", ctypes.c_ulong),
    ]


def _load_x11() -> ctypes.CDLL:
    x11 = ctypes.CDLL(ctypes.util.find_library("X11") or "libX11.so.6")
    x11.XDefaultRootWindow.argtypes = [ctypes.c_void_p]
    x11.XDefaultRootWindow.restype = ctypes.c_ulong
    x11.XGetImage.argtypes = [
        ctypes.c_void_p, ctypes.c_ulong, ctypes.c_int, ctypes.c_int,
        ctypes.c_uint, ctypes.c_uint, ctypes.c_ulong, ctypes.c_int,
    ]  # fmt: skip
    x11.XGetImage.restype = ctypes.POINTER(_XImage)
    x11.XDestroyImage.argtypes = [ctypes.POINTER(_XImage)]
    x11.XSync.argtypes = [ctypes.c_void_p, ctypes.c_int]
    return x11


_VERTEX = """
#version 330
in vec2 in_pos;
void main() { gl_Position = vec4(in_pos, 0.0, 1.0); }
"""

_FRAGMENT = """
#version 330
uniform usampler2D drive;
uniform float max_drive;
uniform int height;
out vec4 colour;
void main() {
    // Row 0 of the drive frame is the top of the screen; GL's row 0 is the bottom.
    ivec2 p = ivec2(int(gl_FragCoord.x), height - 1 - int(gl_FragCoord.y));
    float v = float(texelFetch(drive, p, 0).r) / max_drive;
    colour = vec4(v, v, v, 1.0);
}
"""


class WindowSink:
    """A full-screen window on monitor ``monitor_index`` showing drive frames."""

    def __init__(self, model: DisplayModel, monitor_index: int = 0) -> None:
        import glfw
        import moderngl

        self.model = model
        self._glfw = glfw
        glfw.init_hint(glfw.PLATFORM, glfw.PLATFORM_X11)
        if not glfw.init():
            raise DisplayError(
                "glfw could not initialise X11 (is DISPLAY set to a running X server?)"
            )
        try:
            monitors = glfw.get_monitors()
            if not 0 <= monitor_index < len(monitors):
                raise DisplayError(
                    f"monitor {monitor_index} requested; {len(monitors)} connected: "
                    f"{[glfw.get_monitor_name(m).decode() for m in monitors]}"
                )
            monitor = monitors[monitor_index]
            mode = glfw.get_video_mode(monitor)
            if (mode.size.width, mode.size.height) != (model.width_px, model.height_px):
                raise DisplayError(
                    f"monitor {monitor_index} runs at {mode.size.width} x {mode.size.height}; "
                    f"the display model is {model.width_px} x {model.height_px}"
                )
            if mode.bits.red < model.bit_depth:
                raise DisplayError(
                    f"monitor {monitor_index} has {mode.bits.red} bits per channel; the "
                    f"display model needs {model.bit_depth}"
                )
            for hint, value in (
                (glfw.CONTEXT_VERSION_MAJOR, 3),
                (glfw.CONTEXT_VERSION_MINOR, 3),
                (glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE),
                (glfw.RED_BITS, mode.bits.red),
                (glfw.GREEN_BITS, mode.bits.green),
                (glfw.BLUE_BITS, mode.bits.blue),
                (glfw.DOUBLEBUFFER, True),
                # EGL, as the renderer's headless context: GLX and EGL contexts in one
                # process fight over the GL dispatch (GLX BadAccess on make-current)
                (glfw.CONTEXT_CREATION_API, glfw.EGL_CONTEXT_API),
            ):
                glfw.window_hint(hint, value)
            self._window = glfw.create_window(
                model.width_px, model.height_px, "comet-hil stimulator", monitor, None
            )
            if not self._window:
                raise DisplayError(
                    f"glfw could not open a full-screen window on monitor {monitor_index}"
                )
            glfw.make_context_current(self._window)
            glfw.swap_interval(1)
            moderngl.init_context()  # on the window's current EGL context (made the default)
            self._ctx = moderngl.get_context()
        except BaseException:
            glfw.terminate()
            raise
        self._x11 = _load_x11()
        self._tex = self._ctx.texture((model.width_px, model.height_px), 1, dtype="u2")
        self._tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        prog = self._ctx.program(vertex_shader=_VERTEX, fragment_shader=_FRAGMENT)
        prog["max_drive"].value = float(model.max_drive)
        prog["height"].value = model.height_px
        prog["drive"].value = 0
        quad = np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype="f4")
        self._vao = self._ctx.vertex_array(prog, [(self._ctx.buffer(quad), "2f", "in_pos")])

    def show(self, drive: NDArray[np.integer]) -> None:
        """Draw a drive frame and swap it onto the screen."""
        m = self.model
        d = np.asarray(drive)
        if d.shape != (m.height_px, m.width_px) or d.dtype.kind != "u" or d.max() > m.max_drive:
            raise DisplayError(
                f"the window expected ({m.height_px}, {m.width_px}) unsigned drive levels <= "
                f"{m.max_drive}; got shape {d.shape}, dtype {d.dtype}, max {d.max()}"
            )
        self._glfw.make_context_current(self._window)  # the renderer's may be current
        self._tex.write(np.ascontiguousarray(d, dtype=np.uint16).tobytes())
        self._tex.use(0)
        self._ctx.viewport = (0, 0, m.width_px, m.height_px)
        self._vao.render(mode=self._ctx.TRIANGLE_STRIP)
        self._glfw.swap_buffers(self._window)
        self._glfw.poll_events()
        self._ctx.finish()

    def read_back(self) -> NDArray[np.uint16]:
        """The picture the X server shows (an X screenshot of the root window, red channel),
        as drive levels, top row first."""
        m = self.model
        x11 = self._x11
        display = ctypes.c_void_p(self._glfw.get_x11_display())
        x11.XSync(display, 0)
        root = x11.XDefaultRootWindow(display)
        ptr = x11.XGetImage(display, root, 0, 0, m.width_px, m.height_px, _ALL_PLANES, _Z_PIXMAP)
        if not ptr:
            raise DisplayError("XGetImage returned no image of the screen")
        try:
            img = ptr.contents
            if img.bits_per_pixel != 32:
                raise DisplayError(f"expected a 32-bit-per-pixel X image; got {img.bits_per_pixel}")
            buf = ctypes.string_at(img.data, img.bytes_per_line * img.height)
            words = np.frombuffer(buf, dtype=np.uint32).reshape(img.height, -1)[:, : img.width]
            shift = (img.red_mask & -img.red_mask).bit_length() - 1
            bits = bin(img.red_mask).count("1")
            red = (words & np.uint32(img.red_mask)) >> np.uint32(shift)
        finally:
            x11.XDestroyImage(ptr)
        return (red >> max(bits - m.bit_depth, 0)).astype(np.uint16)

    def close(self) -> None:
        self._ctx.release()
        self._glfw.destroy_window(self._window)
        self._glfw.terminate()

    def __enter__(self) -> WindowSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@contextmanager
def xvfb_screen(width_px: int, height_px: int) -> Iterator[str]:
    """A private Xvfb server with one ``width_px`` × ``height_px`` × 24 screen (the monitor a
    :class:`WindowSink` of that size needs, headless); ``DISPLAY`` points at it inside the
    block. Xvfb comes from scripts/ensure_system_packages.sh (Debian's ``xvfb``)."""
    if shutil.which("Xvfb") is None:
        raise DisplayError("Xvfb is not installed (scripts/ensure_system_packages.sh)")
    number = 300 + (os.getpid() * 7 + width_px + height_px) % 600
    proc = subprocess.Popen(
        ["Xvfb", f":{number}", "-screen", "0", f"{width_px}x{height_px}x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    sock = f"/tmp/.X11-unix/X{number}"
    deadline = time.monotonic() + _XVFB_START_S
    while not os.path.exists(sock) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    old = os.environ.get("DISPLAY")
    os.environ["DISPLAY"] = f":{number}"
    try:
        yield f":{number}"
    finally:
        if old is None:
            os.environ.pop("DISPLAY", None)
        else:
            os.environ["DISPLAY"] = old
        proc.terminate()
        proc.wait(timeout=10)
