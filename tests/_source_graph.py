"""zonoftc's module graph read from the source, and the compiled kernels a test module needs.

Everything is read with ``ast``; nothing of zonoftc is imported, so tests/conftest.py can ask
before any kernel is compiled. Not a test module (no ``test_``).

- :func:`import_graph`: module -> the zonoftc modules it imports, anywhere in its body (imports
  inside functions count: tests/test_architecture.py checks the graph has no cycle).
- :func:`kernels_of_source`: which of the kernels that tests/_warm_kernels.py compiles aside
  (``"engine"``: the simulation's loop, ``zonoftc.sim.fast``; ``"monitor"``: the online
  monitor's step, ``zonoftc.monitor``) a test module's code can reach. A module reaches a kernel
  when something it imports (a statement anywhere in it, or an import written in a string that
  it runs in a subprocess) reaches the kernel's module in the graph, when it invokes a command of
  the ``zonoftc`` app (named by a string constant) whose function reaches it, or when it runs the
  scripts of benchmarks/ (those scripts' own kernels). The app's modules (``zonoftc.cli*``) are
  entered only through the commands a test names: importing the app to run ``--version`` compiles
  nothing.
"""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
PACKAGE = "zonoftc"
#: kernel -> the module whose import compiles it
KERNEL_MODULES = {"engine": f"{PACKAGE}.sim.fast", "monitor": f"{PACKAGE}.monitor"}
_CLI = f"{PACKAGE}.cli"
_QUOTED = re.compile(r"[\"']([\w-]+)[\"']")
_CODE_IMPORT = re.compile(r"(?:^|[\s;\"'])(?:from\s+(zonoftc[\w.]*)\s+import\s+([\w, ]+)"
                          r"|import\s+(zonoftc[\w.]*(?:\s*,\s*zonoftc[\w.]*)*))")


