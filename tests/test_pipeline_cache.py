"""`toonprep run`'s content cache and dry run: what is redone and why, and what an interrupted run leaves.

The interruption tests stop real runs (subprocesses) mid-batch — Ctrl-C, SIGKILL of the whole run, SIGKILL of one
pool worker, a full disk (a file-size limit) — and then check every output byte for byte against an uninterrupted
run: each is absent, the old complete file or the new complete file; no cache entry vouches for anything else; a
rerun finishes the job with the same bytes.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import signal
import time
from pathlib import Path

import pytest
from pipeline_assets import (
    FAST_PIPELINE,
    digests,
    leftovers,
    slow_pipeline,
    toonprep,
    wait_for_outputs,
    write_assets,
    write_pipeline,
)

import toonprep as toonprep_package
from toonprep.gltf import load
from toonprep.pipeline import cache as cache_module
from toonprep.pipeline import load_pipeline, plan_outputs
from toonprep.pipeline.batch import verdicts
from toonprep.pipeline.cache import CACHE_FOLDER, Cache
from toonprep_cli.main import main


def _run(capsys, *args: str) -> tuple[int, dict]:
    status = main(["run", *map(str, args), "--json"])
    out = capsys.readouterr().out
    return status, json.loads(out)


def _statuses(summary: dict) -> dict[str, tuple[str, str]]:
    return {Path(f["output"]).name: (f["status"], f["reason"]) for f in summary["files"]}


def test_unchanged_assets_are_cached_and_their_outputs_checked(tmp_path, capsys):
    write_assets(tmp_path / "assets", 3)
    pipeline, out = write_pipeline(tmp_path), tmp_path / "build"
    status, first = _run(capsys, pipeline, tmp_path / "assets", "-o", out)
    assert status == 0 and first["counts"] == {"new": 3, "changed": 0, "cached": 0, "failed": 0, "retried": 0}
    built = digests(out)
    status, second = _run(capsys, pipeline, tmp_path / "assets", "-o", out)
    assert status == 0 and second["counts"]["cached"] == 3
    assert second["files"][0]["steps"] == first["files"][0]["steps"]  # the recorded step reports come back

    (out / "a01.glb").write_bytes((out / "a01.glb").read_bytes()[:-4] + b"\0\0\0\0")  # tampered output
    (out / "a02.glb").unlink()
    status, dry = _run(capsys, pipeline, tmp_path / "assets", "-o", out, "--dry-run")
    assert dry["dry_run"] and _statuses(dry) == {
        "a00.glb": ("cached", "input, references, pipeline and output unchanged"),
        "a01.glb": ("changed", "output a01.glb was modified after it was written"),
        "a02.glb": ("changed", "output a02.glb is missing"),
    }
    assert not (out / "a02.glb").exists()  # a dry run writes nothing
    status, third = _run(capsys, pipeline, tmp_path / "assets", "-o", out)
    assert [f["status"] for f in third["files"]] == ["cached", "changed", "changed"]
    assert digests(out) == built

    status, forced = _run(capsys, pipeline, tmp_path / "assets", "-o", out, "--force")
    assert {f["reason"] for f in forced["files"]} == {"--force"} and forced["counts"]["changed"] == 3


def test_every_part_of_the_key_is_checked(tmp_path, monkeypatch):
    """Input bytes, referenced files (a .gltf's external .bin), step options, a step's own file, the version."""
    assets = tmp_path / "assets"
    write_assets(assets, 2)
    load(assets / "a01.glb").save(assets / "split.gltf")  # JSON + external buffer
    (assets / "a01.glb").unlink()
    bins = [uri for uri in json.loads((assets / "split.gltf").read_text())["buffers"]]
    assert bins and all("uri" in b and not b["uri"].startswith("data:") for b in bins)
    proxy = write_assets(tmp_path / "proxy", 1)[0]
    text = f'[[step]]\nname = "transfer-normals"\nproxy = "mesh:{proxy}"\n[[step]]\nname = "build-adjacency"\n'
    pipeline_file = write_pipeline(tmp_path, text)
    out = tmp_path / "build"
    cache = Cache(out / CACHE_FOLDER)
    assert main(["run", str(pipeline_file), str(assets), "-o", str(out), "-q"]) == 0

    def reasons(path: Path = pipeline_file) -> dict[str, str]:
        pipeline = load_pipeline(path)
        plan = plan_outputs(pipeline, [assets], out)
        return {target.name: v.reason for (_, target), v in zip(plan, verdicts(pipeline, plan, cache), strict=True)}

    assert set(reasons().values()) == {"input, references, pipeline and output unchanged"}
    bin_path = assets / bins[0]["uri"]
    data = bytearray(bin_path.read_bytes())
    data[0] ^= 1
    bin_path.write_bytes(bytes(data))
    assert reasons()["split.glb"] == f"referenced file {bins[0]['uri']} changed"
    bin_path.unlink()
    assert reasons()["split.glb"] == f"referenced file {bins[0]['uri']} is missing"
    with (assets / "a00.glb").open("ab") as stream:
        stream.write(b"    ")
    assert reasons()["a00.glb"] == "input changed"
    edited = text.replace('"build-adjacency"', '"build-adjacency"\nborder = "repeat"')
    options = write_pipeline(tmp_path, edited, "o.toml")
    assert set(reasons(options).values()) == {"pipeline steps or options changed"}
    proxy.write_bytes(proxy.read_bytes() + b"  ")  # the transfer step's own input file
    assert reasons()["a00.glb"] == "pipeline steps or options changed"
    monkeypatch.setattr(cache_module, "code_digest", lambda: "edited source")
    assert reasons()["a00.glb"] == f"toonprep's code changed (same version {toonprep_package.__version__})"
    before = toonprep_package.__version__
    monkeypatch.setattr(toonprep_package, "__version__", "99.0")
    assert reasons()["a00.glb"] == f"toonprep version changed ({before} -> 99.0)"


def test_failed_assets_are_not_cached_and_fail_alone(tmp_path, capsys):
    assets = tmp_path / "assets"
    write_assets(assets, 2)
    (assets / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00\xff\x00\x00\x00")
    pipeline, out = write_pipeline(tmp_path), tmp_path / "build"
    for expected in (["new", "new", "failed"], ["cached", "cached", "failed"]):
        status, summary = _run(capsys, pipeline, assets, "-o", out)
        assert status == 2 and [f["status"] for f in summary["files"]] == expected
        assert summary["files"][2]["error"].startswith("truncated GLB")
    assert sorted(p.name for p in out.glob("*.glb")) == ["a00.glb", "a01.glb"]


# ------------------------------------------------------------------------------------------ interrupted runs
COUNT = 8


@pytest.fixture(scope="module")
def slow_batch(tmp_path_factory):
    """Assets, the slow pipeline, and the outputs of one uninterrupted run of it (the reference bytes)."""
    root = tmp_path_factory.mktemp("slow")
    write_assets(root / "assets", COUNT)
    pipeline = slow_pipeline(root)
    assert main(["run", str(pipeline), str(root / "assets"), "-o", str(root / "reference"), "-q"]) == 0
    return root, pipeline, digests(root / "reference")


def _entries_hold(out: Path) -> list[str]:
    """Every cache entry's recorded digests match the files now on disk (the cache vouches for nothing else)."""
    outputs = []
    for entry_file in (out / CACHE_FOLDER / "entries").glob("*.json"):
        entry = json.loads(entry_file.read_text())
        for name, recorded in entry["files"].items():
            assert hashlib.sha256(Path(name).read_bytes()).hexdigest() == recorded, name
        outputs.append(Path(entry["output"]).name)
    return sorted(outputs)


def _old_or_new(out: Path, old: dict[str, str], new: dict[str, str]) -> None:
    for name, value in digests(out).items():
        assert value in (old.get(name), new[name]), f"{name} is neither the old nor the new output"


def _finish(capsys, root: Path, pipeline: Path, out: Path, reference: dict[str, str], done: list[str]) -> dict:
    """Rerun to the end: exit 0, the outputs whose entries held are cached, every output the reference bytes."""
    capsys.readouterr()
    status, summary = _run(capsys, pipeline, root / "assets", "-o", out)
    assert status == 0
    assert sorted(Path(f["output"]).name for f in summary["files"] if f["status"] == "cached") == done
    assert digests(out) == reference and leftovers(out) == []
    return summary


@pytest.mark.parametrize("how", ["ctrl-c", "sigkill"])
def test_an_interrupted_run_leaves_old_or_new_outputs_and_a_true_cache(slow_batch, tmp_path, capsys, how):
    root, pipeline, reference = slow_batch
    out = tmp_path / "build"
    # old outputs from another pipeline, so "old or new" means something
    assert main(["run", str(write_pipeline(tmp_path)), str(root / "assets"), "-o", str(out), "-q"]) == 0
    old = digests(out)
    assert set(old) == set(reference) and all(old[k] != reference[k] for k in old)
    mtimes = {p.name: p.stat().st_mtime_ns for p in out.glob("*.glb")}
    process = toonprep(["run", str(pipeline), str(root / "assets"), "-o", str(out), "-j", "2"])
    deadline = time.monotonic() + 120
    while not any(p.stat().st_mtime_ns != mtimes[p.name] for p in out.glob("*.glb")):  # one output replaced
        assert process.poll() is None and time.monotonic() < deadline, "the run ended before it was interrupted"
        time.sleep(0.005)
    os.killpg(process.pid, signal.SIGINT if how == "ctrl-c" else signal.SIGKILL)
    _, stderr = process.communicate(timeout=120)
    if how == "ctrl-c":
        assert process.returncode == 130 and "toonprep: interrupted" in stderr and "Traceback" not in stderr
        assert leftovers(out) == []  # the writers in flight finished or cleaned up
    else:
        assert process.returncode == -signal.SIGKILL
    _old_or_new(out, old, reference)
    replaced = sorted(name for name, value in digests(out).items() if value == reference[name])
    assert 1 <= len(replaced) < COUNT, "the interruption did not fall inside the batch"
    done = [name for name in _entries_hold(out) if digests(out)[name] == reference[name]]
    assert set(done) <= set(replaced)
    _finish(capsys, root, pipeline, out, reference, done)


def test_a_killed_pool_worker_is_replaced_and_its_asset_redone(slow_batch, tmp_path):
    root, pipeline, reference = slow_batch
    out = tmp_path / "build"
    process = toonprep(["run", str(pipeline), str(root / "assets"), "-o", str(out), "-j", "2", "--json"])
    assert wait_for_outputs(out, 1, process) >= 1 and process.poll() is None
    workers = [pid for pid in _children(process.pid) if b"resource_tracker" not in _cmdline(pid)]
    assert workers, "no pool worker found"
    deadline = time.monotonic() + 30
    while not (running := [pid for pid in workers if _state(pid) == "R"]):  # busy with an asset, not waiting
        assert process.poll() is None and time.monotonic() < deadline, "no pool worker was seen running"
        time.sleep(0.002)
    os.kill(running[0], signal.SIGKILL)
    stdout, stderr = process.communicate(timeout=300)
    assert process.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary["counts"]["failed"] == 0 and summary["counts"]["retried"] >= 1
    assert digests(out) == reference and leftovers(out) == []


def _children(pid: int) -> list[int]:
    return [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]


def _state(pid: int) -> str:
    """The process state letter from /proc (R running, S sleeping, ...); "" once it is gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return ""


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def test_a_full_disk_fails_each_asset_in_one_line_and_keeps_the_old_outputs(tmp_path):
    assets, out = tmp_path / "assets", tmp_path / "build"
    write_assets(assets, 3)
    assert main(["run", str(write_pipeline(tmp_path)), str(assets), "-o", str(out), "-q"]) == 0
    old = digests(out)
    entries = _entries_hold(out)
    bigger = write_pipeline(tmp_path, FAST_PIPELINE + '[[step]]\nname = "extract-edges"\n', "bigger.toml")

    def small_disk() -> None:  # writes past 4 KiB fail with EFBIG, as a full disk fails them
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))

    process = toonprep(["run", str(bigger), str(assets), "-o", str(out)], preexec_fn=small_disk)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 2 and "Traceback" not in stderr
    warnings = [line for line in stderr.splitlines() if line.startswith("toonprep: warning:")]
    assert len(warnings) == 3 and all("cannot write" in w and "File too large" in w for w in warnings), stderr
    assert digests(out) == old and leftovers(out) == []
    assert entries and _entries_hold(out) == []  # the stale entries went when their assets were scheduled
    assert main(["run", str(bigger), str(assets), "-o", str(out), "-q"]) == 0  # room again: all redone
    assert all(value != old[name] for name, value in digests(out).items())
