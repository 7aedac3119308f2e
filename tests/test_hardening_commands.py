"""The physics commands under a careless or hostile user (issue 21): outputs onto inputs, several
outputs, full disks, tables and options that do not fit the workflow, input files that are not
files. Each case is one line on stderr and exit 2 before anything is simulated, and no file the
user had is changed."""

import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from twin.rrd import recording_parts
from conftest import ROOT
from scheduler.cli import main
from twin.errors import OutputFileError

QUICK = ["--cells", "1", "--sub-actions", "Place_C1", "--setup", "human"]


def _refused(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err.strip()


# Every file each physics command reads, by the product folder's name or the project's.
READS = {
    "calibrate": ["workflow.drawio", "product.toml", "skills.toml", "human.toml", "reference.toml",
                  "hand_press.xml", "CELL", "ROBOT"],
    "play": ["workflow.drawio", "product.toml", "skills.toml", "calibrated.toml", "hand_press.xml", "CELL", "ROBOT"],
    "scene": ["workflow.drawio", "product.toml", "hand_press.xml", "CELL", "ROBOT"],
}
OUTPUTS = {"calibrate": ["--out", "--rrd"], "play": ["--rrd"], "scene": ["--rrd"]}
PROJECT_FILES = {"CELL": ROOT / "assets" / "cell" / "cell.toml", "ROBOT": ROOT / "assets" / "yumi" / "yumi.xml"}


@pytest.mark.parametrize(("command", "option", "name"), [
    (command, option, name) for command, options in OUTPUTS.items() for option in options for name in READS[command]])
def test_no_output_replaces_a_file_the_command_reads(shaker_copy: Path, capsys, no_physics, command: str, option: str,
                                                     name: str) -> None:
    """Given or default: the product's files, the cell's, the robot's model (cause 1)."""
    target = PROJECT_FILES.get(name, shaker_copy / name)
    before = target.read_bytes()
    err = _refused(capsys, [command, "--product", str(shaker_copy), option, str(target)])
    assert "refusing to overwrite it" in err, err
    assert target.read_bytes() == before


def test_an_output_through_a_link_onto_an_input_is_refused(shaker_copy: Path, tmp_path: Path, capsys, no_physics) -> None:
    link = tmp_path / "table.toml"
    link.symlink_to(shaker_copy / "human.toml")
    err = _refused(capsys, ["calibrate", "--product", str(shaker_copy), "--out", str(link)])
    assert f"{link}: is the input" in err


@pytest.mark.parametrize("argv", [
    ["calibrate", "--out", "{x}", "--rrd", "{x}"],
    ["calibrate", "--out", "{x}", "--rrd", "{link}"],
    ["scene", "--rrd", "{folder}/yumi_cell.xml", "--mjcf", "{folder}"],
], ids=["same path", "through a link", "scene's two outputs"])
def test_one_file_given_as_two_outputs_is_refused_before_any_work(tmp_path: Path, capsys, no_physics,
                                                                  argv: list[str]) -> None:
    """Cause 14: before the calibration, not after it; the one kept would lose the other."""
    (tmp_path / "link").symlink_to(tmp_path / "x")
    filled = [a.format(x=tmp_path / "x", link=tmp_path / "link", folder=tmp_path) for a in argv]
    err = _refused(capsys, filled)
    assert "is also the --" in err and "a file of its own" in err, err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(("command", "option"), [("calibrate", "--out"), ("calibrate", "--rrd"), ("play", "--rrd"),
                                                 ("scene", "--rrd")])
def test_an_output_ending_in_a_slash_is_refused(tmp_path: Path, capsys, no_physics, command: str, option: str) -> None:
    """Cause 20: not written as a regular file named like the folder."""
    err = _refused(capsys, [command, option, f"{tmp_path}/results/"])
    assert "ends in / and so names a folder" in err
    assert not (tmp_path / "results").exists()


def test_a_recordings_part_that_cannot_be_written_names_the_output(tmp_path: Path) -> None:
    """Cause 15: the runs' recordings are beside the output and a failed write is the output's."""
    output = tmp_path / "out" / "runs.rrd"
    with recording_parts(str(output)) as parts:
        assert parts.folder.parent == output.parent and parts.folder.name.startswith(".runs.rrd.")
        parts.write(0, b"a run")
        assert [path.read_bytes() for path in parts.paths()] == [b"a run"]
        shutil.rmtree(parts.folder)  # as a full disk, the write fails
        with pytest.raises(OutputFileError, match=rf"^{output}: cannot be written \(the recording of part 2: "):
            parts.write(1, b"another")
    assert list(output.parent.iterdir()) == []


def test_a_full_disk_under_the_recordings_parts_is_one_line(tmp_path: Path, capsys, monkeypatch) -> None:
    """A run's recording that does not fit on the disk is the output's error, exit 2, and nothing
    is left beside the output."""
    write_bytes = Path.write_bytes

    def full_disk(path: Path, data: bytes) -> int:
        if path.name.startswith("run-"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return write_bytes(path, data)

    monkeypatch.setattr(Path, "write_bytes", full_disk)
    assert main(["calibrate", *QUICK, "--rrd", str(tmp_path / "runs.rrd")]) == 2
    progress, err = capsys.readouterr().err.strip().split("\n")  # the progress line, ended, and the error
    assert progress.startswith("calibrate: 0/1 groups of runs")
    assert err == (f"yumi-cell calibrate: error: {tmp_path / 'runs.rrd'}: cannot be written (the recording of "
                   "part 1: No space left on device)")
    assert list(tmp_path.iterdir()) == []


HUMAN_ROW = "[Place_C1]\nHuman = { mean = 3.9392, var = 0.25 }\n"


@pytest.mark.parametrize(("old", "new", "says"), [
    ("[Place_C1]\n", "[Place_C9]\n", "[Place_C9]: sub-action is not in workflow"),
    ("[Place_C1]\nHuman", "[Place_C1]\nWorker", "[Place_C1] Worker: sub-agent Worker is not in workflow"),
    (HUMAN_ROW, "", "[Place_C1]: no duration for sub-agent Human"),
    (HUMAN_ROW, HUMAN_ROW + "YuMiR = { mean = 1.0, var = 0.1 }\n",
     "[Place_C1] YuMiR: YuMiR is not a human sub-agent"),
], ids=["unknown sub-action", "unknown sub-agent", "missing human row", "a robot row"])
def test_calibrates_human_table_is_held_against_the_workflow(shaker_copy: Path, capsys, no_physics, old: str, new: str,
                                                             says: str) -> None:
    """Cause 16: before the calibration, not by `plan` on the table it would write."""
    human = shaker_copy / "human.toml"
    human.write_text(human.read_text().replace(old, new, 1))
    err = _refused(capsys, ["calibrate", "--product", str(shaker_copy), "--out", str(shaker_copy / "table.toml")])
    assert f"{human}: {says}" in err, err
    assert not (shaker_copy / "table.toml").exists()


@pytest.mark.parametrize(("cells", "says"), [
    ("1,3-1", "the range '3-1' runs backwards"), ("2,5-3", "the range '5-3' runs backwards"),
    ("1-", "got '1-'"), ("-2", "got '-2'"), ("0", "got '0'"), ("1,,2", "got ''"), ("1-1000000000", "from 1 to 10000"),
])
def test_a_cell_list_that_means_nothing_is_refused(capsys, cells: str, says: str) -> None:
    """Cause 17: a reversed or open range was dropped or read as its first cell."""
    with pytest.raises(SystemExit) as exit_:
        main(["calibrate", "--cells", cells])
    assert exit_.value.code == 2
    assert says in capsys.readouterr().err


@pytest.mark.parametrize(("option", "value"), [("--runs-per-cell", "1001"), ("--runs-per-cell", "1e9"),
                                               ("--jobs", "1025"), ("--jobs", "0")])
def test_calibrates_counts_are_bounded(capsys, option: str, value: str) -> None:
    """Cause 11: a count that would run until memory runs out, refused with its bound."""
    with pytest.raises(SystemExit) as exit_:
        main(["calibrate", option, value])
    assert exit_.value.code == 2
    assert f"argument {option}: expected a whole number from 1 to" in capsys.readouterr().err


def test_a_cell_list_beyond_the_products_cells_is_refused(capsys, no_physics) -> None:
    err = _refused(capsys, ["calibrate", "--cells", "7"])
    assert "has 6 cells" in err


@pytest.mark.parametrize("option", ["--skills", "--layout", "--human", "--workflow"])
@pytest.mark.parametrize("kind", ["device", "fifo", "folder", "huge"])
def test_an_input_that_is_not_a_file_of_sensible_size_is_refused(tmp_path: Path, capsys, no_physics, option: str,
                                                                 kind: str) -> None:
    """A device or FIFO would be read for ever or block; a huge file would fill the memory."""
    path = {"device": Path("/dev/zero"), "fifo": tmp_path / "fifo", "folder": tmp_path, "huge": tmp_path / "huge"}[kind]
    if kind == "fifo":
        os.mkfifo(path)
    if kind == "huge":
        path.write_bytes(b"#" * (16 * 1024 * 1024 + 1))
    err = _refused(capsys, ["calibrate", option, str(path)])
    assert str(path) in err
    # A durations table (--human) is at most 4 MiB, the others 16 MiB.
    limit = "4 MiB" if option == "--human" else "16 MiB"
    assert (f"is larger than {limit}" if kind == "huge" else "is not a regular file (a folder, a device or a FIFO)") in err


def test_a_recording_that_fails_while_logging_prints_only_the_error() -> None:
    """Cause 6's second line: rerun's ANSI `WARN ... Dropping data` after the command's own error."""
    script = ("import rerun as rr\nfrom twin.rrd import record_in_memory\n"
              "def log(recording):\n    recording.log('x', rr.Points3D([[0, 0, 0]] * 100))\n    raise ValueError\n"
              "try:\n    record_in_memory('t', log)\nexcept ValueError:\n    pass\n")
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
