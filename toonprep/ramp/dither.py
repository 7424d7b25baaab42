"""Threshold maps for 1-bit ordered dithering: Bayer matrices and void-and-cluster blue noise.

A threshold map T (H, W) holds each of the values ``(r + 0.5) / (H·W)``, r = 0..H·W-1, exactly once (r is the
texel's *rank*). A shader outputs the light colour where the shade v > T at the texel under the pixel (the map
tiles the screen), so a flat shade v lights a fraction v of the texels: the average matches v in linear light.

- :func:`bayer` (2^n a side): the recursive Bayer index, the pattern ``shaders/dither.glsl`` computes itself.
- :func:`blue_noise` (void and cluster, Ulichney 1993): ranks from a deterministic seed pattern, with the
  energy of a pattern being its wrapped Gaussian blur (sigma 1.5). Each of the H·W rank steps updates the
  energy with one rolled kernel (a vectorised array operation); the sequence of steps is the algorithm.
- :func:`threshold_bytes`: a map as the 8-bit texture the previewer and the three.js module upload, every
  threshold kept strictly inside (0, 1), so that v = 1 is paper and v = 0 ink on every texel.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from toonprep.errors import require


def bayer(size: int) -> np.ndarray:
    """(size, size) float32 Bayer threshold map, size a power of two 2..256: M_2n = [[4M, 4M+2], [4M+3, 4M+1]]."""
    require(size in {2**p for p in range(1, 9)}, f"Bayer size must be a power of two 2..256, got {size}")
    index = np.zeros((1, 1), dtype=np.int64)
    while index.shape[0] < size:
        index = np.block([[4 * index, 4 * index + 2], [4 * index + 3, 4 * index + 1]])
    return ((index + 0.5) / index.size).astype(np.float32)


def _kernel(size: int, sigma: float) -> np.ndarray:
    """Wrapped Gaussian on a size² torus, centred on texel (0, 0)."""
    d = np.minimum(np.arange(size), size - np.arange(size)).astype(np.float64)
    g = np.exp(-(d**2) / (2 * sigma**2))
    return np.outer(g, g)


@lru_cache(maxsize=4)
def _ranks(size: int, seed: int, sigma: float) -> np.ndarray:
    kernel = _kernel(size, sigma)
    kf = np.fft.rfft2(kernel)
    n = size * size
    rng = np.random.default_rng(seed)
    pattern = np.zeros(n, dtype=bool)
    pattern[rng.choice(n, n // 10, replace=False)] = True

    def energy(p: np.ndarray) -> np.ndarray:
        return np.fft.irfft2(np.fft.rfft2(p.reshape(size, size).astype(np.float64)) * kf, s=(size, size)).ravel()

    def place(e: np.ndarray, index: int, sign: float) -> None:
        y, x = divmod(index, size)
        e += sign * np.roll(kernel, (y, x), axis=(0, 1)).ravel()

    # Phase 0: move the tightest cluster into the largest void until that changes nothing.
    e = energy(pattern)
    for _ in range(n):
        cluster = int(np.argmax(np.where(pattern, e, -np.inf)))
        pattern[cluster] = False
        place(e, cluster, -1.0)
        void = int(np.argmin(np.where(pattern, np.inf, e)))
        pattern[void] = True
        place(e, void, 1.0)
        if void == cluster:
            break
    prototype, ones = pattern.copy(), int(pattern.sum())
    rank = np.zeros(n, dtype=np.int64)
    # Phase 1: ranks below the prototype's count, removing tightest clusters.
    e_removed = e.copy()
    for r in range(ones - 1, -1, -1):
        cluster = int(np.argmax(np.where(pattern, e_removed, -np.inf)))
        pattern[cluster] = False
        place(e_removed, cluster, -1.0)
        rank[cluster] = r
    # Phases 2 and 3: fill the largest voids (for the minority zeros past half this is the same choice as
    # Ulichney's tightest cluster of the inverted pattern, since the blur of all-ones is a constant).
    pattern = prototype
    for r in range(ones, n):
        void = int(np.argmin(np.where(pattern, np.inf, e)))
        pattern[void] = True
        place(e, void, 1.0)
        rank[void] = r
    return rank.reshape(size, size)


def blue_noise(size: int = 64, seed: int = 1, sigma: float = 1.5) -> np.ndarray:
    """(size, size) float32 blue-noise threshold map by void and cluster; size a power of two 8..128.

    Deterministic for (size, seed, sigma); tiles seamlessly (the energy wraps).
    """
    require(size in {2**p for p in range(3, 8)}, f"blue-noise size must be a power of two 8..128, got {size}")
    return ((_ranks(size, seed, float(sigma)) + 0.5) / (size * size)).astype(np.float32)


def threshold_bytes(thresholds: np.ndarray) -> np.ndarray:
    """A threshold map (values in [0, 1]) as uint8 texels b (read back as b / 255): the nearest, but 1..254.

    Rounding alone sends the top ranks of a 64² map ((r + 0.5) / 4096 > 254.5 / 255: 8 texels) to 255, read as 1.0,
    so a pure white shade (v = 1, ``v > T``) would not be paper there; and the bottom 8 to 0. Kept in 1..254, a flat
    shade v = 1 lights every texel and v = 0 none, exactly; in between the lit fraction stays within 1/255 + 1/(H·W)
    of v (the texels that rounding alone puts at 0 or 255 move by one step). ``shaders/engines/three``'s
    ``thresholdTexture`` stores a map the same way."""
    return np.clip(np.floor(np.asarray(thresholds, dtype=np.float64) * 255.0 + 0.5), 1, 254).astype(np.uint8)
