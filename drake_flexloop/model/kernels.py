"""One source for each equation: compiled for floats, the same Python for any scalar type.

Every equation the closed loop evaluates is written once, as a function over
plain arrays and scalars in the subset of Python that numba compiles (loops,
indexing, ``np.empty``, ``np.cos`` ...), writing its results into arrays the
caller owns. :func:`kernel` compiles it (numba, ``cache=True``): the compiled
loop, the float Drake systems and the batch paths call that. :func:`generic`
gives the *same function's* Python source, run by the interpreter, on any
scalar type: the AutoDiffXd Drake systems (for ``Linearize``) call that. So a
change to an equation is one edit, and the two scalar types cannot drift apart.

How :func:`generic` works: it re-binds the function's code to a copy of its
module's globals in which

* every kernel it may call is replaced by that kernel's generic form
  (recursively), and
* ``np`` is :data:`generic_numpy`, numpy with ``empty``/``zeros``/``eye``
  (and their ``_like`` forms) returning object arrays when asked for floats,
  so that scratch arrays hold AutoDiffXd, and ``isfinite`` that reads an
  AutoDiffXd's value.

The rules a kernel keeps so that both forms work: numpy through the name
``np`` (``np.cos``, not ``math.cos``: numpy dispatches to AutoDiffXd's own
``cos``); no dtype-specific tricks on arrays that carry the scalar type; a
float-only operation (rounding to encoder counts, random draws) stays in a
kernel of its own that the generic path does not call, or that has an
explicit generic form (below).

`Entry` calls a compiled kernel through its resolved entry point for
the argument types of the first call: a call from Python that passes a kernel
as an argument (a user's law) otherwise costs numba's type dispatch, about
9 us, every time.

A float-only operation can be given its generic form explicitly, ``@kernel(generic=g)``: the encoder's and
the ADC's rounding (:mod:`drake_flexloop.systems.sensor_model`), whose AutoDiffXd form shifts the value by a
constant and keeps the derivatives. Then :func:`generic` of the kernel, and of every kernel calling it, uses g.

Without numba the package still runs: :func:`kernel` returns the function
itself and everything runs as Python (slowly).
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import types

import numpy as _np
import numpy as np

try:  # numba is the accelerator of every kernel
    import numba
    from numba.core.registry import CPUDispatcher as _Dispatcher

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only without numba
    numba = None
    _Dispatcher = ()
    HAVE_NUMBA = False

__all__ = ["HAVE_NUMBA", "kernel", "stable_identity", "is_kernel", "generic", "generic_numpy", "Entry", "wrap", "python_source",
           "package_digest"]


_PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@functools.lru_cache(maxsize=None)
def package_digest() -> str:
    """A digest of every Python module of the package (paths and contents), read once per process.

    numba checks a cached function against its own file only; a loop kernel inlines kernels of other files
    (the law, the estimator, the dynamics), so an edit there would leave it running the old code. The
    package's kernels are therefore cached under this digest (:class:`_PackageCacheLocator`): an edit to any
    module compiles them again; an unchanged package (an installed wheel, a second process) compiles nothing.
    """
    h = hashlib.sha1()
    for folder, dirs, files in os.walk(_PACKAGE_ROOT):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                h.update(os.path.relpath(path, _PACKAGE_ROOT).encode())
                with open(path, "rb") as fh:
                    h.update(hashlib.sha1(fh.read()).digest())
    return h.hexdigest()[:16]


if HAVE_NUMBA:
    from numba.core import caching as _caching

    class _PackageCacheLocator(_caching._CacheLocator):
        """numba's cache locator for the package's own kernels: numba's usual place (beside the module, or
        the user's cache folder when that is not writable), with :func:`package_digest` as the source stamp."""

        def __init__(self, inner):
            self._inner = inner

        def ensure_cache_path(self):
            self._inner.ensure_cache_path()

        def get_cache_path(self):
            return self._inner.get_cache_path()

        def get_source_stamp(self):
            return ("drake_flexloop", package_digest())

        def get_disambiguator(self):
            return self._inner.get_disambiguator()

        @classmethod
        def from_function(cls, py_func, py_file):
            if not os.path.abspath(py_file).startswith(_PACKAGE_ROOT + os.sep):
                return None  # a user's law: numba's own locators, its file's digest in its identity
            for other in (_caching.UserProvidedCacheLocator, _caching.InTreeCacheLocator,
                          _caching.UserWideCacheLocator):
                inner = other.from_function(py_func, py_file)
                if inner is not None:
                    return cls(inner)
            return None

    if _PackageCacheLocator not in _caching.CacheImpl._locator_classes:
        _caching.CacheImpl._locator_classes.insert(0, _PackageCacheLocator)


