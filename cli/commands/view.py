"""toonprep view: look at a model interactively; --web serves the three.js viewer page on 127.0.0.1."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from toonprep.errors import ToonprepError, require

NAME = "view"
SUMMARY = "interactive viewer: --web serves a three.js page (sliders, baked vs lighting-normal outlines, compare)"
EXAMPLES = """
toonprep view --web hero.toon.glb                       # prints http://127.0.0.1:PORT/ and opens it
toonprep view --web hero.toon.glb --no-open --port 8123
toonprep view --web hero.toon.glb --export review/      # the same page as static files
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT", type=Path, help="glTF file (.glb or .gltf)")
    parser.add_argument("--web", action="store_true", help="the browser viewer (the only viewer for now)")
    parser.add_argument("--no-open", action="store_true", help="print the address, do not launch a browser")
    parser.add_argument("--port", type=int, default=0, metavar="N", help="port on 127.0.0.1 (default: a free one)")
    parser.add_argument("--export", type=Path, metavar="DIR",
                        help="write the page and the model as static files into DIR (new or empty) and exit")
    parser.add_argument("--three", type=Path, metavar="DIR",
                        help="three.js package folder (default: $TOONPREP_THREE, ./node_modules/three, or the "
                             "repository's test copy)")
    parser.add_argument("--allow-external", action="store_true", help="allow URIs outside the asset's folder")


def run(args: argparse.Namespace, ui) -> dict[str, Any]:
    if not args.web:
        raise ToonprepError("view: the desktop viewer window is not available yet; use 'toonprep view --web INPUT'")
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
