"""Did what toonprep baked survive the rest of the pipeline? The data behind ``toonprep check``.

For each step recorded in ``asset.extras.toonprep`` (or, when a tool dropped that record, in the ``against`` file):

* ``bake-outline-normals``: every triangle primitive still has the channel (by name; a name that only differs in
  case counts as re-found, with a note), it decodes to unit vectors (no zero, NaN or rescaled rows; a
  ``compensate`` bake: lengths, the width factors, in [1, clamp]), and a tangent-space bake still has its TANGENT
  frame and was not followed by a normal edit (a stale frame).
* ``bake-masks``: its record (``extras.toonprep.masks``) names an accessor, its COLOR set is there, the masked
  components are finite and, where the record's accessor still lines up with the vertices and no ``paint`` ran
  since, hold what was baked.
* ``build-adjacency``: every primitive's ``extras.toonprep.adjacency`` accessor exists, holds 6 indices per triangle,
  its corner slots are the index buffer's triangles (a re-indexing tool breaks that) and its neighbour slots name
  vertices of the primitive (a GPU out-of-bounds read otherwise).
* ``edit-normals``, ``transfer-normals``, ``paint``: NORMAL is still there.
* ``extract-edges``: its LINES meshes (``<mesh>_toonprep_edges``) are still there, unless the meshes have no edges of
  the recorded kinds (extract-edges then adds none).
* ``embed-ramp``: the material still names its ramp texture (``extras.toonprep.ramp.texture``), and it has an image.

Normal layers, every primitive: a layer whose start attribute (``_TOONPREP_NORMAL_START_k``) a tool dropped is a
``layer`` finding: recoverable (by rerunning the layer from the current NORMAL), so it fails only with ``strict``.
A channel a bake replaced whose kept attribute (``_TOONPREP_OUTLINE_ORIGINAL_*``, ``_TOONPREP_MASKS_ORIGINAL_*``) a
tool dropped is a ``record`` finding (removing the bake cannot put it back), failing only with ``strict``.
A toonprep record naming an accessor that is gone or is no longer the one it kept (a tool pruned or renumbered the
accessors) is a ``record`` finding, likewise only failing with ``strict``.

Health, every triangle primitive: zero or NaN NORMAL rows, NaN or infinite positions, degenerate triangles (a
repeated index or zero area). NaN and infinity (:data:`NEVER_INTENDED`) always fail. The others are often the
artist's from the start (slivers), so they fail only where a later tool made them: with ``against``, a zero NORMAL at
a world position where the file toonprep wrote had none (so an unweld, which copies rows, is not blamed), or a
degenerate triangle whose corners (world space) no degenerate triangle of that file has (so tools that merge and
split primitives are not blamed, and a primitive no tool touched keeps its own), is ``origin`` ``downstream`` and
fails; one it had already is ``input`` and does not; without ``against`` the origin is ``unknown`` and it does not.
``strict`` makes every finding fail.

``against`` (the file toonprep wrote) compares the outline-normal channel by position, so it works after welding,
re-indexing, merging and quantization by another tool: every baked vertex (world space) is matched to the checked
file's vertices within ``1e-3`` of the scene's extent, and one of them must hold a direction within ``tolerance``
degrees, in world space (tangent-space channels decoded through the file's own NORMAL and TANGENT, as a shader
does, so a regenerated or quantized frame counts too); a ``compensate`` bake's lengths too (a renormalised channel
has lost its widths).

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
    """One problem: ``kind`` is ``loss`` (a baked channel did not survive), ``health``, ``layer`` (a normal layer
    lost its start attribute) or ``record`` (a stale toonprep record); ``where`` names it.

    Health findings also say which ``problem`` (one of :data:`HEALTH`) and how many rows or triangles (``count``),
    and where it comes from (``origin``: ``input``, ``downstream`` or ``unknown``); ``fails``: whether it fails the
    check (every loss does; a health or layer finding as the module docstring says)."""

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
HEALTH = ("zero_normals", "nan_normals", "bad_positions", "degenerate_triangles")
#: Health problems no artist means: they fail whatever their origin.
NEVER_INTENDED = ("nan_normals", "bad_positions")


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
    prims = _drawn(doc)
    names = [str(step.get("name")) for step in steps]
    checked: list[str] = []
    for i, step in enumerate(steps):
        name = names[i]
        if name == "bake-outline-normals":
            plan, compensate = _plan(step), _compensated(step)
            later_edit = next((n for n in names[i + 1:] if n in NORMAL_STEPS), None)
            for prim in prims:
                _check_outline(prim, plan, compensate, later_edit, findings, notes)
        elif name == "bake-masks":
            painted = "paint" in names[i + 1:]
            outline = [_plan(s) for s in steps[i + 1:] if s.get("name") == "bake-outline-normals"]
            for prim in prims:
                _check_masks(doc, prim, painted, outline[-1] if outline else None, findings)
        elif name == "build-adjacency":
            for prim in prims:
                _check_adjacency(doc, prim, findings)
        elif name == "extract-edges":
            _check_edges(doc, step, findings, notes)
        elif name == "embed-ramp":
            _check_ramp(doc, step, findings)
        elif name in NORMAL_STEPS:
            for prim in prims:
                if "NORMAL" not in prim.attributes:
                    findings.append(Finding("loss", prim.label, f"NORMAL ({name}'s edited normals) is gone"))
        else:
            continue
        checked.append(name)
    for prim in prims:
        _check_layer_starts(prim, strict, findings)
        _check_records(doc, prim, names, strict, findings)
    health, located = _scene_health(doc, against is not None)
    totals = _totals(health)
    baked_totals = None
    if against is not None:
        baked_health, baked_located = _scene_health(against, True)
        baked_totals = _totals(baked_health)
        radius = _match_radius(against)
        new_at = {"zero_normals": _new_positions(located["zero_normals"], baked_located["zero_normals"], radius),
                  # a triangle's (min, max, centroid) moves by up to 3 radii in 9-D when each corner moves by one
                  "degenerate_triangles": _new_positions(located["degenerate_triangles"],
                                                         baked_located["degenerate_triangles"], 3 * radius, False)}
    for finding in health:
        origin, message = "unknown", finding.message
        if baked_totals is not None and finding.problem in new_at:
            new = new_at[finding.problem].get(finding.where, 0)
            origin = "downstream" if new else "input"
            message += (f" ({new} {LOCATED[finding.problem]}: a later tool made them)" if new
                        else " (already in the baked file, at the same positions)")
        elif baked_totals is not None and totals[finding.problem] > baked_totals[finding.problem]:
            origin = "downstream"
            message += f" (the baked file had {baked_totals[finding.problem]} in all: a later tool made them)"
        elif baked_totals is not None:
            origin, message = "input", message + " (already in the baked file)"
        findings.append(dataclasses.replace(finding, message=message, origin=origin, fails=strict or (
            origin == "downstream" or finding.problem in NEVER_INTENDED)))
    compared = None
    if against is not None:
        bakes = [s for s in (against.recorded_steps() or steps) if s.get("name") == "bake-outline-normals"]
        if not bakes:  # its records still serve when a tool dropped this file's; but say nothing was compared
            notes.append("the --against file records no bake-outline-normals: no outline normals were compared")
        compared = [_compare(doc, against, _plan(s), _compensated(s), tolerance, findings) for s in bakes]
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


def _compensated(step: dict[str, Any]) -> bool:
    """Whether a recorded bake-outline-normals stored ``compensate`` width factors (lengths in [1, clamp])."""
    return (step.get("options") or {}).get("compensate") is True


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


def _check_outline(prim: Primitive, plan: Any, compensate: bool, later_edit: str | None, findings: list[Finding],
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
        finite = np.isfinite(lengths)
        nan = f", {int((~finite).sum())} of them NaN or infinite" if not finite.all() else ""
        if compensate:  # the length is the width factor, 1..clamp (docs/commands/bake-outline-normals.md)
            from .steps.bake_outline_normals import COMPENSATE_CLAMP

            bad = ~finite | (lengths < 1.0 - UNIT_TOLERANCE) | (lengths > COMPENSATE_CLAMP * (1.0 + UNIT_TOLERANCE))
            if bad.any():
                kept = lengths[finite]
                span = f"lengths {kept.min():.3f} to {kept.max():.3f}" if kept.size else "no finite row"
                findings.append(Finding("loss", prim.label, f"{name}: {int(bad.sum())} of {len(bad)} rows are "
                                        f"outside the compensated widths [1, {COMPENSATE_CLAMP:g}] ({span}{nan})"))
        else:
            bad = ~finite | (np.abs(lengths - 1.0) > UNIT_TOLERANCE)
            if bad.any():
                off = bad & finite
                why = [f"{int(off.sum())} with a length off by up to "
                       f"{float(np.abs(lengths[off] - 1.0).max()):.3f}"] if off.any() else []
                why += [f"{int((~finite).sum())} NaN or infinite"] if not finite.all() else []
                findings.append(Finding("loss", prim.label, f"{name}: {int(bad.sum())} of {len(bad)} rows do not "
                                        f"decode to unit vectors ({', '.join(why)})"))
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
        return
    slots = adjacency.reshape(-1, 6)[:, 1::2].astype(np.int64)  # the corners are the triangles: in range
    outside = (slots < 0) | (slots >= prim.vertex_count)
    if outside.any():
        findings.append(Finding("loss", prim.label, f"the adjacency buffer (accessor {record['accessor']}): "
                                f"{int(outside.sum())} neighbour slot(s) name a vertex the primitive does not have "
                                f"(up to {int(slots.max())}; it has {prim.vertex_count}), which a GPU reads out of "
                                "bounds: rerun build-adjacency"))


# ------------------------------------------------------------------------------------------------ masks, layers
MASK_TOLERANCE = 0.01  # a baked mask component survives re-quantization to unorm8 within this


def _check_masks(doc: Document, prim: Primitive, painted: bool, outline: Any, findings: list[Finding]) -> None:
    """bake-masks' record (``extras.toonprep.masks``) is there and names an accessor, its COLOR set is still there,
    and, where the record's accessor still has one row per vertex and no paint ran since, the set's masked
    components hold what was baked (within :data:`MASK_TOLERANCE`) and are finite. ``outline``: the plan of a
    bake-outline-normals after it, whose COLOR target replaces the masks it supersedes (those are not checked)."""
    from .steps.bake_masks import _rgba  # a COLOR set as (n, 4), VEC3 with alpha 1, as bake-masks reads it
    from .steps.channel_safety import MASKS_RECORD, masks_record, outline_channels, superseded_masks, toonprep_entry

    record = masks_record(prim)
    if record is None:
        damaged = "damaged" if toonprep_entry(prim, MASKS_RECORD) is not None else "gone"
        findings.append(Finding("loss", prim.label, f"bake-masks' record (extras.toonprep.masks) is {damaged}"))
        return
    channel, components = record["channel"], [c for c in record["components"] if c in "rgba"]
    if outline is not None and outline.target == "color" and channel in outline_channels(prim):
        gone = {record[mask] for mask in superseded_masks(prim, channel, outline.width is None)}
        components = [c for c in components if c not in gone]
    if channel not in prim.attributes:
        findings.append(Finding("loss", prim.label, f"{channel} (bake-masks' masks) is gone"))
        return
    columns = ["rgba".index(c) for c in components]
    current = _rgba(prim.attribute(channel), prim.vertex_count)[:, columns]
    if not np.isfinite(current).all():
        findings.append(Finding("loss", prim.label, f"{channel}: {int((~np.isfinite(current)).any(axis=1).sum())} "
                                f"rows of bake-masks' masks ({''.join(components)}) are NaN or infinite"))
        return
    baked_json = doc.json["accessors"][record["accessor"]]
    if painted or baked_json.get("count") != prim.vertex_count or baked_json.get("type") not in ("VEC3", "VEC4"):
        return  # painted since, or the record's accessor no longer lines up with the vertices: cannot tell
    then = _rgba(doc.read_accessor(record["accessor"]), prim.vertex_count)[:, columns]
    differ = (np.abs(current - then) > MASK_TOLERANCE).any(axis=1)
    if differ.any():
        findings.append(Finding("loss", prim.label, f"{channel}: bake-masks' masks ({''.join(components)}) differ "
                                f"from what was baked (accessor {record['accessor']}) at {int(differ.sum())} of "
                                f"{len(differ)} vertices (up to {np.abs(current - then).max():.3f}): changed by a "
                                "later tool, or the record no longer names the baked values"))


def _check_layer_starts(prim: Primitive, strict: bool, findings: list[Finding]) -> None:
    """Every normal layer recorded in the primitive still has its start attribute (``_TOONPREP_NORMAL_START_k``;
    gltfpack drops them and keeps the records). A lost start is recoverable, so it warns (``strict``: fails)."""
    from .steps.channel_safety import dropped_original  # likewise a bake's kept original (_TOONPREP_*_ORIGINAL_*)
    from .steps.normal_layers import _dropped  # the rule normal_layers itself adopts dropped starts by

    extras = prim.json.get("extras")
    entries = extras.get("toonprep") if isinstance(extras, dict) else None
    for key, entry in (entries.items() if isinstance(entries, dict) else ()):
        if _dropped(prim, key, entry):
            findings.append(Finding("layer", prim.label, f"normal layer {key!r} lost its start ({entry['attribute']} "
                                    "is gone, a later tool dropped it): recoverable only by rerunning it from the "
                                    "current NORMAL, which then stacks on the edits above it instead of replacing "
                                    "its own", fails=strict))
        elif dropped_original(prim, key, entry):
            findings.append(Finding("record", prim.label, f"{key!r} lost the {entry.get('channel')} the bake replaced "
                                    f"({entry['attribute']} is gone, a later tool dropped it): removing the bake "
                                    "cannot put it back", fails=strict))


def _check_records(doc: Document, prim: Primitive, steps: list[str], strict: bool, findings: list[Finding]) -> None:
    """Every toonprep record of the primitive still names the accessor it kept (:func:`gltf.checks.stale_records`,
    the rule the commands that change a file refuse it by). A stale record is a ``record`` finding: the channels may
    have survived, but a rerun or removal of the step is refused, so it warns (``strict``: fails). The adjacency
    record, and a masks record naming no accessor, are judged by their steps' checks (a loss) where recorded."""
    from .gltf.checks import stale_records

    for problem in stale_records(prim.json, doc.json.get("accessors", [])):
        if (problem.key == "adjacency" and "build-adjacency" in steps) or (
                problem.key == "masks" and problem.missing and "bake-masks" in steps):
            continue
        findings.append(Finding("record", prim.label, f"{problem.message} (the commands that change this file "
                                "refuse it; rerun toonprep's steps before that tool)", fails=strict))


