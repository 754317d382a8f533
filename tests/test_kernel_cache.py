"""Numba's on-disk cache recompiles a kernel when a kernel it calls from another file changes
(airpath.kernel_cache)."""

import ast
import importlib
import inspect
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numba
import pytest

from airpath import kernel_cache

CALLER = """\
from numba import njit
{install}
from kpkg.callee import f


@njit(cache=True)
def g(x):
    return f(x)
"""
CALLEE = """\
from numba import njit


@njit(cache=True)
def f(x):
    return x + {inc}
"""
RUN = """\
import sys
sys.path.insert(0, {parent!r})
import kpkg.caller
print(kpkg.caller.g(1.0))
"""


def _run(parent: Path) -> float:
    out = subprocess.run([sys.executable, "-c", RUN.format(parent=str(parent))],
                         capture_output=True, text=True, check=True,
                         env={k: v for k, v in os.environ.items()
                              if not k.startswith("NUMBA_")})
    return float(out.stdout.strip())


@pytest.mark.parametrize("stamped", [True, False])
def test_a_cached_kernel_follows_a_change_to_a_kernel_it_calls_from_another_file(tmp_path,
                                                                                  stamped):
    pkg = tmp_path / "kpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    install = (f"from airpath.kernel_cache import install\nfrom pathlib import Path\n"
               f"install(Path({str(pkg)!r}))" if stamped else "")
    (pkg / "caller.py").write_text(CALLER.format(install=install))
    (pkg / "callee.py").write_text(CALLEE.format(inc="1.0"))
    assert _run(tmp_path) == 2.0
    assert _run(tmp_path) == 2.0   # from the cache
    assert list(pkg.glob("__pycache__/caller.g-*.nbc"))
    (pkg / "callee.py").write_text(CALLEE.format(inc="2.0"))
    # numba alone keeps the old f compiled into the cached g; stamped, g is compiled again
    assert _run(tmp_path) == (3.0 if stamped else 2.0)


def test_every_cached_airpath_kernel_is_stamped_with_all_compiled_sources():
    modules = sorted({p.relative_to(kernel_cache.PACKAGE_ROOT.parent).with_suffix("")
                      for p in kernel_cache.PACKAGE_ROOT.rglob("*.py")
                      if "cache=True" in p.read_text()})
    assert len(modules) >= 9
    seen = 0
    for rel in modules:
        module = importlib.import_module(".".join(rel.parts))
        for name, obj in vars(module).items():
            if (isinstance(obj, numba.core.registry.CPUDispatcher)
                    and inspect.getmodule(obj.py_func) is module and obj._cache is not None
                    and type(obj._cache).__name__ == "FunctionCache"):
                locator = obj._cache._impl.locator
                assert getattr(type(locator), "package_root", None) == kernel_cache.PACKAGE_ROOT, (
                    f"{module.__name__}.{name}")
                stamp = locator.get_source_stamp()
                assert stamp[1] == kernel_cache.compiled_sources_stamp()
                seen += 1
    assert seen >= 40


def test_the_stamp_covers_the_files_that_import_numba_and_only_those(tmp_path):
    (tmp_path / "a.py").write_text("import numba\n")
    (tmp_path / "b.py").write_text("x = 1\n")
    first = kernel_cache.compiled_sources_stamp.__wrapped__(tmp_path)
    (tmp_path / "b.py").write_text("x = 2\n")
    assert kernel_cache.compiled_sources_stamp.__wrapped__(tmp_path) == first
    (tmp_path / "a.py").write_text(textwrap.dedent("import numba\nX = 1\n"))
    second = kernel_cache.compiled_sources_stamp.__wrapped__(tmp_path)
    assert second != first
    # a file that names numba without importing it (the report's package versions) stays out
    (tmp_path / "b.py").write_text('VERSIONS = ("numpy", "numba")  # import numba: not here\n')
    assert kernel_cache.compiled_sources_stamp.__wrapped__(tmp_path) == second
    (tmp_path / "b.py").write_text("x = 1\nif x:\n    from numba.core import types\n")
    assert kernel_cache.compiled_sources_stamp.__wrapped__(tmp_path) != second


def test_compiled_code_reads_imported_names_only_from_stamped_modules():
    """A kernel freezes the globals it reads: those it imports from another airpath module must
    come from a module in the stamp (one that imports numba), or an edit of them is missed."""
    root = kernel_cache.PACKAGE_ROOT
    sources = {".".join(p.relative_to(root.parent).with_suffix("").parts): p.read_text()
               for p in root.rglob("*.py")}
    missed, kernels = [], 0
    for module, text in sources.items():
        tree = ast.parse(text)
        imported = {alias.asname or alias.name: node.module for node in tree.body
                    if isinstance(node, ast.ImportFrom)
                    and (node.module or "").startswith("airpath") for alias in node.names}
        for node in tree.body:
            decorators = [ast.unparse(d) for d in getattr(node, "decorator_list", [])]
            if isinstance(node, ast.FunctionDef) and any(
                    "njit" in d or d == "_jit" for d in decorators):
                kernels += 1
                missed += [f"{module}.{node.name} reads {n.id} from {imported[n.id]}"
                           for n in ast.walk(node) if isinstance(n, ast.Name) and n.id in imported
                           and not kernel_cache.imports_numba(
                               sources.get(imported[n.id], "").encode())]
    assert kernels >= 40
    assert not missed, missed
