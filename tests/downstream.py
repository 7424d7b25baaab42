"""Third-party glTF tools the tests run on toonprep's outputs, pinned in tools/downstream (npm): glTF-Transform's
CLI (``gltf-transform``) and gltfpack.

``run(tool, *args)`` runs one and returns its completed process (stdout and stderr as text); a failing run fails the
test with the tool's message. When node or the packages are missing the calling test skips, unless
``TOONPREP_REQUIRE_VALIDATOR=1`` (set by .ci/run, which installs them through scripts/test.sh), where it fails.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = ROOT / "tools" / "downstream" / "node_modules" / ".bin"
TOOLS = ("gltf-transform", "gltfpack")


def available(tool: str) -> bool:
    return shutil.which("node") is not None and (BIN / tool).exists()


def require(tool: str) -> Path:
    """The tool's executable; skips (or fails under TOONPREP_REQUIRE_VALIDATOR=1) when it is not installed."""
    if not available(tool):
        message = f"{tool} not installed (run: npm ci --prefix tools/downstream)"
        if os.environ.get("TOONPREP_REQUIRE_VALIDATOR") == "1":
            pytest.fail(message)
        pytest.skip(message)
    return BIN / tool


def run(tool: str, *args: str | Path) -> subprocess.CompletedProcess[str]:
    result = subprocess.run(
        [str(require(tool)), *map(str, args)], capture_output=True, text=True, timeout=300, check=False
    )
    if result.returncode != 0:
        pytest.fail(f"{tool} {' '.join(map(str, args))} failed: {result.stderr.strip() or result.stdout.strip()}")
    return result


def gltf_transform_copy(source: Path, target: Path) -> Path:
    """``gltf-transform copy``: reads (decoding meshopt and Draco with its own decoders) and writes uncompressed."""
    run("gltf-transform", "copy", source, target)
    return target


def gltfpack(source: Path, target: Path, *flags: str) -> str:
    """``gltfpack -i source -o target flags``; returns what it printed (its warnings)."""
    result = run("gltfpack", "-i", source, "-o", target, *flags)
    return result.stdout + result.stderr