# ------------------------------------------------------------------------------------------------ edges, ramp
def _check_edges(doc: Document, step: dict[str, Any], findings: list[Finding], notes: list[str]) -> None:
    """extract-edges' meshes (``<mesh>_toonprep_edges``, or marked ``extras.toonprep.edges``) of LINES are there,
    unless the meshes have no edges of the recorded kinds at all (extract-edges then adds none: a smooth closed
    mesh has no crease or border), found as extract-edges finds them, with its recorded options."""
    for mesh in doc.json.get("meshes", []):
        extras = mesh.get("extras")
        marked = isinstance(extras, dict) and isinstance(extras.get("toonprep"), dict) and "edges" in extras["toonprep"]
        if (marked or str(mesh.get("name", "")).endswith("_toonprep_edges")) and any(
            p.get("mode", 4) == 1 for p in mesh.get("primitives", [])
        ):
            return
    kinds, expected = _expected_edges(doc, step)
    if expected == 0:
        notes.append(f"extract-edges: the meshes have no {kinds} edges, so it added no edges mesh")
        return
    counted = "" if expected is None else f" ({expected} {kinds} edges in the meshes)"
    findings.append(Finding("loss", "file", "the feature-edge lines (extract-edges' *_toonprep_edges meshes) are "
                            f"gone{counted}"))


