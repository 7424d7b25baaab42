"""Replayable edit sessions for the data-loss hunt: actions, the model of what each may write, and the invariants.

An *action* is a plain dict (JSON-ready, so a failing sequence prints and pastes into a regression test):

* ``{"step": NAME, "options": {...}}`` for every step of :data:`toonprep.steps.STEPS`, applied through the Python
  API (``options_from_dict``, as a pipeline file does); with ``"via": "cli"`` (bake-outline-normals and
  edit-normals) the same options go through the command line instead (:func:`cli_arguments`: ``--overwrite``,
  ``--as NAME``, ...) on a saved copy, and the session goes on from the command's output;
* ``{"step": "paint", "strokes": [...]}``: a stroke file replayed headless through :class:`PaintSession`; each
  stroke names its points by ``at`` (fractions in [0, 1) of the session's rows, so the same action paints the same
  vertices on every replay) and its radius by ``radius`` (multiples of the session's default radius);
* ``{"step": "remove-bake"}``: :func:`toonprep.steps.bake_outline_normals.remove`;
* ``{"step": "bake-masks", "options": {...}}`` (through the API like every step) and ``{"step": "remove-masks"}``:
  :func:`toonprep.steps.bake_masks.remove`. bake-masks may write only the components of its COLOR set that its
  options name (:func:`masks_plan`, resolved here independently of the step), keeps every other component and
  channel bit for bit, and gives the set back as it was when it moves to another set or is removed (unless paint
  or an outline bake wrote the set since); its width in alpha is a width toonprep knows (an outline bake keeps it);
* ``{"step": "save", "name": "a.gltf", "reload": bool}``: save into the session's output folder (with
  ``in_folder``, the folder holding a copy of the input, so a name may be the input's own), then optionally load
  that file back and go on from it.

:class:`Session` applies actions to one input and, after each, saves a snapshot (.glb) and checks, with the
independent reader of :mod:`hunt_oracle`:

1. the input's content holds, except what the actions asked toonprep to write (:class:`hunt_oracle.Allowance`);
2. the previous state's content holds, except what this action may write (so toonprep does not destroy its own
   earlier results either: paint, edits, an alpha width);
3. a refused action (``ToonprepError``) leaves the document byte for byte as it was, and only refusals a user is
   meant to get are accepted (:data:`EXPECTED_REFUSALS`);
4. re-running a normal step with the options of its last run changes no NORMAL, whatever came after it (normal
   edits are layers: a rerun recomputes its own layer and re-applies the later ones, paint included), unless a
   layer below it changed since (then it was carried onto a new start, and recomputing it may differ) or a step
   wrote the channels its mask reads;
5. a channel a bake replaced (input data with overwrite, a painted mask, a neutral set it reused) is back as it
   was when the bake moves to another target or is removed;
6. a save writes what the document holds, a .glb output holds every byte (no external file), and no save changes
   a file an earlier output in the folder (or the input, until a save replaces it) still needs;
7. the same step with the same options twice in a row changes nothing the second time (bytes, or content when
   one ran through the command line and one through the API);
8. (at :meth:`finish`) the Khronos validator reports nothing new for any snapshot or output, and replaying the
   actions on a fresh load gives the same bytes.

Problems are collected as lines in ``Session.problems`` (``step N (action): what``), not raised, so one run reports
every invariant it breaks.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import re
import shutil
import warnings
from pathlib import Path
from typing import Any

import hunt_oracle as oracle
import numpy as np

from toonprep.errors import ToonprepError
from toonprep.gltf import Document, load

NORMAL_STEPS = ("transfer-normals", "edit-normals")
#: Refusals a user is meant to get for the random options the hunt draws (anything else is reported).
EXPECTED_REFUSALS = [
    r"already holds",  # a channel with data and no overwrite
    r"normal texture, which needs TANGENT",
    r"the selection matches no triangle primitive",
    r"no selected primitive has the mask source",
    r"too degenerate|needs at least \d+ points|cannot fit|fit",  # proxy fitting on flat or tiny selections
    r"needs a mesh or smoothed proxy",
    r"no material",
    r"no selected triangle to smooth",
    r"has no COLOR_\d+ to read the width from",
    r"would leave .* empty",  # --target uv:N / color:N past the next free set without fill_sets (issue 10 item 7)
    r"name applies to the attribute target only",  # the threejs preset's name with another target
    r"encoding for the \w+ target must be one of",  # a preset's encoding with another target
    r"the tangent target stores object-space normals only",  # a tangent-space preset with the tangent target
    r"nothing to paint",
    r"can only follow one in the file",  # a mask brush on COLOR_1 of a primitive without COLOR_0
    r"mask '?joint:\w+'?: no node named",  # a joint mask on a model without that joint
    r"glTF numbers colour sets from 0 without gaps",  # bake-masks into COLOR_1 of a primitive without COLOR_0
    r"is neither float nor normalized",  # bake-masks into an integer COLOR set that is not normalized
]
#: Known refusals that are bugs (issue 10), so the hunt tells them apart from new ones.
KNOWN_BAD_REFUSALS = {
    "item 4: tangent space without UVs": r"no TANGENT.*(TEXCOORD|UV)|--space object",
}


def edit_instance_field() -> str | None:
    """The edit-normals option that names a step instance (``--as NAME`` / ``id``), or None while it does not exist."""
    from toonprep.steps import edit_normals

    fields = {f.name for f in dataclasses.fields(edit_normals.Options)}
    return next((name for name in ("id", "instance", "as_name", "step_id") if name in fields), None)


def normal_key(action: dict[str, Any]) -> str:
    """Which normal-step instance an action runs: ``transfer-normals``, ``edit-normals`` or ``edit-normals#NAME``."""
    name = action["step"]
    instance = edit_instance_field()
    if name == "edit-normals" and instance and action["options"].get(instance):
        return f"{name}#{action['options'][instance]}"
    return name


