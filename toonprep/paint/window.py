"""The paint window: :class:`toonprep.window.ToonWindow` (the preview's shaders, live) plus a brush.

The model is drawn from the session (:class:`toonprep.paint.session.PaintSession`): each primitive's draw item (as
``toonprep preview`` builds it, bind pose) with the session's current normals, so the window shows exactly what
the file will hold. A dab rewrites only the GPU normal (or colour) buffer of the primitives it touched.

A left drag that starts on the surface paints one stroke: dabs every quarter radius of surface length
(:func:`toonprep.paint.pick.spaced_points`), so a fast drag leaves no gap; a drag that starts off the surface, or
with shift / ctrl, moves the camera or the light as in ``view``. :data:`PAINT_KEYS` adds to ``view``'s keys.
``c`` shows the mask channel as the vertex colour under the same toon shading (dark purple 0 .. pale blue 1).
After every stroke, undo and redo, ``on_stroke`` is called (the command autosaves the strokes there); closing the
window (``q``, Esc, the window manager) calls ``on_close`` (the command saves there).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from toonprep.errors import ToonprepError
from toonprep.paint.pick import Picker, screen_ray, spaced_points
from toonprep.paint.session import BRUSHES, DIRECTION_MODES, Brush, PaintSession
from toonprep.preview.renderer import DrawItem, RenderOptions
from toonprep.window import Panel, ToonWindow, ViewState

#: Keys the paint window adds to :data:`toonprep.window.VIEW_KEYS` (``l``, ``r``, ``h``, ``q`` as there).
PAINT_KEYS = {
    "1": "brush toward", "2": "brush smooth", "3": "brush flatten", "4": "brush reset", "5": "brush mask",
    "bracketleft": "radius / 1.25", "bracketright": "radius x 1.25",
    "comma": "strength - 0.05", "period": "strength + 0.05",
    "d": "toward: next direction (view, light, axes)", "k": "keep sharp on/off", "i": "mask: value -> 1 - value",
    "c": "show toon shading / the mask channel", "n": "normal lines on/off",
    "z": "undo", "y": "redo", "s": "save", "q": "close (saves changes)",
}
#: The DrawItem field behind each renderer attribute that mask channels can feed.
_ITEM_FIELDS = {"in_mask": "masks", "in_outline": "outline", "in_color": "colors"}
#: A drag dabs again after this fraction of the radius of surface length.
SPACING = 0.25
_MASK_LOW, _MASK_HIGH = np.array([0.16, 0.05, 0.30]), np.array([0.80, 0.92, 1.0])
_AXES = {f"{sign}{axis}": tuple(float(s * (i == k)) for k in range(3))
         for i, axis in enumerate("xyz") for sign, s in (("+", 1), ("-", -1))}


def mask_colours(values: np.ndarray) -> np.ndarray:
    """(n, 4) float32 linear vertex colours showing mask ``values`` in [0, 1]: dark purple (0) to pale blue (1)."""
    v = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)[:, None]
    rgb = (1.0 - v) * _MASK_LOW + v * _MASK_HIGH
    return np.column_stack([rgb, np.ones(len(v))]).astype(np.float32)


#: A vertex stream of a draw item fed by mask channels: (attribute of the renderer, [(column, channel name)]).
Feed = tuple[str, list[tuple[int, str]]]


def session_items(session: PaintSession, display: str = "toon", channel: str = "color.a",
                  feeds: list[list[Feed]] | None = None) -> list[tuple[DrawItem, Any]]:
    """The draw items of the session's scene (preview's, bind pose) with the session's normals: a list of
    (item, part or None) where part is the :class:`toonprep.paint.session.Part` the item shows. ``display``
    "mask" shows ``channel`` as the vertex colour on a white material (shading kept). A list passed as ``feeds``
    receives, per item, the streams that mask channels feed (:func:`channel_feeds`)."""
    from toonprep.gltf import mesh_instances
    from toonprep.preview.scene import draw_items

    doc = session.doc
    scene = draw_items(doc)
    keys = []
    for instance in mesh_instances(doc):
        prims = doc.json["meshes"][instance.mesh].get("primitives", [])
        keys += [(instance.node, instance.mesh, p) for p, prim in enumerate(prims) if prim.get("mode", 4) in (4, 5, 6)]
    parts = {(p.node, p.mesh, p.primitive): p for p in session.parts}
    primitives = {(p.mesh_index, p.index): p for p in doc.primitives()}
    mask = session.mask(channel) if display == "mask" else None
    out = []
    for key, item in zip(keys, scene.items, strict=True):
        part = parts.get(key)
        if part is None:
            out.append((item, None))
            if feeds is not None:
                feeds.append([])
            continue
        normals = object_normals(session, part)
        colors = item.colors
        if feeds is not None:
            feeds.append(channel_feeds(primitives[key[1:]], item, tint=mask is None))
        if mask is not None:
            colors = mask_colours(mask[part.rows])
            item = replace(item, base_color_factor=(1.0, 1.0, 1.0, 1.0), base_color_texture=None)
        elif colors is None:
            colors = np.ones((part.count, 4), dtype=np.float32)  # a colour buffer to write the mask view into
        elif colors.shape[1] == 3:  # room for a painted alpha (the hull's width mask); the GL reads 1 there too
            colors = np.column_stack([colors, np.ones(len(colors), np.float32)])
        out.append((replace(item, normals=normals, colors=colors), part))
    return out


def channel_feeds(prim: Any, item: DrawItem, tint: bool = True) -> list[Feed]:
    """Which columns of ``item``'s streams (preview's draw item of ``prim``) hold which mask channels, so that a
    painted channel can be shown before it is saved: bake-masks' offset and width (``in_mask``, the set
    ``extras.toonprep.masks`` names), a COLOR set holding the outline normal (``in_outline``; its alpha is the
    width), and COLOR_0 as the tint and width mask when preview uses it so (``in_color``; not with ``tint`` off,
    the mask view's colours)."""
    from toonprep.paint.session import channel_name
    from toonprep.preview.scene import baked_masks, outline_source

    feeds: list[Feed] = []
    _, mask_set = baked_masks(prim)
    extras = prim.json.get("extras")
    record = extras.get("toonprep", {}).get("masks") if isinstance(extras, dict) else None
    if mask_set is not None and isinstance(record, dict) and item.masks is not None:
        columns = [(column, channel_name(mask_set, "rgba".index(record[key])))
                   for column, key in enumerate(("offset", "width"))
                   if isinstance(record.get(key), str) and len(record[key]) == 1 and record[key] in "rgba"]
        feeds.append(("in_mask", columns))
    source = outline_source(prim).attribute
    if item.outline is not None and item.outline_encoding == "color" and source is not None:
        feeds.append(("in_outline", [(c, channel_name(source, c)) for c in range(item.outline.shape[1])]))
    if tint and (item.colors is not None or "COLOR_0" not in prim.attributes):  # preview's tint (a COLOR_0
        # painted into a primitive without one tints it too; not the masks set's, not the outline's)
        feeds.append(("in_color", [(c, channel_name("COLOR_0", c)) for c in range(4)]))
    return feeds


def object_normals(session: PaintSession, part: Any, rows: np.ndarray | None = None) -> np.ndarray:
    """The session's normals of ``part`` (all, or the part-local ``rows``) in the primitive's object space: (k, 3)
    float32, as :meth:`PaintSession.write` writes them."""
    world = session.normals[part.rows] if rows is None else session.normals[part.start + rows]
    local = np.einsum("ij,nj->ni", session._to_object[part.instance], world)
    length = np.linalg.norm(local, axis=1, keepdims=True)
    return np.divide(local, length, out=np.zeros_like(local), where=length > 0).astype(np.float32)


class PaintWindow(ToonWindow):
    """The window over a :class:`PaintSession` (module docstring).

    ``brush`` holds the starting settings (its ``direction`` is the ``"axis"`` direction mode's); ``direction_mode``
    is one of :data:`toonprep.paint.session.DIRECTION_MODES` or ``"axis"``. ``options`` and ``state`` as
    :class:`ToonWindow`'s; ``on_save`` (the ``s`` key, returns a status message), ``on_stroke`` (after every
    stroke, undo and redo) and ``on_close`` are the command's.
    """

    title = "toonprep paint"

    def __init__(self, session: PaintSession, brush: Brush, options: RenderOptions, state: ViewState | None = None,
                 *, direction_mode: str = "view", label: str = "model", path=None,
                 on_save: Callable[[], str] | None = None, on_stroke: Callable[[], None] | None = None,
                 on_close: Callable[[], None] | None = None, **kwargs: Any):
        from toonprep.errors import require

        require(direction_mode in DIRECTION_MODES or (direction_mode == "axis" and brush.direction is not None),
                f"unknown direction mode {direction_mode!r}")
        self.session = session
        self.brush = brush
        self.display = "mask" if brush.kind == "mask" else "toon"
        self._modes = (["axis"] if direction_mode == "axis" else []) + list(DIRECTION_MODES)
        self._axis = brush.direction
        self._mode = self._modes.index(direction_mode)
        self._on_save, self._on_stroke, self._on_close = on_save, on_stroke, on_close
        self._painting = False
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # (screen xy, world point) of the last dab
        self._light_from_camera = False
        self._picker = Picker(session.positions, session.triangles)
        self.dab_times: list[float] = []
        super().__init__([Panel(label, session.doc, path)], options, state, **kwargs)

    # ------------------------------------------------------------------------------------------------ drawing
    def draw_items(self, panel: Panel) -> list:
        feeds: list[list[Feed]] = []
        items = session_items(self.session, self.display, self.brush.channel, feeds)
        kept = [i for i, (item, _) in enumerate(items) if _drawable(item)]  # what upload keeps: GPU items line up
        self._parts = [items[i][1] for i in kept]
        self._streams = [{name: (np.array(getattr(items[i][0], _ITEM_FIELDS[name]), dtype=np.float32), columns)
                          for name, columns in feeds[i] if columns} for i in kept]
        panel.sources = ["NORMAL"] * len(kept)  # paint draws the hull from the painted normals
        return [items[i][0] for i in kept]

    def _upload(self, panel: Panel) -> None:
        super()._upload(panel)
        self._gpu = list(zip(panel.scene.items, self._parts, self._streams, strict=True))  # upload keeps them all

    def update_rows(self, rows: np.ndarray, channels: set[str] | None = None) -> None:
        """Write what the session ``rows`` now hold into the GPU buffers of their primitives: the normals, the mask
        view's colours, and the streams mask ``channels`` feed (:func:`channel_feeds`; None: every channel), so a
        painted mask shows in the toon view before it is saved."""
        if rows.size == 0:
            return
        writes = []
        values: dict[str, np.ndarray | None] = {}
        for gpu, part, streams in self._gpu:
            if part is None:
                continue
            local = rows[(rows >= part.start) & (rows < part.start + part.count)] - part.start
            if local.size == 0:
                continue
            first, last = int(local.min()), int(local.max()) + 1  # one contiguous span of the buffer
            span = np.arange(first, last)
            if self.display == "mask":
                data = mask_colours(self.session.mask(self.brush.channel)[part.start + span])
                writes.append((gpu.buffers["in_color"], data, first * 16))
            else:
                writes.append((gpu.buffers["in_normal"], object_normals(self.session, part, span), first * 12))
            for name, (array, columns) in streams.items():
                fed = [(c, ch) for c, ch in columns if channels is None or ch in channels]
                for column, channel in fed:
                    if channel not in values:
                        values[channel] = self._channel_values(channel)
                    if values[channel] is not None and column < array.shape[1]:
                        array[first:last, column] = values[channel][part.start + span]
                if any(values.get(ch) is not None for _, ch in fed):
                    writes.append((gpu.buffers[name], array[first:last], first * array.shape[1] * 4))
        if writes:
            self.on_gl(self._write_buffers, writes)
        self._dirty = True

    def _channel_values(self, channel: str) -> np.ndarray | None:
        """The session's values of a mask channel, or None where the channel cannot be painted (not shown live)."""
        try:
            return self.session.mask(channel)
        except ToonprepError:
            return None

    def _write_buffers(self, writes: list) -> None:
        with self.renderer.ctx:  # current only inside: the renderer releases its context after each call
            for buffer, data, offset in writes:
                buffer.write(np.ascontiguousarray(data).tobytes(), offset=offset)

    def frame_job(self, fast: bool = False, scale: float = 1.0) -> Callable[[], np.ndarray]:
        if self._light_from_camera:
            camera = self.camera()
            self.options.light_direction = tuple(float(v) for v in np.subtract(camera.eye, camera.target))
        return super().frame_job(fast, scale)

    def extra_hud_lines(self) -> list[str]:
        b, s = self.brush, self.session
        detail = {"toward": f" -> {self._modes[self._mode]}", "mask": f" {b.channel} = {b.value:.2f}"}.get(b.kind, "")
        light = ",".join(f"{v:.2f}" for v in np.asarray(self.options.light_direction) /
                         np.linalg.norm(self.options.light_direction))
        return [
            f"brush {b.kind}{detail}   radius {b.radius:.4g}   strength {b.strength:.2f}"
            f"   keep sharp {'on' if b.keep_sharp else 'off'}   showing {self.display}",
            f"light {light} ({'follows the camera' if self._light_from_camera else 'fixed'})   strokes "
            f"{len(s.strokes)}   redo {s.redo_count}" + ("   (unsaved)" if s.dirty else ""),
            "   ".join(f"{k} {v}" for k, v in PAINT_KEYS.items() if k in ("1", "5", "c", "z", "s")) + " ...",
        ]

    # ------------------------------------------------------------------------------------------------ painting
    def pick(self, x: float, y: float) -> np.ndarray | None:
        """The world point of the surface under window pixel (x, y) (origin bottom left), or None."""
        origin, direction = screen_ray(self.camera(), x, y, self.panel_size)
        hit = self._picker.pick(origin, direction)
        return None if hit is None else hit[0]

    def _stroke_brush(self) -> Brush:
        if self.brush.kind != "toward":
            return self.brush
        mode = self._modes[self._mode]
        camera = self.camera()
        if mode == "view":
            direction = np.subtract(camera.eye, camera.target)
        elif mode == "light":
            direction = np.asarray(self.options.light_direction, dtype=np.float64)
        else:
            direction = np.asarray(self._axis if mode == "axis" else _AXES[mode])
        direction = direction / np.linalg.norm(direction)
        return replace(self.brush, direction=tuple(float(v) for v in direction))

    def press(self, x: int, y: int, shift: bool, control: bool) -> bool:
        if shift or control:
            return False
        point = self.pick(x, y)
        if point is None:
            return False
        self.session.begin_stroke(self._stroke_brush())
        self._painting = True
        self._dab(np.array([x, y], dtype=np.float64), point)
        return True

    def paint_to(self, x: float, y: float) -> int:
        """The pointer moved to window pixel (x, y) while painting: dab along the way; returns the dabs made."""
        if not self._painting or self._last is None:
            return 0
        point = self.pick(x, y)
        if point is None:
            return 0
        start_xy, start = self._last
        end_xy = np.array([x, y], dtype=np.float64)

        def surface(f: float) -> np.ndarray | None:
            xy = start_xy + f * (end_xy - start_xy)
            return self.pick(*xy)

        points = spaced_points(start, point, SPACING * self.brush.radius, surface)
        for p in points:
            self._dab(end_xy, p)
        return len(points)

    def _dab(self, xy: np.ndarray, point: np.ndarray) -> None:
        started = time.perf_counter()
        self._last = (xy, point)
        self.update_rows(self.session.dab(point), {self.brush.channel} if self.brush.kind == "mask" else set())
        self.dab_times.append(time.perf_counter() - started)

    def interacting(self) -> bool:
        return self._painting or super().interacting()

    def _on_move(self, *_: Any) -> None:
        if self._painting:
            self.paint_to(*self.interactor.GetEventPosition())
            return
        super()._on_move()

    def release(self) -> None:
        if self._painting:
            self._painting = False
            self._last = None
            self.session.end_stroke()
            self._stroked()

    def _stroked(self) -> None:
        self._dirty = True
        if self._on_stroke is not None:
            try:
                self._on_stroke()
            except (OSError, ToonprepError) as err:  # shown in the window: an exception in a VTK callback is lost
                self._message = f"autosave failed: {err}"

    def on_close(self) -> None:
        if self._painting:
            self.release()
        if self._on_close is not None:
            self._on_close()

    # ------------------------------------------------------------------------------------------------ keys
    def _animation_key(self, name: str) -> None:
        self._message = "paint shows the bind pose (animations: toonprep view)"

    def _morph_key(self, name: str) -> None:
        self._message = "paint shows the morph targets at rest (morph weights: toonprep view)"

    def key(self, name: str) -> None:
        if name == "l":  # the light follows the camera until l is pressed again; the HUD says which
            self._light_from_camera = not self._light_from_camera
            self._dirty = True
            return
        super().key(name)

    def paint_key(self, name: str) -> bool:
        b, session = self.brush, self.session
        if name in ("1", "2", "3", "4", "5"):
            self.brush = replace(b, kind=BRUSHES[int(name) - 1])
            self._set_display("mask" if self.brush.kind == "mask" else "toon")
        elif name in ("bracketleft", "bracketright"):
            self.brush = replace(b, radius=b.radius * (1.25 if name == "bracketright" else 0.8))
        elif name in ("comma", "period"):
            step = 0.05 if name == "period" else -0.05
            self.brush = replace(b, strength=float(np.clip(round(b.strength + step, 2), 0.05, 1.0)))
        elif name == "d":
            self._mode = (self._mode + 1) % len(self._modes)
        elif name == "k":
            self.brush = replace(b, keep_sharp=not b.keep_sharp)
        elif name == "i":
            self.brush = replace(b, value=1.0 - b.value)
        elif name == "c":
            self._set_display("mask" if self.display == "toon" else "toon")
        elif name == "n":
            self.options.normals = "none" if self.options.normals != "none" else "normal"
        elif name in ("z", "y"):
            rows = session.undo() if name == "z" else session.redo()
            if rows is None:
                self._message = f"nothing to {'undo' if name == 'z' else 'redo'}"
            else:
                self.update_rows(rows)
                self._stroked()
        elif name == "s":
            try:
                self._message = self._on_save() if self._on_save is not None else "no output to save to"
            except (OSError, ToonprepError) as err:
                self._message = f"not saved: {err}"
        else:
            return False
        return True

    def _set_display(self, display: str) -> None:
        if display != self.display:
            self.display = display
            self.rebuild()


def paint_picture(session: PaintSession, options: RenderOptions, state: ViewState) -> np.ndarray:
    """The window's picture of ``session`` rendered offscreen (no window): (H, W, 4) uint8, as the window shows it
    without overlays."""
    from toonprep.preview.camera import orbit_camera
    from toonprep.preview.renderer import get_renderer

    renderer = get_renderer()
    scene = renderer.upload([item for item, _ in session_items(session)])
    try:
        width, height = options.size
        camera = orbit_camera(scene.center, scene.radius, state.azimuth, state.elevation, state.distance,
                              width / height, state.fov)
        if any(state.pan):
            camera = dataclasses.replace(camera, eye=tuple(np.add(camera.eye, state.pan)),
                                         target=tuple(np.add(camera.target, state.pan)))
        return renderer.render(scene, camera, options)
    finally:
        scene.release()



def _drawable(item: DrawItem) -> bool:
    """Whether :meth:`toonprep.preview.renderer.Renderer.upload` keeps the item (triangles, a regular matrix)."""
    return len(item.triangles) > 0 and float(np.linalg.det(np.asarray(item.model, dtype=np.float64)[:3, :3])) != 0.0
