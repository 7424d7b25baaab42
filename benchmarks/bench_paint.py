"""Paint speed: one dab (pick + brush + shading update) on a 50,000-vertex mesh, in the real paint window.

Goal (this machine): <= 30 ms a dab. A dab is what a drag does per quarter radius of surface: the ray pick under
the pointer (toonprep.paint.pick), the brush on the session (PaintSession.dab, toward brush, default radius and
strength) and writing the changed normals into the GPU buffer the next frame draws (PaintWindow.update_rows).
The frame that shows it is the window's (bench_view.py). Medians over a stroke across the model: the machine is
shared and single dabs vary. Runs on the current DISPLAY, or starts a private Xvfb when there is none.

    python benchmarks/bench_paint.py [--dabs 120] [--triangles 100000]
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_view import ensure_display, sphere_file  # noqa: E402

from toonprep.gltf import load  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dabs", type=int, default=120)
    parser.add_argument("--triangles", type=int, default=100_000)
    args = parser.parse_args()
    server = ensure_display()
    try:
        from toonprep.paint import Brush, PaintSession
        from toonprep.paint.window import PaintWindow
        from toonprep.preview.renderer import RenderOptions

        with tempfile.TemporaryDirectory() as tmp:
            path = sphere_file(args.triangles, Path(tmp))
            session = PaintSession(load(path))
            window = PaintWindow(session, Brush("toward", session.default_radius, 0.5, (1.0, 0.0, 0.0)),
                                 RenderOptions(size=(1024, 768)), direction_mode="axis")
            window.render()
            picks, brushes, uploads, totals = [], [], [], []
            xs = np.linspace(380, 640, args.dabs)
            ys = 384 + 60 * np.sin(np.linspace(0, 3 * np.pi, args.dabs))
            session.begin_stroke(window._stroke_brush())
            for x, y in zip(xs, ys, strict=True):
                start = time.perf_counter()
                point = window.pick(x, y)
                picked = time.perf_counter()
                rows = session.dab(point)
                brushed = time.perf_counter()
                window.update_rows(rows)
                done = time.perf_counter()
                picks.append(picked - start)
                brushes.append(brushed - picked)
                uploads.append(done - brushed)
                totals.append(done - start)
            session.end_stroke()
            window.close()
            del window  # the VTK window and its X connection go before the private Xvfb does
            gc.collect()
        median = statistics.median(totals)
        print(f"{len(session.positions):,} vertices, {len(session.triangles):,} triangles; brush radius "
              f"{session.default_radius:.3g}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        print(f"dab: median {median * 1000:.1f} ms (pick {statistics.median(picks) * 1000:.1f}, brush "
              f"{statistics.median(brushes) * 1000:.1f}, GPU update {statistics.median(uploads) * 1000:.1f}; "
              f"best {min(totals) * 1000:.1f}, worst {max(totals) * 1000:.1f}; {len(totals)} dabs)")
        print(f"goal <= 30 ms a dab: {'met' if median <= 0.030 else 'NOT met'}")
    finally:
        if server is not None:
            server.terminate()


if __name__ == "__main__":
    main()