def describe(action: dict[str, Any]) -> str:
    return json.dumps(action, sort_keys=True, separators=(",", ":"))


# ------------------------------------------------------------------------------------------------ applying actions
def paint_strokes(session: Any, strokes: list[dict[str, Any]]) -> dict[str, Any]:
    """The strokes-file content for ``strokes`` (``at``/``radius`` resolved against the session, see module doc)."""
    rows = len(session.positions)
    entries = []
    for stroke in strokes:
        entry = {k: v for k, v in stroke.items() if k not in ("at", "radius")}
        entry["points"] = [[float(c) for c in session.positions[min(int(u * rows), rows - 1)]] for u in stroke["at"]]
        entry["radius"] = float(session.default_radius * stroke["radius"])
        entries.append(entry)
    return {"format": "toonprep-strokes", "version": 1, "space": "world", "strokes": entries}


def apply_action(doc: Document, action: dict[str, Any], outputs: Path) -> Document:
    """Apply one action to ``doc`` (in place), returning the document to go on with (a reload gives a new one)."""
    name = action["step"]
    if name == "paint":
        from toonprep import paint

        session = paint.PaintSession(doc)
        for stroke in paint.strokes_from_json(paint_strokes(session, action["strokes"]), paint.Brush()):
            session.apply(stroke)
        session.write()
        return doc
    if name == "remove-bake":
        from toonprep.steps import bake_outline_normals

        bake_outline_normals.remove(doc)
        return doc
    if name == "remove-masks":
        from toonprep.steps import bake_masks

        bake_masks.remove(doc)
        return doc
    if name == "save":
        path = outputs / action["name"]
        doc.save(path)
        return load(path) if action.get("reload") else doc
    if action.get("via") == "cli":
        return _run_cli(doc, name, action["options"], outputs.parent / "cli")
    from toonprep.steps import options_from_dict, step_module

    step_module(name).apply(doc, options_from_dict(name, action["options"]))
    return doc


CLI_OPTIONS = {
    "edit-normals": {"operation", "axis", "iterations", "target", "mesh", "mix", "factor", "keep_sharp", "id", "mask",
                     "falloff"},
    "bake-outline-normals": {"preset", "target", "name", "space", "encoding", "width", "scope", "overwrite",
                             "next_free", "fill_sets", "weighting", "weld_tolerance", "morph_targets"},
}


def cli_arguments(name: str, options: dict[str, Any]) -> list[str]:
    """The command line (after the input) that asks for ``options`` of bake-outline-normals or edit-normals
    (:data:`CLI_OPTIONS`; any other option is an error of the hunt, so both paths always mean the same)."""
    unknown = set(options) - CLI_OPTIONS[name]
    assert not unknown, f"no command-line spelling for {name} options {sorted(unknown)} in the hunt"
    def vector(values: list[float]) -> str:
        return ",".join(repr(float(v)) for v in values)

    argv: list[str] = []
    if name == "edit-normals":
        operation = options["operation"]
        argv.append(operation)
        if operation in ("align", "flatten"):
            argv.append(vector(options["axis"]))
        if operation == "smooth":
            argv.append(str(options.get("iterations", 10)))
        if "target" in options:
            argv += ["--target", vector(options["target"])]
        for mesh in options.get("mesh", []):
            argv += ["--mesh", mesh]
        argv += ["--mix", options.get("mix", "blend"), "--factor", repr(float(options.get("factor", 1.0)))]
        if options.get("mask"):
            argv += ["--mask", options["mask"]]
        if options.get("falloff"):
            argv += ["--falloff", repr(float(options["falloff"]))]
        if options.get("keep_sharp"):
            argv.append("--keep-sharp")
        if options.get("id"):
            argv += ["--as", options["id"]]
        return argv
    for key in ("preset", "target", "name", "space", "encoding", "width", "scope", "weighting", "weld_tolerance"):
        if options.get(key) is not None:
            argv += ["--" + key.replace("_", "-"), str(options[key])]
    if options.get("morph_targets") is False:
        argv.append("--no-morph-targets")
    for flag in ("overwrite", "next_free", "fill_sets"):
        if options.get(flag):
            argv.append("--" + flag.replace("_", "-"))
    return argv


