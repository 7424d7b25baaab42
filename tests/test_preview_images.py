"""PNG/GIF encoding and side-by-side layout, checked by decoding with Pillow."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image, ImageSequence

from toonprep.errors import ToonprepError
from toonprep.preview.images import decode_image, encode_gif, encode_png, side_by_side


def random_image(height, width, channels=4, seed=0):
    return np.random.default_rng(seed).integers(0, 256, size=(height, width, channels), dtype=np.uint8)


def test_png_round_trip_keeps_every_byte():
    image = random_image(17, 31)
    assert np.array_equal(decode_image(encode_png(image)), image)
    rgb = random_image(5, 6, 3)
    decoded = decode_image(encode_png(rgb))
    assert np.array_equal(decoded[..., :3], rgb) and (decoded[..., 3] == 255).all()


def test_gif_has_every_frame_with_exact_toon_colours():
    palette = np.array([[20, 30, 40], [200, 100, 50], [255, 255, 255]], np.uint8)
    rng = np.random.default_rng(1)
    frames = [palette[rng.integers(0, 3, size=(24, 32))] for _ in range(5)]
    with Image.open(io.BytesIO(encode_gif(frames, frame_ms=50))) as gif:
        decoded = [np.asarray(frame.convert("RGB")) for frame in ImageSequence.Iterator(gif)]
        assert gif.info["duration"] == 50 and gif.info["loop"] == 0
    assert len(decoded) == 5
    for frame, back in zip(frames, decoded, strict=True):
        assert np.array_equal(frame, back)


def test_side_by_side_places_images_with_gap():
    a, b = random_image(10, 4, seed=1), random_image(6, 3, seed=2)
    canvas = side_by_side([a, b], gap=2, fill=(9, 8, 7, 6))
    assert canvas.shape == (10, 9, 4)
    assert np.array_equal(canvas[:, :4], a)
    assert np.array_equal(canvas[:6, 6:], b)
    assert (canvas[:, 4:6] == (9, 8, 7, 6)).all() and (canvas[6:, 6:] == (9, 8, 7, 6)).all()


def test_bad_images_are_refused():
    with pytest.raises(ToonprepError):
        encode_png(np.zeros((4, 4), np.uint8))
    with pytest.raises(ToonprepError):
        decode_image(b"not a png")
    with pytest.raises(ToonprepError):
        encode_gif([random_image(4, 4), random_image(5, 4)])
    with pytest.raises(ToonprepError):
        side_by_side([])
