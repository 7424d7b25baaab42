"""All-or-nothing file writes: every output of toonprep goes through :func:`write_files_atomic`.

Contract: the files are either all in place with their new bytes, or none is changed and nothing is left behind.

1. Every file is first written to a temporary file beside its target (``.<name>.<random>.tmp``) and closed, so a
   full disk, a quota or a size limit shows up here (``write`` or, on network file systems, ``close``), while
   nothing visible has changed. There is no ``fsync``: a killed process never leaves half a file either way, and
   syncing made a 200 MB output 7 times slower to write here (2.1 s instead of 0.3 s); only a power cut in the
   seconds after a write is left to the file system (ext4, by default, flushes a file renamed over another first).
2. Only then are the temporary files renamed onto their targets, in the order given (give the file that references
   the others last: a reader never sees a .gltf whose .bin is not there yet). With several files, an existing target
   is first kept under a backup name (``.<name>.<random>.old``), so that if a later rename fails the earlier ones
   are undone: a hard link, or where the file system has none (exFAT/FAT, some SMB mounts) a copy of its bytes. A
   backup that cannot be made (no space for the copy) is a fault like any other, found before that target changes.
   A target that existed before the call is never deleted: undo puts its backup back; only files this call created
   are removed.
3. On any failure (also Ctrl+C: ``KeyboardInterrupt``) every temporary file, backup and folder this call created is
   removed, and a fault becomes one :class:`~toonprep.errors.ToonprepError` naming the path and the reason
   (``cannot write 'out/a.glb': No space left on device``).

A command with several outputs (a glTF and its sidecars, a ramp PNG and its listing and the glTF it embeds into, a
preview PNG and GIF, paint's output and its strokes or screenshot) computes every file's bytes first and then hands
them all to one call, merged with :func:`merge_outputs`, which refuses one file named twice, naming both outputs
(the callers label their files with :class:`Outputs`).
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path

from ..errors import ToonprepError


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    write_files_atomic({Path(path): data})


class Outputs(dict):
    """``{path: bytes}`` that also says which output each file is, for the one line :func:`merge_outputs` refuses
    a clash with: ``roles[path]`` names it as the user did (``-o``, ``--record``, ``--listing``), and ``others``
    names the files of the groups it is merged with that carry no role (the files a glTF save adds, e.g.
    ``the glTF output``). ``typed`` holds the paths the user typed (``--save-proxy a.gltf``: a.gltf, not the
    a.bin saved beside it): a clash on one of them is the one named. Build it with :meth:`add`."""

    def __init__(self, others: str | None = None) -> None:
        super().__init__()
        self.roles: dict[Path, str] = {}
        self.typed: set[Path] = set()
        self.others = others

    def add(self, path: Path, data: bytes, role: str, typed: bool = True) -> None:
        """The file ``path`` with ``data``, the output the user named ``role``; ``typed``: ``path`` is the one the
        user typed, not a file saved beside it (a path already added is refused: one would replace the other)."""
        if Path(path) in self:
            raise _clash(self.roles.get(Path(path)), Path(path), role, Path(path))
        self[Path(path)] = data
        self.roles[Path(path)] = role
        if typed:
            self.typed.add(Path(path))


def merge_outputs(*groups: Mapping[Path, bytes] | None) -> dict[Path, bytes]:
    """The files of ``groups`` as one ``{path: bytes}`` for :func:`write_files_atomic`, in order (give the group
    holding the file that references the others last). Two entries for the same file (also ``a/../b`` and ``b``, or
    a link) are refused: one would silently replace the other. The error names both outputs where the groups are
    :class:`Outputs` (``--record and the glTF output name the same file 'out/a.bin'``), else both paths, and the
    file: of several clashes, the first on a path the user typed (:attr:`Outputs.typed`), else the first."""
    merged: dict[Path, bytes] = {}
    seen: dict[str, tuple[Path, str | None, bool]] = {}
    clashes: list[tuple[bool, ToonprepError]] = []
    others = next((g.others for g in groups if isinstance(g, Outputs) and g.others), None)
    for group in groups:
        roles = group.roles if isinstance(group, Outputs) else {}
        typed = group.typed if isinstance(group, Outputs) else set()
        for path, data in (group or {}).items():
            key, role, is_typed = os.path.realpath(path), roles.get(Path(path), others), Path(path) in typed
            if key in seen:
                first, first_role, first_typed = seen[key]
                shown = first if first_typed and not is_typed else Path(path)
                clashes.append((first_typed or is_typed, _clash(first_role, first, role, Path(path), shown)))
                continue
            seen[key] = (Path(path), role, is_typed)
            merged[Path(path)] = data
    if clashes:
        raise next((err for typed_path, err in clashes if typed_path), clashes[0][1])
    return merged


def _clash(first_role: str | None, first: Path, role: str | None, path: Path,
           shown: Path | None = None) -> ToonprepError:
    """The one error line for two outputs that are one file: by their roles where known, else by their paths;
    the file named is ``shown`` (default ``path``)."""
    if first_role is None and role is None:
        return ToonprepError(f"{str(first)!r} and {str(path)!r} are the same file: give each output its own path")
    return ToonprepError(f"{first_role or repr(str(first))} and {role or repr(str(path))} name the same file "
                         f"{str(shown or path)!r}: give each output its own path")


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
    fresh: set[Path] = set()  # targets that did not exist before this call: the only ones undo may delete
    current = targets[0] if targets else Path()
    try:
        for target, data in zip(targets, files.values(), strict=True):
            current = target
            created += _make_folder(target.parent)
            temps[target] = _write_temp(target, data)
        for target in targets:
            current = target
            if not target.exists():
                fresh.add(target)
            elif len(targets) > 1:
                backups[target] = _backup(target)
            os.replace(temps[target], target)
            del temps[target]
            replaced.append(target)
    except OSError as err:
        _undo(replaced, backups, fresh)
        _remove([*temps.values(), *backups.values()], created)
        reason = err.strerror or str(err)
        raise ToonprepError(f"cannot write {str(current)!r}: {reason}") from None
    except BaseException:
        _undo(replaced, backups, fresh)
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


def _backup(target: Path) -> str:
    """The current ``target`` under a new name beside it (its old bytes, should a later rename fail): a hard link,
    or a copy where the file system refuses hard links. Raises ``OSError`` where neither can be made."""
    for _ in range(100):
        name = str(target.parent / f".{target.name}.{secrets.token_hex(4)}.old")
        try:
            os.link(target, name)
            return name
        except FileExistsError:
            continue
        except OSError:
            return _copy_backup(target)
    raise FileExistsError(errno.EEXIST, f"no free backup name for {target.name}")


def _copy_backup(target: Path) -> str:
    """A copy of ``target``'s bytes (and mode) in a new file beside it; nothing is left where the copy fails."""
    handle, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent)
    try:
        with os.fdopen(handle, "wb") as stream, open(target, "rb") as source:
            shutil.copyfileobj(source, stream, 1 << 20)
        shutil.copymode(target, name)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(name)
        raise
    return name


def _undo(replaced: list[Path], backups: dict[Path, str], fresh: set[Path]) -> None:
    """Put back what the renames so far replaced: the backed-up old file, or no file where there was none. A target
    that existed before is never deleted (every such target of a set has a backup; a lone file has no undo)."""
    for target in reversed(replaced):
        with contextlib.suppress(OSError):
            if target in backups:
                os.replace(backups.pop(target), target)
            elif target in fresh:
                os.unlink(target)


def _remove(paths, folders: list[Path]) -> None:
    for path in list(paths):
        with contextlib.suppress(OSError):
            os.unlink(path)
    for folder in folders:  # deepest first
        with contextlib.suppress(OSError):
            folder.rmdir()
