"""Which vertices a normal edit reaches and how its result is mixed in: shared by ``transfer-normals`` and
``edit-normals``.

:class:`Selection` holds the options (primitive filters, vertex mask, mixing, falloff, keep-sharp, the instance
``id``). :func:`prepare` turns them into one :class:`Target` per selected primitive (the normals to start from, the
weights, the world placement) and :func:`finish` mixes a step's proposed normals in and writes NORMAL. Each step
instance is one layer of :mod:`toonprep.steps.normal_layers`: it starts from where it started the first time, so a
rerun replaces it instead of stacking, the edits above it (later steps, paint) are re-applied on top, and a primitive
that a rerun no longer selects loses the layer (and gets its NORMAL back when no other edit is left).
"""

from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from toonprep.errors import require
from toonprep.geometry.normal_edits import MIX_MODES, border_falloff, keep_sharp, mix_normals, smooth_groups
from toonprep.geometry.weld import weld_positions
from toonprep.gltf import Document, Primitive, mesh_instances
from toonprep.steps.normal_layers import find_layer, layer_key, start_normals, unit_rows, write_layer

SPACES = ("object", "world")


@dataclass
class Selection:
    """Which vertices an edit reaches and how strongly (shared by ``transfer-normals`` and ``edit-normals``).

    Primitive filters (all that are given must match; within one, any listed value): ``mesh`` names or indices,
    ``primitive`` indices within their mesh, ``material`` names. With none, every triangle primitive is selected.
    ``mask``: per-vertex weight from ``color.r`` (COLOR_0's r; also ``.g .b .a``), ``ATTRIBUTE[.c]`` (``_MASK``,
    ``COLOR_1.a``, channel ``r g b a``/``x y z w``/``0-3``; scalar attributes need none) or ``joint:NAME[,NAME]``
    (skin weight of those joints); values are clipped to [0, 1]; a primitive without the source gets 0 (and no
    selected primitive having it is an error).
    ``mask_invert`` uses ``1 - value``; ``mask_threshold`` T turns the weight into 0/1 (``value >= T``).
    ``mix``: ``blend`` (default; spherical interpolation by the weight), ``copy`` (weight > 0 replaces) or ``add``
    (``normalize(n + w * new)``), see :func:`toonprep.geometry.normal_edits.mix_normals`. ``factor`` scales the
    weight (default 1). ``falloff`` D > 0 extends the edit beyond the selection's border, fading to nothing over the
    edge-path distance D (model units, object space). ``keep_sharp``: vertices on hard edges (one position, several
    normals) keep their normals. ``id``: the instance's name (letters, digits, ``- _ .``); instances with different
    names stack as separate layers, a rerun of one name replaces only that one (None: the unnamed instance).
    """

    mesh: tuple[str, ...] = ()
    primitive: tuple[int, ...] = ()
    material: tuple[str, ...] = ()
    mask: str | None = None
    mask_invert: bool = False
    mask_threshold: float | None = None
    mix: str = "blend"
    factor: float = 1.0
    falloff: float = 0.0
    keep_sharp: bool = False
    id: str | None = None


@dataclass
class Target:
    """One triangle primitive the step may change, in the working space (object or world).

    ``base`` (n,3) float32 is what the step starts from (object space; ``had_layer``: the instance's layer exists,
    so ``base`` is where it started the first time); ``chosen``: the primitive filters select it now (else it is
    here to lose its layer); ``weight`` (n,) the final mix weight;
    ``selected`` (n,) the selection before falloff; ``points``/``normals`` the positions and unit base normals in
    the working space; ``linear`` the 3x3 object-to-working matrix.
    """

    primitive: Primitive
    base: np.ndarray
    had_layer: bool
    chosen: bool
    weight: np.ndarray
    selected: np.ndarray
    groups: np.ndarray
    points: np.ndarray
    linear: np.ndarray
    sharp_kept: int = 0

    @cached_property
    def normals(self) -> np.ndarray:
        """The base normals in the working space, unit (n,3) float64."""
        return self.to_working_normals(self.base.astype(np.float64))

    def to_working_normals(self, normals: np.ndarray) -> np.ndarray:
        """Object-space normals to unit working-space normals (inverse transpose)."""
        return unit_rows(normals @ np.linalg.inv(self.linear))

    def to_object_normals(self, normals: np.ndarray) -> np.ndarray:
        """Working-space normals to unit object-space normals."""
        return unit_rows(normals @ self.linear)


