"""Whole-process timings of toonprep commands, as a user feels them: start-up, end to end time and peak memory.

Rows (issue 13): ``bake-outline-normals`` on the demo robot (toonprep.demo, small) and on the 1,310,720-triangle
fully split sphere (meshes.py, 3,932,160 vertices), the first command on an empty kernel cache (both assets), and
``preview`` of the split sphere at 1024x1024 with the default sample count (whole process; bench_preview.py times
single frames).

Each run is a fresh Python process running that checkout's ``cli.main`` (``python -m cli`` would run the installed
``toonprep_cli`` package, whichever checkout that is); the table gives the median over ``--runs`` of wall time, CPU time
(user + system of the process, steadier than wall time on a shared machine) and peak resident memory (ru_maxrss).
Python's bytecode cache is on (a temporary PYTHONPYCACHEPREFIX, whatever PYTHONDONTWRITEBYTECODE says), as after
a ``pip install``, and warm rows get one untimed run first. "Cold" rows run each time with an empty
``XDG_CACHE_HOME`` (numba compiles whatever kernels the command needs).

``--compare TREE`` times a second checkout (for example ``git worktree add /tmp/base HEAD~5``) with the same rows,
runs interleaved (this tree, the other, this, ...) so that a load on the machine weighs on both alike.

    python benchmarks/bench_cli.py [--runs 5] [--rows robot,sphere,cold-robot,cold-sphere,preview] [--compare TREE]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))

ROWS = ("robot", "sphere", "cold-robot", "cold-sphere", "preview")
#: What each timed process runs: the tree's own command line (the tree comes first on PYTHONPATH).
RUN_CLI = "import sys; from cli.main import main; sys.exit(main(sys.argv[1:]))"


@dataclass
class Row:
    name: str
    argv: list[str]  # toonprep arguments
    cold: bool = False
    runs: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)  # tree -> (wall, cpu, MiB)


def make_assets(folder: Path) -> None:
    """The demo robot and the split benchmark sphere as .glb files in ``folder``."""
    import numpy as np
    from meshes import icosphere

    from toonprep.demo import demo_document
    from toonprep.gltf.build import add_mesh, new_document

    robot = folder / "robot.glb"
    demo_document().save(robot)
    positions, triangles = icosphere(8, split=True)
    p = positions.astype(np.float64)
    face = np.cross(p[triangles[:, 1]] - p[triangles[:, 0]], p[triangles[:, 2]] - p[triangles[:, 0]])
    normals = (face / np.linalg.norm(face, axis=1, keepdims=True)).astype(np.float32).repeat(3, axis=0)
    doc = new_document("benchmark")
    add_mesh(doc, "sphere", {"POSITION": positions, "NORMAL": normals}, triangles)
    sphere = folder / "sphere_split.glb"
    doc.save(sphere)


def run_once(tree: Path, argv: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float, float]:
    """(wall s, CPU s, peak RSS MiB) of one process running ``toonprep ARGV`` from ``tree``."""
    env = {**env, "PYTHONPATH": str(tree)}
    start = time.perf_counter()
    process = subprocess.Popen([sys.executable, "-c", RUN_CLI, *argv], env=env, cwd=cwd,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    wall = time.perf_counter() - start
    process.returncode = os.waitstatus_to_exitcode(status)
    error = process.stderr.read().decode() if process.stderr else ""
    if process.returncode != 0:
        raise SystemExit(f"toonprep {' '.join(argv)} failed ({process.returncode}) from {tree}:\n{error}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--rows", default=",".join(ROWS), help=f"comma-separated, of {', '.join(ROWS)}")
    parser.add_argument("--compare", type=Path, action="append", default=[], help="another checkout to time too")
    parser.add_argument("--make-assets", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.make_assets is not None:  # in a child process: ru_maxrss survives exec, so this process stays small
        make_assets(args.make_assets)
        return
    wanted = [r.strip() for r in args.rows.split(",") if r.strip()]
    unknown = sorted(set(wanted) - set(ROWS))
    if unknown:
        parser.error(f"unknown rows: {', '.join(unknown)}")
    trees = [ROOT, *(t.resolve() for t in args.compare)]

    work = Path(tempfile.mkdtemp(prefix="toonprep-bench-cli-"))
    subprocess.run([sys.executable, __file__, "--make-assets", str(work)], check=True)
    assets = {"robot": work / "robot.glb", "sphere": work / "sphere_split.glb"}
    out = work / "out"
    out.mkdir()
    rows = {
        "robot": Row("bake-outline-normals, demo robot", ["bake-outline-normals", str(assets["robot"]), "-o",
                                                          str(out / "robot.glb"), "-q"]),
        "sphere": Row("bake-outline-normals, 1.31M-triangle split sphere",
                      ["bake-outline-normals", str(assets["sphere"]), "-o", str(out / "sphere.glb"), "-q"]),
        "cold-robot": Row("first command, empty cache: demo robot",
                          ["bake-outline-normals", str(assets["robot"]), "-o", str(out / "robot.glb"), "-q"], True),
        "cold-sphere": Row("first command, empty cache: split sphere",
                           ["bake-outline-normals", str(assets["sphere"]), "-o", str(out / "sphere.glb"), "-q"], True),
        "preview": Row("preview, split sphere, 1024x1024, default samples",  # 4x MSAA before --samples auto
                       ["preview", str(assets["sphere"]), "-o", str(out / "sphere.png"), "--size", "1024x1024",
                        "-q"]),
    }
    base_env = {k: v for k, v in os.environ.items() if k not in ("PYTHONDONTWRITEBYTECODE", "NUMBA_CACHE_DIR")}
    base_env["PYTHONPYCACHEPREFIX"] = str(work / "pycache")
    caches = {tree: work / f"cache{i}" for i, tree in enumerate(trees)}  # warm kernel cache, one per tree
    for tree in trees:  # the process must import this tree's toonprep and command line, not an installed one
        found = subprocess.run(
            [sys.executable, "-c", "import cli.main, toonprep.steps; print(cli.main.__file__, toonprep.__file__)"],
            env={**base_env, "PYTHONPATH": str(tree)}, cwd=work, capture_output=True, text=True)
        files = found.stdout.split()
        if len(files) != 2 or not all(f.startswith(str(tree)) for f in files):
            raise SystemExit(f"{tree}: the command line imports {found.stdout.strip() or found.stderr}")
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}; median of {args.runs} runs; "
          f"trees: {', '.join(map(str, trees))}", flush=True)
    for key in wanted:
        row = rows[key]
        if not row.cold:  # fill the bytecode and kernel caches
            for tree in trees:
                run_once(tree, row.argv, {**base_env, "XDG_CACHE_HOME": str(caches[tree])}, work)
        for _ in range(args.runs):
            for tree in trees:
                cache = Path(tempfile.mkdtemp(dir=work)) if row.cold else caches[tree]
                result = run_once(tree, row.argv, {**base_env, "XDG_CACHE_HOME": str(cache)}, work)
                row.runs.setdefault(str(tree), []).append(result)
        for tree in trees:
            wall, cpu, rss = (statistics.median(v) for v in zip(*row.runs[str(tree)], strict=True))
            label = "" if len(trees) == 1 else f"  [{tree}]"
            print(f"| {row.name}{label} | {wall:.2f} s | {cpu:.2f} s CPU | {rss:.0f} MiB |", flush=True)


if __name__ == "__main__":
    main()
