"""The desktop window of ``toonprep view`` and ``toonprep paint``: the preview's own GLSL, live.

Every frame is drawn by :class:`toonprep.preview.renderer.Renderer` (the programs of ``shaders/``, unchanged, on
its EGL context) and shown in a VTK window as the renderer's full-window background texture, texel for pixel
(nearest filtering, texture size = window size). So the window shows exactly what ``toonprep preview`` writes for
the same settings; :meth:`ToonWindow.preview_command` is that command line. VTK gives the X window, its event loop
and the text overlays (HUD, panel labels); VTK's own interactor style is replaced (:class:`vtkInteractorStyleUser`,
its letter keys swallowed), so every key does only what :data:`VIEW_KEYS` says.

Panels: one model fills the window; with two, the window is split in two panels of half its width, drawn with one
camera framing both (as ``preview --compare``), so orbiting turns both.

Drag frames (a mouse button held): drawn without MSAA (llvmpipe's MSAA costs per triangle) by
``Renderer.render(direct=True)`` (an sRGB8 target the GL encodes: within one level of the still path), pipelined
(the renderer's thread draws the next frame while this one shows the last, :meth:`ToonWindow._render_drag`) and put
into the X window through shared memory with the HUD as VTK last drew it blended over them
(:mod:`toonprep.xpresent`; through VTK where that cannot be done). When a drag's frames took over 1.5 times
:data:`DRAG_FRAME_BUDGET`, later drags render half the pixels a side, shown the same way with each pixel repeated
(blocks of 2 x 2). On release the still frame follows, through VTK, as ``toonprep preview`` renders it.

A display that goes away: before the window is open (VTK then falls back to an offscreen window, or the X
connection the window opens for VTK fails), the constructor raises :class:`ToonprepError`; once it is open (Xlib's
I/O error), the process ends with the CLI's one line ``toonprep: error: ...`` and exit status 2
(:meth:`ToonWindow._display_lost`; paint's autosave stays).

Mouse: left drag orbits, shift + left (or middle) drag pans, right drag or the wheel zooms, ctrl + left drag turns
the light direction. :class:`toonprep.paint.window.PaintWindow` adds the brush on top (paint = view + brush).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import dataclasses
import math
import os
import shlex
import sys
import textwrap
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from toonprep.errors import ToonprepError, require
from toonprep.preview.camera import Camera, orbit_camera, union_sphere
from toonprep.preview.renderer import Renderer, RenderOptions
from toonprep.preview.scene import Pose, draw_items

#: Keys of the view window (X KeySym names, as VTK reports them) and what they do. Upper case = with shift.
VIEW_KEYS = {
    "b": "bands + 1", "B": "bands - 1", "a": "ambient + 0.02", "A": "ambient - 0.02",
    "w": "outline width + 0.5", "W": "outline width - 0.5",
    "u": "hull outline on/off", "g": "geometry outline on/off", "x": "screen outline on/off",
    "e": "specular on/off", "m": "rim on/off", "t": "ramp on/off", "f": "style: toon / hatching / dither",
    "o": "outline source: baked channel / lighting normals",
    "v": "next animation", "p": "play/pause", "Left": "time - 1/30 s", "Right": "time + 1/30 s",
    "Up": "next morph target", "Down": "previous morph target", "Prior": "morph weight + 0.1",
    "Next": "morph weight - 0.1",
    "l": "light from the camera", "r": "start view", "h": "HUD on/off", "F12": "screenshot",
    "q": "close", "Escape": "close",
}
#: Seconds a drag frame may take: when a drag's frames took more than 1.5 times this (median), the next drags
#: render half the pixels a side.
DRAG_FRAME_BUDGET = 1.0 / 20.0
_MOUSE_HELP = "drag: orbit   shift+drag: pan   right drag/wheel: zoom   ctrl+drag: light"
_TIME_STEP = 1.0 / 30.0
_STYLES = ("toon", "hatching", "dither")  # the order f cycles them (toonprep.preview.styles.STYLES)


def _x11() -> bool:
    """Whether windows here are X11 windows (Linux and the BSDs)."""
    return sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd"))


def _xlib() -> Any:
    """libX11 (the one VTK loads too: handlers set here are the process's), or None where it is not found."""
    global _XLIB
    if _XLIB is None:
        library = ctypes.util.find_library("X11")
        if library is None:
            return None
        xlib = ctypes.CDLL(library)
        xlib.XOpenDisplay.restype = ctypes.c_void_p
        xlib.XOpenDisplay.argtypes = [ctypes.c_char_p]
        xlib.XCloseDisplay.argtypes = [ctypes.c_void_p]
        xlib.XSetIOErrorHandler.restype = ctypes.c_void_p
        xlib.XSetIOErrorHandler.argtypes = [ctypes.c_void_p]
        _XLIB = xlib
    return _XLIB


_XLIB: Any = None
_IO_ERROR_HANDLER = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p)
_io_handler: Any = None  # the installed handler (ctypes frees a callback nobody holds)


def display_problem() -> str | None:
    """Why no window can open here, or None: DISPLAY unset, or an X display that does not answer (XOpenDisplay)."""
    if not _x11():
        return None
    display = os.environ.get("DISPLAY")
    if not display:
        return "there is no display (DISPLAY is not set)"
    xlib = _xlib()
    if xlib is None:
        return None  # VTK will say more; nothing to probe with
    handle = xlib.XOpenDisplay(display.encode())
    if not handle:
        return f"the display {display!r} cannot be reached"
    xlib.XCloseDisplay(handle)
    return None


