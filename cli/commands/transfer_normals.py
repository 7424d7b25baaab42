"""toonprep transfer-normals: Guilty-Gear-style lighting normals from a proxy shape (sphere, ellipsoid, mesh, ...)."""

from __future__ import annotations

import argparse
from typing import Any

NAME = "transfer-normals"
SUMMARY = "give the selected vertices the normals of a proxy (analytic shape, mesh or smoothed copy) for cel shading"
EXAMPLES = """
toonprep transfer-normals face.glb --proxy ellipsoid --mask color.r            # ellipsoid fitted to the mask
toonprep transfer-normals hero.glb --proxy sphere --center 0,1.62,0.02 --radius 0.11 --mesh Head --falloff 0.03
toonprep transfer-normals hero.glb --proxy mesh:face_proxy.glb#FaceProxy --mask joint:Head --keep-sharp
toonprep transfer-normals hero.glb --proxy smoothed:80 --material Skin --mix blend --factor 0.7
toonprep transfer-normals hero.glb --proxy capsule --fit --mesh Arm --mapping projected --max-distance 0.05
toonprep transfer-normals hero.glb --proxy ellipsoid --proxy-transform world --center 0,1.6,0 --radii .1,.13,.12
"""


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


def selection_options(args: argparse.Namespace) -> dict[str, Any]:
    """The :class:`toonprep.steps.transfer_normals.Selection` fields from parsed arguments."""
    return {
        "mesh": tuple(args.mesh), "primitive": tuple(args.primitive), "material": tuple(args.material),
        "mask": args.mask, "mask_invert": args.mask_invert, "mask_threshold": args.mask_threshold, "mix": args.mix,
        "factor": args.factor, "falloff": args.falloff, "keep_sharp": args.keep_sharp,
    }


def report_rows(report: dict[str, Any], ui: Any, what: str) -> None:
    """Print the per-primitive detail (-v) and the one-line total."""
    for row in report["primitives"]:
        note = " (restored: no longer selected)" if row.get("restored") else ""
        ui.detail(f"{row['label']}: {row['changed']} of {row['vertices']} normals changed, {row['selected']} "
                  f"selected, {row['beyond_max_distance']} beyond --max-distance, {row['sharp_kept']} kept sharp{note}")
    totals = report["totals"]
    ui.info(f"{what}: {totals['changed']} of {totals['vertices']} normals changed in {len(report['primitives'])} "
            f"primitive(s)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..common import add_document_io

    add_document_io(parser)
    proxy = parser.add_argument_group("proxy (vectors in the target mesh's coordinates, see --proxy-transform)")
    proxy.add_argument("--proxy", default="ellipsoid", metavar="SPEC",
                       help="sphere, ellipsoid (default), capsule, cylinder, plane, box (rounded by --radius), "
                            "mesh:PROXY.glb[#node] or smoothed[:ITER] (Taubin-smoothed selection, default 50)")
    proxy.add_argument("--center", metavar="X,Y,Z", help="proxy centre (a point on the plane)")
    proxy.add_argument("--radii", metavar="A,B,C", help="ellipsoid semi-axes, box half extents")
    proxy.add_argument("--radius", type=float, metavar="R", help="sphere/capsule/cylinder radius, box edge rounding")
    proxy.add_argument("--axis", metavar="X,Y,Z", help="capsule/cylinder axis, plane normal")
    proxy.add_argument("--rotation", metavar="RX,RY,RZ",
                       help="ellipsoid/box orientation, XYZ Euler angles in degrees (Blender's default order)")
    proxy.add_argument("--half-length", type=float, metavar="H", help="capsule spine / cylinder half length")
    proxy.add_argument("--fit", action="store_true",
                       help="fit every parameter to the selected vertices (least squares; parameters not given are "
                            "fitted anyway, given ones override the fit)")
    proxy.add_argument("--proxy-transform", choices=("object", "world"), default="object",
                       help="object (default): proxy in each mesh's own coordinates; world: in world space")
    mapping = parser.add_argument_group("mapping")
    mapping.add_argument("--mapping", choices=("nearest-interpolated", "projected", "nearest-vertex"),
                         default="nearest-interpolated",
                         help="nearest-interpolated (default): normal at the closest proxy point; projected: ray "
                              "along the vertex normal both ways (nearest where no hit); nearest-vertex: mesh "
                              "proxies")
    mapping.add_argument("--max-distance", type=float, metavar="D",
                         help="vertices farther than D from the proxy point keep their normal (default: no limit)")
    add_selection_arguments(parser)


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.steps import transfer_normals as step

    from ..common import load_document, output_path, parse_floats, save_document

    vectors = {name: parse_floats(getattr(args, name), 3, f"--{name}") if getattr(args, name) else None
               for name in ("center", "radii", "axis", "rotation")}
    options = step.Options(proxy=args.proxy, radius=args.radius, half_length=args.half_length, fit=args.fit,
                           mapping=args.mapping, max_distance=args.max_distance, proxy_transform=args.proxy_transform,
                           **vectors, **selection_options(args))
    output_path(args)  # refuse a bad -o/--in-place before any work
    doc = load_document(args, ui)
    report = step.apply(doc, options)
    proxy = report["proxy"]
    if proxy.get("fitted"):
        shown = {k: v for k, v in proxy.items() if k not in ("type", "fitted", "rotation")}
        ui.info(f"fitted {proxy['type']}: " + ", ".join(f"{k} {_numbers(v)}" for k, v in shown.items()))
    report_rows(report, ui, "transfer-normals")
    report["output"] = str(save_document(doc, args, ui))
    return report


def _numbers(value: Any) -> str:
    return ",".join(f"{v:.6g}" for v in value) if isinstance(value, list) else f"{value:.6g}"
