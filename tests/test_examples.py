"""Every example in examples/ runs, and what it writes validates."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import validator

from toonprep.demo import demo_document
from toonprep.gltf import load

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(args, cwd):
    result = subprocess.run([sys.executable, *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_bake_for_engine(tmp_path):
    out = _run([EXAMPLES / "bake_for_engine.py", "-o", "baked.glb"], tmp_path)
    assert "n = COLOR.rgb * 2 - 1" in out
    report = validator.validate(tmp_path / "baked.glb")
    assert validator.problems(report) == {}
    assert all(
        "COLOR_0" in p.attributes and "TANGENT" in p.attributes for p in load(tmp_path / "baked.glb").primitives()
    )


def test_guilty_gear_face(tmp_path):
    _run([EXAMPLES / "guilty_gear_face.py", "-o", "gg"], tmp_path)
    before, after = load(tmp_path / "gg" / "before.glb"), load(tmp_path / "gg" / "after.glb")
    head_before = next(p for p in before.primitives() if p.mesh["name"] == "Head").normals
    head_after = next(p for p in after.primitives() if p.mesh["name"] == "Head").normals
    assert head_before.shape == head_after.shape
    reports = validator.validate_many([tmp_path / "gg" / "before.glb", tmp_path / "gg" / "after.glb"])
    assert validator.new_issues(reports[tmp_path / "gg" / "before.glb"], reports[tmp_path / "gg" / "after.glb"]) == []


def test_pipeline_file_over_a_folder(tmp_path):
    assets = tmp_path / "assets" / "characters"
    assets.mkdir(parents=True)
    demo_document().save(assets / "robot.glb")
    demo_document().save(assets / "robot_copy.gltf")
    out = _run(
        [
            "-m",
            "toonprep",
            "run",
            EXAMPLES / "pipeline.toml",
            tmp_path / "assets",
            "-o",
            tmp_path / "build",
            "--jobs",
            "2",
            "--json",
        ],
        tmp_path,
    )
    summary = json.loads(out)
    assert summary["written"] == 2 and summary["failed"] == 0
    outputs = [tmp_path / "build" / "characters" / name for name in ("robot.glb", "robot_copy.glb")]
    reports = validator.validate_many(outputs)
    for path in outputs:
        assert validator.problems(reports[path]) == {}
        steps = [s["name"] for s in load(path).recorded_steps()]
        assert steps == ["bake-outline-normals", "build-adjacency", "extract-edges"]
