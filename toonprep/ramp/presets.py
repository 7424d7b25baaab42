"""Named ramps that ship with toonprep; ``docs/commands/bake-ramp.md`` shows each one.

Every preset is a :class:`~toonprep.ramp.bake.RampSpec`: stops, interpolation, blend space,
the lighting term it is indexed by and the factor the shader applies to the lookup.
"""

from dataclasses import dataclass

import numpy as np

from toonprep.errors import ToonprepError
from toonprep.ramp.bake import Interpolation, RampSpec, StopRamp, parse_stops


@dataclass(frozen=True, eq=False)
class Preset:
    """A named ramp with a one-line description (used in ``--help`` and the docs)."""

    name: str
    summary: str
    spec: RampSpec


def _stops(text: str, interpolation: Interpolation) -> StopRamp:
    positions, colors = parse_stops(text)
    return StopRamp(positions, colors, interpolation, "oklab")


# TF2's lightwarp stores half the light (the shader doubles the lookup), so linear 0.5 at the lit
# end is neutral; the stops are linear, as a hex code cannot hold linear 0.5 exactly. Dark side
# never black, a warm red shift at the terminator (half-Lambert 0.5), neutral at full light.
_TF2_POSITIONS = np.array([0.0, 0.3, 0.5, 0.75, 1.0])
_TF2_COLORS = np.array(
    [
        [0.080, 0.050, 0.065],
        [0.140, 0.075, 0.070],
        [0.275, 0.190, 0.160],
        [0.425, 0.390, 0.360],
        [0.500, 0.500, 0.500],
    ]
)

PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset(
            "two-tone",
            "one hard shadow band: neutral grey below the terminator, full light above",
            RampSpec(_stops("0:#9a9a9a,0.5:#ffffff", "constant"), "half-lambert"),
        ),
        Preset(
            "three-band",
            "core shadow, cool mid-tone and light as hard bands",
            RampSpec(_stops("0:#4a4e73,0.5:#b4b2c8,0.8:#ffffff", "constant"), "half-lambert"),
        ),
        Preset(
            "tf2-lightwarp",
            "TF2-style lightwarp: warm terminator, never-black shadow; the shader doubles it (0.5 is neutral)",
            RampSpec(StopRamp(_TF2_POSITIONS, _TF2_COLORS, "linear", "oklab"), "half-lambert", scale=2.0),
        ),
        Preset(
            "soft-skin",
            "soft skin falloff: cool shadow, reddish subsurface glow at the terminator, smooth bands",
            RampSpec(_stops("0:#8a6a88,0.42:#c98f8a,0.58:#f7ddd0,1:#ffffff", "smooth"), "half-lambert"),
        ),
        Preset(
            "cel-anime",
            "anime cel shading: lilac shadow with a darker, more saturated line at the terminator",
            RampSpec(_stops("0:#a6a2cc,0.44:#8a7fb6,0.5:#ffffff", "constant"), "half-lambert"),
        ),
    )
}


def preset_spec(name: str) -> RampSpec:
    """The :class:`RampSpec` of the preset called ``name``; :class:`ToonprepError` naming the choices if none."""
    if name not in PRESETS:
        raise ToonprepError(f"unknown preset {name!r}: choose from {', '.join(PRESETS)}")
    return PRESETS[name].spec
