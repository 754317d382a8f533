"""The FMU files this process extracted and the shared libraries it loaded, and what happens to
them at exit: each pythonfmu binary's state released while Python still runs, then the
extraction folders removed. Light on imports (FMPy only when extracting)."""

from __future__ import annotations

import atexit
import ctypes
import shutil
from pathlib import Path

_EXTRACTED: dict[str, tuple[object, str]] = {}
_BINARIES: set[str] = set()


def extracted(path: Path):
    """(model description, unzip folder) of an FMU, extracted once per process and file."""
    from fmpy import extract, read_model_description

    key = str(Path(path).resolve())
    if key not in _EXTRACTED:
        _EXTRACTED[key] = (read_model_description(key, validate=False), extract(key))
    return _EXTRACTED[key]


def loaded(library_path: str) -> None:
    """Note an FMU's shared library as loaded by this process (FMPy's ``fmu.dll._name``)."""
    _BINARIES.add(str(library_path))


def release_pythonfmu_state() -> None:
    """Release the interpreter state of each pythonfmu-exported binary while Python still runs.

    pythonfmu 0.7's binary destroys its static state at exit and then releases it a second time
    from its unload destructor, a use-after-free that can abort the process after all its work
    is done (docs/fmu-pythonfmu-exit.md). Its exported finalizePythonInterpreter, called here
    first, leaves both exit paths a null pointer. Other binaries do not export it: skipped.
    """
    for path in sorted(_BINARIES):
        try:
            release = ctypes.CDLL(path).finalizePythonInterpreter
        except (OSError, AttributeError):
            continue
        release.restype, release.argtypes = None, []
        release()


def remove_extractions() -> None:
    for _, d in _EXTRACTED.values():
        shutil.rmtree(d, ignore_errors=True)


def at_exit() -> None:
    release_pythonfmu_state()   # before the binaries' folders go
    remove_extractions()


atexit.register(at_exit)
