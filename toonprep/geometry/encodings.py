"""Encodings of unit vectors for storage in vertex attributes, colours and texture coordinates.

unorm quantisation follows glTF: ``bits`` 8 or 16, ``M = 2**bits - 1``; encode ``c = floor(clip(x, 0, 1) * M + 0.5)``
(round to nearest, halves up), decode ``x = c / M`` (exactly glTF's ``normalized`` unsigned decode ``c / 255.0`` or
``c / 65535.0``).

Octahedral mapping (Meyer et al. 2010, Cigolle et al. 2014): a unit vector ``n`` becomes ``(x, y)`` in ``[-1, 1]^2``.
Decode formula, as a shader writes it::

    v = (x, y, 1 - |x| - |y|)
    if v.z < 0: v.xy = (1 - |v.yx|) * (v.x >= 0 ? 1 : -1, v.y >= 0 ? 1 : -1)
    n = normalize(v)

Measured worst-case angle between ``n`` and its decoded code, over 2 million random unit vectors plus the six axes
(computed in float64): octahedral float64 coordinates 3e-6 degrees (float32 coordinates 1e-5);
octahedral unorm16 (32 bits) 0.0025 degrees, unorm8 (16 bits) 0.63 degrees with the precise encoding below (plain
rounding: 0.0037 and 0.94); colour ``n * 0.5 + 0.5`` (three components) as unorm16 0.0015 degrees, as unorm8 0.39
degrees (the decoded colour normalised for that figure).
"""

from __future__ import annotations

import numpy as np

from toonprep.errors import require

_UNORM_TYPES = {8: np.uint8, 16: np.uint16}


def octahedral_encode(vectors: np.ndarray) -> np.ndarray:
    """Octahedral coordinates ``(n, 2)`` float64 in ``[-1, 1]`` of ``vectors`` ``(n, 3)``.

    Vectors need not be unit length (only the direction counts); a zero vector encodes as +Z, ``(0, 0)``.
    Lower hemisphere (z < 0) folds out to the corners: ``(x, y) -> ((1 - |y|) * s(x), (1 - |x|) * s(y))`` with
    ``s(a) = 1 if a >= 0 else -1``.
    """
    v = _finite(vectors, 3, "vectors")
    l1 = np.abs(v).sum(axis=1, keepdims=True)
    p = np.divide(v[:, :2], l1, out=np.zeros((v.shape[0], 2)), where=l1 > 0)
    lower = v[:, 2] < 0
    folded = (1.0 - np.abs(p[lower, ::-1])) * _sign_not_zero(p[lower])
    p[lower] = folded
    return p


def octahedral_decode(coordinates: np.ndarray) -> np.ndarray:
    """Unit vectors ``(n, 3)`` float32 from octahedral ``coordinates`` ``(n, 2)`` (clipped to ``[-1, 1]``).

    Exactly the formula in the module docstring (computed in float64)."""
    return _decode64(_finite(coordinates, 2, "octahedral coordinates")).astype(np.float32)


def octahedral_encode_unorm(vectors: np.ndarray, bits: int = 16) -> np.ndarray:
    """Octahedral codes ``(n, 2)`` uint16 (``bits=16``) or uint8 (``bits=8``) of ``vectors`` ``(n, 3)``.

    Code ``c`` stands for the coordinate ``c / M * 2 - 1``. Of the four codes around the exact coordinates
    (floor or ceil on each axis), the one whose decoded direction is closest to the input is kept ("precise"
    octahedral encoding), which lowers the worst-case error below plain rounding's. Decode with
    :func:`octahedral_decode_unorm`.
    """
    dtype = _unorm_type(bits)
    top = float(2**bits - 1)
    v = _finite(vectors, 3, "vectors")
    coordinates = octahedral_encode(v)
    target = _decode64(coordinates)  # the input direction, unit (zero -> +Z)
    scaled = (coordinates * 0.5 + 0.5) * top
    low = np.floor(scaled)
    best = np.rint(scaled)
    best_dot = np.full(v.shape[0], -np.inf)
    for dx in (0.0, 1.0):
        for dy in (0.0, 1.0):
            candidate = np.clip(low + (dx, dy), 0.0, top)
            dot = (_decode_codes(candidate, top) * target).sum(axis=1)
            better = dot > best_dot
            best[better], best_dot[better] = candidate[better], dot[better]
    return best.astype(dtype)


