"""A real headless browser for the tests: Debian's ``chromium`` driven by playwright-core (pinned in tools/browser).

Pages are served from this machine only (``serve``) and opened by ``run``, which launches chromium headless with
SwiftShader WebGL (``--use-angle=swiftshader --enable-unsafe-swiftshader``), a fresh ``--user-data-dir``, and every
request that is not to 127.0.0.1/localhost aborted (and listed in ``BrowserResult.blocked``). Nothing is fetched at
test time: three.js comes from tools/browser/node_modules (``THREE_DIR``), installed by scripts/test.sh.

When chromium, node or the npm packages are missing the calling test skips, unless ``TOONPREP_REQUIRE_BROWSER=1``
(set by .ci/run), where it fails.

API::

    with serve(root, mounts={"/three/": THREE_DIR}) as base:      # base = "http://127.0.0.1:PORT/"
        result = run(base + "index.html", [
            {"wait": "window.ready === true"},                      # waitForFunction (JS expression, polled)
            {"eval": "window.measure()", "name": "stats"},         # JSON-able value (promises are awaited)
            {"fill": "#bands", "value": 3},                         # set an <input>, fire input + change
            {"click": "#play"},                                     # click a selector
            {"drag": [x0, y0, x1, y1]},                             # mouse drag in page pixels
            {"drop": "#viewport", "files": ["/path/a.glb"]},        # drag-and-drop real files onto a selector
            {"sleep_ms": 100},
            {"screenshot": "a.png", "selector": "canvas"},          # whole page without selector
        ], out_dir=tmp_path, viewport=(640, 480))
        result.results["stats"]; result.screenshots["a.png"]  # -> Path
        result.console_errors  # console.error messages and uncaught page errors
        result.console_warnings; result.console  # warnings; every message as {"type", "text"}
        result.failed; result.blocked  # requests that failed (HTTP >= 400, network); outside requests aborted
        load_png(result.screenshots["a.png"])                   # -> (H, W, 3) uint8 array

``run`` fails the test when the job itself fails (a timeout, a missing selector, a throwing ``eval``), with the
page's console in the message; console errors are returned for the test to judge. Each action may carry its own
``timeout_ms``. ``serve`` maps URL prefixes in ``mounts`` to directories and everything else to ``root``; it
serves ``.js``/``.mjs`` as JavaScript (ES modules need it) and ``.glb`` as model/gltf-binary.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import shutil
import subprocess
import threading
from dataclasses import dataclass, field
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
TOOLS = ROOT / "tools" / "browser"
DRIVER = TOOLS / "drive.js"
THREE_DIR = TOOLS / "node_modules" / "three"
CHROMIUM = Path(os.environ.get("TOONPREP_CHROMIUM", "/usr/bin/chromium"))


def available() -> bool:
    return (
        CHROMIUM.is_file()
        and shutil.which("node") is not None
        and (TOOLS / "node_modules" / "playwright-core").is_dir()
        and THREE_DIR.is_dir()
    )


def require() -> None:
    """Skip the calling test without a browser; fail instead under TOONPREP_REQUIRE_BROWSER=1."""
    if not available():
        message = "headless browser not installed (apt-get install chromium; npm install --prefix tools/browser)"
        if os.environ.get("TOONPREP_REQUIRE_BROWSER") == "1":
            pytest.fail(message)
        pytest.skip(message)


class _Handler(SimpleHTTPRequestHandler):
    extensions_map = {
        **SimpleHTTPRequestHandler.extensions_map,
        ".js": "text/javascript",
        ".mjs": "text/javascript",
        ".glb": "model/gltf-binary",
        ".gltf": "model/gltf+json",
        ".wasm": "application/wasm",
    }

    def __init__(self, *args, root: Path, mounts: dict[str, Path], **kwargs):
        self._mounts = mounts
        super().__init__(*args, directory=str(root), **kwargs)

    def translate_path(self, path: str) -> str:
        url_path = unquote(urlsplit(path).path)
        for prefix, directory in self._mounts.items():
            if url_path.startswith(prefix):
                target = (directory / url_path[len(prefix) :]).resolve()
                if target == directory.resolve() or directory.resolve() in target.parents:
                    return str(target)
                return str(directory / "__outside__")
        return super().translate_path(path)

    def end_headers(self) -> None:
        self.send_header("Cache-Control", "no-store")
        super().end_headers()

    def log_message(self, format: str, *args) -> None:  # noqa: A002  (quiet test output)
        pass


@contextlib.contextmanager
def serve(root: Path, mounts: dict[str, Path] | None = None):
    """Serve ``root`` (and ``mounts``: URL prefix -> directory) on 127.0.0.1, a free port; yields the base URL."""
    handler = functools.partial(_Handler, root=Path(root), mounts={k: Path(v) for k, v in (mounts or {}).items()})
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


@dataclass
class BrowserResult:
    results: dict
    screenshots: dict[str, Path]
    console: list[dict] = field(default_factory=list)
    page_errors: list[str] = field(default_factory=list)
    blocked: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)

    @property
    def console_errors(self) -> list[str]:
        return [m["text"] for m in self.console if m["type"] == "error"] + self.page_errors

    @property
    def console_warnings(self) -> list[str]:
        return [m["text"] for m in self.console if m["type"] == "warning"]


def run(
    url: str,
    actions: list[dict],
    *,
    out_dir: Path,
    viewport: tuple[int, int] = (640, 480),
    timeout_s: float = 180,
    extra_args: list[str] | None = None,
) -> BrowserResult:
    """Open ``url`` in headless chromium, run ``actions`` in order; screenshots land in ``out_dir``."""
    require()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    job = {
        "url": url,
        "actions": actions,
        "out_dir": str(out_dir),
        "viewport": list(viewport),
        "executable": str(CHROMIUM),
        "extra_args": extra_args or [],
        "timeout_ms": int(timeout_s * 1000 * 0.8),
    }
    job_file = out_dir / "browser-job.json"
    job_file.write_text(json.dumps(job))
    proc = subprocess.run(
        ["node", str(DRIVER), str(job_file)], capture_output=True, text=True, timeout=timeout_s + 60, check=False
    )
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    if proc.returncode != 0 or not lines:
        pytest.fail(f"browser driver failed (exit {proc.returncode}): {proc.stderr.strip()[-2000:]}")
    raw = json.loads(lines[-1])
    result = BrowserResult(
        results=raw["results"],
        screenshots={k: Path(v) for k, v in raw["screenshots"].items()},
        console=raw["console"],
        page_errors=raw["page_errors"],
        blocked=raw["blocked"],
        failed=raw["failed"],
    )
    if raw["error"]:
        log = "\n".join(f"  [{m['type']}] {m['text']}" for m in result.console[-40:])
        errors = "\n".join(result.page_errors[-10:])
        pytest.fail(f"browser job failed: {raw['error']}\nconsole:\n{log}\npage errors:\n{errors}\n"
                    f"failed: {result.failed}")
    return result


def load_png(path: Path) -> np.ndarray:
    """A screenshot as an (H, W, 3) uint8 RGB array."""
    from PIL import Image

    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"))
