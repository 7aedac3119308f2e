"""Issue 18, item 6: each calibration row's time split by what the arm did (cell/skills.py counts the
simulated control ticks; cell/calibration.py carries them into the rows; scripts/calibration_report.py
writes them into docs/calibration.md)."""

import importlib.util
import json
from pathlib import Path

import pytest

from cell.calibration import RunResult, RunTask, summarise
from cell.executor import Execution
from cell.skills import ACTIVITIES
from conftest import ROOT


def _report_module(monkeypatch: pytest.MonkeyPatch) -> object:
    script = ROOT / "scripts" / "calibration_report.py"
    monkeypatch.syspath_prepend(str(script.parent))
    spec = importlib.util.spec_from_file_location("script_calibration_report", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _result(cell: int, duration: float, split: dict[str, float] | None, ok: bool = True) -> RunResult:
    execution = Execution("YuMiR", "Screw_C1", cell, 0.0, duration, ok, None if ok else "timeout", None)
    return RunResult(RunTask("Screw_C1", ("YuMiR",), cell, 0, (), 0.0, 0.0, 0), [execution], duration, 0.0,
                     duration, {} if split is None else {"YuMiR": split})


def test_a_rows_split_is_the_mean_of_its_successful_runs_splits() -> None:
    first = dict.fromkeys(ACTIVITIES, 0.0) | {"moving": 4.0, "waiting": 2.0}
    second = dict.fromkeys(ACTIVITIES, 0.0) | {"moving": 6.0, "regrasp": 2.0}
    # A failed run's ticks are no part of the row's time.
    [row] = summarise([_result(1, 6.0, first), _result(2, 8.0, second), _result(3, 1.0, None, ok=False)])
    split = row.split_means()
    assert split == {"moving": 5.0, "slowed": 0.0, "dwelling": 0.0, "waiting": 1.0, "regrasp": 1.0}
    assert sum(split.values()) == pytest.approx(row.mean)
    # A row none of whose runs recorded a split has none.
    [bare] = summarise([_result(1, 6.0, None)])
    assert bare.split_means() is None


def test_the_report_shows_each_rows_split_from_the_calibrations_json(tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    report = _report_module(monkeypatch)
    split = {"moving": 3.5, "slowed": 1.75, "dwelling": 1.0, "waiting": 2.25, "regrasp": 0.5}
    rows = [{"sub_action": "Screw_C1", "agent": "YuMiR", "runs": 2, "successes": 2, "mean": 9.0, "var": 0.01,
             "failures": [], "by_setup": {"human": {"runs": 2, "successes": 2, "mean": 9.0}}, "split": split},
            {"sub_action": "Place_C1", "agent": "YuMiR", "runs": 1, "successes": 1, "mean": 3.0, "var": 0.0,
             "failures": [], "by_setup": {"human": {"runs": 1, "successes": 1, "mean": 3.0}}, "split": None}]
    path = tmp_path / "cal.json"
    path.write_text(json.dumps({"rows": rows}), encoding="utf-8")
    text = report.report(report.rows_from_json(path), "facts", "command")
    section = text.split("## Where the time goes")[1].split("##")[0]
    assert "| Screw_C1 | YuMiR | 9.00 | 3.50 | 1.75 | 1.00 | 2.25 | 0.50 |" in section
    # A row without a split (an older calibration's file) is left out of the table, not shown as zeros.
    assert "| Place_C1 |" not in section
