"""toonprep view (the desktop window), driven as a user would: a real X server (Xvfb), real X input events
(xdotool), pictures read back from the X server (ImageMagick's ``import``).

Oracles: ``toonprep preview`` run with the command line the window prints for its picture (the window must show
what the offscreen previewer renders for the same settings), files changed on disk, process exit codes.
Skips without Xvfb/xdotool/import unless TOONPREP_REQUIRE_DISPLAY=1 (CI), where it fails instead.
"""

from __future__ import annotations

import io
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_paint import sphere_document, uv_sphere

from toonprep.gltf.build import add_material, add_mesh
from toonprep_cli.main import main

TOOLS = ("Xvfb", "xdotool", "import")
CLI = [sys.executable, "-m", "toonprep_cli.main"]
SIZE = (320, 240)


@pytest.fixture(scope="module")
def xserver():
    """A private Xvfb display for this module: the environment to run windows in."""
    missing = [tool for tool in TOOLS if shutil.which(tool) is None]
    if missing:
        message = f"no {', '.join(missing)} (Debian: xvfb xdotool imagemagick; scripts/test.sh installs them)"
        if os.environ.get("TOONPREP_REQUIRE_DISPLAY") == "1":
            pytest.fail(f"TOONPREP_REQUIRE_DISPLAY=1 but {message}")
        pytest.skip(message)
    read, write = os.pipe()
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x1024x24", "-nolisten", "tcp"],
                              pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as pipe:
        number = pipe.readline().strip()
    assert number.isdigit(), "Xvfb did not start"
    env = {**os.environ, "DISPLAY": f":{number}"}
    yield env
    server.terminate()
    server.wait(10)


class Window:
    """A toonprep window process on the X server, its X window id, and ways to poke and look at it."""

    def __init__(self, env: dict, argv: list[str], title: str, cwd: Path):
        self.env = env
        self.process = subprocess.Popen([*CLI, *argv], env=env, cwd=cwd, stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, text=True)
        self.id = self._find(title)

    def _find(self, title: str) -> str:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise AssertionError(f"the window process ended: {self.process.communicate()}")
            found = subprocess.run(["xdotool", "search", "--name", title], env=self.env, capture_output=True,
                                   text=True)
            if found.stdout.split():
                self.id = found.stdout.split()[-1]
                while not self.capture().any():  # black until the first frame (no background here is black)
                    assert time.monotonic() < deadline, "the window showed no frame"
                    time.sleep(0.2)
                return self.id
            time.sleep(0.2)
        raise AssertionError(f"no window named {title!r}")

    def xdotool(self, *args: str) -> None:
        subprocess.run(["xdotool", *args], env=self.env, check=True, capture_output=True)

    def keys(self, *names: str) -> None:
        """Key presses through XTEST (as a keyboard makes them), to the focused window."""
        self.xdotool("windowfocus", self.id)
        for name in names:
            self.xdotool("key", name)

    def drag(self, start: tuple[int, int], *points: tuple[int, int], modifier: str | None = None) -> None:
        """A left drag through window pixels (x, y from the top left), optionally holding a modifier key."""
        self.xdotool("windowfocus", self.id)
        self.xdotool("mousemove", "--window", self.id, str(start[0]), str(start[1]))
        if modifier:
            self.xdotool("keydown", modifier)
        self.xdotool("mousedown", "1")
        for x, y in points:
            self.xdotool("mousemove", "--window", self.id, str(x), str(y))
            time.sleep(0.05)
        self.xdotool("mouseup", "1")
        if modifier:
            self.xdotool("keyup", modifier)

    def capture(self) -> np.ndarray:
        """What the X server shows in the window now: (H, W, 3) uint8."""
        from PIL import Image

        data = subprocess.run(["import", "-window", self.id, "png:-"], env=self.env, capture_output=True,
                              check=True).stdout
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))

    def picture(self) -> np.ndarray:
        """The window's picture once it settled after the last event (three captures 0.3 s apart agree)."""
        time.sleep(0.3)
        shots = [self.capture()]
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            time.sleep(0.3)
            shots.append(self.capture())
            if len(shots) >= 3 and np.array_equal(shots[-1], shots[-2]) and np.array_equal(shots[-2], shots[-3]):
                break
        return shots[-1]

    def shot(self, folder: Path, count: int) -> str:
        """Press F12 and wait for screenshot number ``count``; returns the preview command the window printed."""
        self.keys("F12")
        deadline = time.monotonic() + 30
        while not list(folder.glob(f"*.view-{count}.png")) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert list(folder.glob(f"*.view-{count}.png")), "F12 wrote no screenshot"
        return read_command(self.process.stdout)

    def close(self, *keys: str, timeout: float = 30) -> tuple[int, str, str]:
        if keys:
            self.keys(*keys)
        try:
            out, err = self.process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            raise
        return self.process.returncode, out, err

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGKILL)
            self.process.wait(10)