def _on_lost_display(callback: Callable[[], None] | None) -> None:
    """Make ``callback`` Xlib's I/O error handler (the X server ended or closed the connection), for every display
    connection of the process; None gives Xlib's default back. Xlib ends the process when the handler returns."""
    global _io_handler
    xlib = _xlib() if _x11() else None
    if xlib is None:
        return
    _io_handler = None if callback is None else _IO_ERROR_HANDLER(lambda display: callback() or 0)
    xlib.XSetIOErrorHandler(None if _io_handler is None else ctypes.cast(_io_handler, ctypes.c_void_p))


@dataclass
class Panel:
    """One model of the window: where it came from, its document, the uploaded scene and its label."""

    label: str
    doc: Any
    path: Path | None = None
    mtime: float | None = None
    scene: Any = None
    notes: list[str] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)  # outline source of each drawn primitive


@dataclass
class ViewState:
    """What the window shows besides the render options: camera (preview's azimuth/elevation/distance, plus a pan
    offset of the target), outline source, ramps, pose and morph weights."""

    azimuth: float = 30.0
    elevation: float = 20.0
    distance: float | None = None
    fov: float = 35.0
    pan: tuple[float, float, float] = (0.0, 0.0, 0.0)
    outline_source: str = "auto"
    embedded_ramps: bool = False
    animation: int | None = None
    time: float = 0.0
    playing: bool = False
    morph: dict[int, list[float]] = field(default_factory=dict)  # node -> weights (view only; never saved)


