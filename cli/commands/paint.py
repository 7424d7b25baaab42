"""toonprep paint: paint normals and vertex masks by hand in a pyvista window, or replay strokes without one."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

NAME = "paint"
SUMMARY = "paint lighting normals and vertex-colour masks in a window, or replay a strokes file without one"
EXAMPLES = """
toonprep paint hero.glb                                  # window; s saves hero.toon.glb, closing saves too
toonprep paint hero.glb --record face.strokes.json       # ... and writes the strokes for replay
toonprep paint hero.glb -o hero.paint.glb --strokes face.strokes.json     # headless replay (pipelines, CI)
toonprep paint hero.glb --brush mask --mask-channel color.a --value 0.3   # paint outline width into COLOR_0.a
toonprep paint hero.glb --brush toward --direction 0,1,0 --keep-sharp --radius 0.03 --strength 0.4
toonprep paint hero.glb --strokes face.strokes.json --screenshot check.png --size 800x600
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..common import add_document_io

    add_document_io(parser)
    files = parser.add_argument_group("strokes and pictures")
    files.add_argument("--strokes", type=Path, metavar="FILE",
                       help="apply the strokes in this JSON file with no window, then write the output")
    files.add_argument("--record", type=Path, metavar="FILE",
                       help="window: write the session's strokes to this JSON file whenever the output is saved")
    files.add_argument("--screenshot", type=Path, metavar="PNG",
                       help="no window: render the view (after --strokes, if given) offscreen to this PNG")
    brush = parser.add_argument_group("brush (the window's starting settings; defaults for strokes that omit them)")
    brush.add_argument("--brush", choices=("toward", "smooth", "flatten", "reset", "mask"), default="toward",
                       help="toward a direction, smooth, flatten, reset to the original normals, or paint a mask")
    brush.add_argument("--radius", type=float, metavar="R",
                       help="brush radius in world units (default 6%% of the scene's bounding radius)")
    brush.add_argument("--strength", type=float, default=0.5, metavar="S",
                       help="0..1, the weight at the brush centre (default 0.5)")
    brush.add_argument("--direction", default="view", metavar="view|light|X,Y,Z",
                       help="toward: the viewer (window only), the light, or a world direction (default view)")
    brush.add_argument("--mask-channel", default="color.a", metavar="CHANNEL",
                       help="mask: color.r|g|b|a, color_N.r|g|b|a or a custom SCALAR _NAME (default color.a)")
    brush.add_argument("--value", type=float, default=1.0, metavar="V",
                       help="mask: the value painted, 0..1 (default 1)")
    brush.add_argument("--keep-sharp", action="store_true",
                       help="hard edges keep their crease (split normals turn together; smooth stays in smooth groups)")
    view = parser.add_argument_group("view")
    view.add_argument("--light", metavar="X,Y,Z", help="world direction toward the light (default as preview)")
    view.add_argument("--bands", type=int, metavar="N", help="lit bands of the toon shading (default 3, as preview)")
    view.add_argument("--camera", metavar="AZ,EL[,DIST]",
                      help="start view: azimuth and elevation in degrees, distance in world units (as preview)")
    view.add_argument("--focus", metavar="X,Y,Z", help="the point the camera looks at (default the scene's centre)")
    view.add_argument("--size", default="1024x768", metavar="WxH", help="window or screenshot size (default 1024x768)")


def _size(text: str) -> tuple[int, int]:
    from toonprep.errors import ToonprepError

    width, _, height = text.lower().partition("x")
    if not (width.isdigit() and height.isdigit() and 16 <= int(width) <= 8192 and 16 <= int(height) <= 8192):
        raise ToonprepError(f"--size must be WxH with 16..8192 pixels each, got {text!r}")
    return int(width), int(height)


