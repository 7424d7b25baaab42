"""toonprep transfer-normals: Guilty-Gear-style lighting normals from a proxy shape (sphere, ellipsoid, mesh, ...)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

NAME = "transfer-normals"
SUMMARY = "give the selected vertices the normals of a proxy (analytic shape, mesh or smoothed copy) for cel shading"
EXAMPLES = """
toonprep transfer-normals face.glb --proxy ellipsoid --mask color.r            # ellipsoid fitted to the mask
toonprep transfer-normals hero.glb --proxy sphere --center 0,1.62,0.02 --radius 0.11 --mesh Head --falloff 0.03
toonprep transfer-normals hero.glb --proxy mesh:face_proxy.glb#FaceProxy --mask joint:Head --keep-sharp
toonprep transfer-normals hero.glb --proxy smoothed:80 --material Skin --mix blend --factor 0.7
toonprep transfer-normals head.glb --proxy remeshed:2000 --mask color.r --save-proxy head_proxy.glb
toonprep transfer-normals hero.glb --proxy capsule --fit --mesh Arm --mapping projected --max-distance 0.05
toonprep transfer-normals hero.glb --proxy ellipsoid --proxy-transform world --center 0,1.6,0 --radii .1,.13,.12
toonprep transfer-normals hero.glb --proxy sphere --mesh Hair --as hair       # a second, separately named transfer
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..common import add_document_io
    from ..selection import add_selection_arguments

    add_document_io(parser)
    proxy = parser.add_argument_group("proxy (vectors in the target mesh's coordinates, see --proxy-transform)")
    proxy.add_argument("--proxy", default="ellipsoid", metavar="SPEC",
                       help="sphere, ellipsoid (default), capsule, cylinder, plane, box (rounded by --radius), "
                            "mesh:PROXY.glb[#node], smoothed[:ITER] (Taubin-smoothed selection, default 50) or "
                            "remeshed[:FACES] (one per mesh: selection and falloff ring closed, decimated to FACES, "
                            "default 500, and Loop-subdivided; needs pymeshlab)")
    proxy.add_argument("--save-proxy", type=Path, metavar="FILE.glb",
                       help="also write the mesh, smoothed or remeshed proxy used (one mesh per primitive; "
                            "remeshed: per mesh)")
    proxy.add_argument("--center", metavar="X,Y,Z", help="proxy centre (a point on the plane)")
    proxy.add_argument("--radii", metavar="A,B,C", help="ellipsoid semi-axes, box half extents")
    proxy.add_argument("--radius", type=float, metavar="R", help="sphere/capsule/cylinder radius, box edge rounding")
    proxy.add_argument("--axis", metavar="X,Y,Z", help="capsule/cylinder axis, plane normal")
    proxy.add_argument("--rotation", metavar="RX,RY,RZ",
                       help="ellipsoid/box orientation, XYZ Euler angles in degrees (Blender's default order)")
    proxy.add_argument("--half-length", type=float, metavar="H", help="capsule spine / cylinder half length")
    proxy.add_argument("--fit", action="store_true",
                       help="fit the proxy to the selected vertices even when every required parameter is given, so "
                            "the orientation comes from the fit too (parameters not given are fitted anyway; given "
                            "ones override the fit)")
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
    from toonprep.errors import require
    from toonprep.gltf.atomic import Outputs
    from toonprep.steps import transfer_normals as step

    from ..common import load_document, output_path, parse_floats, save_document
    from ..selection import report_rows, selection_options

    vectors = {name: parse_floats(getattr(args, name), 3, f"--{name}") if getattr(args, name) else None
               for name in ("center", "radii", "axis", "rotation")}
    options = step.Options(proxy=args.proxy, radius=args.radius, half_length=args.half_length, fit=args.fit,
                           mapping=args.mapping, max_distance=args.max_distance, proxy_transform=args.proxy_transform,
                           **vectors, **selection_options(args))
    output_path(args)  # refuse a bad -o/--in-place before any work
    require(args.save_proxy is None or args.save_proxy.suffix.lower() in (".glb", ".gltf"),
            f"--save-proxy must end in .glb or .gltf, not {str(args.save_proxy)!r}")
    doc = load_document(args, ui)
    proxies: list | None = [] if args.save_proxy is not None else None
    report = step.apply(doc, options, proxies)  # the proxy it builds is the one saved: built once
    proxy = report["proxy"]
    if proxy.get("fitted"):  # in the options' form, ready to pin the proxy
        shown = {k: v for k, v in proxy.items() if k not in ("type", "fitted", "rotation_matrix")}
        ui.info(f"fitted {proxy['type']}: " + " ".join(f"--{k.replace('_', '-')}={_numbers(v)}"
                                                       for k, v in shown.items()))
    report_rows(report, ui, "transfer-normals")
    also = Outputs(others="the glTF output")  # the proxy and the output together: all of them or none
    if proxies is not None:
        for path, data in _proxy_document(proxies).output_files(args.save_proxy).items():
            also.add(path, data, "--save-proxy", typed=path == args.save_proxy)  # (not the .bin beside it)
    report["output"] = str(save_document(doc, args, ui, also=also))
    if proxies is not None:
        report["proxy_file"] = str(args.save_proxy)
        ui.info(f"proxy: {args.save_proxy}")
    return report


def _proxy_document(meshes: list) -> Any:
    """A glTF document of the proxy meshes (POSITION, NORMAL), one mesh and node per entry."""
    from toonprep.geometry.normals import vertex_normals
    from toonprep.gltf.build import add_mesh, new_document

    doc = new_document("toonprep transfer-normals --save-proxy")
    for label, positions, triangles in meshes:
        add_mesh(doc, f"proxy {label}", {"POSITION": positions, "NORMAL": vertex_normals(positions, triangles)},
                 triangles)
    return doc


def _numbers(value: Any) -> str:
    """Numbers as the options take them, to 9 significant digits (--json holds them exactly)."""
    return ",".join(f"{v:.9g}" for v in value) if isinstance(value, list) else f"{value:.9g}"