def kernel(f=None, *, generic=None, inline=False):
    """Compile ``f`` with numba (``njit``, cached on disk); its generic form is :func:`generic` of the result.

    The kernel gets a name that is the same in every process (:func:`stable_identity`), so that a kernel
    compiled for another kernel as an argument (the compiled loop for its law) is found in numba's on-disk
    cache by the next process instead of compiled again. Without numba, ``f`` itself (Python on every
    scalar type).

    ``generic``: an explicit generic form, for a float-only operation (rounding to a step, clipping) whose
    meaning on another scalar type is not its own source run again (the rounding of an AutoDiffXd is a
    constant shift of its value, its derivatives unchanged). :func:`generic` of the kernel is then that
    function, also inside the generic form of every kernel that calls it. It takes the kernel's arguments.
    As a decorator: ``@kernel(generic=g)``.

    ``inline=True``: numba inlines the kernel into each compiled caller (``njit(inline='always')``, at numba's
    IR level, the same arithmetic in the same order, so the same bits) instead of calling it: for a small step
    called many times in an inner loop, where a call passing many arrays costs more than its arithmetic. The
    generic form is unaffected. As a decorator: ``@kernel(inline=True)``.
    """
    if f is None:
        return lambda fn: kernel(fn, generic=generic, inline=inline)
    options = {"inline": "always"} if inline else {}
    k = stable_identity(numba.njit(cache=True, fastmath=False, **options)(f)) if HAVE_NUMBA else f
    if generic is not None:
        _EXPLICIT_GENERIC[id(k)] = (k, generic)
    return k


def stable_identity(dispatcher):
    """Give a numba dispatcher an identity derived from its function's file, module and name, and return it.

    numba keys the cache of a function that takes a kernel as an argument by that argument's type, which
    names the kernel by a per-process random id; on loading the cache a process rebuilds the argument's
    dispatcher by that id, and finds its own kernel only when the ids agree. The id holds a digest of the
    kernel's file (:func:`_source_digest`). A dispatcher whose id is already set (used as an argument before)
    is left as it is.
    """
    if not is_kernel(dispatcher):
        return dispatcher
    f = dispatcher.py_func
    if getattr(dispatcher, "_MemoMixin__uuid", "set") is None:
        dispatcher._set_uuid(f"drake_flexloop:{f.__code__.co_filename}:{f.__module__}:{f.__qualname__}:"
                             f"{_source_digest(f.__code__.co_filename)}")
    return dispatcher


def _source_digest(path: str) -> str:
    """A digest of the file that defines a kernel: part of its identity, so that a function compiled for it as
    an argument (the loop for a law, with the law inlined) is compiled again when that file changes, where
    numba's cache checks only the caller's own file."""
    try:
        with open(path, "rb") as fh:
            return hashlib.sha1(fh.read()).hexdigest()[:16]
    except OSError:
        return "unread"


def is_kernel(obj) -> bool:
    """True for a function compiled by :func:`kernel` (a numba dispatcher)."""
    return HAVE_NUMBA and isinstance(obj, _Dispatcher)


def python_source(fn):
    """The Python function behind a kernel (the function itself for a plain function)."""
    return fn.py_func if is_kernel(fn) else fn


def _object_dtype(dtype) -> bool:
    return dtype is None or dtype is float or dtype is _np.float64 or _np.dtype(dtype) == _np.float64


