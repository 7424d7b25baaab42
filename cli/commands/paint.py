"""toonprep paint: paint normals and vertex masks by hand in the toon window (view's, plus a brush), or replay strokes
without one."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

NAME = "paint"
SUMMARY = "paint lighting normals and vertex-colour masks in a window, or replay a strokes file without one"
EXAMPLES = """
toonprep paint hero.glb                                  # window; s saves hero.toon.glb, q (closing) saves too
toonprep paint hero.glb --recover                        # first replay the strokes an unsaved session autosaved
toonprep paint hero.glb --record face.strokes.json       # ... and writes the strokes for replay
toonprep paint hero.glb -o hero.paint.glb --strokes face.strokes.json     # headless replay (pipelines, CI)
toonprep paint hero.glb --brush mask --mask-channel color.a --value 0.3   # outline width 0.3 into COLOR_0.a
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
    files.add_argument("--recover", action="store_true",
                       help="window: start by replaying the autosaved strokes of a session that ended unsaved "
                            "(OUTPUT.paint-recovery.json, written after every stroke)")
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
    brush.add_argument("--value", type=float, default=0.0, metavar="V",
                       help="mask: the value painted, 0..1 (default 0; a new mask starts at the neutral 1)")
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


def recovery_path(output: Path) -> Path:
    """Where the window autosaves the session's strokes after every stroke: beside the output."""
    return output.with_name(output.name + ".paint-recovery.json")


