"""Faults while writing (issue 10, part 6): a full disk, a file-size limit, no permission, a read-only folder, a folder
in the way. Every command that writes must stop with one line naming the path and the reason, exit status 2, leave
no partial or temporary file, leave its input untouched (also with --in-place), and print no success line.

Disk full is real: a small tmpfs mounted for the test (we run as root; where mounting is not allowed that case
skips). The same faults are also raised without privileges through RLIMIT_FSIZE, the kernel's per-process file-size
limit: a write past it fails with EFBIG ("File too large") exactly where a full disk would fail with ENOSPC, so
every command is covered on any machine.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import resource
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

import pytest
from test_view_desktop import xserver  # noqa: F401  (the fixture: a private Xvfb display)

from toonprep.demo import demo_document
from toonprep.errors import ToonprepError
from toonprep_cli.main import main

STROKES = {
    "format": "toonprep-strokes",
    "version": 1,
    "space": "world",
    "strokes": [{"brush": "smooth", "radius": 0.6, "strength": 0.8, "keep_sharp": False, "points": [[0.0, 1.4, 0.0]]}],
}
RAMPS = '[[ramp]]\nname = "warm"\nstops = "0:#ff8000"\n\n[[ramp]]\nname = "bands"\nbands = 4\n'
PIPELINE = '[[step]]\nname = "bake-outline-normals"\n\n[[step]]\nname = "build-adjacency"\n'

# Every command that writes: (id, argv with {IN} {OUT} {STROKES} {RAMPS} {PIPELINE} placeholders, needs OpenGL).
COMMANDS = [
    ("bake-outline-normals", ["bake-outline-normals", "{IN}", "-o", "{OUT}/a.glb"], False),
    ("bake-outline-normals-gltf", ["bake-outline-normals", "{IN}", "-o", "{OUT}/a.gltf"], False),
    ("build-adjacency", ["build-adjacency", "{IN}", "-o", "{OUT}/a.glb"], False),
    ("build-adjacency-sidecar", ["build-adjacency", "{IN}", "-o", "{OUT}/a.glb", "--sidecar", "{OUT}/side"], False),
    ("build-adjacency-no-embed", ["build-adjacency", "{IN}", "--sidecar", "{OUT}/side", "--no-embed"], False),
    ("extract-edges", ["extract-edges", "{IN}", "-o", "{OUT}/a.glb"], False),
    ("transfer-normals", ["transfer-normals", "{IN}", "--proxy", "sphere", "-o", "{OUT}/a.glb"], False),
    ("edit-normals", ["edit-normals", "{IN}", "smooth", "2", "-o", "{OUT}/a.glb"], False),
    ("bake-ramp", ["bake-ramp", "--bands", "3", "-o", "{OUT}/ramp.png"], False),
    ("bake-ramp-atlas", ["bake-ramp", "--from", "{RAMPS}", "-o", "{OUT}/atlas.png"], False),
    ("paint", ["paint", "{IN}", "--strokes", "{STROKES}", "-o", "{OUT}/a.glb"], False),
    ("run", ["run", "{PIPELINE}", "{IN}", "-o", "{OUT}/build"], False),
    ("preview-png", ["preview", "{IN}", "-o", "{OUT}/p.png", "--size", "160x120"], True),
    ("preview-gif", ["preview", "{IN}", "--turntable", "3", "--gif", "{OUT}/t.gif", "--size", "96x72"], True),
]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("inputs")
    demo_document().save(folder / "robot.glb")
    (folder / "strokes.json").write_text(json.dumps(STROKES))
    (folder / "ramps.toml").write_text(RAMPS)
    (folder / "pipeline.toml").write_text(PIPELINE)
    return {
        "IN": folder / "robot.glb",
        "STROKES": folder / "strokes.json",
        "RAMPS": folder / "ramps.toml",
        "PIPELINE": folder / "pipeline.toml",
    }


def _argv(template: list[str], inputs: dict[str, Path], out: Path) -> list[str]:
    values = {key: str(path) for key, path in inputs.items()} | {"OUT": str(out)}
    return [part.format(**values) for part in template]


def _toonprep(argv: list[str], capsys) -> tuple[int, str, list[str]]:
    status = main(argv)
    captured = capsys.readouterr()
    return status, captured.out, captured.err.strip().splitlines()


def _listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")) if folder.exists() else []


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _bytes_written(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


# ------------------------------------------------------------------------------------------------ fault makers
def _can_mount() -> bool:
    probe = Path(tempfile.mkdtemp(prefix="toonprep-mount-"))
    try:
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(probe)], capture_output=True)
        if done.returncode != 0:
            return False
        subprocess.run(["umount", str(probe)], check=True)
        return True
    except OSError:
        return False
    finally:
        probe.rmdir()


CAN_MOUNT = _can_mount()
needs_mount = pytest.mark.skipif(not CAN_MOUNT, reason="cannot mount a tmpfs here (needs CAP_SYS_ADMIN)")


@contextlib.contextmanager
def small_disk(folder: Path, free: int, options: str = ""):
    """A 1 MiB tmpfs at ``folder`` with only ``free`` bytes (whole pages) left: a disk that fills up mid-write."""
    folder.mkdir(parents=True, exist_ok=True)
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size=1m{options}", "tmpfs", str(folder)], check=True)
    try:
        filler = folder / ".filler"
        with open(filler, "wb") as stream:
            stream.write(b"\0" * ((1 << 20) - free))
        with contextlib.suppress(OSError), open(filler, "ab") as stream:  # page rounding: fill exactly up to `free`
            left = os.statvfs(folder).f_bavail * os.statvfs(folder).f_frsize - free
            if left > 0:
                stream.write(b"\0" * left)
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


@contextlib.contextmanager
def file_size_limit(limit: int):
    """RLIMIT_FSIZE for this process: writing past ``limit`` bytes of any file fails with EFBIG (SIGXFSZ ignored)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    previous = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, previous)


