"""numba starts only when a kernel runs, compiles into the user cache, and the command line says once when it is
compiling (issue 13: start-up and the first command on an empty cache)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from toonprep.geometry.lazy_jit import SMALL

FIRST_USE = """
import sys
import numpy as np
import toonprep.geometry.adjacency, toonprep.geometry.edges, toonprep.geometry.normals, toonprep.geometry.weld
from toonprep.geometry import lazy_jit, weld
assert "numba" not in sys.modules, "importing the kernel modules started numba"
calls = []
lazy_jit.on_compile(lambda: calls.append(1))
group, count = weld.weld_positions(np.arange({n} * 3, dtype=np.float32).reshape(-1, 3) % 7)
assert count == 7 and "numba" in sys.modules
assert not isinstance(weld._hash_kernel, lazy_jit.LazyKernel), "the kernel was not rebound to its dispatcher"
print(len(calls))
"""


def run_python(code: str, cache) -> str:
    env = {**os.environ, "XDG_CACHE_HOME": str(cache)}
    env.pop("NUMBA_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-c", code], env=env, cwd=cache, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_numba_starts_on_first_kernel_call_and_caches_for_the_user(tmp_path):
    code = FIRST_USE.format(n=SMALL)
    assert run_python(code, tmp_path) == "1"  # compiled: the callback ran once
    assert any(p.name.startswith("weld._hash_kernel") for p in (tmp_path / "toonprep" / "numba").rglob("*.nbi"))
    assert run_python(code, tmp_path) == "0"  # loaded from the cache: no compile, no callback


def test_kernels_calling_kernels_of_another_module(tmp_path):
    """edges' kernel calls adjacency's _cosine: the first call, in a fresh process, binds what it needs."""
    code = (
        "import numpy as np\n"
        "from toonprep.geometry import edges\n"
        "positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 1]], np.float64)\n"
        "tri = np.array([[0, 1, 2], [2, 1, 3]], np.int64)\n"
        "normals = np.cross(positions[tri[:, 1]] - positions[tri[:, 0]], positions[tri[:, 2]] - positions[tri[:, 0]])\n"
        "found = edges.feature_edges(tri, np.arange(4), normals, crease_angle=10.0)\n"
        "print(found.counts()['crease'], found.counts()['border'])\n"
    )
    assert run_python(code, tmp_path) == "1 4"


@pytest.mark.parametrize("quiet", [False, True])
def test_cli_says_once_that_it_compiles(tmp_path, quiet):
    """A large mesh on an empty cache: one line on stderr while numba compiles, none on the next run."""
    from toonprep.gltf.build import add_mesh, new_document

    rng = np.random.default_rng(0)
    positions = rng.random((SMALL, 3)).astype(np.float32)
    doc = new_document("big")
    add_mesh(doc, "points", {"POSITION": positions}, np.arange(SMALL - SMALL % 3, dtype=np.uint32).reshape(-1, 3))
    source = tmp_path / "big.glb"
    doc.save(source)
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache")}
    env.pop("NUMBA_CACHE_DIR", None)
    argv = [sys.executable, "-m", "toonprep_cli", "inspect", str(source)] + (["-q"] if quiet else [])
    first = subprocess.run(argv, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    again = subprocess.run(argv, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert first.returncode == again.returncode == 0, first.stderr + again.stderr
    said = [line for line in first.stderr.splitlines() if "compiling" in line]
    assert said == ([] if quiet else ["toonprep: compiling numeric kernels for first use (once: later runs load them "
                                      "from the cache)"])
    assert "compiling" not in again.stderr


def test_every_toonprep_kernel_goes_through_the_lazy_njit():
    """A kernel decorated by numba's own njit would import numba on import (the start-up small commands avoid) and,
    with cache=True, cache beside the source: jit_cache's locator is installed by lazy_jit, before it decorates."""
    import re
    from pathlib import Path

    import toonprep

    direct = re.compile(r"^\s*(from numba import .*\b(njit|jit|vectorize|guvectorize)\b|@numba\.(njit|jit)\b)", re.M)
    offenders = [
        str(path.relative_to(Path(toonprep.__file__).parent))
        for path in sorted(Path(toonprep.__file__).parent.rglob("*.py"))
        if direct.search(path.read_text(encoding="utf-8"))
    ]
    assert not offenders, f"use 'from toonprep.geometry.lazy_jit import njit' in {offenders}"


def test_numba_starts_without_scipy_and_its_linear_algebra_still_works(tmp_path):
    """toonprep's first kernel starts numba without its BLAS probe (no scipy.linalg: 0.2 s of start-up); a numba
    function of other code that uses np.dot afterwards still compiles and loads scipy's BLAS itself."""
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from toonprep.geometry import weld\n"
        "weld._hash_groups(np.zeros((3, 3), np.uint32))\n"
        "assert 'numba' in sys.modules and 'scipy.linalg' not in sys.modules, sorted(sys.modules)\n"
        "import numba\n"
        "dot = numba.njit(lambda a, b: np.dot(a, b))\n"
        "print(dot(np.arange(3.0), np.arange(3.0)), 'scipy.linalg' in sys.modules)\n"
    )
    assert run_python(code, tmp_path) == "5.0 True"
