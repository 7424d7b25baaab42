"""Ramp descriptions as tables (TOML or command-line options), and atlases of several named ramps.

A ramp table has exactly one source key and the options that go with it::

    [[ramp]]                       # one per row group of the atlas, top to bottom
    name = "skin"                  # atlas only: unique, non-empty
    preset = "soft-skin"           # source: a preset ...
    hue_shift = 10                 # any source: degrees, see toonprep.ramp.bake.shift_hues

    [[ramp]]
    name = "cloth"
    stops = "0:#1b1d3a,0.5:#f2c6a0,1:#ffffff"   # ... or stops: a string, or [[0, "#1b1d3a"], [1, [1.0, 1.0, 1.0]]]
    interpolation = "constant"                  # stops only: constant | linear (default) | smooth
    blend_space = "oklab"                       # stops only: srgb | linear | oklab (default)

    [[ramp]]
    name = "banded"
    bands = 3                      # ... or bands, with floor (0.12), shadow_color, light_color
    indexing = "lambert"           # any source: lambert | half-lambert (default: lambert for bands, else half-lambert)
    scale = 1.0                    # any source: the factor the shader applies to the lookup

Colours are ``#rgb``/``#rrggbb`` strings or three sRGB-encoded floats in [0, 1].

An atlas stacks the ramps top to bottom, ``rows_per_ramp`` identical rows each, all ``width``
texels wide. Its listing (JSON-ready) says where each ramp is: first ``row`` (0 = top of the
image), ``rows``, and ``v``, the texture coordinate of the centre of its rows measured from the
top as glTF does (``v = (row + rows/2) / height``), with the ramp's ``indexing`` and ``scale``.
"""

import sys
from pathlib import Path
from typing import Any

import numpy as np

from toonprep.errors import ToonprepError, require
from toonprep.ramp.bake import (
    MAX_SIZE,
    BandRamp,
    RampSpec,
    StopRamp,
    bake_ramp,
    default_indexing,
    parse_stops,
)
from toonprep.ramp.colorspace import parse_color
from toonprep.ramp.presets import preset_spec

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

_COMMON = {"hue_shift", "indexing", "scale"}
_SOURCES = {
    "stops": {"stops", "interpolation", "blend_space"},
    "bands": {"bands", "floor", "shadow_color", "light_color"},
    "preset": {"preset"},
}


def _number(table: dict[str, Any], key: str, where: str) -> float:
    value = table[key]
    require(isinstance(value, int | float) and not isinstance(value, bool), f"{where}{key} must be a number")
    return float(value)


def _text(table: dict[str, Any], key: str, where: str) -> str:
    require(isinstance(table[key], str), f"{where}{key} must be a string")
    return table[key]


def _color(value: Any, what: str) -> np.ndarray:
    if isinstance(value, list | tuple) and all(isinstance(x, int | float) and not isinstance(x, bool) for x in value):
        value = ",".join(repr(float(x)) for x in value)
    require(isinstance(value, str), f"{what} must be a colour string or three numbers")
    return parse_color(value)


def _stops(value: Any, where: str) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(value, str):
        return parse_stops(value)
    pairs_ok = isinstance(value, list | tuple) and all(isinstance(p, list | tuple) and len(p) == 2 for p in value)
    require(pairs_ok and len(value) > 0, f"{where}stops must be a string or a list of [position, colour] pairs")
    for position, _ in value:
        require(
            isinstance(position, int | float) and not isinstance(position, bool),
            f"{where}stop position {position!r} is not a number",
        )
    positions = np.array([float(position) for position, _ in value])
    colors = np.array([_color(color, f"{where}stop colour") for _, color in value])
    return positions, colors