@contextlib.contextmanager
def no_write_permission(folder: Path):
    """``folder`` not writable for the process: chmod 555, and as root also an unprivileged effective user."""
    folder.chmod(0o555)
    root = os.geteuid() == 0
    try:
        if root:
            os.seteuid(65534)  # nobody: permission bits apply again
        yield
    finally:
        if root:
            os.seteuid(0)
        folder.chmod(0o755)


def _world_readable_folder() -> Path:
    """A fresh folder every user can enter (pytest's tmp_path is private to root)."""
    folder = Path(tempfile.mkdtemp(prefix="toonprep-perm-"))
    folder.chmod(0o755)
    return folder


# ------------------------------------------------------------------------------------------------ the checks
def _assert_refused(status, out, err, where: Path, reason: str, command: str) -> None:
    assert status == 2, err
    if command == "run":  # a batch tells each failed file (a warning naming it) and then fails as a whole
        assert any(reason in line and str(where) in line for line in err), err
        assert err[-1].startswith("toonprep: error: ") and "failed" in err[-1]
    else:
        assert len(err) == 1 and err[0].startswith("toonprep: error: "), err
        assert reason in err[0] and str(where) in err[0], err
        assert out == "", out  # no success line, no output path
    assert "Traceback" not in "\n".join(err)


def _warm(command: str, template: list[str], inputs, tmp_path: Path, capsys, renderer_needed: bool, request) -> int:
    """Run the command once normally (compiles kernels, imports modules); returns the bytes it writes."""
    if renderer_needed:
        request.getfixturevalue("renderer")
    out = tmp_path / "warm"
    status, _, err = _toonprep(_argv(template, inputs, out), capsys)
    assert status == 0, err
    return _bytes_written(out)


