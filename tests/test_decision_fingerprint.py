"""tools/decision_fingerprint.py --diff: the runs whose decisions differ, apart from rounding."""

import importlib.util
import json
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[1] / "tools" / "decision_fingerprint.py"


@pytest.fixture(scope="module")
def fp():
    spec = importlib.util.spec_from_file_location("decision_fingerprint", _PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(events, alarm="a1", x="f1", false_alarms=0):
    return {"events": events, "stop_time": None, "stop_reason": None,
            "counts": {"false_alarms": false_alarms, "detections": {"S1H": "1.0"}},
            "decision_arrays": {"alarm": alarm, "selected": "s1"},
            "float_arrays": {"x": x, "u": "u1"}}


def _write(d: Path, runs: dict) -> Path:
    d.mkdir()
    (d / "case.json").write_text(json.dumps({"case": "case", "runs": runs}))
    return d


def test_identical_fingerprints_have_no_difference(fp, tmp_path):
    runs = {"0": _run([["1.0", "alarm", "S1"]]), "1": _run([])}
    a, b = _write(tmp_path / "a", runs), _write(tmp_path / "b", runs)
    assert fp.diff(a, b) == ([], [])
    assert fp.main(["--diff", str(a), str(b)]) == 0


def test_diff_names_the_run_and_the_item(fp, tmp_path, capsys):
    a = _write(tmp_path / "a", {"0": _run([["1.0", "alarm", "S1"]]), "1": _run([]),
                                "2": _run([], x="f1")})
    b = _write(tmp_path / "b", {"0": _run([["1.001", "alarm", "S1"]]),
                                "1": _run([], alarm="a2", false_alarms=3),
                                "2": _run([], x="f2")})
    dec, flo = fp.diff(a, b)
    assert dec[0].startswith("case run 0: events:")
    assert dec[1:] == ["case run 1: counts: false_alarms", "case run 1: decision_arrays: alarm"]
    assert flo == ["case run 2: float arrays x"]  # rounding only: not a decision
    assert fp.main(["--diff", str(a), str(b)]) == 1
    assert "3 decision differences, 1 runs with float differences" in capsys.readouterr().out


def test_a_case_or_run_missing_on_one_side_is_a_difference(fp, tmp_path):
    a = _write(tmp_path / "a", {"0": _run([]), "1": _run([])})
    b = _write(tmp_path / "b", {"0": _run([])})
    (b / "other.json").write_text(json.dumps({"case": "other", "runs": {}}))
    dec, _ = fp.diff(a, b)
    assert dec == ["case run 1: only in one", f"other: only in {b}"]
