"""toonprep run: apply a pipeline file's steps to many files (a pre-export stage), cached, locally or on dask."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

NAME = "run"
SUMMARY = "run the steps of a TOML pipeline file over files and folders (cached, parallel, dask, HTML report)"
EXAMPLES = """
toonprep run pipeline.toml assets/ -o build/                      # unchanged assets are skipped (cache)
toonprep run pipeline.toml assets/ -o build/ --dry-run            # what would run, and why
toonprep run pipeline.toml assets/ -o build/ --jobs 2 --report build/report
toonprep run pipeline.toml assets/ -o build/ --scheduler tcp://farm:8786 --json
toonprep run pipeline.toml assets/ -o build/ --scheduler local:4  # a dask LocalCluster of 4 workers
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("pipeline", type=Path, help="pipeline TOML file ([[step]] tables; see docs/commands/run.md)")
    parser.add_argument("inputs", nargs="+", type=Path, help="files and folders (folders are searched recursively)")
    parser.add_argument("-o", "--output", type=Path, required=True, help="output folder (mirrors input folders)")
    parser.add_argument("-j", "--jobs", type=int, default=1, help="local worker processes (default 1)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run on dask.distributed: tcp://HOST:PORT of a scheduler, or local:N for a LocalCluster")
    parser.add_argument("--cache", type=Path, metavar="DIR",
                        help="cache folder (default OUTDIR/.toonprep-cache); unchanged assets are not redone")
    parser.add_argument("--force", action="store_true", help="redo every asset, cached or not (the cache is updated)")
    parser.add_argument("--dry-run", action="store_true",
                        help="print what would run and why (new, changed, cached); touch nothing")
    parser.add_argument("--report", type=Path, metavar="DIR",
                        help="write DIR/report.json and DIR/index.html (before/after pictures, validator status)")
    parser.add_argument("--keep-going", action="store_true", help="exit 0 even when some files failed")


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.errors import ToonprepError, require
    from toonprep.pipeline import load_pipeline, plan_outputs
    from toonprep.pipeline.batch import run_batch, verdicts
    from toonprep.pipeline.cache import CACHE_FOLDER, Cache
    from toonprep.pipeline.executors import make_executor
    from toonprep.pipeline.report import finish_report

    require(args.jobs >= 1, f"--jobs must be at least 1, got {args.jobs}")
    require(not (args.scheduler and args.jobs != 1), "--jobs is for local runs; with --scheduler the cluster decides")
    pipeline = load_pipeline(args.pipeline)
    plan = plan_outputs(pipeline, args.inputs, args.output)
    if args.report is not None:  # refused before any work, not after the whole batch
        from ..common import check_folder_can_be_made

        require(not args.report.is_file(), f"--report {str(args.report)!r} is a file, not a folder")
        check_folder_can_be_made(args.report)
    cache = Cache(args.cache if args.cache is not None else args.output / CACHE_FOLDER)
    if args.dry_run:
        return _dry_run(args, ui, plan, verdicts(pipeline, plan, cache, args.force))

    start = time.perf_counter()
    pictures = args.report / "images" if args.report is not None else None
    executor = make_executor(args.jobs, args.scheduler, len(plan))
    try:
        ui.detail(f"running {len(plan)} asset(s) on {executor.description}")
        batch = run_batch(pipeline, plan, executor, cache, args.force, pictures)
        results = sorted(ui.progress(batch, total=len(plan), description="assets"), key=lambda r: r["index"])
    finally:
        executor.close()
    summary = finish_report(results, args.report, cache, {
        "pipeline": str(args.pipeline), "output": str(args.output), "executor": executor.description,
        "seconds": round(time.perf_counter() - start, 3)}, pictures_wanted=pictures is not None)
    for result in results:
        _log(ui, result)
    counts = summary["counts"]
    ui.info(f"{counts['new'] + counts['changed']} written ({counts['new']} new, {counts['changed']} changed), "
            f"{counts['cached']} cached, {counts['failed']} failed"
            + (f", {counts['retried']} retried after a worker died" if counts["retried"] else "")
            + f" in {summary['seconds']:.2f} s on {executor.description}")
    if args.report is not None:
        ui.info(f"report: {args.report / 'index.html'}")
    if counts["failed"] and not args.keep_going:
        error = ToonprepError(f"{counts['failed']} of {len(results)} file(s) failed (see the warnings above)")
        error.summary = summary
        raise error
    return summary


def _log(ui: Any, result: dict[str, Any]) -> None:
    """One line per asset: what happened, where (which worker) and how long it took."""
    if result["status"] == "failed":
        where = f" [{result['worker']}]" if result.get("worker") else ""
        ui.warn(f"{result['input']}: {result['error']}{where}")
        return
    if result["status"] == "cached":
        ui.detail(f"cached  {result['output']}")
        return
    retried = f", retried after {result['retried']} worker death(s)" if result.get("retried") else ""
    ui.info(f"{result['status']:7} {result['output']} ({result['reason']}; {result.get('worker')}, "
            f"{result.get('seconds', 0):.2f} s{retried})")


def _dry_run(args: argparse.Namespace, ui: Any, plan: list, found: list) -> dict[str, Any]:
    files = []
    for (source, target), verdict in zip(plan, found, strict=True):
        files.append({"input": str(source), "output": str(target), "status": verdict.status, "reason": verdict.reason})
        ui.info(f"{verdict.status:7} {target} ({verdict.reason})")
    counts = {status: sum(f["status"] == status for f in files) for status in ("new", "changed", "cached")}
    ui.info(f"dry run: {counts['new']} new, {counts['changed']} changed, {counts['cached']} cached; nothing written")
    return {"pipeline": str(args.pipeline), "dry_run": True, "counts": counts, "files": files}
