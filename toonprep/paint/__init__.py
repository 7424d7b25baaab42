"""Painting lighting normals and vertex masks: the session and brushes (:mod:`toonprep.paint.session`, numpy and
scipy only), stroke files, and the window (:mod:`toonprep.paint.window`, which needs a display).

Everything public is re-exported here: ``from toonprep.paint import Brush, PaintSession, Stroke``.
"""

from toonprep.paint.session import (
    BRUSHES,
    DEFAULT_CHANNEL,
    DIRECTION_MODES,
    KEYS,
    PAINT_MASKS,
    Brush,
    PaintSession,
    PaintViewer,
    Part,
    Stroke,
    channel_name,
    has_display,
    load_strokes,
    parse_channel,
    save_strokes,
    strokes_from_json,
    strokes_to_json,
)

__all__ = [
    "BRUSHES", "DEFAULT_CHANNEL", "DIRECTION_MODES", "KEYS", "PAINT_MASKS", "Brush", "PaintSession", "PaintViewer",
    "Part", "Stroke", "channel_name", "has_display", "load_strokes", "parse_channel", "save_strokes",
    "strokes_from_json", "strokes_to_json",
]
