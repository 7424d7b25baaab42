"""numba's compiled kernels go to the user cache (or NUMBA_CACHE_DIR), never into the package (issue 10.3)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

import toonprep

PACKAGE_DIR = Path(toonprep.__file__).resolve().parent
# One kernel called directly (small inputs of the public functions take numpy paths and compile nothing).
RUN_KERNEL = (
    "import numpy as np; from toonprep.geometry.weld import _hash_groups; _hash_groups(np.zeros((3, 3), np.uint64))"
)


def compiled_files(root: Path) -> list[Path]:
    return [p for p in root.rglob("*") if p.suffix in (".nbi", ".nbc")]


def run_with(env_changes: dict[str, str | None]) -> None:
    env = dict(os.environ)
    for key, value in env_changes.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    subprocess.run([sys.executable, "-c", RUN_KERNEL], env=env, check=True, timeout=300)


def new_in_package(since: float) -> list[Path]:
    return [p for p in compiled_files(PACKAGE_DIR) if p.stat().st_mtime >= since]


@pytest.mark.parametrize("xdg", [True, False])
def test_kernels_compile_into_the_user_cache(tmp_path, xdg):
    start = time.time() - 1
    changes = {"NUMBA_CACHE_DIR": None}
    if xdg:
        changes["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
        expected = tmp_path / "xdg" / "toonprep" / "numba"
    else:
        changes["XDG_CACHE_HOME"] = None
        changes["HOME"] = str(tmp_path / "home")
        expected = tmp_path / "home" / ".cache" / "toonprep" / "numba"
    run_with(changes)
    files = compiled_files(expected)
    assert any(p.name.startswith("weld._hash_kernel") for p in files), f"nothing compiled under {expected}"
    assert not new_in_package(start)


def test_numba_cache_dir_is_honoured(tmp_path):
    start = time.time() - 1
    run_with({"NUMBA_CACHE_DIR": str(tmp_path / "numba"), "XDG_CACHE_HOME": str(tmp_path / "xdg")})
    assert any(p.name.startswith("weld._hash_kernel") for p in compiled_files(tmp_path / "numba"))
    assert not (tmp_path / "xdg").exists()
    assert not new_in_package(start)


def test_other_packages_keep_numbas_default(tmp_path):
    module = tmp_path / "other_kernel.py"
    module.write_text("from numba import njit\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n")
    code = RUN_KERNEL + "; import other_kernel; assert other_kernel.twice(2) == 4"
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "xdg"), "PYTHONPATH": str(tmp_path)}
    env.pop("NUMBA_CACHE_DIR", None)
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=300, cwd=tmp_path)
    assert compiled_files(tmp_path / "__pycache__"), "numba's in-tree default should apply to other packages"
    assert not [p for p in compiled_files(tmp_path / "xdg") if p.name.startswith("other_kernel")]
    assert any(p.name.startswith("weld._hash_kernel") for p in compiled_files(tmp_path / "xdg"))
