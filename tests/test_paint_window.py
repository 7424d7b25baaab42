"""toonprep paint in its window, driven as an artist would: Xvfb, real X input (xdotool), pictures from the X server.

Oracles: the files the window writes (output, autosave) read back and replayed headless through ``--strokes``
(byte-identical), the Khronos validator, pixels before and after, process exit codes and signals.
Skips without Xvfb/xdotool/import unless TOONPREP_REQUIRE_DISPLAY=1.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import validator
from test_paint import big_quad_document, sphere_document
from test_view_desktop import CLI, Window, xserver  # noqa: F401  (the fixture)

from toonprep.gltf import load
from toonprep.paint import Brush, load_strokes
from toonprep_cli.main import main

SIZE = "320x240"


def changed(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels that differ visibly."""
    return float((np.abs(a.astype(int) - b.astype(int)).sum(axis=2) > 30).mean())


def wait_for(predicate, timeout: float = 40.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.1)


def paint_window(env, model: Path, *args: str) -> Window:
    return Window(env, ["paint", str(model), "--size", SIZE, *args], "toonprep paint", model.parent)


def recording_ball(folder: Path) -> tuple[Path, Path, Path, Path]:
    """A sphere saved as ``folder/ball.glb``, and the paths a session on it writes: (model, output, --record file,
    autosave)."""
    model = folder / "ball.glb"
    sphere_document().save(model)
    return model, folder / "ball.toon.glb", folder / "ball.strokes.json", folder / "ball.toon.glb.paint-recovery.json"


def test_a_fast_stroke_autosaves_without_gaps_and_q_saves_what_replays(xserver, tmp_path):  # noqa: F811
    model, out, record, recovery = recording_ball(tmp_path)
    window = paint_window(xserver, model, "--radius", "0.25", "--strength", "1", "--direction", "1,0,0",
                          "--record", str(record))
    try:
        window.keys("h")
        before = window.picture()
        window.drag((150, 120), (215, 105))  # one big jump: a fast stroke
        wait_for(recovery.exists)
        (stroke,) = load_strokes(recovery, Brush())
        points = np.array(stroke.points)
        gaps = np.linalg.norm(np.diff(points, axis=0), axis=1)
        assert len(points) >= 5 and gaps.max() <= 0.25 * 0.25 * 1.01  # a quarter radius apart, none missing
        assert np.allclose(np.linalg.norm(points, axis=1), 1.0, atol=0.02)  # on the surface
        assert changed(window.picture(), before) > 0.01  # the stroke shows
        code, _, err = window.close("q")
        assert code == 0, err
    finally:
        window.kill()
    assert out.exists() and not recovery.exists()  # q saved; the autosave is gone with the saved session
    replay = tmp_path / "replay.glb"
    assert main(["paint", str(model), "-o", str(replay), "--strokes", str(record), "-q"]) == 0
    assert replay.read_bytes() == out.read_bytes()
    report = validator.validate_many([out])[out]
    assert report["errors"] == 0 and report["warnings"] == 0
    assert [i for i in report["issues"] if i["code"] == "UNUSED_OBJECT"] == []  # layer starts are vertex attributes


def test_ctrl_c_keeps_the_finished_strokes_and_the_next_start_offers_them(xserver, tmp_path):  # noqa: F811
    model = tmp_path / "ball.glb"
    sphere_document().save(model)
    out, recovery = tmp_path / "ball.toon.glb", tmp_path / "ball.toon.glb.paint-recovery.json"
    window = paint_window(xserver, model, "--radius", "0.3", "--strength", "1", "--direction", "0,1,0")
    try:
        window.drag((150, 120), (170, 125))
        wait_for(recovery.exists)
        window.process.send_signal(signal.SIGINT)
        code, _, err = window.close()
        assert code == 0 and "interrupted: nothing saved" in err
    finally:
        window.kill()
    assert not out.exists() and len(load_strokes(recovery, Brush())) == 1
    offered = paint_window(xserver, model)
    try:
        code, _, err = offered.close("q")
    finally:
        offered.kill()
    assert code == 0 and "--recover" in err and recovery.exists()  # offered; nothing painted, so still there
    strokes = tmp_path / "kept.json"
    strokes.write_bytes(recovery.read_bytes())
    recovered = paint_window(xserver, model, "--recover")
    try:
        code, _, err = recovered.close("q")
    finally:
        recovered.kill()
    assert code == 0, err
    replay = tmp_path / "replay.glb"
    assert main(["paint", str(model), "-o", str(replay), "--strokes", str(strokes), "-q"]) == 0
    assert out.read_bytes() == replay.read_bytes() and not recovery.exists()


