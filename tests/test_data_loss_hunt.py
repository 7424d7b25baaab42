"""A stateful property test that hunts for data loss on real assets (issue 10 part 5).

The machine (:class:`DataLossHunt`) loads a model of ``../shared/models`` (the built-in demo robot when the corpus
is absent) and runs a random sequence of actions on it: bake-outline-normals with a random preset, target, space,
encoding, width, scope and overwrite; build-adjacency; extract-edges; transfer-normals with a random proxy (analytic
shapes, a smoothed copy, a corpus mesh); edit-normals (unnamed, and named once the step has instances); bakes and
edits also through the command line (``--overwrite``, ``--as NAME``), which must agree with the API; a replayed
paint stroke (normal brushes and mask brushes on COLOR and custom channels); bake-masks with a random shadow offset
and/or outline width, preset or channels, strength and overwrite (few rays), and bake_masks.remove; embed-ramp; the
steps of examples/pipeline.toml; bake_outline_normals.remove; save as .glb or .gltf, optionally reloading the file.
Every
action runs through :class:`hunt_sequence.Session`, which checks after each one, with the independent reader of
:mod:`hunt_oracle`, that nothing toonprep was not asked to write changed (vs the input and vs the state before),
that refusals change nothing, that re-running a normal step is stable and that saves are self-contained; at the end
of each example it runs the Khronos validator over every state (one Node process) and replays the actions on a
fresh load, which must give the same bytes.

Budget: CI runs a fixed, derandomized set of examples (``EXAMPLES`` x up to ``STEPS`` actions, well under a minute
here). ``TOONPREP_HUNT_EXAMPLES=N`` runs N random examples instead (``TOONPREP_HUNT_SEED`` fixes the seed,
``TOONPREP_HUNT_STEPS`` the sequence length), e.g. ``TOONPREP_HUNT_EXAMPLES=500 pytest tests/test_data_loss_hunt.py``.

Known open items of issue 10 that the fixed run would hit are listed in :data:`KNOWN_OPEN`; each has a strict-xfail
regression test in tests/test_data_loss_regressions.py, and the hunt tolerates exactly those problem lines until
the entry is removed (``TOONPREP_HUNT_STRICT=1`` tolerates nothing).
"""

from __future__ import annotations

import collections
import dataclasses
import os
import re
import shutil
import tempfile
from datetime import timedelta
from pathlib import Path

import pytest
import validator
from conftest import CORPUS, MODELS, corpus_params
from hunt_sequence import Session, edit_instance_field, run_actions
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, precondition, rule

from toonprep.steps import bake_outline_normals

EXAMPLES = int(os.environ.get("TOONPREP_HUNT_EXAMPLES", "0") or 0)
STEPS = int(os.environ.get("TOONPREP_HUNT_STEPS", "10"))
RANDOM = EXAMPLES > 0
#: Problem lines of issue-10 items still being fixed (pattern -> regression test); see the module docstring.
KNOWN_OPEN: dict[str, str] = {}  # every finding so far is fixed (bake: generated NORMAL, set contiguity; layers)

pytestmark = pytest.mark.skipif(
    not validator.available() and os.environ.get("TOONPREP_REQUIRE_VALIDATOR") != "1",
    reason="Khronos glTF-Validator not installed (run: npm install --prefix tools/validator)",
)


def _models() -> list[Path]:
    if CORPUS:
        return CORPUS
    from toonprep.demo import demo_document

    folder = Path(tempfile.mkdtemp(prefix="toonprep-hunt-demo-"))
    path = folder / "demo.glb"
    demo_document().save(path)
    return [path]


MODEL_PATHS = _models()
#: Mesh proxies for transfer-normals: corpus files (absolute paths, the same on every replay).
MESH_PROXIES = [str(MODELS / name) for name in ("Box.glb", "Duck.glb") if (MODELS / name).is_file()]

def _example_pipeline() -> list[dict]:
    """The steps of examples/pipeline.toml as actions, with the options the file sets (others at their defaults)."""
    from toonprep.pipeline import load_pipeline

    actions = []
    for name, options in load_pipeline(Path(__file__).parents[1] / "examples" / "pipeline.toml").steps:
        defaults = type(options)()
        chosen = {f.name: getattr(options, f.name) for f in dataclasses.fields(options)
                  if getattr(options, f.name) != getattr(defaults, f.name)}
        actions.append({"step": name, "options": {k: list(v) if isinstance(v, tuple) else v
                                                  for k, v in chosen.items()}})
    return actions