def _direction(text: str, light: tuple[float, ...] | None) -> tuple[str, tuple[float, ...] | None]:
    """(direction mode of the window, direction for strokes that omit one) from --direction."""
    from toonprep.preview.renderer import RenderOptions

    from ..common import parse_floats

    if text == "view":
        return "view", None
    if text == "light":
        return "light", light if light is not None else RenderOptions.light_direction
    return "axis", parse_floats(text, 3, "--direction")


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    from toonprep.errors import ToonprepError, require
    from toonprep import paint

    from ..common import load_document, output_path, parse_floats, save_document

    headless = args.strokes is not None or args.screenshot is not None
    require(args.record is None or not headless,
            "--record records a session in the window: it does not go with --strokes or --screenshot")
    require(args.screenshot is None or args.screenshot.suffix.lower() == ".png",
            f"--screenshot must be a .png file, not {str(args.screenshot)!r}")
    size = _size(args.size)
    light = parse_floats(args.light, 3, "--light") if args.light is not None else None
    direction_mode, direction = _direction(args.direction, light)
    camera = None if args.camera is None else parse_floats(
        args.camera, 3 if args.camera.count(",") == 2 else 2, "--camera AZ,EL[,DIST]"
    )
    focus = parse_floats(args.focus, 3, "--focus") if args.focus is not None else None
    if not headless and not paint.has_display():
        raise ToonprepError("paint opens a window and there is no display (DISPLAY is not set); "
                            "replay a strokes file without one: --strokes FILE")
    if args.strokes is not None or not headless:
        output_path(args)  # refuse a bad -o/--in-place before any work
    doc = load_document(args, ui)
    session = paint.PaintSession(doc)
    for note in session.notes:
        ui.warn(note)
    brush = paint.Brush(
        kind=args.brush,
        radius=args.radius if args.radius is not None else session.default_radius,
        strength=args.strength,
        direction=direction,
        channel=args.mask_channel,
        value=args.value,
        keep_sharp=args.keep_sharp,
    )
    summary: dict[str, Any] = {"input": str(args.input), "output": None, "strokes": 0, "dabs": 0, "primitives": []}

    def save() -> str:
        report = session.write()
        target = save_document(doc, args, ui)
        summary.update(output=str(target), **report)
        if args.record is not None:
            paint.save_strokes(args.record, session.strokes)
            summary["record"] = str(args.record)
            ui.info(str(args.record))
        _tell(ui, report)
        return f"saved {target.name}"

    def viewer(off_screen: bool) -> paint.PaintViewer:
        return paint.PaintViewer(session, brush, light=light, bands=args.bands, direction_mode=direction_mode,
                                 camera=camera, focus=focus, size=size, show_help=not off_screen,
                                 off_screen=off_screen, on_save=save)

    if not headless:
        window = viewer(off_screen=False)
        window.show()
        if session.dirty:
            save()
        elif summary["output"] is None:
            ui.info("nothing painted: no file written")
        return summary
    if args.strokes is not None:
        for stroke in paint.load_strokes(args.strokes, brush):
            session.apply(stroke)
        save()
    if args.screenshot is not None:
        from toonprep.gltf import write_atomic
        from toonprep.preview.images import encode_png

        picture = viewer(off_screen=True)
        image = picture.screenshot()
        picture.close()
        write_atomic(args.screenshot, encode_png(image))
        summary["screenshot"] = str(args.screenshot)
        ui.info(str(args.screenshot))
    return summary


def _tell(ui: Any, report: dict[str, Any]) -> None:
    normals = sum(p["normals"] for p in report["primitives"])
    channels = sorted({name for p in report["primitives"] for name in p["channels"]})
    ui.info(
        f"{report['strokes']} stroke(s), {report['dabs']} dab(s): normals of {normals} vertices"
        + (f", {', '.join(channels)}" if channels else "")
        + f" in {len(report['primitives'])} primitive(s)"
    )
    for p in report["primitives"]:
        ui.detail(f"{p['label']}: {p['normals']} normals, channels {p['channels'] or 'none'}")