def read_command(stream) -> str:
    """The next printed ``toonprep preview ...`` line."""
    while True:
        line = stream.readline()
        assert line, "the window printed no preview command"
        if line.strip().startswith("toonprep preview"):
            return line.strip()


def preview_of(command: str, out: Path) -> np.ndarray:
    """Run the window's preview command through the CLI: the offscreen picture (H, W, 3)."""
    from PIL import Image

    words = shlex.split(command.split("   #")[0])
    assert words[:2] == ["toonprep", "preview"]
    assert main([*words[1:], "-o", str(out), "-q"]) == 0
    return np.asarray(Image.open(out).convert("RGB"))


def assert_same_picture(window: np.ndarray, offscreen: np.ndarray) -> None:
    """The window's pixels are the offscreen render's, within rounding of the printed camera numbers."""
    assert window.shape == offscreen.shape
    differ = np.abs(window.astype(int) - offscreen.astype(int)).sum(axis=2) > 24
    assert differ.mean() < 0.005, f"{differ.mean():.2%} of the pixels differ"


def shapes_document(path: Path, colour=(0.9, 0.6, 0.3, 1.0)) -> Path:
    """A sphere and a box-ish sphere beside it: real outlines, bands and silhouettes to compare."""
    doc = sphere_document()
    positions, normals, tris = uv_sphere(8, 12)
    material = add_material(doc, "Other", colour)
    add_mesh(doc, "Small", {"POSITION": positions * np.float32(0.5) + np.float32([1.4, 0.0, 0.0]),
                            "NORMAL": normals}, tris, material=material)
    doc.save(path)
    return path


def test_the_window_shows_what_preview_renders_and_follows_keys_and_drags(xserver, tmp_path):
    model = shapes_document(tmp_path / "shapes.glb")
    window = Window(xserver, ["view", str(model), "--size", f"{SIZE[0]}x{SIZE[1]}", "--screenshot-dir",
                              str(tmp_path)], "toonprep view", tmp_path)
    try:
        with_hud = window.picture()
        window.keys("h")  # the HUD off: the bare picture
        command = window.shot(tmp_path, 1)
        picture = window.picture()
        assert (np.abs(with_hud.astype(int) - picture).sum(axis=2) > 30).mean() > 0.01  # the HUD was there
        assert_same_picture(picture, preview_of(command, tmp_path / "p1.png"))
        # Settings by key, the camera by an orbit drag, the light by a ctrl drag.
        window.keys("b", "x", "e", "m", "o", "w", "w")
        window.drag((160, 120), (200, 110), (230, 100))
        window.drag((160, 120), (120, 120), modifier="ctrl")
        second = window.shot(tmp_path, 2)
        for word in ("--bands 4", "--outline hull,screen", "--spec", "--rim", "--outline-source normal",
                     "--outline-width 3"):
            assert word in second, (word, second)
        assert "--camera 30,20," not in second and "--light 0.4,0.75,0.55" not in second
        moved = window.picture()
        assert_same_picture(moved, preview_of(second, tmp_path / "p2.png"))
        assert (np.abs(moved.astype(int) - picture).sum(axis=2) > 30).mean() > 0.05
        window.keys("r")  # the start view (settings stay)
        third = window.shot(tmp_path, 3)
        assert "--camera 30,20," in third
        code, _, err = window.close("q")
        assert code == 0, err
    finally:
        window.kill()


