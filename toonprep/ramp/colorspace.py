"""Colour spaces for ramps: the sRGB transfer function, linear sRGB <-> OKLab <-> OKLCh, colour parsing.

Conventions: colours are float64 arrays whose last axis is 3. "Linear" means linear-light sRGB
(Rec. 709 primaries, D65 white), nominally in [0, 1]; "encoded" means the sRGB transfer function
applied (what a hex code or an 8-bit sRGB texel holds, divided by 255). OKLab is Björn Ottosson's
(2020) perceptual space: L in [0, 1] for the sRGB gamut, a and b around [-0.4, 0.4]. OKLCh is its
polar form: lightness L, chroma C = hypot(a, b), hue h in degrees in [0, 360).
"""

import re

import numpy as np

from toonprep.errors import ToonprepError

# Linear sRGB -> LMS cone response, and the cube-rooted LMS -> Lab, from Ottosson's OKLab post.
_RGB_TO_LMS = np.array(
    [
        [0.4122214708, 0.5363325363, 0.0514459929],
        [0.2119034982, 0.6806995451, 0.1073969566],
        [0.0883024619, 0.2817188376, 0.6299787005],
    ]
)
_LMS_TO_LAB = np.array(
    [
        [0.2104542553, 0.7936177850, -0.0040720468],
        [1.9779984951, -2.4285922050, 0.4505937099],
        [0.0259040371, 0.7827717662, -0.8086757660],
    ]
)
# Exact inverses (rather than the rounded published ones) so that a round trip is lossless.
_LMS_TO_RGB = np.linalg.inv(_RGB_TO_LMS)
_LAB_TO_LMS = np.linalg.inv(_LMS_TO_LAB)


def srgb_to_linear(encoded: np.ndarray) -> np.ndarray:
    """Decode sRGB-encoded values (any shape, nominally [0, 1]) to linear light (IEC 61966-2-1)."""
    c = np.asarray(encoded, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((np.maximum(c, 0.04045) + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """Encode linear-light values (any shape) with the sRGB transfer function; negatives map to 0 or below."""
    c = np.asarray(linear, dtype=np.float64)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * np.maximum(c, 0.0031308) ** (1.0 / 2.4) - 0.055)


def linear_to_oklab(rgb: np.ndarray) -> np.ndarray:
    """Linear sRGB (..., 3) -> OKLab (..., 3) as (L, a, b)."""
    lms = np.asarray(rgb, dtype=np.float64) @ _RGB_TO_LMS.T
    return np.cbrt(lms) @ _LMS_TO_LAB.T


def oklab_to_linear(lab: np.ndarray) -> np.ndarray:
    """OKLab (..., 3) -> linear sRGB (..., 3); out-of-gamut results are returned unclipped."""
    lms = (np.asarray(lab, dtype=np.float64) @ _LAB_TO_LMS.T) ** 3
    return lms @ _LMS_TO_RGB.T


def oklab_to_oklch(lab: np.ndarray) -> np.ndarray:
    """OKLab (..., 3) -> OKLCh (..., 3) as (L, C, h in degrees [0, 360))."""
    lab = np.asarray(lab, dtype=np.float64)
    hue = np.degrees(np.arctan2(lab[..., 2], lab[..., 1])) % 360.0
    return np.stack([lab[..., 0], np.hypot(lab[..., 1], lab[..., 2]), hue], axis=-1)


def oklch_to_oklab(lch: np.ndarray) -> np.ndarray:
    """OKLCh (..., 3) with hue in degrees -> OKLab (..., 3)."""
    lch = np.asarray(lch, dtype=np.float64)
    hue = np.radians(lch[..., 2])
    return np.stack([lch[..., 0], lch[..., 1] * np.cos(hue), lch[..., 1] * np.sin(hue)], axis=-1)


_HEX = re.compile(r"#([0-9a-fA-F]{3}|[0-9a-fA-F]{6})")


def parse_color(text: str) -> np.ndarray:
    """Parse one colour and return it as linear sRGB, float64 (3,).

    Accepted forms: ``#rgb`` and ``#rrggbb`` hex codes, and ``r,g,b`` with three floats in [0, 1].
    Both forms are sRGB-encoded (as a colour picker shows them): ``0.5,0.5,0.5`` is ``#808080``
    (up to rounding), not linear 0.5. Anything else raises :class:`ToonprepError`.
    """
    text = text.strip()
    match = _HEX.fullmatch(text)
    if match:
        digits = match.group(1)
        if len(digits) == 3:
            digits = "".join(d * 2 for d in digits)
        encoded = np.array([int(digits[i : i + 2], 16) for i in (0, 2, 4)], dtype=np.float64) / 255.0
        return srgb_to_linear(encoded)
    parts = text.split(",")
    try:
        encoded = np.array([float(p) for p in parts], dtype=np.float64)
    except ValueError:
        encoded = np.empty(0)
    if encoded.shape != (3,) or not np.all((encoded >= 0.0) & (encoded <= 1.0)):
        raise ToonprepError(f"bad colour {text!r}: expected #rgb, #rrggbb or r,g,b with floats in 0..1")
    return srgb_to_linear(encoded)
