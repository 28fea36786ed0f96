"""numba's cache, keyed on all of pmarm's compiled code (imported before any ``@njit(cache=True)``).

numba keys each cached function on its own file's contents only: a function that calls a
kernel of another module keeps that callee compiled in, so after an edit of the callee's module
the cache would load the old code (a trial loop calling the laws of ``control/_kernels.py``,
the stages of ``sensors.py`` and ``actuators.py``, the plant of ``plants/_kernel.py``). Here the
source stamp of every pmarm function is a digest of every pmarm module that holds compiled
code, so editing any of them compiles every pmarm function again on its next use; functions
outside pmarm keep numba's own stamp. The locators are numba's own (in the source tree,
``NUMBA_CACHE_DIR``, the user's cache folder) with only the stamp changed; a
``NUMBA_CACHE_LOCATOR_CLASSES`` setting of the user's still takes precedence.

Every pmarm module with compiled code imports this one first (``from .. import _numba_cache``),
before numba's decorators run: ``import pmarm`` itself imports nothing but the version.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from numba.core import caching

__all__ = ["PACKAGE", "compiled_modules", "digest", "source_stamp"]

#: the folder of the pmarm package
PACKAGE = Path(__file__).resolve().parent
#: what marks a module as holding compiled code
_MARKS = (b"@njit", b"njit(", b"@vectorize", b"@jit", b"jit(")


@functools.lru_cache(maxsize=1)
def compiled_modules() -> tuple[Path, ...]:
    """The pmarm modules that hold compiled code, in a fixed order (found once a process)."""
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        try:
            text = path.read_bytes()
        except OSError:
            continue
        if any(mark in text for mark in _MARKS):
            out.append(path)
    return tuple(out)


def digest() -> str:
    """A digest of the contents of every module of :func:`compiled_modules` (and their paths
    in the package)."""
    h = hashlib.sha256()
    for path in compiled_modules():
        h.update(path.relative_to(PACKAGE).as_posix().encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


#: the digest of the sources this process imports: taken before any of them runs, so
#: a process caches what it compiled under the stamp of the code it runs, even when a file
#: changes while it runs
_STAMP = digest()


def source_stamp() -> str:
    """The source stamp of every pmarm function's cache entry (:data:`_STAMP`)."""
    return _STAMP


def _in_package(py_file: str) -> bool:
    try:
        return Path(py_file).resolve().is_relative_to(PACKAGE)
    except (OSError, ValueError):
        return False


def _package_wide(base):
    """``base`` (a numba locator) with pmarm's stamp for pmarm's own files."""

    class Locator(base):
        def get_source_stamp(self):
            # numba's own stamp of the function's file stays in the key: a module compiled by a
            # spelling the digest's marks miss still compiles again when it is edited
            return source_stamp(), super().get_source_stamp()

        @classmethod
        def from_function(cls, py_func, py_file):
            if not _in_package(py_file):
                return None
            return super().from_function(py_func, py_file)

    Locator.__name__ = Locator.__qualname__ = f"Pmarm{base.__name__}"
    return Locator


def _register() -> None:
    impl = caching.CacheImpl
    if getattr(impl, "_pmarm_locators", False):
        return
    ours = [_package_wide(c) for c in (caching.UserProvidedCacheLocator,
                                        caching.InTreeCacheLocator,
                                        caching.UserWideCacheLocator)]
    impl._locator_classes = ours + list(impl._locator_classes)
    impl._pmarm_locators = True


_register()
