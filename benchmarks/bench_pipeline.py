"""Batch throughput of `toonprep run`: 200 generated assets through a 3-step pipeline.

Whole-command wall times (subprocesses, as a build system would call them), best of ``--repeat``:

* local pool: ``--jobs 2``
* dask: ``--scheduler tcp://...`` of a LocalCluster with 2 single-threaded worker processes started here beforehand
  and warmed by a 4-asset batch (a farm's long-lived cluster: its workers have imported toonprep already), and
  ``--scheduler local:2`` (the command starts its own cluster: process spawn, imports and shutdown included)
* warm cache: the same command again with nothing changed (every asset cached: hashed, checked, skipped)

Goals (issue 12, this 2-core machine): the cluster within 10% of the local pool's throughput; a warm-cache rerun of
200 unchanged assets under 2 s. The dask outputs are checked to be the local run's bytes.

    python benchmarks/bench_pipeline.py [--assets 200] [--rings 96] [--repeat 3]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from toonprep.geometry.shapes import uv_sphere  # noqa: E402
from toonprep.gltf.build import add_mesh, new_document  # noqa: E402

PIPELINE = """
[[step]]
name = "bake-outline-normals"
[[step]]
name = "build-adjacency"
[[step]]
name = "extract-edges"
"""


def make_assets(folder: Path, count: int, rings: int) -> int:
    """``count`` distinct UV spheres (sizes differ); returns the triangles per asset."""
    folder.mkdir(parents=True)
    for i in range(count):
        doc = new_document("bench")
        positions, normals, uvs, triangles = uv_sphere(0.5 + 0.001 * i, rings=rings, segments=2 * rings)
        add_mesh(doc, f"sphere{i}", {"POSITION": positions, "NORMAL": normals, "TEXCOORD_0": uvs}, triangles)
        doc.save(folder / f"asset{i:03d}.glb")
    return len(triangles)


def timed_run(args: list[str]) -> tuple[float, dict, float]:
    """(wall seconds, the --json summary, CPU seconds of the command and the processes it waited for)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "toonprep_cli", "run", *args, "--json"], capture_output=True,
                          text=True, cwd=ROOT, check=False)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"toonprep run failed: {done.stderr.strip()[-2000:]}")
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    return wall, json.loads(done.stdout), cpu


def digests(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.glob("*.glb"))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--assets", type=int, default=200)
    parser.add_argument("--rings", type=int, default=96, help="sphere rings (triangles = 4 * rings^2 - ...)")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    from distributed import LocalCluster

    with tempfile.TemporaryDirectory(prefix="toonprep-bench-") as tmp:
        root = Path(tmp)
        triangles = make_assets(root / "assets", args.assets, args.rings)
        pipeline = root / "pipeline.toml"
        pipeline.write_text(PIPELINE)
        size = sum(p.stat().st_size for p in (root / "assets").glob("*.glb")) / args.assets / 1024
        print(f"{args.assets} assets of {triangles} triangles ({size:.0f} KiB each); pipeline: bake-outline-normals, "
              f"build-adjacency, extract-edges; best of {args.repeat}")
        common = [str(pipeline), str(root / "assets")]
        timed_run([*common, "-o", str(root / "warmup"), "--jobs", "2"])  # numba's cache, the OS file cache
        warm_assets = [str(p) for p in sorted((root / "assets").glob("*.glb"))[:4]]  # a farm's workers are warm

        figures: dict[str, float] = {}
        for k in range(args.repeat):
            wall, _, _ = timed_run([*common, "-o", str(root / f"local{k}"), "--jobs", "2"])
            figures["local"] = min(figures.get("local", wall), wall)
            wall, summary, cpu = timed_run([*common, "-o", str(root / f"local{k}")])
            assert summary["counts"]["cached"] == args.assets, summary["counts"]
            figures["warm"] = min(figures.get("warm", wall), wall)
            figures["warm_cpu"] = min(figures.get("warm_cpu", cpu), cpu)
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                              silence_logs=logging.ERROR) as cluster:
                address = cluster.scheduler_address
                timed_run([str(pipeline), *warm_assets, "-o", str(root / f"warm{k}"), "--scheduler", address])
                wall, _, _ = timed_run([*common, "-o", str(root / f"tcp{k}"), "--scheduler", address])
            figures["cluster"] = min(figures.get("cluster", wall), wall)
            wall, _, _ = timed_run([*common, "-o", str(root / f"localcluster{k}"), "--scheduler", "local:2"])
            figures["local_cluster"] = min(figures.get("local_cluster", wall), wall)
        reference = digests(root / "local0")
        same = all(digests(root / f"{name}0") == reference for name in ("tcp", "localcluster"))

        def line(label: str, key: str, note: str = "") -> None:
            seconds = figures[key]
            print(f"{label:<44} {seconds:7.2f} s  {args.assets / seconds:7.1f} assets/s{note}")

        ratio = figures["local"] / figures["cluster"]
        line("local pool, --jobs 2", "local")
        line("dask LocalCluster, 2 workers (tcp://)", "cluster", f"  ({ratio:.0%} of the local pool's throughput)")
        line("dask --scheduler local:2 (cluster start incl.)", "local_cluster")
        line(f"warm cache, {args.assets} unchanged assets", "warm",
             f"  (goal < 2 s; CPU {figures['warm_cpu']:.2f} s, hashing on several threads)")
        print(f"dask outputs byte-identical to the local run: {same}")


if __name__ == "__main__":
    main()