def _module_name(path: Path, src: Path = SRC) -> str:
    parts = list(path.relative_to(src).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules(src: Path = SRC) -> dict[str, Path]:
    return {_module_name(p, src): p for p in sorted((src / PACKAGE).rglob("*.py"))}


def resolve(base: str, level: int, module: str | None, is_package: bool) -> str:
    """The absolute dotted name of ``from <level dots><module> import ...`` in module ``base``."""
    if level == 0:
        return module or ""
    parts = base.split(".")
    # a package's own name is its __init__'s: one dot means the package itself
    anchor = parts if is_package else parts[:-1]
    anchor = anchor[: len(anchor) - (level - 1)]
    return ".".join(anchor + ([module] if module else []))


def target(name: str, mods: dict[str, Path]) -> str | None:
    """The most specific zonoftc module that ``import name`` executes, or None if outside."""
    parts = name.split(".")
    while parts:
        candidate = ".".join(parts)
        if candidate in mods:
            return candidate
        parts.pop()
    return None


def _imports(tree: ast.AST, name: str, is_package: bool, mods: dict[str, Path]) -> set[str]:
    """The zonoftc modules the import statements anywhere under ``tree`` execute.

    ``from pkg import sub`` counts as an import of ``pkg.sub`` when that is a module, else of
    ``pkg``; ``import a.b.c`` counts as an import of the deepest module of the name.
    """
    found: set[str] = set()
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            origin = resolve(name, node.level, node.module, is_package)
            for alias in node.names:
                sub = f"{origin}.{alias.name}"
                targets.append(sub if sub in mods else origin)
        for t in targets:
            resolved = target(t, mods)
            if resolved is not None and resolved != name:
                found.add(resolved)
    return found


def import_graph(src: Path = SRC) -> dict[str, set[str]]:
    """Edges module -> the zonoftc modules it imports, anywhere in its body."""
    mods = modules(src)
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        graph[name] = _imports(tree, name, path.name == "__init__.py", mods)
    return graph


def _reaches(graph: dict[str, set[str]], start: set[str], goal: str) -> bool:
    """Whether a path from ``start`` reaches ``goal`` without passing through the app."""
    seen: set[str] = set()
    stack = [m for m in start if not m.startswith(_CLI)]
    while stack:
        m = stack.pop()
        if m == goal:
            return True
        if m in seen:
            continue
        seen.add(m)
        stack.extend(n for n in graph.get(m, ()) if not n.startswith(_CLI))
    return False


def _command_imports(tree: ast.Module, name: str, mods: dict[str, Path]) -> dict[str, set[str]]:
    """The commands a module of the app defines (``@app.command(...)``): name -> the modules
    imported by the module's top level, by the command's function and by the module's
    functions it refers to, recursively."""
    functions = {n.name: n for n in tree.body
                 if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}
    top: set[str] = set()
    for node in tree.body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            top |= _imports(node, name, False, mods)

    def closure(fn: ast.AST) -> set[str]:
        found, todo, seen = set(top), [fn], set()
        while todo:
            f = todo.pop()
            if id(f) in seen:
                continue
            seen.add(id(f))
            found |= _imports(f, name, False, mods)
            todo += [functions[n.id] for n in ast.walk(f)
                     if isinstance(n, ast.Name) and n.id in functions]
        return found

    commands: dict[str, set[str]] = {}
    for node in ast.walk(tree):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for dec in node.decorator_list:
            if (isinstance(dec, ast.Call) and isinstance(dec.func, ast.Attribute)
                    and dec.func.attr == "command"):
                named = [a.value for a in dec.args if isinstance(a, ast.Constant)]
                commands[named[0] if named else node.name.replace("_", "-")] = closure(node)
    return commands


@functools.cache
def _source() -> tuple[dict[str, set[str]], dict[str, Path], dict[str, frozenset[str]]]:
    """The graph, the modules, and the app's commands (:func:`_command_imports`)."""
    mods = modules()
    graph = import_graph()
    commands: dict[str, frozenset[str]] = {}
    for name, path in mods.items():
        if name.startswith(_CLI):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for command, found in _command_imports(tree, name, mods).items():
                commands[command] = frozenset(found)
    return graph, mods, commands


def kernels_of_source(text: str, *, _depth: int = 0) -> frozenset[str]:
    """The kernels (keys of :data:`KERNEL_MODULES`) that the test module ``text`` can reach."""
    graph, mods, commands = _source()
    tree = ast.parse(text)
    imported = _imports(tree, "tests", False, mods)
    strings = [n.value for n in ast.walk(tree)
               if isinstance(n, ast.Constant) and isinstance(n.value, str)]
    for s in strings:  # code run in a subprocess: python -c "from zonoftc.x import y"
        for m in _CODE_IMPORT.finditer(s):
            if m.group(1):
                for alias in m.group(2).split(","):
                    sub = f"{m.group(1)}.{alias.strip()}"
                    imported.add(sub if sub in mods else target(m.group(1), mods) or "")
            else:
                imported |= {target(n.strip(), mods) or "" for n in m.group(3).split(",")}
    imported.discard("")
    if any(m.startswith(_CLI) for m in imported):  # the app: the commands the module names
        named = set(strings)  # runner.invoke(app, ["run", ...]), or quoted in a code string
        named |= {w for s in strings if "zonoftc.cli" in s for w in _QUOTED.findall(s)}
        for command in named:
            imported |= commands.get(command, frozenset())
    found = {k for k, mod in KERNEL_MODULES.items() if _reaches(graph, imported, mod)}
    if _depth == 0 and any(s == "benchmarks" or s.startswith("benchmarks/") for s in strings):
        for script in sorted((ROOT / "benchmarks").glob("*.py")):
            found |= kernels_of_source(script.read_text(encoding="utf-8"), _depth=1)
    return frozenset(found)


@functools.cache
def kernels_of(path: Path) -> frozenset[str]:
    """:func:`kernels_of_source` of a test file and of the conftest.py files of its directories
    below tests/ (their fixtures run for the file's tests); cached per path."""
    found = set(kernels_of_source(path.read_text(encoding="utf-8")))
    tests = ROOT / "tests"
    for parent in path.resolve().parents:
        if parent == tests or tests not in parent.parents:
            break
        conftest = parent / "conftest.py"
        if conftest.exists():
            found |= kernels_of_source(conftest.read_text(encoding="utf-8"))
    return frozenset(found)
