"""Shared pieces of every command: messages, progress, input/output conventions, safe writes.

Output convention: without ``-o`` a command writes ``<stem>.toon.glb`` beside the input and prints the path;
``--in-place`` overwrites the input (atomically); the input is otherwise never modified.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from toonprep.errors import ToonprepError

if TYPE_CHECKING:
    from toonprep.gltf import Document

T = TypeVar("T")


class UI:
    """Messages for people: info on stdout (stderr under ``--json``), warnings on stderr, optional progress.

    Between :meth:`hold` and :meth:`release` info messages are kept back: a command's results are told only once
    its output is in place, and not at all when writing it fails (the error line is then all the user sees).
    """

    def __init__(self, quiet: bool = False, verbose: bool = False, json_mode: bool = False):
        self.quiet, self.verbose, self.json_mode = quiet, verbose, json_mode
        self._held: list[str] | None = None

    def info(self, message: str) -> None:
        if self.quiet:
            return
        if self._held is not None:
            self._held.append(message)
        else:
            print(message, file=sys.stderr if self.json_mode else sys.stdout)

    def hold(self) -> None:
        """Keep info messages back until :meth:`release` (warnings still go out at once)."""
        if self._held is None:
            self._held = []

    def release(self) -> None:
        """Print the messages kept back since :meth:`hold` and print the next ones at once."""
        held, self._held = self._held or [], None
        for message in held:
            self.info(message)

    def detail(self, message: str) -> None:
        if self.verbose and not self.quiet:
            self.info(message)

    def warn(self, message: str) -> None:
        if not self.quiet:
            print(f"toonprep: warning: {message}", file=sys.stderr)

    def progress(self, items: Iterable[T], total: int | None = None, description: str = "") -> Iterator[T]:
        """Iterate ``items`` with a progress bar when stdout is a terminal (and not quiet/--json)."""
        if self.quiet or self.json_mode or not sys.stdout.isatty():
            yield from items
            return
        from rich.progress import Progress

        with Progress(transient=True) as bar:
            task = bar.add_task(description, total=total)
            for item in items:
                yield item
                bar.advance(task)


def add_document_io(parser: argparse.ArgumentParser) -> None:
    """INPUT, -o/--output, --in-place and --allow-external for commands that transform a file."""
    parser.add_argument("input", metavar="INPUT", type=Path, help="glTF (.glb/.gltf) or OBJ/PLY/STL/OFF file")
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "-o", "--output", type=Path, help="output .glb or .gltf (default: INPUT's stem + .toon.glb beside it)"
    )
    group.add_argument("--in-place", action="store_true", help="overwrite INPUT (glTF input only)")
    parser.add_argument(
        "--allow-external",
        action="store_true",
        help="allow buffer/image URIs outside the asset's folder (absolute or ../ paths; never network)",
    )
    parser.add_argument(
        "--compress",
        choices=("meshopt", "draco"),
        help="write the meshes compressed: EXT_meshopt_compression + KHR_mesh_quantization, or Draco "
        "(every toon channel kept; see docs/compression.md)",
    )
    parser.add_argument(
        "--quantize-normal",
        type=int,
        metavar="BITS",
        help="bits for unit vectors (NORMAL, TANGENT, outline normals) with --compress (default 10: within 0.35 deg)",
    )


def compression_of(args: argparse.Namespace):  # -> Compression | None
    """The :class:`~toonprep.gltf.encode_compressed.Compression` that --compress/--quantize-normal ask for."""
    method, bits = getattr(args, "compress", None), getattr(args, "quantize_normal", None)
    if method is None:
        if bits is not None:
            raise ToonprepError("--quantize-normal needs --compress meshopt or --compress draco")
        return None
    from toonprep.gltf.encode_compressed import Compression

    return Compression(method) if bits is None else Compression(method, normal_bits=bits)


def output_path(args: argparse.Namespace) -> Path:
    """Where a transforming command writes, following the output convention."""
    source: Path = args.input
    if getattr(args, "in_place", False):
        if source.suffix.lower() not in (".glb", ".gltf"):
            raise ToonprepError("--in-place needs a .glb or .gltf input; give -o for other formats")
        return source
    if getattr(args, "output", None) is not None:
        target: Path = args.output
        if target.resolve() == source.resolve():
            raise ToonprepError("the output is the input: use --in-place to overwrite it")
        return target
    return source.with_name(source.stem + ".toon.glb")


def check_output(args: argparse.Namespace) -> Path:
    """The output path (see :func:`output_path`), refused now if it cannot be written as glTF: before any work."""
    target = output_path(args)
    if target.suffix.lower() not in (".glb", ".gltf"):
        raise ToonprepError(f"output must end in .glb or .gltf, not {target.name!r}")
    if target.is_dir():
        raise ToonprepError(f"output {str(target)!r} is a folder: give a file name ending in .glb or .gltf")
    check_folder_can_be_made(target.parent, target)
    return target


def check_outputs(outputs: dict[str, Path | None], inputs: dict[str, Path | None]) -> None:
    """Refuse, before any work, outputs (``{option: path}``, ``None`` for an option not given) that cannot be written
    as asked: two that are one file, one that is an input (writing would silently lose one of them), one that is a
    folder, or one whose folder cannot be made because a file stands where a folder of its path goes."""
    import os

    seen: dict[str, str] = {os.path.realpath(p): f"the input {name}" for name, p in inputs.items() if p is not None}
    for name, path in outputs.items():
        if path is None:
            continue
        key = os.path.realpath(path)
        if key in seen:
            raise ToonprepError(f"{name} {str(path)!r} is {seen[key]}: give another path")
        seen[key] = f"the output {name}"
        if path.is_dir():
            raise ToonprepError(f"{name} {str(path)!r} is a folder: give a file name")
        check_folder_can_be_made(path.parent, path)


def check_folder_can_be_made(folder: Path, target: Path | None = None) -> None:
    """Refuse ``folder`` (where ``target`` goes) when a file stands in the way of it or of one of its parents."""
    existing = folder
    while not existing.exists() and existing.parent != existing:
        existing = existing.parent
    if not existing.is_dir():
        raise ToonprepError(f"cannot write {str(target or folder)!r}: {str(existing)!r} is a file, not a folder")


def load_document(args: argparse.Namespace, ui: UI) -> Document:
    """Load INPUT as a document, reporting what the loader noted (decoded compression, ...).

    For commands that write a file (INPUT, -o, --in-place) the output path is checked first, and from here on the
    command's messages are held back until :func:`save_document` has the output in place (see :class:`UI`).
    """
    from toonprep.gltf import load

    if hasattr(args, "in_place"):
        check_output(args)
        ui.hold()
        compression_of(args)  # a bad --compress/--quantize-normal is refused before any work
    doc = load(args.input, allow_outside=getattr(args, "allow_external", False))
    if hasattr(args, "in_place"):  # a command that changes the file: a stale toonprep record stops it before any work
        from toonprep.gltf.checks import check_records

        check_records(doc.json)
    for note in doc.notes:
        ui.warn(note)
    return doc


def save_document(
    doc: Document, args: argparse.Namespace, ui: UI, also: dict[Path, bytes] | None = None
) -> Path:
    """Save to :func:`output_path`, with the files ``also`` (e.g. sidecars), all or none; then tell the results.

    A write fault (full disk, no permission, read-only folder, a folder in the way) is a ``ToonprepError`` naming the
    path: the command stops with one line and exit status 2, nothing written, nothing told.
    """
    target = output_path(args)
    doc.save(target, compress=compression_of(args), also=also)
    ui.release()
    ui.info(str(target))
    return target


def parse_floats(text: str, count: int, what: str) -> tuple[float, ...]:
    """Parse ``"x,y,z"`` into ``count`` floats; a clear error otherwise."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ToonprepError(f"{what} must be {count} comma-separated numbers, got {text!r}") from None
    if len(values) != count:
        raise ToonprepError(f"{what} must be {count} comma-separated numbers, got {text!r}")
    return values