class _GenericNumpy(types.ModuleType):
    """numpy for the generic form of a kernel: float scratch arrays become object arrays (module docstring)."""

    def __init__(self):
        super().__init__("generic_numpy", "numpy whose float scratch arrays hold any scalar type")

    def __getattr__(self, name):
        return getattr(_np, name)

    @staticmethod
    def empty(shape, dtype=float):
        """A scratch array: object (0.0 entries) for floats, else numpy's own."""
        if _object_dtype(dtype):
            return _np.full(shape, 0.0, dtype=object)
        return _np.empty(shape, dtype=dtype)

    @staticmethod
    def zeros(shape, dtype=float):
        """As :meth:`empty`, zeros."""
        if _object_dtype(dtype):
            return _np.full(shape, 0.0, dtype=object)
        return _np.zeros(shape, dtype=dtype)

    @staticmethod
    def eye(n, dtype=float):
        """The identity, object entries for floats."""
        out = _GenericNumpy.zeros((n, n), dtype)
        for i in range(n):
            out[i, i] = 1.0
        return out

    @staticmethod
    def empty_like(a, dtype=None):
        """An object array shaped as ``a`` when ``a`` holds objects or floats, else numpy's own."""
        a = _np.asarray(a)
        d = a.dtype if dtype is None else _np.dtype(dtype)
        return _GenericNumpy.empty(a.shape, object if d in (object, _np.float64) else d)

    zeros_like = empty_like

    @staticmethod
    def isfinite(x):
        """isfinite on floats and on AutoDiffXd (its value)."""
        if isinstance(x, (float, int, _np.floating, _np.integer)):
            return math.isfinite(x)
        if hasattr(x, "value") and not isinstance(x, _np.ndarray):
            return math.isfinite(x.value())
        x = _np.asarray(x)
        if x.dtype == object:
            return _np.array([_GenericNumpy.isfinite(v) for v in x.ravel()]).reshape(x.shape)
        return _np.isfinite(x)


#: numpy as the generic form of a kernel sees it (:class:`_GenericNumpy`).
generic_numpy = _GenericNumpy()

@kernel
def wrap(a):
    """The angle ``a`` wrapped to (-pi, pi], rad: ``a - 2 pi ceil((a - pi) / 2 pi)``. Any scalar type (the
    shift is a constant for AutoDiffXd: np.ceil of one is a float)."""
    return a - 2.0 * np.pi * np.ceil((a - np.pi) / (2.0 * np.pi))


_GENERIC: dict = {}
#: id(kernel) -> (kernel, its explicit generic form) (:func:`kernel` with ``generic``).
_EXPLICIT_GENERIC: dict = {}


def _has_generic(value) -> bool:
    """True for a kernel, compiled or with an explicit generic form (what :func:`generic` replaces)."""
    if is_kernel(value):
        return True
    try:
        hit = _EXPLICIT_GENERIC.get(id(value))
    except TypeError:
        return False
    return hit is not None and hit[0] is value


def generic(fn):
    """The generic form of kernel ``fn``: its Python source on any scalar type (module docstring).

    Built once per kernel. The kernels it calls are resolved when it is built
    (every module is imported by then), each to its own generic form.
    """
    key = id(fn)
    explicit = _EXPLICIT_GENERIC.get(key)
    if explicit is not None and explicit[0] is fn:
        return explicit[1]
    hit = _GENERIC.get(key)
    if hit is not None and hit[0] is fn:
        return hit[1]
    src = python_source(fn)
    g = dict(src.__globals__)
    py = types.FunctionType(src.__code__, g, src.__name__, src.__defaults__, src.__closure__)
    py.__doc__ = src.__doc__
    py.__qualname__ = src.__qualname__
    py.__kwdefaults__ = src.__kwdefaults__
    _GENERIC[key] = (fn, py)  # before the globals, so that recursion ends here
    for name, value in list(g.items()):
        if value is _np or value is np:
            g[name] = generic_numpy
        elif _has_generic(value):
            g[name] = generic(value)
    return py


class Entry:
    """A compiled kernel called through its entry point for the argument types of its first call.

    A call from Python that passes a kernel as an argument (a user's law)
    costs numba's type dispatch, about 9 us, every time; the entry point skips
    it (0.3 us). Hold one per call site whose argument types never change (the
    compiled loop's update, fixed when the loop is built). Without numba, or
    for a plain function, a plain call.
    """

    def __init__(self, fn):
        self.fn = fn
        self._ep = None

    def __call__(self, *args):
        if self._ep is not None:
            return self._ep(*args)
        out = self.fn(*args)
        if is_kernel(self.fn):
            sig = tuple(numba.typeof(a) for a in args)
            cres = self.fn.overloads.get(sig)
            if cres is not None:
                self._ep = cres.entry_point
        return out