EXAMPLE_PIPELINE = _example_pipeline()
BAKE_FIELDS = {f.name for f in dataclasses.fields(bake_outline_normals.Options)}
TARGETS = ["attribute", "tangent", "color", "color:0", "color:1", "uv:0", "uv:1", "uv:3", "uv:99"]
ENCODINGS = {"attribute": ["float"], "tangent": ["float"], "color": ["unorm8", "unorm16", "float"],
             "uv": ["octahedral", "unorm16"]}
unit_vectors = st.sampled_from([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.6, 0.0, 0.8]])
points = st.sampled_from([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.5, 0.5, 0.5]])


@st.composite
def bake_options(draw: st.DrawFn) -> dict:
    options: dict = {}
    if draw(st.booleans()):
        options["preset"] = draw(st.sampled_from(["liltoon", "unity-uv", "tangent", "threejs"]))
    if "preset" not in options or draw(st.booleans()):
        options["target"] = draw(st.sampled_from(TARGETS))
    kind = (options.get("target") or {"liltoon": "color", "unity-uv": "uv", "tangent": "tangent"}.get(
        options.get("preset", ""), "attribute")).split(":")[0]
    if kind != "tangent" and draw(st.booleans()):
        options["space"] = draw(st.sampled_from(["object", "tangent"]))
    if draw(st.booleans()):
        options["encoding"] = draw(st.sampled_from(ENCODINGS[kind]))
    if kind == "color" and draw(st.booleans()):
        options["width"] = draw(st.sampled_from([0.5, 1.0, "color.r"]))
    if kind == "attribute" and draw(st.booleans()):
        options["name"] = "_OUTLINE"
    for flag in ("fill_sets", "next_free"):  # options that exist once issue 10 item 7 is in
        if flag in BAKE_FIELDS and kind in ("color", "uv") and draw(st.booleans()):
            options[flag] = True
    options["scope"] = draw(st.sampled_from(["mesh", "primitive", "scene"]))
    if draw(st.integers(0, 3)) == 0:
        options["overwrite"] = True
    if draw(st.integers(0, 4)) == 0:
        options.update(weighting=draw(st.sampled_from(["area", "uniform"])), weld_tolerance=1e-4, morph_targets=False)
    return options


@st.composite
def selection(draw: st.DrawFn) -> dict:
    options: dict = {}
    if draw(st.integers(0, 3)) == 0:
        options["mesh"] = ["0"]
    options["mix"] = draw(st.sampled_from(["blend", "copy", "add"]))
    options["factor"] = draw(st.sampled_from([1.0, 0.5]))
    if draw(st.integers(0, 3)) == 0:
        options["keep_sharp"] = True
    if draw(st.integers(0, 4)) == 0:
        options["mask"] = draw(st.sampled_from(["color.r", "color.a", "_MASK", "joint:torso_joint_1",
                                                "joint:b_Spine01_02", "joint:Skeleton_torso_joint_1"]))
        options["falloff"] = draw(st.sampled_from([0.0, 0.05]))
    return options


@st.composite
def edit_options(draw: st.DrawFn) -> dict:
    operation = draw(st.sampled_from(["radial", "directional", "align", "flatten", "smooth", "reset"]))
    options = {"operation": operation, **draw(selection())}
    if operation == "directional":
        options["target"] = draw(points)
    if operation in ("align", "flatten"):
        options["axis"] = draw(unit_vectors)
    if operation == "smooth":
        options["iterations"] = draw(st.integers(1, 4))
    instance = edit_instance_field()
    if instance is not None:
        name = draw(st.sampled_from([None, "a", "b"]))
        if name is not None:
            options[instance] = name
    return options


@st.composite
def transfer_options(draw: st.DrawFn) -> dict:
    proxy = draw(st.sampled_from(["sphere", "ellipsoid", "capsule", "cylinder", "plane", "box", "smoothed:5",
                                  *[f"mesh:{p}" for p in MESH_PROXIES]]))
    mapping = draw(st.sampled_from(["nearest-interpolated", "projected", "nearest-vertex"]))
    options = {"proxy": proxy, "mapping": mapping, **draw(selection())}
    if not proxy.startswith(("mesh:", "smoothed")) and draw(st.booleans()):
        options["fit"] = True
    return options