@needs_mount
@pytest.mark.parametrize(("command", "template", "gl"), COMMANDS, ids=[c[0] for c in COMMANDS])
def test_disk_full_on_a_small_tmpfs(command, template, gl, inputs, tmp_path, capsys, request):
    size = _warm(command, template, inputs, tmp_path, capsys, gl, request)
    before = _snapshot(inputs["IN"].parent)
    disk = tmp_path / "disk"
    free = (size // 2) // 4096 * 4096  # room for about half of what the command writes (0 for tiny outputs)
    with small_disk(disk, free):
        status, out, err = _toonprep(_argv(template, inputs, disk), capsys)
        _assert_refused(status, out, err, disk, os.strerror(errno.ENOSPC), command)
        assert _listing(disk) == [".filler"]  # nothing written, no temporary file, no folder left behind
    assert _snapshot(inputs["IN"].parent) == before


@pytest.mark.parametrize(("command", "template", "gl"), COMMANDS, ids=[c[0] for c in COMMANDS])
def test_file_size_limit_mid_write(command, template, gl, inputs, tmp_path, capsys, request):
    size = _warm(command, template, inputs, tmp_path, capsys, gl, request)
    before = _snapshot(inputs["IN"].parent)
    out_dir = tmp_path / "limited"
    largest = max(p.stat().st_size for p in (tmp_path / "warm").rglob("*") if p.is_file())
    with file_size_limit(max(1, largest // 2)):  # the largest file fails half-way through
        status, out, err = _toonprep(_argv(template, inputs, out_dir), capsys)
    _assert_refused(status, out, err, out_dir, os.strerror(errno.EFBIG), command)
    assert [p for p in _listing(out_dir) if not (out_dir / p).is_dir()] == []
    assert _snapshot(inputs["IN"].parent) == before
    assert size > 0


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_permission_denied(suffix, capsys):
    folder = _world_readable_folder()
    try:
        demo_document().save(folder / "robot.glb")
        (folder / "robot.glb").chmod(0o644)
        locked = folder / "locked"
        locked.mkdir()
        argv = ["bake-outline-normals", str(folder / "robot.glb"), "-o", str(locked / f"a{suffix}")]
        assert main(argv[:2] + ["-o", str(folder / f"warm{suffix}")]) == 0
        capsys.readouterr()
        with no_write_permission(locked):
            status, out, err = _toonprep(argv, capsys)
        _assert_refused(status, out, err, locked, os.strerror(errno.EACCES), "bake")
        assert _listing(locked) == []
    finally:
        shutil.rmtree(folder)


def test_permission_denied_for_a_new_folder(capsys):
    """The output's folder cannot be created: refused the same way, nothing created."""
    folder = _world_readable_folder()
    try:
        demo_document().save(folder / "robot.glb")
        (folder / "robot.glb").chmod(0o644)
        locked = folder / "locked"
        locked.mkdir()
        argv = ["build-adjacency", str(folder / "robot.glb"), "-o", str(locked / "new" / "deeper" / "a.glb")]
        with no_write_permission(locked):
            status, out, err = _toonprep(argv, capsys)
        _assert_refused(status, out, err, locked / "new", os.strerror(errno.EACCES), "build-adjacency")
        assert _listing(locked) == []
    finally:
        shutil.rmtree(folder)


@needs_mount
def test_read_only_folder(inputs, tmp_path, capsys):
    disk = tmp_path / "ro"
    with small_disk(disk, 1 << 19, options=",mode=755"):
        subprocess.run(["mount", "-o", "remount,ro", str(disk)], check=True)
        for argv in (
            ["bake-outline-normals", str(inputs["IN"]), "-o", str(disk / "a.gltf")],
            ["bake-ramp", "--bands", "2", "-o", str(disk / "r.png")],
            ["build-adjacency", str(inputs["IN"]), "--sidecar", str(disk / "side"), "--no-embed"],
        ):
            status, out, err = _toonprep(argv, capsys)
            _assert_refused(status, out, err, disk, os.strerror(errno.EROFS), argv[0])
        assert _listing(disk) == [".filler"]


def test_a_folder_where_a_file_goes(inputs, tmp_path, capsys):
    """A folder in the way of the output, of a .gltf's external file or of a sidecar file: one line, nothing written."""
    out = tmp_path / "out"
    (out / "a.glb").mkdir(parents=True)
    (out / "b.toonprep.bin").mkdir()
    (out / "ramp.png").mkdir()
    (out / "side" / "robot.mesh0.primitive0.u32").mkdir(parents=True)
    before = _listing(out)
    cases = [
        (["bake-outline-normals", str(inputs["IN"]), "-o", str(out / "a.glb")], out / "a.glb"),
        (["bake-outline-normals", str(inputs["IN"]), "-o", str(out / "b.gltf")], out / "b.toonprep.bin"),
        (["bake-ramp", "--bands", "2", "-o", str(out / "ramp.png")], out / "ramp.png"),
        (
            ["build-adjacency", str(inputs["IN"]), "-o", str(out / "c.glb"), "--sidecar", str(out / "side")],
            out / "side" / "robot.mesh0.primitive0.u32",
        ),
    ]
    for argv, where in cases:
        status, text, err = _toonprep(argv, capsys)
        assert status == 2 and len(err) == 1 and err[0].startswith("toonprep: error: "), err
        assert str(where) in err[0] and "folder" in err[0] and text == ""
    assert _listing(out) == before


@needs_mount
def test_in_place_gltf_on_a_full_disk_leaves_every_input_file(models_dir, tmp_path, capsys):
    disk = tmp_path / "disk"
    source = models_dir / "MorphPrimitivesTest"
    with small_disk(disk, 1 << 19):
        for name in ("MorphPrimitivesTest.gltf", "MorphPrimitivesTest.bin", "uv_texture.jpg"):
            shutil.copy(source / name, disk / name)
        asset = disk / "MorphPrimitivesTest.gltf"
        assert main(["bake-outline-normals", str(asset), "--in-place", "-q"]) == 0  # a first run: .toonprep.bin
        before = _snapshot(disk)
        with open(disk / ".filler", "ab") as stream, contextlib.suppress(OSError):
            stream.write(b"\0" * (1 << 20))  # now the disk is full
        capsys.readouterr()
        status, out, err = _toonprep(["build-adjacency", str(asset), "--in-place"], capsys)
        _assert_refused(status, out, err, disk, os.strerror(errno.ENOSPC), "build-adjacency")
        after = _snapshot(disk)
        after.pop(".filler")
        before.pop(".filler")
        assert after == before  # every file of the input, bit for bit, and nothing else


def test_a_failed_rename_puts_back_what_the_earlier_ones_replaced(models_dir, tmp_path, monkeypatch):
    """Fault injection at the last step (the .gltf's rename fails after its .toonprep.bin was renamed): the earlier
    rename is undone, so the previous output stays whole and consistent, and no temporary or backup file is left."""
    from toonprep.gltf import atomic, load

    out = tmp_path / "morph.gltf"
    doc = load(models_dir / "MorphPrimitivesTest" / "MorphPrimitivesTest.gltf")
    prim = doc.primitives()[0]
    import numpy as np

    prim.set_attribute("_X", np.zeros((prim.vertex_count, 3), np.float32))
    doc.save(out)
    before = _snapshot(tmp_path)
    prim.set_attribute("_X", np.ones((prim.vertex_count, 3), np.float32))  # changes morph.toonprep.bin
    real_replace = os.replace

    def replace(source, target):
        if str(target) == str(out):
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        real_replace(source, target)

    monkeypatch.setattr(atomic.os, "replace", replace)
    with pytest.raises(ToonprepError, match=f"cannot write {str(out)!r}: {os.strerror(errno.EIO)}"):
        doc.save(out)
    monkeypatch.undo()
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_in_place_with_a_file_size_limit_leaves_the_input(suffix, models_dir, tmp_path, capsys):
    """--in-place that cannot be written (unprivileged fault: RLIMIT_FSIZE): every input file stays, bit for bit."""
    folder = tmp_path / "asset"
    folder.mkdir()
    for name in ("MorphPrimitivesTest.gltf", "MorphPrimitivesTest.bin", "uv_texture.jpg"):
        shutil.copyfile(models_dir / "MorphPrimitivesTest" / name, folder / name)
    asset = folder / "MorphPrimitivesTest.gltf"
    if suffix == ".glb":
        assert main(["bake-outline-normals", str(asset), "-o", str(folder / "m.glb"), "-q"]) == 0
        asset = folder / "m.glb"
    assert main(["build-adjacency", str(asset), "--in-place", "-q"]) == 0  # toonprep's data already in the file
    before = _snapshot(folder)
    with file_size_limit(64):  # every file the command writes is larger
        status, out, err = _toonprep(["bake-outline-normals", str(asset), "--in-place"], capsys)
    _assert_refused(status, out, err, folder, os.strerror(errno.EFBIG), "bake-outline-normals")
    assert _snapshot(folder) == before


# ------------------------------------------------------------------------------------------------ sets of outputs
# Commands that write several separate files (not a glTF and its own external files): (id, argv, needs OpenGL).
# They are written together, all of them or none (toonprep.gltf.atomic): a fault at any file of the set, also Ctrl+C,
# leaves every file as it was before the run.
SETS = [
    ("bake-ramp-atlas-listing-preview",
     ["bake-ramp", "--from", "{RAMPS}", "-o", "{OUT}/atlas.png", "--preview", "{OUT}/swatch.png"], False),
    ("bake-ramp-png-embed",
     ["bake-ramp", "--preset", "soft-skin", "-o", "{OUT}/skin.png", "--embed", "{IN}", "--material", "Skin",
      "--embed-output", "{OUT}/robot.glb"], False),
    ("bake-ramp-embed-gltf",
     ["bake-ramp", "--preset", "soft-skin", "-o", "{OUT}/skin.png", "--embed", "{IN}", "--material", "Skin",
      "--embed-output", "{OUT}/robot.gltf"], False),
    ("bake-ramp-hatching-tiles",
     ["bake-ramp", "--hatching", "--levels", "2", "--hatch-size", "64", "--tiles", "-o", "{OUT}/hatch.png"], False),
    ("preview-png-gif",
     ["preview", "{IN}", "-o", "{OUT}/p.png", "--turntable", "2", "--gif", "{OUT}/t.gif", "--size", "96x72"], True),
    ("paint-output-screenshot",
     ["paint", "{IN}", "--strokes", "{STROKES}", "-o", "{OUT}/a.glb", "--screenshot", "{OUT}/s.png", "--size",
      "96x72"], True),
]


def _previous_run(template, inputs, out: Path, capsys) -> dict[str, bytes]:
    """Run the command into ``out`` and put an older version of every file it wrote there instead (its bytes plus
    a marker: what a run before this one left). Returns those files' bytes."""
    status, _, err = _toonprep(_argv(template, inputs, out), capsys)
    assert status == 0, err
    for path in out.rglob("*"):
        if path.is_file():
            data = path.read_bytes()
            path.write_bytes(data + (b" " if path.suffix in (".gltf", ".json") else b"\0" * 4))  # still readable
    return _snapshot(out)


@contextlib.contextmanager
def _fault_at(stage: str, k: int, out: Path, fault: BaseException):
    """Raise ``fault`` at the ``k``-th file written into the folder ``out``: while writing its temporary file
    (``write``) or at its rename onto the target (``rename``). The writer's own code runs, only that call fails."""
    from toonprep.gltf import atomic

    calls = {"n": 0}
    real_write, real_replace = atomic._write_temp, os.replace

    def hit(target) -> bool:
        if Path(target).parent != out:
            return False
        calls["n"] += 1
        return calls["n"] - 1 == k

    def write(target, data):
        if hit(target):
            raise fault
        return real_write(target, data)

    def replace(source, target):
        if hit(target) and not str(target).endswith(".tmp"):
            raise fault
        return real_replace(source, target)

    with pytest.MonkeyPatch.context() as patch:
        if stage == "write":
            patch.setattr(atomic, "_write_temp", write)
        else:
            patch.setattr(atomic.os, "replace", replace)
        yield calls


@pytest.mark.parametrize("stage", ["write", "rename"])
@pytest.mark.parametrize(("command", "template", "gl"), SETS, ids=[c[0] for c in SETS])
def test_a_fault_at_any_file_of_a_set_changes_none(command, template, gl, stage, inputs, tmp_path, capsys, request):
    if gl:
        request.getfixturevalue("renderer")
    out = tmp_path / "out"
    before = _previous_run(template, inputs, out, capsys)
    count = len(before)
    assert count >= 2, before  # a set: more than one file
    for k in range(count):
        for fault, code in ((OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), 2), (KeyboardInterrupt(), 130)):
            with _fault_at(stage, k, out, fault) as calls:
                status, text, err = _toonprep(_argv(template, inputs, out), capsys)
            assert calls["n"] > k, (k, calls)  # the fault was reached
            assert status == code, (k, err)
            if code == 2:
                _assert_refused(status, text, err, out, os.strerror(errno.ENOSPC), command)
            else:
                assert err == ["toonprep: interrupted"] and text == "", err
            assert _snapshot(out) == before, (stage, k, type(fault).__name__)  # every file as it was, nothing more
    status, _, err = _toonprep(_argv(template, inputs, out), capsys)  # and without a fault every file is replaced
    assert status == 0, err
    after = _snapshot(out)
    assert sorted(after) == sorted(before) and all(after[name] != before[name] for name in before)


def test_a_pipeline_report_is_written_whole_or_not_at_all(inputs, tmp_path, capsys):
    """run --report writes report.json and index.html as one set: a fault at either leaves the last report."""
    report = tmp_path / "report"
    argv = ["run", str(inputs["PIPELINE"]), str(inputs["IN"]), "-o", str(tmp_path / "build"), "--report",
            str(report)]
    assert main(argv) == 0
    for name in ("report.json", "index.html"):
        (report / name).write_bytes((report / name).read_bytes() + b" ")  # the last run's report
    before = _snapshot(report)
    for stage in ("write", "rename"):
        for k in (0, 1):
            with _fault_at(stage, k, report, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))) as calls:
                status = main(argv)
            capsys.readouterr()
            assert status == 2 and calls["n"] > k
            assert _snapshot(report) == before, (stage, k)


