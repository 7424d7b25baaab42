"""glTF accessor layouts <-> numpy arrays.

Decoding handles every component type, ``normalized``, ``byteStride`` (interleaved views), matrix column padding
and sparse accessors (with or without a base bufferView). Encoding produces tightly packed little-endian bytes,
padding vertex-attribute elements to 4 bytes as the spec requires.

Conventions:
- ``decode`` returns float32 for FLOAT and for normalized integers (unorm ``c / (2^b - 1)``, snorm
  ``max(c / (2^(b-1) - 1), -1)``); non-normalized integers keep their integer dtype (KHR_mesh_quantization
  positions are returned as stored; their scale lives in the node transform).
- Shape is ``(count,)`` for SCALAR, ``(count, k)`` for VECk and ``(count, r, c)`` in column-major order
  (``a[i, row, col]``) for MATc.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ToonprepError

COMPONENT_DTYPES: dict[int, np.dtype] = {
    5120: np.dtype("<i1"),
    5121: np.dtype("<u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
COMPONENT_TYPES: dict[np.dtype, int] = {dtype: code for code, dtype in COMPONENT_DTYPES.items()}
TYPE_SHAPES: dict[str, tuple[int, ...]] = {
    "SCALAR": (),
    "VEC2": (2,),
    "VEC3": (3,),
    "VEC4": (4,),
    "MAT2": (2, 2),
    "MAT3": (3, 3),
    "MAT4": (4, 4),
}
TARGET_ARRAY_BUFFER = 34962
TARGET_ELEMENT_ARRAY_BUFFER = 34963


@dataclass(frozen=True)
class Layout:
    """Byte layout of one accessor element: component dtype, value shape, column stride, element size."""

    dtype: np.dtype
    shape: tuple[int, ...]
    column_bytes: int  # bytes per matrix column including padding; per element for vectors
    element_bytes: int

    @property
    def components(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64)) if self.shape else 1


def layout_of(accessor: dict[str, Any]) -> Layout:
    """The element layout of an accessor dict; unknown componentType/type is a :class:`ToonprepError`."""
    try:
        dtype = COMPONENT_DTYPES[accessor["componentType"]]
        shape = TYPE_SHAPES[accessor["type"]]
    except (KeyError, TypeError):
        raise ToonprepError(
            f"accessor has unknown componentType {accessor.get('componentType')!r} or type {accessor.get('type')!r}"
        ) from None
    size = dtype.itemsize
    if len(shape) == 2:  # matrix columns start on 4-byte boundaries
        rows = shape[0]
        column = rows * size + (-(rows * size) % 4)
        return Layout(dtype, shape, column, column * shape[1])
    count = shape[0] if shape else 1
    return Layout(dtype, shape, count * size, count * size)


def normalize_to_float(values: np.ndarray) -> np.ndarray:
    """Decode normalized integers to float32 as glTF specifies."""
    info = np.iinfo(values.dtype)
    if info.min == 0:
        return values.astype(np.float32) / np.float32(info.max)
    return np.maximum(values.astype(np.float32) / np.float32(info.max), np.float32(-1.0))


def quantize_normalized(values: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """Encode floats as normalized integers of ``dtype`` (round to nearest, clamped to the valid range)."""
    info = np.iinfo(dtype)
    low = 0.0 if info.min == 0 else -1.0
    scaled = np.rint(np.clip(np.asarray(values, dtype=np.float64), low, 1.0) * info.max)
    return scaled.astype(dtype)


def read_elements(view: memoryview | bytes, offset: int, count: int, stride: int, layout: Layout) -> np.ndarray:
    """Read ``count`` elements starting at ``offset`` in ``view``; bounds are checked before any copy."""
    if count == 0:
        return np.zeros((0, *layout.shape), dtype=layout.dtype)
    needed = offset + stride * (count - 1) + layout.element_bytes
    if offset < 0 or needed > len(view):
        raise ToonprepError(f"reads {needed} bytes but the bufferView holds {len(view)}")
    raw = np.frombuffer(view, dtype=np.uint8)
    if len(layout.shape) == 2:
        rows, cols = layout.shape
        strided = np.lib.stride_tricks.as_strided(
            raw[offset:].view(np.uint8),
            shape=(count, cols, rows * layout.dtype.itemsize),
            strides=(stride, layout.column_bytes, 1),
        )
        values = np.ascontiguousarray(strided).view(layout.dtype).reshape(count, cols, rows)
        return values.transpose(0, 2, 1).copy()
    width = layout.shape[0] if layout.shape else 1
    strided = np.lib.stride_tricks.as_strided(raw[offset:], shape=(count, layout.element_bytes), strides=(stride, 1))
    values = np.ascontiguousarray(strided).view(layout.dtype).reshape(count, width)
    return values.reshape(count, *layout.shape) if layout.shape else values.reshape(count)


def pack_elements(values: np.ndarray, layout: Layout, stride: int) -> bytes:
    """Pack an array of ``layout`` elements into bytes with the given element stride (padding zeroed)."""
    values = np.ascontiguousarray(values, dtype=layout.dtype)
    count = values.shape[0]
    if len(layout.shape) < 2 and stride == layout.element_bytes:
        return values.tobytes()  # already the packed layout: one copy, no zeroed staging array
    out = np.zeros((count, stride), dtype=np.uint8)
    if len(layout.shape) == 2:
        rows, cols = layout.shape
        columns = values.reshape(count, rows, cols).transpose(0, 2, 1)
        column_size = rows * layout.dtype.itemsize
        for col in range(cols):
            start = col * layout.column_bytes
            out[:, start : start + column_size] = (
                np.ascontiguousarray(columns[:, col, :]).view(np.uint8).reshape(count, column_size)
            )
    else:
        out[:, : layout.element_bytes] = values.reshape(count, -1).view(np.uint8).reshape(count, -1)
    return out.tobytes()


def element_stride(layout: Layout, vertex_attribute: bool) -> int:
    """Tight stride, padded to a multiple of 4 for vertex attributes (glTF 2.0 §3.6.2.4)."""
    if vertex_attribute:
        return layout.element_bytes + (-layout.element_bytes % 4)
    return layout.element_bytes


def value_bounds(values: np.ndarray) -> tuple[list[Any], list[Any]]:
    """Component-wise ``(min, max)`` as JSON lists (ints stay ints, floats are float32-exact)."""
    flat = values.reshape(values.shape[0], -1)
    if flat.shape[0] == 0:
        return [], []
    low, high = flat.min(axis=0), flat.max(axis=0)
    if np.issubdtype(flat.dtype, np.integer):
        return [int(v) for v in low], [int(v) for v in high]
    return [float(v) for v in low], [float(v) for v in high]
