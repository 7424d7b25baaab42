"""toonprep view: look at a model interactively: a desktop window (the preview's GLSL, live), or --web, the three.js
viewer page served on 127.0.0.1."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from toonprep.errors import ToonprepError, require

NAME = "view"
SUMMARY = ("interactive viewer: a desktop window drawing the preview's shaders live (keys for every setting, two "
           "models side by side, --watch), or --web, a three.js page")
EXAMPLES = """
toonprep view hero.toon.glb                             # the desktop window; h: HUD, F12: screenshot, q: close
toonprep view hero.glb hero.toon.glb                    # before/after side by side, one camera
toonprep view hero.toon.glb --watch --outline hull,geometry --bands 4   # reloads when the file changes
toonprep view --web hero.toon.glb                       # prints http://127.0.0.1:PORT/ and opens it
toonprep view --web hero.toon.glb --no-open --port 8123
toonprep view --web hero.toon.glb --export review/      # the same page as static files
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT", type=Path, help="glTF file (.glb or .gltf)")
    parser.add_argument("other", metavar="INPUT2", type=Path, nargs="?",
                        help="desktop window: a second model beside the first, with the same camera")
    parser.add_argument("--web", action="store_true", help="the browser viewer instead of the desktop window")
    parser.add_argument("--no-open", action="store_true", help="print the address, do not launch a browser")
    parser.add_argument("--port", type=int, default=0, metavar="N", help="port on 127.0.0.1 (default: a free one)")
    parser.add_argument("--export", type=Path, metavar="DIR",
                        help="write the page and the model as static files into DIR (new or empty) and exit")
    parser.add_argument("--three", type=Path, metavar="DIR",
                        help="three.js package folder (default: $TOONPREP_THREE, ./node_modules/three, or the "
                             "repository's test copy)")
    parser.add_argument("--allow-external", action="store_true", help="allow URIs outside the asset's folder")
    add_desktop_arguments(parser)


# ---------------------------------------------------------------------------------------------- the desktop window
#: Options of the desktop window; each means what the same option of `toonprep preview` means.
_DESKTOP = ("size", "camera", "fov", "light", "bands", "ambient", "spec", "rim", "outline", "outline_width",
            "outline_source", "pose", "background", "ramp", "samples", "style", "dither", "tam", "hatch_scale",
            "hatch_uv", "ink_color", "paper_color")
_WEB_ONLY = ("no_open", "port", "export", "three")


def add_desktop_arguments(parser: argparse.ArgumentParser) -> None:
    """The desktop window's starting settings (preview's option names and defaults) and --watch."""
    from .preview import add_style_arguments

    window = parser.add_argument_group("desktop window (without --web): starting settings, as toonprep preview's")
    window.add_argument("--size", default="1024x768", metavar="WxH", help="window size (default 1024x768)")
    window.add_argument("--camera", default="30,20", metavar="AZ,EL[,DIST]", help="start view (default 30,20)")
    window.add_argument("--fov", type=float, default=35.0, metavar="DEG", help="vertical field of view (default 35)")
    window.add_argument("--light", default="0.4,0.75,0.55", metavar="X,Y,Z", help="direction toward the light")
    window.add_argument("--bands", type=int, default=3, metavar="N", help="diffuse bands; 0 = smooth (default 3)")
    window.add_argument("--ambient", type=float, default=0.12, metavar="A", help="ambient floor (default 0.12)")
    window.add_argument("--spec", action="store_true", help="hard specular")
    window.add_argument("--rim", action="store_true", help="Fresnel rim")
    window.add_argument("--outline", default="hull", metavar="MODES", help="hull, geometry, screen (commas) or none")
    window.add_argument("--outline-width", type=float, default=2.0, metavar="W", help="outline width, pixels (2)")
    window.add_argument("--outline-source", default="auto", metavar="SOURCE",
                        help="auto (baked, as recorded), normal (the lighting normals) or a channel (default auto)")
    window.add_argument("--pose", metavar="ANIM:T", help="start at animation ANIM (index) at T seconds")
    window.add_argument("--background", default="#ffffff", metavar="COLOUR", help="background (default #ffffff)")
    window.add_argument("--ramp", metavar="FILE|embedded", help="ramp PNG for every material, or 'embedded'")
    window.add_argument("--samples", default="auto", metavar="N|auto", help="MSAA samples of a still frame (auto)")
    add_style_arguments(window, cycle_key="f")
    window.add_argument("--watch", action="store_true",
                        help="reload a model when its file changes on disk (the camera stays)")
    window.add_argument("--screenshot-dir", type=Path, metavar="DIR",
                        help="where F12 writes NAME.view-N.png (default: beside the first model)")


