"""Ramps to texels: colour stops or the banded shader's quantization, sampled at texel centres.

A ramp maps a lighting term u in [0, 1] (plain Lambert ``max(N·L, 0)`` or half-Lambert
``0.5·N·L + 0.5``, see :data:`Indexing`) to a linear-sRGB colour that the shader multiplies with
the base colour. Baked into W texels, texel i covers u in [i/W, (i+1)/W] and holds the ramp's value
at the texel centre (i + 0.5)/W, so a shader that samples with nearest filtering and clamping
reads the ramp at the centre of whichever texel u falls in.

Interpolation between stops (:data:`Interpolation`):

- ``constant``: hard bands. The colour of a stop holds from its position up to (not including)
  the next stop's position; before the first stop the first colour holds, after the last the last.
- ``linear``: straight mix of the two neighbouring stops, t = (u - p_k) / (p_k+1 - p_k).
- ``smooth``: the same mix with t replaced by smoothstep(t) = t²(3 - 2t), so the ramp is flat
  at every stop and changes fastest halfway between: soft bands rather than a gradient.

The mix happens in the blend space (:data:`BlendSpace`): ``srgb`` (the encoded values, as most
image editors blend), ``linear`` (linear light) or ``oklab`` (perceptual; no muddy or dark
mid-tones between saturated colours). Two stops at the same position make a hard edge inside a
linear or smooth ramp. Results are clipped to [0, 1] in linear sRGB (OKLab mixes of in-gamut
colours can leave the gamut slightly).
"""

from dataclasses import dataclass, field
from typing import Literal, get_args

import numpy as np

from toonprep.errors import ToonprepError, require
from toonprep.ramp.colorspace import (
    linear_to_oklab,
    linear_to_srgb,
    oklab_to_linear,
    oklab_to_oklch,
    oklch_to_oklab,
    parse_color,
    srgb_to_linear,
)

Interpolation = Literal["constant", "linear", "smooth"]
BlendSpace = Literal["srgb", "linear", "oklab"]
#: Which lighting term indexes the ramp: ``lambert`` u = max(N·L, 0), ``half-lambert`` u = 0.5·N·L + 0.5.
Indexing = Literal["lambert", "half-lambert"]
INTERPOLATIONS: tuple[str, ...] = get_args(Interpolation)
BLEND_SPACES: tuple[str, ...] = get_args(BlendSpace)
INDEXINGS: tuple[str, ...] = get_args(Indexing)

#: Largest ramp width or height in texels (the common GPU texture limit).
MAX_SIZE = 16384
#: OKLCh hue (degrees) that shadows turn toward under a hue shift: that of sRGB blue (#0000ff), about 264°.
COOL_HUE = 264.0
#: OKLCh hue (degrees) that lights turn toward under a hue shift: that of sRGB orange (#ffa500), about 70°.
WARM_HUE = 70.0

# For each blend space: linear sRGB -> blend space, and back.
_BLEND = {
    "srgb": (linear_to_srgb, srgb_to_linear),
    "linear": (np.asarray, np.asarray),
    "oklab": (linear_to_oklab, oklab_to_linear),
}


def texel_centres(width: int) -> np.ndarray:
    """Return the u coordinates (i + 0.5)/width of the texel centres, float64 (width,).

    Each is one correctly rounded division (2i + 1)/(2·width), so a centre that equals a stop
    position or band edge as a rational number also equals it as a float.
    """
    require(1 <= width <= MAX_SIZE, f"ramp width must be 1..{MAX_SIZE} texels, got {width}")
    return np.arange(1, 2 * width, 2, dtype=np.float64) / (2 * width)


def parse_stops(text: str) -> tuple[np.ndarray, np.ndarray]:
    """Parse ``"0:#1b1d3a,0.5:#f2c6a0,1:1,1,1"`` into positions float64 (K,) and linear colours float64 (K, 3).

    Stops are separated by commas; a comma-separated piece without a ``:`` continues the colour of
    the stop before it, which lets ``r,g,b`` colours (see :func:`parse_color`) sit in the list.
    Positions are validated by :class:`StopRamp`; a malformed list raises :class:`ToonprepError`.
    """
    groups: list[list[str]] = []
    for piece in text.split(","):
        if ":" in piece:
            groups.append([piece])
        else:
            require(bool(groups), f"bad stop list {text!r}: expected position:colour, ...")
            groups[-1].append(piece)
    require(bool(groups), f"bad stop list {text!r}: expected position:colour, ...")
    positions = []
    colors = []
    for group in groups:
        position, first = group[0].split(":", 1)
        try:
            positions.append(float(position))
        except ValueError:
            raise ToonprepError(f"bad stop position {position.strip()!r} in {text!r}") from None
        colors.append(parse_color(",".join([first, *group[1:]])))
    return np.array(positions, dtype=np.float64), np.array(colors, dtype=np.float64)


