"""``toonprep view --web``: the interactive three.js viewer, served from this machine or exported as static files.

The site is a fixed set of files, the same for both (:func:`site_files`):

    index.html, viewer.js, viewer.css          toonprep/web/static (the page)
    toonprep-three.js                          shaders/engines/three (the module the page is built on)
    three/...                                  three.js: build/three.module.js and the example modules the page
                                               imports, with everything they import (found by find_three)
    model.glb                                  the model as toonprep loaded it, written as one GLB (external
                                               buffers and images embedded, Draco/meshopt already decoded, so the
                                               page needs no decoder)
    config.json                                {"model": "model.glb", "name": the model's file name}
    tam.png, tam.json, blue-noise.json         the style control's inputs: the TAM of ``bake-ramp --hatching``
                                               with its defaults (atlas and listing) and the 64x64 blue-noise map
                                               (toonprep.ramp.dither), made on the first request

:func:`serve` answers only GET/HEAD for those paths, on 127.0.0.1 only; :func:`export` writes them to a new folder
(all or nothing). Standard library only (plus toonprep's own glTF layer to read the model, and its ramp layer for
the style inputs).
"""

from __future__ import annotations

import functools
import json
import os
import re
import shutil
import tempfile
import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

from toonprep.errors import ToonprepError, require
from toonprep.gltf.atomic import usual_mode

STATIC = Path(__file__).resolve().parent / "static"
#: The three.js files the page imports (relative to the package root); their own imports are followed.
THREE_ENTRIES = (
    "build/three.module.js",
    "examples/jsm/loaders/GLTFLoader.js",
    "examples/jsm/controls/OrbitControls.js",
)
#: Environment variable naming a three.js package folder (as --three does).
THREE_ENV = "TOONPREP_THREE"
_IMPORT = re.compile(r"""(?:\bfrom\s*|\bimport\s*\(?\s*)['"](\.{1,2}/[^'"]+)['"]""")
_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
          ".css": "text/css; charset=utf-8", ".json": "application/json", ".glb": "model/gltf-binary"}


def _module_dir() -> Path:
    """shaders/engines/three of the source tree, or the copy a wheel installs in toonprep.shaders."""
    here = Path(__file__).resolve()
    for root in (here.parents[2] / "shaders", here.parents[1] / "shaders"):
        if (root / "engines" / "three" / "toonprep-three.js").is_file():
            return root / "engines" / "three"
    raise ToonprepError("the toonprep three.js module (shaders/engines/three/toonprep-three.js) is missing")


def find_three(explicit: Path | None = None) -> Path:
    """The three.js package folder: ``explicit`` (--three), else $TOONPREP_THREE, else node_modules/three in the
    working folder, else the copy the repository's tests install (tools/browser/node_modules/three)."""
    here = Path(__file__).resolve()
    if explicit is not None:
        candidates = [Path(explicit)]
    elif os.environ.get(THREE_ENV):
        candidates = [Path(os.environ[THREE_ENV])]
    else:
        candidates = [Path.cwd() / "node_modules" / "three", here.parents[2] / "tools" / "browser" / "node_modules" /
                      "three", _module_dir() / "node_modules" / "three"]
    for folder in candidates:
        if all((folder / entry).is_file() for entry in THREE_ENTRIES):
            return folder
    if explicit is not None or os.environ.get(THREE_ENV):
        raise ToonprepError(f"{str(candidates[0])!r} is not a three.js package folder (no {THREE_ENTRIES[0]})")
    raise ToonprepError("three.js not found: run 'npm install three' in this folder, or pass --three DIR "
                        f"(a three.js package folder; or set {THREE_ENV})")


def three_files(three: Path) -> list[str]:
    """The files of the three.js package the page needs: THREE_ENTRIES and, transitively, their relative imports
    (paths relative to ``three``, sorted)."""
    root = three.resolve()
    seen: set[str] = set()
    todo = list(THREE_ENTRIES)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        path = (root / name).resolve()
        require(path.is_file() and root in path.parents, f"three.js file {name} is missing from {three}")
        seen.add(name)
        for target in _IMPORT.findall(path.read_text(encoding="utf-8")):
            todo.append((path.parent / target).resolve().relative_to(root).as_posix())
    return sorted(seen)


def model_glb(model: Path, allow_external: bool = False) -> bytes:
    """``model`` as one GLB, through toonprep's loader (bad input: ToonprepError)."""
    from toonprep.gltf import load

    suffix = model.suffix.lower()
    require(suffix in (".glb", ".gltf"), f"{model.name}: view --web shows glTF files (.glb, .gltf), got {suffix!r}")
    return load(model, allow_outside=allow_external).to_glb()


