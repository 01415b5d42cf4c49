"""Bytes of the pose recording per control step, for the three packaged robots.

    uv run python -m bench.bench_recording [--steps 20]

Runs a TiPI exploration of each robot (default parameters: 2 s steps, frames at 20 Hz), and
prints the frames per step, the raw size of a step's frames (float64 positions and
quaternions), the stored blob (int16 codes, zlib) per step, and the time taken to encode.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from experiment.explore import ExploreSettings, build_exploration
from exploration.recording import encode_frames
from sim.robots import ROBOT_NAMES


def main() -> None:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20, help="control steps per robot")
    args = parser.parse_args()
    print("robot              voxels  frames/step  raw B/step  stored B/step  encode ms/step")
    for robot in ROBOT_NAMES:
        exploration = build_exploration(ExploreSettings(robot=robot, steps=args.steps, seed=1))
        exploration.reset(seed=1)
        sizes, frames, raw, encode_s = [], [], [], 0.0
        for _ in range(args.steps):
            poses = exploration.step().poses
            assert poses is not None
            started = time.perf_counter()
            sizes.append(len(encode_frames(poses)))
            encode_s += time.perf_counter() - started
            frames.append(poses.frame_count)
            raw.append(poses.voxel_position_m.nbytes + poses.voxel_orientation.nbytes)
        exploration.body.close()
        print(
            f"{robot:18s} {poses.voxel_count:6d}  {np.mean(frames):11.1f}  {np.mean(raw):10.0f}"
            f"  {np.mean(sizes):13.0f}  {1000 * encode_s / args.steps:14.2f}"
        )


if __name__ == "__main__":
    main()
