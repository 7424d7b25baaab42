"""Entry point: builds the parser from the command modules and turns errors into one line and exit status 2.

Exit status: 0 success, 2 bad input or refused operation (``toonprep: error: ...``), 1 internal error.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import json
import sys
import warnings
from types import ModuleType

from toonprep import __version__
from toonprep.errors import ToonprepError

from .common import UI

#: Command modules in the order ``--help`` lists them.
COMMAND_MODULES = [
    "demo",
    "inspect",
    "check",
    "bake_outline_normals",
    "bake_masks",
    "build_adjacency",
    "extract_edges",
    "transfer_normals",
    "edit_normals",
    "bake_ramp",
    "preview",
    "paint",
    "view",
    "run",
]


def _commands() -> list[ModuleType]:
    modules = []
    for name in COMMAND_MODULES:
        qualified = f"{__package__}.commands.{name}"
        try:
            modules.append(importlib.import_module(qualified))
        except ModuleNotFoundError as err:
            if err.name != qualified:
                raise
    return modules


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as for every other bad input
        command = self.prog.removeprefix("toonprep").strip()
        self.exit(2, f"toonprep: error: {command + ': ' if command else ''}{message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="toonprep",
        description="Prepare meshes for toon (cel) shading and edit the normals that drive it.",
        epilog="Run 'toonprep COMMAND --help' for a command's options and examples.",
    )
    parser.add_argument("--version", action="version", version=f"toonprep {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--json", action="store_true", help="print a machine-readable summary on stdout")
    common.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    common.add_argument("-v", "--verbose", action="store_true", help="print more detail")
    common.add_argument("--debug", action="store_true", help="show the Python traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for module in _commands():
        command = sub.add_parser(
            module.NAME,
            parents=[common],
            help=module.SUMMARY,
            description=module.SUMMARY,
            epilog="examples:\n" + "\n".join("  " + line for line in module.EXAMPLES.strip().splitlines()),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(command)
        command.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    ui = UI(quiet=args.quiet, verbose=args.verbose, json_mode=args.json)
    _say_when_compiling(ui)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            summary = args._module.run(args, ui)
        for warning in caught:
            if issubclass(warning.category, UserWarning) and warning.filename.find("toonprep") >= 0:
                ui.warn(str(warning.message))
    except ToonprepError as err:
        if args.debug:
            raise
        print(f"toonprep: error: {err}", file=sys.stderr)
        if args.json and getattr(err, "summary", None) is not None:
            print(json.dumps(err.summary, indent=2, default=_jsonable))
        return 2
    except KeyboardInterrupt:
        print("toonprep: interrupted", file=sys.stderr)
        return 130
    except OSError as err:  # a file the system refused (writes go through toonprep.gltf.atomic, which says so itself)
        if args.debug:
            raise
        if err.errno not in _REFUSED_BY_SYSTEM:
            return _internal_error(err)
        where = f"{str(err.filename)!r}: " if err.filename else ""
        print(f"toonprep: error: {where}{err.strerror}", file=sys.stderr)
        return 2
    except Exception as err:  # a bug: still one line unless --debug
        if args.debug:
            raise
        return _internal_error(err)
    ui.release()
    if args.json:
        print(json.dumps(summary, indent=2, default=_jsonable))
    return int(summary.get("exit_status", 0)) if isinstance(summary, dict) else 0  # check: 1 when something was lost


#: OSError numbers that describe the machine, not a bug: full disk or quota, no permission, read-only file system,
#: a folder or a file where the other is needed, a file too large for the limits.
_REFUSED_BY_SYSTEM = {
    errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EROFS, errno.EISDIR, errno.ENOTDIR, errno.EFBIG,
}  # fmt: skip


def _internal_error(err: BaseException) -> int:
    print(
        f"toonprep: internal error: {type(err).__name__}: {err} (rerun with --debug for the traceback)",
        file=sys.stderr,
    )
    return 1


def _say_when_compiling(ui: UI) -> None:
    """One line on stderr when numba compiles kernels (the first run after installing: seconds), unless quiet."""
    from toonprep.geometry.lazy_jit import on_compile

    message = "toonprep: compiling numeric kernels for first use (once: later runs load them from the cache)"
    on_compile(None if ui.quiet else lambda: print(message, file=sys.stderr, flush=True))


def _jsonable(value: object) -> object:
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


if __name__ == "__main__":
    raise SystemExit(main())