def _expected_edges(doc: Document, step: dict[str, Any]) -> tuple[str, int | None]:
    """(the recorded edge kinds, as words, and how many edges of them extract-edges finds in the meshes nodes
    draw; None where extract-edges would refuse the meshes, e.g. NaN positions, which check reports on its own)."""
    from .steps.extract_edges import Options, edge_kinds, mesh_edges

    known = {f.name for f in dataclasses.fields(Options)}
    try:
        options = Options(**{k: v for k, v in (step.get("options") or {}).items() if k in known})
        kinds = edge_kinds(options.types)
    except (TypeError, ToonprepError) as err:
        raise ToonprepError(f"the recorded extract-edges options cannot be read: {err}") from None
    drawn = {node["mesh"] for node in doc.json.get("nodes", []) if isinstance(node.get("mesh"), int)}
    prims = [p for p in doc.primitives(triangles_only=True) if p.mesh_index in drawn and "POSITION" in p.attributes]
    total = 0
    try:
        for mesh in sorted({p.mesh_index for p in prims}):
            total += sum(mesh_edges([p for p in prims if p.mesh_index == mesh], kinds, options)[1].values())
    except ToonprepError:
        total = None
    words = [kind.replace("_", "-") for kind in kinds]
    return (", ".join(words[:-1]) + " or " if len(words) > 1 else "") + words[-1], total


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
#: The health problems told apart by where they are (with ``against``): what a new one is, in the finding's line.
LOCATED = {"zero_normals": "position(s) where the baked file had no zero NORMAL",
           "degenerate_triangles": "of them where the baked file had none"}


