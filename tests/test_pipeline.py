"""Pipeline files: checked before any file is touched; a failing file is reported and nothing written for it."""

from __future__ import annotations

import json

import pytest

from toonprep.demo import demo_document
from toonprep.errors import ToonprepError
from toonprep.gltf import load
from toonprep.pipeline import load_pipeline, run_pipeline
from toonprep_cli.main import main


def _pipeline(tmp_path, text):
    path = tmp_path / "p.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[[step]]\nname = "bake-outline-normalz"\n', "unknown step 'bake-outline-normalz'"),
        ('[[step]]\nname = "bake-outline-normals"\ntargett = "color"\n', "has no option 'targett'"),
        ('[[step]]\nname = "build-adjacency"\nweld_tolerance = "big"\n', "must be float"),
        ("[pipeline]\n", "no [[step]] tables"),
        ('[[step]]\nname = "build-adjacency"\n[extra]\n', "unknown table"),
        ('[[step]\nname = "x"\n', "not valid TOML"),
    ],
)
def test_bad_pipeline_files_are_refused(tmp_path, text, message):
    with pytest.raises(ToonprepError, match=message.replace("[", r"\[")):
        load_pipeline(_pipeline(tmp_path, text))


def test_a_failing_file_is_reported_and_skipped(tmp_path, capsys):
    assets = tmp_path / "assets"
    assets.mkdir()
    demo_document().save(assets / "good.glb")
    (assets / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00\xff\x00\x00\x00")
    path = _pipeline(tmp_path, '[[step]]\nname = "bake-outline-normals"\n[[step]]\nname = "build-adjacency"\n')
    status = main(["run", str(path), str(assets), "-o", str(tmp_path / "build"), "--json"])
    captured = capsys.readouterr()
    assert status == 2
    summary = json.loads(captured.out)
    assert summary["written"] == 1 and summary["failed"] == 1
    assert sorted(p.name for p in (tmp_path / "build").glob("*.glb")) == ["good.glb"]
    assert "broken.glb: truncated GLB" in captured.err
    assert main(["run", str(path), str(assets), "-o", str(tmp_path / "build2"), "--keep-going", "-q"]) == 0


def test_steps_apply_in_order_and_options_reach_the_step(tmp_path):
    demo_document().save(tmp_path / "robot.glb")
    path = _pipeline(tmp_path, '[[step]]\nname = "bake-outline-normals"\ntarget = "uv:1"\n')
    results = run_pipeline(load_pipeline(path), [tmp_path / "robot.glb"], tmp_path / "out")
    assert "error" not in results[0]
    prim = load(tmp_path / "out" / "robot.glb").primitives()[0]
    assert "TEXCOORD_1" in prim.attributes and "_OUTLINE_NORMAL" not in prim.attributes