def check_color(color: np.ndarray, what: str) -> np.ndarray:
    """Return ``color`` as float64 (3,) linear sRGB, or raise :class:`ToonprepError` unless finite and in [0, 1]."""
    color = np.asarray(color, dtype=np.float64)
    require(color.shape == (3,) and bool(np.all((color >= 0.0) & (color <= 1.0))), f"bad {what}: {color}")
    return color


@dataclass(frozen=True, eq=False)
class StopRamp:
    """A ramp through colour stops.

    ``positions`` float64 (K,), K >= 1, non-decreasing, each in [0, 1]; ``colors`` float64 (K, 3)
    linear sRGB in [0, 1]. Construction validates and raises :class:`ToonprepError` on bad input.
    """

    positions: np.ndarray
    colors: np.ndarray
    interpolation: Interpolation = "linear"
    blend_space: BlendSpace = "oklab"

    def __post_init__(self) -> None:
        positions = np.asarray(self.positions, dtype=np.float64)
        colors = np.asarray(self.colors, dtype=np.float64)
        require(positions.ndim == 1 and positions.size >= 1, "a ramp needs at least one stop")
        require(colors.shape == (positions.size, 3), "each stop needs one r,g,b colour")
        outside = positions[~((positions >= 0.0) & (positions <= 1.0))]
        if outside.size:
            raise ToonprepError(f"stop position {outside[0]:g} is outside 0..1")
        unsorted = np.flatnonzero(np.diff(positions) < 0.0)
        if unsorted.size:
            i = unsorted[0]
            raise ToonprepError(f"stops are not sorted by position: {positions[i + 1]:g} comes after {positions[i]:g}")
        require(bool(np.all((colors >= 0.0) & (colors <= 1.0))), "stop colours must lie in 0..1")
        require(self.interpolation in INTERPOLATIONS, f"unknown interpolation {self.interpolation!r}")
        require(self.blend_space in BLEND_SPACES, f"unknown blend space {self.blend_space!r}")
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "colors", colors)

    def sample(self, u: np.ndarray) -> np.ndarray:
        """Evaluate at u (any shape, clipped to [0, 1]); returns linear sRGB float64 (*u.shape, 3)."""
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        last = self.positions.size - 1
        # Index of the last stop at or before u (-1 before the first stop).
        index = np.searchsorted(self.positions, u, side="right") - 1
        if self.interpolation == "constant":
            return self.colors[np.maximum(index, 0)]
        lo = np.clip(index, 0, last)
        hi = np.minimum(lo + 1, last)
        span = self.positions[hi] - self.positions[lo]
        t = np.where(span > 0.0, (u - self.positions[lo]) / np.where(span > 0.0, span, 1.0), 0.0)
        t = np.clip(t, 0.0, 1.0)
        if self.interpolation == "smooth":
            t = t * t * (3.0 - 2.0 * t)
        to_blend, from_blend = _BLEND[self.blend_space]
        ends = to_blend(self.colors)
        mixed = ends[lo] + (ends[hi] - ends[lo]) * t[..., None]
        return np.clip(from_blend(mixed), 0.0, 1.0)

    def key_colors(self) -> np.ndarray:
        """The colours that span the ramp (its stops), linear float64 (K, 3); used to scale hue shifts."""
        return self.colors


@dataclass(frozen=True, eq=False)
class BandRamp:
    """The seed shader's quantization as a ramp: intensity ``v = max(ceil(u·bands)/bands, floor)``.

    The colour is ``shadow_color + (light_color - shadow_color)·v`` in linear sRGB; with the
    defaults (black, white) it is the grey v itself, so a shader that multiplies by the ramp
    reproduces the banded shader exactly at texel centres (and everywhere, under nearest filtering,
    when the width is a multiple of ``bands``, which puts the band edges on texel edges).
    """

    bands: int
    floor: float = 0.12
    shadow_color: np.ndarray = field(default_factory=lambda: np.zeros(3))
    light_color: np.ndarray = field(default_factory=lambda: np.ones(3))

    def __post_init__(self) -> None:
        require(
            isinstance(self.bands, int) and 1 <= self.bands <= MAX_SIZE,
            f"bands must be 1..{MAX_SIZE}, got {self.bands}",
        )
        require(0.0 <= self.floor <= 1.0, f"floor must be in 0..1, got {self.floor:g}")
        object.__setattr__(self, "shadow_color", check_color(self.shadow_color, "shadow colour"))
        object.__setattr__(self, "light_color", check_color(self.light_color, "light colour"))

    def intensity(self, u: np.ndarray) -> np.ndarray:
        """``max(ceil(u·bands)/bands, floor)`` for u (any shape, clipped to [0, 1]); float64, same shape.

        ceil(u·B) is counted as the number of band edges j/B (j = 0..B-1) strictly below u, which is
        exact in floating point: a texel centre that lies on an edge gets the band ending there.
        """
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        edges = np.arange(self.bands, dtype=np.float64) / self.bands
        return np.maximum(np.searchsorted(edges, u, side="left") / self.bands, self.floor)

    def sample(self, u: np.ndarray) -> np.ndarray:
        """Evaluate at u (any shape); returns linear sRGB float64 (*u.shape, 3)."""
        v = self.intensity(u)[..., None]
        return self.shadow_color + (self.light_color - self.shadow_color) * v

    def key_colors(self) -> np.ndarray:
        """The darkest and brightest band colours, linear float64 (2, 3); used to scale hue shifts."""
        return self.sample(np.array([0.0, 1.0]))


