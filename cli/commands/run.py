"""toonprep run: apply a pipeline file's steps to many files (a pre-export stage)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

NAME = "run"
SUMMARY = "run the steps of a TOML pipeline file over files and folders (batch, parallel)"
EXAMPLES = """
toonprep run pipeline.toml assets/ -o build/
toonprep run pipeline.toml hero.glb villain.glb -o build/ --jobs 2 --json
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("pipeline", type=Path, help="pipeline TOML file ([[step]] tables; see docs/commands/run.md)")
    parser.add_argument("inputs", nargs="+", type=Path, help="files and folders (folders are searched recursively)")
    parser.add_argument("-o", "--output", type=Path, required=True, help="output folder (mirrors input folders)")
    parser.add_argument("-j", "--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--keep-going", action="store_true", help="exit 0 even when some files failed")


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.errors import ToonprepError
    from toonprep.pipeline import iter_results, load_pipeline, plan_outputs

    pipeline = load_pipeline(args.pipeline)
    plan = plan_outputs(pipeline, args.inputs, args.output)
    results = list(ui.progress(iter_results(pipeline, plan, args.jobs), total=len(plan), description="files"))
    failed = [r for r in results if "error" in r]
    for result in results:
        if "error" in result:
            ui.warn(f"{result['input']}: {result['error']}")
        else:
            ui.info(result["output"])
    summary = {
        "pipeline": str(args.pipeline),
        "files": results,
        "failed": len(failed),
        "written": len(results) - len(failed),
    }
    ui.info(f"{summary['written']} written, {summary['failed']} failed")
    if failed and not args.keep_going:
        error = ToonprepError(f"{len(failed)} of {len(results)} file(s) failed (see the warnings above)")
        error.summary = summary
        raise error
    return summary
