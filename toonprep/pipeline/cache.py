"""Content cache for pipeline runs: an asset whose inputs, steps and toonprep version are unchanged is not redone.

The key of one asset is four sha256 digests, kept apart so that a miss can say why:

    input       the input file's bytes
    references  every file the input references (glTF buffer and image URIs, as ``uri -> digest``)
    pipeline    the resolved steps and options (every default filled in), the output suffix and compression, and
                the bytes of the files the steps read themselves (a transfer-normals ``mesh:PROXY.glb`` and what it
                references)
    version     ``toonprep.__version__``
    code        a digest of toonprep's own source files (a development checkout changes without a new version)

One entry per output file, ``CACHE/entries/<sha256 of the output's absolute path>.json``::

    {"format": 1, "output": "/abs/out/hero.glb", "key": {...}, "files": {"/abs/out/hero.glb": "<sha256>", ...},
     "result": {... the run's result for the asset: step reports, notes ...}}

``files`` is the output and every file it references (an external ``.bin``, copied images). An entry is written
(atomically, with :func:`toonprep.gltf.write_atomic`) only after those files are complete and in place, and it
counts only while its key matches and every file still has the recorded digest; anything else redoes the asset.
So a run interrupted anywhere (Ctrl-C, a killed worker, a full disk) leaves a cache that never vouches for a
partial or foreign output. Failed assets get no entry (they are tried again on the next run).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ToonprepError

FORMAT = 1
CACHE_FOLDER = ".toonprep-cache"


def digest(data: bytes) -> str:
    """sha256 hex digest of ``data``."""
    return hashlib.sha256(data).hexdigest()


def file_digest(path: Path) -> str | None:
    """sha256 of the file's bytes, or None when it cannot be read (missing, a folder, no permission)."""
    try:
        return digest(path.read_bytes())
    except OSError:
        return None


def referenced_files(path: Path, data: bytes | None = None) -> list[tuple[str, Path]]:
    """(uri, resolved path) of every external buffer and image a .glb/.gltf file names (data: URIs excluded).

    Other formats, and files that do not parse, reference nothing here (loading them fails on its own). URIs that
    leave the asset's folder are listed as they resolve with ``allow_outside`` (the loader refuses them anyway).
    """
    from ..gltf import container

    suffix = path.suffix.lower()
    if suffix not in (".glb", ".gltf"):
        return []
    try:
        data = path.read_bytes() if data is None else data
        gltf = container.parse_glb(data)[0] if data[:4] == container.GLB_MAGIC else container.parse_json(data)
    except (OSError, ToonprepError):
        return []
    found: list[tuple[str, Path]] = []
    for key in ("buffers", "images"):
        items = gltf.get(key)
        for item in items if isinstance(items, list) else []:
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and not uri.startswith("data:"):
                try:
                    found.append((uri, container.resolve_uri(uri, path.parent, allow_outside=True)))
                except ToonprepError:
                    continue  # remote URIs: never read, the loader reports them
    return found


def _plain(value: Any) -> Any:
    """JSON-ready form of step options (dataclasses, tuples, paths) for hashing."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return repr(value)


def _step_files(name: str, options: Any) -> list[Path]:
    """Files a step reads besides the asset (today: a transfer-normals mesh proxy)."""
    proxy = getattr(options, "proxy", None)
    if name == "transfer-normals" and isinstance(proxy, str) and proxy.startswith("mesh:"):
        return [Path(proxy[len("mesh:"):].partition("#")[0])]
    return []


def pipeline_digest(pipeline: Any) -> str:
    """Digest of what decides the output besides the asset: every compared field of the :class:`Pipeline` (resolved
    steps and options, suffix, compression, ...) but the input patterns, and the files the steps read."""
    parts: dict[str, Any] = {f.name: _plain(getattr(pipeline, f.name)) for f in dataclasses.fields(pipeline)
                             if f.compare and f.name != "include"}
    parts["files"] = {}
    for step in pipeline.steps:
        for path in _step_files(step[0], step[1]):
            parts["files"][str(path)] = file_digest(path)
            for uri, referenced in referenced_files(path):
                parts["files"][f"{path}:{uri}"] = file_digest(referenced)
    return digest(json.dumps(parts, sort_keys=True).encode())


def asset_key(source: Path, pipeline_hash: str) -> dict[str, Any]:
    """The cache key of one input (see the module docstring); the input must be readable."""
    from .. import __version__

    try:
        data = source.read_bytes()
    except OSError as err:
        raise ToonprepError(f"cannot read {str(source)!r}: {err.strerror}") from None
    references = {uri: file_digest(path) for uri, path in referenced_files(source, data)}
    return {"input": digest(data), "references": references, "pipeline": pipeline_hash, "version": __version__,
            "code": code_digest()}


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """Digest of toonprep's own Python source: a development checkout changes code without changing its version."""
    package = Path(__file__).resolve().parents[1]
    parts = [f"{p.relative_to(package).as_posix()}\0{digest(p.read_bytes())}" for p in sorted(package.rglob("*.py"))]
    return digest("\n".join(parts).encode())


