"""The ``--preview`` picture: each ramp as a swatch, with a sphere shaded through it beside it.

``bake-ramp`` draws the sphere with the GL previewer (:func:`toonprep.preview.views.ramp_sphere`, the shaders
an engine gets). Without OpenGL, and by default here, it is computed analytically per pixel: an orthographic unit
sphere seen along -z, lit by one directional light from the upper left front (:data:`LIGHT`), white albedo,
so each pixel shows ``scale · ramp(u)`` with u = max(N·L, 0) or 0.5·N·L + 0.5 as the ramp's
indexing says, and the ramp read the way the docs tell shaders to: nearest texel, clamped.
4×4 samples per pixel are averaged in linear light for smooth edges.
"""

from collections.abc import Callable, Sequence

import numpy as np

from toonprep.ramp.bake import RampSpec

#: Direction toward the light (unit), in view space: x right, y up, z toward the viewer.
LIGHT = np.array([-0.8, 0.5, 0.3]) / np.linalg.norm([-0.8, 0.5, 0.3])
#: Background, linear sRGB (a dark neutral grey, #262626).
BACKGROUND = np.full(3, 0.0185)
_SAMPLES = 4  # per pixel along each axis


def lookup(texels: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Nearest-texel, clamped lookup: texels (W, 3) at u (any shape) -> (*u.shape, 3); texel i covers [i/W, (i+1)/W)."""
    width = texels.shape[0]
    return texels[np.clip(np.floor(u * width).astype(np.int64), 0, width - 1)]


def shade_sphere(texels: np.ndarray, spec: RampSpec, size: int) -> np.ndarray:
    """A sphere filling a size×size square, shaded through the ramp: linear sRGB float64 (size, size, 3)."""
    n = size * _SAMPLES
    coords = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    x, y = np.meshgrid(coords, -coords)  # row 0 is the top of the image
    r2 = x * x + y * y
    inside = r2 < 1.0
    z = np.sqrt(np.maximum(1.0 - r2, 0.0))
    ndl = x * LIGHT[0] + y * LIGHT[1] + z * LIGHT[2]
    u = np.maximum(ndl, 0.0) if spec.indexing == "lambert" else 0.5 * ndl + 0.5
    lit = np.clip(lookup(texels, u) * spec.scale, 0.0, 1.0)
    colour = np.where(inside[..., None], lit, BACKGROUND)
    return colour.reshape(size, _SAMPLES, size, _SAMPLES, 3).mean(axis=(1, 3))


def render_preview(
    ramps: Sequence[tuple[np.ndarray, RampSpec]],
    size: int = 160,
    sphere: Callable[[np.ndarray, RampSpec, int], np.ndarray] | None = None,
) -> np.ndarray:
    """Render one line per ramp, top to bottom: its swatch (2·size × size/3), then its shaded sphere (size × size).

    ``ramps``: (texels (W, 3) linear sRGB as baked, spec) pairs; the swatch shows the texels
    themselves, stretched with nearest filtering. ``sphere(texels, spec, size)`` draws the sphere (default
    :func:`shade_sphere`; ``bake-ramp`` passes the GL previewer's). Returns linear sRGB float64 (H, W, 3) in [0, 1].
    """
    sphere = sphere or shade_sphere
    margin = max(size // 10, 2)
    swatch_w, swatch_h = 2 * size, max(size // 3, 1)
    image = np.broadcast_to(BACKGROUND, (margin + len(ramps) * (size + margin), 3 * margin + swatch_w + size, 3)).copy()
    for line, (texels, spec) in enumerate(ramps):
        top = margin + line * (size + margin)
        swatch = lookup(texels, (np.arange(swatch_w) + 0.5) / swatch_w)
        y0 = top + (size - swatch_h) // 2
        image[y0 : y0 + swatch_h, margin : margin + swatch_w] = swatch
        left = 2 * margin + swatch_w
        image[top : top + size, left : left + size] = sphere(texels, spec, size)
    return image
