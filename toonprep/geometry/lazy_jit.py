"""numba kernels decorated on first call, so that importing a geometry module neither imports nor starts numba.

Importing numba and starting its CPU target (which loads every typing registry) costs about 0.3 s before the first
cached kernel runs, and 0.2 s more when numba's start-up probe for scipy's BLAS runs (:func:`_skip_blas_probe`).
Commands on small meshes take the pure-numpy paths of the kernel modules instead (:func:`prefer_numpy`) and never
pay it; this module is what lets them not import numba.

``@njit(...)`` from here takes numba's ``njit`` options and applies them the first time any kernel of the module is
called (or a numba attribute such as ``signatures`` is asked for). At that moment, for that module:

* toonprep's cache locator is installed (:mod:`toonprep.geometry.jit_cache`), before any kernel is decorated;
* every lazy kernel defined in the module is decorated by numba, and the module's global names are rebound to
  numba's dispatchers, also names imported from other kernel modules, so kernels that call each other (inlined
  helpers included) see real dispatchers, as numba requires. Callers holding the lazy object keep working: it
  forwards calls and attributes to the dispatcher.

:func:`on_compile` sets a callback run once, the next time numba really compiles a toonprep kernel (a cache miss:
the first run after installing, or after an upgrade), so the command line can say why it is waiting.
Importing this module imports nothing but the standard library.
"""

from __future__ import annotations

import functools
import sys
import threading
from collections.abc import Callable
from typing import Any

#: The work (vertices, corners: each kernel module says what it counts) the numpy paths of one process may take in
#: all before the kernels are used instead (:func:`prefer_numpy`): about 0.05 s of numpy, against numba's 0.3 s
#: start-up. Each numpy path gives bit-identical results (tests/test_small_mesh_paths.py).
SMALL = 200_000

_pending: dict[str, list[LazyKernel]] = {}  # module name -> its kernels not yet decorated
_lock = threading.RLock()
_notice: list[Callable[[], None]] = []  # at most one callback
_listening = False
_numpy_budget = SMALL  # work the numpy paths may still take in this process
_started = False  # a kernel was handed to numba: the kernels cost no start-up any more


class LazyKernel:
    """A function to be decorated by ``numba.njit(**options)`` on first use (see the module docstring)."""

    def __init__(self, function: Callable[..., Any], options: dict[str, Any]):
        functools.update_wrapper(self, function)
        self.py_func = function
        self._options = options
        self._dispatcher: Any = None
        with _lock:
            _pending.setdefault(function.__module__, []).append(self)

    @property
    def dispatcher(self) -> Any:
        """numba's dispatcher for this kernel (decorating every kernel of its module on the first call)."""
        if self._dispatcher is None:
            _bind(self.py_func.__module__)
        return self._dispatcher

    def __call__(self, *args: Any) -> Any:
        return self.dispatcher(*args)

    def __getattr__(self, name: str) -> Any:  # signatures, inspect_types, stats, ...
        if name.startswith("__") or name in ("_dispatcher", "_options", "py_func"):
            raise AttributeError(name)
        return getattr(self.dispatcher, name)

    def __repr__(self) -> str:
        state = "decorated" if self._dispatcher is not None else "not yet decorated"
        return f"<lazy numba kernel {self.py_func.__module__}.{self.py_func.__qualname__} ({state})>"


def njit(function: Callable[..., Any] | None = None, **options: Any) -> Any:
    """``numba.njit`` with the same options, applied on first use: ``@njit(cache=True)`` or ``@njit``."""
    if function is not None:
        return LazyKernel(function, options)
    return lambda f: LazyKernel(f, options)


def prefer_numpy(work: int) -> bool:
    """Whether a call doing ``work`` elements should take its numpy path rather than the kernel: numba has not been
    started in this process and the numpy paths have taken less than :data:`SMALL` work in all, this call included.
    So a small asset never starts numba, and repeated calls (one per morph target, a batch of files) switch to the
    kernels once their start-up pays off."""
    global _numpy_budget
    with _lock:
        if _started or work >= _numpy_budget:
            return False
        _numpy_budget -= work
        return True


def on_compile(callback: Callable[[], None] | None) -> None:
    """Run ``callback()`` once, the next time numba compiles (not loads from its cache) a toonprep kernel; it
    replaces an earlier callback not yet run. ``None`` removes it."""
    with _lock:
        _notice[:] = [] if callback is None else [callback]


def _bind(module_name: str) -> None:
    """Decorate the pending kernels of ``module_name`` and rebind lazy names in its globals to dispatchers."""
    global _started
    with _lock:
        import numba

        from toonprep.geometry import jit_cache

        _started = True
        _skip_blas_probe()

        jit_cache.install()
        _listen()
        for kernel in _pending.pop(module_name, []):
            kernel._dispatcher = numba.njit(**kernel._options)(kernel.py_func)
        module = sys.modules.get(module_name)
        if module is None:
            return
        names = vars(module)
        for name, value in list(names.items()):
            if isinstance(value, LazyKernel):
                names[name] = value.dispatcher  # a kernel of this module, or one imported from another


def _skip_blas_probe() -> None:
    """Start numba's array support without its BLAS probe, which imports scipy.linalg (0.19 s of numba's 0.45 s
    start-up, before the first cached kernel runs).

    ``numba.np.arraymath`` asks on import whether scipy's BLAS is there, and uses the answer only to pick BLAS for
    ``np.correlate`` and ``np.convolve`` of floats, which no toonprep kernel calls; numba's linear algebra
    (``np.dot``, ``np.linalg``) asks again when a kernel uses it and then loads scipy. So arraymath is imported here
    with the probe answering "no BLAS", once, unless numba's arrays were started before toonprep's first kernel
    (by other code in the process, which then keeps numba's own answer). Where numba's names differ (another
    release), nothing is changed."""
    if "numba.np.arraymath" in sys.modules:
        return
    try:
        from numba.np import linalg
    except ImportError:
        return
    probe = getattr(linalg, "ensure_blas", None)
    if probe is None:
        return

    def no_blas() -> None:
        raise ImportError("toonprep: numba's start-up BLAS probe skipped (no toonprep kernel needs BLAS)")

    linalg.ensure_blas = no_blas
    try:
        from numba.np import arraymath
    finally:
        linalg.ensure_blas = probe
    if getattr(arraymath, "ensure_blas", None) is no_blas:
        arraymath.ensure_blas = probe


def _listen() -> None:
    """Install the numba compile listener behind :func:`on_compile` (once)."""
    global _listening
    if _listening:
        return
    from numba.core import event

    class _Listener(event.Listener):
        def on_start(self, ev: Any) -> None:
            dispatcher = ev.data.get("dispatcher") if isinstance(ev.data, dict) else None
            module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
            if module.startswith("toonprep.") and _notice:
                callbacks = list(_notice)
                _notice.clear()
                for callback in callbacks:
                    callback()

        def on_end(self, ev: Any) -> None:
            pass

    event.register("numba:compile", _Listener())
    _listening = True
