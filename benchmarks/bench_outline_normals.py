"""Benchmark: exact weld + angle-weighted outline normals on the 1,310,720-triangle icosphere.

    python benchmarks/bench_outline_normals.py [--repeat 5]

Prints best-of-N wall times (weld, normals, total) for the indexed (655,362 vertices) and fully split (3,932,160
vertices) mesh, and memory: the process's peak RSS, its RSS before the first call, and the difference. Each case runs
in a fresh process that loads the mesh from a .npy file, so the peak belongs to the kernels, not to building the mesh.
The first call in each process loads the numba cache (or compiles, on a cold cache) and is not timed.
Then the whole command on a GLB of the same mesh (POSITION + NORMAL, uint32 indices): best-of-N of load + bake +
save in one process ("step"), and one run of the ``toonprep bake-outline-normals`` process ("cli", which includes
starting Python, imports and the numba cache load).
Goal on the 2-core development machine: total <= 0.2 s indexed, <= 0.3 s split, split peak < 1.5 GB.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def run_case(positions_path: str, triangles_path: str, repeat: int) -> dict:
    from toonprep.geometry.normals import outline_normals
    from toonprep.geometry.weld import weld_positions

    positions, triangles = np.load(positions_path), np.load(triangles_path)
    before = rss_mib()
    group, _ = weld_positions(positions)
    outline_normals(positions, triangles, group)  # cache load / compile, not timed
    weld_times, normal_times, total_times = [], [], []
    for _ in range(repeat):
        start = time.perf_counter()
        group, _ = weld_positions(positions)
        middle = time.perf_counter()
        outline_normals(positions, triangles, group)
        end = time.perf_counter()
        weld_times.append(middle - start)
        normal_times.append(end - middle)
        total_times.append(end - start)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"vertices": len(positions), "weld": min(weld_times), "normals": min(normal_times),
            "total": min(total_times), "rss_before_mib": before, "peak_rss_mib": peak}


def write_glb(positions: np.ndarray, triangles: np.ndarray, path: Path) -> None:
    from toonprep.geometry.normals import vertex_normals
    from toonprep.gltf.build import add_mesh, new_document

    doc = new_document("benchmark")
    add_mesh(doc, "icosphere", {"POSITION": positions, "NORMAL": vertex_normals(positions, triangles)}, triangles)
    doc.save(path)


def time_command(glb: Path, out: Path, repeat: int) -> tuple[float, float]:
    from toonprep.gltf import load
    from toonprep.steps.bake_outline_normals import Options, apply

    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        doc = load(glb)
        apply(doc, Options())
        doc.save(out)
        best = min(best, time.perf_counter() - start)
    start = time.perf_counter()
    subprocess.run(["toonprep", "bake-outline-normals", str(glb), "-o", str(out), "-q"], check=True)
    return best, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--case", nargs=2, help=argparse.SUPPRESS)  # internal: child process
    args = parser.parse_args()
    if args.case:
        print(json.dumps(run_case(*args.case, args.repeat)))
        return

    from meshes import icosphere

    print(f"best of {args.repeat}; machine shared with other jobs, so figures vary by ~20%")
    print(f"{'mesh':8} {'vertices':>9} {'weld s':>7} {'normals s':>9} {'total s':>7} {'peak RSS MiB':>12} "
          f"{'before MiB':>10} {'added MiB':>9}")
    commands = []
    with tempfile.TemporaryDirectory() as tmp:
        for split in (False, True):
            positions, triangles = icosphere(8, split=split)
            paths = [str(Path(tmp) / "positions.npy"), str(Path(tmp) / "triangles.npy")]
            np.save(paths[0], positions)
            np.save(paths[1], triangles)
            child = subprocess.run(
                [sys.executable, __file__, "--repeat", str(args.repeat), "--case", *paths],
                check=True, capture_output=True, text=True,
            )
            r = json.loads(child.stdout)
            print(f"{'split' if split else 'indexed':8} {r['vertices']:>9} {r['weld']:>7.3f} {r['normals']:>9.3f} "
                  f"{r['total']:>7.3f} {r['peak_rss_mib']:>12.0f} {r['rss_before_mib']:>10.0f} "
                  f"{r['peak_rss_mib'] - r['rss_before_mib']:>9.0f}")
            glb = Path(tmp) / "mesh.glb"
            write_glb(positions, triangles, glb)
            step, cli = time_command(glb, Path(tmp) / "out.glb", args.repeat)
            size = glb.stat().st_size / 2**20
            commands.append(f"{'split' if split else 'indexed':8} {size:>8.0f} {step:>7.3f} {cli:>6.3f}")
    print(f"\nwhole command (default options, _OUTLINE_NORMAL)\n{'mesh':8} {'GLB MiB':>8} {'step s':>7} {'cli s':>6}")
    print("\n".join(commands))


if __name__ == "__main__":
    main()
