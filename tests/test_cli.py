"""Command-line conventions shared by every command."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from toonprep.errors import ToonprepError
from toonprep_cli.common import output_path
from toonprep_cli.main import _commands, build_parser, main


def test_help_imports_no_heavy_module():
    """`toonprep --help` must start fast: no numpy/scipy/numba/trimesh/GL import on that path."""
    code = (
        "import sys, contextlib, io\n"
        "from toonprep_cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n        main(['--help'])\n    except SystemExit:\n        pass\n"
        "heavy = [m for m in ('numpy', 'scipy', 'numba', 'trimesh', 'igl', 'moderngl', 'pyvista', 'vtk', 'rich')"
        " if m in sys.modules]\n"
        "print(heavy)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


def test_every_command_has_summary_and_example():
    for module in _commands():
        assert module.SUMMARY and module.EXAMPLES.strip().startswith("toonprep " + module.NAME)
    help_text = build_parser().format_help()
    for module in _commands():
        assert module.NAME in help_text


def test_every_command_is_documented():
    docs = Path(__file__).resolve().parents[1] / "docs" / "commands"
    for module in _commands():
        page = docs / f"{module.NAME}.md"
        assert page.is_file(), f"docs/commands/{module.NAME}.md is missing"
        parser = build_parser()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[module.NAME]
        text = page.read_text()
        for action in sub._actions:
            flags = [o for o in action.option_strings if o.startswith("--")]
            if flags and flags[0] not in ("--help", "--json", "--quiet", "--verbose", "--debug"):
                assert flags[0] in text, f"{module.NAME}: {flags[0]} is not in docs/commands/{module.NAME}.md"


def test_default_output_is_beside_input(tmp_path):
    args = argparse.Namespace(input=tmp_path / "hero.glb", output=None, in_place=False)
    assert output_path(args) == tmp_path / "hero.toon.glb"
    args.in_place = True
    assert output_path(args) == tmp_path / "hero.glb"
    args = argparse.Namespace(input=tmp_path / "hero.obj", output=None, in_place=True)
    with pytest.raises(ToonprepError, match="--in-place"):
        output_path(args)
    args = argparse.Namespace(input=tmp_path / "hero.glb", output=tmp_path / "hero.glb", in_place=False)
    with pytest.raises(ToonprepError, match="in-place"):
        output_path(args)


def test_unknown_option_is_one_line_exit_2(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["inspect", "x.glb", "--frobnicate"])
    assert exit_info.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("toonprep: error: ") and "--frobnicate" in lines[0]


@pytest.mark.parametrize("target", ["out.txt", "folder.glb"])
def test_bad_output_path_is_refused_before_any_work(target, tmp_path, capsys):
    from toonprep.demo import demo_document

    demo_document().save(tmp_path / "robot.glb")
    (tmp_path / "folder.glb").mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["bake-outline-normals", str(tmp_path / "robot.glb"), "-o", str(tmp_path / target)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.strip().splitlines()) == 1  # no success line before the error
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_demo_builds_bakes_and_renders(tmp_path, capsys):
    import validator

    from toonprep.gltf import load

    assert main(["demo", "-o", str(tmp_path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    model, baked = Path(summary["model"]), Path(summary["baked"])
    reports = validator.validate_many([model, baked])
    assert validator.problems(reports[model]) == {} and validator.problems(reports[baked]) == {}
    steps = [s["name"] for s in load(baked).recorded_steps()]
    assert steps == ["bake-outline-normals", "build-adjacency"]
    head = next(p for p in load(baked).primitives() if p.mesh["name"] == "Head")
    assert head.json["extras"]["toonprep"]["adjacency"]  # the seam is welded: no border edges on the sphere
    assert summary["steps"][1]["report"]["primitives"][1]["border_edges"] == 0
    if os.environ.get("TOONPREP_REQUIRE_GL") == "1" or summary["pictures"]:
        assert set(summary["pictures"]) == {"before_after", "turntable"}
        assert all(Path(p).stat().st_size > 1000 for p in summary["pictures"].values())


def test_python_dash_m_runs():
    result = subprocess.run([sys.executable, "-m", "toonprep", "--version"], capture_output=True, text=True)
    assert result.returncode == 0 and result.stdout.startswith("toonprep ")


def test_progress_is_silent_when_stdout_is_not_a_terminal(capsys):
    from toonprep_cli.common import UI

    assert list(UI().progress(iter(range(5)), total=5, description="x")) == [0, 1, 2, 3, 4]
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""


def test_progress_bar_shows_on_a_terminal(tmp_path):
    """Under a pseudo-terminal `toonprep run` draws a rich progress bar (it is transient: erased at the end)."""
    import pty

    from toonprep.demo import demo_document

    demo_document().save(tmp_path / "a.glb")
    (tmp_path / "p.toml").write_text('[[step]]\nname = "build-adjacency"\n')
    command = [sys.executable, "-m", "toonprep", "run", str(tmp_path / "p.toml"), str(tmp_path / "a.glb"),
               "-o", str(tmp_path / "out")]
    chunks = []

    def read(fd):
        data = os.read(fd, 4096)
        chunks.append(data)
        return data

    status = pty.spawn(command, read)
    text = b"".join(chunks).decode("utf-8", "replace")
    assert os.waitstatus_to_exitcode(status) == 0
    assert "assets" in text and "\u2501" in text and "\x1b[" in text  # description, bar, terminal control codes
    assert (tmp_path / "out" / "a.glb").is_file()


def test_the_result_is_told_only_once_the_output_is_in_place(tmp_path, capsys):
    """On success the summary comes, then the path; when writing fails neither is printed (only the error)."""
    from toonprep.demo import demo_document

    demo_document().save(tmp_path / "robot.glb")
    assert main(["extract-edges", str(tmp_path / "robot.glb"), "-o", str(tmp_path / "out.glb")]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("edges of ") and lines[-1] == str(tmp_path / "out.glb")
    (tmp_path / "taken.toonprep.bin").mkdir()  # a folder where the .gltf output's own file must go
    assert main(["extract-edges", str(tmp_path / "robot.glb"), "-o", str(tmp_path / "taken.gltf")]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.strip().splitlines()) == 1
    assert "taken.toonprep.bin" in captured.err and not (tmp_path / "taken.gltf").exists()


@pytest.mark.parametrize(
    ("error", "status", "start"),
    [
        (PermissionError(13, "Permission denied", "/some/file"), 2, "toonprep: error: '/some/file': Permission denied"),
        (OSError(28, "No space left on device"), 2, "toonprep: error: No space left on device"),
        (OSError(5, "Input/output error", "/x"), 1, "toonprep: internal error: OSError"),
    ],
)
def test_a_system_refusal_that_escapes_a_command_is_one_line(error, status, start, monkeypatch, capsys):
    """The safety net in main: an OSError the machine caused (not a bug) is exit 2; any other stays internal."""
    from toonprep_cli.commands import inspect

    def fail(args, ui):
        raise error

    monkeypatch.setattr(inspect, "run", fail)
    assert main(["inspect", "x.glb"]) == status
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(start)
