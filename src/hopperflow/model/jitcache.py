"""numba's disk cache keyed to every source a kernel may inline.

numba keys a cached kernel (``cache=True``) on its own file only: a kernel in
``engines/native/kernels.py`` that inlines the contact law of ``model/contact/laws.py``, the pair
kinematics of ``model/contact/pair.py`` or a wall gap of ``model/walls.py`` kept running the old
code after one of those files was edited. This module puts a cache locator in front of numba's
for the files of this package: its source stamp is numba's own (the file's hash) together with a
SHA-256 of every module of the package that holds compiled code (a file that names ``njit``,
``cuda.jit`` or the recompiler of :mod:`hopperflow.model.jitspec`), so editing any of them makes
every cached kernel of the package recompile on its next use. Files outside the package are left
to numba's own locators.

Imported (for its effect) by every module that declares a ``cache=True`` kernel, before the
first declaration (the GPU kernels' module also calls :func:`install_cuda`); it imports nothing of hopperflow.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from numba.core import caching

PACKAGE_DIR = Path(__file__).resolve().parents[1]
_MARKERS = (b"njit", b"cuda.jit", b"jitspec")
_digest: str | None = None


def compiled_sources() -> list[Path]:
    """The package's modules that hold (or recompile) numba code, sorted."""
    return sorted(p for p in PACKAGE_DIR.rglob("*.py") if any(m in p.read_bytes() for m in _MARKERS))


def sources_digest() -> str:
    """SHA-256 over the paths (relative) and contents of :func:`compiled_sources` (once per process)."""
    global _digest
    if _digest is None:
        h = hashlib.sha256()
        for p in compiled_sources():
            h.update(p.relative_to(PACKAGE_DIR).as_posix().encode())
            h.update(b"\0")
            h.update(p.read_bytes())
            h.update(b"\0")
        _digest = h.hexdigest()
    return _digest


def _ours(py_file: str) -> bool:
    try:
        return Path(py_file).resolve().is_relative_to(PACKAGE_DIR)
    except (OSError, ValueError):
        return False


class _DependencyStamp:
    """Mixin: numba's source stamp of the kernel's file plus the digest of the inlined sources."""

    def get_source_stamp(self):
        return (super().get_source_stamp(), sources_digest())  # type: ignore[misc]

    @classmethod
    def from_function(cls, py_func, py_file):
        if not _ours(py_file):
            return None
        return super().from_function(py_func, py_file)  # type: ignore[misc]


class UserProvidedLocator(_DependencyStamp, caching.UserProvidedCacheLocator):
    """NUMBA_CACHE_DIR set: the user's cache folder."""


class InTreeLocator(_DependencyStamp, caching.InTreeCacheLocator):
    """The package's own ``__pycache__`` folders."""


class UserWideLocator(_DependencyStamp, caching.UserWideCacheLocator):
    """A read-only install: the user-wide cache folder."""


def _cuda_locators() -> tuple[list, list] | None:
    """numba-cuda's own cache machinery (its CacheImpl and locators), when it is installed."""
    try:
        from numba.cuda.core import caching as cuda_caching  # type: ignore[import-not-found]
    except ImportError:
        return None
    bases = [
        getattr(cuda_caching, n, None)
        for n in ("_UserProvidedCacheLocator", "_InTreeCacheLocator", "_UserWideCacheLocator")
    ]
    impl = getattr(cuda_caching, "CacheImpl", None)
    if impl is None or any(b is None for b in bases):
        return None
    ours = [type(f"Cuda{b.__name__.lstrip('_')}", (_DependencyStamp, b), {}) for b in bases if b is not None]
    return impl._locator_classes, ours


def install() -> None:
    """Put the locators in front of numba's, once."""
    classes = caching.CacheImpl._locator_classes
    if UserProvidedLocator not in classes:
        classes[0:0] = [UserProvidedLocator, InTreeLocator, UserWideLocator]


def install_cuda() -> None:
    """The same in front of numba-cuda's locators (called by the GPU kernels' module, which is
    the only one that imports numba-cuda), once."""
    cuda = _cuda_locators()
    if cuda is not None:
        cuda_classes, ours = cuda
        if not any(issubclass(c, _DependencyStamp) for c in cuda_classes):
            cuda_classes[0:0] = ours


install()