def _run_cli(doc: Document, name: str, options: dict[str, Any], folder: Path) -> Document:
    """Save ``doc``, run ``toonprep NAME`` on it in this process, and go on from its output. Exit 2 is a refusal
    (:class:`ToonprepError` with the message); anything else but 0 is a failure of the hunt."""
    import contextlib
    import io

    from toonprep_cli.main import main

    folder.mkdir(parents=True, exist_ok=True)
    number = len(list(folder.glob("in*.glb")))
    source, target = folder / f"in{number}.glb", folder / f"out{number}.glb"
    copy.deepcopy(doc).save(source)
    errors = io.StringIO()
    with contextlib.redirect_stderr(errors), contextlib.redirect_stdout(io.StringIO()):
        status = main([name, str(source), "-o", str(target), *cli_arguments(name, options), "-q"])
    lines = [line for line in errors.getvalue().splitlines() if line.startswith("toonprep: error:")]
    if status == 2:
        assert len(lines) == 1 and not target.exists(), f"exit 2 must be one error line and no output: {errors}"
        raise ToonprepError(lines[0][len("toonprep: error: "):])
    assert status == 0, f"toonprep {name} exited {status}: {errors.getvalue()}"
    return load(target)


def bake_channel(options: dict[str, Any]) -> tuple[str, str]:
    """(target kind, channel) a bake writes, from its options alone (the hunt's own reading of the documented
    presets and targets, not toonprep's)."""
    presets = {"liltoon": "color:0", "unity-uv": "uv:3", "tangent": "tangent", "threejs": "attribute"}
    target = options.get("target") or presets.get(options.get("preset") or "", "attribute")
    kind, _, number = target.partition(":")
    if kind == "attribute":
        return kind, options.get("name") or "_OUTLINE_NORMAL"
    if kind == "tangent":
        return kind, "TANGENT"
    return kind, {"color": "COLOR", "uv": "TEXCOORD"}[kind] + f"_{int(number or 0)}"


def masks_plan(options: dict[str, Any]) -> tuple[str, set[int]]:
    """(COLOR_N, component numbers) bake-masks writes for ``options``: the offset and/or width components of the
    ``color[:N].c`` channels (the ``guilty-gear`` preset and the default: ``color:0.r``, ``color:0.a``)."""
    components, channel = set(), "COLOR_0"
    for mask, option, default in (("shadow_offset", "offset_channel", "color:0.r"),
                                  ("outline_width", "width_channel", "color:0.a")):
        if options.get(mask) is None:
            continue
        match = re.fullmatch(r"color(?::(\d+))?\.([rgba])", options.get(option) or default)
        assert match, options
        channel = f"COLOR_{int(match.group(1) or 0)}"
        components.add("rgba".index(match.group(2)))
    return channel, components