def _scene_health(doc: Document, where: bool) -> tuple[list[Finding], dict[str, dict[str, np.ndarray]]]:
    """The health findings of every drawn triangle primitive (origin not yet known), and (``where``) for each of
    :data:`LOCATED`, by primitive label, where in the world they are (to tell with ``against`` whether they are
    new): the positions of the zero NORMAL rows; per degenerate triangle its corners' (min, max, centroid), 9 numbers
    that do not depend on the order of the corners."""
    findings: list[Finding] = []
    located: dict[str, dict[str, np.ndarray]] = {problem: {} for problem in LOCATED}
    for prim, points in (_scene_points(doc) if where else [(p, None) for p in _drawn(doc)]):
        found, zero, degenerate = _health(prim)
        findings += found
        if zero.any() and points is not None:
            located["zero_normals"][prim.label] = points[zero]
        if degenerate.any() and points is not None:
            corners = points[prim.triangles[degenerate]]
            located["degenerate_triangles"][prim.label] = np.concatenate(
                [corners.min(axis=1), corners.max(axis=1), corners.mean(axis=1)], axis=1)
    return findings, located


def _health(prim: Primitive) -> tuple[list[Finding], np.ndarray, np.ndarray]:
    """The health findings of one primitive (origin not yet known), which rows have a zero NORMAL and which
    triangles are degenerate."""
    findings = []
    zero = np.zeros(prim.vertex_count, bool)
    normals = prim.normals
    if normals is not None:
        lengths = np.linalg.norm(normals.astype(np.float64), axis=1)
        nan = ~np.isfinite(lengths)
        zero = ~nan & (lengths < 1e-6)
        if zero.any():
            findings.append(Finding("health", prim.label, f"{int(zero.sum())} NORMAL rows are zero",
                                    "zero_normals", int(zero.sum())))
        if nan.any():
            findings.append(Finding("health", prim.label, f"{int(nan.sum())} NORMAL rows are NaN or infinite",
                                    "nan_normals", int(nan.sum())))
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
    degenerate = repeated | (area == 0)
    if degenerate.any():
        findings.append(Finding("health", prim.label, f"{int(degenerate.sum())} degenerate triangles (repeated index "
                                "or zero area)", "degenerate_triangles", int(degenerate.sum())))
    return findings, zero, degenerate


