"""toonprep: prepare meshes for toon (cel) shading and edit the normals that drive it.

Layers (each imports only those below it)::

    cli/ -> toonprep.pipeline -> toonprep.steps -> toonprep.preview
         -> toonprep.geometry (pure numpy kernels) -> toonprep.gltf (lossless document)
"""

__version__ = "0.1.0"