@st.composite
def strokes(draw: st.DrawFn) -> list:
    out = []
    for _ in range(draw(st.integers(1, 2))):
        brush = draw(st.sampled_from(["toward", "smooth", "flatten", "reset", "mask"]))
        stroke = {"brush": brush, "at": draw(st.lists(st.sampled_from([0.0, 0.13, 0.5, 0.77]), min_size=1,
                                                      max_size=3)),
                  "radius": draw(st.sampled_from([1.0, 4.0, 20.0])), "strength": draw(st.sampled_from([0.5, 1.0]))}
        if brush == "toward":
            stroke["direction"] = draw(unit_vectors)
        if brush == "mask":
            stroke["channel"] = draw(st.sampled_from(["color.a", "color.r", "_MASK", "color_1.g"]))
            stroke["value"] = draw(st.sampled_from([0.0, 0.25]))
        if draw(st.booleans()):
            stroke["keep_sharp"] = True
        out.append(stroke)
    return out


@st.composite
def masks_options(draw: st.DrawFn) -> dict:
    """bake-masks: an AO offset and/or a width (curvature, thickness, ao), where the guilty-gear preset, the
    default or explicit channels put them (COLOR_0 r/a, COLOR_0 g/b, COLOR_1 r/a), few rays (speed)."""
    which = draw(st.sampled_from(["offset", "width", "both"]))
    options: dict = {"rays": 8}
    if which != "width":
        options["shadow_offset"] = "ao"
    if which != "offset":
        options["outline_width"] = draw(st.sampled_from(["curvature", "thickness", "ao"]))
    place = draw(st.sampled_from(["preset", "default", "gb", "set1"]))
    if place == "preset":
        options["preset"] = "guilty-gear"
    elif place == "gb":
        options.update(offset_channel="color:0.g", width_channel="color:0.b")
    elif place == "set1":
        options.update(offset_channel="color:1.r", width_channel="color:1.a")
    if draw(st.booleans()):
        options["offset_strength"] = 0.5
    if draw(st.integers(0, 3)) == 0:
        options["overwrite"] = True
    return options


