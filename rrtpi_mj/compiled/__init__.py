"""Compiled kernels (numba): the loops where Python's per-call overhead, not arithmetic, was the cost.

Why numba: it is the well-kept LLVM JIT on PyPI (wheels for every platform numpy has, no C
compiler needed on the user's machine), it compiles plain Python loops over numpy arrays, and
``cache=True`` keeps the machine code on disk, so only the very first run on a machine pays the
compile (measured by ``scripts/bench.py``: "first-run compile"). Cython or a C extension would
need a compiler at install time or prebuilt wheels for each platform; jax or torch compile
whole-array programs and are a far larger dependency.

Design rules (docs/architecture.md, "The compiled core"):

* A kernel sits behind the same function as the numpy code it replaces; the plain numpy
  version stays in the code as the reference that the tests compare the kernel with.
* A kernel runs the same scalar instructions for every element whatever the batch it is in,
  and numba does not fuse a multiply and an add into one FMA (LLVM's default, no fast-math),
  so a decision (a nearest node, a terminal entry, a duplicate test) made in a batch is the
  decision made alone, on any x86-64 CPU. numpy's own vectorised kernels (``einsum``,
  ``matmul``, some reductions) do not promise that: they may use FMA on AVX2 / AVX-512 and
  round a row differently by the array's length.

The cache lives next to these sources (``__pycache__``) where that is writable; otherwise numba
uses the user's cache directory (``~/.cache/numba``); where neither is writable (a read-only
site-packages and home), ``NUMBA_CACHE_DIR`` is pointed at a directory under the system's
temporary directory, so a run never compiles on every start. A ``NUMBA_CACHE_DIR`` set by the
user is always respected.
"""

from __future__ import annotations

import functools
import os
import tempfile
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["Kernel", "cache_dir_fallback", "compile_all", "inline", "inlined_twin", "jit"]


def _writable(path: Path) -> bool:
    """Whether ``path`` (or, when it does not exist yet, its nearest existing parent) is writable."""
    for candidate in (path, *path.parents):
        if candidate.exists():
            return os.access(candidate, os.W_OK | os.X_OK)
    return False


def cache_dir_fallback(environ: dict[str, str] | os._Environ[str] = os.environ) -> str | None:
    """Point ``NUMBA_CACHE_DIR`` at a writable directory when numba's own choices are not.

    Args:
        environ: the environment to read and set (the process's by default).

    Returns:
        The directory set, or None where none was needed (the user's ``NUMBA_CACHE_DIR``, or a
        writable package directory or user cache directory).
    """
    if environ.get("NUMBA_CACHE_DIR"):
        return None
    if _writable(Path(__file__).resolve().parent):
        return None
    home = environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    if _writable(Path(home) / "numba"):
        return None
    uid = os.getuid() if hasattr(os, "getuid") else 0
    path = Path(tempfile.gettempdir()) / f"rrtpi_mj-numba-cache-{uid}"
    path.mkdir(parents=True, exist_ok=True)
    environ["NUMBA_CACHE_DIR"] = str(path)
    return str(path)


#: the kernels of every module of this package, compiled together on the first call of any
_KERNELS: list[Kernel] = []
#: the modules that define kernels (all imported before the first compile, so that a kernel
#: calling another one finds it compiled)
_MODULES = ("kdtree", "growth", "geom_bounds", "planar", "servo", "trees")


class Kernel:
    """A function compiled by numba on its first call (numba is imported only then).

    Until a kernel is first called it is its plain Python function. The first call of any
    kernel imports numba, settles the cache directory and replaces every kernel of this package
    in its module by numba's dispatcher (so kernels that call one another are compiled
    together, and a module attribute such as ``kdtree.query`` is the dispatcher itself from
    then on); loading from the cache takes milliseconds, a first compile seconds.
    """

    def __init__(self, func: Callable[..., Any], *, inline: bool = False) -> None:
        self.py_func = func
        self.inline = inline
        self.dispatcher: Any = None
        functools.update_wrapper(self, func)
        _KERNELS.append(self)

    def __call__(self, *args: Any) -> Any:
        if self.dispatcher is None:
            compile_all()
        return self.dispatcher(*args)


