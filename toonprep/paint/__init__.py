"""Painting lighting normals and vertex masks.

* :mod:`toonprep.paint.session`: the session, the brush kernels and stroke files (numpy and scipy only, no UI);
* :mod:`toonprep.paint.pick`: screen rays, ray picking and arc-length dab spacing (numpy only);
* :mod:`toonprep.paint.window`: the window, :class:`toonprep.window.ToonWindow` (``view``'s) plus a brush.

Everything public is re-exported here: ``from toonprep.paint import Brush, PaintSession, Stroke``.
"""

from toonprep.paint.session import (
    BRUSHES,
    DEFAULT_CHANNEL,
    DIRECTION_MODES,
    PAINT_MASKS,
    Brush,
    PaintSession,
    Part,
    Stroke,
    channel_name,
    encode_strokes,
    load_strokes,
    parse_channel,
    save_strokes,
    strokes_from_json,
    strokes_to_json,
)

__all__ = [
    "BRUSHES", "DEFAULT_CHANNEL", "DIRECTION_MODES", "PAINT_MASKS", "Brush", "PaintSession", "Part", "Stroke",
    "channel_name", "encode_strokes", "load_strokes", "parse_channel", "save_strokes",
    "strokes_from_json", "strokes_to_json",
]