class DataLossHunt(RuleBasedStateMachine):
    """Random edit sessions on one real model; every check lives in :class:`hunt_sequence.Session`."""

    session: Session | None = None
    tainted = False

    @initialize(model=st.sampled_from(MODEL_PATHS))
    def load_model(self, model: Path) -> None:
        self.session = Session(model, Path(tempfile.mkdtemp(prefix="toonprep-hunt-")), in_folder=True)

    def _run(self, action: dict) -> None:
        self.session.run(action)
        self._raise_problems()

    def _raise_problems(self) -> None:
        """Fail on the first problem that is not a known open one; after a known one the session no longer
        matches the hunt's model, so the rest of the example only runs (a crash still fails)."""
        for problem in self.session.problems:
            if _known(problem):
                self.tainted = True
                return
            assert self.tainted, "\n".join([f"model {self.session.source.name}", *self.session.problems])

    @rule(options=bake_options(), cli=st.booleans())
    def bake_outline_normals(self, options: dict, cli: bool) -> None:
        self._run({"step": "bake-outline-normals", "options": options, **({"via": "cli"} if cli else {})})

    @precondition(lambda self: hasattr(bake_outline_normals, "remove"))
    @rule()
    def remove_bake(self) -> None:
        """Undo the bakes (bake_outline_normals.remove): replaced channels must come back."""
        self._run({"step": "remove-bake"})

    @rule(options=masks_options())
    def bake_masks(self, options: dict) -> None:
        self._run({"step": "bake-masks", "options": options})

    @rule()
    def remove_masks(self) -> None:
        """Undo bake-masks (bake_masks.remove): the sets it wrote come back, the outline bake keeps its own."""
        self._run({"step": "remove-masks"})

    @rule(border=st.sampled_from(["opposite", "repeat"]), tolerance=st.sampled_from([0.0, 1e-4]))
    def build_adjacency(self, border: str, tolerance: float) -> None:
        self._run({"step": "build-adjacency", "options": {"border": border, "weld_tolerance": tolerance}})

    @rule(types=st.sampled_from([["crease", "border", "material"], ["seam"], ["crease", "non_manifold"]]),
          angle=st.sampled_from([30.0, 60.0, 89.0]))
    def extract_edges(self, types: list, angle: float) -> None:
        self._run({"step": "extract-edges", "options": {"types": types, "crease_angle": angle}})

    @rule(options=transfer_options())
    def transfer_normals(self, options: dict) -> None:
        self._run({"step": "transfer-normals", "options": options})

    @rule(options=edit_options(), cli=st.booleans())
    def edit_normals(self, options: dict, cli: bool) -> None:
        self._run({"step": "edit-normals", "options": options, **({"via": "cli"} if cli else {})})

    @precondition(lambda self: self.session is not None and self.session.normal_runs)
    @rule(data=st.data())
    def rerun_normal_step(self, data: st.DataObject) -> None:
        """Run a normal step again with the options of its last run (the rerun invariant's trigger)."""
        keys = sorted(self.session.normal_runs)
        key = data.draw(st.sampled_from(keys))
        self._run({"step": key.split("#")[0], "options": self.session.normal_runs[key],
                   **({"via": "cli"} if key.startswith("edit") and data.draw(st.booleans()) else {})})

    @rule(stroke_list=strokes())
    def paint(self, stroke_list: list) -> None:
        self._run({"step": "paint", "strokes": stroke_list})

    @rule(material=st.sampled_from(["0", "1"]), preset=st.sampled_from(["two-tone", "tf2-lightwarp"]))
    def embed_ramp(self, material: str, preset: str) -> None:
        self._run({"step": "embed-ramp", "options": {"material": material, "ramp": {"preset": preset}}})

    @rule()
    def example_pipeline(self) -> None:
        """The steps of examples/pipeline.toml, each as an action (it must not wipe real vertex colours)."""
        for action in EXAMPLE_PIPELINE:
            self._run(action)

    @rule(name=st.sampled_from(["a", "b", "input"]), suffix=st.sampled_from([".glb", ".gltf"]), reload=st.booleans())
    def save(self, name: str, suffix: str, reload: bool) -> None:
        """Save beside the input (a copy in the session's folder): as a.*, b.*, or over the input's own name."""
        stem = self.session.source.stem if name == "input" else name
        self._run({"step": "save", "name": stem + suffix, "reload": reload})

    def teardown(self) -> None:
        if self.session is None:
            return
        STATS["examples"] += 1
        STATS["actions"] += len(self.session.actions)
        STATS["refused"] += sum(o != "ok" for o in self.session.outcomes)
        for action, outcome in zip(self.session.actions, self.session.outcomes, strict=True):
            STATS["steps"][action["step"]][outcome == "ok"] += 1
        STATS["models"].add(self.session.source.name)
        try:
            self.session.finish()
            self._raise_problems()
        finally:
            self.session.cleanup()


STATS: dict = {"examples": 0, "actions": 0, "refused": 0, "models": set(),
               "steps": collections.defaultdict(lambda: [0, 0])}  # step -> [refused, ok]


def _known(problem: str) -> bool:
    if os.environ.get("TOONPREP_HUNT_STRICT") == "1":
        return False
    return any(re.search(pattern, problem) for pattern in KNOWN_OPEN)


DataLossHunt.TestCase.settings = settings(
    max_examples=EXAMPLES or 60,
    stateful_step_count=STEPS,
    deadline=timedelta(seconds=60),
    derandomize=not RANDOM,
    database=None,
    print_blob=RANDOM,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large],
)
if RANDOM and os.environ.get("TOONPREP_HUNT_SEED"):
    from hypothesis import seed

    DataLossHunt.TestCase = seed(int(os.environ["TOONPREP_HUNT_SEED"]))(DataLossHunt.TestCase)

TestDataLossHunt = DataLossHunt.TestCase


def teardown_module() -> None:
    """Say how much was hunted (shown with ``pytest -s``; shrinking and replays count as examples too)."""
    import sys

    print(f"\ndata-loss hunt: {STATS['examples']} examples, {STATS['actions']} actions "
          f"({STATS['refused']} refused), {len(STATS['models'])} models", file=sys.stderr)
    counts = sorted(STATS["steps"].items())
    print("  " + ", ".join(f"{name} {ok} ok/{refused} refused" for name, (refused, ok) in counts), file=sys.stderr)
    if not CORPUS and MODEL_PATHS:
        shutil.rmtree(MODEL_PATHS[0].parent, ignore_errors=True)