def run(args: argparse.Namespace, ui: Any) -> dict[str, Any]:
    import signal

    from toonprep import paint
    from toonprep.errors import ToonprepError, require
    from toonprep.preview.renderer import RenderOptions
    from toonprep.window import ViewState, display_problem

    from ..common import check_outputs, load_document, output_path, parse_floats, save_document

    headless = args.strokes is not None or args.screenshot is not None
    require(args.record is None or not headless,
            "--record records a session in the window: it does not go with --strokes or --screenshot")
    require(not (args.recover and headless), "--recover replays an autosaved window session: not with --strokes "
                                             "or --screenshot")
    require(args.screenshot is None or args.screenshot.suffix.lower() == ".png",
            f"--screenshot must be a .png file, not {str(args.screenshot)!r}")
    size = _size(args.size)
    light = parse_floats(args.light, 3, "--light") if args.light is not None else None
    direction_mode, direction = _direction(args.direction, light)
    camera = None if args.camera is None else parse_floats(
        args.camera, 3 if args.camera.count(",") == 2 else 2, "--camera AZ,EL[,DIST]"
    )
    focus = parse_floats(args.focus, 3, "--focus") if args.focus is not None else None
    require(args.bands is None or args.bands >= 1, f"--bands must be a whole number >= 1, got {args.bands}")
    if not headless:
        problem = display_problem()
        if problem is not None:
            raise ToonprepError(f"paint opens a window and {problem}; replay a strokes file without one: "
                                "--strokes FILE")
    output = output_path(args) if args.strokes is not None or not headless else None  # a bad -o: before any work
    check_outputs({"output": output, "--record": args.record, "--screenshot": args.screenshot},
                   {"INPUT": args.input, "--strokes": args.strokes})
    recovery = recovery_path(output) if output is not None and not headless else None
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
    defaults = RenderOptions()
    options = RenderOptions(size=size, light_direction=light or defaults.light_direction,
                            bands=args.bands or defaults.bands, background=(0.18, 0.19, 0.22, 1.0))
    state = ViewState(*(camera or (30.0, 20.0))[:2], camera[2] if camera is not None and len(camera) == 3 else None)
    if focus is not None:
        state.pan = tuple(float(f - c) for f, c in zip(focus, _scene_centre(session), strict=True))

    def screenshot() -> bytes:
        from toonprep.paint.window import paint_picture
        from toonprep.preview.images import encode_png

        return encode_png(paint_picture(session, options, state))

    unsaved: list[bool] = []  # a save failed: the document holds the paint (session.dirty is False), the file not

    def save(with_screenshot: bool = False) -> str:
        """Write the output, with --record's strokes and (headless) the screenshot: all of them or none."""
        from toonprep.gltf.atomic import Outputs

        report = session.write()
        extra = Outputs(others="the glTF output")
        if with_screenshot:  # rendered after the write (the picture shows the written channels), before any file
            extra.add(args.screenshot, screenshot(), "--screenshot")
            summary["screenshot"] = str(args.screenshot)
        if args.record is not None:
            extra.add(args.record, paint.encode_strokes(session.strokes), "--record")
            summary["record"] = str(args.record)
        try:
            target = save_document(doc, args, ui, also=extra)
        except BaseException:
            unsaved[:] = [True]
            raise
        unsaved.clear()
        summary.update(output=str(target), **report)
        for path in extra:
            ui.info(str(path))
        if recovery is not None:
            recovery.unlink(missing_ok=True)
        _tell(ui, report)
        return f"saved {target.name}"

    if headless:
        if args.strokes is not None:
            for stroke in paint.load_strokes(args.strokes, brush):
                session.apply(stroke)
            save(with_screenshot=args.screenshot is not None)
        else:  # --screenshot alone: the picture of the input
            from toonprep.gltf.atomic import write_files_atomic

            write_files_atomic({args.screenshot: screenshot()})
            summary["screenshot"] = str(args.screenshot)
            ui.release()
            ui.info(str(args.screenshot))
        return summary

    assert recovery is not None
    if recovery.exists():
        if args.recover:
            strokes = paint.load_strokes(recovery, brush)
            for stroke in strokes:
                session.apply(stroke)
            ui.info(f"recovered {len(strokes)} stroke(s) from {recovery}")
        else:
            ui.warn(f"{recovery} holds the strokes of a session that ended unsaved: --recover replays them "
                    "(painting without it replaces the file)")
    interrupted: list[bool] = []

    def autosave() -> None:
        paint.save_strokes(recovery, session.strokes)

    close_error: list[ToonprepError] = []

    def closed() -> None:  # runs in a window callback, where an exception would be lost: kept for after the window
        if (session.dirty or unsaved) and not interrupted:
            try:
                save()
            except ToonprepError as err:
                close_error.append(err)

    def display_lost() -> str:  # the note of the error line when the display goes away (the window ends unsaved)
        if recovery.exists():
            return f"not saved; {recovery} holds the finished strokes: --recover"
        return "not saved" if session.dirty else "nothing painted: no file written"

    from toonprep.paint.window import PaintWindow

    window = PaintWindow(session, brush, options, state, direction_mode=direction_mode,
                         label=args.input.name, path=args.input, on_save=save, on_stroke=autosave,
                         on_close=closed, echo=ui.info, on_display_lost=display_lost)

    def stop(*_: Any) -> None:  # Ctrl+C: close without saving; the autosave keeps every finished stroke
        interrupted.append(True)
        window.close()

    previous = signal.signal(signal.SIGINT, stop)
    try:
        window.run()
    finally:
        signal.signal(signal.SIGINT, previous)
    summary["dab_ms_median"] = round(1000 * float(_median(window.dab_times)), 2) if window.dab_times else None
    if close_error:
        raise ToonprepError(f"{close_error[0]} (not saved; {recovery} holds the finished strokes: --recover)")
    if interrupted:
        ui.warn(f"interrupted: nothing saved; {recovery} holds the finished strokes (--recover)")
    elif summary["output"] is None:
        ui.info("nothing painted: no file written")
    return summary


def _median(values: list[float]) -> float:
    import statistics

    return statistics.median(values)


def _scene_centre(session: Any) -> tuple[float, float, float]:
    """Where the window's camera looks by default (the scene's bounding-sphere centre, as the renderer frames it)."""
    from toonprep.preview.camera import bounding_sphere

    return tuple(float(v) for v in bounding_sphere(session.positions)[0])  # type: ignore[return-value]


def _tell(ui: Any, report: dict[str, Any]) -> None:
    prims = report["primitives"]
    normals = [p for p in prims if p["normals"]]
    parts = [f"normals of {sum(p['normals'] for p in normals)} vertices in {len(normals)} primitive(s)"]
    for name in sorted({name for p in prims for name in p["channels"]}):
        holding = [p for p in prims if name in p["channels"]]
        parts.append(f"{name} of {sum(p['channels'][name] for p in holding)} vertices in {len(holding)} primitive(s)")
    ui.info(f"{report['strokes']} stroke(s), {report['dabs']} dab(s): " + "; ".join(parts))
    for p in prims:
        ui.detail(f"{p['label']}: {p['normals']} normals, channels {p['channels'] or 'none'}")
