"""numba's cache follows a module's declared dependencies (zonoftc.jitcache).

Two throw-away modules in a temporary directory: ``prim.py`` with a compiled primitive and
``kern.py`` whose cached kernel compiles it in. Each step runs in a fresh interpreter (a cache
load, as a new session would). After an edit of prim.py only, a kernel declared with
``depends_on`` returns the new value; the same kernel without the declaration returns the stale
one (numba's own behaviour, which makes the first check meaningful).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import zonoftc

PRIM = "from numba import njit\n\n\n@njit(cache=True)\ndef value():\n    return {v}\n"
KERN = """import sys
from pathlib import Path
{declare}
from numba import njit
from prim import value


@njit(cache=True)
def kernel():
    return value() + 1000


print(kernel())
"""


def _run(d: Path) -> int:
    env = dict(os.environ)
    env.pop("NUMBA_CACHE_DIR", None)
    env["PYTHONPATH"] = os.pathsep.join([str(d), str(Path(zonoftc.__file__).parents[1])])
    out = subprocess.run([sys.executable, str(d / "kern.py")], env=env, capture_output=True,
                         text=True, check=True, timeout=300)
    return int(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("declared", [True, False])
def test_edit_of_a_dependency_recompiles_only_when_declared(tmp_path, declared):
    declare = ("from zonoftc import jitcache\n"
               "jitcache.depends_on(__file__, Path(__file__).parent / 'prim.py')"
               if declared else "")
    (tmp_path / "kern.py").write_text(KERN.format(declare=declare))
    (tmp_path / "prim.py").write_text(PRIM.format(v=1))
    assert _run(tmp_path) == 1001
    assert _run(tmp_path) == 1001  # from the cache
    assert any(p.suffix == ".nbi" and p.name.startswith("kern.")
               for p in (tmp_path / "__pycache__").iterdir())
    (tmp_path / "prim.py").write_text(PRIM.format(v=2))
    assert _run(tmp_path) == (1002 if declared else 1001)


def test_enclosure_and_bank_declare_their_dependencies():
    from zonoftc import jitcache
    from zonoftc.joints import observer
    from zonoftc.robots import enclosure

    pkg = Path(zonoftc.__file__).parent
    for mod, deps in ((enclosure, ["sets/affine.py"]),
                      (observer, ["robots/enclosure.py", "sets/affine.py"])):
        key = jitcache._key(mod.__file__)
        assert jitcache._DEPENDS[key] == tuple(jitcache._key(pkg / d) for d in deps)


def test_compiled_sources_follow_the_imports_through_the_modules_that_compile_code(tmp_path):
    """The numba cache's file list is derived from the code: a module's zonoftc imports (also
    inside a function), followed through the modules that compile code; a module of constants
    only is listed but not followed; a module nothing compiled imports is not listed."""
    from zonoftc import jitcache
    from zonoftc.sim.kernels import jit

    src = Path(zonoftc.__file__).resolve().parent
    files = set(jitcache.compiled_sources(*jit.KERNEL_FILES))
    assert {src / "supervision.py", src / "sim" / "state.py", src / "sim" / "simd.py",
            src / "sensors.py", src / "controller" / "switching.py",
            src / "detection" / "acceleration.py"} <= files
    assert set(jit.KERNEL_FILES) <= files
    # the Python side of the engine is not compiled: editing it keeps the cache
    assert not {src / "sim" / "setup.py", src / "sim" / "results.py", src / "sim" / "build.py",
                src / "sim" / "fast.py", src / "monitor.py"} & files

    mod = tmp_path / "user_kernels.py"
    mod.write_text("import numba\n\n\ndef f():\n    from zonoftc.sim import state\n")
    deps = (src / "sim" / "__init__.py", src / "sim" / "state.py")  # the package's too
    assert jitcache.compiled_sources(mod) == tuple(sorted({mod.resolve(), *deps}))
    jitcache.depends_on_imports(mod)
    assert jitcache._DEPENDS[jitcache._key(mod)] == tuple(jitcache._key(d) for d in deps)
