"""A batch run: decide from the cache what to do for each asset, run the rest on an executor, record the results.

Each asset's result (a dict, JSON-ready) has ``index``, ``input``, ``output``, ``status`` — ``new`` (not in the
cache), ``changed`` (redone: see ``reason``), ``cached`` (skipped: its output is still the one recorded) or
``failed`` (``error`` is the one-line message) — and, for processed assets, ``worker``, ``seconds``, ``steps``
(each step's report) and ``notes``; ``retried`` when a worker died while it held the asset; ``picture`` /
``picture_error`` when pictures were asked for.

A finished asset's cache entry is written as soon as its result arrives, so an interrupted run keeps what it
finished. Temporary files that killed workers left beside outputs are removed at the end of the batch.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from ..errors import ToonprepError
from .cache import Cache, Verdict, code_digest, digest, pipeline_digest
from .executors import InlineExecutor
from .tasks import AssetTask, run_task


def verdicts(pipeline: Any, plan: list[tuple[Path, Path]], cache: Cache | None, force: bool = False) -> list[Verdict]:
    """What the cache says about each (source, target) of ``plan`` (``--dry-run`` prints these).

    Without a cache every asset is new; with ``force`` a cached asset is "changed" because of --force. The inputs
    and outputs are read and hashed by a few threads (hashlib releases the GIL), as a warm rerun is mostly that.
    """
    if cache is None:
        return [Verdict("new", "no cache") for _ in plan]
    pipeline_hash = pipeline_digest(pipeline)
    code_digest()  # computed once, before the threads

    def check(item: tuple[Path, Path]) -> Verdict:
        try:
            verdict = cache.check(item[0], item[1], pipeline_hash)
        except ToonprepError as err:  # an unreadable input: it fails (alone) when the task loads it
            return Verdict("new", str(err))
        if force and verdict.status == "cached":
            return Verdict("changed", "--force", verdict.key, verdict.entry)
        return verdict

    if len(plan) < 8:
        return [check(item) for item in plan]
    with ThreadPoolExecutor(max_workers=min(4, (os.cpu_count() or 1) + 1)) as pool:
        return list(pool.map(check, plan))


def picture_path(folder: Path, verdict: Verdict, target: Path) -> Path:
    """The report picture of an asset, named by its cache key, so an unchanged asset's picture is reused."""
    key = digest(repr(verdict.key).encode())[:16] if verdict.key else "nokey"
    return folder / f"{target.stem}-{key}.png"


def run_batch(
    pipeline: Any,
    plan: list[tuple[Path, Path]],
    executor: Any = None,
    cache: Cache | None = None,
    force: bool = False,
    pictures: Path | None = None,
) -> Iterator[dict[str, Any]]:
    """Run ``plan`` (from :func:`toonprep.pipeline.plan_outputs`), yielding each asset's result as it completes
    (cached ones first). ``pictures``: a folder for the report's before/after pictures (None: no pictures).

    ``retried`` is added to the yielded dicts once the last task is done (the executor knows it only then).
    """
    executor = executor or InlineExecutor()
    found = verdicts(pipeline, plan, cache, force)
    tasks: list[AssetTask] = []
    for index, ((source, target), verdict) in enumerate(zip(plan, found, strict=True)):
        picture = picture_path(pictures, verdict, target).absolute() if pictures is not None else None
        if verdict.status == "cached":
            result = _cached_result(index, source, target, verdict)
            if picture is not None and picture.is_file():
                result["picture"] = str(picture)
            elif picture is not None:
                tasks.append(AssetTask(index, source.absolute(), target.absolute(), pipeline, False, picture))
                continue
            yield result
        else:
            if cache is not None and verdict.entry is not None:
                cache.forget(target)  # stale from here on: the cache vouches only for what it can show
            tasks.append(AssetTask(index, source.absolute(), target.absolute(), pipeline, True, picture))
    produced: dict[int, dict[str, Any]] = {}
    try:
        for result in executor.map(run_task, tasks):
            index = result["index"]
            (source, target), verdict = plan[index], found[index]
            result["input"], result["output"] = str(source), str(target)
            if verdict.status == "cached":  # a picture-only task
                result = {**_cached_result(index, source, target, verdict), **_picture_fields(result)}
            elif "error" in result:
                result.update(status="failed", reason=verdict.reason)
            else:
                result.update(status=verdict.status, reason=verdict.reason)
                if verdict.key is not None and result.pop("code", None) != verdict.key["code"]:
                    result.setdefault("notes", []).append(
                        f"not cached: worker {result.get('worker')} runs other toonprep code than this client")
                elif cache is not None and verdict.key is not None:
                    stored = {k: result[k] for k in ("steps", "notes") if k in result}
                    try:
                        cache.record(target, verdict.key, result.pop("files"), stored)
                    except ToonprepError as err:  # the output stands; it is only redone next time
                        result.setdefault("notes", []).append(f"not cached: {err}")
            result.pop("files", None)
            result.pop("code", None)
            produced[index] = result
            yield result
        # worker deaths are known once every task is done: annotate the results already handed out
        for index, count in executor.retried().items():
            if index in produced:
                produced[index]["retried"] = count
    finally:
        _sweep_temporaries([target for _, target in plan])


def _cached_result(index: int, source: Path, target: Path, verdict: Verdict) -> dict[str, Any]:
    recorded = (verdict.entry or {}).get("result", {})
    return {"index": index, "input": str(source), "output": str(target), "status": "cached",
            "reason": verdict.reason, **recorded}


def _picture_fields(result: dict[str, Any]) -> dict[str, Any]:
    return {k: result[k] for k in ("picture", "picture_error") if k in result}


def _sweep_temporaries(targets: list[Path]) -> None:
    """Remove what a killed writer left beside these outputs: ``.NAME.*.tmp`` temporary files and ``.NAME.*.old``
    backups (the names :mod:`toonprep.gltf.atomic` uses), for the output and the files named after its stem (a
    .gltf's ``STEM.bin``)."""
    folders: dict[Path, set[str]] = {}
    for target in targets:
        folders.setdefault(target.parent, set()).add(target.stem)
    for folder, names in folders.items():
        try:
            leftovers = [p for pattern in (".*.tmp", ".*.old") for p in folder.glob(pattern)
                         if any(p.name.startswith(f".{n}.") for n in names)]
        except OSError:
            continue
        for path in leftovers:
            with contextlib.suppress(OSError):
                path.unlink()
