"""Run one scenario on either engine: :func:`simulate` prepares the run once
(:func:`zonoftc.sim.setup.prepare`) and hands it to the reference engine
(:mod:`zonoftc.sim.closed_loop`) or the compiled one (:mod:`zonoftc.sim.fast`, imported only
when asked for, so the reference engine never pays for numba)."""

from __future__ import annotations

from pathlib import Path

from zonoftc.design.gains import Designs
from zonoftc.errors import ConfigError
from zonoftc.robot.params import CRS_A465, ManipulatorParams
from zonoftc.scenario import Scenario
from zonoftc.sim.results import SimulationResult
from zonoftc.sim.setup import ENGINES, ProgressFn, check_memory, prepare


def simulate(
    scenario: Scenario,
    *,
    engine: str = "reference",
    designs: Designs | None = None,
    params: ManipulatorParams = CRS_A465,
    progress: ProgressFn | None = None,
    stream: Path | None = None,
    memory_limit: int | None = None,
) -> SimulationResult:
    """Run one scenario.

    Parameters
    ----------
    scenario : Scenario
    engine : {"fast", "reference"}
        "reference" is the readable numpy engine; "fast" the compiled one (same results).
    designs : Designs, optional
        Precomputed gains (default: the on-disk design cache).
    params : ManipulatorParams
    progress : callable(done, total), optional
        Called about a hundred times during the run.
    stream : path, optional
        Engine "fast": write the logs to this HDF5 file as the run goes
        (:func:`zonoftc.sim.longrun.run_chunked`).
    memory_limit : int, optional
        Bytes the run's arrays may take (default: the available memory); checked before
        anything is allocated (:func:`zonoftc.sim.setup.check_memory`).

    Raises
    ------
    ConfigError
        A bad engine, ``stream`` with the reference engine, a run whose arrays would exceed the
        memory limit (one line naming the estimate and ``--log-every`` / ``--stream``).
    """
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {ENGINES}, got {engine!r}")
    if stream is not None and engine != "fast":
        raise ConfigError("streamed logs (--stream) need engine 'fast'")
    check_memory(scenario, engine=engine, stream=stream is not None, limit=memory_limit,
                 disk_dir=None if stream is None else Path(stream).parent)
    setup = prepare(scenario, designs=designs, params=params)
    if engine == "fast":
        from zonoftc.sim.fast import run_fast  # numba: only when asked for

        return run_fast(setup, progress=progress, stream=stream)
    from zonoftc.sim.closed_loop import run_reference

    return run_reference(setup, progress=progress)


__all__ = ["simulate"]