def _new_positions(points: dict[str, np.ndarray], baked: dict[str, np.ndarray], radius: float,
                   distinct: bool = True) -> dict[str, int]:
    """By primitive label: how many rows of ``points`` have no ``baked`` row within ``radius``; ``distinct``: how
    many distinct positions (a tool that unwelds or splits a vertex copies its row, not its position, so it is not
    counted again)."""
    from scipy.spatial import cKDTree

    width = next(iter(points.values())).shape[1] if points else 3
    base = np.concatenate(list(baked.values())) if baked else np.zeros((0, width))
    tree = cKDTree(base) if len(base) else None
    new = {}
    for label, p in points.items():
        alone = p if tree is None else p[np.isinf(tree.query(p, distance_upper_bound=radius)[0])]
        new[label] = len(np.unique(np.round(alone / radius), axis=0)) if len(alone) and distinct else len(alone)
    return new


def _totals(findings: list[Finding]) -> dict[str, int]:
    """How many rows or triangles of each :data:`HEALTH` problem ``findings`` count, over the whole scene."""
    return {problem: sum(f.count for f in findings if f.problem == problem) for problem in HEALTH}


# ------------------------------------------------------------------------------------------------ against
def _worlds(doc: Document) -> dict[int, np.ndarray]:
    """Mesh index -> the world (skinned: bind-pose) matrix of its first instance."""
    by_mesh: dict[int, np.ndarray] = {}
    for instance in mesh_instances(doc):
        by_mesh.setdefault(instance.mesh, instance.world)
    return by_mesh


