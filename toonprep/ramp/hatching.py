"""Tonal art maps (TAMs) for hatching: one stroke texture per tone level (Praun et al., SIGGRAPH 2001).

A TAM is a list of tone levels ``k = 0..K-1`` with requested ink coverages ``tones[k]`` (ascending, in (0, 1)),
each stored at several mip levels ``m = 0..M-1`` (``size >> m`` texels a side, down to ``min_size``). The two
properties that make it a TAM, and that :func:`bake_tam` guarantees by construction:

- **Nesting**: every ink texel of level k is ink in level k+1, at every mip level. All levels draw a *prefix*
  of one stroke sequence: level k at mip m is the first ``counts[m][k]`` strokes, and counts grow with k.
- **Mip consistency**: every mip level draws strokes from the same families (same texture-space centre, angle
  and length of stroke i) with the same width in *texels*, so strokes stay crisp when the texture is minified
  instead of fading to grey as a box-filtered mip would. A coarse mip therefore needs fewer strokes for the same
  tone: counts are chosen per mip, and cross strokes join at the same tone at every mip.

Tone matching: at each (level, mip), the count is the prefix length whose ink coverage (mean of the binary ink
mask) is closest to the requested tone; the error is at most half the area of one stroke (about 1% at 32²).

Strokes are straight bars (length ``stroke_length`` times the texture side, width ``stroke_width`` texels),
centred on a jittered R2 low-discrepancy sequence so they spread evenly, at ``angle`` ± ``angle_jitter``
degrees. With ``cross_hatch = t``, tones darker than t (coverage above t) interleave a second stroke family at
``angle + cross_angle``. Textures wrap (tileable). Pixel ink is a point test at texel centres: distance along
the stroke ≤ half its length and across it ≤ half its width. Rasterisation is vectorised over strokes × a window
of texels; the sequence is deterministic for a given ``seed``.

Image convention: ink arrays are bool (K, R, R), row 0 = top; :func:`tam_images` gives the greyscale texture
(1 = paper, 0 = ink) a shader samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toonprep.errors import ToonprepError, require

_PLASTIC = 1.324717957244746  # the R2 sequence's generator: x_n = frac(0.5 + n / g, 0.5 + n / g^2)
MAX_TONE = 0.95


def even_tones(levels: int, darkest: float = 0.85) -> tuple[float, ...]:
    """``levels`` evenly spaced ink coverages up to ``darkest``: darkest·(k+1)/levels, rounded to 4 places."""
    return tuple(round(darkest * (k + 1) / levels, 4) for k in range(levels))


@dataclass(frozen=True)
class HatchSpec:
    """What a TAM looks like. Tones are ink coverages in (0, MAX_TONE]; sizes in texels; angles in degrees."""

    tones: tuple[float, ...] = even_tones(6)
    size: int = 256
    min_size: int = 32
    stroke_width: float = 1.5
    stroke_length: float = 0.3
    angle: float = 45.0
    angle_jitter: float = 4.0
    cross_hatch: float | None = 0.5
    cross_angle: float = 90.0
    seed: int = 1

    def check(self) -> None:
        """Raise :class:`ToonprepError` for values no TAM can be made of."""
        tones = np.asarray(self.tones, dtype=np.float64)
        require(1 <= tones.size <= 16, f"a TAM needs 1..16 tone levels, got {tones.size}")
        require(bool(np.all(np.isfinite(tones))) and bool(np.all((tones > 0) & (tones <= MAX_TONE))),
                f"hatching tones must be ink coverages in (0, {MAX_TONE}], got {list(self.tones)}")
        require(bool(np.all(np.diff(tones) > 0)), f"hatching tones must increase, got {list(self.tones)}")
        require(self.size in {2**p for p in range(4, 13)},
                f"hatching size must be a power of two 16..4096, got {self.size}")
        require(self.min_size in {2**p for p in range(3, 13)} and self.min_size <= self.size,
                f"hatching min size must be a power of two 8..size, got {self.min_size}")
        require(0.5 <= self.stroke_width <= self.min_size / 4,
                f"stroke width must be 0.5..{self.min_size / 4:g} texels (a quarter of the smallest mip), "
                f"got {self.stroke_width}")
        require(0.02 <= self.stroke_length <= 0.5,
                f"stroke length must be 0.02..0.5 of the texture, got {self.stroke_length}")
        require(0 <= self.angle_jitter <= 45, f"angle jitter must be 0..45 degrees, got {self.angle_jitter}")
        require(self.cross_hatch is None or 0 <= self.cross_hatch < MAX_TONE,
                f"cross-hatch tone must be in 0..{MAX_TONE}, got {self.cross_hatch}")


@dataclass(frozen=True)
class Tam:
    """A baked TAM. ``ink[m]`` is bool (K, R_m, R_m) for mip m; ``coverage[m][k]`` its measured tone;
    ``counts[m][k]`` the number of strokes of the sequence it draws."""

    spec: HatchSpec
    ink: tuple[np.ndarray, ...]
    coverage: np.ndarray  # (M, K)
    counts: np.ndarray  # (M, K) int

    @property
    def sizes(self) -> list[int]:
        return [level.shape[1] for level in self.ink]


def _strokes(spec: HatchSpec, count: int, family: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` strokes of one family: centres (n, 2) in [0, 1)², unit directions (n, 2), lengths (n,) in
    texture units. Deterministic in (seed, family)."""
    rng = np.random.default_rng([spec.seed, family])
    n = np.arange(count, dtype=np.float64) + 1.0 + 7919.0 * family  # another stretch of R2 per family
    alpha = np.array([1.0 / _PLASTIC, 1.0 / _PLASTIC**2])
    centres = np.mod(0.5 + n[:, None] * alpha + rng.uniform(-0.15, 0.15, (count, 2)) / np.sqrt(count + 1.0), 1.0)
    base = spec.angle + (spec.cross_angle if family else 0.0)
    theta = np.radians(base + rng.uniform(-spec.angle_jitter, spec.angle_jitter, count))
    directions = np.stack([np.cos(theta), -np.sin(theta)], axis=1)  # image rows grow downward: angle is CCW on screen
    lengths = spec.stroke_length * rng.uniform(0.85, 1.15, count)
    return centres, directions, lengths


