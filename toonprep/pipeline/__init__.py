"""Pipelines: an ordered list of steps from a TOML file, applied to many files, optionally in parallel.

Pipeline file (TOML)::

    [pipeline]                      # optional
    include = ["*.glb", "*.gltf"]   # patterns matched in input folders (recursively); default glTF + OBJ/PLY/STL/OFF
    suffix = ".glb"                 # output suffix (.glb or .gltf)
    compress = "meshopt"            # optional: write meshes compressed, "meshopt" or "draco"; quantize_normal = BITS

    [[step]]
    name = "bake-outline-normals"   # a name from toonprep.steps.STEPS; other keys are that step's options
    target = "color"
    preset = "liltoon"

    [[step]]
    name = "build-adjacency"

Outputs mirror each input's path relative to the folder it was found in. A file that fails is reported and
skipped; nothing is written for it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ToonprepError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

DEFAULT_INCLUDE = ("*.glb", "*.gltf", "*.obj", "*.ply", "*.stl", "*.off")


@dataclass(frozen=True)
class Pipeline:
    """Parsed pipeline: (step name, options dataclass) pairs, input patterns, output suffix."""

    steps: tuple[tuple[str, Any], ...]
    include: tuple[str, ...] = DEFAULT_INCLUDE
    suffix: str = ".glb"
    source: str = field(default="", compare=False)
    compress: Any = None  # a toonprep.gltf.encode_compressed.Compression: ``compress``/``quantize_normal`` keys


def load_pipeline(path: Path) -> Pipeline:
    """Read and check a pipeline TOML file (every step name and option is checked before any file is touched)."""
    from ..steps import options_from_dict

    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ToonprepError(f"cannot read pipeline {str(path)!r}: {err.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ToonprepError(f"pipeline {path.name} is not valid TOML: {err}") from None
    return pipeline_from_dict(data, path.name, options_from_dict)


def pipeline_from_dict(data: dict[str, Any], where: str = "pipeline", make_options: Any = None) -> Pipeline:
    """Build a :class:`Pipeline` from the parsed TOML structure."""
    if make_options is None:
        from ..steps import options_from_dict as make_options
    unknown = set(data) - {"pipeline", "step"}
    if unknown:
        raise ToonprepError(f"{where}: unknown table(s) {', '.join(sorted(unknown))} (expected [pipeline], [[step]])")
    settings = data.get("pipeline", {})
    raw_steps = data.get("step", [])
    if not isinstance(raw_steps, list) or not raw_steps:
        raise ToonprepError(f"{where}: no [[step]] tables")
    steps = []
    instances: dict[tuple[str, Any], int] = {}  # normal edits (steps with an ``id`` option) stack by id
    for i, table in enumerate(raw_steps):
        table = dict(table)
        name = table.pop("name", None)
        if not isinstance(name, str):
            raise ToonprepError(f"{where}: step {i + 1} has no name")
        options = make_options(name, table)
        if hasattr(options, "id") and instances.setdefault((name, options.id), i + 1) != i + 1:
            raise ToonprepError(f"{where}: step {i + 1} would replace step {instances[(name, options.id)]} (both "
                                f"{name} {'id ' + repr(options.id) if options.id else 'without an id'}): give each "
                                "its own id to stack them")
        steps.append((name, options))
    suffix = settings.get("suffix", ".glb")
    if suffix not in (".glb", ".gltf"):
        raise ToonprepError(f"{where}: suffix must be .glb or .gltf")
    include = tuple(settings.get("include", DEFAULT_INCLUDE))
    return Pipeline(tuple(steps), include, suffix, where, _compression(settings, where))


def _compression(settings: dict[str, Any], where: str) -> Any:
    """``compress = "meshopt"|"draco"`` (and ``quantize_normal = BITS``) of the [pipeline] table, or None."""
    method, bits = settings.get("compress"), settings.get("quantize_normal")
    if method is None:
        if bits is not None:
            raise ToonprepError(f"{where}: quantize_normal needs compress = \"meshopt\" or \"draco\"")
        return None
    from ..gltf.encode_compressed import Compression

    if not isinstance(method, str) or (bits is not None and (not isinstance(bits, int) or isinstance(bits, bool))):
        raise ToonprepError(f"{where}: compress must be \"meshopt\" or \"draco\" and quantize_normal a number of bits")
    try:
        return Compression(method) if bits is None else Compression(method, normal_bits=bits)
    except ToonprepError as err:
        raise ToonprepError(f"{where}: {err}") from None


def collect_inputs(inputs: list[Path], include: tuple[str, ...]) -> list[tuple[Path, Path]]:
    """(file, path relative to its root) for every input file and every matching file under input folders."""
    found: list[tuple[Path, Path]] = []
    for item in inputs:
        if item.is_dir():
            matches = sorted({p for pattern in include for p in item.rglob(pattern) if p.is_file()})
            found += [(p, p.relative_to(item)) for p in matches if ".toon." not in p.name]
        elif item.is_file():
            found.append((item, Path(item.name)))
        else:
            raise ToonprepError(f"input {str(item)!r} does not exist")
    return found


def apply_steps(doc: Any, pipeline: Pipeline) -> list[dict[str, Any]]:
    """Apply every step of ``pipeline`` to ``doc`` in order; returns each step's report."""
    from ..steps import step_module

    return [{"step": name, "report": step_module(name).apply(doc, options)} for name, options in pipeline.steps]


def process_file(source: Path, target: Path, pipeline: Pipeline) -> dict[str, Any]:
    """Load ``source``, apply the pipeline, save to ``target``; errors become ``{"error": message}``."""
    from ..gltf import load

    try:
        doc = load(source)
        reports = apply_steps(doc, pipeline)
        doc.save(target, compress=pipeline.compress)
        return {"input": str(source), "output": str(target), "notes": doc.notes, "steps": reports}
    except ToonprepError as err:
        return {"input": str(source), "error": str(err)}


def plan_outputs(pipeline: Pipeline, inputs: list[Path], out_dir: Path) -> list[tuple[Path, Path]]:
    """(source, target) for every input file found; two inputs that would write one output are an error."""
    files = collect_inputs(inputs, pipeline.include)
    if not files:
        raise ToonprepError("no input files found")
    targets = [out_dir / relative.with_suffix(pipeline.suffix) for _, relative in files]
    if len(set(targets)) != len(targets):
        raise ToonprepError("two inputs would write the same output (e.g. a.glb and a.gltf in one folder)")
    return [(source, target) for (source, _), target in zip(files, targets, strict=True)]


def iter_results(pipeline: Pipeline, plan: list[tuple[Path, Path]], jobs: int = 1) -> Iterator[dict[str, Any]]:
    """Process every (source, target) of ``plan``, yielding one result dict per file in plan order.

    ``jobs > 1`` uses that many worker processes (each file is independent).
    """
    jobs = max(1, min(jobs, len(plan), os.cpu_count() or 1))
    if jobs == 1:
        for source, target in plan:
            yield process_file(source, target, pipeline)
        return
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(process_file, source, target, pipeline) for source, target in plan]
        for future in futures:
            yield future.result()


def run_pipeline(pipeline: Pipeline, inputs: list[Path], out_dir: Path, jobs: int = 1) -> list[dict[str, Any]]:
    """Run ``pipeline`` over ``inputs`` (files and folders), writing under ``out_dir``; one result dict per file."""
    return list(iter_results(pipeline, plan_outputs(pipeline, inputs, out_dir), jobs))
