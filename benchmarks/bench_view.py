"""Desktop window speed: frames per second while orbiting a 100,000-triangle model at 1280x720.

Goal (llvmpipe, this machine): >= 20 frames/s while orbiting. Each frame is the whole path of the window: the
preview's GLSL on the renderer thread (hull outline; no MSAA while a button is held, as the window draws a drag),
read back, put into the VTK window texture and drawn (``ToonWindow.render``). Also prints the still frame (MSAA
as ``--samples auto`` picks) that follows a release. Medians of N frames: the machine is shared, single frames
vary. Runs on the current DISPLAY, or starts a private Xvfb when there is none.

    python benchmarks/bench_view.py [--frames 60] [--size 1280x720] [--triangles 100000]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from toonprep.gltf import load  # noqa: E402
from toonprep.gltf.build import add_material, add_mesh, new_document  # noqa: E402


def grid_sphere(triangles: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A unit UV sphere with about ``triangles`` triangles (rings x segments grid, poles fanned): positions (n,3),
    normals (n,3) float32 and triangles (m,3) uint32."""
    rings = max(int(np.sqrt(triangles / 2.5)), 3)
    segments = max(int(np.ceil(triangles / (2 * (rings - 1)))), 3)  # 2 * segments * (rings - 1) >= triangles
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(t) * np.sin(p), np.cos(t), np.sin(t) * np.cos(p)], axis=-1).reshape(-1, 3)
    positions = np.concatenate([[[0.0, 1.0, 0.0]], ring, [[0.0, -1.0, 0.0]]])
    r, s = np.meshgrid(np.arange(rings - 2), np.arange(segments), indexing="ij")
    a = 1 + r * segments + s
    b = 1 + r * segments + (s + 1) % segments
    c, d = a + segments, b + segments
    quads = np.concatenate([np.stack([a, c, d], -1).reshape(-1, 3), np.stack([a, d, b], -1).reshape(-1, 3)])
    s1 = np.arange(segments)
    top = np.stack([np.zeros(segments, int), 1 + s1, 1 + (s1 + 1) % segments], -1)
    last = len(positions) - 1
    base = 1 + (rings - 2) * segments
    bottom = np.stack([np.full(segments, last), base + (s1 + 1) % segments, base + s1], -1)
    tris = np.concatenate([top, quads, bottom]).astype(np.uint32)
    corners = positions[tris]
    outward = np.einsum("ij,ij->i", np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]),
                        corners.mean(axis=1)) > 0
    tris[~outward] = tris[~outward][:, [0, 2, 1]]
    return positions.astype(np.float32), positions.astype(np.float32), tris


def sphere_file(triangles: int, folder: Path) -> Path:
    positions, normals, tris = grid_sphere(triangles)
    doc = new_document("bench")
    material = add_material(doc, "Skin", (1.0, 0.8, 0.7, 1.0))
    add_mesh(doc, "Sphere", {"POSITION": positions, "NORMAL": normals}, tris, material=material)
    path = folder / "sphere.glb"
    doc.save(path)
    return path


def ensure_display() -> subprocess.Popen | None:
    """Start a private Xvfb when no X display answers; returns it (None when DISPLAY works)."""
    from toonprep.window import display_problem

    if display_problem() is None:
        return None
    if shutil.which("Xvfb") is None:
        sys.exit("no display and no Xvfb (Debian: apt install xvfb)")
    read, write = os.pipe()
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1920x1080x24", "-nolisten", "tcp"],
                              pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as pipe:
        os.environ["DISPLAY"] = ":" + pipe.readline().strip()
    return server


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--size", default="1280x720")
    parser.add_argument("--triangles", type=int, default=100_000)
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    server = ensure_display()
    try:
        from toonprep.preview.renderer import RenderOptions
        from toonprep.window import Panel, ToonWindow

        with tempfile.TemporaryDirectory() as tmp:
            path = sphere_file(args.triangles, Path(tmp))
            doc = load(path)
            window = ToonWindow([Panel(path.name, doc, path)], RenderOptions(size=(width, height), samples=None),
                                show_hud=True)
            window.render()
            drawn = window.panels[0].scene.triangles
            times = []
            window._drag = ("orbit", 0, 0)  # a button held: the window's drag frames
            for _ in range(args.frames):
                window.drag("orbit", 4.0, 0.5)
                start = time.perf_counter()
                window.render()
                times.append(time.perf_counter() - start)
            window._drag = None
            still = []
            for _ in range(max(args.frames // 6, 3)):
                window.drag("orbit", 4.0, 0.0)
                start = time.perf_counter()
                window.render()
                still.append(time.perf_counter() - start)
            renderer = window.renderer.renderer_name
            samples = window.renderer.samples_for(window.panels[0].scene, window.options)
            scale = window._drag_scale
            shader = []  # the GLSL alone (renderer thread, read back included) at the drag frames' size
            for _ in range(max(args.frames // 4, 3)):
                window.drag("orbit", 4.0, 0.0)
                start = time.perf_counter()
                window.frame(fast=True, scale=scale)
                shader.append(time.perf_counter() - start)
            window.close()
            del window
        orbit = statistics.median(times)
        print(f"{drawn:,} triangles at {width}x{height} on {renderer}; load average {os.getloadavg()[0]:.1f} on "
              f"{os.cpu_count()} cores")
        print(f"orbit (no MSAA, {scale:g} of the pixels a side): median {orbit * 1000:.1f} ms/frame = "
              f"{1 / orbit:.1f} frames/s (best {min(times) * 1000:.1f} ms, worst {max(times) * 1000:.1f} ms, "
              f"{len(times)} frames); of which the shaders {statistics.median(shader) * 1000:.1f} ms")
        print(f"still frame ({samples}x MSAA): median {statistics.median(still) * 1000:.1f} ms")
        print(f"goal >= 20 frames/s while orbiting: {'met' if 1 / orbit >= 20 else 'NOT met'}")
    finally:
        if server is not None:
            server.terminate()


if __name__ == "__main__":
    main()
