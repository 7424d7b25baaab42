"""toonprep view --web: the served page in headless chromium (the model loads, every control changes the picture
the way it should, drag-and-drop compare, no console errors), --export, and bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import browser
import numpy as np
import pytest

from toonprep.geometry.shapes import closed_cylinder, split_box, split_flat
from toonprep.gltf import load
from toonprep.gltf.build import add_material, add_mesh, new_document
from toonprep.steps import options_from_dict, step_module

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT.parent / "shared" / "models"
VIEWPORT = (900, 600)
CLI = [sys.executable, "-m", "toonprep_cli.main", "view"]


def shapes(path: Path, baked: bool = True) -> Path:
    """A hard-edged box and prism (split normals) away from the origin (the page centres it), baked with
    bake-outline-normals unless ``baked`` is False."""
    doc = new_document("view tests")
    material = add_material(doc, "Clay", (0.8, 0.45, 0.3, 1.0))
    p, n, _, t = split_box((1.0, 0.8, 0.8))
    add_mesh(doc, "Box", {"POSITION": p, "NORMAL": n}, t, material=material, translation=(4.3, 3, 0))
    positions, triangles = closed_cylinder(0.45, 1.0, segments=6)
    p, n, _, t = split_flat(positions, triangles)
    add_mesh(doc, "Prism", {"POSITION": p, "NORMAL": n}, t, material=material, translation=(5.7, 2.5, 0))
    if baked:
        step_module("bake-outline-normals").apply(doc, options_from_dict("bake-outline-normals", {}))
    doc.save(path)
    return path


def corpus_baked(name: str, out: Path, target_names: list[str] | None = None) -> Path:
    source = MODELS / name
    if not source.is_file():
        pytest.skip(f"real model corpus not found at {MODELS}")
    doc = load(source)
    step_module("bake-outline-normals").apply(doc, options_from_dict("bake-outline-normals", {}))
    if target_names:
        doc.json["meshes"][0].setdefault("extras", {})["targetNames"] = target_names
    doc.save(out)
    return out


class Viewer:
    """``toonprep view --web MODEL --no-open`` as a child process; ``url`` from its first line."""

    def __init__(self, model: Path, *extra: str):
        self.proc = subprocess.Popen([*CLI, "--web", str(model), "--no-open", *extra], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, cwd=ROOT)
        line = self.proc.stdout.readline()
        if "http://127.0.0.1:" not in line:
            self.proc.kill()
            pytest.fail(f"view --web printed {line!r}; stderr: {self.proc.stderr.read()}")
        self.line = line
        self.url = line.split(" at ")[1].split()[0]

    def stop(self) -> int:
        """Ctrl+C, as a user stops it; the exit status."""
        self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=20)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()


def changed(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels that differ."""
    return float(np.mean(np.any(a != b, axis=-1)))


def dark(image: np.ndarray) -> int:
    """Outline-coloured pixels (#120e17 and its antialiased neighbours)."""
    return int((image.astype(int).sum(axis=-1) < 120).sum())


def shot(name: str, *changes: dict) -> list[dict]:
    """Apply ``changes`` (fill actions), render, screenshot the canvas as NAME.png."""
    return [*changes, {"eval": "viewer.renderNow()"}, {"screenshot": f"{name}.png", "selector": "#view"}]


