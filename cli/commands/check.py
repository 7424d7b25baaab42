"""toonprep check: did every channel toonprep baked survive the rest of the pipeline (see toonprep.check)?"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

NAME = "check"
SUMMARY = ("check that the toon channels recorded in a file survived later tools (exit 1, one line per loss; NaN "
           "positions fail; other mesh health a later tool did not cause, lost normal-layer starts and stale "
           "records only warn)")
EXAMPLES = """
toonprep check build/hero.glb
toonprep check build/hero.glb --against hero.toon.glb
toonprep check build/hero.glb --json > check.json
toonprep check build/hero.glb --strict        # mesh health findings (degenerate triangles, ...) fail too
"""

#: Why a finding that does not fail is only a warning, by its kind.
WHY_WARNED = {"health": "mesh health, not a toon channel", "layer": "recoverable, not a toon channel",
              "record": "a stale record, not a toon channel"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="FILE", type=Path, help="glTF file to check (.glb/.gltf)")
    parser.add_argument("--against", metavar="BAKED", type=Path,
                        help="the file toonprep wrote: compare the outline normals with it by position")
    parser.add_argument("--tolerance", type=float, default=2.0, metavar="DEG",
                        help="largest angle between checked and baked outline normals with --against (default 2)")
    parser.add_argument("--strict", action="store_true",
                        help="fail (exit 1) on every finding, also mesh health problems the file already had "
                             "(degenerate triangles, zero normals), those whose origin is unknown, lost "
                             "normal-layer starts and stale toonprep records")
    parser.add_argument("--allow-external", action="store_true", help="allow URIs outside the asset's folder")


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.check import check_document
    from toonprep.errors import ToonprepError
    from toonprep.gltf import load

    if not args.tolerance > 0:
        raise ToonprepError(f"--tolerance must be a positive angle in degrees, not {args.tolerance}")
    doc = load(args.input, allow_outside=args.allow_external)
    against = load(args.against, allow_outside=args.allow_external) if args.against is not None else None
    report = check_document(doc, against, args.tolerance, strict=args.strict)
    for note in doc.notes + report["notes"]:
        ui.detail(note)
    for finding in report["findings"]:  # the result itself: printed even with --quiet (stderr under --json)
        if finding["fails"]:
            print(finding["line"], file=sys.stderr if args.json else sys.stdout)
    for finding in report["findings"]:  # mesh health or a lost layer start that does not fail: a warning
        if not finding["fails"]:
            ui.warn(f"{finding['line']} [{WHY_WARNED.get(finding['kind'], 'warning')}: --strict fails on it]")
    if report["ok"]:
        health = sum(not f["fails"] and f["kind"] == "health" for f in report["findings"])
        layers = sum(not f["fails"] and f["kind"] == "layer" for f in report["findings"])
        records = sum(not f["fails"] and f["kind"] == "record" for f in report["findings"])
        also = (f"; {health} mesh health warning(s)" if health else "") + (
            f"; {layers} lost normal-layer start(s)" if layers else "") + (
            f"; {records} stale toonprep record(s)" if records else "")
        ui.info(f"{args.input.name}: every recorded channel survived "
                f"({', '.join(report['checked']) or 'no steps'}){also}")
    if report["compared"] == []:
        ui.warn(f"{args.against.name} records no bake-outline-normals: no outline normals were compared")
    report["exit_status"] = 0 if report["ok"] else 1
    return report
