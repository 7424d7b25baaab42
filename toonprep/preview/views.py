"""Rendering whole documents: one camera framing several models side by side, optionally a turntable.

What ``toonprep preview`` and ``toonprep demo`` draw with.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..gltf import Document
from .camera import orbit_camera, union_sphere
from .images import label_panel, side_by_side
from .renderer import RenderOptions, get_renderer
from .scene import draw_items, parse_outline_source, parse_pose


def render_views(
    documents: list[Document],
    options: RenderOptions,
    azimuth: float = 30.0,
    elevation: float = 20.0,
    distance: float | None = None,
    fov: float = 35.0,
    frames: int = 0,
    outline_source: str = "auto",
    embedded_ramps: bool = False,
    pose: str | None = None,
    names: list[str] | None = None,
) -> dict[str, Any]:
    """Render ``documents`` side by side with one camera framing them all.

    Returns ``{"image": (H, W', 4) uint8, "frames": [images] (``frames`` turntable steps of 360/frames degrees
    from ``azimuth``, empty for 0), "rows": [per-document primitive rows], "notes": [...], "camera": {...},
    "renderer": name}``. Also what ``toonprep demo`` uses for its before/after pictures.

    ``names`` (one per document) labels each panel of ``image`` with its name and the outline source its primitives
    use (``NAME   outline: _OUTLINE_NORMAL (vector, object space)``), as the view window does; turntable frames
    stay unlabelled.
    """
    source = parse_outline_source(outline_source)
    sampled_pose = parse_pose(pose) if pose else None
    renderer = get_renderer()
    scenes, rows, notes = [], [], []
    try:
        for doc in documents:
            items = draw_items(doc, source, embedded_ramps, sampled_pose)
            scenes.append(renderer.upload(items.items))
            rows.append(items.rows)
            notes += items.notes
        center, radius = union_sphere((s.center, s.radius) for s in scenes)
        width, height = options.size
        aspect = width / height

        def picture(az: float) -> np.ndarray:
            camera = orbit_camera(center, radius, az, elevation, distance, aspect, fov)
            return side_by_side([renderer.render(scene, camera, options) for scene in scenes], gap=0)

        camera = orbit_camera(center, radius, azimuth, elevation, distance, aspect, fov)
        image = picture(azimuth)
        if names is not None:
            width = image.shape[1] // len(scenes)
            image = side_by_side([label_panel(image[:, k * width : (k + 1) * width], panel_label(name, row))
                                  for k, (name, row) in enumerate(zip(names, rows, strict=True))], gap=0)
        result = {
            "image": image,
            "frames": [picture(azimuth + 360.0 * k / frames) for k in range(frames)],
            "rows": rows,
            "notes": notes,
            "camera": {"azimuth": azimuth, "elevation": elevation, "fov": fov,
                       "distance": float(np.linalg.norm(np.subtract(camera.eye, center)))},
            "renderer": renderer.renderer_name,
        }
    finally:
        for scene in scenes:
            scene.release()
    return result


def panel_label(name: str, rows: list[dict[str, Any]]) -> str:
    """A panel's label: the file name and the outline source of its drawn primitives (:func:`render_views` rows)."""
    sources = sorted({row["outline_normal"] for row in rows})
    return f"{name}   outline: {', '.join(sources) if sources else 'none'}"


def ramp_sphere(texels: np.ndarray, spec: Any, size: int) -> np.ndarray:
    """A unit sphere shaded through a ramp by the toon shader (``shaders/toon.frag``), for ``bake-ramp --preview``.

    ``texels`` (W, 3) linear sRGB as baked; ``spec`` a :class:`toonprep.ramp.bake.RampSpec` (its indexing and scale
    set the shader's); the light and background are those of :mod:`toonprep.ramp.swatch` (whose numpy sphere is
    the fallback without OpenGL). Returns linear sRGB float64 (size, size, 3), like the swatch.
    """
    from ..geometry.shapes import uv_sphere
    from ..ramp.colorspace import linear_to_srgb, srgb_to_linear
    from ..ramp.swatch import BACKGROUND, LIGHT
    from .renderer import DrawItem, Ramp

    positions, normals, _, triangles = uv_sphere(1.0, rings=64, segments=96)
    ramp = Ramp(np.asarray(texels, np.float32)[None], half_lambert=spec.indexing == "half-lambert", scale=spec.scale)
    item = DrawItem(positions=positions.astype(np.float32), triangles=triangles, normals=normals.astype(np.float32))
    background = tuple(float(c) for c in linear_to_srgb(BACKGROUND)) + (1.0,)
    options = RenderOptions(size=(size, size), background=background, light_direction=tuple(LIGHT), ramp=ramp,
                            outlines=(), specular=False, rim=False)
    renderer = get_renderer()
    scene = renderer.upload([item])
    try:
        camera = orbit_camera(scene.center, scene.radius, 0.0, 0.0, None, 1.0, 35.0)
        image = renderer.render(scene, camera, options)
    finally:
        scene.release()
    return srgb_to_linear(image[..., :3].astype(np.float64) / 255.0)
