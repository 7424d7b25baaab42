"""build-adjacency --sidecar onto existing files: refused with one line unless --overwrite (issue 10, part 2.6)."""

from __future__ import annotations

import json

import pytest

from toonprep.demo import demo_document
from toonprep_cli.main import main


@pytest.fixture
def robot(tmp_path):
    path = tmp_path / "robot.glb"
    demo_document().save(path)
    return path


def _run(capsys, *argv):
    status = main(["build-adjacency", *map(str, argv)])
    captured = capsys.readouterr()
    return status, captured.out, captured.err.strip().splitlines()


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_existing_sidecar_is_refused_then_replaced_with_overwrite(robot, tmp_path, capsys):
    side = tmp_path / "side"
    status, out, _ = _run(capsys, robot, "--sidecar", side, "--no-embed")
    assert status == 0 and "robot.adjacency.json" in out
    first = _files(side)
    manifest = json.loads(first["robot.adjacency.json"])
    assert manifest["border"] == "opposite" and len(first) == len(manifest["primitives"]) + 1

    status, out, err = _run(capsys, robot, "--sidecar", side, "--border", "repeat", "-o", tmp_path / "new.glb")
    assert status == 2 and out == "" and len(err) == 1
    manifest_path = str(side / "robot.adjacency.json")
    assert err[0] == f"toonprep: error: sidecar file {manifest_path!r} exists: give --overwrite to replace it"
    assert _files(side) == first and not (tmp_path / "new.glb").exists()  # refused before any work

    status, out, err = _run(
        capsys, robot, "--sidecar", side, "--border", "repeat", "-o", tmp_path / "new.glb", "--overwrite"
    )
    assert status == 0, err
    replaced = _files(side)
    assert json.loads(replaced["robot.adjacency.json"])["border"] == "repeat" and replaced != first
    assert (tmp_path / "new.glb").is_file()
    assert out.splitlines()[-1] == str(tmp_path / "new.glb")  # the path is told last, once everything is in place


def test_an_existing_buffer_file_is_refused_before_anything_is_written(robot, tmp_path, capsys):
    side = tmp_path / "side"
    side.mkdir()
    (side / "robot.mesh0.primitive0.u32").write_bytes(b"mine")
    status, out, err = _run(capsys, robot, "--sidecar", side, "-o", tmp_path / "out.glb")
    assert status == 2 and out == "" and len(err) == 1 and "robot.mesh0.primitive0.u32" in err[0]
    assert "--overwrite" in err[0]
    assert _files(side) == {"robot.mesh0.primitive0.u32": b"mine"} and not (tmp_path / "out.glb").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--overwrite"], "--overwrite goes with --sidecar"),
        (["--sidecar", "FILE"], "is not a folder"),
    ],
)
def test_bad_sidecar_options_are_one_line(argv, message, robot, tmp_path, capsys):
    (tmp_path / "FILE").write_text("x")
    argv = [str(tmp_path / a) if a == "FILE" else a for a in argv]
    status, out, err = _run(capsys, robot, *argv, "-o", tmp_path / "out.glb")
    assert status == 2 and out == "" and len(err) == 1 and message in err[0]
    assert not (tmp_path / "out.glb").exists()