# ------------------------------------------------------------------------------------------------ the session
class Session:
    """One input and the actions applied to it, with every invariant checked after each (module docstring)."""

    def __init__(self, source: Path, workdir: Path, validate: bool = True, in_folder: bool = False):
        self.source = self.original = Path(source)
        self.in_folder = in_folder
        self.workdir = Path(workdir)
        self.snapshots_dir = self.workdir / "snapshots"
        self.outputs_dir = self.workdir / "out"
        self.snapshots_dir.mkdir(parents=True, exist_ok=True)
        self.outputs_dir.mkdir(parents=True, exist_ok=True)
        self.validate = validate
        if in_folder:  # work beside a copy of the input, so saves can land on its own name and files
            copied = self.outputs_dir / self.source.name
            for needed in {self.source.resolve(), *oracle.read_asset(self.source).external_files()}:
                shutil.copyfile(needed, self.outputs_dir / needed.relative_to(self.source.resolve().parent))
            self.source = copied
        self.input = oracle.read_asset(self.source)
        self.doc = load(self.source)
        self.actions: list[dict[str, Any]] = []
        self.outcomes: list[str] = []
        self.problems: list[str] = []
        self.snapshots: list[Path] = []
        self.outputs: dict[Path, dict[Path, str]] = {}  # output -> {file it needs: sha256 when written}
        self.allowance = oracle.Allowance()  # what the actions so far may have changed relative to the input
        self.bake: dict[str, Any] | None = None  # options of the bake now in the document
        self.normal_runs: dict[str, dict[str, Any]] = {}  # normal step instance -> options of its last run
        self.layers: list[str] = []  # normal step instances, bottom layer first
        self.stale: set[str] = set()  # instances above a layer that changed since they last ran
        self.normal_edited = False  # a normal step or a normal brush changed NORMAL
        self.widths: set[str] = set()  # COLOR channels whose alpha holds a width toonprep knows (painted, baked)
        self.overwritten: set[str] = set()  # input channels a bake replaced with overwrite, until it moves away
        self.kept_alpha: list[tuple[tuple[int, int], str, float]] = []  # (primitive, COLOR_n, quantum) this step
        self.replaced: dict[str, Path] = {}  # channel the bake now in the file replaced -> snapshot before that
        self.due_back: list[tuple[str, Path, tuple[Path, set[int]] | None]] = []  # replaced channels this step
        # must have put back (and the components a later bake-masks re-baked there, as that re-bake left them)
        #: replaced channel -> (snapshot after the last bake-masks re-bake into it, components it wrote): bake-masks
        #: wrote the set before the outline bake took it, so the set that comes back holds the latest masks
        self.latest_masks: dict[str, tuple[Path, set[int]]] = {}
        self.latest_pending: tuple[str, set[int]] | None = None  # this step's re-bake (the snapshot comes after)
        self.bake_written: set[str] = set()  # channels the bakes in the file wrote (seen appearing, or targeted)
        self.masks: tuple[str, set[int]] | None = None  # (COLOR_N, components) of the bake-masks now in the file
        self.masks_before: Path | None = None  # the snapshot before the first bake-masks on that set
        self.masks_touched = False  # paint or an outline bake wrote the masks' set since bake-masks did
        self.masks_width = False  # the masks' width is the set's alpha (it joined self.widths)
        self.masks_created: set[str] = set()  # COLOR sets bake-masks added: gone once it and the outline bake are
        if in_folder:  # the input's files are needed by the input until a save replaces it
            self.outputs[self.source.resolve()] = {f: _sha(f) for f in {self.source.resolve(),
                                                                        *self.input.external_files()}}
        self.previous = self._snapshot("start")

    # -------------------------------------------------------------------------------------------- running
    def run(self, action: dict[str, Any]) -> str:
        """Apply ``action``, check every invariant, return ``ok`` or ``refused: MESSAGE``."""
        index = len(self.actions)
        self.actions.append(action)
        where = f"step {index + 1} ({describe(action)})"
        before = self.previous
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.doc = apply_action(self.doc, action, self.outputs_dir)
        except ToonprepError as err:
            outcome = f"refused: {err}"
            self._check_refusal(where, str(err))
        else:
            outcome = "ok"
        self.outcomes.append(outcome)
        after = self._snapshot(f"step{index + 1:02d}")
        if outcome != "ok":
            if after.read_bytes() != before.read_bytes():
                self.problems.append(f"{where}: refused ({outcome[9:]}) but the document changed")
            self.previous = after
            return outcome
        runs_before, stale_before = dict(self.normal_runs), set(self.stale)
        new, old = oracle.read_asset(after), oracle.read_asset(before)
        step_allowance = self._model(action, before)
        if self.latest_pending is not None:
            channel, components = self.latest_pending
            self.latest_masks[channel] = (after, components | self.latest_masks.get(channel, (after, set()))[1])
            self.latest_pending = None
        if action["step"] in (*NORMAL_STEPS, "paint") and _normals_changed(old, new):
            self.normal_edited = True
        if action["step"] == "bake-outline-normals":
            appeared = _semantics(new) - _semantics(old)
            self.bake_written = (self.bake_written | appeared | {bake_channel(action["options"])[1]}) & _semantics(new)
        elif action["step"] == "remove-bake":
            self.bake_written = set()
        for line in oracle.compare(self.input, new, self._input_allowance()):
            self.problems.append(f"{where}: vs the input: {line}")
        for line in oracle.compare(old, new, step_allowance, skip_owned=True):
            self.problems.append(f"{where}: vs the step before: {line}")
        if action["step"] in NORMAL_STEPS:
            self._check_rerun(where, action, old, new, runs_before, stale_before)
        self._check_twice(where, action, before, after, old, new)
        for channel, snapshot, latest in self.due_back:
            self._check_restored(where, channel, oracle.read_asset(snapshot), new, latest)
        self.due_back = []
        for (m, p), channel, quantum in self.kept_alpha:
            before_alpha = oracle.primitive_content(old, m, p)["attributes"].get(channel)
            after_alpha = oracle.primitive_content(new, m, p)["attributes"].get(channel)
            if before_alpha is None or before_alpha.shape[1] < 4:
                continue
            error = np.abs(before_alpha[:, 3] - after_alpha[:, 3]).max() if after_alpha is not None else np.inf
            if not error <= quantum:
                self.problems.append(f"{where}: mesh {m} primitive {p}: {channel} alpha (a width painted or baked "
                                     f"before) changed by up to {error:.4g} (the encoding allows {quantum:.4g})")
        self.kept_alpha = []
        if action["step"] in ("remove-masks", "remove-bake") and self.masks is None and self.bake is None:
            self._check_masks_gone(where, new)
        if action["step"] == "save":
            self._check_save(where, action, after)
        self.previous = after
        return outcome

    def _check_refusal(self, where: str, message: str) -> None:
        for item, pattern in KNOWN_BAD_REFUSALS.items():
            if re.search(pattern, message):
                self.problems.append(f"{where}: refused ({message}) [issue 10 {item}]")
                return
        if not any(re.search(pattern, message) for pattern in EXPECTED_REFUSALS):
            self.problems.append(f"{where}: unexpected refusal: {message}")

    def _snapshot(self, label: str) -> Path:
        """Save a copy of the document (the document itself is not touched) and remember it for the validator."""
        path = self.snapshots_dir / f"{label}.glb"
        copy.deepcopy(self.doc).save(path)
        self.snapshots.append(path)
        return path

    # -------------------------------------------------------------------------------------------- the model
    def _model(self, action: dict[str, Any], before: Path) -> oracle.Allowance:
        """Update what may differ from the input after ``action``; return what ``action`` alone may change."""
        name = action["step"]
        step = oracle.Allowance()
        if name in ("bake-outline-normals", "remove-bake", "paint", "bake-masks", "remove-masks"):  # they write
            # the channels masks read
            self.stale |= {key for key, options in self.normal_runs.items()
                           if options.get("mask") and not options["mask"].startswith("joint:")}
        if self.masks is not None and (name in ("bake-outline-normals", "remove-bake") or name == "paint" and any(
                _mask_channel(s.get("channel", "color.a"))[0] == self.masks[0] for s in action["strokes"]
                if s.get("brush") == "mask")):
            self.masks_touched = True  # the masks' set is no longer bake-masks' alone: it keeps what they wrote
        if name == "bake-outline-normals":
            step = self._bake_allowance(action["options"], before)
        elif name == "remove-bake":
            step = self._bake_allowance(None, before)
        elif name in ("bake-masks", "remove-masks"):
            step = self._masks_allowance(action.get("options"), before)
        elif name in NORMAL_STEPS:
            step.allow("NORMAL")
            mesh = action["options"].get("mesh")
            for m in (mesh or [None]):
                self.allowance.allow("NORMAL", mesh=None if m is None else int(m))
            key = normal_key(action)
            if key not in self.layers:
                self.layers.append(key)  # a new instance is the top layer
            elif self.normal_runs.get(key) != action["options"]:
                for above in self.layers[self.layers.index(key) + 1 :]:
                    self.stale.add(above)  # re-applied onto a new start (carried), not recomputed
            self.stale.discard(key)
            self.normal_runs[key] = action["options"]
        elif name == "paint":
            for stroke in action["strokes"]:
                if stroke.get("brush") == "mask":
                    semantic, component = _mask_channel(stroke.get("channel", "color.a"))
                    step.allow(semantic)
                    self.allowance.allow(semantic, None if component is None else {component})
                    self.replaced.pop(semantic, None)  # painted over the bake: what comes back is toonprep's call
                    self.latest_masks.pop(semantic, None)
                    if component == 3:
                        self.widths.add(semantic)
                else:
                    step.allow("NORMAL")
                    self.allowance.allow("NORMAL")
        return step

    def _input_allowance(self) -> oracle.Allowance:
        """What may differ from the input now: the edits so far, the input channel the bakes since the last
        redirect replaced with ``overwrite`` (redirecting or removing the bake must bring the input's data back),
        and the components the bake-masks now in the file wrote (moving or removing it brings the rest back)."""
        allowance = copy.deepcopy(self.allowance)
        for channel in self.overwritten:
            allowance.allow(channel)
        if self.masks is not None:
            allowance.allow(self.masks[0], set(self.masks[1]))
        return allowance

    def _masks_allowance(self, options: dict[str, Any] | None, before: Path) -> oracle.Allowance:
        """What bake-masks (``options``; None: ``remove``) may change: the components its options name, in every
        primitive; moving to another set or removing takes back what the previous bake wrote there (the whole set
        where it created it), which must then be as before that bake, unless paint or an outline bake wrote the
        set since; under an outline bake that took the set, the outline bake's kept set becomes the one before the
        masks (what removing the outline bake must give back)."""
        step = oracle.Allowance()
        channel, components = masks_plan(options) if options is not None else ("", set())
        if channel:
            step.allow(channel, set(components))
            if not any(channel in prim.get("attributes", {}) for mesh in oracle.read_asset(before).json.get(
                    "meshes", []) for prim in mesh.get("primitives", [])):
                self.masks_created.add(channel)
        previous = self.masks
        if previous is not None and previous[0] != channel:
            step.allow(previous[0])  # bake-masks' own set: it goes back to what it was
            if not self.masks_touched and self.masks_before is not None:
                self.due_back.append((previous[0], self.masks_before, None))
            if previous[0] in self.replaced and self.masks_before is not None:
                self.replaced[previous[0]] = self.masks_before  # the outline bake keeps the set before the masks
                self.latest_masks.pop(previous[0], None)  # (without them)
        if channel and channel in self.replaced and channel in self.bake_written:
            # a re-bake into the set the outline bake took after the masks: the set it keeps to put back gets the
            # new masks (the live set shows them: the width in alpha, a component written with overwrite)
            self.latest_pending = (channel, set(components))
            if self.masks_width and not self.masks_touched:
                self.widths.discard(previous[0])  # the alpha goes back to what it was
        if previous is None or previous[0] != channel:
            self.masks_before, self.masks_touched, self.masks_width = (before if channel else None), False, False
        if channel and 3 in components and options.get("outline_width") is not None and (
                options.get("width_channel") or "color:0.a").endswith(".a"):
            self.masks_width = self.masks_width or channel not in self.widths
            self.widths.add(channel)
        self.masks = (channel, set(components) | (previous[1] if previous and previous[0] == channel else set())) \
            if channel else None
        return step

    def _bake_allowance(self, options: dict[str, Any] | None, before: Path) -> oracle.Allowance:
        """What a bake (``options``; None: ``remove``) may change. It writes its channel (an alpha holding a width
        toonprep knows stays, to the encoding's precision, unless ``width`` is given: see ``kept_alpha``), fills
        lower sets and the next free set, generates TANGENT and (where there is none, and no normal edit since)
        NORMAL, and takes back what the previous bake wrote; a channel of the input changes only with
        ``overwrite`` (checked against the input)."""
        kind, channel = bake_channel(options) if options is not None else ("none", "")
        old = oracle.read_asset(before)
        step = oracle.Allowance()
        previous = bake_channel(self.bake) if self.bake is not None else None
        meshes = self.input.json.get("meshes", [])
        for m, mesh in enumerate(old.json.get("meshes", [])):
            for p, prim in enumerate(mesh.get("primitives", [])):
                key = (m, p)
                attributes = prim.get("attributes", {})
                had = meshes[m]["primitives"][p]["attributes"] if m < len(meshes) else {}
                if channel:
                    step.allow(channel, primitive=key)
                    if kind == "color" and channel in self.widths and options.get("width") is None:
                        self.kept_alpha.append((key, channel, _quantum(options)))
                if ("NORMAL" not in attributes and options is not None) or (
                        "NORMAL" not in had and not self.normal_edited):
                    step.allow("NORMAL", primitive=key)
                for semantic in list(attributes) + ["TANGENT"]:
                    if semantic not in had and (semantic == "TANGENT" or re.fullmatch(r"(COLOR|TEXCOORD)_\d+",
                                                                                        semantic)):
                        step.allow(semantic, primitive=key)  # fills, next free sets, generated tangents
                if previous is not None and previous[1] != channel:
                    step.allow(previous[1], primitive=key)  # toonprep's own; the input check wants its data back
        if previous is not None and previous[0] == "color" and previous[1] != channel and previous[1] in (
                self.input_channels):
            self.widths.discard(previous[1])  # the input's channel comes back, with its own alpha
        if kind == "color":
            self.widths.add(channel)
        self.overwritten = {c for c in self.overwritten if c == channel}  # a bake elsewhere gives the rest back
        if options is not None and options.get("overwrite"):
            self.overwritten.add(channel)
        for replaced in [c for c in self.replaced if c != channel]:  # the bake moved away: C must come back
            self.due_back.append((replaced, self.replaced.pop(replaced), self.latest_masks.pop(replaced, None)))
        if channel and channel not in self.replaced and channel not in self.bake_written and any(
                channel in prim.get("attributes", {}) for mesh in old.json.get("meshes", [])
                for prim in mesh.get("primitives", [])):
            self.replaced[channel] = before  # what the bake replaces now (input data, paint, a neutral set)
        self.bake = options
        return step

    @property
    def input_channels(self) -> set[str]:
        return {name for mesh in self.input.json.get("meshes", []) for prim in mesh.get("primitives", [])
                for name in prim.get("attributes", {})}

    # -------------------------------------------------------------------------------------------- checks
    def _check_rerun(self, where: str, action: dict[str, Any], old: oracle.Asset, new: oracle.Asset,
                     runs_before: dict[str, dict[str, Any]], stale_before: set[str]) -> None:
        """A normal step run again with the options of its last run leaves NORMAL as it was (its layer comes out
        the same, and the layers above it are re-applied to the same start), unless a layer below it changed."""
        key = normal_key(action)
        if runs_before.get(key) != action["options"] or key in stale_before:
            return
        last = max(i for i, a in enumerate(self.actions[:-1]) if a["step"] in NORMAL_STEPS and normal_key(a) == key)
        for m, mesh in enumerate(old.json.get("meshes", [])):
            if oracle.is_owned(mesh):
                continue
            for p in range(len(mesh["primitives"])):
                a = oracle.primitive_content(old, m, p)["attributes"].get("NORMAL")
                b = oracle.primitive_content(new, m, p)["attributes"].get("NORMAL")
                if a is not None and not oracle.same(a, b):
                    between = [a2["step"] for a2 in self.actions[last + 1 : -1]]
                    self.problems.append(f"{where}: re-running {key} with the same options changed NORMAL of mesh "
                                         f"{m} primitive {p} (steps in between: {between})")
                    return

    def _check_twice(self, where: str, action: dict[str, Any], before: Path, after: Path, old: oracle.Asset,
                     new: oracle.Asset) -> None:
        """The same step with the same options twice in a row: the second run changes nothing (byte for byte
        when both ran the same way; in content when one ran through the command line)."""
        if len(self.actions) < 2 or action["step"] in ("paint", "save") or self.outcomes[-2] != "ok":
            return
        last = self.actions[-2]
        if last["step"] != action["step"] or last.get("options") != action.get("options"):
            return
        if last.get("via") == action.get("via"):
            if before.read_bytes() != after.read_bytes():
                lines = oracle.compare(old, new) or ["(only the bytes: JSON order, layout or the record)"]
                self.problems.append(f"{where}: running it twice in a row changed the file: {lines[0]}")
        else:
            for line in oracle.compare(old, new)[:3]:
                self.problems.append(f"{where}: the command line and the API gave different results: {line}")

    def _check_restored(self, where: str, channel: str, then: oracle.Asset, now: oracle.Asset,
                        latest: tuple[Path, set[int]] | None = None) -> None:
        """A channel a bake replaced (with overwrite, or one toonprep could reuse) is back as it was before; where
        bake-masks re-baked into it under the bake (``latest``: the snapshot after that, the components it
        wrote), those components are back as that re-bake left them (the latest masks, not the first)."""
        rebaked = oracle.read_asset(latest[0]) if latest is not None else None
        for m, mesh in enumerate(then.json.get("meshes", [])):
            if oracle.is_owned(mesh):
                continue
            for p in range(len(mesh["primitives"])):
                was = oracle.primitive_content(then, m, p)["attributes"].get(channel)
                back = oracle.primitive_content(now, m, p)["attributes"].get(channel)
                if rebaked is not None and was is not None:
                    masks = oracle.primitive_content(rebaked, m, p)["attributes"].get(channel)
                    if masks is not None and masks.shape == was.shape:
                        was = was.copy()
                        for c in latest[1]:
                            was[:, c] = masks[:, c]
                if was is not None and not oracle.same(was, back):
                    state = "is gone" if back is None else f"differs: {oracle.describe(was, back)}"
                    self.problems.append(f"{where}: mesh {m} primitive {p}: {channel}, which the bake had replaced, "
                                         f"did not come back as it was ({state})")

    def _check_masks_gone(self, where: str, now: oracle.Asset) -> None:
        """Once bake-masks and the outline bake are both removed, a COLOR set bake-masks added is gone (unless
        paint painted it, or a higher set keeps it as a neutral set): removing them in either order must not bring
        back a set neither holds any more."""
        for channel in sorted(self.masks_created):
            if channel in self.allowance.attributes:
                continue
            higher = f"COLOR_{int(channel.split('_')[1]) + 1}"
            for m, mesh in enumerate(now.json.get("meshes", [])):
                for p, prim in enumerate(mesh.get("primitives", [])):
                    if channel in prim.get("attributes", {}) and higher not in prim["attributes"]:
                        self.problems.append(f"{where}: mesh {m} primitive {p}: {channel}, which bake-masks "
                                             f"added, is still there with both bakes removed")
        self.masks_created = set()

    def _check_save(self, where: str, action: dict[str, Any], snapshot: Path) -> None:
        path = self.outputs_dir / action["name"]
        saved = oracle.read_asset(path)
        for line in oracle.compare(oracle.read_asset(snapshot), saved):
            self.problems.append(f"{where}: the saved file differs from the document: {line}")
        if path.suffix == ".glb":
            external = sorted(str(f.name) for f in saved.external_files())
            if external:
                self.problems.append(f"{where}: the .glb output needs files beside it: {external}")
        for other, files in self.outputs.items():
            if other == path.resolve():
                continue
            changed = sorted(f.name for f, digest in files.items() if _sha(f) != digest)
            if changed:
                self.problems.append(f"{where}: saving {path.name} changed {changed}, which the earlier output "
                                     f"{other.name} needs")
        self.outputs[path.resolve()] = {f: _sha(f) for f in {path.resolve(), *saved.external_files()}}

    def finish(self, replay: bool = True) -> list[str]:
        """The checks at the end: the validator over every snapshot and output, and a replay from a fresh load."""
        if self.validate:
            import validator

            files = self.snapshots + sorted(self.outputs)
            reports = validator.validate_many([self.original, *files])
            base = reports[self.original]
            for path in files:
                new = validator.new_issues(base, reports[path])
                if new:
                    messages = sorted({f"{i['code']} {i['pointer']}: {i['message']}" for i in reports[path]["issues"]
                                       if i["severity"] <= 1 and any(n.startswith(i["code"] + " ") for n in new)})
                    self.problems.append(f"{path.name}: validator reports new issues {new}: {messages[:3]}")
        if replay and self.actions:
            again = Session(self.original, self.workdir / "replay", validate=False, in_folder=self.in_folder)
            for action in self.actions:
                again.run(action)
            for mine, theirs in zip(self.snapshots, again.snapshots, strict=True):
                if mine.read_bytes() != theirs.read_bytes():
                    self.problems.append(f"replaying the same actions gave different bytes at {mine.name}")
                    break
            for path in sorted(p for p in self.outputs if p.is_file()):
                twin = again.outputs_dir / path.name
                if twin.read_bytes() != path.read_bytes():
                    self.problems.append(f"replaying the same actions gave a different {path.name}")
        return self.problems

    def cleanup(self) -> None:
        shutil.rmtree(self.workdir, ignore_errors=True)