def test_two_models_share_the_camera_and_esc_closes(xserver, tmp_path):
    first = shapes_document(tmp_path / "a.glb")
    second = shapes_document(tmp_path / "b.glb", colour=(0.2, 0.5, 0.9, 1.0))
    window = Window(xserver, ["view", str(first), str(second), "--size", f"{2 * SIZE[0]}x{SIZE[1]}",
                              "--screenshot-dir", str(tmp_path)], "toonprep view", tmp_path)
    try:
        window.keys("h")
        window.drag((160, 120), (100, 140))
        command = window.shot(tmp_path, 1)
        assert f"--compare {second}" in command and f"--size {SIZE[0]}x{SIZE[1]}" in command
        picture = window.picture()
        assert_same_picture(picture, preview_of(command, tmp_path / "p.png"))
        left, right = picture[:, : SIZE[0]].astype(int), picture[:, SIZE[0]:].astype(int)
        assert (np.abs(left - right).sum(axis=2) > 30).mean() > 0.005  # the colours differ ...
        silhouette = (left.sum(axis=2) < 700) == (right.sum(axis=2) < 700)
        assert silhouette.mean() > 0.97  # ... seen from one camera
        code, _, err = window.close("Escape")
        assert code == 0, err
    finally:
        window.kill()


def test_watch_reloads_the_changed_file_and_keeps_the_camera(xserver, tmp_path):
    model = shapes_document(tmp_path / "m.glb")
    window = Window(xserver, ["view", str(model), "--watch", "--size", f"{SIZE[0]}x{SIZE[1]}",
                              "--screenshot-dir", str(tmp_path)], "toonprep view", tmp_path)
    try:
        window.keys("h")
        window.drag((160, 120), (220, 120))
        before_command = window.shot(tmp_path, 1)
        before = window.picture()
        time.sleep(1.1)  # a new modification time
        shapes_document(tmp_path / "new.glb", colour=(0.1, 0.8, 0.2, 1.0)).replace(model)
        time.sleep(2.0)  # polled twice a second
        after_command = window.shot(tmp_path, 2)
        after = window.picture()
        assert after_command == before_command  # same camera, same settings
        assert (np.abs(after.astype(int) - before).sum(axis=2) > 30).mean() > 0.01
        assert_same_picture(after, preview_of(after_command, tmp_path / "p.png"))
        window.close("q")
    finally:
        window.kill()


def corpus_window(env: dict, tmp_path: Path, name: str) -> tuple[Window, Path]:
    """The window on corpus model ``name`` (HUD off), or a skip without the corpus."""
    from conftest import MODELS

    source = MODELS / name
    if not source.is_file():
        pytest.skip("real model corpus not found")
    window = Window(env, ["view", str(source), "--size", f"{SIZE[0]}x{SIZE[1]}", "--screenshot-dir",
                          str(tmp_path)], "toonprep view", tmp_path)
    window.keys("h")
    return window, source


def test_animation_keys_pose_the_model_as_preview_pose(xserver, tmp_path):
    window, _ = corpus_window(xserver, tmp_path, "BoxAnimated.glb")
    try:
        rest = window.picture()
        window.keys(*["Right"] * 30)  # one second on
        command = window.shot(tmp_path, 1)
        assert "--pose 0:1" in command, command
        posed = window.picture()
        assert (np.abs(posed.astype(int) - rest).sum(axis=2) > 30).mean() > 0.01
        assert_same_picture(posed, preview_of(command, tmp_path / "p.png"))
        window.close("q")
    finally:
        window.kill()


def test_morph_weight_keys_change_the_shape_and_are_never_saved(xserver, tmp_path):
    window, source = corpus_window(xserver, tmp_path, "AnimatedMorphCube.glb")
    before_bytes = source.read_bytes()
    try:
        rest = window.picture()
        window.keys(*["Prior"] * 10)  # the first target's weight to 1
        command = window.shot(tmp_path, 1)
        assert "# morph weights changed in the window" in command
        assert changed_fraction(window.picture(), rest) > 0.01
        window.keys(*["Next"] * 10)  # back to 0: the rest shape again
        window.shot(tmp_path, 2)
        assert changed_fraction(window.picture(), rest) == 0.0
        window.close("q")
    finally:
        window.kill()
    assert source.read_bytes() == before_bytes


