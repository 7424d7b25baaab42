"""Assets, pipelines and process helpers for the pipeline tests (cache, interruption, dask, report).

Assets are real glTF files built with toonprep's own shape builders: UV spheres of different sizes, so every
asset has its own bytes. The "slow" pipeline transfers normals from a dense mesh proxy (about 0.3-0.5 s an asset
here, almost all of it reading the proxy and building its BVH) so that a batch lasts long enough to be interrupted
while small outputs keep the tests light.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import time
from pathlib import Path

from toonprep.geometry.shapes import uv_sphere
from toonprep.gltf.build import add_mesh, new_document

ROOT = Path(__file__).resolve().parents[1]


def sphere_asset(path: Path, radius: float, rings: int = 16) -> Path:
    doc = new_document("toonprep tests")
    positions, normals, uvs, triangles = uv_sphere(radius, rings=rings, segments=2 * rings)
    add_mesh(doc, path.stem, {"POSITION": positions, "NORMAL": normals, "TEXCOORD_0": uvs}, triangles)
    doc.save(path)
    return path


def write_assets(folder: Path, count: int, rings: int = 16) -> list[Path]:
    """``count`` distinct sphere assets ``a00.glb``, ``a01.glb``, ... in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    return [sphere_asset(folder / f"a{i:02d}.glb", 0.5 + 0.01 * i, rings) for i in range(count)]


FAST_PIPELINE = '[[step]]\nname = "bake-outline-normals"\n[[step]]\nname = "build-adjacency"\n'


def write_pipeline(folder: Path, text: str = FAST_PIPELINE, name: str = "pipeline.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def slow_pipeline(folder: Path, proxy_rings: int = 160) -> Path:
    """A pipeline whose first step reads a dense mesh proxy for every asset (see the module docstring)."""
    proxy = sphere_asset(folder / "proxy.glb", 0.6, proxy_rings)
    text = (f'[[step]]\nname = "transfer-normals"\nproxy = "mesh:{proxy}"\n'
            '[[step]]\nname = "bake-outline-normals"\n[[step]]\nname = "build-adjacency"\n')
    return write_pipeline(folder, text, "slow.toml")


def toonprep(args: list[str], **kwargs) -> subprocess.Popen:
    """Start ``toonprep ARGS`` as a subprocess in its own session (so a signal can go to its process group)."""
    env = {**os.environ, **kwargs.pop("env", {})}
    return subprocess.Popen([sys.executable, "-m", "toonprep_cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, env=env, cwd=ROOT, **kwargs)


def digests(folder: Path) -> dict[str, str]:
    """sha256 of every file under ``folder`` (relative posix path -> digest), the cache folder excluded."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and ".toonprep-cache" not in p.parts}


def wait_for_outputs(folder: Path, count: int, process: subprocess.Popen, timeout: float = 120.0) -> int:
    """Poll until ``folder`` holds at least ``count`` .glb outputs (or the process ended); returns how many."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = len(list(folder.glob("*.glb"))) if folder.is_dir() else 0
        if found >= count or process.poll() is not None:
            return found
        time.sleep(0.005)
    raise AssertionError(f"no {count} outputs in {folder} after {timeout} s")


def leftovers(folder: Path) -> list[str]:
    """Temporary files and backups a writer left behind (``.NAME.*.tmp`` / ``.NAME.*.old``)."""
    return sorted(p.name for pattern in (".*.tmp", ".*.old") for p in folder.rglob(pattern))
