"""Did what toonprep baked survive the rest of the pipeline? The data behind ``toonprep check``.

For each step recorded in ``asset.extras.toonprep`` (or, when a tool dropped that record, in the ``against`` file):

* ``bake-outline-normals``: every triangle primitive still has the channel (by name; a name that only differs in
  case counts as re-found, with a note), it decodes to unit vectors (no zero, NaN or rescaled rows), and a
  tangent-space bake still has its TANGENT frame and was not followed by a normal edit (a stale frame).
* ``build-adjacency``: every primitive's ``extras.toonprep.adjacency`` accessor exists, holds 6 indices per triangle
  and its corner slots are the index buffer's triangles (a re-indexing tool breaks that).
* ``edit-normals``, ``transfer-normals``, ``paint``: NORMAL is still there.
* ``extract-edges``: its LINES meshes (``<mesh>_toonprep_edges``) are still there.
* ``embed-ramp``: the material still names its ramp texture (``extras.toonprep.ramp.texture``), and it has an image.

Health, every triangle primitive: zero or NaN NORMAL rows, NaN or infinite positions, degenerate triangles (a
repeated index or zero area). These are about the mesh, not about toonprep's channels, and an artist's mesh often has
them from the start (slivers), so a health finding fails the check only where a later tool made it: with ``against``,
a problem the checked file has more of (over the whole scene, as tools merge and split primitives) than the file
toonprep wrote is ``origin`` ``downstream`` and fails; one it had already is ``input`` and does not; without
``against`` the origin is ``unknown`` and it does not. ``strict`` makes every finding fail.

``against`` (the file toonprep wrote) compares the outline-normal channel by position, so it works after welding,
re-indexing, merging and quantization by another tool: every baked vertex (world space) is matched to the checked
file's vertices within ``1e-3`` of the scene's extent, and one of them must hold a direction within ``tolerance``
degrees, in world space (tangent-space channels decoded through the file's own NORMAL and TANGENT, as a shader
does, so a regenerated or quantized frame counts too).

Each problem is one :class:`Finding`; the file passes when none of them ``fails``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ToonprepError
from .geometry.encodings import octahedral_decode
from .geometry.tangents import from_tangent_space
from .gltf import Document, Primitive, mesh_instances

NORMAL_STEPS = ("edit-normals", "transfer-normals", "paint")
UNIT_TOLERANCE = 0.02  # decoded length within this of 1 (unorm8 colours are within 0.007)
MATCH_FRACTION = 1e-3  # position match radius, as a fraction of the scene's extent


@dataclass(frozen=True)
class Finding:
    """One problem: ``kind`` is ``loss`` (a baked channel did not survive) or ``health``; ``where`` names it.

    Health findings also say which ``problem`` (one of :data:`HEALTH`) and how many rows or triangles (``count``),
    and where it comes from (``origin``: ``input``, ``downstream`` or ``unknown``); ``fails``: whether it fails the
    check (every loss does; a health finding as the module docstring says)."""

    kind: str
    where: str
    message: str
    problem: str | None = None
    count: int = 0
    origin: str = "downstream"
    fails: bool = True

    @property
    def line(self) -> str:
        return f"{self.where}: {self.message}"


#: The health problems, by the name findings and the report's ``health`` totals use.
HEALTH = ("zero_normals", "bad_positions", "degenerate_triangles")


def check_document(doc: Document, against: Document | None = None, tolerance: float = 2.0,
                   strict: bool = False) -> dict[str, Any]:
    """Check ``doc`` (see the module docstring); returns a JSON-able report with ``findings``, ``health`` (totals of
    each problem in ``doc`` and, with ``against``, in it) and ``ok`` (no finding fails; ``strict``: none at all)."""
    findings: list[Finding] = []
    notes: list[str] = []
    steps = doc.recorded_steps()
    if not steps and against is not None:
        steps = against.recorded_steps()
        notes.append("no steps recorded in this file (a tool dropped asset.extras): using the --against file's")
    if not steps:
        findings.append(Finding("loss", "file", "no toonprep steps recorded in asset.extras.toonprep (a tool "
                                "dropped them?): nothing to check; pass --against the file toonprep wrote"))
    prims = [p for p in doc.primitives() if "POSITION" in p.attributes and p.vertex_count > 0]
    names = [str(step.get("name")) for step in steps]
    checked: list[str] = []
    for i, step in enumerate(steps):
        name = names[i]
        if name == "bake-outline-normals":
            plan = _plan(step)
            later_edit = next((n for n in names[i + 1:] if n in NORMAL_STEPS), None)
            for prim in prims:
                _check_outline(prim, plan, later_edit, findings, notes)
        elif name == "build-adjacency":
            for prim in prims:
                _check_adjacency(doc, prim, findings)
        elif name == "extract-edges":
            _check_edges(doc, findings)
        elif name == "embed-ramp":
            _check_ramp(doc, step, findings)
        elif name in NORMAL_STEPS:
            for prim in prims:
                if "NORMAL" not in prim.attributes:
                    findings.append(Finding("loss", prim.label, f"NORMAL ({name}'s edited normals) is gone"))
        else:
            continue
        checked.append(name)
    health = [f for prim in prims for f in _health(prim)]
    totals = _totals(health)
    baked_totals = None
    if against is not None:
        baked_totals = _totals([f for prim in against.primitives() if "POSITION" in prim.attributes
                                and prim.vertex_count > 0 for f in _health(prim)])
    for finding in health:
        origin, message = "unknown", finding.message
        if baked_totals is not None and totals[finding.problem] > baked_totals[finding.problem]:
            origin = "downstream"
            message += f" (the baked file had {baked_totals[finding.problem]} in all: a later tool made them)"
        elif baked_totals is not None:
            origin, message = "input", message + " (already in the baked file)"
        findings.append(dataclasses.replace(finding, message=message, origin=origin,
                                            fails=strict or origin == "downstream"))
    compared = None
    if against is not None:
        plans = [_plan(s) for s in (against.recorded_steps() or steps) if s.get("name") == "bake-outline-normals"]
        if not plans:  # its records still serve when a tool dropped this file's; but say nothing was compared
            notes.append("the --against file records no bake-outline-normals: no outline normals were compared")
        compared = [_compare(doc, against, plan, tolerance, findings) for plan in plans]
    return {
        "file": str(doc.source) if doc.source else None,
        "steps": names,
        "checked": checked,
        "primitives": len(prims),
        "compared": compared,
        "notes": notes,
        "health": {"file": totals, "baked": baked_totals},
        "findings": [dataclasses.asdict(f) | {"line": f.line} for f in findings],
        "ok": not any(f.fails for f in findings),
    }


# ------------------------------------------------------------------------------------------------ outline normals
def _plan(step: dict[str, Any]) -> Any:
    from .steps.bake_outline_normals import Options, plan_of

    known = {f.name for f in dataclasses.fields(Options)}
    options = {k: v for k, v in (step.get("options") or {}).items() if k in known}
    try:
        return plan_of(Options(**options))
    except (TypeError, ToonprepError) as err:
        raise ToonprepError(f"the recorded bake-outline-normals options cannot be read: {err}") from None


def _find(prim: Primitive, channel: str) -> str | None:
    if channel in prim.attributes:
        return channel
    return next((name for name in prim.attributes if name.upper() == channel.upper()), None)


def _channel_of(prim: Primitive, plan: Any) -> str:
    """The channel the bake wrote in this primitive: its record's last channel (``next_free`` may have moved it from
    the requested one), else the requested one (a tool dropped the extras)."""
    from .steps.bake_outline_normals import RECORD

    extras = prim.json.get("extras")
    record = extras.get("toonprep", {}).get(RECORD) if isinstance(extras, dict) else None
    channels = record.get("channels") if isinstance(record, dict) else None
    if isinstance(channels, list) and channels and isinstance(channels[-1], str):
        return channels[-1]
    return plan.channel


def decode_directions(values: np.ndarray, plan: Any) -> np.ndarray:
    """The outline normals a channel's decoded accessor values stand for, (n, 3), in the channel's space (not
    normalized, except octahedral codes, which always decode to unit vectors)."""
    values = np.asarray(values, np.float64).reshape(len(values), -1)
    if plan.target in ("attribute", "tangent"):
        return values[:, :3]
    if plan.target == "color":
        return values[:, :3] * 2.0 - 1.0
    codes = values[:, :2] * 2.0 - 1.0 if plan.encoding == "unorm16" else values[:, :2]
    return octahedral_decode(np.clip(codes, -1.0, 1.0)).astype(np.float64)


def _check_outline(prim: Primitive, plan: Any, later_edit: str | None, findings: list[Finding],
                   notes: list[str]) -> None:
    channel = _channel_of(prim, plan)
    name = _find(prim, channel)
    if name is None:
        findings.append(Finding("loss", prim.label, f"{channel} (bake-outline-normals' outline normals) is gone"))
        return
    if name != channel:
        notes.append(f"{prim.label}: {channel} re-found as {name}")
    values = prim.attribute(name).astype(np.float64).reshape(prim.vertex_count, -1)
    if plan.target == "uv" and plan.encoding == "octahedral" and np.abs(values[:, :2]).max(initial=0) > 1 + 1e-4:
        findings.append(Finding("loss", prim.label, f"{name} holds values outside the octahedral square [-1, 1] "
                                "(rescaled or quantized with a texture transform?): no longer outline normals"))
    else:
        lengths = np.linalg.norm(decode_directions(values, plan), axis=1)
        bad = ~np.isfinite(lengths) | (np.abs(lengths - 1.0) > UNIT_TOLERANCE)
        if bad.any():
            worst = float(np.nanmax(np.abs(np.where(np.isfinite(lengths), lengths, 0.0) - 1.0)))
            findings.append(Finding("loss", prim.label, f"{name}: {int(bad.sum())} of {len(bad)} rows do not decode "
                                    f"to unit vectors (length off by up to {worst:.3f})"))
    if plan.space == "tangent":
        if "TANGENT" not in prim.attributes:
            findings.append(Finding("loss", prim.label, f"TANGENT is gone: the tangent-space outline normals in "
                                    f"{name} cannot be decoded"))
        if later_edit is not None:
            findings.append(Finding("loss", prim.label, f"{name} holds tangent-space outline normals baked before "
                                    f"{later_edit} changed NORMAL: stale frame (rerun bake-outline-normals)"))


# ------------------------------------------------------------------------------------------------ adjacency
def _check_adjacency(doc: Document, prim: Primitive, findings: list[Finding]) -> None:
    extras = prim.json.get("extras")
    record = extras.get("toonprep", {}).get("adjacency") if isinstance(extras, dict) else None
    accessors = doc.json.get("accessors", [])
    if not isinstance(record, dict) or not isinstance(record.get("accessor"), int) or not (
        0 <= record["accessor"] < len(accessors)
    ):
        findings.append(Finding("loss", prim.label, "the adjacency buffer (extras.toonprep.adjacency) is gone"))
        return
    triangles = prim.triangles
    adjacency = doc.read_accessor(record["accessor"]).reshape(-1)
    if adjacency.size != 6 * len(triangles) or not np.array_equal(
        adjacency.reshape(-1, 6)[:, 0::2].astype(np.int64), triangles
    ):
        findings.append(Finding("loss", prim.label, f"the adjacency buffer (accessor {record['accessor']}) no longer "
                                f"matches the index buffer (re-indexed after build-adjacency): rerun it"))


# ------------------------------------------------------------------------------------------------ edges, ramp
def _check_edges(doc: Document, findings: list[Finding]) -> None:
    """extract-edges' meshes (``<mesh>_toonprep_edges``, or marked ``extras.toonprep.edges``) of LINES are there."""
    for mesh in doc.json.get("meshes", []):
        extras = mesh.get("extras")
        marked = isinstance(extras, dict) and isinstance(extras.get("toonprep"), dict) and "edges" in extras["toonprep"]
        if (marked or str(mesh.get("name", "")).endswith("_toonprep_edges")) and any(
            p.get("mode", 4) == 1 for p in mesh.get("primitives", [])
        ):
            return
    findings.append(Finding("loss", "file", "the feature-edge lines (extract-edges' *_toonprep_edges meshes) are gone"))


