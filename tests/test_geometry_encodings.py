"""Encodings: known octahedral codes, round-trip error bounds (hypothesis), glTF unorm rounding and decode."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from toonprep.errors import ToonprepError
from toonprep.geometry.encodings import (
    decode_color_to_unit,
    dequantize_unorm,
    encode_unit_to_color,
    octahedral_decode,
    octahedral_decode_unorm,
    octahedral_encode,
    octahedral_encode_unorm,
    quantize_unorm,
)

# A direction in every octant, near axes, on the equator and in general position.
directions = arrays(np.float64, (16, 3), elements=st.floats(-1, 1)).filter(
    lambda a: bool((np.linalg.norm(a, axis=1) > 1e-3).all())
)


def angle_degrees(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), (a * b).sum(1)))


def test_octahedral_codes_of_the_axes():
    axes = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [0, 0, 0]], float)
    expected = [[1, 0], [-1, 0], [0, 1], [0, -1], [0, 0], [1, 1], [0, 0]]
    np.testing.assert_array_equal(octahedral_encode(axes), expected)
    np.testing.assert_array_equal(octahedral_decode(np.array(expected, float))[:6], axes[:6])


def test_octahedral_upper_hemisphere_is_the_l1_projection():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(1000, 3))
    v[:, 2] = np.abs(v[:, 2])
    np.testing.assert_allclose(octahedral_encode(v), v[:, :2] / np.abs(v).sum(1, keepdims=True), atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(directions)
def test_octahedral_round_trip_bounds(v):
    coordinates = octahedral_encode(v)
    assert np.all(np.abs(coordinates) <= 1.0)
    assert angle_degrees(octahedral_decode(coordinates), v).max() < 1e-4
    for bits, bound in ((16, 0.003), (8, 0.7)):
        codes = octahedral_encode_unorm(v, bits)
        assert codes.dtype == (np.uint16 if bits == 16 else np.uint8)
        assert angle_degrees(octahedral_decode_unorm(codes), v).max() < bound


@settings(max_examples=60, deadline=None)
@given(directions)
def test_precise_octahedral_codes_beat_plain_rounding(v):
    for bits in (8, 16):
        plain = quantize_unorm(octahedral_encode(v) * 0.5 + 0.5, bits)
        precise = octahedral_encode_unorm(v, bits)
        assert np.all(np.abs(precise.astype(int) - np.rint((octahedral_encode(v) * 0.5 + 0.5) * (2**bits - 1))) <= 1)
        assert np.all(angle_degrees(octahedral_decode_unorm(precise), v)
                      <= angle_degrees(octahedral_decode_unorm(plain), v) + 1e-5)


@settings(max_examples=60, deadline=None)
@given(directions)
def test_color_round_trip_bounds(v):
    unit = v / np.linalg.norm(v, axis=1, keepdims=True)
    color = encode_unit_to_color(unit)
    assert np.all((color >= 0) & (color <= 1))
    np.testing.assert_allclose(decode_color_to_unit(color), unit, atol=1e-6)
    for bits, bound in ((16, 0.002), (8, 0.45)):
        decoded = decode_color_to_unit(dequantize_unorm(quantize_unorm(color, bits)))
        assert angle_degrees(decoded, unit).max() < bound


def test_unorm_rounds_to_nearest_and_decodes_like_gltf():
    values = np.array([0.0, 0.5 / 255 - 1e-9, 0.5 / 255 + 1e-9, 0.2, 1.0, -3.0, 7.0])
    np.testing.assert_array_equal(quantize_unorm(values, 8), [0, 0, 1, 51, 255, 0, 255])
    np.testing.assert_array_equal(quantize_unorm(np.array([0.5]), 16), [32768])  # 32767.5 rounds half up
    codes8 = np.arange(256, dtype=np.uint8)
    np.testing.assert_array_equal(dequantize_unorm(codes8), (codes8 / 255.0).astype(np.float32))
    codes16 = np.array([0, 1, 32768, 65535], dtype=np.uint16)
    np.testing.assert_array_equal(dequantize_unorm(codes16), (codes16 / 65535.0).astype(np.float32))
    np.testing.assert_array_equal(quantize_unorm(dequantize_unorm(codes8), 8), codes8)


@pytest.mark.parametrize(
    "call",
    [
        lambda: octahedral_encode(np.array([[np.nan, 0, 1]])),
        lambda: octahedral_encode(np.zeros((3, 2))),
        lambda: octahedral_encode_unorm(np.zeros((3, 3)), bits=10),
        lambda: octahedral_decode_unorm(np.zeros((3, 2), np.int32)),
        lambda: encode_unit_to_color(np.array([[2.0, 0, 0]])),
        lambda: dequantize_unorm(np.zeros(3, np.float32)),
    ],
)
def test_bad_input_is_refused(call):
    with pytest.raises(ToonprepError):
        call()
