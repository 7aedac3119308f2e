"""Outputs of the commands: never an input, never a device, never half-written, errors naming the file."""

import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import rerun as rr

from conftest import PRODUCTS, ROOT, SHAKER, THESIS_DURATIONS
from scheduler.cli import main



def _fails_with_one_line(capsys: pytest.CaptureFixture[str], argv: list[str], *names: object) -> str:
    """Run the CLI, expect exit 2 and one error line on stderr (beside `train`'s progress) naming
    every one of `names`."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("yumi-cell")]
    assert len(lines) == 1 and "Traceback" not in err, err
    for name in names:
        assert str(name) in lines[0], err
    return lines[0]


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") or p.suffix == ".tmp")


@pytest.mark.parametrize("link", ["same", "hard", "symbolic"])
def test_compile_refuses_to_write_over_its_input(tmp_path: Path, capsys, link: str) -> None:
    workflow = tmp_path / "shaker.drawio"
    shutil.copy(SHAKER, workflow)
    out = {"same": workflow, "hard": tmp_path / "hard.json", "symbolic": tmp_path / "symbolic.json"}[link]
    if link == "hard":
        os.link(workflow, out)
    elif link == "symbolic":
        out.symlink_to(workflow)
    _fails_with_one_line(capsys, ["compile", str(workflow), "--out", str(out)], out, "input")
    assert workflow.read_bytes() == SHAKER.read_bytes()


@pytest.mark.parametrize("command", ["train", "scene-rrd", "scene-mjcf"])
def test_train_and_scene_refuse_to_write_over_their_inputs(tmp_path: Path, capsys, command: str) -> None:
    durations = tmp_path / "thesis.toml"
    # The shaker's files beside it (its press's MJCF); the product file named as the scene's MJCF
    # output, to collide with --mjcf.
    layout = tmp_path / "yumi_cell.xml"
    shutil.copy(THESIS_DURATIONS, durations)
    shutil.copy(PRODUCTS / "shaker" / "product.toml", layout)
    shutil.copy(PRODUCTS / "shaker" / "hand_press.xml", tmp_path)
    argv, victim = {
        "train": (["train", str(SHAKER), "--durations", str(durations), "--algorithm", "q-learning",
                   "--episodes", "2", "--seeds", "1", "--jobs", "1", "--rrd", str(durations)], durations),
        "scene-rrd": (["scene", "--layout", str(layout), "--rrd", str(layout)], layout),
        "scene-mjcf": (["scene", "--layout", str(layout), "--mjcf", str(tmp_path)], layout),
    }[command]
    before = victim.read_bytes()
    _fails_with_one_line(capsys, argv, victim, "input")
    assert victim.read_bytes() == before


@pytest.mark.parametrize("argv", [
    ["compile", str(SHAKER), "--out", ""],
    ["scene", "--rrd", ""],
    ["scene", "--mjcf", ""],
    ["train", str(SHAKER), "--durations", str(THESIS_DURATIONS), "--algorithm", "q-learning",
     "--episodes", "2", "--seeds", "1", "--jobs", "1", "--rrd", ""],
])
def test_an_empty_output_path_is_refused(tmp_path: Path, capsys, monkeypatch, argv: list[str]) -> None:
    monkeypatch.chdir(tmp_path)  # where today's `Path('')` would have written
    _fails_with_one_line(capsys, argv, argv[argv.index("") - 1], "empty")
    assert list(tmp_path.iterdir()) == []


def test_an_output_symlink_is_written_through_to_its_target(tmp_path: Path, capsys) -> None:
    target = tmp_path / "results" / "mdp.json"
    target.parent.mkdir()
    target.write_text("earlier\n", encoding="utf-8")
    link = tmp_path / "mdp.json"
    link.symlink_to(target)
    assert main(["compile", str(SHAKER), "--out", str(link)]) == 0
    assert link.is_symlink() and link.resolve() == target
    assert target.read_text(encoding="utf-8").startswith("{")
    assert _leftovers(target.parent) == [] and _leftovers(tmp_path) == []


@pytest.mark.parametrize("kind", ["fifo", "directory"])
def test_an_output_that_is_not_a_regular_file_is_refused(tmp_path: Path, capsys, kind: str) -> None:
    out = tmp_path / "mdp.json"
    if kind == "fifo":
        os.mkfifo(out)
    else:
        out.mkdir()
    _fails_with_one_line(capsys, ["compile", str(SHAKER), "--out", str(out)], out, "not a regular file")
    assert (out.is_fifo() if kind == "fifo" else out.is_dir())
    assert _leftovers(tmp_path) == []


def test_a_write_error_names_the_output_file(tmp_path: Path, capsys, monkeypatch) -> None:
    out = tmp_path / "mdp.json"
    out.write_text("earlier\n", encoding="utf-8")

    def disk_full(fd: int) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", disk_full)
    err = _fails_with_one_line(capsys, ["compile", str(SHAKER), "--out", str(out)], out,
                               os.strerror(errno.ENOSPC))
    assert ".tmp" not in err
    assert out.read_text(encoding="utf-8") == "earlier\n" and _leftovers(tmp_path) == []


def _scene_under_a_file_size_limit(args: list[str], limit_bytes: int) -> subprocess.CompletedProcess[str]:
    """`yumi-cell scene ARGS` in a process that may write no file beyond `limit_bytes` (EFBIG)."""
    program = (
        "import resource, signal, sys\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        f"resource.setrlimit(resource.RLIMIT_FSIZE, ({limit_bytes}, {limit_bytes}))\n"
        "from scheduler.cli import main\n"
        f"sys.exit(main({args!r}))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, env=env,
                          timeout=120)


def test_a_recording_that_cannot_be_written_whole_keeps_the_earlier_files(tmp_path: Path) -> None:
    """The recording (about 1.3 MB) exceeds the limit, the MJCF (about 50 kB) does not: neither
    earlier file is touched, the error names the recording, and no temporary is left."""
    rrd, mjcf = tmp_path / "cell.rrd", tmp_path / "yumi_cell.xml"
    earlier = rr.RecordingStream("earlier")
    earlier.save(rrd)
    earlier.log("note", rr.TextLog("the earlier, good recording"))
    earlier.disconnect()
    mjcf.write_text("<mujoco/>\n", encoding="utf-8")
    before = {path: path.read_bytes() for path in (rrd, mjcf)}
    run = _scene_under_a_file_size_limit(["scene", "--rrd", str(rrd), "--mjcf", str(tmp_path)], 200_000)
    assert run.returncode == 2, run.stderr
    assert run.stderr.count("\n") == 1 and str(rrd) in run.stderr, run.stderr
    assert os.strerror(errno.EFBIG) in run.stderr and ".tmp" not in run.stderr, run.stderr
    assert {path: path.read_bytes() for path in (rrd, mjcf)} == before
    assert _leftovers(tmp_path) == []


def test_scene_writes_both_outputs_or_neither(tmp_path: Path, capsys, monkeypatch) -> None:
    import cell.rerun_scene

    mjcf = tmp_path / "yumi_cell.xml"
    mjcf.write_text("earlier\n", encoding="utf-8")

    def recording_fails(*args: object) -> int:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(cell.rerun_scene, "log_static_scene", recording_fails)
    rrd = tmp_path / "cell.rrd"
    _fails_with_one_line(capsys, ["scene", "--rrd", str(rrd), "--mjcf", str(tmp_path)], rrd)
    assert mjcf.read_text(encoding="utf-8") == "earlier\n"
    assert not rrd.exists() and _leftovers(tmp_path) == []


def test_a_recording_read_back_incomplete_keeps_the_earlier_file(tmp_path: Path, capsys, monkeypatch) -> None:
    rrd = tmp_path / "curves.rrd"
    rrd.write_bytes(b"earlier")
    read = rr.BinaryStream.read

    def half_of_it(self: rr.BinaryStream, **kwargs: object) -> bytes | None:
        data = read(self, **kwargs)
        return data[:len(data) // 2] if data else data

    monkeypatch.setattr(rr.BinaryStream, "read", half_of_it)
    _fails_with_one_line(capsys, ["train", str(SHAKER), "--durations", str(THESIS_DURATIONS), "--algorithm",
                                  "q-learning", "--episodes", "2", "--seeds", "1", "--jobs", "1",
                                  "--rrd", str(rrd)], rrd, "incomplete")
    assert rrd.read_bytes() == b"earlier" and _leftovers(tmp_path) == []