def test_served_page_controls_change_the_picture(tmp_path):
    browser.require()
    model = shapes(tmp_path / "shapes.toon.glb")
    other = shapes(tmp_path / "other.glb", baked=False)
    viewer = Viewer(model)
    try:
        actions = [{"wait": "window.viewer && window.viewer.ready === true"},
                   {"eval": "viewer.status", "name": "status"},
                   *shot("default"),
                   *shot("bands", {"fill": "#bands", "value": 6}), {"fill": "#bands", "value": 3},
                   *shot("ambient", {"fill": "#ambient", "value": 1}), {"fill": "#ambient", "value": 0.12},
                   *shot("wide", {"fill": "#outline-width", "value": 9}),
                   *shot("normal", {"fill": "#outline-source", "value": "normal"}),
                   {"fill": "#outline-source", "value": "auto"}, {"fill": "#outline-width", "value": 3},
                   *shot("rim", {"fill": "#rim", "value": True}, {"fill": "#rim-strength", "value": 1}),
                   {"fill": "#rim", "value": False},
                   # The light mirrored about the top face's normal: the half vector lies along it.
                   *shot("speclight", {"fill": "#light-az", "value": -150}, {"fill": "#light-el", "value": 20}),
                   *shot("spec", {"fill": "#spec", "value": True}),
                   {"fill": "#spec", "value": False}, {"fill": "#light-el", "value": 48},
                   *shot("light", {"fill": "#light-az", "value": -120}), {"fill": "#light-az", "value": 36},
                   *shot("world", {"fill": "#outline-units", "value": "world"},
                         {"fill": "#outline-width", "value": 12}),
                   {"fill": "#outline-units", "value": "pixels"}, {"fill": "#outline-width", "value": 3},
                   *shot("again"),
                   {"drag": [300, 300, 420, 330]}, *shot("orbit"),
                   {"drop": "#viewport", "files": [str(other)]},
                   {"wait": "viewer.models.length === 2"},
                   {"eval": "viewer.status", "name": "compare_status"},
                   *shot("compare"),
                   {"eval": "document.getElementById('animation-set').hidden", "name": "no_animation"}]
        result = browser.run(viewer.url, actions, out_dir=tmp_path / "shots", viewport=VIEWPORT)
    finally:
        status = viewer.stop()
    assert status == 0, viewer.proc.stderr.read()
    assert result.console_errors == [], result.console_errors
    assert not result.failed and not result.blocked, (result.failed, result.blocked)
    assert result.results["status"] == "shapes.toon.glb: 2 mesh(es), baked outline normals on 2"
    img = {k.removesuffix(".png"): browser.load_png(v) for k, v in result.screenshots.items()}
    base = img["default"]
    assert (np.abs(base.astype(int) - 255).max(axis=-1) > 30).mean() > 0.05, "the model is not in the picture"
    ys, xs = np.nonzero(np.any(base != 255, axis=-1))
    h, w = base.shape[:2]
    assert abs(xs.mean() - w / 2) < 0.1 * w and abs(ys.mean() - h / 2) < 0.1 * h, "the model is not centred"
    assert changed(img["again"], base) == 0  # back to the same settings: the same picture
    for name in ("bands", "ambient", "wide", "normal", "rim", "light", "world", "orbit", "compare"):
        assert changed(img[name], base) > 0.002, name
    assert changed(img["spec"], img["speclight"]) > 0.01
    drawn = np.any(base != 255, axis=-1)
    assert img["spec"][drawn].mean() > img["speclight"][drawn].mean() + 1  # the highlight adds light
    assert img["ambient"][drawn].mean() > base[drawn].mean() + 3  # a higher floor brightens the shadowed faces
    assert img["rim"][drawn].mean() > base[drawn].mean() + 1      # the rim adds light
    assert dark(img["wide"]) > 1.5 * dark(base)      # a wider outline
    assert dark(img["world"]) > dark(base)
    assert "other.glb: 2 mesh(es), baked outline normals on 0" in result.results["compare_status"]
    assert any("no baked outline normal" in w for w in result.console_warnings)  # the compared model's fallback
    assert result.results["no_animation"] is True


def test_animation_and_morph_controls(tmp_path):
    browser.require()
    fox = corpus_baked("Fox.glb", tmp_path / "fox.toon.glb")
    cube = corpus_baked("AnimatedMorphCube.glb", tmp_path / "cube.toon.glb", target_names=["thin", "angle"])
    shots: dict[str, np.ndarray] = {}
    results = {}
    for model, actions in (
        (fox, [*shot("bind"),
               *shot("run", {"fill": "#animation", "value": "Run"}, {"fill": "#time", "value": 0.4}),
               *shot("run2", {"fill": "#time", "value": 0.8}),
               {"eval": "document.getElementById('time').max", "name": "duration"},
               {"fill": "#time", "value": 0}, {"fill": "#play", "value": True}, {"sleep_ms": 600},
               {"eval": "Number(document.getElementById('time').value)", "name": "played"},
               {"fill": "#play", "value": False},
               *shot("bind-again", {"fill": "#animation", "value": ""})]),
        (cube, [*shot("rest"),
                {"eval": "[...document.querySelectorAll('#morphs input')].map((i) => i.dataset.morph)",
                 "name": "morphs"},
                *shot("morphed", {"fill": "#morphs input", "value": 1}),  # the first target
                *shot("morphed-normal", {"fill": "#outline-source", "value": "normal"})]),
    ):
        viewer = Viewer(model)
        try:
            result = browser.run(viewer.url, [{"wait": "window.viewer && window.viewer.ready === true"}, *actions],
                                 out_dir=tmp_path / model.stem, viewport=VIEWPORT)
        finally:
            assert viewer.stop() == 0
        assert result.console_errors == [], result.console_errors
        shots.update({k.removesuffix(".png"): browser.load_png(v) for k, v in result.screenshots.items()})
        results.update(result.results)
    assert changed(shots["run"], shots["bind"]) > 0.005
    assert changed(shots["run2"], shots["run"]) > 0.005
    assert changed(shots["bind-again"], shots["bind"]) == 0  # back to the file's node transforms
    assert abs(float(results["duration"]) - 1.1583) < 0.01
    assert 0.05 < results["played"] < 1.1583  # play advanced the scrubber from 0
    assert results["morphs"] == ["thin", "angle"]  # the mesh's extras.targetNames (kept by the plugin)
    assert changed(shots["morphed"], shots["rest"]) > 0.01
    assert changed(shots["morphed-normal"], shots["morphed"]) > 0.0005


