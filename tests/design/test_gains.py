"""Gain schedules and the on-disk design cache (design/gains.py)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from zonoftc.design import gains
from zonoftc.design.gains import (
    DesignOptions,
    Designs,
    default_cache_dir,
    design_key,
    load_or_design,
)
from zonoftc.design.lmi import ObserverLMIOptions
from zonoftc.errors import ConfigError, NonFiniteError
from zonoftc.robot.params import CRS_A465, ManipulatorParams

T = 1e-3
PAIRS = ("S1H_S2H", "S1H_S2E", "S1E_S2H", "S1E_S2E")


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("designs")


@pytest.fixture(scope="module")
def fresh(cache: Path) -> Designs:
    return load_or_design(CRS_A465, T, PAIRS, cache_dir=cache)


def _assert_equal_designs(a: Designs, b: Designs) -> None:
    assert a.key == b.key and a.pairs == b.pairs
    for name in gains._POLY_FIELDS:
        assert_array_equal(getattr(a.polytope, name), getattr(b.polytope, name))
    for p in a.pairs:
        assert_array_equal(a.observers[p].L_vertices, b.observers[p].L_vertices)
        assert_array_equal(a.observers[p].P, b.observers[p].P)
        assert a.observers[p].certificate == b.observers[p].certificate
    assert_array_equal(a.feedback.K, b.feedback.K)
    assert_array_equal(a.feedback.P, b.feedback.P)


def test_cold_design_writes_npz_and_json(fresh: Designs, cache: Path) -> None:
    assert (cache / f"{fresh.key}.npz").is_file()
    meta = json.loads((cache / f"{fresh.key}.json").read_text())
    assert meta["key"] == fresh.key and meta["pairs"] == list(PAIRS)
    assert meta["inputs"]["solver"] == "CLARABEL"
    with np.load(cache / f"{fresh.key}.npz", allow_pickle=False) as z:  # no object arrays
        assert all(z[k].dtype != object for k in z.files)


def test_cache_round_trip_loads_without_solving(fresh, cache, monkeypatch) -> None:
    def boom(*args, **kwargs):
        raise AssertionError("a cached design must not be re-solved")

    monkeypatch.setattr(gains, "design_observer", boom)
    monkeypatch.setattr(gains, "design_feedback", boom)
    loaded = load_or_design(CRS_A465, T, PAIRS, cache_dir=cache)
    _assert_equal_designs(fresh, loaded)


def test_cached_designs_equal_fresh_ones(fresh, tmp_path) -> None:
    again = load_or_design(CRS_A465, T, PAIRS, cache_dir=tmp_path)  # a second cold solve
    _assert_equal_designs(fresh, again)


def test_key_depends_on_every_input(fresh) -> None:
    base = design_key(CRS_A465, T, PAIRS)
    assert base == fresh.key and len(base) == 64
    changed = [
        design_key(CRS_A465, 2e-3, PAIRS),
        design_key(CRS_A465, T, PAIRS[:2]),
        design_key(ManipulatorParams(f1=2.5), T, PAIRS),
        design_key(CRS_A465, T, PAIRS, DesignOptions(observer=ObserverLMIOptions(rate=0.95))),
    ]
    assert len({base, *changed}) == 5


def test_tampered_entry_is_redesigned(fresh, cache, monkeypatch) -> None:
    npz = cache / f"{fresh.key}.npz"
    with np.load(npz, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["fb_K"] = 2.0 * arrays["fb_K"]
    with open(npz, "wb") as fh:
        np.savez(fh, **arrays)
    calls = []
    real = gains.design_feedback
    monkeypatch.setattr(gains, "design_feedback", lambda *a, **k: calls.append(1) or real(*a, **k))
    d = load_or_design(CRS_A465, T, PAIRS, cache_dir=cache)
    assert calls == [1]  # hash mismatch detected: the doubled gain was not used
    _assert_equal_designs(fresh, d)


@pytest.mark.parametrize("damage", ["truncated npz", "sidecar without pairs", "sidecar a list"])
def test_an_entry_that_fails_to_load_is_redesigned_and_rewritten(
    fresh, cache, monkeypatch, damage
) -> None:
    npz, js = cache / f"{fresh.key}.npz", cache / f"{fresh.key}.json"
    meta = json.loads(js.read_text())
    if damage == "truncated npz":  # with a matching hash, so that the loader itself must cope
        os.truncate(npz, npz.stat().st_size // 2)
        meta["npz_sha256"] = hashlib.sha256(npz.read_bytes()).hexdigest()
    elif damage == "sidecar without pairs":
        del meta["pairs"]
    else:
        meta = [meta]
    js.write_text(json.dumps(meta))
    calls = []
    # the design itself is tested above; here it only counts (and returns the fresh one)
    monkeypatch.setattr(gains, "_design", lambda *a: calls.append(1) or fresh)
    d = load_or_design(CRS_A465, T, PAIRS, cache_dir=cache)  # no traceback
    assert calls == [1]
    _assert_equal_designs(fresh, d)
    again = load_or_design(CRS_A465, T, PAIRS, cache_dir=cache)
    assert calls == [1]  # the entry was rewritten whole and loads again
    _assert_equal_designs(fresh, again)


def test_a_cache_that_cannot_be_written_is_a_warning(tmp_path, monkeypatch, caplog) -> None:
    blocked = tmp_path / "file"
    blocked.write_text("a file where the cache directory should be")
    monkeypatch.setattr(gains, "_design", lambda *a: "designed")
    with caplog.at_level("WARNING", logger="zonoftc.design.gains"):
        monkeypatch.setattr(gains, "_save", _raise_output_error)
        assert load_or_design(CRS_A465, T, PAIRS, cache_dir=blocked) == "designed"
    assert "design cache not written" in caplog.text and "No space left" in caplog.text


def _raise_output_error(*a) -> None:
    from zonoftc.errors import OutputError

    raise OutputError("cannot write x.npz: No space left on device", "x.npz")


def test_pairs_sharing_options_share_one_design_and_overrides_differ(tmp_path) -> None:
    slow = ObserverLMIOptions(rate=0.96)
    opts = DesignOptions(observer_overrides=(("S1E_S2E", slow),))
    d = load_or_design(CRS_A465, T, PAIRS, opts, cache_dir=tmp_path)
    assert d.observers["S1H_S2H"] is d.observers["S1H_S2E"]
    assert d.observers["S1E_S2E"].rate == 0.96
    assert d.observers["S1H_S2H"].rate == 0.98
    with pytest.raises(TypeError):
        d.observers["new"] = d.observers["S1H_S2H"]  # read-only mapping
    loaded = load_or_design(CRS_A465, T, PAIRS, opts, cache_dir=tmp_path)
    assert loaded.observers["S1E_S2E"].rate == 0.96


def test_default_cache_dir_honours_environment(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("ZONOFTC_CACHE_DIR", str(tmp_path))
    assert default_cache_dir() == tmp_path
    monkeypatch.delenv("ZONOFTC_CACHE_DIR")
    assert default_cache_dir().parts[-3:] == (".cache", "zonoftc", "designs")


@pytest.mark.parametrize("pairs", [(), ("a", "a"), "S1H_S2E", ("",)])
def test_bad_pairs(pairs, tmp_path) -> None:
    with pytest.raises(ConfigError, match="pairs"):
        load_or_design(CRS_A465, T, pairs, cache_dir=tmp_path)


def test_bad_T(tmp_path) -> None:
    with pytest.raises(NonFiniteError):
        load_or_design(CRS_A465, float("nan"), PAIRS, cache_dir=tmp_path)
    with pytest.raises(ConfigError):
        load_or_design(CRS_A465, 0.0, PAIRS, cache_dir=tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_options_are_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        DesignOptions().observer = ObserverLMIOptions()  # type: ignore[misc]


def test_key_versions_are_the_solver_packages_own() -> None:
    """The cache key reads the solver versions from the installed metadata (cvxpy is imported
    only to solve); they must be the strings the packages report, or every cached design would
    be keyed differently from the one that solved it."""
    import clarabel
    import cvxpy

    inputs = gains._inputs(CRS_A465, 1e-3, ("S1E-S2E",), gains.DesignOptions())
    assert inputs["cvxpy_version"] == cvxpy.__version__
    assert inputs["clarabel_version"] == clarabel.__version__


def test_a_cached_run_imports_no_solver_or_plotting_library(tmp_path) -> None:
    """Start-up: a run from cached designs imports neither cvxpy nor matplotlib,
    dask, scipy.optimize, scipy.linalg nor scipy.stats (each would cost 0.1-4 s per process)."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import zonoftc.cli, zonoftc.sim.engine, zonoftc.sim.fast, zonoftc.experiments.campaign\n"
        "from zonoftc.scenario import load_scenario\n"
        "from zonoftc.sim.setup import prepare\n"
        "heavy = ('cvxpy', 'clarabel', 'matplotlib', 'dask', 'scipy.optimize', 'scipy.linalg',\n"
        "         'scipy.stats', 'pandas', 'pyarrow')\n"
        "print(sorted(m for m in heavy if m in sys.modules))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(gains.__file__).resolve().parents[2])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True, cwd=tmp_path)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