@pytest.mark.parametrize(("command", "template", "gl"), SETS, ids=[c[0] for c in SETS])
def test_a_real_fault_at_the_largest_file_of_a_set_writes_none(command, template, gl, inputs, tmp_path, capsys,
                                                                request):
    """RLIMIT_FSIZE just below the largest file: every other file of the set would fit, yet none is written (before
    issue 10's follow-up the files written before the largest one stayed)."""
    if gl:
        request.getfixturevalue("renderer")
    warm = tmp_path / "warm"
    status, _, err = _toonprep(_argv(template, inputs, warm), capsys)
    assert status == 0, err
    sizes = sorted(p.stat().st_size for p in warm.rglob("*") if p.is_file())
    assert sizes[0] < sizes[-1]
    out = tmp_path / "limited"
    with file_size_limit(sizes[-1] - 1):
        status, text, err = _toonprep(_argv(template, inputs, out), capsys)
    _assert_refused(status, text, err, out, os.strerror(errno.EFBIG), command)
    assert [p for p in _listing(out) if not (out / p).is_dir()] == []


def test_a_refusal_found_late_writes_none_of_the_set(inputs, tmp_path, capsys):
    """bake-ramp --embed into a .gltf whose external file name is held by a folder: refused when the glTF is
    saved, after the ramp PNG is made; the PNG is not written either."""
    out = tmp_path / "out"
    (out / "robot.toonprep.bin").mkdir(parents=True)
    argv = ["bake-ramp", "--preset", "soft-skin", "-o", str(out / "skin.png"), "--preview", str(out / "sw.png"),
            "--embed", str(inputs["IN"]), "--material", "Skin", "--embed-output", str(out / "robot.gltf")]
    status, text, err = _toonprep(argv, capsys)
    assert status == 2 and len(err) == 1 and "folder" in err[0] and text == "", err
    assert _listing(out) == ["robot.toonprep.bin"]