def test_export_writes_a_static_site_that_loads(tmp_path):
    browser.require()
    model = shapes(tmp_path / "shapes.toon.glb")
    out = tmp_path / "review"
    done = subprocess.run([*CLI, "--web", str(model), "--export", str(out)], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    names = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert {"index.html", "viewer.js", "viewer.css", "toonprep-three.js", "model.glb", "config.json",
            "three/build/three.module.js", "three/build/three.core.js", "three/examples/jsm/loaders/GLTFLoader.js",
            "three/examples/jsm/utils/BufferGeometryUtils.js", "three/examples/jsm/controls/OrbitControls.js"} <= names
    assert json.loads((out / "config.json").read_text()) == {"model": "model.glb", "name": "shapes.toon.glb"}
    assert load(out / "model.glb").json["meshes"] == load(model).json["meshes"]
    import validator

    assert validator.problems(validator.validate(out / "model.glb")) == {}
    with browser.serve(out) as base:  # any static server will do; here the tests' own
        result = browser.run(base + "index.html", [{"wait": "window.viewer && window.viewer.ready === true"},
                                                   {"eval": "viewer.status", "name": "status"}],
                             out_dir=tmp_path / "shots", viewport=VIEWPORT)
    assert result.console_errors == [] and not result.failed
    assert result.results["status"] == "shapes.toon.glb: 2 mesh(es), baked outline normals on 2"

    before = sorted(names)
    again = subprocess.run([*CLI, "--web", str(model), "--export", str(out)], capture_output=True, text=True,
                           cwd=ROOT, timeout=120)
    assert again.returncode == 2
    assert again.stderr.strip().splitlines() == [f"toonprep: error: --export {str(out)!r} exists and is not an "
                                                 "empty folder"]
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == before


@pytest.mark.parametrize("args, message", [
    (["MODEL"], "--no-open go(es) with --web"),  # the desktop window refuses the page's options
    (["--web", "missing.glb"], "cannot read 'missing.glb'"),
    (["--web", "NOTGLTF"], "is not a glTF file"),
    (["--web", "MODEL", "--three", "EMPTY"], "is not a three.js package folder"),
    (["--web", "MODEL", "--port", "70000"], "--port must be 0..65535"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, args, message):
    model = shapes(tmp_path / "m.glb", baked=False)
    (tmp_path / "bad.glb").write_text("hello")
    (tmp_path / "empty").mkdir()
    table = {"MODEL": str(model), "NOTGLTF": str(tmp_path / "bad.glb"), "EMPTY": str(tmp_path / "empty")}
    done = subprocess.run([*CLI, *[table.get(a, a) for a in args], "--no-open"], capture_output=True, text=True,
                          cwd=tmp_path, timeout=60, env={**os.environ, "TOONPREP_THREE": ""})
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("toonprep: error: ") and message in lines[0], lines
    assert done.stdout == ""


def test_missing_three_is_a_clear_error(tmp_path, monkeypatch):
    """Without any three.js the error says how to get it (no page that cannot load)."""
    from toonprep.errors import ToonprepError
    from toonprep.web import server

    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(server.THREE_ENV, raising=False)
    monkeypatch.setattr(server, "_module_dir", lambda: tmp_path)
    monkeypatch.setattr(server, "__file__", str(tmp_path / "a" / "b" / "server.py"))
    with pytest.raises(ToonprepError, match="three.js not found: run 'npm install three'"):
        server.find_three()


@pytest.mark.parametrize("name", ["MorphPrimitivesTest/MorphPrimitivesTest.gltf", "SuzanneDraco.glb"])
def test_external_files_and_compression_need_nothing_in_the_page(tmp_path, name):
    """A .gltf with a separate .bin and texture, and a Draco-compressed GLB: the page gets one plain GLB."""
    browser.require()
    source = MODELS / name
    if not source.is_file():
        pytest.skip(f"real model corpus not found at {MODELS}")
    viewer = Viewer(source)
    try:
        result = browser.run(viewer.url, [{"wait": "window.viewer && window.viewer.ready === true"},
                                          {"eval": "viewer.status", "name": "status"}, *shot("model")],
                             out_dir=tmp_path, viewport=VIEWPORT)
    finally:
        assert viewer.stop() == 0
    assert result.console_errors == [] and not result.failed, (result.console_errors, result.failed)
    meshes = {"MorphPrimitivesTest/MorphPrimitivesTest.gltf": 2, "SuzanneDraco.glb": 1}[name]
    assert result.results["status"].startswith(f"{Path(name).name}: {meshes} mesh(es)"), result.results["status"]
    image = browser.load_png(result.screenshots["model.png"])
    assert np.mean(np.any(image != 255, axis=-1)) > 0.02


def test_exported_folder_gets_the_usual_permissions(tmp_path):
    """A web server running as another user must be able to read the site (mkdtemp alone gives 0700)."""
    import os

    from toonprep.web.server import export

    umask = os.umask(0o022)
    try:
        export({"index.html": lambda: b"<html></html>"}, tmp_path / "new")
        (tmp_path / "mine").mkdir(mode=0o750)
        (tmp_path / "mine").chmod(0o750)
        export({"index.html": lambda: b"<html></html>"}, tmp_path / "mine")
    finally:
        os.umask(umask)
    assert (tmp_path / "new").stat().st_mode & 0o777 == 0o755
    assert (tmp_path / "mine").stat().st_mode & 0o777 == 0o750
    assert (tmp_path / "new" / "index.html").stat().st_mode & 0o777 == 0o644
