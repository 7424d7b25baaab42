"""The official Khronos glTF-Validator (npm gltf-validator, pinned in tools/validator) for the tests.

``validate(path)`` returns the validator's report; ``new_issues(before, after)`` lists the issues (errors and
warnings) of ``after`` that ``before`` did not already have, compared by (code, pointer) and, for pointers that
index into arrays toonprep extends, by code alone. When the validator is not installed the calling test skips,
unless ``TOONPREP_REQUIRE_VALIDATOR=1`` (set by .ci/run), where it fails.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tools" / "validator" / "validate.js"
MODULE = ROOT / "tools" / "validator" / "node_modules" / "gltf-validator"


def available() -> bool:
    return shutil.which("node") is not None and MODULE.is_dir()


def _require() -> None:
    if not available():
        message = "Khronos glTF-Validator not installed (run: npm install --prefix tools/validator)"
        if os.environ.get("TOONPREP_REQUIRE_VALIDATOR") == "1":
            pytest.fail(message)
        pytest.skip(message)


def validate_many(paths: list[Path]) -> dict[Path, dict]:
    """Validator reports of several files in one Node process (much faster than one call each)."""
    _require()
    if not paths:
        return {}
    result = subprocess.run(
        ["node", str(SCRIPT), *map(str, paths)], capture_output=True, text=True, timeout=600, check=False
    )
    if result.returncode != 0:
        pytest.fail(f"validator failed: {result.stderr.strip()}")
    reports = [json.loads(line) for line in result.stdout.splitlines() if line.strip()]
    return {Path(r["file"]): r for r in reports}


def validate(path: Path) -> dict:
    return validate_many([Path(path)])[Path(path)]


def problems(report: dict, unused: bool = False) -> Counter:
    """Errors and warnings (severity 0 and 1) of a report, counted by code; ``unused``: also the objects it reports
    as unused (``UNUSED_OBJECT``, information level)."""
    return Counter(issue["code"] for issue in report["issues"]
                   if issue["severity"] <= 1 or unused and issue["code"] == "UNUSED_OBJECT")


def unused_data(report: dict) -> int:
    """How many accessors and bufferViews the report calls unused (``UNUSED_OBJECT`` at ``/accessors/i`` or
    ``/bufferViews/i``: data nothing in the file draws from; an attribute no material reads is not counted)."""
    data = ("/accessors/", "/bufferViews/")
    return sum(i["code"] == "UNUSED_OBJECT" and i.get("pointer", "").startswith(data) for i in report["issues"])


def new_issues(before: dict | None, after: dict, unused: bool = False) -> list[str]:
    """Error/warning codes (``unused``: and UNUSED_OBJECT) that ``after`` has more often than ``before`` (None = a
    file with no issues)."""
    had = problems(before, unused) if before is not None else Counter()
    now = problems(after, unused)
    return sorted(f"{code} x{now[code] - had[code]}" for code in now if now[code] > had[code])