def _check_ramp(doc: Document, step: dict[str, Any], findings: list[Finding]) -> None:
    """The material embed-ramp named still points (``extras.toonprep.ramp.texture``) at a texture with an image."""
    name = str((step.get("options") or {}).get("material", ""))
    materials = doc.json.get("materials", [])
    found = [m for i, m in enumerate(materials) if m.get("name") == name or (name.isdigit() and i == int(name))]
    where = f"material {name!r}"
    extras = found[0].get("extras") if found else None
    record = extras.get("toonprep", {}).get("ramp") if isinstance(extras, dict) else None
    textures = doc.json.get("textures", [])
    texture = record.get("texture") if isinstance(record, dict) else None
    if not isinstance(texture, int) or not 0 <= texture < len(textures) or "source" not in textures[texture]:
        findings.append(Finding("loss", where, "the ramp texture (embed-ramp, extras.toonprep.ramp) is gone"))


# ------------------------------------------------------------------------------------------------ health
def _health(prim: Primitive) -> list[Finding]:
    """The health findings of one primitive (origin not yet known)."""
    findings = []
    normals = prim.normals
    if normals is not None:
        lengths = np.linalg.norm(normals.astype(np.float64), axis=1)
        bad = ~np.isfinite(lengths) | (lengths < 1e-6)
        if bad.any():
            findings.append(Finding("health", prim.label, f"{int(bad.sum())} NORMAL rows are zero or NaN",
                                    "zero_normals", int(bad.sum())))
    triangles = prim.triangles
    points = prim.attribute("POSITION").astype(np.float64).reshape(prim.vertex_count, -1)
    bad_points = int((~np.isfinite(points)).any(axis=1).sum())
    if bad_points:
        findings.append(Finding("health", prim.label, f"{bad_points} POSITION rows are NaN or infinite",
                                "bad_positions", bad_points))
        points = np.nan_to_num(points, nan=0.0, posinf=0.0, neginf=0.0)
    repeated = (triangles[:, 0] == triangles[:, 1]) | (triangles[:, 1] == triangles[:, 2]) | (
        triangles[:, 0] == triangles[:, 2])
    area = np.linalg.norm(np.cross(points[triangles[:, 1]] - points[triangles[:, 0]],
                                   points[triangles[:, 2]] - points[triangles[:, 0]]), axis=1)
    degenerate = int((repeated | (area == 0)).sum())
    if degenerate:
        findings.append(Finding("health", prim.label, f"{degenerate} degenerate triangles (repeated index or zero "
                                "area)", "degenerate_triangles", degenerate))
    return findings