def check_selection(selection: Selection, space: str) -> None:
    """Refuse bad selection/mix values with one clear line."""
    require(selection.mix in MIX_MODES, f"mix must be one of {', '.join(MIX_MODES)}, not {selection.mix!r}")
    require(0.0 <= selection.factor <= 1.0, f"factor must lie in [0, 1], got {selection.factor}")
    require(
        math.isfinite(selection.falloff) and selection.falloff >= 0.0,
        f"falloff must be a distance >= 0, got {selection.falloff}",
    )
    require(
        selection.mask_threshold is None or math.isfinite(selection.mask_threshold), "mask threshold must be a number"
    )
    require(space in SPACES, f"space must be one of {', '.join(SPACES)}, not {space!r}")
    require(
        selection.id is None or (isinstance(selection.id, str) and re.fullmatch(r"[A-Za-z0-9_.-]+", selection.id)),
        f"id must be a name of letters, digits, '-', '_' or '.', not {selection.id!r}",
    )


def prepare(doc: Document, step: str, selection: Selection, space: str) -> list[Target]:
    """Every triangle primitive that is selected now or that ``step`` changed before, with its base and weight."""
    check_selection(selection, space)
    candidates = [p for p in doc.primitives(triangles_only=True) if "POSITION" in p.attributes]
    chosen = _filter_primitives(doc, candidates, selection)
    worlds = {}
    if space == "world":
        for instance in mesh_instances(doc):
            worlds.setdefault(instance.mesh, instance.world)
    masks = _MaskSource(doc, selection.mask) if selection.mask else None
    masked = False  # some chosen primitive has the mask's source
    key = layer_key(step, selection.id)
    targets = []
    for prim in candidates:
        layer = find_layer(prim, key)
        if prim not in chosen and layer is None:
            continue
        base = start_normals(prim, layer)
        selected = np.zeros(prim.vertex_count)
        if prim in chosen:
            selected = masks.values(prim) if masks else np.ones(prim.vertex_count)
            masked |= selected is not None
            if selected is None:
                selected = np.zeros(prim.vertex_count)
            if selection.mask_invert:
                selected = 1.0 - selected
            if selection.mask_threshold is not None:
                selected = (selected >= selection.mask_threshold).astype(np.float64)
        positions, triangles = prim.positions, prim.triangles
        groups, _ = weld_positions(positions)
        weight = selected * selection.factor
        if selection.falloff > 0.0 and (selected > 0.0).any():
            ring = border_falloff(positions, triangles, selected > 0.0, selection.falloff, groups)
            weight = np.where(selected > 0.0, weight, selection.factor * ring)
        sharp_kept = 0
        if selection.keep_sharp:
            movable = keep_sharp(groups, smooth_groups(groups, base))
            sharp_kept = int(((weight > 0.0) & ~movable).sum())
            weight = np.where(movable, weight, 0.0)
        world = worlds.get(prim.mesh_index, np.eye(4)) if space == "world" else np.eye(4)
        linear = np.asarray(world[:3, :3], dtype=np.float64)
        require(abs(np.linalg.det(linear)) > 1e-12, f"{prim.label} has a singular world transform")
        points = positions.astype(np.float64) @ linear.T + world[:3, 3]
        targets.append(Target(prim, base, layer is not None, prim in chosen, weight, selected > 0.0, groups, points,
                              linear, sharp_kept))
    require(chosen, "the selection matches no triangle primitive with positions")
    require(masks is None or masked, f"no selected primitive has the mask source {selection.mask!r}")
    return targets


