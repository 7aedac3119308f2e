"""`yumi-cell play --schedule FILE` against hostile schedule files (scheduler/play_command.py): each
one line naming the file and the step or entry, exit 2, before any physics and without a recording."""

import json
import os
import re
from pathlib import Path

import pytest

from conftest import CALIBRATED, SHAKER
from scheduler.cli import main


def _plan(capsys: pytest.CaptureFixture[str], *options: str) -> dict:
    assert main(["plan", str(SHAKER), "--durations", str(CALIBRATED), "--json", *options]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def event_plan() -> dict:
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["plan", str(SHAKER), "--durations", str(CALIBRATED), "--json", "--dispatch", "event"]) == 0
    return json.loads(out.getvalue())


def _refused(capsys: pytest.CaptureFixture[str], tmp_path: Path, schedule: Path, *options: str) -> str:
    """Play `schedule`: exit 2, one line on stderr, no recording; that line after the command's prefix."""
    recording = tmp_path / "out.rrd"
    code = main(["play", str(SHAKER), "--durations", str(CALIBRATED), "--schedule", str(schedule),
                 "--rrd", str(recording), *options])
    err = capsys.readouterr().err
    assert code == 2 and len(err.splitlines()) == 1, err
    assert not recording.exists()
    prefix = f"yumi-cell play: error: {schedule}: "
    assert err.startswith(prefix), err
    return err[len(prefix):].strip()


def test_a_device_a_fifo_or_a_folder_is_refused_without_reading_it(capsys, tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)  # opening it for reading would wait for a writer
    for schedule in (Path("/dev/zero"), fifo, tmp_path):
        assert _refused(capsys, tmp_path, schedule).startswith("is not a regular file")


def test_a_schedule_file_over_the_size_limit_is_refused(capsys, tmp_path: Path) -> None:
    schedule = tmp_path / "large.json"
    schedule.write_bytes(b" " * 4 * 2**20 + b"[]")  # over the bound by two bytes
    assert _refused(capsys, tmp_path, schedule) == "is larger than 4 MiB, the most a schedule file may be"


@pytest.mark.parametrize(("text", "message"), [
    ("[" * 200_000 + "]" * 200_000, "nested too deeply to be a schedule"),
    ('{"schedule": [{"start": NaN}]}', "not JSON (NaN is not a number JSON has"),
    ("[" + "9" * 5000 + "]", "not JSON (Exceeds the limit (4300 digits)"),
])
def test_json_that_python_would_fail_on_is_one_line(capsys, tmp_path: Path, text: str, message: str) -> None:
    schedule = tmp_path / "bad.json"
    schedule.write_text(text, encoding="utf-8")
    assert _refused(capsys, tmp_path, schedule).startswith(message)


@pytest.mark.parametrize("value", [["Place_C1"], {"name": "Place_C1"}, 3, None])
def test_a_step_whose_sub_action_is_not_a_name_is_refused(capsys, tmp_path: Path, value: object) -> None:
    plan = _plan(capsys)
    plan["schedule"][1]["Human"] = value
    schedule = tmp_path / "steps.json"
    schedule.write_text(json.dumps(plan), encoding="utf-8")
    assert _refused(capsys, tmp_path, schedule).startswith(
        "schedule step 2: a step maps each sub-agent (YuMiR, YuMiL, Human) to the name of a sub-action or Wait")


def _write_entries(tmp_path: Path, entries: list) -> Path:
    """The entries as `plan` writes them; a string "RAW:text" is written as the JSON text `text`."""
    schedule = tmp_path / "event.json"
    text = json.dumps({"dispatch": "event", "schedule": entries})
    schedule.write_text(re.sub(r'"RAW:([^"]*)"', r"\1", text), encoding="utf-8")
    return schedule


@pytest.mark.parametrize(("change", "message"), [
    # The calibrated plan has 11 entries: none may start later than 11 sub-actions of the longest.
    ({"start": -1.0}, "entry 3: 'start' must be from 0 to 1.1e+07 s (the file's entries, each at most 1e+06 s "
                      "long, one after another), got -1.0"),
    ({"start": 10 ** 400}, "entry 3: 'start' must be from 0 to 1.1e+07 s"),
    ({"start": "RAW:1e400"}, "entry 3: 'start' must be from 0 to 1.1e+07 s"),  # json reads 1e400 as inf
    ({"start": 1.2e7}, "entry 3: 'start' must be from 0 to 1.1e+07 s"),
    ({"start": "3.2"}, "entry 3: 'start' must be a number of seconds, got \"3.2\""),
    ({"start": True}, "entry 3: 'start' must be a number of seconds, got True"),
    ({"end": -5}, "entry 3: 'end' must be from 0 to"),
    ({"end": 0.0}, "entry 3: 'end' 0 s is before its start"),
    ({"sub_action": ["Place_C1"]}, "entry 3: 'sub_action' must be a name, got ['Place_C1']"),
    ({"agent": {"name": "Human"}}, "entry 3: 'agent' must be a name, got {'name': 'Human'}"),
    ({"when": 1}, 'entry 3: expected {"agent", "sub_action", "start", "end"} ("end" optional)'),
])
def test_an_entry_with_a_bad_value_is_refused(capsys, tmp_path: Path, event_plan: dict, change: dict,
                                               message: str) -> None:
    entries = [dict(e) for e in event_plan["schedule"]]
    entries[2].update(change)
    assert _refused(capsys, tmp_path, _write_entries(tmp_path, entries), "--dispatch", "event").startswith(message)


def test_a_duplicated_entry_is_refused(capsys, tmp_path: Path, event_plan: dict) -> None:
    entries = event_plan["schedule"]
    # Before, the copy joined its original: one sub-agent listed twice, played as if once.
    entry = entries[4]
    schedule = _write_entries(tmp_path, [*entries, dict(entry)])
    assert _refused(capsys, tmp_path, schedule, "--dispatch", "event") == (
        f"entry {len(entries) + 1}: repeats entry 5 ({entry['agent']} \"{entry['sub_action']}\" "
        f"at {entry['start']:g} s)")


def test_an_entry_that_cannot_start_is_named_by_its_place_in_the_file(capsys, tmp_path: Path,
                                                                      event_plan: dict) -> None:
    entries = [dict(e) for e in event_plan["schedule"]]
    entries[-1]["start"] = 0.0  # the last sub-action at the start: third in order of start, last in the file
    message = _refused(capsys, tmp_path, _write_entries(tmp_path, entries), "--dispatch", "event")
    assert message.startswith(f"entry {len(entries)} ({entries[-1]['agent']} {entries[-1]['sub_action']} at 0 s) "
                              "cannot start then")
