"""Pure numpy kernels on arrays: no file formats, no glTF.

Importing the package first points numba's cache for these kernels at the user's cache folder
(:mod:`toonprep.geometry.jit_cache`), before any kernel module is compiled.
"""

from toonprep.geometry import jit_cache as _jit_cache

_jit_cache.install()
