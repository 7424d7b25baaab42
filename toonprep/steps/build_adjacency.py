"""Build the triangle-adjacency index buffer that geometry-shader silhouettes draw, for every triangle primitive.

For each primitive the buffer holds 6 indices per triangle, ``[v0, a01, v1, a12, v2, a20]`` (the layout of
``GL_TRIANGLES_ADJACENCY``, meshoptimizer and DirectXMesh; see :func:`toonprep.geometry.adjacency.triangle_adjacency`):
``v0 v1 v2`` are the primitive's own indices, unchanged, and ``aXY`` is the vertex of the neighbouring triangle
opposite edge XY. Neighbours are found by position (exact, or within ``weld_tolerance``), across UV and normal seams.
An index buffer can only name vertices of its own primitive, so an edge shared with another primitive is a border.
Strips and fans are converted to a triangle list first; the buffer follows that list.

Storage: one SCALAR accessor per primitive (UNSIGNED_SHORT when every index is below 65535, else UNSIGNED_INT) in an
owned buffer view, referenced from the primitive::

    "extras": {"toonprep": {"adjacency": {"accessor": 12, "border": "opposite", "triangles": 1024}}}

A rerun replaces the accessor instead of adding a second one. :func:`sidecar_files` gives the same buffers as raw
little-endian uint32 files with a JSON manifest.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from toonprep.errors import require
from toonprep.geometry.adjacency import BORDER_MODES, triangle_adjacency
from toonprep.geometry.normals import face_normals
from toonprep.geometry.weld import weld_positions
from toonprep.gltf import Document, Primitive

NAME = "build-adjacency"
LAYOUT = "v0 a01 v1 a12 v2 a20"
UNSIGNED_SHORT, UNSIGNED_INT = 5123, 5125


@dataclass
class Options:
    """How to find neighbours.

    ``border``: what an edge without a neighbour holds, ``"opposite"`` (default; the triangle's own vertex opposite
    the edge, DirectXMesh) or ``"repeat"`` (the edge's start vertex, meshoptimizer). ``weld_tolerance``: positions
    closer than this (model units) are one position; 0 (default) welds bit-identical positions only.
    ``ignore_winding``: also pair triangles that run a shared edge in the same direction (default False).
    """

    border: str = "opposite"
    weld_tolerance: float = 0.0
    ignore_winding: bool = False


@dataclass
class PrimitiveAdjacency:
    """One primitive's result: the (m,6) uint32 buffer, the kernel's report, whether :func:`store` wrote it."""

    primitive: Primitive
    adjacency: np.ndarray
    report: dict[str, int]
    stored: bool = False


def compute(doc: Document, options: Options) -> list[PrimitiveAdjacency]:
    """Adjacency of every triangle primitive that has a POSITION attribute (the document is not changed)."""
    require(options.border in BORDER_MODES, f"border must be one of {', '.join(BORDER_MODES)}, not {options.border!r}")
    results = []
    for prim in doc.primitives(triangles_only=True):
        if "POSITION" not in prim.attributes:
            continue
        positions, triangles = prim.positions, prim.triangles
        ids, _ = weld_positions(positions, options.weld_tolerance, triangles)
        adjacency, report = triangle_adjacency(
            triangles, ids, options.border, face_normals(positions, triangles), options.ignore_winding
        )
        results.append(PrimitiveAdjacency(prim, adjacency, report))
    return results


def store(doc: Document, results: list[PrimitiveAdjacency], options: Options) -> None:
    """Write each buffer as an accessor referenced from ``primitive.extras.toonprep.adjacency``.

    A primitive without triangles gets no accessor (glTF accessors hold at least one element), and loses the entry
    a previous run made.
    """
    for result in results:
        if result.adjacency.size == 0:
            extras = result.primitive.json.get("extras")
            if isinstance(extras, dict) and isinstance(extras.get("toonprep"), dict):
                extras["toonprep"].pop("adjacency", None)
            continue
        flat = result.adjacency.reshape(-1)
        component = UNSIGNED_SHORT if int(flat.max()) < 65535 else UNSIGNED_INT
        result.primitive.toonprep_extras()["adjacency"] = {
            "accessor": doc.add_accessor(flat, component_type=component, accessor_type="SCALAR"),
            "border": options.border,
            "triangles": int(result.adjacency.shape[0]),
        }
        result.stored = True


def summary(results: list[PrimitiveAdjacency]) -> dict[str, Any]:
    """The JSON report: per primitive (mesh, primitive, label, the kernel's counts, accessor if stored) and totals.

    The accessor index is read from the primitive's extras, so after ``doc.collect_garbage()`` it is the saved one.
    """
    rows = []
    for result in results:
        prim = result.primitive
        row: dict[str, Any] = {"mesh": prim.mesh_index, "primitive": prim.index, "label": prim.label, **result.report}
        if result.stored:
            row["accessor"] = prim.json["extras"]["toonprep"]["adjacency"]["accessor"]
        rows.append(row)
    keys = ("triangles", "border_edges", "non_manifold_edges", "inconsistent_windings", "degenerate_triangles")
    totals = {key: sum(result.report[key] for result in results) for key in keys}
    return {"primitives": rows, "totals": totals}


def build(doc: Document, options: Options, embed: bool = True) -> tuple[list[PrimitiveAdjacency], dict[str, Any]]:
    """Compute and, with ``embed``, store and record; returns the results and :func:`summary` (accessor indices as
    they will be saved: unreferenced owned data is collected first)."""
    results = compute(doc, options)
    if embed:
        store(doc, results, options)
        doc.record_step(NAME, dataclasses.asdict(options))
        doc.collect_garbage()
    return results, summary(results)


def apply(doc: Document, options: Options) -> dict[str, Any]:
    """The step: :func:`build` with embedding; returns the summary."""
    return build(doc, options)[1]


def sidecar_files(results: list[PrimitiveAdjacency], options: Options, stem: str) -> dict[str, bytes]:
    """Raw buffers and their manifest: ``{file name: bytes}``.

    One ``<stem>.mesh<M>.primitive<P>.u32`` per primitive with triangles (6 little-endian uint32 per triangle, the
    layout above) and ``<stem>.adjacency.json`` listing them: ``layout``, ``border``, ``index_type`` ("uint32"),
    ``byte_order`` ("little") and per file ``mesh``, ``mesh_name``, ``primitive``, ``triangles``, ``count``
    (indices), ``vertices``.
    """
    files: dict[str, bytes] = {}
    entries = []
    for result in results:
        if result.adjacency.size == 0:
            continue
        prim = result.primitive
        name = f"{stem}.mesh{prim.mesh_index}.primitive{prim.index}.u32"
        files[name] = result.adjacency.astype("<u4").tobytes()
        entries.append(
            {
                "file": name,
                "mesh": prim.mesh_index,
                "mesh_name": prim.mesh.get("name"),
                "primitive": prim.index,
                "triangles": int(result.adjacency.shape[0]),
                "count": int(result.adjacency.size),
                "vertices": prim.vertex_count,
            }
        )
    manifest = {
        "layout": LAYOUT,
        "border": options.border,
        "index_type": "uint32",
        "byte_order": "little",
        "primitives": entries,
    }
    files[f"{stem}.adjacency.json"] = (json.dumps(manifest, indent=2) + "\n").encode()
    return files
