"""Time the remeshed proxy (``transfer-normals --proxy remeshed``) on a 50k+-face head.

Run: ``python benchmarks/bench_proxy.py [FACES]``. The head is LeePerrySmith.glb from the corpus
(../shared/models; 17,684 triangles) split 1-to-4 by edge midpoints once (70,736 triangles, same shape), so the
input is above the issue's 50k faces. Timed: :func:`toonprep.geometry.remesh_proxy.remeshed_proxy` (weld, close
holes, clustering, quadric decimation to FACES, Loop subdivision), best of 3 (wall clock, and the CPU time of that
run, with the load average), and the whole ``toonprep transfer-normals --proxy remeshed`` command on that file in a
fresh process (load, proxy, BVH, transfer, save). Target (issue 15): at most 2 s for the proxy.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from toonprep.geometry.remesh_proxy import DEFAULT_FACES, border_edges, remeshed_proxy  # noqa: E402
from toonprep.gltf import load  # noqa: E402
from toonprep.gltf.build import add_mesh, new_document  # noqa: E402

MODEL = ROOT.parent / "shared" / "models" / "LeePerrySmith.glb"


def midpoint_split(positions: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each triangle into four through its edge midpoints (shared edges share their midpoint)."""
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    mids = len(positions) + inverse.reshape(3, -1).T  # (m, 3): midpoints of edges 01, 12, 20
    points = np.concatenate([positions, positions[unique].mean(axis=1)])
    a, b, c = triangles.T
    ab, bc, ca = mids.T
    split = np.concatenate([np.stack(t, axis=1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return points, split


def main() -> None:
    if not MODEL.is_file():
        sys.exit(f"bench_proxy: {MODEL} not found")
    faces = int(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_FACES
    prim = load(MODEL).primitives()[0]
    positions, triangles = midpoint_split(prim.positions.astype(np.float64), prim.triangles.astype(np.int64))
    print(f"head: {len(triangles):,} triangles, {len(positions):,} vertices; proxy FACES {faces}")
    best, cpu, result = float("inf"), float("inf"), None
    for _ in range(3):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = remeshed_proxy(positions, triangles, faces)
        wall = time.perf_counter() - start
        if wall < best:
            best, cpu = wall, time.process_time() - start_cpu
    points, tris = result
    load_average = os.getloadavg()[0]
    print(f"remeshed_proxy: {best:.3f} s best of 3 ({cpu:.3f} s CPU; load average {load_average:.2f}) -> {len(tris):,} "
          f"triangles, {border_edges(tris)} border edges (target <= 2 s)")
    with tempfile.TemporaryDirectory() as tmp:
        doc = new_document("bench_proxy")
        add_mesh(doc, "head", {"POSITION": positions}, triangles)
        source = Path(tmp) / "head.glb"
        doc.save(source)
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "toonprep_cli.main", "transfer-normals", str(source), "-q", "-o",
                        str(Path(tmp) / "out.glb"), "--proxy", f"remeshed:{faces}"], check=True)
        print(f"toonprep transfer-normals --proxy remeshed:{faces} (whole process): "
              f"{time.perf_counter() - start:.3f} s")


if __name__ == "__main__":
    main()
