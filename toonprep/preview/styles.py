"""Inputs of the previewer's hatching and dither styles (shaders/hatching.glsl, shaders/dither.glsl) as textures.

- the TAM texture: the levels of a :class:`toonprep.ramp.hatching.Tam` side by side (level k at texels
  ``k·R_m .. (k+1)·R_m - 1`` of mip m), one 8-bit channel (255 = paper), its GL mip levels the TAM's own mips
  (the shader reads them with texelFetch at the level its screen footprint asks for; nothing is filtered, so
  levels never bleed into each other and the 1-bit strokes stay 1-bit);
- the threshold texture: a blue-noise map (toonprep.ramp.dither), 8-bit, every texel inside 1..254 so that a
  shade of 1 is paper and 0 ink everywhere (:func:`toonprep.ramp.dither.threshold_bytes`), read with texelFetch.

Both are flipped to GL's bottom-up rows on upload; the shaders flip v back.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

STYLES = ("toon", "hatching", "dither")
DITHERS = ("bayer", "blue-noise")


@lru_cache(maxsize=1)
def default_tam() -> Any:
    """The TAM ``toonprep bake-ramp --hatching`` bakes with its defaults (baked once per process)."""
    from toonprep.ramp.hatching import HatchSpec, bake_tam

    return bake_tam(HatchSpec())


@lru_cache(maxsize=1)
def blue_noise_map() -> np.ndarray:
    """The 64² void-and-cluster threshold map (seed 1)."""
    from toonprep.ramp.dither import blue_noise

    return blue_noise(64)


def _bytes(image: np.ndarray) -> bytes:
    return np.ascontiguousarray(np.floor(np.clip(image[::-1], 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)).tobytes()


def tam_texture(ctx: Any, tam: Any) -> Any:
    """A moderngl texture of ``tam`` (module docstring); a 1x1 paper texel when ``tam`` is None."""
    from toonprep.ramp.hatching import tam_images

    if tam is None:
        return ctx.texture((1, 1), 1, b"\xff")
    images = tam_images(tam)
    strips = [np.concatenate(list(levels), axis=1) for levels in images]  # (R_m, K*R_m)
    texture = ctx.texture(strips[0].shape[::-1], 1, _bytes(strips[0]))
    texture.build_mipmaps(0, len(strips) - 1)
    for level, strip in enumerate(strips[1:], start=1):
        texture.write(_bytes(strip), level=level)
    texture.repeat_x = texture.repeat_y = False
    return texture


def threshold_texture(ctx: Any, thresholds: np.ndarray | None) -> Any:
    """A moderngl texture of a threshold map in [0, 1] (rows top first), stored as
    :func:`~toonprep.ramp.dither.threshold_bytes`; a 1x1 texel when None."""
    from toonprep.ramp.dither import threshold_bytes

    if thresholds is None:
        return ctx.texture((1, 1), 1, b"\x80")
    return ctx.texture(thresholds.shape[::-1], 1, np.ascontiguousarray(threshold_bytes(thresholds[::-1])).tobytes())