@pytest.mark.parametrize("argv", [
    ["bake-ramp", "--from", "{RAMPS}", "-o", "{OUT}/a.png", "--listing", "{RAMPS}"],
    ["bake-ramp", "--from", "{RAMPS}", "-o", "{OUT}/a.png", "--preview", "{OUT}/a.png"],
    ["bake-ramp", "--from", "{RAMPS}", "-o", "{OUT}/a.png", "--listing", "{OUT}/../out/a.png"],
    ["bake-ramp", "--hatching", "-o", "{OUT}/h.png", "--listing", "{OUT}/h.png"],
    ["preview", "{IN}", "-o", "{IN}"],
    ["preview", "{IN}", "-o", "{OUT}/p.png", "--turntable", "2", "--gif", "{OUT}/p.png"],
    ["preview", "{IN}", "-o", "{OUT}/p.gif"],
    ["paint", "{IN}", "--strokes", "{STROKES}", "-o", "{OUT}/a.glb", "--screenshot", "{STROKES}"],
])
def test_one_file_named_twice_is_refused(argv, inputs, tmp_path, capsys):
    """An output that is another output of the run, or one of its inputs: one line, nothing written, inputs kept."""
    out = tmp_path / "out"
    out.mkdir()
    before = _snapshot(inputs["IN"].parent)
    status, text, err = _toonprep(_argv(argv, inputs, out), capsys)
    assert status == 2 and len(err) == 1 and err[0].startswith("toonprep: error: ") and text == "", err
    assert _listing(out) == [] and _snapshot(inputs["IN"].parent) == before