def output_files(target: Path) -> dict[str, str | None]:
    """Digest of an output and of every file it references (what an entry records and checks)."""
    files = {str(target): file_digest(target)}
    for _, path in referenced_files(target):
        files[str(path)] = file_digest(path)
    return files


@dataclass
class Verdict:
    """What the cache says about one asset: ``status`` new / changed / cached (or forced), and why."""

    status: str
    reason: str
    key: dict[str, Any] | None = None
    entry: dict[str, Any] | None = None


def _why_changed(old: dict[str, Any], new: dict[str, Any]) -> str | None:
    """The first key component that differs, in words; None when the keys match."""
    if old.get("version") != new["version"]:
        return f"toonprep version changed ({old.get('version')} -> {new['version']})"
    if old.get("code") != new["code"]:
        return f"toonprep's code changed (same version {new['version']})"
    if old.get("pipeline") != new["pipeline"]:
        return "pipeline steps or options changed"
    if old.get("input") != new["input"]:
        return "input changed"
    before, after = old.get("references", {}), new["references"]
    for uri in sorted(set(before) | set(after)):
        if uri not in before:
            return f"now references {uri}"
        if uri not in after:
            return f"no longer references {uri}"
        if before[uri] != after[uri]:
            return f"referenced file {uri} changed" if after[uri] else f"referenced file {uri} is missing"
    return None


class Cache:
    """The entries of one cache folder (``OUTDIR/.toonprep-cache`` by default)."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)

    def entry_path(self, target: Path) -> Path:
        name = digest(str(Path(target).absolute()).encode())
        return self.folder / "entries" / f"{name}.json"

    def read(self, target: Path) -> dict[str, Any] | None:
        """The entry recorded for ``target``, or None (none, unreadable or another format: all mean a miss)."""
        try:
            entry = json.loads(self.entry_path(target).read_bytes())
        except (OSError, ValueError):
            return None
        return entry if isinstance(entry, dict) and entry.get("format") == FORMAT else None

    def check(self, source: Path, target: Path, pipeline_hash: str) -> Verdict:
        """new (no entry), changed (key differs, or the output is not what was recorded) or cached."""
        key = asset_key(source, pipeline_hash)
        entry = self.read(target)
        if entry is None:
            return Verdict("new", "not in the cache", key)
        changed = _why_changed(entry.get("key", {}), key)
        if changed:
            return Verdict("changed", changed, key, entry)
        recorded = entry.get("files", {})
        if not recorded:
            return Verdict("changed", "cache entry lists no output", key, entry)
        for name, expected in recorded.items():
            actual = file_digest(Path(name))
            if actual is None:
                return Verdict("changed", f"output {Path(name).name} is missing", key, entry)
            if actual != expected:
                return Verdict("changed", f"output {Path(name).name} was modified after it was written", key, entry)
        return Verdict("cached", "input, references, pipeline and output unchanged", key, entry)

    def record(self, target: Path, key: dict[str, Any], files: dict[str, str | None], result: dict[str, Any]) -> None:
        """Write the entry for a finished asset (its output files are complete and in place)."""
        from ..gltf import write_atomic

        if not files or any(value is None for value in files.values()):
            return  # an output vanished meanwhile: vouch for nothing
        entry = {"format": FORMAT, "output": str(Path(target).absolute()), "key": key, "files": files,
                 "result": result}
        write_atomic(self.entry_path(target), json.dumps(entry, indent=1, default=str).encode())

    def forget(self, target: Path) -> None:
        """Remove the entry of an output about to be redone (so no entry outlives the output it describes)."""
        self.entry_path(target).unlink(missing_ok=True)

    def update_result(self, target: Path, **fields: Any) -> None:
        """Add fields to an entry's recorded result (the validator's verdict, found after the run)."""
        from ..gltf import write_atomic

        entry = self.read(target)
        if entry is not None:
            entry["result"].update(fields)
            write_atomic(self.entry_path(target), json.dumps(entry, indent=1, default=str).encode())
