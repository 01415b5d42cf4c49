"""Frames per second of the headless renderer and its encoders (prints figures).

    uv run python bench/bench_render.py [--steps 20 --fps 10 --speed 1 --size 640x480]

Records a TiPI exploration of the 72-voxel inchworm (`voxplore explore`'s path, poses at 20 Hz),
then renders its video as `voxplore render` does: the frames alone (matplotlib Agg, painter's
algorithm), then MP4 (H.264) and GIF with encoding. The defaults are the case of issue 15: a
20-step run (40 s of robot time) at 10 video frames per robot second, 401 frames at 640×480.
"""

from __future__ import annotations

import argparse
import time

from experiment.explore import ExploreSettings, run_exploration
from experiment.render import RenderSettings
from experiment.run_video import VideoSource, robot_look, step_motors
from experiment.video import encode_video
from exploration.recording import decode_frames


def recorded_source(steps: int) -> VideoSource:
    """The recording of a fresh `steps`-step inchworm exploration (seed 1)."""
    record = run_exploration(ExploreSettings(robot="inchworm", seed=1, steps=steps))
    if record.poses is None:
        raise SystemExit("the exploration recorded no poses")
    frames = decode_frames(record.poses)
    return VideoSource(
        frames, robot_look("inchworm"), step_motors(record.step, record.motors), "inchworm"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--fps", type=float, default=10.0)
    parser.add_argument("--speed", type=float, default=1.0)
    parser.add_argument("--size", default="640x480")
    args = parser.parse_args()
    width, height = (int(part) for part in args.size.split("x"))
    settings = RenderSettings(width, height, args.fps, args.speed)
    source = recorded_source(args.steps)
    clip = source.clip(settings)
    print(f"{source.look.voxel_count} voxels, {clip.frame_count} frames at {width}x{height}")
    started = time.perf_counter()
    for _ in clip.frames():
        pass
    wall = time.perf_counter() - started
    print(f"{'frames only':>12}: {wall:6.1f} s  {clip.frame_count / wall:6.1f} frames/s")
    for video_format in ("mp4", "gif"):
        started = time.perf_counter()
        data = encode_video(source.clip(settings), video_format)
        wall = time.perf_counter() - started
        rate = clip.frame_count / wall
        print(f"{video_format:>12}: {wall:6.1f} s  {rate:6.1f} frames/s  {len(data) / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