def test_the_paint_window_saves_its_output_and_record_together(xserver, tmp_path):  # noqa: F811
    """In the window, ``s`` writes the output and the --record strokes as one set: with a folder in the way of the
    record, neither is written (the window says why); once the way is clear, closing writes both (a failed save
    leaves the session unsaved, so ``q`` saves), and the record replays to the output's bytes."""
    import time

    from test_paint_window import changed, paint_window, recording_ball, wait_for

    model, out, record, recovery = recording_ball(tmp_path)
    window = paint_window(xserver, model, "--radius", "0.3", "--strength", "1", "--direction", "1,0,0",
                          "--record", str(record))
    try:
        window.drag((150, 120), (180, 110))
        wait_for(recovery.exists)
        record.mkdir()  # a folder now stands where the record goes
        before = window.picture()
        window.keys("s")
        deadline = time.monotonic() + 20
        while not changed(window.capture(), before) > 0 and time.monotonic() < deadline:  # the message shows
            time.sleep(0.2)
        time.sleep(0.5)
        assert not out.exists() and record.is_dir() and not list(record.iterdir())  # none of the set written
        assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []
        record.rmdir()
        code, _, err = window.close("q")
        assert code == 0, err
    finally:
        window.kill()
    assert out.exists() and record.is_file() and not recovery.exists()
    replay = tmp_path / "replay.glb"
    assert main(["paint", str(model), "-o", str(replay), "--strokes", str(record), "-q"]) == 0
    assert replay.read_bytes() == out.read_bytes()


