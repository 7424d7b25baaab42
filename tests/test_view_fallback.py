"""The desktop window under trouble: a machine too slow for the drag budget, and a display that goes away.

1. The half-size drag fallback (:data:`toonprep.window.DRAG_FRAME_BUDGET`): a real window on the module's Xvfb,
   built in a Python process of its own (:func:`drive`) and driven through VTK's interactor events (what the X
   event loop calls) and the window's own render, with the budget set so small that this machine misses it, or so
   large that it meets it (the frame times are measured, not faked). Oracles: the pictures the X server shows
   (ImageMagick's ``import``) against the renderer's own frames for the same camera, and the still frame after
   release against ``toonprep preview`` run with the command line the window prints.
2. A display that goes away: an Xvfb that ends once the display check has closed its connection (``-terminate``,
   before the window opens) or is killed while the window is open: one ``toonprep: error: ...`` line and exit
   status 2 (paint: nothing saved, the autosave kept and named).
3. Windows opened and closed one after another in one process: the process's sockets stay as many (each close
   closes the X connection the window opened for VTK).

Skips without Xvfb/xdotool/import unless TOONPREP_REQUIRE_DISPLAY=1 (as tests/test_view_desktop.py).
"""

from __future__ import annotations

import io
import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_paint import sphere_document
from test_view_desktop import CLI, Window, assert_same_picture, shapes_document, xserver  # noqa: F401

import toonprep.window
from toonprep.gltf import load
from toonprep.paint import Brush, load_strokes
from toonprep.preview.renderer import RenderOptions
from toonprep.window import Panel, ToonWindow

SIZE = (320, 240)  # even: a half-size frame enlarged is exactly blocks of 2 x 2


def drive(model: str, out: str, budget: float, count: int) -> None:
    """In a process of its own (``python -c``; a VTK that made an offscreen window before keeps making them): a
    ToonWindow on ``model`` (HUD off) with :data:`DRAG_FRAME_BUDGET` = ``budget`` seconds, ``count`` drags
    (:func:`drag`); writes ``out/drags.npz``: per drag the picture held, the still frame after release and the
    renderer's full- and half-size drag frames for that camera, and ``out/drags.json``: per drag the frames shown
    through shared memory and the preview command line."""
    toonprep.window.DRAG_FRAME_BUDGET = budget
    window = ToonWindow([Panel(Path(model).name, load(model), Path(model))], RenderOptions(size=SIZE, samples=None),
                        show_hud=False)
    window.render()
    pictures, records = {}, []
    for n in range(count):
        pictures[f"held{n}"], direct, pictures[f"still{n}"] = drag(window, dict(os.environ))
        pictures[f"full{n}"] = window.frame(fast=True)[..., :3]
        pictures[f"half{n}"] = window.frame(fast=True, scale=0.5)[..., :3]
        records.append({"direct": direct, "command": window.preview_command()})
    window.close()
    np.savez(Path(out) / "drags.npz", **pictures)
    (Path(out) / "drags.json").write_text(json.dumps(records))


def drags(env: dict, model: Path, out: Path, budget: float, count: int) -> tuple[dict, list[dict]]:
    """:func:`drive` run on the display of ``env``: (its pictures, its records)."""
    code = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import test_view_fallback as t; "
            f"t.drive({str(model)!r}, {str(out)!r}, {budget!r}, {count})")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    with np.load(out / "drags.npz") as data:
        pictures = dict(data)
    return pictures, json.loads((out / "drags.json").read_text())


def preview(command: str, out: Path) -> np.ndarray:
    """``toonprep preview`` run as a process with the window's command line: its picture (H, W, 3)."""
    from PIL import Image

    words = shlex.split(command.split("   #")[0])
    assert words[:2] == ["toonprep", "preview"]
    subprocess.run([*CLI, *words[1:], "-o", str(out), "-q"], check=True, timeout=120)
    return np.asarray(Image.open(out).convert("RGB"))


