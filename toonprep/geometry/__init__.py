"""Pure numpy kernels on arrays: no file formats, no glTF.

The numba kernels are decorated through :mod:`toonprep.geometry.lazy_jit`: importing this package or a kernel module
imports no numba. The first kernel call starts it, after pointing numba's cache at the user's cache folder
(:mod:`toonprep.geometry.jit_cache`).
"""
