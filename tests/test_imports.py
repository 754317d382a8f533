"""No import cycle in airpath: every module imports on its own in a fresh interpreter, and the
static graph of the package's imports of itself is acyclic (also counting the imports deferred
into functions, the usual way to hide a cycle)."""

import ast
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import airpath

SRC = Path(airpath.__file__).resolve().parents[1]  # the tree under test (PYTHONPATH wins)
PACKAGE = "airpath"


def package_modules(src: Path, package: str) -> dict[str, Path]:
    """Dotted module name -> file of every module of ``package`` below ``src``."""
    mods = {}
    for path in sorted((src / package).rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        mods[".".join(parts)] = path
    return mods


def _import_nodes(tree: ast.Module, deferred: bool):
    """(import statement, runs at import time) pairs: the statements of module and class
    bodies (also under module-level if/try/with), with ``deferred`` also those in functions."""
    todo = [(node, True) for node in tree.body]
    while todo:
        node, now = todo.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node, now
            continue
        in_function = isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
        if deferred or not in_function:
            todo.extend((child, now and not in_function) for child in ast.iter_child_nodes(node))


def _ancestors(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def import_graph(src: Path, package: str, deferred: bool = False) -> dict[str, set[str]]:
    """Module -> the package's modules it imports. ``from p.x import y`` resolves to the module
    p.x.y where y is a module, else to p.x. At import time, importing p.x.y also runs the
    packages p and p.x, except those the importer sits in (initialised or initialising already).
    ``deferred``: add the imports inside functions (direct edges: by the time they run the
    importer is complete, so a package __init__ they pass through cannot catch it half-built).
    """
    mods = package_modules(src, package)
    graph = {}
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        own = set(_ancestors(name))
        runs = set()
        for node, now in _import_nodes(ast.parse(path.read_text(), str(path)), deferred):
            if isinstance(node, ast.Import):
                targets = {a.name for a in node.names if a.name in mods}
            else:
                base = node.module or ""
                if node.level:  # relative: from the importer's package, level - 1 further up
                    pkg = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = ".".join(pkg[: len(pkg) - node.level + 1] + ([base] if base else []))
                targets = {f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base
                           for a in node.names}
                targets &= mods.keys()
            for target in targets:
                runs.add(target)  # even the importer's own package, when a name is taken from it
                if now:
                    runs.update(a for a in _ancestors(target) if a not in own)
        runs.discard(name)
        graph[name] = runs
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str]:
    """One cycle [a, b, ..., a] of the directed graph, [] if it is acyclic."""
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    path: list[str] = []

    def visit(node: str) -> list[str]:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        path.pop()
        state[node] = 2
        return []

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)):
            return cycle
    return []


# The runner: a fresh interpreter loads the third-party and standard libraries the package
# imports once, then forks a child per module, so each import of one of the package's modules
# starts from none of them loaded, without paying numpy/scipy/pandas every time.
_FORK_RUNNER = textwrap.dedent("""
    import importlib, json, os, sys, traceback
    package, names, preload = json.load(sys.stdin)
    for lib in preload:
        try:
            importlib.import_module(lib)
        except Exception:
            pass  # a library missing here fails the import that needs it, with its name
    failures = {}
    for name in names:
        loaded = [m for m in sys.modules if m == package or m.startswith(package + ".")]
        assert not loaded, loaded
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:
            os.close(r)
            code = 0
            try:
                importlib.import_module(name)
            except BaseException:
                os.write(w, traceback.format_exc().encode())
                code = 1
            os._exit(code)
        os.close(w)
        with os.fdopen(r, "rb") as f:
            err = f.read().decode()
        status = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
        if status != 0:
            failures[name] = err or f"exit status {status}"
    print(json.dumps(failures))
""")


def _external_imports(mods: dict[str, Path], package: str) -> list[str]:
    """Modules outside ``package`` imported at import time anywhere in it."""
    names = set()
    for path in mods.values():
        for node, _ in _import_nodes(ast.parse(path.read_text()), deferred=False):
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
            elif node.module and not node.level:
                names.add(node.module)
    return sorted(n for n in names if n.split(".")[0] != package)


def import_failures(src: Path, package: str) -> dict[str, str]:
    """Module -> traceback for each module of ``package`` (below ``src``) whose import fails
    when it is the first of the package's modules imported in the interpreter."""
    mods = package_modules(src, package)
    path = os.pathsep.join(p for p in (str(src), os.environ.get("PYTHONPATH")) if p)
    env = {**os.environ, "PYTHONPATH": path, "MPLBACKEND": "Agg"}
    if sys.platform.startswith("linux"):
        job = [package, sorted(mods), _external_imports(mods, package)]
        proc = subprocess.run([sys.executable, "-c", _FORK_RUNNER], env=env, text=True,
                              input=json.dumps(job), capture_output=True, timeout=600,
                              check=False)
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout.strip().splitlines()[-1])
    failures = {}  # no dependable fork: one interpreter per module
    for name in sorted(mods):
        proc = subprocess.run([sys.executable, "-c", f"import {name}"], env=env, text=True,
                              capture_output=True, timeout=300, check=False)
        if proc.returncode != 0:
            failures[name] = proc.stderr
    return failures


