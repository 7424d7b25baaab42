"""Desktop window speed: frames per second while orbiting a 100,000-triangle model at 1280x720.

Goal (llvmpipe, this machine): >= 20 frames/s while orbiting. A drag is driven as the window's event loop drives
it: pointer motion (``ToonWindow.drag``) then the timer's ``render()``, which shows the frame the renderer's thread
finished while that thread draws the next (``ToonWindow._render_drag``); each frame is the whole path: the
preview's GLSL (hull outline, no MSAA, ``Renderer.render(direct=True)``), read back, put into the VTK window
texture and drawn. The rate is frames shown per second of wall time; CPU is the process's (both threads, llvmpipe's
workers included) per frame shown. Then the parts alone: the renderer's frame (direct and the float path with its
encode pass), VTK's upload and draw, the still frame (MSAA as ``--samples auto`` picks) that follows a release, and
the drag at half the pixels a side (the fallback for slower machines). Medians: the machine is shared. Runs on the
current DISPLAY, or starts a private Xvfb when there is none.

    python benchmarks/bench_view.py [--frames 60] [--size 1280x720] [--triangles 100000]
"""

from __future__ import annotations

import argparse
import gc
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


def drag_rate(window, frames: int) -> tuple[float, float, list[float]]:
    """Orbit for ``frames`` shown frames: (frames/s, CPU ms per frame, the intervals between shown frames)."""
    window._drag = ("orbit", 0, 0)  # a button held
    window.drag("orbit", 4.0, 0.5)
    window.render()  # the first drag frame starts on the renderer's thread
    shown, stamps = window.frames, []
    wall, cpu = time.perf_counter(), time.process_time()
    while len(stamps) < frames:
        window.drag("orbit", 4.0, 0.5)  # the pointer moved since the last timer tick
        window.render()
        if window.frames != shown:
            shown = window.frames
            stamps.append(time.perf_counter())
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    window._drag = None
    window.render()  # release: the still frame
    return frames / wall, cpu / frames * 1000, list(np.diff(stamps))


def median_ms(function, runs: int, window) -> float:
    times = []
    for _ in range(runs):
        window.drag("orbit", 4.0, 0.0)
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--size", default="1280x720")
    parser.add_argument("--triangles", type=int, default=100_000)
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    server = ensure_display()
    try:
        import dataclasses

        from toonprep.preview.renderer import RenderOptions
        from toonprep.window import Panel, ToonWindow

        with tempfile.TemporaryDirectory() as tmp:
            path = sphere_file(args.triangles, Path(tmp))
            doc = load(path)
            window = ToonWindow([Panel(path.name, doc, path)], RenderOptions(size=(width, height), samples=None),
                                show_hud=True)
            window.auto_drag_scale = False  # measure each resolution as asked
            window.render()
            drawn = window.panels[0].scene.triangles
            load_before = os.getloadavg()[0]
            rate, cpu, gaps = drag_rate(window, args.frames)
            runs = max(args.frames // 4, 3)
            renderer, scene = window.renderer, window.panels[0].scene
            fast = dataclasses.replace(window.options, samples=0)
            direct = median_ms(lambda: window.on_gl(lambda: renderer.render(scene, window.camera(), fast,
                                                                            direct=True)), runs, window)
            float_path = median_ms(lambda: window.on_gl(lambda: renderer.render(scene, window.camera(), fast)),
                                   runs, window)
            image = window.frame(fast=True)

            def vtk_part() -> None:
                window._show(image)
                window.window.Render()

            vtk = median_ms(vtk_part, runs, window)
            still = median_ms(window.render, max(args.frames // 10, 3), window)
            samples = renderer.samples_for(scene, window.options)
            window._drag_scale = 0.5
            half_rate, half_cpu, _ = drag_rate(window, args.frames)
            load_after = os.getloadavg()[0]
            name = renderer.renderer_name
            window.close()
            del window  # the VTK window and its X connection go before the private Xvfb does
            gc.collect()
        print(f"{drawn:,} triangles at {width}x{height} on {name}; load average {load_before:.1f} before, "
              f"{load_after:.1f} after, on {os.cpu_count()} cores")
        print(f"orbit at full resolution (no MSAA): {rate:.1f} frames/s = {1000 / rate:.1f} ms a frame (interval "
              f"median {statistics.median(gaps) * 1000:.1f} ms, worst {max(gaps) * 1000:.1f} ms, {len(gaps) + 1} "
              f"frames); CPU {cpu:.1f} ms a frame")
        print(f"  parts alone: renderer direct {direct:.1f} ms, renderer float path + encode {float_path:.1f} ms, "
              f"VTK upload + draw + swap {vtk:.1f} ms")
        print(f"orbit at half the pixels a side: {half_rate:.1f} frames/s; CPU {half_cpu:.1f} ms a frame")
        print(f"still frame ({samples}x MSAA): median {still:.1f} ms")
        print(f"goal >= 20 frames/s while orbiting at full resolution: {'met' if rate >= 20 else 'NOT met'}")
    finally:
        if server is not None:
            server.terminate()


if __name__ == "__main__":
    main()