def site_files(glb: bytes, name: str, three: Path) -> dict[str, Callable[[], bytes]]:
    """URL path (no leading slash) -> a function giving the bytes, for every file of the site showing the model
    ``glb`` (from :func:`model_glb`) under the file name ``name``."""
    config = json.dumps({"model": "model.glb", "name": name}).encode()
    files: dict[str, Callable[[], bytes]] = {}
    for page in ("index.html", "viewer.js", "viewer.css"):
        files[page] = (STATIC / page).read_bytes
    files["toonprep-three.js"] = (_module_dir() / "toonprep-three.js").read_bytes
    for part in three_files(three):
        files[f"three/{part}"] = (three / part).read_bytes
    files["model.glb"] = lambda: glb
    files["config.json"] = lambda: config
    files.update(style_files())
    return files


def style_files() -> dict[str, Callable[[], bytes]]:
    """The hatching and dither inputs of the page's style control (module docstring), each made once."""
    @functools.lru_cache(maxsize=1)
    def tam() -> tuple[bytes, bytes]:
        import numpy as np

        from toonprep.preview.styles import default_tam
        from toonprep.ramp.hatching import tam_atlas
        from toonprep.ramp.png import encode_png

        atlas, listing = tam_atlas(default_tam())
        grey = np.where(atlas > 0.5, 255, 0).astype(np.uint8)
        return encode_png(np.repeat(grey[..., None], 3, axis=2)), json.dumps({"image": "tam.png", **listing}).encode()

    def noise() -> bytes:
        from toonprep.preview.styles import blue_noise_map

        return json.dumps([round(float(v), 6) for v in blue_noise_map().ravel()]).encode()

    return {"tam.png": lambda: tam()[0], "tam.json": lambda: tam()[1], "blue-noise.json": noise}


class _Handler(BaseHTTPRequestHandler):
    files: dict[str, Callable[[], bytes]] = {}

    def do_GET(self) -> None:  # noqa: N802  (http.server's naming)
        self._answer(body=True)

    def do_HEAD(self) -> None:  # noqa: N802
        self._answer(body=False)

    def _answer(self, body: bool) -> None:
        path = unquote(urlsplit(self.path).path).lstrip("/") or "index.html"
        producer = self.files.get(path)
        if producer is None:
            self.send_error(404, "not part of this viewer")
            return
        data = producer()
        self.send_response(200)
        self.send_header("Content-Type", _TYPES.get(Path(path).suffix, "application/octet-stream"))
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        if body:
            self.wfile.write(data)

    def log_message(self, format: str, *args) -> None:  # noqa: A002  (quiet: the command prints its own lines)
        pass


class ViewerServer:
    """The site on 127.0.0.1:``port`` (0: a free port) in a background thread; ``url``, ``stop()``."""

    def __init__(self, files: dict[str, Callable[[], bytes]], port: int = 0):
        handler = type("ViewerHandler", (_Handler,), {"files": files})
        try:
            self._server = ThreadingHTTPServer(("127.0.0.1", port), handler)
        except OSError as err:
            raise ToonprepError(f"cannot listen on 127.0.0.1:{port}: {err.strerror}") from None
        self._server.daemon_threads = True
        self.url = f"http://127.0.0.1:{self._server.server_address[1]}/"
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._server.shutdown()
        self._server.server_close()


def export(files: dict[str, Callable[[], bytes]], folder: Path) -> list[Path]:
    """Write the site into ``folder``, which must not exist or be empty; all files or none. Returns the files."""
    folder = Path(folder)
    require(not folder.exists() or (folder.is_dir() and not any(folder.iterdir())),
            f"--export {str(folder)!r} exists and is not an empty folder")
    parent = folder.resolve().parent
    require(parent.is_dir(), f"--export {str(folder)!r}: the folder {str(parent)!r} does not exist")
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=parent))
    try:
        for name, producer in files.items():
            target = staging / name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(producer())
        if folder.exists():  # an empty folder the user made: keep its mode
            staging.chmod(folder.stat().st_mode & 0o7777)
            folder.rmdir()
        else:  # mkdtemp makes 0700 folders; a site is read by web servers running as other users
            staging.chmod(usual_mode(0o777))
        staging.rename(folder)
    except OSError as err:
        shutil.rmtree(staging, ignore_errors=True)
        raise ToonprepError(f"cannot write --export {str(folder)!r}: {err.strerror}") from None
    return sorted(folder / name for name in files)