def changed_fraction(a: np.ndarray, b: np.ndarray) -> float:
    return float((np.abs(a.astype(int) - b.astype(int)).sum(axis=2) > 30).mean())


def test_preview_compare_label_names_each_panel_as_the_window_does(tmp_path, renderer):
    from PIL import Image

    first = shapes_document(tmp_path / "a.glb")
    second = shapes_document(tmp_path / "bb.glb", colour=(0.2, 0.5, 0.9, 1.0))
    pictures = {}
    for name, extra in (("plain", []), ("labelled", ["--label"])):
        out = tmp_path / f"{name}.png"
        assert main(["preview", str(first), "--compare", str(second), "--size", "200x150", "--samples", "0",
                     "-o", str(out), "-q", *extra]) == 0
        pictures[name] = np.asarray(Image.open(out).convert("RGB")).astype(int)
    differ = np.abs(pictures["plain"] - pictures["labelled"]).sum(axis=2) > 30
    rows, columns = np.nonzero(differ)
    assert rows.max() < 20  # only the label strips at the top changed ...
    assert columns.min() < 200 and columns.max() >= 200  # ... of both panels
    left, right = differ[:, :200], differ[:, 200:]
    assert not np.array_equal(left, right)  # "a.glb" and "bb.glb": different text


@pytest.mark.parametrize("display", [None, ":987"])
def test_no_display_is_one_line_and_exit_2(tmp_path, display):
    model = shapes_document(tmp_path / "m.glb")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    if display:
        env["DISPLAY"] = display
    done = subprocess.run([*CLI, "view", str(model)], env=env, capture_output=True, text=True, timeout=60)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and lines[0].startswith("toonprep: error: view opens a window")
    assert ("cannot be reached" if display else "DISPLAY is not set") in lines[0]



def test_f_cycles_the_styles_as_preview_draws_them(xserver, tmp_path):
    model = shapes_document(tmp_path / "s.glb")
    window = Window(xserver, ["view", str(model), "--size", f"{SIZE[0]}x{SIZE[1]}", "--hatch-scale", "64",
                              "--dither", "blue-noise", "--ink-color", "#203060", "--screenshot-dir", str(tmp_path)],
                    "toonprep view", tmp_path)
    try:
        window.keys("h")
        toon = window.picture()
        pictures = {}
        for count, (style, words) in enumerate((("hatching", ["--hatch-scale 64", "--ink-color '#203060'"]),
                                                ("dither", ["--dither blue-noise", "--paper-color '#ffffff'"])), 1):
            window.keys("f")
            command = window.shot(tmp_path, count)
            for word in (f"--style {style}", *words):
                assert word in command, (word, command)
            pictures[style] = window.picture()
            assert_same_picture(pictures[style], preview_of(command, tmp_path / f"{style}.png"))
            assert changed_fraction(pictures[style], toon) > 0.02
        assert changed_fraction(pictures["hatching"], pictures["dither"]) > 0.02
        dither = pictures["dither"].reshape(-1, 3)
        known = np.array([[255, 255, 255], [32, 48, 96], [18, 14, 23]])  # paper (and background), ink, outline
        assert (dither[:, None] == known[None]).all(axis=2).any(axis=1).mean() > 0.95  # 1-bit, but MSAA edges
        window.keys("f")  # back to the bands
        assert "--style" not in window.shot(tmp_path, 3)
        assert changed_fraction(window.picture(), toon) == 0.0
        window.close("q")
    finally:
        window.kill()


