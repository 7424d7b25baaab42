"""Ramp textures for toon shading: a 1D lookup from a lighting term to a colour.

``colorspace`` (sRGB, OKLab, OKLCh, colour parsing), ``bake`` (stops and bands to texels),
``presets``, ``atlas`` (several named ramps from TOML as rows of one image), ``png`` (the
PNG writer) and ``swatch`` (the preview picture). Pure numpy; no glTF.
"""