def default_indexing(source: StopRamp | BandRamp) -> Indexing:
    """The indexing a ramp gets unless told: ``lambert`` for bands (as the banded shader), else ``half-lambert``."""
    return "lambert" if isinstance(source, BandRamp) else "half-lambert"


def shift_hues(colors: np.ndarray, degrees: float, lightness_range: tuple[float, float]) -> np.ndarray:
    """Turn dark colours' hues toward :data:`COOL_HUE` and light colours' toward :data:`WARM_HUE`, in OKLCh.

    ``colors`` linear sRGB (..., 3). Each colour's OKLab lightness L gives a weight
    w = 2·(L - lo)/(hi - lo) - 1 clipped to [-1, 1] over ``lightness_range = (lo, hi)``; its hue
    turns by |w|·degrees toward the cool hue (w < 0) or the warm hue (w > 0), along the shorter
    way round and never past the target. Lightness and chroma are kept, so greys stay grey; the
    result is clipped to [0, 1] in linear sRGB. ``degrees`` >= 0; with hi <= lo nothing changes.
    """
    lo, hi = lightness_range
    if hi <= lo or degrees == 0.0:
        return np.asarray(colors, dtype=np.float64)
    lch = oklab_to_oklch(linear_to_oklab(colors))
    weight = np.clip(2.0 * (lch[..., 0] - lo) / (hi - lo) - 1.0, -1.0, 1.0)
    target = np.where(weight < 0.0, COOL_HUE, WARM_HUE)
    towards = (target - lch[..., 2] + 180.0) % 360.0 - 180.0
    turn = np.sign(towards) * np.minimum(np.abs(towards), np.abs(weight) * degrees)
    lch[..., 2] += turn
    return np.clip(oklab_to_linear(oklch_to_oklab(lch)), 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class RampSpec:
    """Everything needed to bake one ramp and to tell a shader how to read it.

    ``source``: the stops or bands. ``hue_shift``: degrees for :func:`shift_hues` (0..180), with the
    lightness range of the source's key colours. ``indexing``: the lighting term the shader looks
    the ramp up with. ``scale``: what the shader multiplies the lookup by (1; 2 for a TF2-style
    lightwarp, where linear 0.5 is neutral, as Source's ``2 * tex1D(warp, x)``).
    """

    source: StopRamp | BandRamp
    indexing: Indexing
    hue_shift: float = 0.0
    scale: float = 1.0

    def __post_init__(self) -> None:
        require(self.indexing in INDEXINGS, f"unknown indexing {self.indexing!r}: use lambert or half-lambert")
        require(0.0 <= self.hue_shift <= 180.0, f"hue shift must be in 0..180 degrees, got {self.hue_shift:g}")
        require(0.0 < self.scale <= 16.0, f"scale must be in (0, 16], got {self.scale:g}")

    def sample(self, u: np.ndarray) -> np.ndarray:
        """Evaluate at u (any shape); returns linear sRGB float64 (*u.shape, 3) in [0, 1]."""
        colors = self.source.sample(u)
        if self.hue_shift == 0.0:
            return colors
        key = linear_to_oklab(self.source.key_colors())[:, 0]
        return shift_hues(colors, self.hue_shift, (float(key.min()), float(key.max())))


def bake_ramp(spec: RampSpec, width: int, height: int = 1) -> np.ndarray:
    """Bake ``spec`` at the texel centres: linear sRGB float64 (height, width, 3), every row the same.

    One exception: a Lambert-indexed band ramp holds the value at u = 0 in texel 0, because every unlit pixel
    (``N·L <= 0``, so ``I = 0``) reads texel 0 and the banded shader gives the floor there, not the first band.
    """
    require(1 <= height <= MAX_SIZE, f"ramp height must be 1..{MAX_SIZE} texels, got {height}")
    u = texel_centres(width)
    if isinstance(spec.source, BandRamp) and spec.indexing == "lambert":
        u[0] = 0.0
    row = spec.sample(u)
    return np.ascontiguousarray(np.broadcast_to(row, (height, width, 3)))
