"""SIGINT (Ctrl-C) and SIGTERM stop a command at once whenever they come, its worker processes and
Ray included: one line on stderr, exit status 130 or 143, nothing written after them."""

import os
import re
import signal
import subprocess
import sys
import time
import tomllib
import weakref

import psutil
import pytest

from conftest import ROOT, SHAKER, THESIS_DURATIONS
from scheduler.cli import main
from twin import atomic, commands

two_cpus = pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="train runs one worker per CPU")
SIGNALS = pytest.mark.parametrize(("signum", "exit_code", "line"), [
    (signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "interrupted (SIGTERM)")], ids=["SIGINT", "SIGTERM"])
TRAIN = ["train", str(SHAKER), "--durations", str(THESIS_DURATIONS), "--algorithm", "q-learning", "--seeds", "8",
         "--jobs", "2", "--episodes", "200000"]


@two_cpus
@pytest.mark.parametrize(("signum", "exit_code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)],
                         ids=["SIGINT", "SIGTERM"])
def test_train_stops_its_workers_promptly_on_a_signal(signum, exit_code):
    # Long enough (8 seeds of 200000 episodes) that only the signal ends it within the test.
    process = subprocess.Popen([sys.executable, "-m", "scheduler.cli", *TRAIN], env={**os.environ, "PYTHONPATH": str(ROOT)},
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    workers: list[psutil.Process] = []
    try:
        deadline = time.monotonic() + 20
        while len(workers) < 2:
            assert process.poll() is None and time.monotonic() < deadline, "no workers started"
            time.sleep(0.05)
            workers = psutil.Process(process.pid).children()
        time.sleep(0.5)  # the workers are training
        process.send_signal(signum)
        _, err = process.communicate(timeout=5)
        assert process.returncode == exit_code
        assert re.search(r"^yumi-cell train: interrupted", err, re.MULTILINE), err
        _, alive = psutil.wait_procs(workers, timeout=5)
        assert not alive
    finally:
        for leftover in [process, *workers]:
            try:
                leftover.kill()
            except (psutil.NoSuchProcess, ProcessLookupError):
                pass
        process.wait()


@two_cpus
def test_sigterm_under_ray_is_the_one_line_and_143_with_the_ray_processes_gone():
    """Ray's init puts in its own SIGTERM handling (exit 1 or 15, a C++ stack dump): the command's
    is kept."""
    pytest.importorskip("ray")
    process = subprocess.Popen([sys.executable, "-m", "scheduler.cli", *TRAIN, "--ray"],
                               env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
    descendants: list[psutil.Process] = []
    try:
        deadline = time.monotonic() + 60
        while not any("_RayWorker.run" in _name(child) for child in descendants):  # the actors are training
            assert process.poll() is None and time.monotonic() < deadline, "no Ray actor started"
            time.sleep(0.1)
            descendants = psutil.Process(process.pid).children(recursive=True)
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=30)
        assert process.returncode == 143
        assert err.splitlines()[-1] == "yumi-cell train: interrupted (SIGTERM)" and "SIGTERM received" not in err, err
        _, alive = psutil.wait_procs(descendants, timeout=10)
        assert not alive
    finally:
        for leftover in [process, *descendants]:
            try:
                leftover.kill()
            except (psutil.NoSuchProcess, ProcessLookupError):
                pass
        process.wait()


def _name(process: psutil.Process) -> str:
    try:
        return " ".join(process.cmdline())
    except psutil.Error:  # gone meanwhile
        return ""


def _console_script() -> str:
    """What the console script installed from pyproject.toml runs."""
    with open(ROOT / "pyproject.toml", "rb") as handle:
        module, function = tomllib.load(handle)["project"]["scripts"]["yumi-cell"].split(":")
    return f"from {module} import {function}\nsys.exit({function}())"


# A signal to the process itself as numpy starts to be imported: during the command's imports.
SIGNAL_DURING_IMPORTS = """
import os, sys

class SignalOnImport:
    def find_spec(self, name, path=None, target=None):
        if name == "numpy":
            sys.meta_path.remove(self)
            os.kill(os.getpid(), {signum})

sys.meta_path.insert(0, SignalOnImport())
sys.argv = ["yumi-cell", "compile", {workflow!r}]
{launch}
"""


@SIGNALS
@pytest.mark.parametrize("launch", ["console script", "python3 -m scheduler.cli"])
def test_a_signal_while_the_modules_import_is_the_one_line(signum, exit_code, line, launch):
    code = _console_script() if launch == "console script" else \
        "import runpy\nrunpy.run_module('scheduler.cli', run_name='__main__', alter_sys=True)"
    result = subprocess.run([sys.executable, "-c", SIGNAL_DURING_IMPORTS.format(
        signum=int(signum), workflow=str(SHAKER), launch=code)], env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True, text=True, timeout=60)
    assert (result.returncode, result.stderr, result.stdout) == (exit_code, f"yumi-cell compile: {line}\n", "")


def _swallowed_sigterm() -> None:
    """SIGTERM's handler run inside a weakref callback, whose exception Python prints and drops (as in
    importlib's module locks): the raise is swallowed."""

    class Referent:
        pass

    referent = Referent()
    reference = weakref.ref(referent, lambda _: signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None))
    del referent
    assert reference() is None


def test_a_swallowed_sigterm_while_an_output_is_written_commits_nothing(tmp_path, monkeypatch, capsys):
    out = tmp_path / "mdp.json"
    out.write_text("the user's\n")
    write_bytes = atomic.PendingOutput.write_bytes

    def write_then_sigterm(self, data: bytes) -> None:
        write_bytes(self, data)
        _swallowed_sigterm()

    monkeypatch.setattr(atomic.PendingOutput, "write_bytes", write_then_sigterm)
    assert main(["compile", str(SHAKER), "--out", str(out)]) == 143
    assert out.read_text() == "the user's\n" and os.listdir(tmp_path) == ["mdp.json"]
    assert capsys.readouterr().err == "yumi-cell compile: interrupted (SIGTERM)\n"


def test_a_swallowed_sigterm_ends_the_command_with_143(monkeypatch, capsys):
    compile_from_args = commands.compile_from_args

    def compile_then_sigterm(args):
        _swallowed_sigterm()
        return compile_from_args(args)

    monkeypatch.setattr(commands, "compile_from_args", compile_then_sigterm)
    assert main(["compile", str(SHAKER)]) == 143
    assert capsys.readouterr().err == "yumi-cell compile: interrupted (SIGTERM)\n"


def test_a_sigterm_that_breaks_a_modules_initialisation_ends_the_command_with_143(monkeypatch, capsys):
    """A signal raised inside a C extension's import comes out as its ImportError (mujoco's
    "initialization failed", seen by the sweep): still the one line and 143, not a traceback."""
    compile_from_args = commands.compile_from_args

    def import_broken_by_sigterm(args):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)  # the handler raises here
        except KeyboardInterrupt as interrupt:
            raise ImportError("initialization failed") from interrupt
        return compile_from_args(args)

    monkeypatch.setattr(commands, "compile_from_args", import_broken_by_sigterm)
    assert main(["compile", str(SHAKER)]) == 143
    assert capsys.readouterr().err == "yumi-cell compile: interrupted (SIGTERM)\n"
