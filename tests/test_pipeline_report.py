"""`toonprep run --report`: report.json, and index.html opened in a real headless browser (rows, pictures, filter).

The pictures are the previewer's (a real EGL render); without OpenGL the report is still written and says why it
has no pictures.
"""

from __future__ import annotations

import json
import os

import browser
import numpy as np
import validator
from pipeline_assets import toonprep, write_assets, write_pipeline

from toonprep.demo import demo_document
from toonprep.preview.images import decode_image
from toonprep_cli.main import main


def _report_run(capsys, pipeline, assets, out, report) -> tuple[int, dict]:
    status = main(["run", str(pipeline), str(assets), "-o", str(out), "--report", str(report), "--json"])
    return status, json.loads(capsys.readouterr().out)


def test_report_page_shows_every_asset_and_filters(tmp_path, capsys, renderer):
    assets, out, report = tmp_path / "assets", tmp_path / "build", tmp_path / "report"
    write_assets(assets, 2)
    demo_document().save(assets / "robot.glb")  # split normals: the hull outline tears before the bake
    (assets / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00\xff\x00\x00\x00")
    pipeline = write_pipeline(tmp_path)
    assert _report_run(capsys, pipeline, assets, out, report)[0] == 2
    first = json.loads((report / "report.json").read_text())
    robot_picture = next(f["picture"] for f in first["files"] if f["input"].endswith("robot.glb"))
    picture_time = os.stat(robot_picture).st_mtime_ns
    lost = next(f["picture"] for f in first["files"] if f["input"].endswith("a00.glb"))
    os.unlink(lost)  # a cached asset without its picture: only the picture is made again

    (assets / "a01.glb").write_bytes((assets / "a01.glb").read_bytes() + b"    ")  # changed
    write_assets(tmp_path / "more", 3)
    (tmp_path / "more" / "a02.glb").rename(assets / "new.glb")  # new
    status, summary = _report_run(capsys, pipeline, assets, out, report)
    assert status == 2
    assert summary == json.loads((report / "report.json").read_text())  # --json prints the report's data
    statuses = {f["input"].rsplit("/", 1)[1]: f["status"] for f in summary["files"]}
    assert statuses == {"a00.glb": "cached", "a01.glb": "changed", "broken.glb": "failed", "new.glb": "new",
                        "robot.glb": "cached"}
    assert summary["pictures"] == "4 rendered"
    robot = next(f for f in summary["files"] if f["input"].endswith("robot.glb"))
    assert robot["picture"] == robot_picture and os.stat(robot_picture).st_mtime_ns == picture_time  # reused
    a00 = next(f for f in summary["files"] if f["input"].endswith("a00.glb"))
    assert a00["status"] == "cached" and a00["picture"] == lost and os.path.isfile(lost)
    assert robot["changes"][0] == "bake-outline-normals: 3 primitives, 1089 vertices, 950 changed"
    if validator.available():
        assert all(f["validator"]["errors"] == 0 for f in summary["files"] if f["status"] != "failed")
    else:
        assert summary["validator"].startswith("not installed")

    image = decode_image(open(robot_picture, "rb").read())  # before | after, one camera
    before, after = np.split(image[..., :3].astype(int), 2, axis=1)
    assert (before != 255).any() and (after != 255).any()
    assert np.abs(before - after).sum(axis=2).astype(bool).mean() > 0.002  # the outline differs
    assert sorted(p.name for p in (report / "images").iterdir()) == sorted(
        os.path.basename(f["picture"]) for f in summary["files"] if "picture" in f)

    rows = "[...document.querySelectorAll('tr.asset')].filter(r => !r.hidden).map(r => r.dataset.status)"
    loaded = "[...document.images].map(i => i.complete && i.naturalWidth > 0)"
    with browser.serve(report) as base:
        result = browser.run(base + "index.html", [
            {"eval": rows, "name": "all"},
            {"eval": loaded, "name": "images"},
            {"click": "button[data-filter=failed]"},
            {"eval": rows, "name": "failed"},
            {"eval": "document.querySelector('tr.asset:not([hidden]) .error').textContent", "name": "error"},
            {"click": "button[data-filter=cached]"},
            {"eval": rows, "name": "cached"},
            {"click": "button[data-filter=all]"},
            {"eval": rows, "name": "again"},
            {"screenshot": "report.png"},
        ], out_dir=tmp_path / "browser", viewport=(1200, 900))
    assert result.results["all"] == [f["status"] for f in summary["files"]]
    assert result.results["images"] == [True] * 4
    assert result.results["failed"] == ["failed"]
    assert result.results["error"].startswith("truncated GLB")
    assert result.results["cached"] == ["cached", "cached"]
    assert result.results["again"] == result.results["all"]
    assert result.console_errors == [] and result.blocked == [] and result.failed == []


def test_without_opengl_the_report_says_why_it_has_no_pictures(tmp_path):
    assets, report = tmp_path / "assets", tmp_path / "report"
    write_assets(assets, 2)
    no_gl = {"__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent/egl_vendor.json"}  # libglvnd finds no EGL driver
    process = toonprep(["run", str(write_pipeline(tmp_path)), str(assets), "-o", str(tmp_path / "build"),
                        "--report", str(report), "--json"], env=no_gl)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary["pictures"].startswith("none: no OpenGL 3.3 context could be made through EGL")
    assert summary["counts"]["new"] == 2 and not (report / "images").exists()
    page = (report / "index.html").read_text()
    assert page.count('<tr class="asset"') == 2 and "none: no OpenGL 3.3 context" in page