def _quantum(options: dict[str, Any]) -> float:
    """Half a step of the COLOR encoding a bake writes (a kept alpha is re-encoded in it), plus float32 slack."""
    encoding = options.get("encoding") or ("unorm8" if options.get("preset") == "liltoon" or
                                           options.get("target", "").startswith("color") else "float")
    return {"unorm8": 0.5 / 255, "unorm16": 0.5 / 65535}.get(encoding, 0.0) + 1e-7


def _semantics(asset: oracle.Asset) -> set[str]:
    """Every attribute name of the asset's primitives (toonprep's own edge meshes aside)."""
    return {name for mesh in asset.json.get("meshes", []) if not oracle.is_owned(mesh)
            for prim in mesh.get("primitives", []) for name in prim.get("attributes", {})}


def _normals_changed(old: oracle.Asset, new: oracle.Asset) -> bool:
    for m, mesh in enumerate(old.json.get("meshes", [])):
        for p in range(len(mesh["primitives"])):
            if not oracle.same(oracle.primitive_content(old, m, p)["attributes"].get("NORMAL"),
                               oracle.primitive_content(new, m, p)["attributes"].get("NORMAL")):
                return True
    return False


def _mask_channel(text: str) -> tuple[str, int | None]:
    if text.startswith("_"):
        return text, None
    base, _, component = text.partition(".")
    number = 0 if base.lower() == "color" else int(base.split("_")[1])
    return f"COLOR_{number}", "rgba".index(component)


def _sha(path: Path) -> str:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return "missing"


def run_actions(source: Path, workdir: Path, actions: list[dict[str, Any]], validate: bool = True,
                replay: bool = True, in_folder: bool = False) -> Session:
    """A :class:`Session` that ran ``actions`` and its final checks (regression tests call this)."""
    session = Session(source, workdir, validate=validate, in_folder=in_folder)
    for action in actions:
        session.run(action)
    session.finish(replay=replay)
    return session


__all__ = ["Session", "apply_action", "cli_arguments", "edit_instance_field", "run_actions"]