# ------------------------------------------------------------------------------------------- the oracle can fail
def _damaged(asset, kind: str):
    """A copy of ``asset`` with one kind of damage the oracle must report (returns the copy and the words)."""
    import copy as _copy

    import numpy as np

    gltf = _copy.deepcopy(asset.json)
    buffers = list(asset.buffers)
    prim = gltf["meshes"][0]["primitives"][0]
    if kind == "attribute value":
        accessor = gltf["accessors"][prim["attributes"]["NORMAL"]]
        view = gltf["bufferViews"][accessor["bufferView"]]
        at = view.get("byteOffset", 0) + accessor.get("byteOffset", 0) + 4 * 3 * 5  # vertex 5, x
        data = bytearray(buffers[view["buffer"]])
        data[at : at + 4] = np.float32(np.frombuffer(bytes(data[at : at + 4]), "<f4")[0] + 0.5).tobytes()
        buffers[view["buffer"]] = bytes(data)
        return gltf, buffers, "NORMAL changed"
    if kind == "attribute lost":
        del prim["attributes"]["TEXCOORD_0"]
        return gltf, buffers, "TEXCOORD_0 is gone"
    if kind == "indices":
        accessor = gltf["accessors"][prim["indices"]]
        gltf["accessors"][prim["indices"]] = dict(accessor, count=accessor["count"] - 3)  # one triangle less
        return gltf, buffers, "indices changed"
    if kind == "material":
        gltf["materials"][0].setdefault("pbrMetallicRoughness", {})["metallicFactor"] = 0.5
        return gltf, buffers, "material 0 changed"
    if kind == "node extras":
        gltf["nodes"][0]["extras"] = {"studio": "kept"}
        return gltf, buffers, "node 0 changed"
    if kind == "morph target":
        del prim["targets"][0]["POSITION"]
        return gltf, buffers, "morph target 0 lost POSITION"
    if kind == "accessor name":
        gltf["accessors"][prim["targets"][0]["POSITION"]].pop("name")  # "thin"
        return gltf, buffers, "POSITION (morph target 0) accessor's name/extras/extensions changed"
    if kind == "animation":
        gltf["animations"][0]["samplers"][0]["interpolation"] = "STEP"
        return gltf, buffers, "interpolation changed"
    raise AssertionError(kind)


@pytest.mark.parametrize(("name", "kind"), [
    ("BoxTextured.glb", "attribute value"), ("BoxTextured.glb", "attribute lost"), ("Duck.glb", "indices"),
    ("Duck.glb", "material"), ("Fox.glb", "node extras"), ("AnimatedMorphCube.glb", "morph target"),
    ("BoxAnimated.glb", "animation"), ("DamagedHelmet.glb", "attribute value"),
    ("AnimatedMorphCube.glb", "accessor name"),
])
def test_the_oracle_reports_damage(models_dir, name, kind):
    """The hunt's oracle is only worth something if it fails: each damage to a toonprep output is reported, and
    the untouched output compares clean."""
    import hunt_oracle

    source = hunt_oracle.read_asset(models_dir / name)
    assert hunt_oracle.compare(source, source) == []
    gltf, buffers, words = _damaged(source, kind)
    found = hunt_oracle.compare(source, hunt_oracle.Asset(source.path, gltf, buffers))
    assert any(words in line for line in found), found
    allowed = hunt_oracle.Allowance()
    allowed.allow("NORMAL")
    if kind == "attribute value":  # an allowance lets exactly that channel change
        assert hunt_oracle.compare(source, hunt_oracle.Asset(source.path, gltf, buffers), allowed) == []


