"""Gain schedules (polytope + observer gains per sensor pair + feedback gain) and their disk cache.

The designs depend on every input (parameters, T, options, the design code and the solver), so the
cache key is a SHA-256 over all of them. Entries are ``<key>.npz`` (``np.savez``; loaded with
``allow_pickle=False``) plus a ``<key>.json`` sidecar of metadata holding the key, the SHA-256 of
the npz bytes and the certificates. Nothing is pickled.

Both files are written atomically (:mod:`zonoftc.atomic`), the sidecar last. An entry that fails
to load for any reason (truncated, unreadable, another format, hash mismatch) is designed again
and rewritten, never trusted and never an error. A cache that cannot be written (read-only or
full) is logged as a warning: the cache only saves time, the designs are used all the same.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import logging
import os
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import version as _dist_version
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from zonoftc import __version__
from zonoftc.atomic import atomic_write, make_dir, write_text
from zonoftc.design.lmi import (
    SOLVER,
    Certificate,
    FeedbackDesign,
    FeedbackLMIOptions,
    ObserverDesign,
    ObserverLMIOptions,
    design_feedback,
    design_observer,
)
from zonoftc.errors import ConfigError, OutputError
from zonoftc.lpv.polytope import PolytopeOptions, PolytopicModel, _check_T
from zonoftc.robot.params import ManipulatorParams

__all__ = [
    "C_PAIR",
    "DESIGN_CODE_VERSION",
    "DesignOptions",
    "Designs",
    "FeedbackDesign",
    "ObserverDesign",
    "default_cache_dir",
    "design_key",
    "load_or_design",
]

_log = logging.getLogger(__name__)

DESIGN_CODE_VERSION = "2"  # 2: noise-shaped observer LMI with the covariance bound Sigma
"""Bumped whenever the design formulation changes, so old cache entries are not reused."""

C_PAIR = np.array([[1.0, 0.0, 0.0, 0.0], [-1.0, 1.0, 0.0, 0.0]])  # eq. (12), same for every pair
C_PAIR.flags.writeable = False

_POLY_FIELDS = (
    "vertices_A",
    "vertices_B",
    "vertices_A_d",
    "vertices_B_d",
    "rho_lo",
    "rho_hi",
    "theta_mean",
    "theta_scale",
    "W",
)


@dataclass(frozen=True)
class DesignOptions:
    """All algorithm options of a gain schedule (problem data stays in params, T, pairs).

    Parameters
    ----------
    polytope : PolytopeOptions
    observer : ObserverLMIOptions
        Default options of every pair's observer.
    feedback : FeedbackLMIOptions
    observer_overrides : tuple of (str, ObserverLMIOptions)
        Per-pair options replacing ``observer`` for the named pairs.
    """

    polytope: PolytopeOptions = field(default_factory=PolytopeOptions)
    observer: ObserverLMIOptions = field(default_factory=ObserverLMIOptions)
    feedback: FeedbackLMIOptions = field(default_factory=FeedbackLMIOptions)
    observer_overrides: tuple[tuple[str, ObserverLMIOptions], ...] = ()

    def observer_for(self, pair: str) -> ObserverLMIOptions:
        """The observer options of ``pair``."""
        for name, opts in self.observer_overrides:
            if name == pair:
                return opts
        return self.observer


@dataclass(frozen=True, eq=False)
class Designs:
    """A complete gain schedule: the polytope, one observer design per sensor pair, K.

    Attributes
    ----------
    polytope : PolytopicModel
    observers : Mapping[str, ObserverDesign]
        Read-only, keyed by sensor-pair name, in the order given.
    feedback : FeedbackDesign
    key : str
        SHA-256 of all inputs (see :func:`design_key`).
    """

    polytope: PolytopicModel
    observers: Mapping[str, ObserverDesign]
    feedback: FeedbackDesign
    key: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "observers", MappingProxyType(dict(self.observers)))

    @property
    def pairs(self) -> tuple[str, ...]:
        """Sensor-pair names."""
        return tuple(self.observers)


def _jsonable(v: Any) -> Any:
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {f.name: _jsonable(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple | list):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def _check_pairs(pairs: Sequence[str]) -> tuple[str, ...]:
    if isinstance(pairs, str):
        raise ConfigError(f"pairs must be a sequence of names, got the string {pairs!r}")
    out = tuple(pairs)
    if not out or not all(isinstance(p, str) and p for p in out) or len(set(out)) != len(out):
        raise ConfigError(f"pairs must be distinct non-empty names, got {out!r}")
    return out


@functools.cache
def _solver_versions() -> tuple[str, str]:
    """cvxpy's and clarabel's versions, from the installed metadata (~10 ms a lookup: once)."""
    return _dist_version("cvxpy"), _dist_version("clarabel")


def _inputs(
    params: ManipulatorParams, T: float, pairs: tuple[str, ...], options: DesignOptions
) -> dict[str, Any]:
    cvxpy_version, clarabel_version = _solver_versions()
    return {
        "params": _jsonable(params),
        "T": float(T),
        "pairs": list(pairs),
        "C": C_PAIR.tolist(),
        "options": _jsonable(options),
        "design_code_version": DESIGN_CODE_VERSION,
        "zonoftc_version": __version__,
        "solver": SOLVER,
        # from the installed metadata, not cvxpy.__version__: importing cvxpy costs 1-4 s that
        # a cached load must not pay (the same strings: cvxpy and clarabel set __version__ from
        # their metadata; tests/design/test_gains.py checks it)
        "cvxpy_version": cvxpy_version,
        "clarabel_version": clarabel_version,
        "numpy_version": np.__version__,
    }


def design_key(
    params: ManipulatorParams,
    T: float,
    pairs: Sequence[str],
    options: DesignOptions | None = None,
) -> str:
    """SHA-256 (hex) over all inputs of a gain schedule.

    Hashes the canonical JSON (sorted keys, floats as their shortest repr) of the parameter
    values, T, the pair names, C, all options, the design-code and package versions and the
    solver name and version.
    """
    opts = DesignOptions() if options is None else options
    blob = json.dumps(_inputs(params, T, _check_pairs(pairs), opts), sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def default_cache_dir() -> Path:
    """``$ZONOFTC_CACHE_DIR`` if set, else ``~/.cache/zonoftc/designs``."""
    env = os.environ.get("ZONOFTC_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "zonoftc" / "designs"


def _design(
    params: ManipulatorParams, T: float, pairs: tuple[str, ...], opts: DesignOptions, key: str
) -> Designs:
    poly = PolytopicModel.build(params, T, opts.polytope)
    solved: dict[ObserverLMIOptions, ObserverDesign] = {}
    observers = {}
    for pair in pairs:
        o = opts.observer_for(pair)
        if o not in solved:  # the pairs share C: one LMI per distinct option set
            solved[o] = design_observer(poly, params, C_PAIR, o)
        observers[pair] = solved[o]
    fb = design_feedback(poly, params, opts.feedback)
    return Designs(polytope=poly, observers=observers, feedback=fb, key=key)


def _sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _save(d: Designs, inputs: dict[str, Any], directory: Path) -> None:
    make_dir(directory)
    arrays: dict[str, np.ndarray] = {"key": np.array(d.key)}
    arrays["poly_T"] = np.array(d.polytope.T)
    arrays["poly_energy_captured"] = np.array(d.polytope.energy_captured)
    for name in _POLY_FIELDS:
        arrays[f"poly_{name}"] = getattr(d.polytope, name)
    for i, (_, o) in enumerate(d.observers.items()):
        arrays[f"obs{i}_L_vertices"] = o.L_vertices
        arrays[f"obs{i}_P"] = o.P
        arrays[f"obs{i}_rate"] = np.array(o.rate)
        arrays[f"obs{i}_Sigma"] = o.Sigma
    arrays["fb_K"] = d.feedback.K
    arrays["fb_P"] = d.feedback.P
    arrays["fb_rate"] = np.array(d.feedback.rate)
    npz = directory / f"{d.key}.npz"
    atomic_write(npz, lambda fh: np.savez(fh, allow_pickle=False, **arrays))
    meta = {
        "key": d.key,
        "npz_sha256": _sha256_file(npz),
        "pairs": list(d.observers),
        "observer_certificates": [dataclasses.asdict(o.certificate) for o in d.observers.values()],
        "feedback_certificate": dataclasses.asdict(d.feedback.certificate),
        "inputs": inputs,
    }
    write_text(directory / f"{d.key}.json", json.dumps(meta, indent=1) + "\n")


#: What a damaged or foreign cache entry can raise while it is read back.
_LOAD_FAILURES = (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile, EOFError)


def _load(key: str, directory: Path) -> Designs | None:
    """The cached entry of ``key``, or None if absent or failing to load (never raises)."""
    npz, js = directory / f"{key}.npz", directory / f"{key}.json"
    if not (npz.is_file() and js.is_file()):
        return None
    try:
        return _read_entry(key, npz, js)
    except _LOAD_FAILURES as exc:  # truncated, another format, ...: not trusted
        _log.warning("design cache %s: entry does not load (%s), redesigning", key, exc)
        return None


def _read_entry(key: str, npz: Path, js: Path) -> Designs | None:
    try:
        meta = json.loads(js.read_text())
    except (OSError, json.JSONDecodeError):
        _log.info("design cache %s: unreadable sidecar, redesigning", key)
        return None
    if not isinstance(meta, dict):
        raise ValueError("sidecar is not a JSON object")
    if meta.get("key") != key or meta.get("npz_sha256") != _sha256_file(npz):
        _log.info("design cache %s: hash mismatch, redesigning", key)
        return None
    with open(npz, "rb") as fh, np.load(fh, allow_pickle=False) as z:  # fh: closed on failure
        if str(z["key"]) != key:
            _log.info("design cache %s: stored key mismatch, redesigning", key)
            return None
        poly = PolytopicModel(
            T=float(z["poly_T"]),
            energy_captured=float(z["poly_energy_captured"]),
            **{name: z[f"poly_{name}"] for name in _POLY_FIELDS},
        )
        observers = {}
        for i, pair in enumerate(meta["pairs"]):
            observers[pair] = ObserverDesign(
                L_vertices=z[f"obs{i}_L_vertices"],
                P=z[f"obs{i}_P"],
                rate=float(z[f"obs{i}_rate"]),
                certificate=Certificate(**meta["observer_certificates"][i]),
                Sigma=z[f"obs{i}_Sigma"],
            )
        fb = FeedbackDesign(
            K=z["fb_K"],
            P=z["fb_P"],
            rate=float(z["fb_rate"]),
            certificate=Certificate(**meta["feedback_certificate"]),
        )
    return Designs(polytope=poly, observers=observers, feedback=fb, key=key)


def load_or_design(
    params: ManipulatorParams,
    T: float,
    pairs: Sequence[str],
    options: DesignOptions | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
) -> Designs:
    """Load the gain schedule of these inputs from the cache, or design, verify and store it.

    Parameters
    ----------
    params : ManipulatorParams
    T : float
        Sampling time [s].
    pairs : sequence of str
        Sensor-pair names (all share ``C_PAIR``, eq. (12)); one observer design per name.
    options : DesignOptions, optional
    cache_dir : path, optional
        Defaults to :func:`default_cache_dir`.

    Returns
    -------
    Designs

    Raises
    ------
    DesignInfeasibleError
        From the design functions when no verified design exists for these options.
    """
    if not isinstance(params, ManipulatorParams):
        raise TypeError(f"params must be ManipulatorParams, got {type(params).__name__}")
    opts = DesignOptions() if options is None else options
    if not isinstance(opts, DesignOptions):
        raise TypeError(f"options must be DesignOptions, got {type(opts).__name__}")
    T = _check_T(T)
    pairs_t = _check_pairs(pairs)
    directory = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    key = design_key(params, T, pairs_t, opts)
    cached = _load(key, directory)
    if cached is not None:
        return cached
    d = _design(params, T, pairs_t, opts, key)
    try:
        _save(d, _inputs(params, T, pairs_t, opts), directory)
    except OutputError as exc:  # the cache saves time only; the designs are valid
        _log.warning("design cache not written (%s); the next run designs again", exc)
    return d
