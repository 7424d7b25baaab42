"""Selection and mixing options shared by ``transfer-normals`` and ``edit-normals`` (see toonprep.steps.selection)."""

from __future__ import annotations

import argparse
from typing import Any


def add_selection_arguments(parser: argparse.ArgumentParser) -> None:
    """The selection and mixing options shared with edit-normals."""
    group = parser.add_argument_group("selection (all given filters must match; none: every triangle primitive)")
    group.add_argument("--mesh", action="append", default=[], metavar="NAME",
                       help="only meshes with this name or index (repeatable)")
    group.add_argument("--primitive", action="append", type=int, default=[], metavar="I",
                       help="only primitive I of each selected mesh (repeatable)")
    group.add_argument("--material", action="append", default=[], metavar="NAME",
                       help="only primitives with this material (repeatable)")
    group.add_argument("--mask", metavar="SPEC",
                       help="per-vertex weight: color.r (COLOR_0 r; .g .b .a), ATTRIBUTE[.c] (_MASK, COLOR_1.a; c = "
                            "r g b a, x y z w or 0-3), or joint:NAME[,NAME] (skin weight); clipped to [0, 1]")
    group.add_argument("--mask-invert", action="store_true", help="use 1 - mask")
    group.add_argument("--mask-threshold", type=float, metavar="T",
                       help="turn the mask into 0/1: selected where mask >= T (default: use it as a weight)")
    mixing = parser.add_argument_group("mixing")
    mixing.add_argument("--mix", choices=("blend", "copy", "add"), default="blend",
                        help="blend (default): slerp from the old to the new normal by factor x mask; copy: replace "
                             "where the weight is > 0; add: normalize(old + weight * new)")
    mixing.add_argument("--factor", type=float, default=1.0, metavar="F", help="strength in [0, 1] (default 1)")
    mixing.add_argument("--falloff", type=float, default=0.0, metavar="D",
                        help="fade the edit out over distance D beyond the selection's border, along the surface "
                             "(model units; default 0: hard border)")
    mixing.add_argument("--keep-sharp", action="store_true",
                        help="keep the normals of hard edges (vertices sharing a position with different normals)")
    layer = parser.add_argument_group("layering (edits stack in the order they first ran; paint is one of them)")
    layer.add_argument("--as", dest="id", metavar="NAME",
                       help="name this edit: edits with different names stack, and rerunning a name replaces only "
                            "that edit (default: the unnamed edit of this command, which a rerun replaces)")


def selection_options(args: argparse.Namespace) -> dict[str, Any]:
    """The :class:`toonprep.steps.transfer_normals.Selection` fields from parsed arguments."""
    return {
        "mesh": tuple(args.mesh), "primitive": tuple(args.primitive), "material": tuple(args.material),
        "mask": args.mask, "mask_invert": args.mask_invert, "mask_threshold": args.mask_threshold, "mix": args.mix,
        "factor": args.factor, "falloff": args.falloff, "keep_sharp": args.keep_sharp, "id": args.id,
    }


def report_rows(report: dict[str, Any], ui: Any, what: str) -> None:
    """Print the per-primitive detail (-v) and the one-line total."""
    for row in report["primitives"]:
        note = " (restored: no longer selected)" if row.get("restored") else ""
        ui.detail(f"{row['label']}: {row['changed']} of {row['vertices']} normals changed, {row['selected']} "
                  f"selected, {row['beyond_max_distance']} beyond --max-distance, {row['sharp_kept']} kept sharp{note}")
    totals = report["totals"]
    what += f" as {report['id']}" if report.get("id") else ""
    ui.info(f"{what}: {totals['changed']} of {totals['vertices']} normals changed in {len(report['primitives'])} "
            f"primitive(s)")
