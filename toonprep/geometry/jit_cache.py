"""Where numba keeps toonprep's compiled kernels: the user's cache folder, never site-packages or the source tree.

Every kernel module of :mod:`toonprep.geometry` is compiled with ``@njit(cache=True)``. Numba's default places the
cache in a ``__pycache__`` beside the source when that folder is writable, so a ``pip install .`` leaves compiled
files inside site-packages (which then outlive the package and shadow a later editable install of the same name).
:func:`install` puts one more cache locator in front of numba's defaults, for toonprep's own source files only:

* ``NUMBA_CACHE_DIR`` set: numba's own locator comes first and is used, as numba documents;
* else ``$XDG_CACHE_HOME/toonprep/numba`` (``~/.cache/toonprep/numba`` without ``XDG_CACHE_HOME``), one subfolder per
  source folder (numba's path hash), so several installs of toonprep never share compiled files.

When the folder cannot be created or written, the locator steps aside and numba falls back to its own choice.
Functions of other packages are never affected.
"""

from __future__ import annotations

import os
from pathlib import Path

from numba.core import caching

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # the toonprep package folder


def cache_root() -> Path:
    """The folder toonprep's compiled kernels go to when ``NUMBA_CACHE_DIR`` is not set."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "toonprep" / "numba"


# numba 0.68 made these names public; older releases have them with a leading underscore.
_UserWide = getattr(caching, "UserWideCacheLocator", None) or caching._UserWideCacheLocator
_Impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl


class ToonprepCacheLocator(_UserWide):
    """numba cache locator for functions defined in toonprep's own source files (see the module docstring)."""

    def __init__(self, py_func, py_file):
        super().__init__(py_func, py_file)
        self._cache_path = str(cache_root() / self.get_suitable_cache_subpath(py_file))

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            inside = Path(py_file).resolve().is_relative_to(PACKAGE_DIR)
        except (OSError, ValueError):
            inside = False
        return super().from_function(py_func, py_file) if inside else None


def install() -> None:
    """Put :class:`ToonprepCacheLocator` right after numba's ``NUMBA_CACHE_DIR`` locator (idempotent)."""
    locators = _Impl._locator_classes
    if ToonprepCacheLocator not in locators:
        locators.insert(1, ToonprepCacheLocator)