def ramp_spec(table: dict[str, Any], where: str = "") -> RampSpec:
    """Build a :class:`RampSpec` from a ramp table (keys as in the module docstring, without ``name``).

    ``where`` prefixes every error message (e.g. ``"ramps.toml, ramp 'skin': "``). Raises
    :class:`ToonprepError` for a missing or second source, a key that does not apply to the
    source, and any bad value.
    """
    require(isinstance(table, dict), f"{where}a ramp must be a table of options")
    sources = [key for key in _SOURCES if key in table]
    require(len(sources) == 1, f"{where}give exactly one of stops, bands or preset")
    kind = sources[0]
    for key in table:
        require(key in _COMMON | set().union(*_SOURCES.values()), f"{where}unknown key {key!r}")
        require(key in _COMMON | _SOURCES[kind], f"{where}{key} does not apply to a ramp from {kind}")
    if kind == "preset":
        preset = preset_spec(_text(table, "preset", where))
        source, indexing, hue_shift, scale = preset.source, preset.indexing, preset.hue_shift, preset.scale
    else:
        source = _stop_ramp(table, where) if kind == "stops" else _band_ramp(table, where)
        indexing, hue_shift, scale = default_indexing(source), 0.0, 1.0
    return RampSpec(
        source,
        _text(table, "indexing", where) if "indexing" in table else indexing,  # type: ignore[arg-type]
        _number(table, "hue_shift", where) if "hue_shift" in table else hue_shift,
        _number(table, "scale", where) if "scale" in table else scale,
    )


def _stop_ramp(table: dict[str, Any], where: str) -> StopRamp:
    positions, colors = _stops(table["stops"], where)
    interpolation = _text(table, "interpolation", where) if "interpolation" in table else "linear"
    blend_space = _text(table, "blend_space", where) if "blend_space" in table else "oklab"
    return StopRamp(positions, colors, interpolation, blend_space)  # type: ignore[arg-type]


def _band_ramp(table: dict[str, Any], where: str) -> BandRamp:
    bands = table["bands"]
    require(isinstance(bands, int) and not isinstance(bands, bool), f"{where}bands must be an integer")
    return BandRamp(
        bands,
        _number(table, "floor", where) if "floor" in table else 0.12,
        _color(table["shadow_color"], f"{where}shadow_color") if "shadow_color" in table else np.zeros(3),
        _color(table["light_color"], f"{where}light_color") if "light_color" in table else np.ones(3),
    )


def load_ramps(path: Path) -> list[tuple[str, RampSpec]]:
    """Read a ramps TOML file (a ``[[ramp]]`` array of named ramp tables) -> [(name, spec)] in file order."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise ToonprepError(f"cannot read {path}: {err.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ToonprepError(f"{path}: not valid TOML: {err}") from None
    require(set(data) == {"ramp"}, f"{path}: expected only [[ramp]] tables")
    entries = data["ramp"]
    require(isinstance(entries, list) and len(entries) > 0, f"{path}: expected at least one [[ramp]] table")
    ramps: list[tuple[str, RampSpec]] = []
    for number, entry in enumerate(entries, start=1):
        require(isinstance(entry, dict), f"{path}: ramp {number} is not a table")
        name = entry.get("name")
        require(isinstance(name, str) and name != "", f"{path}, ramp {number}: needs a name")
        require(name not in {n for n, _ in ramps}, f"{path}: two ramps are called {name!r}")
        rest = {key: value for key, value in entry.items() if key != "name"}
        ramps.append((name, ramp_spec(rest, f"{path}, ramp {name!r}: ")))
    return ramps


def build_atlas(
    ramps: list[tuple[str, RampSpec]], width: int, rows_per_ramp: int = 1
) -> tuple[np.ndarray, dict[str, Any]]:
    """Bake named ramps into one atlas: (linear sRGB float64 (len·rows_per_ramp, width, 3), listing).

    The listing is ``{"width", "height", "ramps": [{"name", "row", "rows", "v", "indexing",
    "scale"}, ...]}`` in the order given (see the module docstring for v).
    """
    require(len(ramps) >= 1, "an atlas needs at least one ramp")
    height = len(ramps) * rows_per_ramp
    require(1 <= rows_per_ramp and height <= MAX_SIZE, f"atlas height must be 1..{MAX_SIZE} texels, got {height}")
    pixels = np.concatenate([bake_ramp(spec, width, rows_per_ramp) for _, spec in ramps], axis=0)
    listing = {
        "width": width,
        "height": height,
        "ramps": [
            {
                "name": name,
                "row": i * rows_per_ramp,
                "rows": rows_per_ramp,
                "v": (i * rows_per_ramp + rows_per_ramp / 2) / height,
                "indexing": spec.indexing,
                "scale": spec.scale,
            }
            for i, (name, spec) in enumerate(ramps)
        ],
    }
    return pixels, listing