class ToonWindow:
    """A window showing ``panels`` (one or two) toon-shaded with ``options`` (``options.size`` is the window size).

    ``state`` starts the camera and the switches; ``ramp_file`` and ``tam_file`` are the ``--ramp FILE`` and
    ``--tam FILE`` of the command line (so the preview command can name them); ``screenshot_dir`` is where F12
    writes ``NAME.view-N.png``; ``watch`` reloads a panel whose file changed on disk (camera kept);
    ``on_display_lost`` returns a note for the error line when the display goes away (paint: where its strokes are).
    Call :meth:`run` to show it until it is closed.
    """

    title = "toonprep view"

    def __init__(self, panels: Sequence[Panel], options: RenderOptions, state: ViewState | None = None, *,
                 ramp_file: str | None = None, tam_file: str | None = None, watch: bool = False,
                 screenshot_dir: Path | None = None,
                 show_hud: bool = True, echo=print, on_display_lost: Callable[[], str] | None = None):
        require(1 <= len(panels) <= 2, "the window shows one or two models")
        self.panels = list(panels)
        self.options = dataclasses.replace(options)
        self.state = state or ViewState()
        self.start_state = dataclasses.replace(self.state)
        self._ramp = options.ramp
        self._ramp_file = ramp_file
        self._tam_file = tam_file
        self._watch = watch
        self._screenshot_dir = screenshot_dir
        self._show_hud = show_hud
        self._echo = echo
        self._on_display_lost = on_display_lost
        self._message = ""
        self.screenshots: list[str] = []  # what F12 wrote
        self._morph_target = 0
        self._drag: tuple[str, int, int] | None = None
        self._dirty = True
        self._fast = False
        self._last_poll = 0.0
        self._last_tick = time.perf_counter()
        self.frames = 0
        self.direct_frames = 0  # drag frames shown through X shared memory (the others through VTK)
        self._drag_scale = 1.0  # drag frames' fraction of the window's pixels a side
        self.auto_drag_scale = True  # drop to half when full-size drag frames turn out slower than the budget
        self._drag_times: list[float] = []  # seconds from submitting each drag frame to having it (this drag)
        self._pending: Any = None  # the drag frame the renderer's thread is drawing (a Future)
        self._pending_since = 0.0
        self._presenter: Any = None  # the XPresenter of drag frames, False where there is none
        self._overlays: list = []
        self._gl = ThreadPoolExecutor(1, thread_name_prefix="toonprep-gl")
        self.renderer: Renderer = self.on_gl(Renderer)
        try:
            for panel in self.panels:
                self._upload(panel)
            self._frame_sphere()
            self._open(options.size)
        except BaseException:
            _on_lost_display(None)
            self._gl.shutdown()  # the scenes go with the renderer's context
            raise

    # ------------------------------------------------------------------------------------------------ scenes
    def _pose(self) -> Pose | None:
        return None if self.state.animation is None else Pose(self.state.animation, self.state.time)

    def draw_items(self, panel: Panel) -> list:
        """The draw items of a panel for the current state (paint overrides this to draw its session)."""
        doc = panel.doc
        saved = {n: doc.json["nodes"][n].get("weights") for n in self.state.morph}
        try:
            for node, weights in self.state.morph.items():
                doc.json["nodes"][node]["weights"] = list(weights)
            items = draw_items(doc, self.state.outline_source, self.state.embedded_ramps, self._pose())
        finally:
            for node, weights in saved.items():
                if weights is None:
                    doc.json["nodes"][node].pop("weights", None)
                else:
                    doc.json["nodes"][node]["weights"] = weights
        panel.notes = items.notes
        panel.sources = [row["outline_normal"] for row in items.rows]
        return items.items

    def on_gl(self, function: Callable, *args: Any) -> Any:
        """Run ``function(*args)`` on the renderer's thread and return its result.

        The renderer's EGL context lives on a thread of its own: made current on the thread that also holds VTK's
        GLX context, Mesa draws garbage (both APIs share the thread's GL dispatch).
        """
        return self._gl.submit(function, *args).result()

    def _upload(self, panel: Panel) -> None:
        scene = self.on_gl(self.renderer.upload, self.draw_items(panel))
        if panel.scene is not None:
            self.on_gl(panel.scene.release)
        panel.scene = scene

    def rebuild(self) -> None:
        """Upload every panel again (outline source, pose, morph weights or the file changed)."""
        for panel in self.panels:
            self._upload(panel)
        self._dirty = True

    def _frame_sphere(self) -> None:
        self.center, self.radius = union_sphere((p.scene.center, p.scene.radius) for p in self.panels)

    # ------------------------------------------------------------------------------------------------ camera
    @property
    def panel_size(self) -> tuple[int, int]:
        width, height = self.options.size
        return max(width // len(self.panels), 1), height

    def camera(self) -> Camera:
        """The camera of every panel now (preview's orbit camera around the scene centre plus the pan)."""
        width, height = self.panel_size
        s = self.state
        base = orbit_camera(self.center, self.radius, s.azimuth, s.elevation, s.distance, width / height, s.fov)
        if not any(s.pan):
            return base
        shift = np.asarray(s.pan)
        return dataclasses.replace(base, eye=tuple(np.add(base.eye, shift)), target=tuple(np.add(base.target, shift)))

    def distance(self) -> float:
        """The camera distance now (the auto-framed one when none was set)."""
        camera = self.camera()
        return float(np.linalg.norm(np.subtract(camera.eye, camera.target)))

    # ------------------------------------------------------------------------------------------------ pictures
    def frame(self, fast: bool = False, scale: float = 1.0) -> np.ndarray:
        """The window's picture without overlays: (H, W, 4) uint8 sRGB, panels side by side (``fast``: a drag frame,
        no MSAA, drawn by ``Renderer.render(direct=True)``).

        ``scale`` < 1 renders that fraction of the window's pixels a side (outline widths in pixels scaled alike), for
        the drag frames of a slow machine; the window stretches it. 1 is the picture ``preview_command`` renders.
        """
        return self.on_gl(self.frame_job(fast, scale))

    def frame_job(self, fast: bool = False, scale: float = 1.0) -> Callable[[], np.ndarray]:
        """:meth:`frame` as a function for the renderer's thread: the camera, options and scenes are taken now."""
        width, height = self.panel_size
        options = dataclasses.replace(self.options, size=(max(int(width * scale), 1), max(int(height * scale), 1)))
        if fast:
            options = dataclasses.replace(options, samples=0)
        if scale != 1.0:
            options = dataclasses.replace(options, silhouette_width=options.silhouette_width * scale,
                                          outline_width=options.outline_width * (
                                              scale if options.outline_width_space == "screen" else 1.0))
        camera, scenes, size, renderer = self.camera(), [p.scene for p in self.panels], self.options.size, self.renderer

        def draw() -> np.ndarray:
            pictures = [renderer.render(scene, camera, options, direct=fast) for scene in scenes]
            image = pictures[0] if len(pictures) == 1 else np.concatenate(pictures, axis=1)
            if scale != 1.0:
                return image
            if image.shape[1] != size[0]:  # an odd width split in two: the last column repeats
                image = np.concatenate([image, image[:, -1:]], axis=1)
            return image[: size[1], : size[0]]

        return draw

    def preview_command(self) -> str:
        """The ``toonprep preview`` command line that renders the current picture (without overlays)."""
        s, o = self.state, self.options
        width, height = self.panel_size
        first = self.panels[0]
        words = ["toonprep", "preview", str(first.path or first.label)]
        if len(self.panels) == 2:
            words += ["--compare", str(self.panels[1].path or self.panels[1].label)]
        words += ["--size", f"{width}x{height}",
                  "--camera", f"{_num(s.azimuth)},{_num(s.elevation)},{_num(self.distance())}", "--fov", _num(s.fov),
                  "--light", ",".join(_num(v) for v in o.light_direction), "--bands", str(o.bands),
                  "--ambient", _num(o.ambient), "--outline", ",".join(o.outlines) or "none",
                  "--outline-width", _num(o.outline_width), "--background", _hex(o.background),
                  "--samples", str(self.renderer.samples_for(self.panels[0].scene, dataclasses.replace(
                      o, size=(width, height))))]
        if o.specular:
            words.append("--spec")
        if o.rim:
            words.append("--rim")
        if s.outline_source != "auto":
            words += ["--outline-source", s.outline_source]
        if o.ramp is not None and self._ramp_file:
            words += ["--ramp", self._ramp_file]
        elif s.embedded_ramps:
            words += ["--ramp", "embedded"]
        if s.animation is not None:
            words += ["--pose", f"{s.animation}:{_num(s.time)}"]
        words += self._style_words()
        command = " ".join(shlex.quote(w) for w in words)
        if any(s.pan):
            command += "   # panned: preview frames the scene centre"
        center, radius = union_sphere((p.scene.center, p.scene.radius) for p in self.panels)
        if not (np.allclose(center, self.center, rtol=0, atol=1e-6 * radius) and abs(radius - self.radius) <= 1e-6 *
                radius):
            command += "   # reloaded: the window keeps the camera that framed the file as first opened"
        if s.morph:
            command += "   # morph weights changed in the window"
        return command

    def _style_words(self) -> list[str]:
        """``--style`` and the options of the style shown (those left at preview's default omitted)."""
        o, defaults = self.options, RenderOptions()
        if o.style == "toon":
            return []
        words = ["--style", o.style]
        if o.style == "hatching":
            if o.hatching is not None and self._tam_file:
                words += ["--tam", self._tam_file]
            if o.hatch_uv_scale is not None:
                words += ["--hatch-uv", _num(o.hatch_uv_scale)]
            elif o.hatch_tile_pixels != defaults.hatch_tile_pixels:
                words += ["--hatch-scale", _num(o.hatch_tile_pixels)]
        elif o.dither != defaults.dither:
            words += ["--dither", o.dither]
        words += ["--ink-color", _hex((*o.ink_color, 1.0))]  # (always: the library's default is not the CLI's)
        if o.style == "dither":
            words += ["--paper-color", _hex((*o.paper_color, 1.0))]
        return words

    # ------------------------------------------------------------------------------------------------ the window
    def _open(self, size: tuple[int, int]) -> None:
        import vtkmodules.vtkInteractionStyle  # noqa: F401  (registers the interactor styles)
        import vtkmodules.vtkRenderingFreeType  # noqa: F401  (text)
        import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (the OpenGL window)
        from vtkmodules.vtkCommonCore import vtkLogger
        from vtkmodules.vtkCommonDataModel import vtkImageData
        from vtkmodules.vtkInteractionStyle import vtkInteractorStyleUser
        from vtkmodules.vtkRenderingCore import (
            vtkRenderer,
            vtkRenderWindow,
            vtkRenderWindowInteractor,
            vtkTextActor,
            vtkTexture,
        )

        self._vtk_image = vtkImageData()
        self._texture = vtkTexture()
        self._texture.InterpolateOff()
        self._texture.SetInputData(self._vtk_image)
        self._view = vtkRenderer()
        self._view.SetBackgroundTexture(self._texture)
        self._view.TexturedBackgroundOn()
        _on_lost_display(self._display_lost)
        verbosity = vtkLogger.GetCurrentVerbosityCutoff()
        vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)  # no "bad X server connection" line: said below
        try:
            self.window = vtkRenderWindow()  # an offscreen EGL/OSMesa window when no X display answers
        finally:
            vtkLogger.SetStderrVerbosity(verbosity)
        if _x11() and self.window.GetClassName() != "vtkXOpenGLRenderWindow":
            problem = display_problem()
            if problem is None:
                raise ToonprepError(f"VTK made no X window but a {self.window.GetClassName()} (VTK keeps the kind "
                                    "of the first window a process made: one made without a display is offscreen; "
                                    "or VTK was built without X11)")
            raise ToonprepError(self._lost_message("before the window opened") if os.environ.get("DISPLAY") else
                                f"the window cannot open: {problem}")
        if _x11() and _xlib() is not None:  # VTK gets a connection of ours: one it opened on a gone server crashes it
            connection = _xlib().XOpenDisplay(os.environ["DISPLAY"].encode())
            if not connection:
                raise ToonprepError(self._lost_message("before the window opened"))
            self._x_connection = connection  # closed by close(), once VTK's window is finalised
            self.window.SetDisplayId(f"_{connection:016x}_p_void")
        self.window.SetSize(*size)
        self.window.SetWindowName(self.title)
        self.window.AddRenderer(self._view)
        self.window.SetMultiSamples(0)
        self._hud = vtkTextActor()
        self._hud.GetTextProperty().SetFontSize(13)
        self._hud.GetTextProperty().SetColor(0.1, 0.1, 0.12)
        self._hud.GetTextProperty().SetBackgroundColor(1.0, 1.0, 1.0)
        self._hud.GetTextProperty().SetBackgroundOpacity(0.75)
        self._hud.SetPosition(6, 6)
        self._view.AddViewProp(self._hud)
        self._labels = []
        for _ in self.panels:
            label = vtkTextActor()
            label.GetTextProperty().SetFontSize(14)
            label.GetTextProperty().SetColor(0.1, 0.1, 0.12)
            label.GetTextProperty().SetBackgroundColor(1.0, 1.0, 1.0)
            label.GetTextProperty().SetBackgroundOpacity(0.75)
            label.GetTextProperty().SetVerticalJustificationToTop()
            self._view.AddViewProp(label)
            self._labels.append(label)
        self.interactor = vtkRenderWindowInteractor()
        self.interactor.SetRenderWindow(self.window)
        style = vtkInteractorStyleUser()
        for event in ("CharEvent", "KeyPressEvent", "KeyReleaseEvent", "MouseMoveEvent", "LeftButtonPressEvent",
                      "LeftButtonReleaseEvent", "MiddleButtonPressEvent", "MiddleButtonReleaseEvent",
                      "RightButtonPressEvent", "RightButtonReleaseEvent", "MouseWheelForwardEvent",
                      "MouseWheelBackwardEvent", "ExposeEvent", "ConfigureEvent", "TimerEvent"):
            style.AddObserver(event, lambda *_: None)  # VTK's own handling (letter keys, 'q' exits) stays off
        self.interactor.SetInteractorStyle(style)
        self._style = style
        observers = {
            "KeyPressEvent": self._on_key, "MouseMoveEvent": self._on_move,
            "LeftButtonPressEvent": lambda *_: self._on_button("left"),
            "MiddleButtonPressEvent": lambda *_: self._on_button("middle"),
            "RightButtonPressEvent": lambda *_: self._on_button("right"),
            "LeftButtonReleaseEvent": self._on_release, "MiddleButtonReleaseEvent": self._on_release,
            "RightButtonReleaseEvent": self._on_release,
            "MouseWheelForwardEvent": lambda *_: self._zoom(0.9), "MouseWheelBackwardEvent": lambda *_: self._zoom(1.1),
            "TimerEvent": self._on_timer, "ExitEvent": lambda *_: self.close(),
        }
        for event, callback in observers.items():
            self.interactor.AddObserver(event, callback, 1.0)
        self.interactor.Initialize()
        self._closed = False

    def _show(self, image: np.ndarray) -> None:
        """Put ``image`` (H, W, 4 top row first) in the window texture."""
        from vtkmodules.util.numpy_support import numpy_to_vtk

        height, width = image.shape[:2]
        self._pixels = np.ascontiguousarray(image[::-1].reshape(-1, 4))
        array = numpy_to_vtk(self._pixels, deep=False)
        array.SetName("pixels")
        self._vtk_image.SetDimensions(width, height, 1)
        self._vtk_image.GetPointData().SetScalars(array)
        self._vtk_image.Modified()

    def render(self) -> None:
        """Draw the frame and the overlays into the window; while a button is held, :meth:`_render_drag`."""
        width, height = self.window.GetSize()
        if (width, height) != tuple(self.options.size) and width > 0 and height > 0:
            self.options = dataclasses.replace(self.options, size=(width, height))
        if self.interacting():
            self._render_drag()
            return
        if self._pending is not None:  # the drag ended: its last frame is superseded by the still one
            self._pending.result()
            self._pending = None
        if self._drag_times:  # drag frames slower than the budget: the next drags draw half the pixels a side
            if self.auto_drag_scale and float(np.median(self._drag_times)) > 1.5 * DRAG_FRAME_BUDGET:
                self._drag_scale = 0.5
            self._drag_times = []
        self._dirty = False
        self._present(self.frame())
        self._update_overlays()
        self.window.Render()
        if self._presenter is not False:
            self._capture_overlays()

    def _render_drag(self) -> None:
        """A drag frame, pipelined: the renderer's thread draws the next frame (for the camera now) while this
        thread shows the one it finished (:meth:`_present_direct`, else through VTK), so the two overlap. The HUD
        stays as it was (VTK rasterises text anew when it changes)."""
        image = None
        if self._pending is not None:
            image = self._pending.result()
            self._drag_times.append(time.perf_counter() - self._pending_since)
            self._pending = None
        if self._dirty:
            self._dirty = False
            self._pending = self._gl.submit(self.frame_job(True, self._drag_scale))
            self._pending_since = time.perf_counter()
        if image is not None and not self._present_direct(image):
            self._present(image)
            self.window.Render()

    def _present_direct(self, image: np.ndarray) -> bool:
        """Show a drag frame (the window's size, or smaller: enlarged to it) straight through X shared memory, with
        the overlays VTK drew on the last still frame blended over it (:mod:`toonprep.xpresent`); False where that
        cannot be done."""
        if self._presenter is None:
            from toonprep.xpresent import XPresenter

            self._presenter = XPresenter.open(_window_id(self.window)) or False
        size = tuple(self.window.GetSize())
        if not self._presenter or image.shape[1] > size[0] or image.shape[0] > size[1]:
            return False
        if not self._presenter.show(image, self._overlays, size):  # a half-size frame: each pixel 2 x 2
            self._presenter = False
            return False
        self.frames += 1
        self.direct_frames += 1
        return True

    def _capture_overlays(self) -> None:
        """The HUD and labels as VTK drew them (their text textures and screen boxes), for :meth:`_present_direct`."""
        from vtkmodules.util.numpy_support import vtk_to_numpy

        from toonprep.xpresent import Overlay

        self._overlays = []
        height = self.window.GetSize()[1]
        for actor in (self._hud, *self._labels):
            texture = actor.GetTexture() if actor.GetVisibility() else None
            picture = texture.GetInput() if texture is not None else None
            if picture is None or picture.GetPointData().GetScalars() is None:
                continue
            columns, rows, _ = picture.GetDimensions()
            box = [0.0] * 4
            actor.GetBoundingBox(self._view, box)
            x, y = actor.GetPositionCoordinate().GetComputedDisplayValue(self._view)
            width, tall = int(round(box[1] - box[0])) + 1, int(round(box[3] - box[2])) + 1  # inclusive pixel box
            texels = vtk_to_numpy(picture.GetPointData().GetScalars())
            if texels.ndim != 2 or texels.shape[1] != 4 or width <= 0 or tall <= 0:
                continue
            rgba = texels.reshape(rows, columns, 4)[:tall, :width][::-1]  # VTK's rows run bottom up
            left, bottom = x + int(round(box[0])), y + int(round(box[2]))
            self._overlays.append(Overlay(left, height - (bottom + tall), np.ascontiguousarray(rgba)))

    def _present(self, image: np.ndarray) -> None:
        self._texture.SetInterpolate(image.shape[1] != self.options.size[0])
        self._show(image)
        self.frames += 1

    def interacting(self) -> bool:
        """Whether a button is held (frames are drawn fast meanwhile)."""
        return self._drag is not None

    def _update_overlays(self) -> None:
        self._hud.SetVisibility(self._show_hud)
        _set_text(self._hud, self.hud_text())
        width, height = self.panel_size
        for i, (label, panel) in enumerate(zip(self._labels, self.panels, strict=True)):
            label.SetVisibility(self._show_hud)
            _set_text(label, self.panel_label(panel))
            label.SetPosition(i * width + 6, height - 6)

    def panel_label(self, panel: Panel) -> str:
        """The label of a panel: file and outline source (as preview --compare labels its panels)."""
        from toonprep.preview.views import panel_label

        return panel_label(panel.label, [{"outline_normal": source} for source in panel.sources])

    def hud_text(self) -> str:
        """The HUD: the settings, the equivalent preview command line, the keys."""
        o, s = self.options, self.state
        switches = [f"style {o.style}", f"outline {'+'.join(o.outlines) or 'none'}", f"width {o.outline_width:g}",
                    f"source {'lighting normals' if s.outline_source == 'normal' else 'baked'}",
                    f"bands {o.bands}", f"ambient {o.ambient:.2f}", f"spec {'on' if o.specular else 'off'}",
                    f"rim {'on' if o.rim else 'off'}",
                    f"ramp {'on' if o.ramp is not None or s.embedded_ramps else 'off'}",
                    "light " + ",".join(f"{v:.2f}" for v in _unit(o.light_direction))]
        lines = ["   ".join(switches)]
        if s.animation is not None:
            lines.append(f"animation {s.animation}  t {s.time:.3f} s  {'playing' if s.playing else 'paused'}")
        if s.morph:
            lines.append("morph " + "  ".join(f"node {n}: " + ",".join(f"{w:.2f}" for w in ws)
                                              for n, ws in s.morph.items()))
        lines += self.extra_hud_lines()
        lines.append(self.preview_command())
        if self._message:
            lines.append(self._message)
        lines.append(_MOUSE_HELP + "   " + "  ".join(f"{k} {v}" for k, v in VIEW_KEYS.items()
                                                      if k in ("b", "w", "u", "o", "f", "p", "h", "F12", "q")) + " ...")
        columns = max(int(self.options.size[0] / 7.5), 40)  # about 7.5 pixels a character at font size 13
        return "\n".join(textwrap.fill(line, columns, break_on_hyphens=False, subsequent_indent="  ")
                         for line in lines)

    def extra_hud_lines(self) -> list[str]:
        """More HUD lines (paint's brush and status)."""
        return []

    def run(self) -> None:
        """Show the window until it is closed (q, Esc or the window manager)."""
        self.render()
        self.interactor.CreateRepeatingTimer(15)
        self._looping = True
        try:
            self.interactor.Start()
        finally:
            self._looping = False
        self.close()

    def close(self) -> None:
        """Close the window, its X connection and free the scenes (idempotent).

        Called inside :meth:`run`'s event loop (q, Esc, the window manager) it only ends the loop (VTK's loop still
        reads the connection when the callback returns); :meth:`run` closes the window once ``Start`` has returned.
        The order: VTK's window is finalised (it drops the connection), then the interactor leaves VTK's set of
        open interactors, whose connections every later VTK loop of the process polls, then the connection is
        closed, Xlib's I/O error handler still ours (a display gone by then is still the one line and exit 2)."""
        if getattr(self, "_closed", True):
            return
        if getattr(self, "_looping", False):
            self.interactor.TerminateApp()
            return
        self._closed = True
        self.on_close()
        if self._pending is not None:
            self._pending.result()
            self._pending = None
        if self._presenter:
            self._presenter.close()
        self._presenter = False
        self.interactor.RemoveAllObservers()  # they hold this window (a cycle the collector cannot see through VTK)
        self.interactor.TerminateApp()  # (nothing after the loop: it was terminated)
        self.window.Finalize()  # VTK's window lets go of the connection (its display id is None now) ...
        self.interactor.ProcessEvents()  # ... and so the interactor leaves the set every later VTK loop polls
        connection, self._x_connection = getattr(self, "_x_connection", None), None
        if connection:
            _xlib().XCloseDisplay(connection)
        _on_lost_display(None)
        for panel in self.panels:
            if panel.scene is not None:
                self.on_gl(panel.scene.release)
                panel.scene = None
        self._gl.shutdown()

    def on_close(self) -> None:
        """Called once when the window closes (paint saves here)."""

    def _lost_message(self, when: str) -> str:
        """The error line of a display that went away ``when``, with the ``on_display_lost`` note."""
        message = f"the display {os.environ.get('DISPLAY', '')!r} went away {when}"
        note = self._on_display_lost() if self._on_display_lost is not None else ""
        return f"{message}; {note}" if note else message

    def _display_lost(self) -> None:
        """Xlib's I/O error handler while the window is open: the X server ended or closed the connection. Xlib ends
        the process when this returns, and an exception cannot cross its C frames to the CLI, so this writes the
        CLI's one line and ends the process with exit status 2 itself. Nothing else runs (paint saves nothing: its
        autosave holds the finished strokes)."""
        try:
            message = self._lost_message("while the window was open")
            sys.stdout.flush()
        except BaseException as err:  # still one line and exit 2
            message = f"the display went away while the window was open ({err})"
        print(f"toonprep: error: {message}", file=sys.stderr, flush=True)
        os._exit(2)

    def screenshot(self) -> Path:
        """F12: the current picture (no overlays) as a PNG next to the first model; prints its preview command."""
        from toonprep.gltf import write_atomic
        from toonprep.preview.images import encode_png

        first = self.panels[0]
        folder = self._screenshot_dir or (first.path.parent if first.path is not None else Path.cwd())
        stem = first.path.stem if first.path is not None else "view"
        target = Path(folder) / f"{stem}.view-{len(self.screenshots) + 1}.png"
        write_atomic(target, encode_png(self.frame()))
        self.screenshots.append(str(target))
        self._echo(f"{target}\n  {self.preview_command()}")
        return target

    # ------------------------------------------------------------------------------------------------ events
    def _on_timer(self, *_: Any) -> None:
        now = time.perf_counter()
        step, self._last_tick = now - self._last_tick, now
        s = self.state
        if s.playing and s.animation is not None:
            s.time = (s.time + step) % max(self._animation_length(), 1e-6)
            self.rebuild()
            self._frame_sphere()
        if self._watch and now - self._last_poll > 0.5:
            self._last_poll = now
            self._poll_files()
        if self._dirty or self._pending is not None:
            self.render()

    def _poll_files(self) -> None:
        for panel in self.panels:
            if panel.path is None:
                continue
            try:
                mtime = panel.path.stat().st_mtime
            except OSError:
                continue
            if panel.mtime is not None and mtime != panel.mtime:
                self.reload(panel)
            panel.mtime = mtime

    def reload(self, panel: Panel) -> None:
        """Read a panel's file again and show it with the same camera; a bad file leaves the old one shown."""
        from toonprep.gltf import load

        try:
            panel.doc = load(panel.path)
            self._upload(panel)
            self._message = f"reloaded {panel.path.name}"
        except ToonprepError as err:
            self._message = f"not reloaded: {err}"
        self._dirty = True

    def _modifiers(self) -> tuple[bool, bool]:
        return bool(self.interactor.GetShiftKey()), bool(self.interactor.GetControlKey())

    def _on_button(self, button: str) -> None:
        x, y = self.interactor.GetEventPosition()
        shift, control = self._modifiers()
        if button == "left" and self.press(x, y, shift, control):
            return
        mode = {"middle": "pan", "right": "zoom"}.get(button) or ("light" if control else "pan" if shift else "orbit")
        self._drag = (mode, x, y)

    def press(self, x: int, y: int, shift: bool, control: bool) -> bool:
        """A left press at window pixel (x, y), origin bottom left: True when the subclass takes it (paint)."""
        return False

    def _on_move(self, *_: Any) -> None:
        x, y = self.interactor.GetEventPosition()
        if self._drag is None:
            self.hover(x, y)
            return
        mode, x0, y0 = self._drag
        dx, dy = x - x0, y - y0
        self._drag = (mode, x, y)
        self.drag(mode, dx, dy)

    def drag(self, mode: str, dx: float, dy: float) -> None:
        """Pointer moved by (dx, dy) pixels (y up) with ``mode`` in orbit/pan/zoom/light (or paint's)."""
        s = self.state
        if mode == "orbit":
            s.azimuth = (s.azimuth - 0.4 * dx) % 360.0
            s.elevation = float(np.clip(s.elevation - 0.4 * dy, -89.0, 89.0))
        elif mode == "pan":
            camera = self.camera()
            forward = _unit(np.subtract(camera.target, camera.eye))
            right = _unit(np.cross(forward, camera.up))
            up = np.cross(right, forward)
            scale = 2.0 * self.distance() * math.tan(math.radians(s.fov) / 2.0) / self.panel_size[1]
            s.pan = tuple(np.asarray(s.pan) - scale * (dx * right + dy * up))
        elif mode == "zoom":
            self._zoom(math.exp(-0.01 * dy))
            return
        elif mode == "light":
            camera = self.camera()
            forward = _unit(np.subtract(camera.target, camera.eye))
            right = _unit(np.cross(forward, camera.up))
            up = np.cross(right, forward)
            light = _unit(self.options.light_direction)
            light = _rotate(light, up, math.radians(0.5 * dx))
            light = _rotate(light, right, -math.radians(0.5 * dy))
            self.options.light_direction = tuple(float(v) for v in light)
        self._dirty = True

    def hover(self, x: int, y: int) -> None:
        """Pointer moved with no button held (paint moves its cursor)."""

    def _on_release(self, *_: Any) -> None:
        if self._drag is not None:
            self._drag = None
            self._dirty = True
        self.release()

    def release(self) -> None:
        """A button went up (paint ends its stroke)."""

    def _zoom(self, factor: float) -> None:
        self.state.distance = max(self.distance() * factor, 1e-6)
        self._dirty = True

    def _on_key(self, *_: Any) -> None:
        self.key(self.interactor.GetKeySym() or "")

    def key(self, name: str) -> None:
        """Do what key ``name`` (an X KeySym name) does: :data:`VIEW_KEYS`."""
        o, s = self.options, self.state
        self._message = ""
        outlines = {"u": "hull", "g": "geometry", "x": "screen"}
        if name in ("q", "Escape"):
            self.close()
            return
        if name in ("b", "B"):
            o.bands = max(o.bands + (1 if name == "b" else -1), 0)
        elif name in ("a", "A"):
            o.ambient = float(np.clip(round(o.ambient + (0.02 if name == "a" else -0.02), 2), 0.0, 1.0))
        elif name in ("w", "W"):
            o.outline_width = max(o.outline_width + (0.5 if name == "w" else -0.5), 0.5)
            o.silhouette_width = o.outline_width
        elif name in outlines:
            mode = outlines[name]
            o.outlines = tuple(m for m in ("hull", "geometry", "screen")
                               if (m in o.outlines) != (m == mode))
        elif name == "e":
            o.specular = not o.specular
        elif name == "f":
            o.style = _STYLES[(_STYLES.index(o.style) + 1) % len(_STYLES)]
        elif name == "m":
            o.rim = not o.rim
        elif name == "t":
            if self._ramp is not None:
                o.ramp = None if o.ramp is not None else self._ramp
            else:
                s.embedded_ramps = not s.embedded_ramps
                self.rebuild()
        elif name == "o":
            s.outline_source = "normal" if s.outline_source != "normal" else self.start_state.outline_source
            if s.outline_source == "normal" and self.start_state.outline_source == "normal":
                s.outline_source = "auto"
            self.rebuild()
        elif name in ("v", "p", "Left", "Right"):
            self._animation_key(name)
        elif name in ("Up", "Down", "Prior", "Next"):
            self._morph_key(name)
        elif name == "l":
            camera = self.camera()
            o.light_direction = tuple(float(v) for v in _unit(np.subtract(camera.eye, camera.target)))
        elif name == "r":
            self.state = dataclasses.replace(self.start_state, morph=dict(self.state.morph),
                                             outline_source=s.outline_source, embedded_ramps=s.embedded_ramps,
                                             animation=s.animation, time=s.time, playing=s.playing)
        elif name == "h":
            self._show_hud = not self._show_hud
        elif name == "F12":
            self._message = f"wrote {self.screenshot().name}"
        else:
            if not self.paint_key(name):
                return
        self._dirty = True

    def paint_key(self, name: str) -> bool:
        """Keys the subclass adds; True when ``name`` did something."""
        return False

    # ------------------------------------------------------------------------------------------------ animation
    def _animations(self) -> list:
        return self.panels[0].doc.json.get("animations", [])

    def _animation_length(self) -> float:
        animations = self._animations()
        if self.state.animation is None or not animations:
            return 0.0
        animation = animations[self.state.animation]
        ends = []
        for sampler in animation.get("samplers", []):
            try:
                ends.append(float(np.max(self.panels[0].doc.read_accessor(sampler["input"]))))
            except (KeyError, ValueError, ToonprepError):
                continue
        return max(ends, default=0.0)

    def _animation_key(self, name: str) -> None:
        s, count = self.state, len(self._animations())
        if count == 0:
            self._message = "no animation in this file"
            return
        if name == "v":
            s.animation = 0 if s.animation is None else (s.animation + 1) % count
            s.time = 0.0
        elif name == "p":
            s.animation = 0 if s.animation is None else s.animation
            s.playing = not s.playing
        else:
            s.animation = 0 if s.animation is None else s.animation
            s.time = float(np.clip(s.time + (_TIME_STEP if name == "Right" else -_TIME_STEP), 0.0,
                                   self._animation_length()))
        self.rebuild()
        self._frame_sphere()  # as preview --pose frames the posed model

    def _morph_targets(self) -> list[tuple[int, int, int]]:
        """(node, target index, target count) of every morph target of the first model's scene nodes."""
        gltf = self.panels[0].doc.json
        found = []
        for n, node in enumerate(gltf.get("nodes", [])):
            if "mesh" in node:
                prims = gltf["meshes"][node["mesh"]].get("primitives", [])
                count = max((len(p.get("targets", [])) for p in prims), default=0)
                found += [(n, t, count) for t in range(count)]
        return found

    def _morph_key(self, name: str) -> None:
        targets = self._morph_targets()
        if not targets:
            self._message = "no morph targets in this file"
            return
        if name in ("Up", "Down"):
            self._morph_target = (self._morph_target + (1 if name == "Up" else -1)) % len(targets)
        node, target, count = targets[self._morph_target % len(targets)]
        gltf = self.panels[0].doc.json
        mesh = gltf["meshes"][gltf["nodes"][node]["mesh"]]
        weights = self.state.morph.get(node) or list(gltf["nodes"][node].get("weights", mesh.get("weights",
                                                                                                  [0.0] * count)))
        if name in ("Prior", "Next"):
            weights[target] = float(np.clip(weights[target] + (0.1 if name == "Prior" else -0.1), 0.0, 1.0))
            self.state.morph[node] = weights
            self.rebuild()
        self._message = f"morph target {target} of node {node}: weight {weights[target]:.2f}"


