"""Numba's on-disk cache, keyed also by the files a compiled function compiles in.

numba's cache stamps a compiled function with the content hash of its own source file only: a
kernel of ``robots/enclosure.py`` that calls (and so compiles into itself) the primitives of
``sets/affine.py`` would load stale machine code from its cache after an edit of affine.py
alone. :func:`depends_on` declares, for one module, the other files its kernels compile in;
from then on the cache stamp of every ``cache=True`` function of that module is the SHA-256 of
its own file and of those files, so an edit of any of them recompiles on the next call (numba
finds the index's stamp changed and overwrites the entry).

Implemented with a cache locator (numba's ``_CacheLocator`` interface, the extension point of
``NUMBA_CACHE_LOCATOR_CLASSES``) put in front of numba's own: it answers only for the declared
modules and otherwise places the cache where numba would ($NUMBA_CACHE_DIR if set, else the
module's ``__pycache__``, else the user-wide cache). A user who sets
``NUMBA_CACHE_LOCATOR_CLASSES`` replaces numba's list, and this locator with it.
"""

from __future__ import annotations

import ast
import hashlib
import os
from pathlib import Path

from numba.core import caching

__all__ = ["compiled_sources", "depends_on", "depends_on_imports", "source_stamp"]

_DEPENDS: dict[str, tuple[str, ...]] = {}


def _key(path: str | os.PathLike[str]) -> str:
    return os.path.normcase(os.path.realpath(os.fspath(path)))


def source_stamp(py_file: str | os.PathLike[str]) -> str:
    """The cache stamp of ``py_file``'s kernels: SHA-256 of the file and its declared
    dependencies (in order)."""
    h = hashlib.sha256()
    for p in (_key(py_file), *_DEPENDS.get(_key(py_file), ())):
        h.update(Path(p).read_bytes())
    return h.hexdigest()


def depends_on(module_file: str | os.PathLike[str], *files: str | os.PathLike[str]) -> None:
    """Declare that the compiled functions of ``module_file`` compile in ``files`` (call it at
    the top of the module, before its first ``@njit(cache=True)``; pass ``__file__``)."""
    deps = tuple(_key(f) for f in files)
    for d in deps:
        if not Path(d).is_file():
            raise FileNotFoundError(f"jitcache.depends_on: {d} is not a file")
    _DEPENDS[_key(module_file)] = deps


def _module_file(name: str, root: Path) -> Path | None:
    """The source file of module ``name`` under ``root`` (a package's ``__init__.py``)."""
    base = root.joinpath(*name.split("."))
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p.resolve()
    return None


def _imported_modules(tree: ast.AST, path: Path, root: Path) -> set[str]:
    """Every module an ``import`` of ``tree`` (module level and inside functions) names, with
    ``from a import b`` also ``a.b`` (b may be a module); relative imports resolved."""
    try:
        package = ".".join(path.relative_to(root).with_suffix("").parts[:-1])
    except ValueError:  # a file outside the source tree: no relative import resolves
        package = ""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[:len(parts) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)
    return names


def compiled_sources(*files: Path, package: str = "zonoftc") -> tuple[Path, ...]:
    """The source files the kernels of ``files`` may compile in: those files and every module
    of ``package`` they import, transitively through the imported modules that compile code
    themselves (their source names numba: a kernel, a jitable, an intrinsic); a module that
    does not is included (its constants are compile-time constants) but not followed. Sorted,
    so the list (and a digest of it) depends only on the code."""
    root = Path(__file__).resolve().parents[1]
    todo = [Path(f).resolve() for f in files]
    found = set(todo)
    while todo:
        path = todo.pop()
        for name in _imported_modules(ast.parse(path.read_text(encoding="utf-8")), path, root):
            if name.split(".")[0] != package:
                continue
            q = _module_file(name, root)
            if q is None or q in found:
                continue
            found.add(q)
            if "numba" in q.read_text(encoding="utf-8"):
                todo.append(q)
    return tuple(sorted(found))


def depends_on_imports(module_file: str | os.PathLike[str]) -> None:
    """:func:`depends_on` with the files derived from the code: every zonoftc module that
    ``module_file`` imports, followed through those that compile code
    (:func:`compiled_sources`)."""
    own = Path(module_file).resolve()
    depends_on(own, *(p for p in compiled_sources(own) if p != own))


class _Stamped:
    """Mixin: the stamp covers the declared dependencies; only declared modules are served."""

    def get_source_stamp(self) -> str:
        return source_stamp(self._py_file)

    @classmethod
    def from_function(cls, py_func, py_file):
        if _key(py_file) not in _DEPENDS:
            return None
        return super().from_function(py_func, py_file)


class _UserProvided(_Stamped, caching.UserProvidedCacheLocator):
    pass


class _InTree(_Stamped, caching.InTreeCacheLocator):
    pass


class _UserWide(_Stamped, caching.UserWideCacheLocator):
    pass


_OURS = (_UserProvided, _InTree, _UserWide)
if not any(c in caching.CacheImpl._locator_classes for c in _OURS):
    caching.CacheImpl._locator_classes[0:0] = list(_OURS)