def finish(
    doc: Document,
    step: str,
    targets: list[Target],
    proposals: list[tuple[np.ndarray, np.ndarray]],
    selection: Selection,
    options: dict[str, Any],
) -> list[dict[str, Any]]:
    """Mix each proposal (working-space normals, found mask) into its base and make it the instance's layer on every
    selected primitive (also where it changes nothing, so a rerun starts below later edits); remove the layer from
    primitives no longer selected; record the step. Returns the per-primitive report rows."""
    key = layer_key(step, selection.id)
    rows = []
    for target, (proposal, found) in zip(targets, proposals, strict=True):
        prim = target.primitive
        weight = np.where(found, target.weight, 0.0)
        active = weight > 0.0
        row = {
            "mesh": prim.mesh_index,
            "primitive": prim.index,
            "label": prim.label,
            "vertices": prim.vertex_count,
            "selected": int((target.weight > 0.0).sum()),
            "changed": 0,
            "beyond_max_distance": int(((target.weight > 0.0) & ~found).sum()),
            "sharp_kept": target.sharp_kept,
        }
        if not target.chosen:  # a previous run's edit on a primitive no longer selected: take the layer out
            write_layer(prim, key, None)
            _warn_if_outline_frame_changed(prim)
            row["restored"] = True
            rows.append(row)
            continue
        if not active.any():  # selected, nothing to change: the layer is kept (or made) as it is
            write_layer(prim, key, target.base)
            rows.append(row)
            continue
        new = target.to_object_normals(proposal).astype(np.float32)
        mixed = mix_normals(target.base, new, weight, selection.mix)
        row["changed"] = int((mixed != target.base).any(axis=1).sum())
        write_layer(prim, key, mixed)
        _warn_if_outline_frame_changed(prim)
        rows.append(row)
    record_instance(doc, step, selection.id, options)
    return rows


def record_instance(doc: Document, step: str, instance: str | None, options: dict[str, Any]) -> None:
    """Record step instance ``instance`` of ``step`` in ``asset.extras.toonprep.steps`` (``{"name", "id",
    "options"}``; unnamed: no ``id``), replacing only the entry of the same instance. An unnamed instance that
    replaces one recorded with other options says what it replaced (a warning)."""
    def same(entry: Any) -> bool:
        return isinstance(entry, dict) and entry.get("name") == step and entry.get("id") == instance

    before = doc.recorded_steps()
    old = next((entry for entry in before if same(entry)), None)
    previous = old.get("options") if old is not None else None
    if instance is None and isinstance(previous, dict):
        previous, plain = json.loads(json.dumps(previous)), json.loads(json.dumps(options))  # as the file holds them
        differs = [k for k in {**plain, **previous} if previous.get(k) != plain.get(k)]
        if differs:
            what = ", ".join(f"{k.replace('_', '-')} {json.dumps(previous[k])}" for k in differs if k in previous)
            warnings.warn(
                f"{step} replaced the earlier unnamed {step} ({what}); give each edit its own name (--as NAME, id in "
                "a pipeline) to stack them",
                UserWarning,
                stacklevel=3,
            )
    doc.record_step(step, options)  # the version, and this entry last
    record = doc.json["asset"]["extras"]["toonprep"]
    entry = {"name": step, "options": options} if instance is None else {"name": step, "id": instance,
                                                                          "options": options}
    record["steps"] = [s for s in before if not same(s)] + [entry]


def _warn_if_outline_frame_changed(prim: Primitive) -> None:
    """Tangent-space outline normals (bake-outline-normals' color/uv targets) are relative to NORMAL: say so."""
    extras = prim.json.get("extras")
    record = extras.get("toonprep", {}).get("outline_normals") if isinstance(extras, dict) else None
    if isinstance(record, dict) and record.get("space") == "tangent":
        channels = ", ".join(c for c in record.get("channels", []) if c not in ("NORMAL", "TANGENT")) or "?"
        warnings.warn(
            f"{prim.label}: its outline normals ({channels}) are stored in the tangent frame of the NORMAL just "
            "replaced; rerun bake-outline-normals after this step",
            UserWarning,
            stacklevel=2,
        )


def summary(rows: list[dict[str, Any]], **extra: Any) -> dict[str, Any]:
    """The JSON report: per-primitive rows, totals of the counts, and ``extra`` (the proxy, ...)."""
    keys = ("vertices", "selected", "changed", "beyond_max_distance", "sharp_kept")
    return {"primitives": rows, "totals": {key: sum(row[key] for row in rows) for key in keys}, **extra}