def _first_stroke(centres, directions, lengths, width: float, size: int) -> np.ndarray:
    """(size*size,) int: index of the first stroke covering each texel (len(centres) where none does).

    Each stroke is walked along its major axis one texel at a time; the few texels across it at each step are
    candidates for the exact point test, so the work per stroke is about its length times its width.
    """
    count = len(centres)
    first = np.full(size * size, count, dtype=np.int64)
    if count == 0:
        return first
    c = centres * size
    steep = np.abs(directions[:, 1]) > np.abs(directions[:, 0])
    major = np.where(steep, 1, 0)  # walk along y for steep strokes, else along x
    d_major = np.abs(np.take_along_axis(directions, major[:, None], axis=1)[:, 0])
    half = 0.5 * lengths * size
    span = half * d_major + 0.5 * width + 1.0  # reach along the major axis
    band = 0.5 * width / d_major + 1.0  # reach across it, around the centre line
    steps = np.arange(-int(np.ceil(span.max())), int(np.ceil(span.max())) + 1)
    across = np.arange(-int(np.ceil(band.max())), int(np.ceil(band.max())) + 1)
    chunk = max(1, 3_000_000 // (steps.size * across.size))
    for start in range(0, count, chunk):  # a loop over chunks of strokes; each chunk is one array expression
        sl = slice(start, start + chunk)
        cs, ds, st = c[sl], directions[sl], steep[sl]
        cm = np.where(st, cs[:, 1], cs[:, 0])  # centre along the major axis
        cn = np.where(st, cs[:, 0], cs[:, 1])
        dm = np.where(st, ds[:, 1], ds[:, 0])
        dn = np.where(st, ds[:, 0], ds[:, 1])
        pm = np.floor(cm)[:, None] + steps  # (n, S) texels along the major axis
        line = cn[:, None] + (pm + 0.5 - cm[:, None]) * (dn / dm)[:, None]  # centre line across, at each step
        pn = np.floor(line)[:, :, None] + across  # (n, S, A)
        pm = np.broadcast_to(pm[:, :, None], pn.shape)
        x = np.where(st[:, None, None], pn, pm)
        y = np.where(st[:, None, None], pm, pn)
        dx, dy = x + 0.5 - cs[:, 0, None, None], y + 0.5 - cs[:, 1, None, None]
        along = dx * ds[:, 0, None, None] + dy * ds[:, 1, None, None]
        side = dy * ds[:, 0, None, None] - dx * ds[:, 1, None, None]
        inside = (np.abs(along) <= half[sl, None, None]) & (np.abs(side) <= 0.5 * width)
        texel = (np.mod(y[inside], size) * size + np.mod(x[inside], size)).astype(np.int64)
        stroke = np.broadcast_to(np.arange(start, start + len(cs))[:, None, None], inside.shape)[inside]
        np.minimum.at(first, texel, stroke)
    return first


def _coverage_curve(first: np.ndarray, count: int) -> np.ndarray:
    """(count+1,) coverage of the first n strokes, n = 0..count."""
    return np.concatenate([[0.0], np.cumsum(np.bincount(first, minlength=count + 1)[:count]) / first.size])


def _sequence(spec: HatchSpec, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stroke sequence every level of the mip ``size`` draws a prefix of (centres, directions, lengths).

    Without cross-hatching it is the first family, the same at every mip. With it: the first family's strokes
    until they alone cover ``cross_hatch`` at this mip, then both families alternating (so the cross strokes
    join at the same tone at every mip; strokes are the same objects at every mip).
    """
    area = spec.stroke_length * spec.stroke_width / spec.size  # one stroke's share of the finest texture
    need = int(np.ceil(-np.log(1.0 - max(spec.tones)) / area * 1.6)) + 64  # Poisson coverage estimate, margin
    families = [_strokes(spec, need, 0)]
    if spec.cross_hatch is None:
        return families[0]
    main, cross = families[0], _strokes(spec, need, 1)
    curve = _coverage_curve(_first_stroke(*main, spec.stroke_width, size), need)
    split = min(int(np.searchsorted(curve, spec.cross_hatch)), need)  # the first family alone reaches that tone
    rest = need - split
    # main[:split], then main[split:] and cross[:rest] alternating
    return tuple(  # type: ignore[return-value]
        np.concatenate([a[:split], np.stack([a[split:], b[:rest]], axis=1).reshape((2 * rest,) + a.shape[1:])])
        for a, b in zip(main, cross, strict=True)
    )


def bake_tam(spec: HatchSpec) -> Tam:
    """Bake the TAM ``spec`` describes (module docstring: nesting, mip consistency, tone matching)."""
    spec.check()
    tones = np.asarray(spec.tones, dtype=np.float64)
    inks, coverages, counts = [], [], []
    size = spec.size
    while size >= spec.min_size:
        sequence = _sequence(spec, size)
        count = len(sequence[0])
        first = _first_stroke(*sequence, spec.stroke_width, size)
        curve = _coverage_curve(first, count)
        require(curve[-1] >= tones[-1], f"hatching: {count} strokes cover only {curve[-1]:.2f} at {size}²")
        above = np.clip(np.searchsorted(curve, tones), 1, count)  # first prefix at or over each tone
        below = above - 1
        chosen = np.where(np.abs(curve[above] - tones) < np.abs(curve[below] - tones), above, below)
        chosen = np.maximum.accumulate(np.maximum(chosen, 1))
        ink = first[None, :] < chosen[:, None]
        inks.append(ink.reshape(len(tones), size, size))
        coverages.append(ink.mean(axis=1))
        counts.append(chosen)
        size //= 2
    return Tam(spec, tuple(inks), np.array(coverages), np.array(counts))


def tam_images(tam: Tam) -> list[np.ndarray]:
    """Per mip: float32 (K, R, R) greyscale, 1 = paper, 0 = ink (what a shader samples; row 0 = top)."""
    return [np.where(ink, 0.0, 1.0).astype(np.float32) for ink in tam.ink]


def tam_atlas(tam: Tam) -> tuple[np.ndarray, dict]:
    """All levels and mips in one greyscale image (1 = paper) and its listing.

    Layout: levels left to right (lightest first), mips top to bottom (mip m at row ``size·(2 - 2^(1-m))``),
    so the image is ``K·size`` wide and under ``2·size`` tall; unused texels are paper. The listing is
    ``{"width", "height", "tones", "levels": [{"tone", "coverage", "tiles": [{"mip", "x", "y", "size",
    "coverage", "strokes"}]}]}``; x, y are texel offsets of the tile's top-left corner.
    """
    spec, images = tam.spec, tam_images(tam)
    levels = len(spec.tones)
    rows = np.concatenate([[0], np.cumsum(tam.sizes)])
    atlas = np.ones((int(rows[-1]), levels * spec.size), dtype=np.float32)
    listing: dict = {"width": atlas.shape[1], "height": atlas.shape[0], "tones": list(spec.tones), "levels": []}
    for k in range(levels):
        tiles = []
        for m, image in enumerate(images):
            size = image.shape[1]
            x, y = k * spec.size, int(rows[m])
            atlas[y : y + size, x : x + size] = image[k]
            tiles.append({"mip": m, "x": x, "y": y, "size": size, "coverage": round(float(tam.coverage[m, k]), 5),
                          "strokes": int(tam.counts[m, k])})
        listing["levels"].append({"tone": spec.tones[k], "coverage": round(float(tam.coverage[0, k]), 5),
                                  "tiles": tiles})
    return atlas, listing


def spec_from_listing(listing: dict, where: str = "") -> HatchSpec:
    """The :class:`HatchSpec` a ``bake-ramp --hatching`` listing records (its ``spec``); baking it again gives
    the same TAM bit for bit (the strokes are a function of the spec)."""
    spec = listing.get("spec") if isinstance(listing, dict) else None
    require(isinstance(spec, dict), f"{where}not a bake-ramp --hatching listing (no spec)")
    fields = set(HatchSpec.__dataclass_fields__)
    unknown = sorted(set(spec) - fields)
    require(not unknown, f"{where}unknown hatching spec keys {unknown}")
    values = dict(spec)
    if "tones" in values:
        require(isinstance(values["tones"], list), f"{where}tones must be a list")
        values["tones"] = tuple(values["tones"])
    try:
        result = HatchSpec(**values)
        result.check()
    except TypeError as err:
        raise ToonprepError(f"{where}bad hatching spec: {err}") from None
    return result
