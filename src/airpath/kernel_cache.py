"""Numba's on-disk cache keyed on all of airpath's compiled code (docs/numba-cache-key.md).

Numba stamps a cached kernel with its own source file only. A kernel that calls a kernel of
another file (``plan_start`` -> ``lqr_rollout``, the cycle limits' ``_series_segments`` -> the
plant's ``series_one``) keeps the old callee compiled into it after that other file changes, and
would give the old answers without a word. Imported before a module's first ``njit``, this
module makes numba stamp every airpath kernel with its own file and the contents of every
airpath module that imports numba, so a change to any of them recompiles every kernel.
"""

from __future__ import annotations

import functools
import hashlib
import re
from pathlib import Path

from numba.core import caching

PACKAGE_ROOT = Path(__file__).resolve().parent

# A line that imports numba or one of its modules; a file that only names numba (the report's
# package versions) is not compiled, and editing it must keep the cache.
_IMPORTS_NUMBA = re.compile(rb"^[ \t]*(?:import|from)[ \t]+numba\b", re.MULTILINE)


def imports_numba(text: bytes) -> bool:
    """Whether a module's source (bytes) imports numba or one of its modules."""
    return _IMPORTS_NUMBA.search(text) is not None


@functools.cache
def compiled_sources_stamp(root: Path = PACKAGE_ROOT) -> str:
    """SHA-256 over the relative path and bytes of every .py file under root that imports
    numba (the files whose code or constants are compiled)."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if imports_numba(text):
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(b"\0")
            digest.update(text)
    return digest.hexdigest()


def _stamped(base: type, root: Path) -> type:
    """``base`` (a numba file-backed locator) for files under root, stamped with their own
    file and ``compiled_sources_stamp(root)``."""

    class Locator(base):
        def get_source_stamp(self):
            return (super().get_source_stamp(), compiled_sources_stamp(root))

        @classmethod
        def from_function(cls, py_func, py_file):
            if not Path(py_file).resolve().is_relative_to(root):
                return None
            return super().from_function(py_func, py_file)

    Locator.__name__ = Locator.__qualname__ = f"Package{base.__name__}"
    Locator.package_root = root
    return Locator


def install(root: Path = PACKAGE_ROOT) -> None:
    """Put the stamped locators for files under root ahead of numba's own (idempotent). The
    order numba uses stays: NUMBA_CACHE_DIR if set, else the source's __pycache__, else the
    user-wide cache."""
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl   # its name in older numba
    classes = impl._locator_classes
    if any(getattr(c, "package_root", None) == root for c in classes):
        return
    bases = (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator,
             caching.UserWideCacheLocator)
    classes[0:0] = [_stamped(base, root) for base in bases]


install()
