"""Image files and layouts for previews: PNG and GIF bytes (Pillow), side-by-side composition.

Images are (H, W, 4) uint8 RGBA arrays, top row first, as the renderer returns them; (H, W, 3) RGB is accepted
wherever an image goes in. Encoders return bytes so callers write them with their own (atomic) file helpers.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np

from toonprep.errors import ToonprepError, require


def _rgba(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    require(image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] in (3, 4) and image.size > 0,
            f"an image must be uint8 (H, W, 3|4), got {image.dtype} {image.shape}")
    if image.shape[2] == 3:
        image = np.concatenate([image, np.full(image.shape[:2] + (1,), 255, np.uint8)], axis=2)
    return image


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an RGB(A) image (RGBA is kept, so a transparent background stays transparent)."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(_rgba(image), "RGBA").save(buffer, format="PNG", optimize=False, compress_level=6)
    return buffer.getvalue()


def decode_image(data: bytes) -> np.ndarray:
    """(H, W, 4) uint8 RGBA image of PNG, JPEG (any Pillow-readable) bytes; :class:`ToonprepError` if unreadable.

    16-bit PNGs are read at 8 bits (Pillow's RGB reader), with their values as stored (no colour conversion).
    """
    return _open(data)[0]


def decode_ramp(data: bytes) -> np.ndarray:
    """A ramp image from PNG bytes: (H, W, 3) uint8 sRGB, or float32 linear in [0, 1] when the PNG says linear
    (``gAMA`` 1.0 without ``sRGB``, as ``bake-ramp --linear`` writes; read at 8-bit precision)."""
    image, info = _open(data)
    if info.get("gamma") == 1.0 and "srgb" not in info:
        return (image[..., :3] / np.float32(255.0)).astype(np.float32)
    return np.ascontiguousarray(image[..., :3])


def _open(data: bytes) -> tuple[np.ndarray, dict]:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as image:
            return np.asarray(image.convert("RGBA")).copy(), dict(image.info)
    except UnidentifiedImageError:  # its message names the in-memory stream, not the file: say what it means
        raise ToonprepError("not a readable image (no image format Pillow knows)") from None
    except (OSError, ValueError) as err:
        raise ToonprepError(f"not a readable image: {err}") from err


def encode_gif(frames: Sequence[np.ndarray], frame_ms: int = 80, loop: bool = True) -> bytes:
    """Animated GIF bytes of equally sized RGB(A) ``frames``, ``frame_ms`` milliseconds each.

    GIF frames are opaque: alpha is dropped (transparent pixels show the RGB stored under them, which is the
    background colour for renderer images). Each frame gets its own 256-colour palette, no dithering, which is
    exact for toon images with few colours.
    """
    from PIL import Image

    require(len(frames) > 0, "a GIF needs at least one frame")
    shapes = {np.asarray(frame).shape[:2] for frame in frames}
    require(len(shapes) == 1, f"GIF frames must share one size, got {sorted(shapes)}")
    require(frame_ms > 0, f"frame duration must be positive, got {frame_ms} ms")
    images = [
        Image.fromarray(np.ascontiguousarray(_rgba(frame)[:, :, :3]), "RGB").quantize(
            256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
        )
        for frame in frames
    ]
    buffer = io.BytesIO()
    repeat = {"loop": 0} if loop else {}
    images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:], duration=int(frame_ms),
                   disposal=1, optimize=False, **repeat)
    return buffer.getvalue()


def label_panel(image: np.ndarray, text: str) -> np.ndarray:
    """``image`` (H, W, 3|4 uint8) with ``text`` written in its top-left corner, dark on a translucent white box
    (PIL's built-in font): how ``preview --compare``, the demo and the view window name a panel."""
    from PIL import Image, ImageDraw

    picture = Image.fromarray(_rgba(image))
    overlay = Image.new("RGBA", picture.size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(overlay)
    left, top, right, bottom = draw.textbbox((6, 4), text)
    draw.rectangle((left - 3, top - 2, right + 3, bottom + 2), fill=(255, 255, 255, 190))
    draw.text((6, 4), text, fill=(26, 26, 30, 255))
    return np.asarray(Image.alpha_composite(picture, overlay))


def side_by_side(images: Sequence[np.ndarray], gap: int = 8,
                 fill: tuple[int, int, int, int] = (0, 0, 0, 0)) -> np.ndarray:
    """Images left to right with ``gap`` pixels between, top-aligned; uncovered pixels get ``fill`` (RGBA 0-255).

    Returns (max H, sum W + gap * (k - 1), 4) uint8.
    """
    require(len(images) > 0, "nothing to put side by side")
    require(gap >= 0, f"gap must be >= 0, got {gap}")
    images = [_rgba(image) for image in images]
    height = max(image.shape[0] for image in images)
    width = sum(image.shape[1] for image in images) + gap * (len(images) - 1)
    canvas = np.empty((height, width, 4), dtype=np.uint8)
    canvas[:] = np.asarray(fill, dtype=np.uint8)
    x = 0
    for image in images:
        canvas[: image.shape[0], x : x + image.shape[1]] = image
        x += image.shape[1] + gap
    return canvas
