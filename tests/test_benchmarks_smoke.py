"""Every script in benchmarks/ runs to its end on a tiny case, so that none breaks unnoticed.

Each script is run as a user runs it (``python benchmarks/NAME.py --smoke`` in a new process,
from the repository root, this checkout's ``src`` first on the path); ``--smoke`` is the
script's own tiny case (few repetitions, short runs, a handful of campaign runs). A script
that raises, prints a traceback, exits non-zero or prints nothing fails its test; a new script
is collected by the glob and must take ``--smoke`` too (argparse's exit 2 otherwise). Nothing
is timed here: the numbers of a smoke run mean nothing (docs/performance.md has the real ones).

A script that needs tools outside Python (``profile_loop.py``: Linux ``perf`` and binutils)
may stop with its one-line message naming the missing tool; that message is asserted, so a
broken script cannot hide behind a missing tool.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "benchmarks").glob("*.py"))
#: script -> the prefixes of the one-line messages it may stop with when a tool is missing
TOOL_MESSAGES = {"profile_loop.py": ("profile_loop: needs ", "profile_loop: perf cannot record")}
#: a smoke run's limit [s] (a cold numba cache compiles the loop first: minutes)
TIMEOUT_S = 900


def test_benchmarks_are_found():
    names = {p.name for p in SCRIPTS}
    assert {"bench_engines.py", "bench_startup.py", "profile_loop.py"} <= names, names


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_benchmark_runs_on_a_tiny_case(script: Path, tmp_path: Path):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    env["MPLBACKEND"] = "Agg"
    res = subprocess.run([sys.executable, str(script), "--smoke"], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    err = res.stderr.strip()
    lines = err.splitlines()
    allowed = TOOL_MESSAGES.get(script.name, ())
    if res.returncode != 0 and allowed and lines and lines[-1].startswith(allowed):
        # the tool is missing here: the script said so in one line, without a traceback
        assert "Traceback" not in err, err[-3000:]
        return
    assert res.returncode == 0, f"exit {res.returncode}\n{err[-3000:]}"
    assert "Traceback" not in err, err[-3000:]
    assert res.stdout.strip(), f"{script.name} printed nothing\n{err[-3000:]}"
