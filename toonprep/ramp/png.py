"""A small PNG writer for ramps and previews: RGB, 8 or 16 bits, with the colour space stated in the file.

Output layout: signature, IHDR (colour type 2, truecolour RGB, no interlace), then the colour
chunks, one zlib-compressed IDAT (every scanline with filter type 1, Sub), IEND.

- sRGB files (``linear=False``): an ``sRGB`` chunk (rendering intent 0) plus the ``gAMA``
  (1/2.2, 45455) and ``cHRM`` (sRGB primaries, D65) chunks the PNG spec asks writers to add
  for readers that ignore ``sRGB``.
- Linear files (``linear=True``): ``gAMA`` 100000 (gamma 1.0) and the same ``cHRM``.

16-bit samples are big-endian, as PNG stores them. Pixel row 0 is the top of the image.
"""

import struct
import zlib

import numpy as np

from toonprep.ramp.colorspace import linear_to_srgb

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# White point and red, green, blue chromaticities of sRGB / Rec. 709, times 100000.
_CHRM = struct.pack(">8I", 31270, 32900, 64000, 33000, 30000, 60000, 15000, 6000)


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_png(pixels: np.ndarray, *, linear: bool = False) -> bytes:
    """Encode RGB pixels (H, W, 3), uint8 or uint16, as PNG bytes.

    The bit depth follows the dtype (8 or 16). ``linear=False`` marks the samples as sRGB-encoded,
    ``linear=True`` as linear light (gamma 1.0). H and W must be at least 1.
    """
    if pixels.dtype not in (np.uint8, np.uint16) or pixels.ndim != 3 or pixels.shape[2] != 3:
        raise ValueError(f"expected (H, W, 3) uint8 or uint16 pixels, got {pixels.dtype} {pixels.shape}")
    height, width = pixels.shape[:2]
    if height < 1 or width < 1:
        raise ValueError(f"a PNG needs at least one pixel, got {height}x{width}")
    depth = pixels.dtype.itemsize * 8
    step = 3 * pixels.dtype.itemsize  # bytes per pixel, the distance the Sub filter looks back
    raw = np.ascontiguousarray(pixels, dtype=pixels.dtype.newbyteorder(">")).view(np.uint8).reshape(height, -1)
    filtered = raw.copy()
    filtered[:, step:] -= raw[:, :-step]  # Sub: each byte minus the byte one pixel to its left, mod 256
    scanlines = np.concatenate([np.ones((height, 1), dtype=np.uint8), filtered], axis=1)
    if linear:
        colour = _chunk(b"gAMA", struct.pack(">I", 100000)) + _chunk(b"cHRM", _CHRM)
    else:
        colour = _chunk(b"sRGB", b"\x00") + _chunk(b"gAMA", struct.pack(">I", 45455)) + _chunk(b"cHRM", _CHRM)
    return (
        _SIGNATURE
        + _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, depth, 2, 0, 0, 0))
        + colour
        + _chunk(b"IDAT", zlib.compress(scanlines.tobytes(), 6))
        + _chunk(b"IEND", b"")
    )


def quantize(rgb: np.ndarray, *, linear: bool = False) -> np.ndarray:
    """Quantize linear-light RGB floats (..., 3) for a PNG.

    ``linear=False``: sRGB-encode, then round to uint8: code = floor(255·srgb(c) + 0.5).
    ``linear=True``: round to uint16 without encoding: code = floor(65535·c + 0.5). Halves round
    up (k/N band values often land on them). Values are clipped to [0, 1] first; NaN is refused
    with ValueError (it must never reach a file).
    """
    rgb = np.asarray(rgb, dtype=np.float64)
    if not np.all(np.isfinite(rgb)):
        raise ValueError("refusing to quantize NaN or infinite colours")
    rgb = np.clip(rgb, 0.0, 1.0)
    if linear:
        return np.floor(rgb * 65535.0 + 0.5).astype(np.uint16)
    return np.floor(np.clip(linear_to_srgb(rgb), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def ramp_png(rgb: np.ndarray, *, linear: bool = False) -> bytes:
    """Linear RGB floats (H, W, 3) -> PNG bytes: 8-bit sRGB by default, 16-bit linear with ``linear=True``."""
    return encode_png(quantize(rgb, linear=linear), linear=linear)