def preview_namespace(args: argparse.Namespace) -> argparse.Namespace:
    """``args`` completed with `toonprep preview`'s defaults for what the window does not set, so that preview's
    own :func:`render_options` builds (and checks) the render options."""
    from .preview import add_arguments as preview_arguments

    parser = argparse.ArgumentParser(add_help=False)
    preview_arguments(parser)
    values = vars(parser.parse_args([str(args.input)]))
    values.update({name: getattr(args, name) for name in _DESKTOP})
    return argparse.Namespace(**values)


def _desktop(args: argparse.Namespace, ui) -> dict[str, Any]:
    from toonprep.gltf import load
    from toonprep.preview.scene import parse_pose
    from toonprep.window import Panel, ToonWindow, ViewState, display_problem

    from ..common import parse_floats
    from .preview import render_options

    used = [f"--{name.replace('_', '-')}" for name in _WEB_ONLY if getattr(args, name) not in (None, False, 0)]
    require(not used, f"{', '.join(used)} go(es) with --web")
    options = render_options(preview_namespace(args))
    camera = parse_floats(args.camera, 3 if args.camera.count(",") == 2 else 2, "--camera AZ,EL[,DIST]")
    require(0.0 < args.fov < 180.0, f"--fov must be between 0 and 180 degrees, got {args.fov}")
    pose = parse_pose(args.pose) if args.pose else None
    require(pose is None or isinstance(pose.animation, int), "--pose in the window takes an animation index")
    problem = display_problem()
    if problem is not None:
        raise ToonprepError(f"view opens a window and {problem}; render offscreen instead: toonprep preview INPUT")
    panels = []
    for path in (args.input, args.other):
        if path is not None:
            panels.append(Panel(path.name, load(path, allow_outside=args.allow_external), path,
                                path.stat().st_mtime))
    state = ViewState(camera[0], camera[1], camera[2] if len(camera) == 3 else None, args.fov,
                      outline_source=args.outline_source, embedded_ramps=args.ramp == "embedded",
                      animation=None if pose is None else pose.animation, time=0.0 if pose is None else pose.time)
    window = ToonWindow(panels, options, state, ramp_file=args.ramp if args.ramp != "embedded" else None,
                        tam_file=None if args.tam is None else str(args.tam), watch=args.watch,
                        screenshot_dir=args.screenshot_dir, echo=ui.info)
    for panel in panels:
        for note in panel.notes:
            ui.warn(note)
    window.run()
    return {"input": str(args.input), "other": None if args.other is None else str(args.other),
            "frames": window.frames, "direct_frames": window.direct_frames, "screenshots": window.screenshots}


def run(args: argparse.Namespace, ui) -> dict[str, Any]:
    if not args.web:
        return _desktop(args, ui)
    require(args.other is None, "--web shows one model (drop a second file on the page to compare)")
    require(0 <= args.port <= 65535, f"--port must be 0..65535, got {args.port}")
    from toonprep.web import server

    glb = server.model_glb(args.input, args.allow_external)
    files = server.site_files(glb, args.input.name, server.find_three(args.three))
    if args.export is not None:
        written = server.export(files, args.export)
        ui.info(f"wrote the viewer for {args.input.name} to {args.export}/ ({len(written)} files); serve that folder "
                f"over HTTP to open it (ES modules do not load from file://)")
        return {"input": str(args.input), "export": str(args.export), "files": len(written)}
    import sys
    import threading

    site = server.ViewerServer(files, args.port)
    # Always printed (also under -q): the address is what the command is for; on stderr under --json.
    print(f"toonprep view: {args.input.name} at {site.url} (Ctrl+C stops)", flush=True,
          file=sys.stderr if args.json else sys.stdout)
    if not args.no_open:
        import webbrowser

        webbrowser.open(site.url)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        site.stop()
    return {"input": str(args.input), "url": site.url}