def _filter_primitives(doc: Document, candidates: list[Primitive], selection: Selection) -> list[Primitive]:
    meshes = doc.json.get("meshes", [])
    names = [m.get("name") for m in meshes]
    for wanted in selection.mesh:
        require(
            wanted in names or (wanted.isdigit() and int(wanted) < len(meshes)),
            f"no mesh named {wanted!r}; meshes: {', '.join(repr(n) for n in names if n) or 'none named'}",
        )
    materials = [m.get("name") for m in doc.json.get("materials", [])]
    for wanted in selection.material:
        require(
            wanted in materials,
            f"no material named {wanted!r}; materials: {', '.join(repr(n) for n in materials if n) or 'none'}",
        )

    def matches(prim: Primitive) -> bool:
        if selection.mesh and not any(w == names[prim.mesh_index] or w == str(prim.mesh_index) for w in selection.mesh):
            return False
        if selection.primitive and prim.index not in selection.primitive:
            return False
        material = (prim.material or {}).get("name")
        return not selection.material or material in selection.material

    return [p for p in candidates if matches(p)]


class _MaskSource:
    """Per-vertex weights named by a ``--mask`` spec (see :class:`Selection`)."""

    CHANNELS = (
        {c: i for i, c in enumerate("rgba")} | {c: i for i, c in enumerate("xyzw")} | {str(i): i for i in range(4)}
    )

    def __init__(self, doc: Document, spec: str):
        self.doc = doc
        self.spec = spec
        if spec.startswith("joint:"):
            self.joints = [name.strip() for name in spec[6:].split(",") if name.strip()]
            require(self.joints, f"mask {spec!r} names no joint")
            nodes = [n.get("name") for n in doc.json.get("nodes", [])]
            for joint in self.joints:
                require(joint in nodes, f"mask {spec!r}: no node named {joint!r}")
            self.skins = {i.mesh: i.skin for i in mesh_instances(doc) if i.skin is not None}
            return
        self.joints = None
        name, _, channel = spec.partition(".")
        self.attribute = "COLOR_0" if name.lower() == "color" else name
        require(not channel or channel in self.CHANNELS, f"mask {spec!r}: channel must be one of r g b a / x y z w")
        self.channel = self.CHANNELS.get(channel) if channel else None

    def values(self, prim: Primitive) -> np.ndarray | None:
        """Weights (n,) in [0, 1], or None when the primitive lacks the source (attribute, or skin)."""
        if self.joints is not None:
            return self._joint_weights(prim)
        values = prim.attribute(self.attribute)
        if values is None:
            return None
        values = np.asarray(values, dtype=np.float64)
        if values.ndim == 2:
            require(
                self.channel is not None,
                f"mask {self.spec!r}: {self.attribute} has {values.shape[1]} "
                f"components; name one, e.g. {self.attribute}.r",
            )
            require(self.channel < values.shape[1], f"mask {self.spec!r}: {self.attribute} has no such channel")
            values = values[:, self.channel]
        require(bool(np.isfinite(values).all()), f"{prim.label}: mask {self.spec!r} has NaN or infinite values")
        return np.clip(values, 0.0, 1.0)

    def _joint_weights(self, prim: Primitive) -> np.ndarray | None:
        skin = self.skins.get(prim.mesh_index)
        if skin is None or "JOINTS_0" not in prim.attributes:
            return None
        total = np.zeros(prim.vertex_count)
        joint_nodes = self.doc.json["skins"][skin].get("joints", [])
        nodes = self.doc.json["nodes"]
        slots = [i for i, node in enumerate(joint_nodes) if nodes[node].get("name") in self.joints]
        k = 0
        while (joints := prim.attribute(f"JOINTS_{k}")) is not None:
            weights = prim.attribute(f"WEIGHTS_{k}")
            require(weights is not None, f"{prim.label} has JOINTS_{k} but no WEIGHTS_{k}")
            total += np.where(np.isin(joints, slots), weights, 0.0).sum(axis=1)
            k += 1
        return np.clip(total, 0.0, 1.0)


# --- the transfer ------------------------------------------------------------------------------------------------
