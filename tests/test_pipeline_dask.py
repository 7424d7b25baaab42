"""`toonprep run --scheduler`: a real dask.distributed scheduler and workers on 127.0.0.1, one of them killed mid-batch.

Outputs are compared byte for byte with a local run of the same pipeline; the asset the dead worker held is redone
elsewhere and the results say so; a broken asset fails alone.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from pipeline_assets import digests, leftovers, slow_pipeline, toonprep, wait_for_outputs, write_assets, write_pipeline

from toonprep_cli.main import main

distributed = pytest.importorskip("distributed")


@pytest.fixture
def cluster(tmp_path):
    """A scheduler and two single-threaded workers without nannies (a killed worker stays dead), as subprocesses."""
    scheduler_file = tmp_path / "scheduler.json"
    common = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True}
    processes = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                   "--port", "0", "--no-dashboard", "--scheduler-file", str(scheduler_file)], **common)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.is_file():
            assert time.monotonic() < deadline, "the dask scheduler did not start"
            time.sleep(0.05)
        for name in ("w0", "w1"):
            processes.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file", str(scheduler_file),
                 "--nthreads", "1", "--no-nanny", "--no-dashboard", "--name", name, "--host", "127.0.0.1"],
                **common))
        client = distributed.Client(scheduler_file=str(scheduler_file), timeout="30s")
        client.wait_for_workers(2, timeout=60)
        yield client
        client.close()
    finally:
        for process in processes:
            if process.poll() is None:
                process.kill()
            process.wait(timeout=30)


def test_a_worker_killed_mid_batch_is_survived_with_identical_outputs(cluster, tmp_path):
    assets = tmp_path / "assets"
    write_assets(assets, 8)
    (assets / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00\xff\x00\x00\x00")
    pipeline = slow_pipeline(tmp_path)
    assert main(["run", str(pipeline), str(assets), "-o", str(tmp_path / "local"), "-q", "--keep-going"]) == 0
    reference = digests(tmp_path / "local")

    out = tmp_path / "farm"
    address = cluster.scheduler.address
    process = toonprep(["run", str(pipeline), str(assets), "-o", str(out), "--scheduler", address, "--json"])
    wait_for_outputs(out, 1, process)
    busy = {}
    deadline = time.monotonic() + 30
    while not busy:  # a worker that holds a toonprep task right now
        busy = {w: keys for w, keys in cluster.processing().items() if any("toonprep" in str(k) for k in keys)}
        assert process.poll() is None and time.monotonic() < deadline, "the batch ended before a worker was killed"
        time.sleep(0.01)
    victim = next(iter(busy))
    os.kill(cluster.run(os.getpid, workers=[victim])[victim], signal.SIGKILL)
    stdout, stderr = process.communicate(timeout=300)

    assert process.returncode == 2, stderr  # the broken asset
    summary = json.loads(stdout)
    assert summary["counts"]["failed"] == 1 and summary["counts"]["retried"] >= 1
    broken = [f for f in summary["files"] if f["status"] == "failed"]
    assert [f["input"] for f in broken] == [str(assets / "broken.glb")]
    assert broken[0]["error"].startswith("truncated GLB")
    retried = [f for f in summary["files"] if f.get("retried")]
    assert retried and all(f["status"] == "new" and f["worker"] != victim for f in retried)
    assert digests(out) == reference and leftovers(out) == []
    for result in summary["files"]:  # the log says which worker did what
        if result["status"] == "new":
            assert result["worker"].startswith("tcp://127.0.0.1:")
            assert f"{result['output']} (not in the cache; {result['worker']}," in stderr
    assert "retried after 1 worker death(s)" in stderr


def test_local_cluster_gives_the_bytes_of_a_local_run(tmp_path, capsys):
    write_assets(tmp_path / "assets", 4)
    pipeline = write_pipeline(tmp_path)
    assert main(["run", str(pipeline), str(tmp_path / "assets"), "-o", str(tmp_path / "local"), "-q"]) == 0
    status = main(["run", str(pipeline), str(tmp_path / "assets"), "-o", str(tmp_path / "farm"),
                   "--scheduler", "local:2", "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert status == 0 and summary["counts"]["new"] == 4
    assert summary["executor"].startswith("dask scheduler tcp://127.0.0.1:") and "(2 workers)" in summary["executor"]
    assert all(f["worker"].startswith("tcp://127.0.0.1:") for f in summary["files"])
    assert digests(tmp_path / "farm") == digests(tmp_path / "local")


@pytest.mark.parametrize(("address", "message"), [
    ("farm:8786", "--scheduler takes tcp://HOST:PORT or local:N"),
    ("local:0", "--scheduler local:N needs a worker count N >= 1"),
])
def test_bad_scheduler_addresses_are_one_line_errors(tmp_path, capsys, address, message):
    write_assets(tmp_path / "assets", 1)
    status = main(["run", str(write_pipeline(tmp_path)), str(tmp_path / "assets"), "-o", str(tmp_path / "o"),
                   "--scheduler", address])
    assert status == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
