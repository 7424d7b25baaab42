"""One asset's work, as a worker runs it: apply the pipeline, digest the outputs, render the report's picture.

:func:`run_task` never raises for a bad asset: every failure (bad input, a full disk, a bug in a step) becomes the
result's one-line ``error``, so one failing asset fails alone, wherever it runs. It is a plain function of a
picklable :class:`AssetTask`, so a local process pool and a dask.distributed cluster run the same code; workers
read and write through the (absolute) paths they are given.
"""

from __future__ import annotations

import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ToonprepError


@dataclass(frozen=True)
class AssetTask:
    """``index`` in the plan, input and output paths, the pipeline; ``process`` False only renders the picture
    (a cached asset whose report picture is missing); ``picture`` the report's PNG path, or None."""

    index: int
    source: Path
    target: Path
    pipeline: Any
    process: bool = True
    picture: Path | None = None


def worker_name() -> str:
    """Who runs this: the dask worker's address inside a dask worker, else ``host:pid``."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


def run_task(task: AssetTask) -> dict[str, Any]:
    """Process one asset; returns ``{"index", "input", "output", "worker", "seconds", ...}`` with either
    ``steps``, ``notes`` and ``files`` (output digests, see :func:`toonprep.pipeline.cache.output_files`), or
    ``error``; plus ``picture`` (its path) or ``picture_error`` when a picture was asked for."""
    from . import process_file
    from .cache import code_digest, output_files

    start = time.perf_counter()
    result: dict[str, Any] = {"index": task.index, "input": str(task.source), "output": str(task.target),
                              "worker": worker_name()}
    if task.process:
        try:
            result.update(process_file(task.source, task.target, task.pipeline))
            if "error" not in result:
                result["files"] = output_files(task.target)
                result["code"] = code_digest()  # the client caches only what its own code would have written
        except OSError as err:  # a write that failed below the document layer (disk full, permissions)
            result["error"] = f"cannot write {task.target.name}: {err.strerror or err}"
        except Exception as err:  # a bug in a step: this asset fails, the others go on
            result["error"] = f"internal error: {type(err).__name__}: {err}"
    if task.picture is not None and "error" not in result:
        try:
            render_before_after(task.source, task.target, task.picture)
            result["picture"] = str(task.picture)
        except ToonprepError as err:
            result["picture_error"] = str(err)
        except Exception as err:  # no usable OpenGL, a driver error: the report goes on without the picture
            result["picture_error"] = f"{type(err).__name__}: {err}"
    result["seconds"] = round(time.perf_counter() - start, 4)
    return result


#: The report's before/after picture: the previewer's default toon look at a small size, as ``toonprep demo``.
PICTURE_SIZE = (240, 270)


def render_before_after(source: Path, target: Path, picture: Path) -> None:
    """Write ``picture`` (PNG): the input and the output side by side under one camera, each with its hull outline
    from what it has ("auto": the input's lighting normals, the output's baked outline channel)."""
    from ..gltf import load, write_atomic
    from ..preview.images import encode_png
    from ..preview.renderer import RenderOptions
    from ..preview.views import render_views

    options = RenderOptions(size=PICTURE_SIZE, outline_width=5.0, bands=3, specular=True, rim=True)
    views = render_views([load(source), load(target)], options, azimuth=40.0, elevation=28.0)
    write_atomic(picture, encode_png(views["image"]))