def shown(window: ToonWindow, env: dict) -> np.ndarray:
    """What the X server shows in the window now: (H, W, 3) uint8."""
    from PIL import Image

    data = subprocess.run(["import", "-window", str(toonprep.window._window_id(window.window)), "png:-"], env=env,
                          capture_output=True, check=True).stdout
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def drag(window: ToonWindow, env: dict, moves: int = 8) -> tuple[np.ndarray, int, np.ndarray]:
    """A left drag (orbit) of ``moves`` pointer steps through VTK's interactor events, each followed by the
    window's render as its timer does: (the picture shown while the button is still held, once the frame of the
    last camera is in, the number of drag frames that went through X shared memory, the picture shown after
    release: the still frame)."""
    events = window.interactor
    x, y = 160, 120
    events.SetEventInformation(x, y, 0, 0)
    events.LeftButtonPressEvent()
    direct = window.direct_frames
    for _ in range(moves):
        x += 5
        events.SetEventInformation(x, y, 0, 0)
        events.MouseMoveEvent()
        window.render()
    window.render()  # no motion since: the frame of the last camera (pipelined) is shown, nothing new drawn
    assert window._pending is None
    held = shown(window, env)
    direct = window.direct_frames - direct
    events.LeftButtonReleaseEvent()
    window.render()
    return held, direct, shown(window, env)


def blocks(picture: np.ndarray) -> float:
    """Fraction of the aligned 2 x 2 blocks whose four pixels are not all one colour."""
    p = picture.astype(int)
    corners = (p[0::2, 0::2], p[0::2, 1::2], p[1::2, 0::2], p[1::2, 1::2])
    return float(np.any([np.any(c != corners[0], axis=2) for c in corners[1:]], axis=0).mean())


def enlarged(frame: np.ndarray) -> np.ndarray:
    return np.repeat(np.repeat(frame, 2, axis=0), 2, axis=1)


def test_a_missed_budget_makes_later_drags_half_size_and_the_still_frame_stays_full(xserver, tmp_path):  # noqa: F811
    model = shapes_document(tmp_path / "f.glb")
    p, records = drags(xserver, model, tmp_path, 1e-6, 3)  # no machine draws a frame in a microsecond
    assert records[0]["direct"] >= 2 and np.array_equal(p["held0"], p["full0"])  # full size: the speed unknown yet
    assert blocks(p["held0"]) > 0.02  # edges cut through 2 x 2 blocks at full size
    for n in (1, 2):  # every drag after the slow one
        assert blocks(p[f"held{n}"]) == 0.0, n  # blocky: every pixel of a half-size frame shown 2 x 2 ...
        assert np.array_equal(p[f"held{n}"], enlarged(p[f"half{n}"])), n  # ... the renderer's half-size frame
        assert records[n]["direct"] >= 2, n  # through X shared memory, as the full-size drag frames
        assert blocks(p[f"still{n}"]) > 0.02, n  # on release: the full-size still frame, preview's picture
        assert_same_picture(p[f"still{n}"], preview(records[n]["command"], tmp_path / f"p{n}.png"))
        assert (np.abs(p[f"held{n}"].astype(int) - p[f"still{n}"]).sum(axis=2) > 30).mean() > 0.005, n


def test_drags_stay_full_size_while_the_budget_is_met(xserver, tmp_path):  # noqa: F811
    model = shapes_document(tmp_path / "m.glb")
    p, records = drags(xserver, model, tmp_path, 1000.0, 3)  # seconds: met by any machine
    for n in range(3):
        assert records[n]["direct"] >= 2, n
        assert blocks(p[f"held{n}"]) > 0.02 and np.array_equal(p[f"held{n}"], p[f"full{n}"]), n
    assert_same_picture(p["still2"], preview(records[2]["command"], tmp_path / "p.png"))


def private_xvfb(*extra: str) -> tuple[subprocess.Popen, dict]:
    """An Xvfb of this test's own (``extra``: more of its options) and the environment that names it. (The tests
    that kill one also take the ``xserver`` fixture: it skips them where the tools are missing.)"""
    read, write = os.pipe()
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "640x480x24", "-nolisten", "tcp",
                               *extra], pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as pipe:
        number = pipe.readline().strip()
    assert number.isdigit(), "Xvfb did not start"
    return server, {**os.environ, "DISPLAY": f":{number}"}


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("toonprep: error: "), err
    return lines[0]