def _window_id(window: Any) -> int:
    """The X window id of a VTK render window (0 when it has none: not X11, or not open)."""
    handle = window.GetGenericWindowId() if hasattr(window, "GetGenericWindowId") else None
    if isinstance(handle, str):  # SWIG's "_<hex>_p_void"
        try:
            return int(handle.split("_")[1], 16)
        except (IndexError, ValueError):
            return 0
    return int(handle or 0)


def _set_text(actor: Any, text: str) -> None:
    """Set a text actor's text only when it changed (VTK rasterises it again on every SetInput)."""
    if actor.GetInput() != text:
        actor.SetInput(text)


def _num(value: float) -> str:
    return f"{float(value):.6g}"


def _hex(rgba: Sequence[float]) -> str:
    digits = "".join(f"{int(round(float(v) * 255)):02x}" for v in rgba)
    return "#" + (digits[:6] if rgba[3] >= 1.0 else digits)


def _unit(vector) -> np.ndarray:
    v = np.asarray(vector, dtype=np.float64)
    length = float(np.linalg.norm(v))
    return v / length if length > 0 else v


def _rotate(vector: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """``vector`` turned by ``angle`` radians about the unit ``axis`` (Rodrigues)."""
    k = _unit(axis)
    return vector * math.cos(angle) + np.cross(k, vector) * math.sin(angle) + k * np.dot(k, vector) * (
        1 - math.cos(angle))