def test_a_paint_window_that_cannot_save_on_close_says_so_and_keeps_the_strokes(xserver, tmp_path):  # noqa: F811
    """Closing saves; when that save fails the command ends with one error line and exit 2 (not a silent 0), writes
    nothing, and the autosaved strokes stay for --recover."""
    from test_paint_window import paint_window, recording_ball, wait_for

    model, out, record, recovery = recording_ball(tmp_path)
    window = paint_window(xserver, model, "--radius", "0.3", "--strength", "1", "--direction", "1,0,0",
                          "--record", str(record))
    try:
        window.drag((150, 120), (180, 110))
        wait_for(recovery.exists)
        record.mkdir()
        code, _, err = window.close("q")
    finally:
        window.kill()
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("toonprep: error: "), err
    assert "is a folder" in lines[0] and "--recover" in lines[0]
    assert not out.exists() and record.is_dir() and recovery.exists()


# ------------------------------------------------------------------------------------------------ no hard links
@pytest.fixture
def no_hard_links(monkeypatch):
    """A file system without hard links (exFAT/FAT, some SMB mounts): ``link`` fails with EPERM, as there."""
    def refuse(*_args, **_kwargs):
        raise OSError(errno.EPERM, os.strerror(errno.EPERM))

    monkeypatch.setattr(os, "link", refuse)


