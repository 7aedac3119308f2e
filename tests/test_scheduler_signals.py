"""`yumi-cell train` stops at once on SIGINT (Ctrl-C) and SIGTERM, its worker processes included."""

import os
import re
import signal
import subprocess
import sys
import time

import psutil
import pytest

from conftest import ROOT, SHAKER, THESIS_DURATIONS

pytestmark = pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="train runs one worker per CPU")


@pytest.mark.parametrize(("signum", "exit_code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)],
                         ids=["SIGINT", "SIGTERM"])
def test_train_stops_its_workers_promptly_on_a_signal(signum, exit_code):
    # Long enough (8 seeds of 200000 episodes) that only the signal ends it within the test.
    command = [sys.executable, "-m", "scheduler.cli", "train", str(SHAKER), "--durations",
               str(THESIS_DURATIONS), "--algorithm", "q-learning", "--seeds", "8", "--jobs", "2",
               "--episodes", "200000"]
    process = subprocess.Popen(command, env={**os.environ, "PYTHONPATH": str(ROOT)},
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
