"""A video of the cell (`play --video`), and a picture as each sub-action ends (`play --pictures`): offscreen MuJoCo frames from the fixed camera of
cell/camera.py at a chosen frame rate and speed-up, what each sub-agent is doing written on them,
encoded H.264 in MP4 by PyAV (FFmpeg's libraries in its wheel: no system ffmpeg).

Rendering needs an OpenGL context without a display: MUJOCO_GL=egl (cell/__init__.py). On a
software renderer (Mesa llvmpipe) a 640x480 frame takes about 0.15 s."""

import sys
import time
from collections.abc import Sequence
from pathlib import Path

import av
import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from cell.camera import CELL_VIEW
from cell.executor import Execution
from twin.errors import OutputFileError

DEFAULT_SIZE = (640, 480)
CODEC, PIXEL_FORMAT = "libx264", "yuv420p"
# x264's constant quality: 23 is its default; the cell's flat colours stay clean at it.
QUALITY_CRF = "23"
CAPTION_FONT_SIZE = 15
PROGRESS_FRAMES = 10  # a progress line every this many frames, where asked for


def frame_count(sim_time: float, fps: float, speed: float) -> int:
    """Frames of a video of `sim_time` simulated seconds: one at 0 and one every `speed / fps` s."""
    return int(np.floor(sim_time * fps / speed + 1e-9)) + 1


class CellCamera:
    """The fixed view of the cell rendered offscreen, the simulated time and what each sub-agent is
    doing written top left on a dark band."""

    def __init__(self, model: mujoco.MjModel, size: tuple[int, int] = DEFAULT_SIZE) -> None:
        width, height = size
        self._renderer = mujoco.Renderer(model, height, width)
        self._camera = CELL_VIEW.mjv_camera()
        self._font = ImageFont.load_default(size=CAPTION_FONT_SIZE)

    def picture(self, data: mujoco.MjData, lines: Sequence[str]) -> Image.Image:
        self._renderer.update_scene(data, self._camera)
        image = Image.fromarray(self._renderer.render())
        lines = [f"t = {data.time:6.2f} s", *lines]
        draw = ImageDraw.Draw(image, "RGBA")
        pitch = CAPTION_FONT_SIZE + 4
        draw.rectangle([0, 0, 300, 8 + pitch * len(lines)], fill=(0, 0, 0, 150))
        for k, line in enumerate(lines):
            draw.text((8, 4 + pitch * k), line, fill=(255, 255, 255), font=self._font)
        return image

    def close(self) -> None:
        self._renderer.close()


def doing(executions: Sequence[Execution], time: float) -> list[str]:
    """What each sub-agent is doing at `time`, of the executions given."""
    return sorted(f"{e.agent}: P{e.product} {e.sub_action}" for e in executions
                  if e.start <= time and (e.end is None or time < e.end))


class VideoRecorder:
    """Renders a frame whenever another `speed / fps` simulated seconds have passed (call `log(data)`
    every control tick) and encodes it; `follow` adds a job's executions, whose sub-actions the
    frames name while they run. With `expected_time` (the run's planned length), a progress line
    on stderr. `close()` ends the file and returns how many frames it holds."""

    def __init__(self, model: mujoco.MjModel, path: Path, fps: float, speed: float,
                 size: tuple[int, int] = DEFAULT_SIZE, expected_time: float | None = None) -> None:
        self.period, self._expected_time = speed / fps, expected_time
        self._next_time, self.frames = 0.0, 0
        self._camera = CellCamera(model, size)
        self._container = av.open(str(path), mode="w", format="mp4")
        self._stream = self._container.add_stream(CODEC, rate=round(fps) if float(fps).is_integer() else fps,
                                                  options={"crf": QUALITY_CRF})
        self._stream.width, self._stream.height, self._stream.pix_fmt = *size, PIXEL_FORMAT
        self._followed: list[Execution] = []
        self.wall_time = 0.0  # spent rendering and encoding (s)

    def follow(self, executions: Sequence[Execution]) -> None:
        self._followed.extend(executions)

    def log(self, data: mujoco.MjData) -> None:
        if data.time + 1e-9 < self._next_time:
            return
        self._next_time += self.period
        started = time.perf_counter()
        image = self._camera.picture(data, doing(self._followed, data.time))
        for packet in self._stream.encode(av.VideoFrame.from_image(image).reformat(format=PIXEL_FORMAT)):
            self._container.mux(packet)
        self.frames += 1
        self.wall_time += time.perf_counter() - started
        if self._expected_time is not None and self.frames % PROGRESS_FRAMES == 0:
            print(f"\rvideo: {self.frames} frames, simulated {data.time:.1f} s of about {self._expected_time:.1f} s "
                  f"(rendering {self.wall_time:.0f} s)", end="", file=sys.stderr, flush=True)

    def close(self) -> int:
        if self._expected_time is not None and self.frames >= PROGRESS_FRAMES:
            print(file=sys.stderr)
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()
        self._camera.close()
        return self.frames


class SubActionPictures:
    """A picture of the cell as each sub-action it follows ends (the tick it ends in), named by
    its order, product, sub-agent and sub-action, into `folder`: `log`, `follow` and `close` as
    VideoRecorder's. `written` lists the pictures with what they show."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, folder: Path,
                 size: tuple[int, int] = DEFAULT_SIZE) -> None:
        self.folder, self.written, self._data = folder, [], data
        self._camera = CellCamera(model, size)
        self._followed: list[Execution] = []
        self._shown: set[int] = set()
        self.wall_time = 0.0

    def follow(self, executions: Sequence[Execution]) -> None:
        self._followed.extend(executions)

    def log(self, data: mujoco.MjData) -> None:
        for index, execution in enumerate(self._followed):
            if execution.end is None or index in self._shown:
                continue
            self._shown.add(index)
            started = time.perf_counter()
            verdict = "done" if execution.ok else f"FAILED ({execution.cause})"
            image = self._camera.picture(data, [f"{execution.agent}: P{execution.product} {execution.sub_action} "
                                                f"{verdict}", *doing(self._followed, data.time)])
            name = (f"{len(self.written) + 1:02d}_P{execution.product}_{execution.agent}_"
                    f"{execution.sub_action}.png")
            image.save(self.folder / name)
            self.written.append((name, execution))
            self.wall_time += time.perf_counter() - started

    def close(self) -> int:
        self.log(self._data)  # the last sub-action ends in the run's last tick, after its last log
        self._camera.close()
        return len(self.written)


def check_video(path: Path, name: str, frames: int, size: tuple[int, int]) -> None:
    """The file decodes to `frames` frames of `size`, or it is reported as the output `name`'s error."""
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            decoded = sum(1 for _ in container.decode(stream))
            shape = (stream.codec_context.width, stream.codec_context.height)
    except (av.FFmpegError, IndexError) as error:
        raise OutputFileError(name, f"is not a readable video ({error})") from None
    if decoded != frames or shape != tuple(size):
        raise OutputFileError(name, f"holds {decoded} frames of {shape[0]}x{shape[1]}, "
                                    f"not the {frames} of {size[0]}x{size[1]} encoded")