def test_a_lost_x_connection_keeps_every_finished_stroke(xserver, tmp_path):  # noqa: F811
    """The X server goes away mid-session (its own Xvfb, killed): the process ends, the autosave holds the stroke."""
    read, write = os.pipe()
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "640x480x24", "-nolisten", "tcp"],
                              pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as pipe:
        env = {**xserver, "DISPLAY": ":" + pipe.readline().strip()}
    model = tmp_path / "ball.glb"
    sphere_document().save(model)
    recovery = tmp_path / "ball.toon.glb.paint-recovery.json"
    window = paint_window(env, model, "--radius", "0.3", "--strength", "1", "--direction", "0,1,0")
    try:
        window.drag((150, 120), (170, 125))
        wait_for(recovery.exists)
        server.kill()
        server.wait(10)
        window.process.wait(30)  # gone with its display
    finally:
        window.kill()
        server.kill()
    assert len(load_strokes(recovery, Brush())) == 1 and not (tmp_path / "ball.toon.glb").exists()


def test_the_first_mask_stroke_shows_in_a_shaded_mask_view(xserver, tmp_path):  # noqa: F811
    model = tmp_path / "ball.glb"
    sphere_document().save(model)
    window = paint_window(xserver, model, "--radius", "0.3", "--strength", "1")
    try:
        window.keys("h")
        toon = window.picture()
        window.keys("5")  # the mask brush shows the mask channel
        mask = window.picture()
        assert changed(mask, toon) > 0.05
        ball = mask[60:180, 110:210].reshape(-1, 3)
        assert len(np.unique(ball // 8, axis=0)) >= 2  # toon bands still shade the (all-neutral) mask
        window.drag((160, 120), (175, 120))
        assert changed(window.picture(), mask) > 0.005  # the default value (0) over the neutral 1 shows
        code, _, err = window.close("q")
        assert code == 0, err
    finally:
        window.kill()
    alpha = load(tmp_path / "ball.toon.glb").primitives(False)[0].attribute("COLOR_0")[:, 3]
    assert alpha.min() < 0.05 and alpha.max() == 1.0


def test_light_mode_shows_in_the_status_line_and_r_returns_to_the_start_view(xserver, tmp_path):  # noqa: F811
    model = tmp_path / "ball.glb"
    sphere_document().save(model)
    window = paint_window(xserver, model)
    try:
        status = window.picture()
        window.keys("l")  # the light follows the camera: the status line says so
        assert changed(window.picture()[150:, :], status[150:, :]) > 0.001
        window.keys("l", "h")
        start = window.picture()
        window.drag((5, 5), (60, 40))  # off the surface: the camera turns
        assert changed(window.picture(), start) > 0.01
        window.keys("r")
        assert changed(window.picture(), start) == 0.0
        window.close("q")
    finally:
        window.kill()


def test_a_click_inside_a_face_larger_than_the_brush_changes_pixels(xserver, tmp_path):  # noqa: F811
    model = tmp_path / "quad.glb"
    big_quad_document().save(model)
    window = paint_window(xserver, model, "--camera", "0,0", "--radius", "0.5", "--strength", "1",
                          "--direction", "1,0,0")
    try:
        window.keys("h")
        before = window.picture()
        window.drag((150, 130))  # a click: press and release in place, far from every vertex
        assert changed(window.picture(), before) > 0.01
        window.close("q")
    finally:
        window.kill()
    assert (tmp_path / "quad.toon.glb").exists()


def test_an_unreachable_display_is_one_line_and_exit_2(tmp_path):
    model = tmp_path / "ball.glb"
    sphere_document().save(model)
    env = {**os.environ, "DISPLAY": ":987"}
    done = subprocess.run([*CLI, "paint", str(model)], env=env, capture_output=True, text=True, timeout=60)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and "cannot be reached" in lines[0], lines
    assert not (tmp_path / "ball.toon.glb").exists()


def test_a_gltf_with_external_images_paints_into_a_glb_that_embeds_them(tmp_path):
    from conftest import MODELS

    source = MODELS / "BoxTextured.glb"
    if not source.is_file():
        pytest.skip("real model corpus not found")
    gltf = tmp_path / "box.gltf"
    doc = load(source)
    doc.save(gltf)
    data = json.loads(gltf.read_text())
    for index, image in enumerate(data["images"]):  # the images as files beside the .gltf
        (tmp_path / f"image{index}.png").write_bytes(doc.image_bytes(index)[0])
        image.pop("bufferView")
        image["uri"] = f"image{index}.png"
    gltf.write_text(json.dumps(data))
    strokes = tmp_path / "s.json"
    strokes.write_text(json.dumps({"format": "toonprep-strokes", "version": 1, "strokes": [
        {"brush": "toward", "radius": 0.5, "strength": 1.0, "direction": [0, 1, 0], "points": [[0.5, 0.5, 0.5]]}]}))
    out = tmp_path / "box.glb"
    assert main(["paint", str(gltf), "-o", str(out), "--strokes", str(strokes), "-q"]) == 0
    images = load(out).json["images"]
    assert images and all("uri" not in image and "bufferView" in image for image in images)
    assert load(out).image_bytes(0) == load(source).image_bytes(0)


@pytest.mark.parametrize("channel, value, points", [
    ("color.r", 0.0, [(140, 110), (160, 115), (180, 120)]),  # bake-masks' shadow offset 0: the ball darkens
    ("color.a", 1.0, [(int(160 + 104 * np.cos(a)), int(120 + 104 * np.sin(a)))  # the width mask, 0.2..0.36 by
                      for a in np.radians(np.linspace(120, 240, 9))]),  # curvature, to 1 along the left rim
])
def test_a_bake_masks_stroke_shows_in_the_toon_view_before_it_is_saved(xserver, tmp_path, channel,  # noqa: F811
                                                                        value, points):
    """Painting bake-masks' masks (COLOR_0 R offset, A width under --preset guilty-gear) with the toon shading on
    changes the picture at once, and the picture is what the saved file renders."""
    plain, model = tmp_path / "ball.glb", tmp_path / "gg.glb"
    sphere_document().save(plain)
    assert main(["bake-masks", str(plain), "-o", str(model), "--preset", "guilty-gear", "--shadow-offset", "ao",
                 "--outline-width", "curvature", "--rays", "16", "-q"]) == 0
    out = tmp_path / "gg.toon.glb"
    window = paint_window(xserver, model, "--brush", "mask", "--mask-channel", channel, "--value", str(value),
                          "--radius", "0.4", "--strength", "1")
    try:
        window.keys("h", "c")  # the mask brush starts on the mask view: c shows the toon shading
        before = window.picture()
        window.drag(*points)
        live = window.picture()
        assert not out.exists()  # nothing saved yet ...
        assert changed(live, before) > 0.0015  # ... and the stroke shows
        if channel == "color.r":  # an offset below 0.5 darkens
            moved = np.abs(live.astype(int) - before.astype(int)).sum(axis=2) > 30
            assert live[moved].astype(int).sum() < before[moved].astype(int).sum()
        code, _, err = window.close("q")
        assert code == 0, err
    finally:
        window.kill()
    saved = load(out).primitives(False)[0].attribute("COLOR_0")[:, "rgba".index(channel[-1])]
    assert np.isclose(saved.min() if value == 0.0 else saved.max(), value, atol=0.01)
    shot = tmp_path / "saved.png"  # the saved file, rendered headless as the window draws it
    assert main(["paint", str(out), "--screenshot", str(shot), "--size", SIZE, "-q"]) == 0
    from PIL import Image

    assert changed(live, np.asarray(Image.open(shot).convert("RGB"))) < 0.005