def _totals(findings: list[Finding]) -> dict[str, int]:
    """How many rows or triangles of each :data:`HEALTH` problem ``findings`` count, over the whole scene."""
    return {problem: sum(f.count for f in findings if f.problem == problem) for problem in HEALTH}


# ------------------------------------------------------------------------------------------------ against
def _world_channel(doc: Document, plan: Any) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(world positions, directions, labels of primitives without the channel) of every drawn primitive."""
    points, directions, missing = [], [], []
    by_mesh: dict[int, np.ndarray] = {}
    for instance in mesh_instances(doc):
        by_mesh.setdefault(instance.mesh, instance.world)
    for prim in doc.primitives():
        if "POSITION" not in prim.attributes or not prim.vertex_count:
            continue
        name = _find(prim, _channel_of(prim, plan))
        if name is None:
            missing.append(prim.label)
            continue
        world = by_mesh.get(prim.mesh_index, np.eye(4))
        p = np.nan_to_num(prim.attribute("POSITION").astype(np.float64)) @ world[:3, :3].T + world[:3, 3]
        d = decode_directions(prim.attribute(name), plan)
        if plan.space == "tangent":  # as a shader decodes it, so a changed NORMAL/TANGENT frame shows too
            if prim.normals is None or "TANGENT" not in prim.attributes:
                continue  # the per-primitive check says the frame is gone
            d = from_tangent_space(d, prim.normals, prim.attribute("TANGENT")).astype(np.float64)
        d = d @ np.linalg.inv(world[:3, :3])  # the normal matrix, on row vectors
        length = np.linalg.norm(d, axis=1, keepdims=True)
        points.append(p)
        directions.append(d / np.where(length > 0, length, 1.0))
    if not points:
        return np.zeros((0, 3)), np.zeros((0, 3)), missing
    return np.concatenate(points), np.concatenate(directions), missing


def _compare(doc: Document, against: Document, plan: Any, tolerance: float, findings: list[Finding]) -> dict:
    """Match every vertex of ``against`` by world position and compare the outline normals (both ways: each baked
    vertex needs a checked vertex near it holding its direction, and each checked vertex a baked one)."""
    base_points, base_dirs, _ = _world_channel(against, plan)
    points, dirs, missing = _world_channel(doc, plan)
    summary = {"channel": plan.channel, "vertices": len(base_points), "unmatched": 0, "differing": 0,
               "max_angle_deg": 0.0}
    if not len(base_points):
        return summary
    if not len(points):  # the per-primitive check already says the channel is gone
        summary["unmatched"] = len(base_points)
        return summary
    extent = float(np.ptp(base_points, axis=0).max()) or 1.0
    radius = MATCH_FRACTION * extent
    counts, best = _best_angles(base_points, base_dirs, points, dirs, radius)
    back_counts, back = _best_angles(points, dirs, base_points, base_dirs, radius)  # each checked vertex, too
    unmatched = int((counts == 0).sum())
    differing = int(((counts > 0) & (best > tolerance)).sum()) + int(((back_counts > 0) & (back > tolerance)).sum())
    matched = np.concatenate([best[counts > 0], back[back_counts > 0]])
    summary.update(unmatched=unmatched, differing=differing,
                   max_angle_deg=round(float(matched.max()) if matched.size else 0.0, 4))
    if unmatched:
        findings.append(Finding("loss", "file", f"{unmatched} of {len(base_points)} baked vertices have no vertex "
                                f"at their position any more (within {radius:.3g})"))
    if differing:
        findings.append(Finding("loss", "file", f"{plan.channel}: {differing} vertices differ "
                                f"from the baked outline normal by more than {tolerance}° (up to "
                                f"{summary['max_angle_deg']}°)"))
    return summary


def _best_angles(points: np.ndarray, dirs: np.ndarray, other_points: np.ndarray, other_dirs: np.ndarray,
                 radius: float) -> tuple[np.ndarray, np.ndarray]:
    """For each point: how many ``other_points`` lie within ``radius``, and the smallest angle (degrees) between
    its direction and theirs (inf where none)."""
    from scipy.spatial import cKDTree

    candidates = cKDTree(other_points).query_ball_point(points, radius)
    counts = np.fromiter((len(c) for c in candidates), dtype=np.int64, count=len(points))
    best = np.full(len(points), np.inf)
    if counts.sum():
        flat = np.concatenate([np.asarray(c, dtype=np.int64) for c in candidates if c])
        owner = np.repeat(np.arange(len(points)), counts)
        cosine = np.clip(np.einsum("ij,ij->i", other_dirs[flat], dirs[owner]), -1.0, 1.0)
        np.minimum.at(best, owner, np.degrees(np.arccos(cosine)))
    return counts, best
