"""Atomic outputs and completion markers (zonoftc/atomic.py), with injected write faults."""

from __future__ import annotations

import errno
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from zonoftc.atomic import (
    MARKER_NAME,
    atomic_write,
    check_complete,
    clear_marker,
    write_bytes,
    write_marker,
    write_text,
)
from zonoftc.errors import IncompleteResultError, OutputError

SRC = Path(__file__).resolve().parents[1] / "src"


def _leftovers(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if p.name.endswith(".tmp"))


def test_a_write_that_fails_midway_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "summary.json"
    write_text(target, "old\n")

    def half_then_full(fh):
        fh.write(b"new, half of it")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OutputError) as info:
        atomic_write(target, half_then_full)
    msg = str(info.value)
    assert msg == f"cannot write {target}: No space left on device"
    assert "\n" not in msg and info.value.errno == errno.ENOSPC and info.value.path == str(target)
    assert info.value.exit_code == 1
    assert target.read_text() == "old\n"
    assert _leftovers(tmp_path) == []


def test_a_bug_in_the_writer_propagates_with_the_same_guarantees(tmp_path):
    target = tmp_path / "fig.png"
    write_bytes(target, b"old")

    def broken(fh):
        fh.write(b"partial")
        raise ZeroDivisionError("bug")

    with pytest.raises(ZeroDivisionError):
        atomic_write(target, broken)
    assert target.read_bytes() == b"old" and _leftovers(tmp_path) == []


def test_a_write_into_a_missing_directory_names_the_path(tmp_path):
    with pytest.raises(OutputError, match=r"cannot write .*nope.*No such file or directory"):
        write_text(tmp_path / "nope" / "x.json", "{}")


def test_marker_lists_files_and_a_changed_missing_or_unmarked_result_is_refused(tmp_path):
    write_bytes(tmp_path / "a.npz", b"\x00" * 100)
    write_text(tmp_path / "b.json", "{}\n")
    with pytest.raises(IncompleteResultError, match="no completion marker") as info:
        check_complete(tmp_path)
    assert "\n" not in str(info.value) and info.value.exit_code == 2
    write_marker(tmp_path, ["a.npz", "b.json"], kind="run")
    marker = check_complete(tmp_path)
    assert marker["kind"] == "run" and marker["files"]["a.npz"]["bytes"] == 100
    (tmp_path / "b.json").write_text('{"x": 1}\n')  # changed behind the marker's back
    with pytest.raises(IncompleteResultError, match=r"b\.json differs"):
        check_complete(tmp_path)
    (tmp_path / "b.json").unlink()
    with pytest.raises(IncompleteResultError, match=r"b\.json is listed .* but missing"):
        check_complete(tmp_path)
    (tmp_path / MARKER_NAME).write_text("{trunc")
    with pytest.raises(IncompleteResultError, match="not a valid completion marker"):
        check_complete(tmp_path)
    (tmp_path / MARKER_NAME).write_text(json.dumps({"marker_version": 99, "files": {}}))
    with pytest.raises(IncompleteResultError, match="not a valid completion marker"):
        check_complete(tmp_path)
    clear_marker(tmp_path)
    assert not (tmp_path / MARKER_NAME).exists()
    clear_marker(tmp_path)  # no marker: nothing to do


_FSIZE_CHILD = """
import resource, signal, sys
sys.path.insert(0, {src!r})
from zonoftc.atomic import write_bytes
from zonoftc.errors import OutputError
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # as the zonoftc command does
resource.setrlimit(resource.RLIMIT_FSIZE, (65536, 65536))
try:
    write_bytes({target!r}, b"x" * 1_000_000)
except OutputError as exc:
    print(exc)
    sys.exit(exc.exit_code)
"""


def test_a_file_size_limit_is_an_output_error_in_a_child_process(tmp_path):
    target = tmp_path / "timeseries.npz"
    write_bytes(target, b"complete old result")
    script = textwrap.dedent(_FSIZE_CHILD.format(src=str(SRC), target=str(target)))
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120, check=False)  # fmt: skip
    assert res.returncode == 1, res.stderr
    assert res.stdout.strip() == f"cannot write {target}: File too large"
    assert target.read_bytes() == b"complete old result"
    assert _leftovers(tmp_path) == []


def test_a_read_only_directory_is_an_output_error(freezable_dir):
    d = freezable_dir.path
    write_text(d / "report.md", "old\n")
    freezable_dir.freeze()
    try:
        with pytest.raises(OutputError) as info:
            write_text(d / "report.md", "new\n")
        assert str(info.value).startswith(f"cannot write {d / 'report.md'}: ")
        assert info.value.errno in (errno.EROFS, errno.EACCES)
    finally:
        freezable_dir.thaw()
    assert (d / "report.md").read_text() == "old\n" and _leftovers(d) == []
