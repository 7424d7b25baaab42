"""The lossless glTF 2.0 document layer: load/save .glb/.gltf, accessors <-> numpy, primitives, scene."""

from .document import Document, load, write_atomic
from .primitives import Primitive
from .scene import MeshInstance, mesh_instances, world_matrices

__all__ = ["Document", "MeshInstance", "Primitive", "load", "mesh_instances", "world_matrices", "write_atomic"]
