"""All-or-nothing file writes: every output of toonprep goes through :func:`write_files_atomic`.

Contract: the files are either all in place with their new bytes, or none is changed and nothing is left behind.

1. Every file is first written to a temporary file beside its target (``.<name>.<random>.tmp``) and closed, so a
   full disk, a quota or a size limit shows up here (``write`` or, on network file systems, ``close``), while
   nothing visible has changed. There is no ``fsync``: a killed process never leaves half a file either way, and
   syncing made a 200 MB output 7 times slower to write here (2.1 s instead of 0.3 s); only a power cut in the
   seconds after a write is left to the file system (ext4, by default, flushes a file renamed over another first).
2. Only then are the temporary files renamed onto their targets, in the order given (give the file that references
   the others last: a reader never sees a .gltf whose .bin is not there yet). With several files, an existing target
   is first hard-linked to a backup name, so that if a later rename fails the earlier ones are undone.
3. On any failure (also Ctrl+C: ``KeyboardInterrupt``) every temporary file, backup and folder this call created is
   removed, and a fault becomes one :class:`~toonprep.errors.ToonprepError` naming the path and the reason
   (``cannot write 'out/a.glb': No space left on device``).

A command with several outputs (a glTF and its sidecars, a ramp PNG and its listing and the glTF it embeds into, a
preview PNG and GIF, paint's output and its strokes or screenshot) computes every file's bytes first and then hands
them all to one call, merged with :func:`merge_outputs`, which refuses one file named twice.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import tempfile
from collections.abc import Mapping
from pathlib import Path

from ..errors import ToonprepError


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    write_files_atomic({Path(path): data})


def merge_outputs(*groups: Mapping[Path, bytes] | None) -> dict[Path, bytes]:
    """The files of ``groups`` as one ``{path: bytes}`` for :func:`write_files_atomic`, in order (give the group
    holding the file that references the others last). Two entries for the same file (also ``a/../b`` and ``b``, or
    a link) are refused: one would silently replace the other."""
    merged: dict[Path, bytes] = {}
    seen: dict[str, Path] = {}
    for group in groups:
        for path, data in (group or {}).items():
            key = os.path.realpath(path)
            if key in seen:
                raise ToonprepError(f"{str(seen[key])!r} and {str(path)!r} are the same file: give each output its "
                                    "own path")
            seen[key] = Path(path)
            merged[Path(path)] = data
    return merged


def write_files_atomic(files: Mapping[Path, bytes]) -> None:
    """Write every ``{path: bytes}`` of ``files`` or none of them (see the module docstring); renamed in order.
    A file's bytes may also be a list of parts, written one after another (a large .glb is not joined first)."""
    targets = [Path(p) for p in merge_outputs(files)]
    for target in targets:
        if target.is_dir():
            raise ToonprepError(f"cannot write {str(target)!r}: it is a folder")
    created: list[Path] = []
    temps: dict[Path, str] = {}
    backups: dict[Path, str] = {}
    replaced: list[Path] = []
    current = targets[0] if targets else Path()
    try:
        for target, data in zip(targets, files.values(), strict=True):
            current = target
            created += _make_folder(target.parent)
            temps[target] = _write_temp(target, data)
        for target in targets:
            current = target
            backup = _backup(target) if len(targets) > 1 and target.exists() else None
            if backup is not None:
                backups[target] = backup
            os.replace(temps[target], target)
            del temps[target]
            replaced.append(target)
    except OSError as err:
        _undo(replaced, backups)
        _remove([*temps.values(), *backups.values()], created)
        reason = err.strerror or str(err)
        raise ToonprepError(f"cannot write {str(current)!r}: {reason}") from None
    except BaseException:
        _undo(replaced, backups)
        _remove([*temps.values(), *backups.values()], created)
        raise
    _remove(backups.values(), [])


def _make_folder(folder: Path) -> list[Path]:
    """Create ``folder`` and its missing parents; returns the folders created, deepest first."""
    missing = []
    while not folder.exists():
        missing.append(folder)
        if folder.parent == folder:
            break
        folder = folder.parent
    for item in reversed(missing):
        try:
            item.mkdir()
        except FileExistsError:
            pass
        except OSError:
            _remove([], [m for m in missing if m.exists()])
            raise
    return missing


def usual_mode(mode: int) -> int:
    """``mode`` less the process umask: what a plain ``open``/``mkdir`` would give (0o666 files, 0o777 folders)."""
    umask = os.umask(0)
    os.umask(umask)
    return mode & ~umask


def _write_temp(target: Path, data: bytes) -> str:
    handle, temp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            if isinstance(data, list):
                stream.writelines(data)
            else:
                stream.write(data)
        os.chmod(temp, usual_mode(0o666))  # mkstemp makes 0600 files; outputs get the usual permissions
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temp)
        raise
    return temp


def _backup(target: Path) -> str | None:
    """A hard link to the current ``target`` under a new name (its old bytes, should a later rename fail).

    ``None`` where the file system refuses hard links: that file then cannot be put back (the renames themselves
    are each atomic, so it holds its complete new bytes).
    """
    for _ in range(100):
        name = str(target.parent / f".{target.name}.{secrets.token_hex(4)}.old")
        try:
            os.link(target, name)
            return name
        except FileExistsError:
            continue
        except OSError:
            return None
    return None


def _undo(replaced: list[Path], backups: dict[Path, str]) -> None:
    """Put back what the renames so far replaced: the backed-up old file, or no file where there was none."""
    for target in reversed(replaced):
        with contextlib.suppress(OSError):
            if target in backups:
                os.replace(backups.pop(target), target)
            else:
                os.unlink(target)


def _remove(paths, folders: list[Path]) -> None:
    for path in list(paths):
        with contextlib.suppress(OSError):
            os.unlink(path)
    for folder in folders:  # deepest first
        with contextlib.suppress(OSError):
            folder.rmdir()
