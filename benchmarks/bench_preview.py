"""Previewer speed: the 1,310,720-triangle icosphere at 1024x1024 with the inverted-hull outline.

Goals (llvmpipe, 2 cores): under 1.0 s per frame, and under 1.0 s for model load + GPU upload. "Load" is the
whole path of `toonprep preview`: read the .glb (toonprep.gltf.load), build the draw items
(toonprep.preview.scene.draw_items) and upload them (Renderer.upload). Prints best-of-N wall times (the machine may
be shared: other jobs inflate single runs).

    python benchmarks/bench_preview.py [--repeat 10] [--size 1024]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from meshes import icosphere  # noqa: E402

from toonprep.gltf import load  # noqa: E402
from toonprep.gltf.build import add_mesh, new_document  # noqa: E402
from toonprep.preview.camera import orbit_camera  # noqa: E402
from toonprep.preview.renderer import RenderOptions, get_renderer  # noqa: E402
from toonprep.preview.scene import draw_items  # noqa: E402


def vertex_normals(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (float32 (n,3)), vectorised with bincount."""
    p = positions.astype(np.float64)
    face = np.cross(p[triangles[:, 1]] - p[triangles[:, 0]], p[triangles[:, 2]] - p[triangles[:, 0]])
    corners = triangles.reshape(-1)
    normals = np.stack([np.bincount(corners, np.repeat(face[:, k], 3), len(p)) for k in range(3)], axis=1)
    return (normals / np.linalg.norm(normals, axis=1, keepdims=True)).astype(np.float32)


def best(function, repeat: int) -> float:
    """Shortest wall time of ``repeat`` calls, seconds."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=10)
    parser.add_argument("--size", type=int, default=1024)
    args = parser.parse_args()

    renderer = get_renderer()
    print(f"renderer: {renderer.renderer_name}, LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS', 'unset')}, "
          f"{os.cpu_count()} CPUs (shared machine: best of {args.repeat})")
    positions, triangles = icosphere(8)
    normals = vertex_normals(positions, triangles)
    corners = triangles.reshape(-1)
    split = np.arange(len(corners), dtype=np.uint32).reshape(-1, 3)
    meshes = {"indexed": (positions, triangles, normals), "split": (positions[corners], split, normals[corners])}
    folder = Path(tempfile.mkdtemp())
    for name, (p, t, n) in meshes.items():
        doc = new_document("benchmark")
        add_mesh(doc, name, {"POSITION": p, "NORMAL": n}, t)
        path = folder / f"{name}.glb"
        doc.save(path)
        loads, uploads = [], []
        for _ in range(args.repeat):
            start = time.perf_counter()
            items = draw_items(load(path)).items
            middle = time.perf_counter()
            scene = renderer.upload(items)
            renderer.ctx.finish()
            loads.append(middle - start)
            uploads.append(time.perf_counter() - middle)
            if len(uploads) < args.repeat:
                scene.release()
        total = min(a + b for a, b in zip(loads, uploads, strict=True))
        print(f"{name} ({len(t):,} triangles, {len(p):,} vertices, {path.stat().st_size / 1e6:.0f} MB .glb): "
              f"load + draw items {min(loads) * 1000:.0f} ms, upload {min(uploads) * 1000:.0f} ms, "
              f"together {total * 1000:.0f} ms")
        camera = orbit_camera(scene.center, scene.radius, 30.0, 20.0)
        size = (args.size, args.size)
        for label, options in [
            ("surface only, no MSAA", RenderOptions(size=size, outlines=(), samples=0)),
            ("hull outline, no MSAA", RenderOptions(size=size, outlines=("hull",), samples=0)),
            ("hull outline, 4x MSAA", RenderOptions(size=size, outlines=("hull",), samples=4)),
        ]:
            start = time.perf_counter()
            renderer.render(scene, camera, options)
            first = time.perf_counter() - start
            frame = best(lambda s=scene, c=camera, o=options: renderer.render(s, c, o), args.repeat)
            print(f"  {args.size}x{args.size} {label}: {frame * 1000:.0f} ms per frame (first {first * 1000:.0f} ms)")
        scene.release()


if __name__ == "__main__":
    main()