def jit(func: Callable[..., Any]) -> Kernel:
    """Mark ``func`` as a kernel: numba's nopython mode with an on-disk cache, no fast-math (no
    FMA contraction: IEEE rounding of every operation), numpy's error model (a division by
    zero gives inf or NaN, as in numpy, and costs no check)."""
    return Kernel(func)


def inline(func: Callable[..., Any]) -> Kernel:
    """``jit`` for a small helper that other kernels call in their inner loops: numba inlines it
    into each caller (a call into another compiled function is not inlined by LLVM, and cost
    5x the arithmetic of a distance, measured)."""
    return Kernel(func, inline=True)


def inlined_twin(kernel: Kernel, name: str) -> Kernel:
    """An ``inline`` copy of ``kernel``'s function, named ``name`` in its module, for the one hot
    loop that calls it: there it is inlined, while every other caller keeps calling the kernel
    (inlined everywhere, a large function multiplies the first-run compile)."""
    func = kernel.py_func
    twin = types.FunctionType(func.__code__, func.__globals__, name, func.__defaults__, func.__closure__)
    twin.__qualname__ = name  # numba names its cache files after it
    twin.__doc__ = f"``{func.__name__}``, inlined into its caller."
    return Kernel(twin, inline=True)


def compile_all() -> None:
    """Import numba and make every kernel its dispatcher (idempotent)."""
    import importlib
    import sys

    for name in _MODULES:
        importlib.import_module(f"{__name__}.{name}")
    if all(k.dispatcher is not None for k in _KERNELS):
        return
    fallback = cache_dir_fallback()
    import numba

    numba_: Any = numba  # numba's own type stubs do not know its config
    if fallback is not None:  # numba may have been imported (and its config read) before us
        numba_.config.CACHE_DIR = fallback
    made = []
    for kernel in _KERNELS:
        if kernel.dispatcher is None:
            inlined = "always" if kernel.inline else "never"
            compile_ = numba_.njit(cache=True, nogil=True, error_model="numpy", inline=inlined)
            kernel.dispatcher = compile_(kernel.py_func)
            _drop_unreadable_cache(kernel.dispatcher)
            setattr(sys.modules[kernel.py_func.__module__], kernel.py_func.__name__, kernel.dispatcher)
            made.append(kernel.dispatcher)
    _drop_stale_caches(made, sources_digest())


#: the file beside a cache's entries that names the kernels' sources they were compiled from
STAMP = "rrtpi_mj-kernels.sha256"


def sources_digest() -> str:
    """A digest of every kernel module's source: what a cached kernel's machine code depends on."""
    import hashlib

    digest = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in sorted(_MODULES):
        digest.update(name.encode())
        digest.update((here / f"{name}.py").read_bytes())
    return digest.hexdigest()


def _drop_stale_caches(dispatchers: list[Any], digest: str) -> None:
    """Empty the caches of kernels compiled from other sources than these. numba keys a cached
    kernel on its own file's timestamp only, so a kernel that inlines one from another module
    (the growth loop inlines the index's search) would keep the old callee's machine code after
    that module alone changed (an editable install after a pull); the stamp beside each cache
    directory names the sources its entries came from."""
    directories: dict[str, list[Any]] = {}
    for dispatcher in dispatchers:
        cache: Any = getattr(dispatcher, "_cache", None)
        path = getattr(cache, "_cache_path", None)
        if path is not None:
            directories.setdefault(str(path), []).append(cache)
    for path, caches in directories.items():
        stamp = Path(path) / STAMP
        try:
            if stamp.is_file() and stamp.read_text().strip() == digest:
                continue
            for cache in caches:
                cache.flush()
            stamp.parent.mkdir(parents=True, exist_ok=True)
            stamp.write_text(digest + "\n")
        except OSError:  # an unwritable cache: numba compiles without caching there anyway
            continue


def _drop_unreadable_cache(dispatcher: Any) -> None:
    """Empty a kernel's cache index that this version cannot read back. numba unpickles an
    index before it checks that the index belongs to the current source, so an index left by
    an older version of this package (whose types lived in a module since renamed) would make
    every call fail; emptied, the kernel is compiled again and cached anew."""
    cache: Any = getattr(dispatcher, "_cache", None)
    index = getattr(cache, "_cache_file", None)
    if index is None:
        return
    try:
        index._load_index()
    except Exception:  # noqa: BLE001 - any unreadable index is a stale one
        cache.flush()
