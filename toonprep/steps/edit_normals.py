"""Edit lighting normals (NORMAL) on a selection: Blender Normal Edit / Abnormal-style operations.

Operations (``Options.operation``), each proposing new normals that are then mixed in under the selection's
weight exactly as in ``transfer-normals`` (:class:`toonprep.steps.transfer_normals.Selection`):

* ``radial``: away from ``center`` (default: the centre of the selection's bounding box); with ``radii`` the
  normal of the concentric ellipsoid through the vertex (the gradient at the vertex, not the closest point of an
  ellipsoid surface: that is ``transfer-normals --proxy ellipsoid``).
* ``directional``: toward the point ``target``; with ``parallel`` every normal points from the centroid of the
  vertices being edited to ``target``.
* ``align``: every normal along ``axis``. ``flatten``: the component along ``axis`` removed.
* ``smooth``: ``iterations`` rounds of neighbour averaging on the welded mesh (split normals merge; use
  ``keep_sharp`` to keep hard edges).
* ``reset``: the mesh's default normals (``weighting`` ``area`` (default, face-weighted), ``angle`` or ``uniform``).

Points and axes are in each mesh's own coordinates (``space = "object"``, default) or in world space (``"world"``).
Only NORMAL is written. Each instance (unnamed, or named by ``id``) is one layer of
:mod:`toonprep.steps.normal_layers`: a rerun replaces only that instance, so several named edits stack.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from toonprep.errors import require
from toonprep.geometry import normal_edits
from toonprep.geometry.normals import WEIGHTINGS
from toonprep.gltf import Document
from toonprep.steps.selection import Selection, Target, finish, prepare, summary

NAME = "edit-normals"
OPERATIONS = ("radial", "directional", "align", "flatten", "smooth", "reset")


@dataclass
class Options(Selection):
    """The operation and its parameters (see the module docstring); selection and mixing as in :class:`Selection`.

    ``center`` / ``radii`` (radial), ``target`` / ``parallel`` (directional), ``axis`` (align, flatten),
    ``iterations`` (smooth, default 10), ``weighting`` (reset, default ``area``), ``space`` (default ``object``).
    """

    operation: str = "radial"
    center: tuple[float, float, float] | None = None
    radii: tuple[float, float, float] | None = None
    target: tuple[float, float, float] | None = None
    parallel: bool = False
    axis: tuple[float, float, float] | None = None
    iterations: int = 10
    weighting: str = "area"
    space: str = "object"


def apply(doc: Document, options: Options) -> dict[str, Any]:
    """Apply the operation to the selection; returns the per-primitive report."""
    operation = options.operation
    require(operation in OPERATIONS, f"operation must be one of {', '.join(OPERATIONS)}, not {operation!r}")
    require(operation != "directional" or options.target is not None, "directional needs a target point")
    require(operation not in ("align", "flatten") or options.axis is not None, f"{operation} needs an axis")
    require(isinstance(options.iterations, int) and options.iterations >= 0, "iterations must be an integer >= 0")
    require(options.weighting in WEIGHTINGS, f"weighting must be one of {', '.join(WEIGHTINGS)}")
    targets = prepare(doc, NAME, options, options.space)
    proposals = [(t.normals.copy(), t.weight > 0.0) for t in targets]
    if operation in ("smooth", "reset"):
        for target, (normals, active) in zip(targets, proposals, strict=True):
            if active.any():
                normals[active] = _topological(target, options)[active]
    else:
        active = [found for _, found in proposals]
        points = np.concatenate([t.points[a] for t, a in zip(targets, active, strict=True)])
        current = np.concatenate([t.normals[a] for t, a in zip(targets, active, strict=True)])
        if len(points):
            edited = _pointwise(operation, current, points, options, targets)
            for (normals, found), part in zip(proposals, np.split(edited, np.cumsum([a.sum() for a in active])[:-1]),
                                              strict=True):
                normals[found] = part
    rows = finish(doc, NAME, targets, proposals, options, dataclasses.asdict(options))
    return summary(rows, operation=operation, id=options.id)


def _pointwise(operation: str, normals: np.ndarray, points: np.ndarray, options: Options,
               targets: list[Target]) -> np.ndarray:
    """radial / directional / align / flatten over all affected vertices at once (working space)."""
    if operation == "radial":
        center = options.center
        if center is None:
            selected = np.concatenate([t.points[t.selected] for t in targets])
            center = 0.5 * (selected.min(axis=0) + selected.max(axis=0)) if len(selected) else points.mean(axis=0)
        return normal_edits.radial(normals, points, center, options.radii)
    if operation == "directional":
        return normal_edits.directional(normals, points, options.target, options.parallel)
    if operation == "align":
        return normal_edits.align(normals, options.axis)
    return normal_edits.flatten(normals, options.axis)


def _topological(target: Target, options: Options) -> np.ndarray:
    """smooth / reset over the whole primitive (working space)."""
    prim = target.primitive
    if options.operation == "smooth":
        return normal_edits.smooth(target.normals, target.points, prim.triangles, options.iterations, target.groups)
    return target.to_working_normals(normal_edits.reset(prim.positions, prim.triangles, options.weighting))