NO_LINK_SETS = [case for case in SETS if not case[2]] + [
    ("bake-outline-normals-in-place-gltf", ["bake-outline-normals", "{OUT}/MorphPrimitivesTest.gltf", "--in-place"],
     False),
]


@pytest.mark.parametrize(("command", "template", "gl"), NO_LINK_SETS, ids=[c[0] for c in NO_LINK_SETS])
def test_without_hard_links_a_failed_rename_at_any_file_keeps_every_old_file(command, template, gl, no_hard_links,
                                                                              inputs, tmp_path, capsys, request):
    """Where no hard link can be made, the old bytes are backed up by copy: a rename fault at any file of a set puts
    back every file replaced before it (before, such a file was deleted: old and new bytes gone)."""
    out = tmp_path / "out"
    if "in-place" in command:  # --in-place on a .gltf: its own external files and the .gltf are the set
        models_dir = request.getfixturevalue("models_dir")
        out.mkdir()
        for name in ("MorphPrimitivesTest.gltf", "MorphPrimitivesTest.bin", "uv_texture.jpg"):
            shutil.copyfile(models_dir / "MorphPrimitivesTest" / name, out / name)
        assert main(_argv(["build-adjacency", "{OUT}/MorphPrimitivesTest.gltf", "--in-place", "-q"], inputs, out)) == 0
        capsys.readouterr()
        before = _snapshot(out)
    else:
        before = _previous_run(template, inputs, out, capsys)
    reached = 0
    for k in range(len(before)):
        with _fault_at("rename", k, out, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))) as calls:
            status, text, err = _toonprep(_argv(template, inputs, out), capsys)
        if calls["n"] <= k:
            break  # fewer renames than files: every one was faulted
        reached += 1
        _assert_refused(status, text, err, out, os.strerror(errno.ENOSPC), command)
        assert _snapshot(out) == before, (k, sorted(_snapshot(out)))  # every file, bit for bit, and no .old left
    assert reached >= 2, reached  # a set: a fault after an earlier rename was tried
    status, _, err = _toonprep(_argv(template, inputs, out), capsys)
    assert status == 0, err


def test_without_hard_links_a_backup_that_cannot_be_copied_changes_nothing(no_hard_links, tmp_path):
    """The copy-backup itself hits a real fault (RLIMIT_FSIZE below the old file, above the new ones): refused
    before that target changes; every earlier rename undone, nothing left behind."""
    from toonprep.gltf.atomic import write_files_atomic

    small, large = tmp_path / "small.bin", tmp_path / "large.bin"
    small.write_bytes(b"old small")
    large.write_bytes(b"L" * 65536)
    before = _snapshot(tmp_path)
    with file_size_limit(4096), pytest.raises(ToonprepError, match=f"{str(large)!r}: {os.strerror(errno.EFBIG)}"):
        write_files_atomic({small: b"new small", large: b"new large"})
    assert _snapshot(tmp_path) == before
