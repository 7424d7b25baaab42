"""toonprep edit-normals: radial, directional, align, flatten, smooth and reset edits of the lighting normals."""

from __future__ import annotations

import argparse
from typing import Any

from ..selection import add_selection_arguments, report_rows, selection_options

NAME = "edit-normals"
SUMMARY = "edit the lighting normals of a selection: radial, directional, align AXIS, flatten AXIS, smooth N, reset"
EXAMPLES = """
toonprep edit-normals hero.glb radial --mesh Head --center 0,1.62,0    # spherize the head's normals
toonprep edit-normals hero.glb radial --radii 1,1.3,1.1 --mask color.r --falloff 0.02
toonprep edit-normals hero.glb directional --target 0,3,2 --material Hair --factor 0.5
toonprep edit-normals hero.glb align 0,1,0 --mask _MASK --mix blend --factor 0.3
toonprep edit-normals hero.glb flatten 0,1,0 --material Hair
toonprep edit-normals hero.glb smooth 20 --mesh Body --keep-sharp
toonprep edit-normals hero.glb reset --material Skin --weighting angle
toonprep edit-normals hero.glb align 0,1,0 --material Hair --factor 0.3 --as hair   # stacks on the edits above
"""

OPERATIONS = ("radial", "directional", "align", "flatten", "smooth", "reset")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..common import add_document_io

    add_document_io(parser)
    parser.add_argument("operation", choices=OPERATIONS, metavar="OPERATION",
                        help="radial | directional | align AXIS | flatten AXIS | smooth ITER | reset")
    parser.add_argument("value", nargs="?", metavar="AXIS|ITER",
                        help="X,Y,Z for align and flatten; the number of iterations for smooth (default 10)")
    group = parser.add_argument_group("operation parameters (points in each mesh's coordinates, see --space)")
    group.add_argument("--center", metavar="X,Y,Z",
                       help="radial: the centre (default: centre of the selection's bounding box)")
    group.add_argument("--radii", metavar="A,B,C",
                       help="radial: normals of the concentric ellipsoid with these axis ratios (default: sphere)")
    group.add_argument("--target", metavar="X,Y,Z", help="directional: the point the normals turn toward")
    group.add_argument("--parallel", action="store_true",
                       help="directional: one direction for all, from the edited vertices' centroid to --target")
    group.add_argument("--weighting", choices=("area", "angle", "uniform"), default="area",
                       help="reset: face weighting of the default normals (default area)")
    group.add_argument("--space", choices=("object", "world"), default="object",
                       help="object (default): points and axes in each mesh's own coordinates; world: world space")
    add_selection_arguments(parser)


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.errors import require
    from toonprep.steps import edit_normals as step

    from ..common import load_document, output_path, parse_floats, save_document

    operation = args.operation
    axis, iterations = None, 10
    if operation in ("align", "flatten"):
        require(args.value is not None, f"{operation} needs an axis: edit-normals INPUT {operation} X,Y,Z")
        axis = parse_floats(args.value, 3, f"{operation} axis")
    elif operation == "smooth":
        if args.value is not None:
            require(args.value.isdigit(), f"smooth takes a number of iterations, not {args.value!r}")
            iterations = int(args.value)
    else:
        require(args.value is None, f"{operation} takes no positional value (got {args.value!r})")
    vectors = {name: parse_floats(getattr(args, name), 3, f"--{name}") if getattr(args, name) else None
               for name in ("center", "radii", "target")}
    options = step.Options(operation=operation, axis=axis, iterations=iterations, parallel=args.parallel,
                           weighting=args.weighting, space=args.space, **vectors, **selection_options(args))
    output_path(args)
    doc = load_document(args, ui)
    report = step.apply(doc, options)
    report_rows(report, ui, f"edit-normals {operation}")
    report["output"] = str(save_document(doc, args, ui))
    return report
