"""What a person sees (issue 22): the layout each recording opens on (its blueprint, read back from
the file), the Gantt chart of a playback against the played entries, and the playback's video."""

import contextlib
import io
import json
from pathlib import Path

import av
import pytest
import rerun.chunk as chunk

from cell.video import DEFAULT_SIZE, frame_count
from scheduler.cli import main

FPS, SPEED = 2.0, 10.0  # a short video: a frame every 5 simulated s


def _quietly(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().out


def views(path: Path) -> list[dict]:
    """The views of the blueprint a recording holds: kind ('3D', '2D', 'TimeSeries', ...), name,
    origin and contents."""
    reader = chunk.RrdReader(str(path))
    [blueprint] = reader.blueprints()
    found: dict[str, dict] = {}
    for piece in reader.stream(store=blueprint).to_chunks():
        row = piece.to_record_batch().to_pylist()[-1]
        path_ = str(piece.entity_path)
        if path_.startswith("/view/"):
            view = found.setdefault("/".join(path_.split("/")[:3]), {})  # /view/<id>, and its parts below
            if "ViewBlueprint:class_identifier" in row:
                view.update(kind=row["ViewBlueprint:class_identifier"][0], name=row["ViewBlueprint:display_name"][0],
                            origin=row["ViewBlueprint:space_origin"][0])
            if "ViewContents:query" in row:
                view["contents"] = row["ViewContents:query"]
    return list(found.values())


def gantt_bars(path: Path, agents: list[str]) -> set[tuple]:
    """(agent, label, start, end) of each executed bar the chart holds at its end."""
    bars = set()
    for piece in chunk.RrdReader(str(path)).stream().to_chunks():
        agent = str(piece.entity_path).removeprefix("/gantt/executed/")
        if agent in agents:
            last = piece.to_record_batch().to_pylist()[-1]
            for (cx, _), (hx, _), label in zip(last["Boxes2D:centers"], last["Boxes2D:half_sizes"],
                                                last["Boxes2D:labels"]):
                bars.add((agent, label, round(cx - hx, 3), round(cx + hx, 3)))
    return bars


@pytest.fixture(scope="module")
def played(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path, Path]:
    """The main job (one shaker, its optimal schedule) with a short video and its pictures."""
    folder = tmp_path_factory.mktemp("play")
    rrd, mp4 = folder / "assembly.rrd", folder / "assembly.mp4"
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = main(["play", "--rrd", str(rrd), "--video", str(mp4), "--video-fps", str(FPS),
                     "--video-speed", str(SPEED), "--pictures", str(folder / "pictures"), "--json"])
    assert code == 0
    return json.loads(out.getvalue()), rrd, mp4


def test_a_playback_opens_on_the_cell_beside_the_gantt_chart_with_the_plots_below(played) -> None:
    _, rrd, _ = played
    shown = {(v["kind"], v["origin"]) for v in views(rrd)}
    assert shown == {("3D", "/"), ("2D", "gantt"), ("TimeSeries", "products"), ("TimeSeries", "products/wait"),
                     ("TextLog", "agents")}
    [cell] = [v for v in views(rrd) if v["kind"] == "3D"]
    assert cell["contents"] == ["cell/**"]  # the robot's collision shapes left out


def test_the_gantt_bars_are_the_played_entries(played) -> None:
    result, rrd, _ = played
    agents = ["YuMiR", "YuMiL", "Human"]
    expected = {(s["agent"], f"P{s['product']} {s['sub_action']}", round(s["start"], 3), round(s["end"], 3))
                for s in result["steps"]}
    assert len(expected) == len(result["steps"]) == 11
    assert gantt_bars(rrd, agents) == expected


def test_the_video_has_a_frame_per_period_of_the_run_at_its_size(played) -> None:
    result, _, mp4 = played
    with av.open(str(mp4)) as container:
        stream = container.streams.video[0]
        frames = [frame for frame in container.decode(stream)]
    assert len(frames) == frame_count(result["sim_time"], FPS, SPEED) == result["video"]["frames"]
    assert (frames[0].width, frames[0].height) == DEFAULT_SIZE
    # Its length is the simulated time at the speed-up (to a frame).
    assert result["video"]["length"] == pytest.approx(result["sim_time"] / SPEED, abs=1 / FPS)


def test_a_picture_shows_each_sub_action_as_it_ends(played) -> None:
    result, rrd, _ = played
    names = sorted(p.name for p in (rrd.parent / "pictures").iterdir())
    assert result["pictures"]["count"] == len(names) == len(result["steps"])
    by_end = sorted(result["steps"], key=lambda s: s["end"])
    assert [n.split("_", 1)[1] for n in names] == [f"P{s['product']}_{s['agent']}_{s['sub_action']}.png" for s in by_end]
    with av.open(str(rrd.parent / "pictures" / names[0])) as picture:
        assert (picture.streams.video[0].width, picture.streams.video[0].height) == DEFAULT_SIZE


def test_a_video_option_out_of_range_is_refused_in_one_line(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exited:
        main(["play", "--rrd", str(tmp_path / "a.rrd"), "--video", str(tmp_path / "a.mp4"), "--video-fps", "0"])
    assert exited.value.code == 2
    assert "--video-fps must be above 0 and at most 60, got 0" in capsys.readouterr().err
    assert not (tmp_path / "a.mp4").exists() and not (tmp_path / "a.rrd").exists()


def test_a_video_that_is_not_mp4_is_refused_before_the_run(tmp_path: Path, capsys) -> None:
    code = main(["play", "--rrd", str(tmp_path / "a.rrd"), "--video", str(tmp_path / "a.avi")])
    assert code == 2
    assert "--video " + str(tmp_path / "a.avi") + ": the video is MP4" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_calibration_opens_on_the_cell_beside_every_runs_result(tmp_path: Path, capsys) -> None:
    rrd = tmp_path / "calibration.rrd"
    code, _ = _quietly(capsys, "calibrate", "--cells", "1", "--sub-actions", "Place_C1", "--setup", "human",
                       "--rrd", str(rrd))
    assert code == 0
    assert {v["kind"] for v in views(rrd)} == {"3D", "TextDocument", "TextLog"}
    [summary] = [piece for piece in chunk.RrdReader(str(rrd)).stream().to_chunks()
                 if str(piece.entity_path) == "/summary"]
    table = summary.to_record_batch().to_pylist()[0]["TextDocument:text"][0]
    assert "| 0 | Place_C1 | YuMiR | 1 | 1 | human | ok |" in table


def test_training_curves_open_on_one_plot_per_curve_of_every_seed(tmp_path: Path, capsys) -> None:
    rrd = tmp_path / "train.rrd"
    code, _ = _quietly(capsys, "train", "--algorithm", "q-learning", "--episodes", "10", "--seeds", "2",
                       "--rrd", str(rrd))
    assert code == 0
    regret = [v for v in views(rrd) if v["name"].startswith("Regret")]
    assert [v["kind"] for v in regret] == ["TimeSeries"]
    assert regret[0]["contents"] == ["seed_0/regret", "seed_1/regret"]
