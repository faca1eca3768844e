"""``zonoftc run`` under file-system faults: one line, exit 1, no result that claims completeness.

Each test injects one fault while the result is written (a file-size limit in a child process,
ENOSPC on the n-th file, a read-only directory), checks the one line and the exit code, that no
completion marker is left and that the loader refuses the directory, then runs the same command
again with the fault gone and checks the complete result. The faults are in the writing, so the
simulation is run once per module and the CLI's ``simulate`` returns it (the command, its files
and its errors are real).
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import pytest
from typer.testing import CliRunner

from zonoftc import atomic
from zonoftc.atomic import MARKER_NAME, check_complete
from zonoftc.cli import app
from zonoftc.errors import IncompleteResultError
from zonoftc.sim import engine
from zonoftc.sim.results import SimulationResult

REPO = Path(__file__).resolve().parents[1]
SIM1 = REPO / "scenarios" / "paper_sim1.toml"
FIGURES = ["fig3_tracking.png", "fig4_residual_R1.png", "fig5_residual_R2.png",
           "fig6_switching.png", "fig7_tracking_error.png"]  # fmt: skip


@pytest.fixture(scope="module")
def simulated(tmp_path_factory) -> tuple[Path, SimulationResult]:
    """The short scenario and its result, simulated once."""
    from zonoftc.scenario import load_scenario

    text = SIM1.read_text().replace("duration = 20.0", "duration = 0.3").replace(
        "time = 9.999", "time = 0.2"
    )
    path = tmp_path_factory.mktemp("scenario") / "short.toml"
    path.write_text(text)
    return path, engine.simulate(load_scenario(path), engine="reference")


@pytest.fixture
def short(simulated, monkeypatch) -> Path:
    path, result = simulated
    monkeypatch.setattr(engine, "simulate", lambda *a, **k: result)
    return path


def _run(scenario: Path, out: Path, *extra: str):
    return CliRunner().invoke(
        app, ["run", str(scenario), "--out", str(out), "--engine", "reference", "--quiet", *extra]
    )


def _one_error_line(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    assert lines[0].startswith("error: ") and "Traceback" not in stderr
    return lines[0]


def _assert_refused(out: Path) -> None:
    assert not (out / MARKER_NAME).exists()
    with pytest.raises(IncompleteResultError, match="no completion marker"):
        SimulationResult.load(out)


def _assert_complete(out: Path, figures: bool = True) -> None:
    marker = check_complete(out)
    want = ["summary.json", "timeseries.npz", *(FIGURES if figures else [])]
    assert sorted(marker["files"]) == sorted(want)
    assert SimulationResult.load(out).steps == 300
    assert not [p for p in os.listdir(out) if p.endswith(".tmp")]


_FSIZE_CHILD = """
import resource, sys
sys.path.insert(0, {src!r})
from zonoftc.sim import engine, results
engine.simulate = lambda *a, **k: results.SimulationResult.load({ref!r})
save = results.SimulationResult.save
def save_on_a_small_disk(self, *a, **k):
    # the limit starts when the result is written (design and numba caches are read before)
    resource.setrlimit(resource.RLIMIT_FSIZE, (16384, 16384))
    return save(self, *a, **k)
results.SimulationResult.save = save_on_a_small_disk
from zonoftc.cli import app
app(prog_name="zonoftc")
"""


def test_run_under_a_file_size_limit_exits_1_and_leaves_no_complete_result(short, tmp_path):
    out = tmp_path / "out"
    assert _run(short, out, "--no-plots").exit_code == 0  # a complete old result
    _assert_complete(out, figures=False)
    ref = tmp_path / "ref"
    engine.simulate().save(ref)  # what the child's simulate returns
    script = textwrap.dedent(_FSIZE_CHILD.format(src=str(REPO / "src"), ref=str(ref)))
    res = subprocess.run(
        [sys.executable, "-c", script, "run", str(short), "--out", str(out), "--engine",
         "reference", "--quiet", "--no-plots"],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert res.returncode == 1, res.stderr
    line = _one_error_line(res.stderr)
    assert line == f"error: cannot write {out / 'timeseries.npz'}: File too large"
    _assert_refused(out)  # the old marker went first: old and new files never pass as one
    res2 = _run(short, out, "--no-plots")  # space is back: the same command
    assert res2.exit_code == 0, res2.output
    _assert_complete(out, figures=False)


@pytest.mark.parametrize(
    ("fail_at", "plots"),
    [(1, False), (3, False), (3, True)],  # the npz, the marker, the first figure
)
def test_run_with_enospc_on_the_nth_file(short, tmp_path, monkeypatch, fail_at, plots):
    flags = [] if plots else ["--no-plots"]
    out = tmp_path / "out"
    real = tempfile.mkstemp
    calls = []

    def mkstemp_then_full(*a, **k):
        calls.append(k.get("prefix"))
        if len(calls) == fail_at:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(*a, **k)

    monkeypatch.setattr(atomic.tempfile, "mkstemp", mkstemp_then_full)
    res = _run(short, out, *flags)
    assert res.exit_code == 1, res.output
    line = _one_error_line(res.stderr)
    name = calls[-1].strip(".").rstrip(".")
    assert name == {1: "timeseries.npz", 3: FIGURES[0] if plots else MARKER_NAME}[fail_at]
    assert line == f"error: cannot write {out / name}: No space left on device"
    _assert_refused(out)
    monkeypatch.setattr(atomic.tempfile, "mkstemp", real)
    res2 = _run(short, out, *flags)
    assert res2.exit_code == 0, res2.output
    _assert_complete(out, figures=plots)


def test_run_into_a_read_only_directory(short, freezable_dir):
    out = freezable_dir.path / "out"
    assert _run(short, out, "--no-plots").exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    freezable_dir.freeze()
    try:
        res = _run(short, out)
        assert res.exit_code == 1
        line = _one_error_line(res.stderr)
        assert line.startswith(f"error: cannot write {out / MARKER_NAME}: ")
        assert line.endswith(("Read-only file system", "Permission denied"))
        # nothing changed: the old complete result is still complete
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    finally:
        freezable_dir.thaw()
    _assert_complete(out, figures=False)
