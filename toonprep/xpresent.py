"""Show RGBA pixels in an X window straight from memory (MIT-SHM), for the desktop window's drag frames.

:class:`XPresenter` puts an (H, W, 4) uint8 RGBA image, top row first, into an existing X window (VTK's) with
``XShmPutImage`` from a shared-memory XImage: no OpenGL context, texture upload or swap in between, so a drag frame
costs the conversion to the window's 32-bit BGRX pixels and the X server's copy. A smaller image (the half-size drag
frames of a slow machine) is enlarged to the window's size by repeating pixels (nearest neighbour: blocks of 2 x 2).

It works only on a local X server (``DISPLAY`` ``:N`` or ``unix:N``) with MIT-SHM and a 24/32-bit TrueColor visual
with red in bits 16-23 (any X.Org or Xvfb screen); :func:`XPresenter.open` returns None elsewhere, and
:meth:`XPresenter.show` False when the server refuses the segment, and the caller draws through VTK instead.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

_IPC_PRIVATE, _IPC_CREAT, _IPC_RMID = 0, 0o1000, 0
_Z_PIXMAP = 2
_ERROR_HANDLER = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p)


class _ShmInfo(ctypes.Structure):
    _fields_ = [("shmseg", ctypes.c_ulong), ("shmid", ctypes.c_int), ("shmaddr", ctypes.c_void_p),
                ("readOnly", ctypes.c_int)]


class _XImageHead(ctypes.Structure):  # the leading fields of Xlib's XImage
    _fields_ = [("width", ctypes.c_int), ("height", ctypes.c_int), ("xoffset", ctypes.c_int),
                ("format", ctypes.c_int), ("data", ctypes.c_void_p), ("byte_order", ctypes.c_int),
                ("bitmap_unit", ctypes.c_int), ("bitmap_bit_order", ctypes.c_int), ("bitmap_pad", ctypes.c_int),
                ("depth", ctypes.c_int), ("bytes_per_line", ctypes.c_int), ("bits_per_pixel", ctypes.c_int)]


class _VisualHead(ctypes.Structure):  # the leading fields of Xlib's Visual
    _fields_ = [("ext_data", ctypes.c_void_p), ("visualid", ctypes.c_ulong), ("c_class", ctypes.c_int),
                ("red_mask", ctypes.c_ulong), ("green_mask", ctypes.c_ulong), ("blue_mask", ctypes.c_ulong)]


class _WindowAttributesHead(ctypes.Structure):  # the leading fields of XWindowAttributes (followed by more)
    _fields_ = [("x", ctypes.c_int), ("y", ctypes.c_int), ("width", ctypes.c_int), ("height", ctypes.c_int),
                ("border_width", ctypes.c_int), ("depth", ctypes.c_int), ("visual", ctypes.c_void_p),
                ("padding", ctypes.c_char * 256)]


def _libraries() -> tuple[Any, Any, Any] | None:
    names = [ctypes.util.find_library(n) for n in ("X11", "Xext", "c")]
    if None in names:
        return None
    xlib, xext, libc = (ctypes.CDLL(n) for n in names)
    xlib.XOpenDisplay.restype = ctypes.c_void_p
    xlib.XOpenDisplay.argtypes = [ctypes.c_char_p]
    xlib.XGetWindowAttributes.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_void_p]
    xlib.XCreateGC.restype = ctypes.c_void_p
    xlib.XCreateGC.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_void_p]
    xlib.XFreeGC.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    xlib.XSync.argtypes = [ctypes.c_void_p, ctypes.c_int]
    xlib.XCloseDisplay.argtypes = [ctypes.c_void_p]
    xlib.XSetErrorHandler.restype = ctypes.c_void_p
    xlib.XSetErrorHandler.argtypes = [ctypes.c_void_p]
    xext.XShmQueryExtension.argtypes = [ctypes.c_void_p]
    xext.XShmCreateImage.restype = ctypes.POINTER(_XImageHead)
    xext.XShmCreateImage.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_void_p,
                                     ctypes.POINTER(_ShmInfo), ctypes.c_uint, ctypes.c_uint]
    xext.XShmAttach.argtypes = [ctypes.c_void_p, ctypes.POINTER(_ShmInfo)]
    xext.XShmDetach.argtypes = [ctypes.c_void_p, ctypes.POINTER(_ShmInfo)]
    xext.XShmPutImage.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_void_p, ctypes.POINTER(_XImageHead),
                                  ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_uint,
                                  ctypes.c_uint, ctypes.c_int]
    libc.shmget.argtypes = [ctypes.c_int, ctypes.c_size_t, ctypes.c_int]
    libc.shmat.restype = ctypes.c_void_p
    libc.shmat.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_int]
    libc.shmdt.argtypes = [ctypes.c_void_p]
    libc.shmctl.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_void_p]
    return xlib, xext, libc


class Overlay:
    """A picture to blend over the frame: ``rgba`` (h, w, 4) uint8, straight alpha, top row first, its top left
    corner at window pixel (x, y) from the top left (clipped to the window)."""

    def __init__(self, x: int, y: int, rgba: np.ndarray):
        self.x, self.y = int(x), int(y)
        self.rgba = np.asarray(rgba)
        alpha = self.rgba[..., 3:].astype(np.float32) / 255.0
        self._source = self.rgba[..., 2::-1].astype(np.float32) * alpha  # premultiplied, in the window's B, G, R
        self._keep = 1.0 - alpha

    def blend(self, bgrx: np.ndarray) -> None:
        """``bgrx`` (H, W, 4) uint8 in the window's byte order, blended in place (source over, rounded)."""
        height, width = bgrx.shape[:2]
        x0, y0 = max(self.x, 0), max(self.y, 0)
        x1, y1 = min(self.x + self.rgba.shape[1], width), min(self.y + self.rgba.shape[0], height)
        if x0 >= x1 or y0 >= y1:
            return
        inside = np.s_[y0 - self.y : y1 - self.y, x0 - self.x : x1 - self.x]
        target = bgrx[y0:y1, x0:x1, :3]
        mixed = target.astype(np.float32)
        mixed *= self._keep[inside]
        mixed += self._source[inside]
        np.rint(mixed, out=mixed)
        target[...] = mixed