def octahedral_decode_unorm(codes: np.ndarray) -> np.ndarray:
    """Unit vectors ``(n, 3)`` float32 from octahedral codes ``(n, 2)`` uint8 or uint16: coordinate ``c / M * 2 - 1``
    (``M`` = 255 or 65535 from the dtype), then :func:`octahedral_decode`."""
    c = np.asarray(codes)
    require(c.dtype in (np.uint8, np.uint16), f"octahedral codes must be uint8 or uint16, got {c.dtype}")
    return _decode_codes(c.astype(np.float64), float(np.iinfo(c.dtype).max)).astype(np.float32)


def encode_unit_to_color(vectors: np.ndarray) -> np.ndarray:
    """``vectors * 0.5 + 0.5`` as float32: components in ``[-1, 1]`` map to ``[0, 1]`` (normal-map style colour).

    Values outside ``[-1, 1]`` are refused; quantise with :func:`quantize_unorm`."""
    v = _finite(vectors, None, "vectors")
    require(bool((np.abs(v) <= 1.0).all()), "vectors to store as colours must have components in [-1, 1]")
    return (v * 0.5 + 0.5).astype(np.float32)


def decode_color_to_unit(colors: np.ndarray) -> np.ndarray:
    """``colors * 2 - 1`` as float32, the exact inverse of :func:`encode_unit_to_color` (not renormalised: after
    quantisation the result is within the stated error of unit length, and shaders normalise it)."""
    return (_finite(colors, None, "colours") * 2.0 - 1.0).astype(np.float32)


def quantize_unorm(values: np.ndarray, bits: int = 8) -> np.ndarray:
    """Quantise ``values`` in ``[0, 1]`` to uint8 / uint16: ``floor(clip(x, 0, 1) * M + 0.5)``, ``M = 2**bits - 1``."""
    dtype = _unorm_type(bits)
    x = np.clip(_finite(values, None, "values"), 0.0, 1.0)
    return np.floor(x * (2**bits - 1) + 0.5).astype(dtype)


def dequantize_unorm(codes: np.ndarray) -> np.ndarray:
    """glTF's normalized unsigned decode: ``c / 255`` (uint8) or ``c / 65535`` (uint16), as float32."""
    c = np.asarray(codes)
    require(c.dtype in (np.uint8, np.uint16), f"unorm codes must be uint8 or uint16, got {c.dtype}")
    return (c / float(np.iinfo(c.dtype).max)).astype(np.float32)


def _unorm_type(bits: int) -> type:
    require(bits in _UNORM_TYPES, f"unorm bits must be 8 or 16, got {bits}")
    return _UNORM_TYPES[bits]


def _finite(values: np.ndarray, width: int | None, what: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if width is not None:
        require(array.ndim == 2 and array.shape[1] == width, f"{what} must have shape (n, {width}), got {array.shape}")
    require(bool(np.isfinite(array).all()), f"{what} contain NaN or infinite values")
    return array


def _sign_not_zero(values: np.ndarray) -> np.ndarray:
    return np.where(values >= 0.0, 1.0, -1.0)


def _decode64(coordinates: np.ndarray) -> np.ndarray:
    p = np.clip(coordinates, -1.0, 1.0)
    v = np.empty((p.shape[0], 3))
    v[:, :2] = p
    v[:, 2] = 1.0 - np.abs(p).sum(axis=1)
    lower = v[:, 2] < 0
    v[lower, :2] = (1.0 - np.abs(p[lower, ::-1])) * _sign_not_zero(p[lower])
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _decode_codes(codes: np.ndarray, top: float) -> np.ndarray:
    return _decode64(codes / top * 2.0 - 1.0)