def _drawn(doc: Document) -> list[Primitive]:
    """The triangle primitives with vertices."""
    return [p for p in doc.primitives() if "POSITION" in p.attributes and p.vertex_count > 0]


def _scene_points(doc: Document) -> list[tuple[Primitive, np.ndarray]]:
    """Every drawn triangle primitive with its world positions (NaN and infinity as 0)."""
    by_mesh, found = _worlds(doc), []
    for prim in _drawn(doc):
        world = by_mesh.get(prim.mesh_index, np.eye(4))
        points = np.nan_to_num(prim.attribute("POSITION").astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        found.append((prim, points @ world[:3, :3].T + world[:3, 3]))
    return found


def _match_radius(doc: Document) -> float:
    """Positions within this are the same vertex: :data:`MATCH_FRACTION` of the scene's extent."""
    points = [p for _, p in _scene_points(doc)]
    extent = float(np.ptp(np.concatenate(points), axis=0).max()) if points else 0.0
    return MATCH_FRACTION * (extent or 1.0)


def _world_channel(doc: Document, plan: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """(world positions, unit directions, decoded lengths in the channel's space, labels of primitives without
    the channel) of every drawn primitive."""
    points, directions, lengths, missing = [], [], [], []
    by_mesh = _worlds(doc)
    for prim, p in _scene_points(doc):
        name = _find(prim, _channel_of(prim, plan))
        if name is None:
            missing.append(prim.label)
            continue
        world = by_mesh.get(prim.mesh_index, np.eye(4))
        d = decode_directions(prim.attribute(name), plan)
        stored = np.linalg.norm(d, axis=1)
        if plan.space == "tangent":  # as a shader decodes it, so a changed NORMAL/TANGENT frame shows too
            if prim.normals is None or "TANGENT" not in prim.attributes:
                continue  # the per-primitive check says the frame is gone
            d = from_tangent_space(d, prim.normals, prim.attribute("TANGENT")).astype(np.float64)
        d = d @ np.linalg.inv(world[:3, :3])  # the normal matrix, on row vectors
        length = np.linalg.norm(d, axis=1, keepdims=True)
        points.append(p)
        directions.append(d / np.where(length > 0, length, 1.0))
        lengths.append(stored)
    if not points:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), missing
    return np.concatenate(points), np.concatenate(directions), np.concatenate(lengths), missing


def _compare(doc: Document, against: Document, plan: Any, compensate: bool, tolerance: float,
             findings: list[Finding]) -> dict:
    """Match every vertex of ``against`` by world position and compare the outline normals (both ways: each baked
    vertex needs a checked vertex near it holding its direction, and each checked vertex a baked one); a
    ``compensate`` bake's lengths (width factors) too: a baked vertex needs a checked one within
    :data:`UNIT_TOLERANCE` of its length, relatively."""
    base_points, base_dirs, base_lengths, _ = _world_channel(against, plan)
    points, dirs, lengths, missing = _world_channel(doc, plan)
    summary = {"channel": plan.channel, "vertices": len(base_points), "unmatched": 0, "differing": 0,
               "max_angle_deg": 0.0}
    if compensate:
        summary.update(lengths_differing=0, lengths_lost=0)
    if not len(base_points):
        return summary
    if not len(points):  # the per-primitive check already says the channel is gone
        summary["unmatched"] = len(base_points)
        return summary
    radius = _match_radius(against)
    owner, flat, counts = _pairs(base_points, points, radius)
    back_owner, back_flat, back_counts = _pairs(points, base_points, radius)  # each checked vertex, too
    best = _smallest(len(base_points), owner, _angles(base_dirs[owner], dirs[flat]))
    back = _smallest(len(points), back_owner, _angles(dirs[back_owner], base_dirs[back_flat]))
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
    if compensate:
        _compare_lengths(plan, base_lengths, lengths, owner, flat, counts, summary, findings)
    return summary


def _compare_lengths(plan: Any, base: np.ndarray, lengths: np.ndarray, owner: np.ndarray, flat: np.ndarray,
                     counts: np.ndarray, summary: dict, findings: list[Finding]) -> None:
    """A compensated bake: each matched baked vertex needs a checked vertex whose length (width factor) is within
    :data:`UNIT_TOLERANCE` of its own, relatively; those whose baked length was above 1 and whose every match
    now decodes to about 1 are *lost* (a tool normalised the channel)."""
    matched = np.nan_to_num(lengths[flat], nan=np.inf)
    error = _smallest(len(base), owner, np.abs(matched - base[owner]) / np.maximum(base[owner], 1e-12))
    longest = np.full(len(base), -np.inf)
    np.maximum.at(longest, owner, np.nan_to_num(lengths[flat], nan=-np.inf))
    differing = (counts > 0) & (error > UNIT_TOLERANCE)
    widened = base > 1.0 + UNIT_TOLERANCE
    lost = differing & widened & (np.abs(longest - 1.0) <= UNIT_TOLERANCE)
    summary.update(lengths_differing=int(differing.sum()), lengths_lost=int(lost.sum()))
    if lost.any():
        findings.append(Finding("loss", "file", f"{plan.channel}: {int(lost.sum())} of {int(widened.sum())} "
                                "baked vertices with a compensated width above 1 now decode to length 1 (a later "
                                "tool normalised the channel): the --compensate widths are lost"))
    elif differing.any():
        findings.append(Finding("loss", "file", f"{plan.channel}: {int(differing.sum())} vertices' compensated "
                                f"widths (lengths) differ from the baked ones by more than {UNIT_TOLERANCE:.0%}"))


def _pairs(points: np.ndarray, other_points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (point, other point) within ``radius`` of each other, as (owner indices into ``points``, indices into
    ``other_points``), and for each point how many it has."""
    from scipy.spatial import cKDTree

    candidates = cKDTree(other_points).query_ball_point(points, radius)
    counts = np.fromiter((len(c) for c in candidates), dtype=np.int64, count=len(points))
    flat = np.concatenate([np.asarray(c, dtype=np.int64) for c in candidates if c]) if counts.sum() else \
        np.zeros(0, np.int64)
    return np.repeat(np.arange(len(points)), counts), flat, counts


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles in degrees between the unit rows of ``a`` and ``b``."""
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0)))


def _smallest(n: int, owner: np.ndarray, values: np.ndarray) -> np.ndarray:
    """For each of ``n`` owners the smallest of its ``values`` (inf where it has none)."""
    best = np.full(n, np.inf)
    np.minimum.at(best, owner, values)
    return best
