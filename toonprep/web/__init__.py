"""The browser viewer of ``toonprep view --web``: a page built on shaders/engines/three/toonprep-three.js
(static/), served on 127.0.0.1 or exported as static files by :mod:`toonprep.web.server` (standard library)."""
