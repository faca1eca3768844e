"""Fault-injection soak of campaign resume: N campaigns, each hit by one fault, each resumed.

Every campaign (``--runs`` short real runs of the fast engine, two local workers, through the
``zonoftc campaign`` command in a forked process) is hit by one fault drawn at random:

``sigkill``   the command's process group is killed (SIGKILL) at a random moment (after a
              random number of committed rows, plus up to 20 ms);
``enospc``    the directory is on a small tmpfs filled up to a random few kB (a real ENOSPC;
              as root with mount permission, else it falls back to ``efbig``);
``efbig``     the command runs under a random ``RLIMIT_FSIZE`` (the write fails with EFBIG);
``wal``       SIGKILL at a random moment, then the write-ahead log is damaged: truncated at a
              random byte or overwritten with 64 random bytes at a random offset.

After the fault the script checks what the fault left (exit code 1 and one line without a
traceback for a failed write; no completion marker unless every planned row is stored), then
runs the same command again and checks: exit 0, exactly the planned rows, no duplicated run_id,
every row equal (all columns but the wall times) to those of an undisturbed reference campaign.
Rows that a damaged WAL destroyed are counted apart: they were committed, then lost with the
log, and the resume computed them again.

    python benchmarks/soak_faults.py [--campaigns 50] [--runs 20] [--seed 0] [--keep DIR]
    python benchmarks/soak_faults.py --smoke   # one campaign of 4 runs: does the script run

Exits 1 if any campaign lost, duplicated or changed a row, or a command misbehaved.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import multiprocessing
import os
import resource
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from zonoftc.atomic import MARKER_NAME
from zonoftc.experiments.campaign import load_campaign, plan_runs, simulate_scenario
from zonoftc.experiments.store import DB_NAME, read_runs

VOLATILE = ("wall_time", "sim_wall_time")
FAULTS = ("sigkill", "enospc", "efbig", "wal")


def campaign_toml(path: Path, runs: int) -> Path:
    path.write_text(tomli_w.dumps({
        "name": "soak",
        "runs": runs,
        "seed": 14,
        "duration": 0.4,
        "sample": {
            "amplitude": [[0.2, 1.2], [0.2, 1.2]],
            "angular_frequency": [[0.3, 2.0], [0.3, 2.0]],
            "phase": [[0.0, 6.2832], [0.0, 6.2832]],
        },
        "fault": {"sensors": ["S1E", "S2E", "none"], "kind": "outage", "time": [0.1, 0.3]},
        "estimators": {"pairs": ["S1H-S2E", "S1E-S2E"]},
    }))  # fmt: skip
    return path


def _child(args: list[str], log: str, fsize: int | None) -> None:
    """Run ``zonoftc ARGS`` in this forked process (own process group); exit with its code."""
    os.setsid()
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 2)
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    if fsize is not None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))
    from zonoftc.cli import app

    code = 0
    try:
        app(args, prog_name="zonoftc")
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:  # a traceback: written to the log, counted as a misbehaviour
        import traceback

        traceback.print_exc()
        code = 99
    sys.stderr.flush()
    os._exit(code)


def start(args: list[str], log: Path, fsize: int | None = None) -> multiprocessing.Process:
    p = multiprocessing.get_context("fork").Process(target=_child, args=(args, str(log), fsize))
    p.start()
    return p


def kill_group(p: multiprocessing.Process) -> None:
    if p.pid is None:
        return
    with contextlib.suppress(ProcessLookupError):
        os.killpg(p.pid, signal.SIGKILL)
    p.join()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:  # the pool workers too
        try:
            os.killpg(p.pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.01)


def count_rows(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        try:
            return int(conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
        finally:
            conn.close()
    except sqlite3.Error:
        return 0


def stable(out: Path) -> list[tuple[Any, ...]]:
    runs = read_runs(out)
    keep = [i for i, c in enumerate(runs.columns) if c not in VOLATILE]
    return [tuple(r[i] for i in keep) for r in runs.rows]


def one_line(log: Path) -> bool:
    text = log.read_text(errors="replace") if log.exists() else ""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    return len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in text


def _mount(*args: str) -> bool:
    res = subprocess.run(["mount", *args], capture_output=True, check=False)
    return res.returncode == 0


def damage_wal(wal: Path, rng: np.random.Generator) -> str:
    size = wal.stat().st_size if wal.exists() else 0
    if size == 0:
        return "no WAL left (clean close)"
    if rng.random() < 0.5:
        at = int(rng.integers(0, size))
        os.truncate(wal, at)
        return f"truncated at {at} of {size} bytes"
    at = int(rng.integers(0, max(size - 64, 1)))
    with wal.open("r+b") as fh:
        fh.seek(at)
        fh.write(rng.bytes(64))
    return f"64 bytes overwritten at {at} of {size}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaigns", type=int, default=50)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", type=Path, default=None, help="Keep the directories here.")
    ap.add_argument("--smoke", action="store_true", help="1 campaign of 4 runs: does it run")
    args = ap.parse_args()
    if args.smoke:
        args.campaigns, args.runs = 1, 4
    root = Path(tempfile.mkdtemp(prefix="zonoftc-soak-")) if args.keep is None else args.keep
    root.mkdir(parents=True, exist_ok=True)
    toml = campaign_toml(root / "soak.toml", args.runs)
    config = load_campaign(toml)
    # warm the design cache and numba in this process: the forked commands inherit both
    simulate_scenario(plan_runs(config, only=[0])[0].scenario, engine=config.engine)
    can_mount = os.geteuid() == 0 and _mount("-t", "tmpfs", "-o", "size=1m", "tmpfs",
                                               str(_mkdir(root / "probe")))  # fmt: skip
    if can_mount:
        subprocess.run(["umount", str(root / "probe")], check=False)

    def cmd(out: Path) -> list[str]:
        return ["campaign", str(toml), "--out", str(out), "--workers", str(args.workers),
                "--quiet"]  # fmt: skip

    t0 = time.perf_counter()
    ref = root / "reference"
    p = start(cmd(ref), root / "reference.log")
    p.join()
    t_clean = time.perf_counter() - t0
    if p.exitcode != 0:
        raise SystemExit(f"reference campaign failed: {(root / 'reference.log').read_text()}")
    reference = stable(ref)
    assert len(reference) == config.planned_runs

    stats: dict[str, collections.Counter[str]] = {f: collections.Counter() for f in FAULTS}
    problems: list[str] = []
    t_soak = time.perf_counter()
    for i in range(args.campaigns):
        rng = np.random.default_rng([args.seed, i])  # campaign i draws the same faults always
        fault = FAULTS[int(rng.integers(len(FAULTS)))]
        if fault == "enospc" and not can_mount:
            fault = "efbig"
        st = stats[fault]
        st["campaigns"] += 1
        base = _mkdir(root / f"c{i:03d}")
        mounted = False
        if fault == "enospc":
            mounted = _mount("-t", "tmpfs", "-o", "size=2m", "tmpfs", str(base))
            free = os.statvfs(base).f_bavail * os.statvfs(base).f_frsize
            leave = int(rng.integers(8, 160)) * 1024
            with (base / "filler.bin").open("wb") as fh:
                fh.write(b"\0" * max(free - leave, 0))
        out = base / "c"
        logs = _mkdir(root / "logs")  # not on the small tmpfs: the error line must fit
        log = logs / f"c{i:03d}.fault.log"
        try:
            note = ""
            if fault in ("sigkill", "wal"):
                # a random moment: after a random number of committed rows (0 = during the
                # start-up), plus up to 20 ms (inside a run, a commit or the next submission)
                k = int(rng.integers(0, config.planned_runs))
                proc = start(cmd(out), log)
                deadline = time.monotonic() + 60
                while (count_rows(out / DB_NAME) < k and proc.exitcode is None
                       and time.monotonic() < deadline):  # fmt: skip
                    time.sleep(0.002)
                time.sleep(float(rng.uniform(0.0, 0.02)))
                finished = proc.exitcode is not None
                kill_group(proc)
                if finished:
                    st["finished before the kill"] += 1
                if fault == "wal":
                    before = count_rows(out / DB_NAME)
                    note = damage_wal(out / f"{DB_NAME}-wal", rng)
                    st["rows destroyed by the damage"] += before - count_rows(out / DB_NAME)
            else:
                fsize = int(rng.integers(16, 160)) * 1024 if fault == "efbig" else None
                proc = start(cmd(out), log, fsize)
                proc.join()
                if proc.exitcode == 1 and one_line(log):
                    st["failed with exit 1 and one line"] += 1
                elif proc.exitcode == 0:
                    st["finished before the disk was full"] += 1
                else:
                    problems.append(f"c{i:03d} {fault}: exit {proc.exitcode}: {log.read_text()}")
            rows = count_rows(out / DB_NAME)
            st["rows committed before the resume"] += rows
            if rows < config.planned_runs:
                st["interrupted"] += 1
                if (out / MARKER_NAME).exists():
                    problems.append(f"c{i:03d} {fault}: marker on an incomplete campaign")
            if fault == "enospc":
                (base / "filler.bin").unlink()  # space is back
            res_log = logs / f"c{i:03d}.resume.log"
            proc = start(cmd(out), res_log)
            proc.join()
            if proc.exitcode != 0:
                problems.append(f"c{i:03d} {fault} ({note}): resume exit {proc.exitcode}: "
                                f"{res_log.read_text().strip()}")  # fmt: skip
                st["resume failed"] += 1
                continue
            got = stable(out)
            ids = [r[0] for r in got]
            st["duplicated"] += len(ids) - len(set(ids))
            st["lost"] += len(set(range(config.planned_runs)) - set(ids))
            st["differing"] += sum(1 for a, b in zip(got, reference, strict=False) if a != b)
            st["rows after the resume"] += len(got)
            if got != reference or not (out / MARKER_NAME).exists():
                problems.append(f"c{i:03d} {fault} ({note}): rows differ from the reference "
                                "or no marker after the resume")  # fmt: skip
        finally:
            if mounted:
                subprocess.run(["umount", "-l", str(base)], check=False)
    wall = time.perf_counter() - t_soak

    n = args.campaigns
    print(f"soak: {n} campaigns of {args.runs} runs ({config.duration} s, fast engine, "
          f"{args.workers} workers), seed {args.seed}, {wall:.0f} s; a clean campaign takes "
          f"{t_clean:.1f} s")  # fmt: skip
    total: collections.Counter[str] = collections.Counter()
    for fault, st in stats.items():
        if st["campaigns"]:
            total.update(st)
            print(f"  {fault:7s} " + ", ".join(f"{k} {v}" for k, v in st.items()))
    print(f"  total: {total['campaigns']} campaigns, {total['interrupted']} interrupted, "
          f"{total['rows after the resume']} rows after the resume "
          f"(planned {n * config.planned_runs}); lost {total['lost']}, duplicated "
          f"{total['duplicated']}, differing {total['differing']}, resume failures "
          f"{total['resume failed']}; rows destroyed by WAL damage and recomputed "
          f"{total['rows destroyed by the damage']}")  # fmt: skip
    for msg in problems:
        print("  PROBLEM", msg)
    if args.keep is None:
        shutil.rmtree(root, ignore_errors=True)
    if problems:
        raise SystemExit(1)


def _mkdir(p: Path) -> Path:
    p.mkdir(parents=True, exist_ok=True)
    return p


if __name__ == "__main__":
    main()
