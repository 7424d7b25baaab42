"""Offscreen preview of the toon result: camera, renderer (moderngl + shaders/), image files.

``camera`` and ``images`` need only numpy and Pillow; ``renderer`` imports moderngl when a context is made.
"""