def test_every_module_imports_on_its_own_in_a_fresh_interpreter():
    assert len(package_modules(SRC, PACKAGE)) > 50  # the walk found the package
    failures = import_failures(SRC, PACKAGE)
    assert not failures, "\n\n".join(f"{n}:\n{e}" for n, e in failures.items())


def test_module_import_graph_is_acyclic():
    graph = import_graph(SRC, PACKAGE)
    assert "airpath.engine.model" in graph["airpath.closed_loop"]  # it sees the imports
    assert find_cycle(graph) == []


def test_no_cycle_behind_imports_deferred_into_functions():
    # A cycle hidden by moving one import into a function still ties the two modules together
    # (and breaks on the next refactor that hoists it). airpath.tuning.metrics <->
    # airpath.tuning.response was one, invisible to the test above, until the step metrics
    # moved to airpath.metrics, which imports neither.
    assert find_cycle(import_graph(SRC, PACKAGE, deferred=True)) == []


def contributing_layers() -> dict[str, int]:
    """Top-level package or module of airpath -> its layer, from CONTRIBUTING.md's table."""
    text = (SRC.parent / "CONTRIBUTING.md").read_text()
    layers = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0].isdigit():
            for name in cells[1].split(","):
                layers[name.strip()] = int(cells[0])
    return layers


def test_packages_import_only_lower_layers():
    layers = contributing_layers()
    top = {m.split(".")[1] for m in package_modules(SRC, PACKAGE) if "." in m}
    assert top == set(layers), f"CONTRIBUTING.md's layers list {sorted(layers)}, the package " \
        f"has {sorted(top)}"
    bad = []
    for mod, deps in import_graph(SRC, PACKAGE, deferred=True).items():
        if "." not in mod:
            continue
        me = mod.split(".")[1]
        for dep in deps:
            other = dep.split(".")[1] if "." in dep else None
            if other is None or other == me:
                continue
            if not (layers[other] < layers[me] or layers[other] == layers[me] == 0):
                bad.append(f"{mod} (layer {layers[me]}) imports {dep} (layer {layers[other]})")
    assert not bad, "imports against CONTRIBUTING.md's layers:\n" + "\n".join(sorted(bad))


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(textwrap.dedent(text))


def test_graph_finds_cycles_through_from_imports_packages_and_functions(tmp_path):
    _write(tmp_path, {
        "pk/__init__.py": "",
        "pk/a.py": "from pk import b\n",  # a -> b: b is a module
        "pk/b.py": "def f():\n    from pk.a import x\n",  # b -> a only when f runs
        "pk/sub/__init__.py": "from pk.sub.c import y\n",
        "pk/sub/c.py": "y = 1\n",
        "pk/d.py": "from pk.sub.c import y\n",  # runs pk.sub's __init__ too
    })
    top = import_graph(tmp_path, "pk")
    assert top["pk.a"] == {"pk.b"} and top["pk.b"] == set()
    assert top["pk.d"] == {"pk.sub", "pk.sub.c"}
    assert top["pk.sub.c"] == set()  # its own package is no edge
    assert find_cycle(top) == []
    assert find_cycle(import_graph(tmp_path, "pk", deferred=True)) == ["pk.a", "pk.b", "pk.a"]
    # A package whose __init__ imports a module that imports the package back: a real cycle.
    _write(tmp_path, {"pk/sub/c.py": "from pk.d import z\ny = 1\n"})
    assert find_cycle(import_graph(tmp_path, "pk")) == ["pk.d", "pk.sub", "pk.sub.c", "pk.d"]


def test_each_import_is_fresh_and_a_real_cycle_fails(tmp_path):
    _write(tmp_path, {
        "pk/__init__.py": "",
        "pk/a.py": "from pk.b import f\n\ndef g():\n    return f\n",
        "pk/b.py": "from pk.a import g\n\ndef f():\n    return g\n",  # a <-> b at import
        "pk/d.py": "Y = 1\n",
        # Works only if pk.d happens to be imported before: in one shared interpreter that
        # loops over the sorted modules it would, in a fresh one it does not.
        "pk/z.py": "import pk\n\nX = pk.d.Y\n",
    })
    failures = import_failures(tmp_path, "pk")
    assert sorted(failures) == ["pk.a", "pk.b", "pk.z"]
    assert "partially initialized" in failures["pk.a"]
    assert "AttributeError" in failures["pk.z"]
