"""A user error raised in a worker process or a Ray actor reaches the command as its one line."""

import os
import pickle
from pathlib import Path

import pytest

from cell.layout import LayoutError
from cell.subactions import SkillsError
from twin.durations import read_durations
from twin.errors import (DurationsError, InadmissibleActionError, InputFileError, OutputFileError,
                         WorkflowError, YumiCellError)
from twin.parallel import on_ray, parallel_map


@pytest.mark.parametrize("error", [
    YumiCellError("a  message\non two lines"),
    InputFileError("in.toml", "bad value", "[table]"),
    WorkflowError("w.drawio", "no start"),
    DurationsError("d.toml", "not a number", "[Place_C1]"),
    InadmissibleActionError("not admitted"),
    OutputFileError("out.toml", "is a folder"),
    LayoutError("cell.toml", "table.size", "too thin"),
    SkillsError("skills.toml", "unknown primitive 'hop'", "[Place_C1]"),
], ids=lambda error: type(error).__name__)
def test_every_user_error_survives_pickling_whole(error):
    copy = pickle.loads(pickle.dumps(error))
    assert type(copy) is type(error) and str(copy) == str(error)


@pytest.fixture
def bad_durations(write_file) -> Path:
    return write_file("bad.toml", "[Place_C1]\nYuMiR = { mean = \"fast\", var = 0.1 }\n")


def _error_of(call) -> YumiCellError:
    with pytest.raises(YumiCellError) as raised:
        call()
    return raised.value


def test_a_user_error_in_a_worker_process_is_the_one_of_one_process(bad_durations, capsys):
    if (os.cpu_count() or 1) < 2:
        pytest.skip("two worker processes need two CPUs")
    alone = _error_of(lambda: read_durations(bad_durations))
    for initializer, initargs in ((None, ()), (read_durations, (bad_durations,))):  # in an item, in the initializer
        in_worker = _error_of(lambda: parallel_map(read_durations, [bad_durations] * 2, 2, "test", "items",
                                                   initializer, initargs))
        assert type(in_worker) is DurationsError and str(in_worker) == str(alone)
    assert "Traceback" not in capsys.readouterr().err


def test_a_user_error_in_a_ray_actor_is_the_one_of_one_process(bad_durations, capsys):
    """One local Ray instance (a few seconds): an error in an item, then in the actors' initializer."""
    pytest.importorskip("ray")
    alone = _error_of(lambda: read_durations(bad_durations))
    with on_ray(None):
        for initializer, initargs in ((None, ()), (read_durations, (bad_durations,))):
            on_actor = _error_of(lambda: parallel_map(read_durations, [bad_durations] * 2, 2, "test", "items",
                                                      initializer, initargs))
            assert type(on_actor) is DurationsError and str(on_actor) == str(alone)
    err = capsys.readouterr().err
    assert "Traceback" not in err and "Unhandled error" not in err, err