@pytest.mark.parametrize("command", ["view", "paint"])
def test_a_display_that_ends_before_the_window_opens_is_one_line_and_exit_2(xserver, tmp_path,  # noqa: F811
                                                                            command):
    """Xvfb -terminate ends when its last client leaves: the display check's connection answers and closes, and
    the window then finds no X server (VTK falls back to an offscreen window, whose context broke the renderer's:
    "internal error: cannot create renderbuffer")."""
    model = tmp_path / "ball.glb"
    sphere_document().save(model)
    server, env = private_xvfb("-terminate")
    try:
        done = subprocess.run([*CLI, command, str(model), "--size", "320x240"], env=env, cwd=tmp_path,
                              capture_output=True, text=True, timeout=120)
        assert server.wait(10) is not None
    finally:
        server.kill()
    line = one_error_line(done.stderr)
    assert done.returncode == 2 and f"the display {env['DISPLAY']!r} went away before the window opened" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ball.glb"]  # nothing written


@pytest.mark.parametrize("command", ["view", "paint"])
def test_a_display_killed_while_the_window_is_open_is_one_line_and_exit_2(xserver, tmp_path,  # noqa: F811
                                                                          command):
    """The X server is killed with the window open (paint: after one finished stroke): one line, exit 2, paint's
    autosave kept with that stroke and named in the line, no output written."""
    model = tmp_path / "ball.glb"
    sphere_document().save(model)
    recovery = tmp_path / "ball.toon.glb.paint-recovery.json"
    server, env = private_xvfb()
    extra = ["--radius", "0.3", "--strength", "1", "--direction", "0,1,0"] if command == "paint" else []
    window = Window(env, [command, str(model), "--size", "320x240", *extra], f"toonprep {command}", tmp_path)
    try:
        if command == "paint":
            window.drag((150, 120), (170, 125))
            deadline = time.monotonic() + 40
            while not recovery.exists():
                assert time.monotonic() < deadline, "no autosave"
                time.sleep(0.1)
        server.terminate()  # the X server ends (SIGTERM: it leaves no lock file behind in /tmp)
        server.wait(10)
        code, _, err = window.close(timeout=60)
    finally:
        window.kill()
        server.kill()
    line = one_error_line(err)
    assert code == 2 and f"the display {env['DISPLAY']!r} went away while the window was open" in line, line
    if command == "paint":
        assert f"not saved; {recovery} holds the finished strokes: --recover" in line
        assert len(load_strokes(recovery, Brush())) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["ball.glb"] + [recovery.name] * (command == "paint"))


def open_and_close(model: str, out: str, count: int) -> None:
    """In a process of its own (:func:`drive`): ``count`` windows on ``model`` one after another, each rendered and
    closed, every other one through its event loop (:meth:`ToonWindow.run`, closed by the q key as a user would)
    and the others directly; writes ``out/sockets.json``: the process's open sockets after each close."""
    sockets = []
    for n in range(count):
        window = ToonWindow([Panel(Path(model).name, load(model), Path(model))],
                            RenderOptions(size=SIZE, samples=None), show_hud=False)
        if n % 2:
            window.interactor.AddObserver("TimerEvent", lambda *_, w=window: w.key("q"))
            window.run()
        else:
            window.render()
            window.close()
        assert window.frames >= 1, n
        assert not window.interactor.GetInitialized(), n  # finalised: out of the set VTK's later loops poll
        sockets.append(sum(os.readlink(f"/proc/self/fd/{fd}").startswith("socket:")
                           for fd in os.listdir("/proc/self/fd") if os.path.exists(f"/proc/self/fd/{fd}")))
    (Path(out) / "sockets.json").write_text(json.dumps(sockets))


def test_closed_windows_leave_no_x_connection_behind(xserver, tmp_path):  # noqa: F811
    """A long-lived process (a notebook, a test suite) opening and closing windows: each close also closes the X
    connection the window opened for VTK, so the process's sockets do not grow with the windows it showed."""
    model = shapes_document(tmp_path / "s.glb")
    code = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import test_view_fallback as t; "
            f"t.open_and_close({str(model)!r}, {str(tmp_path)!r}, 6)")
    done = subprocess.run([sys.executable, "-c", code], env=xserver, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    sockets = json.loads((tmp_path / "sockets.json").read_text())
    assert len(sockets) == 6 and sockets == [sockets[0]] * 6, sockets  # flat: each close closed its connection