class XPresenter:
    """Puts RGBA images into the X window ``window`` (an XID) of display ``display_name`` (module docstring)."""

    def __init__(self, libraries, display, window: int, visual, depth: int):
        self._xlib, self._xext, self._libc = libraries
        self._display, self._window, self._visual, self._depth = display, window, visual, depth
        self._gc = self._xlib.XCreateGC(display, window, 0, None)
        self._size: tuple[int, int] | None = None
        self._image: Any = None
        self._shm = _ShmInfo()
        self.pixels: np.ndarray | None = None  # (H, W) uint32 view of the shared image: 0x00RRGGBB

    @classmethod
    def open(cls, window: int, display_name: str | None = None) -> XPresenter | None:
        """A presenter for ``window``, or None where MIT-SHM or the visual does not allow it."""
        libraries = _libraries()
        if libraries is None or not window:
            return None
        xlib, xext, _ = libraries
        name = display_name if display_name is not None else os.environ.get("DISPLAY", "")
        if not name.startswith((":", "unix:")):  # shared memory needs the X server on this machine
            return None
        display = xlib.XOpenDisplay(name.encode())
        if not display:
            return None
        attributes = _WindowAttributesHead()
        ok = xext.XShmQueryExtension(display) and xlib.XGetWindowAttributes(display, window, ctypes.byref(attributes))
        if ok and attributes.depth in (24, 32) and attributes.visual:
            visual = _VisualHead.from_address(attributes.visual)
            if (visual.red_mask, visual.green_mask, visual.blue_mask) == (0xFF0000, 0xFF00, 0xFF):
                return cls(libraries, display, window, attributes.visual, attributes.depth)
        xlib.XCloseDisplay(display)
        return None

    def _allocate(self, width: int, height: int) -> bool:
        self._free_image()
        shm = self._shm = _ShmInfo()
        image = self._xext.XShmCreateImage(self._display, self._visual, self._depth, _Z_PIXMAP, None,
                                           ctypes.byref(shm), width, height)
        if not image or image.contents.bits_per_pixel != 32 or image.contents.bytes_per_line != 4 * width:
            return False
        size = 4 * width * height
        shm.shmid = self._libc.shmget(_IPC_PRIVATE, size, _IPC_CREAT | 0o600)
        if shm.shmid < 0:
            return False
        address = self._libc.shmat(shm.shmid, None, 0)
        if address in (None, ctypes.c_void_p(-1).value):
            self._libc.shmctl(shm.shmid, _IPC_RMID, None)
            return False
        shm.shmaddr = address
        shm.readOnly = 0
        image.contents.data = address
        failed: list[int] = []
        handler = _ERROR_HANDLER(lambda display, event: failed.append(1) or 0)  # Xlib's own would exit
        previous = self._xlib.XSetErrorHandler(ctypes.cast(handler, ctypes.c_void_p))
        attached = self._xext.XShmAttach(self._display, ctypes.byref(shm))
        self._xlib.XSync(self._display, 0)  # the server's answer (BadAccess where it cannot map the segment)
        self._xlib.XSetErrorHandler(previous)
        self._libc.shmctl(shm.shmid, _IPC_RMID, None)  # freed once both sides detach
        if not attached or failed:
            self._libc.shmdt(ctypes.c_void_p(address))
            return False
        self._image, self._size = image, (width, height)
        buffer = (ctypes.c_uint32 * (width * height)).from_address(address)
        self.pixels = np.frombuffer(buffer, dtype=np.uint32).reshape(height, width)
        return True

    def show(self, image: np.ndarray, overlays: Sequence[Overlay] = (), size: tuple[int, int] | None = None) -> bool:
        """Fill the window with ``image`` ((h, w, 4) uint8 RGBA, top row first) and the ``overlays`` blended over it;
        False when no shared image could be made (the caller draws another way). ``size`` (W, H), the window's, is
        the image's own by default; an image smaller than that is enlarged to it, each pixel repeated (nearest)."""
        rows, columns = image.shape[:2]
        width, height = size or (columns, rows)
        if self._size != (width, height) and not self._allocate(width, height):
            return False
        rgba = np.ascontiguousarray(image).view(np.uint32).reshape(rows, columns)  # 0xAABBGGRR little-endian
        if (columns, rows) == (width, height):
            np.right_shift(rgba.byteswap(), 8, out=self.pixels)  # 0xRRGGBBAA -> 0x00RRGGBB
        else:  # convert the small picture, then repeat its pixels: row i of the window shows row i * rows // height
            xrgb = np.right_shift(rgba.byteswap(), 8)
            np.take(xrgb[np.arange(height) * rows // height], np.arange(width) * columns // width, axis=1,
                    out=self.pixels)
        bgrx = self.pixels.view(np.uint8).reshape(height, width, 4)
        for overlay in overlays:
            overlay.blend(bgrx)
        self._xext.XShmPutImage(self._display, self._window, self._gc, self._image, 0, 0, 0, 0, width, height, 0)
        self._xlib.XSync(self._display, 0)  # the server has read the segment before the next frame overwrites it
        return True

    def _free_image(self) -> None:
        if self._image is not None:
            self._xext.XShmDetach(self._display, ctypes.byref(self._shm))
            self._xlib.XSync(self._display, 0)
            self.pixels = None
            self._libc.shmdt(ctypes.c_void_p(self._shm.shmaddr))
            self._image = None  # the XImage struct itself is left to the process (XDestroyImage would free data)
            self._size = None

    def close(self) -> None:
        """Detach the shared image and close the connection (idempotent)."""
        if self._display:
            self._free_image()
            self._xlib.XFreeGC(self._display, self._gc)
            self._xlib.XCloseDisplay(self._display)
            self._display = None