def test_a_drag_frame_is_the_still_frame_without_msaa_at_full_size(xserver, tmp_path):
    """While the button is held, the frames come through Renderer.render(direct=True) and X shared memory with the
    HUD blended over them (toonprep.xpresent). A drag out and back to where it started ends on the start camera:
    with --samples 0 that drag frame is the still frame VTK drew before, HUD included, to rounding."""
    model = shapes_document(tmp_path / "d.glb")
    window = Window(xserver, ["view", str(model), "--size", "400x300", "--samples", "0", "--json"],
                    "toonprep view", tmp_path)
    try:
        start = window.picture()
        window.xdotool("mousemove", "--window", window.id, "200", "150")
        window.xdotool("mousedown", "1")
        for x in [*range(205, 265, 5), None, *range(255, 195, -5)]:
            if x is None:
                turned = window.picture()  # the button still down: a drag frame, 60 pixels (24 degrees) on
                continue
            window.xdotool("mousemove", "--window", window.id, str(x), "150")
            time.sleep(0.03)
        held = window.picture()  # still down, back at the start: the last drag frame
        window.xdotool("mouseup", "1")
        time.sleep(0.5)
        still = window.picture()
        code, out, err = window.close("q")
        assert code == 0, err
    finally:
        window.kill()
    import json

    assert json.loads(out)["direct_frames"] >= 2  # the drag frames did come through shared memory
    assert changed_fraction(turned, start) > 0.02  # the camera turned while the button was held
    difference = np.abs(held.astype(int) - start.astype(int))
    assert difference.max() <= 2, f"{(difference > 2).any(axis=2).mean():.2%} of the pixels differ"
    assert changed_fraction(held, start) == 0.0 and np.array_equal(still, start)


def test_direct_frames_are_the_default_frames_to_one_level(tmp_path, renderer):
    """Renderer.render(direct=True) (the drag frames' sRGB target) against the float path with srgb_encode.frag,
    for every style and outline mode it takes, on the test shapes and a real model; with MSAA or screen edges it is
    the default path itself."""
    from conftest import MODELS

    from toonprep.gltf import load
    from toonprep.preview.camera import orbit_camera
    from toonprep.preview.renderer import RenderOptions
    from toonprep.preview.scene import draw_items

    docs = [load(shapes_document(tmp_path / "s.glb"))]
    if (MODELS / "DamagedHelmet.glb").is_file():
        docs.append(load(MODELS / "DamagedHelmet.glb"))
    for doc in docs:
        scene = renderer.upload(draw_items(doc).items)
        camera = orbit_camera(scene.center, scene.radius, 40, 25, None, 4 / 3, 35)
        try:
            for extra in ({"outlines": ("hull", "geometry"), "specular": True, "rim": True},
                          {"style": "hatching"}, {"style": "dither", "dither": "blue-noise"},
                          {"outlines": (), "normals": "normal"}):
                options = RenderOptions(size=(240, 180), samples=0, **extra)
                default = renderer.render(scene, camera, options).astype(int)
                direct = renderer.render(scene, camera, options, direct=True).astype(int)
                assert np.abs(default - direct).max() <= 1, extra
            for extra in ({"samples": 4}, {"samples": 0, "outlines": ("hull", "screen")}):
                options = RenderOptions(size=(240, 180), **extra)
                assert np.array_equal(renderer.render(scene, camera, options),
                                      renderer.render(scene, camera, options, direct=True))
        finally:
            scene.release()


def test_overlay_blend_is_source_over_rounded_and_clipped():
    from toonprep.xpresent import Overlay, XPresenter

    rng = np.random.default_rng(5)
    rgba = rng.integers(0, 256, (30, 50, 4), dtype=np.uint8)
    frame = rng.integers(0, 256, (40, 60, 4), dtype=np.uint8)  # B, G, R, X
    blended = frame.copy()
    Overlay(20, -5, rgba).blend(blended)  # hangs over the right and top edges
    source = rgba[5:, :40].astype(np.float64)
    alpha = source[..., 3:] / 255.0
    expected = np.rint(source[..., 2::-1] * alpha + frame[:25, 20:, :3] * (1.0 - alpha))
    assert np.array_equal(blended[:25, 20:, :3], expected)
    untouched = np.ones(frame.shape[:2], bool)
    untouched[:25, 20:] = False
    assert np.array_equal(blended[untouched], frame[untouched])  # outside the overlay, and the X byte, as they were
    assert np.array_equal(blended[..., 3], frame[..., 3])
    assert XPresenter.open(0x400002, "localhost:10.0") is None  # a remote display: no shared memory (VTK draws)
