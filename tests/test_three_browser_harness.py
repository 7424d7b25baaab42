"""The browser harness itself (tests/browser.py): WebGL2 through SwiftShader, three.js served locally, only
127.0.0.1 reachable, console errors and screenshots reported."""

from __future__ import annotations

import browser
import numpy as np

PAGE = """<!doctype html><html><body style="margin:0;background:#fff">
<canvas id="c" width="64" height="48"></canvas>
<script type="importmap">{"imports": {"three": "./three/build/three.module.js"}}</script>
<script type="module">
import * as THREE from 'three';
const canvas = document.getElementById('c');
const renderer = new THREE.WebGLRenderer({canvas, antialias: false, preserveDrawingBuffer: true});
renderer.setClearColor(0xff0000);
renderer.clear();
const gl = renderer.getContext();
window.info = {webgl2: gl instanceof WebGL2RenderingContext, revision: THREE.REVISION,
               renderer: gl.getParameter(gl.RENDERER)};
fetch('http://example.invalid/x').catch(() => {});
console.error('deliberate error');
window.ready = true;
</script></body></html>"""


def test_webgl_three_screenshot_and_isolation(tmp_path):
    browser.require()
    (tmp_path / "site").mkdir()
    (tmp_path / "site" / "index.html").write_text(PAGE)
    with browser.serve(tmp_path / "site", mounts={"/three/": browser.THREE_DIR}) as base:
        result = browser.run(
            base + "index.html",
            [{"wait": "window.ready === true"}, {"eval": "window.info", "name": "info"},
             {"screenshot": "c.png", "selector": "#c"}],
            out_dir=tmp_path / "out",
        )
    info = result.results["info"]
    assert info["webgl2"] is True, info
    assert info["revision"] == "181"
    assert "deliberate error" in result.console_errors
    assert any("example.invalid" in url for url in result.blocked)
    pixels = browser.load_png(result.screenshots["c.png"])
    assert pixels.shape == (48, 64, 3)
    assert np.all(pixels == [255, 0, 0])