# ------------------------------------------------------------------------------------------- every model, once
def full_session(name: str) -> list[dict]:
    """One of every action kind, in an order that makes them meet (what the hunt draws at random)."""
    edit = {"operation": "align", "axis": [0.0, 1.0, 0.0], "factor": 0.5}
    instance = edit_instance_field()
    return [
        *EXAMPLE_PIPELINE,
        {"step": "paint", "strokes": [{"brush": "mask", "at": [0.5], "radius": 4.0, "strength": 1.0,
                                       "channel": "color.a", "value": 0.25},
                                      {"brush": "toward", "at": [0.13], "radius": 4.0, "strength": 1.0,
                                       "direction": [0.0, 1.0, 0.0]}]},
        {"step": "edit-normals", "options": {**edit, **({instance: "a"} if instance else {})}, "via": "cli"},
        {"step": "transfer-normals", "options": {"proxy": "smoothed:5"}},
        {"step": "bake-outline-normals", "options": {"preset": "unity-uv"}},
        {"step": "embed-ramp", "options": {"material": "0"}},
        {"step": "save", "name": f"{Path(name).stem}.gltf", "reload": True},
        {"step": "edit-normals", "options": {**edit, **({instance: "a"} if instance else {})}},
        {"step": "bake-outline-normals", "options": {"preset": "tangent", "overwrite": True}},
        {"step": "remove-bake"},
        {"step": "save", "name": "a.glb", "reload": True},
    ]


@pytest.mark.parametrize("model", corpus_params())
def test_every_model_survives_a_full_session(model, tmp_path):
    """Every corpus model through one of each action kind, with every check of the hunt (the random hunt
    reaches only some models per run)."""
    session = run_actions(model, tmp_path / "session", full_session(model.name), in_folder=True)
    assert not session.problems, "\n".join([*map(str, session.outcomes), *session.problems])


# ------------------------------------------------------------------------------------------- masks meet the outline
def masks_session() -> list[dict]:
    """bake-masks and bake-outline-normals on one COLOR set, in both orders, with paint, removes and re-bakes in
    between: every check of the hunt (the random hunt meets these only now and then)."""
    both = {"shadow_offset": "ao", "outline_width": "curvature", "preset": "guilty-gear", "rays": 8}
    width = {"outline_width": "thickness", "rays": 8}
    liltoon = {"preset": "liltoon"}
    return [
        {"step": "bake-masks", "options": both},
        {"step": "bake-masks", "options": both},  # twice: byte for byte
        {"step": "bake-outline-normals", "options": liltoon},  # keeps the width, supersedes the offset
        {"step": "bake-masks", "options": both},  # refused: the offset would go into the outline normal
        {"step": "bake-masks", "options": width},  # the width alone shares the alpha
        {"step": "remove-masks"},  # under the outline bake: it now keeps the set as it was before the masks
        {"step": "remove-bake"},  # so the set the masks added is gone
        {"step": "bake-masks", "options": both},
        {"step": "bake-outline-normals", "options": liltoon},
        {"step": "paint", "strokes": [{"brush": "mask", "at": [0.5], "radius": 4.0, "strength": 1.0,
                                       "channel": "color.a", "value": 0.25}]},
        {"step": "bake-outline-normals", "options": liltoon},
        {"step": "remove-masks"},
        {"step": "remove-bake"},
        {"step": "bake-outline-normals", "options": liltoon},
        {"step": "bake-masks", "options": {**width, "offset_channel": "color:1.r", "width_channel": "color:1.a"}},
        {"step": "bake-masks", "options": width},  # moves back to COLOR_0: COLOR_1 goes as it came
        {"step": "save", "name": "a.gltf", "reload": True},
        {"step": "remove-bake"},
        {"step": "bake-masks", "options": {**both, "overwrite": True}},
        {"step": "remove-masks"},
        {"step": "save", "name": "b.glb", "reload": True},
    ]


@pytest.mark.parametrize("name", ["LeePerrySmith.glb", "BoxVertexColors.glb", "Fox.glb"])
def test_masks_and_outline_bakes_share_a_set_without_loss(models_dir, name, tmp_path):
    session = run_actions(models_dir / name, tmp_path / "session", masks_session(), in_folder=True)
    assert not session.problems, "\n".join([*map(str, session.outcomes), *session.problems])
    if name != "BoxVertexColors.glb":  # (its real colours refuse the masks without --overwrite)
        assert [o == "ok" for o in session.outcomes[:7]] == [True] * 3 + [False] + [True] * 3, session.outcomes
        assert "outline normal" in session.outcomes[3]
    else:
        assert session.outcomes[-3] == "ok"  # the masks over real colours with --overwrite, then removed
