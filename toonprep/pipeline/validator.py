"""The Khronos glTF-Validator at run time, where it is installed (optional): what ``run --report`` shows.

Found, in this order: a source checkout's ``tools/validator`` (``validate.js`` with ``node_modules/gltf-validator``
installed by ``npm install --prefix tools/validator``, run with ``node``), then a ``gltf-validator`` command on
PATH that speaks the same protocol (file paths as arguments, one JSON report per line on stdout:
``{"file", "errors", "warnings", "issues": [{"code", "severity", "pointer", "message"}]}``).
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path
from typing import Any

from ..errors import ToonprepError

_CHECKOUT = Path(__file__).resolve().parents[2] / "tools" / "validator"


def find_validator() -> list[str] | None:
    """The command (argument list) that validates files, or None when no validator is installed."""
    node = shutil.which("node")
    script = _CHECKOUT / "validate.js"
    if node and script.is_file() and (_CHECKOUT / "node_modules" / "gltf-validator").is_dir():
        return [node, str(script)]
    command = shutil.which("gltf-validator")
    return [command] if command else None


def validate_files(paths: list[Path], command: list[str], timeout: float = 900.0) -> dict[str, dict[str, Any]]:
    """``{str(path): {"errors", "warnings", "codes": [codes of errors and warnings, most frequent first]}}``
    for every file, from one validator process; a validator that fails is a :class:`ToonprepError`."""
    if not paths:
        return {}
    try:
        done = subprocess.run([*command, *map(str, paths)], capture_output=True, text=True, timeout=timeout,
                              check=False)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise ToonprepError(f"the glTF validator could not run: {err}") from None
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no message"])[-1]
        raise ToonprepError(f"the glTF validator failed: {last}")
    verdicts: dict[str, dict[str, Any]] = {}
    for line in done.stdout.splitlines():
        if line.strip():
            report = json.loads(line)
            codes: dict[str, int] = {}
            for issue in report.get("issues", []):
                if issue.get("severity", 9) <= 1:
                    codes[issue["code"]] = codes.get(issue["code"], 0) + 1
            verdicts[report["file"]] = {"errors": report.get("errors", 0), "warnings": report.get("warnings", 0),
                                        "codes": sorted(codes, key=lambda c: -codes[c])}
    return verdicts
