"""Viewer cost: frame publish rate, cost per frame, and how much it slows the simulation.

    uv run python bench/bench_viewer.py [--repeats 5] [--quick]

For the three robots and a 5,000-voxel block (uploaded as a VoxCAD file, as a user would):

* cost per frame: interpolating a pose between two simulated frames, and publishing it to viser
  (positions, orientations, colours in one `atomic()` block), averaged over many frames;
* publish rate: scene updates the running `Viewer` sends per second (target 30) while a
  simulation loop feeds it, with a raw websocket peer connected so viser really serialises
  and sends every update (the bytes it received are printed too);
* viewer CPU: CPU time of the viewer's and viser's threads per wall second (% of one core),
  read from /proc, so it does not depend on what else loads the machine;
* slowdown: control steps per wall second of a simulation loop (`SimBody.step` + publishing a
  `Frame`, what the session worker does besides storage) with the viewer against without it:
  the median over interleaved off/on pairs of the on/off ratio; goal: under 5 %. On a machine
  that other jobs load, this figure is noisy; the CPU share is the steadier one.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import io
import os
import statistics
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser
import websockets

from server.frames import Frame, FrameBus
from server.schemas import SessionCreate
from server.sessions import SessionManager
from server.settings import Settings
from server.storage import Storage
from sim.body import BodyParams, SimBody
from sim.description import RobotDescription
from sim.robots import ROBOT_NAMES, load_robot
from sim.scenes import benchmark_block
from sim.voxcad.writer import dump_vxa
from web.playback import interpolate
from web.scene import SessionScene, robot_look
from web.viewer import Viewer

BIG_SHAPE = (25, 20, 10)
BIG_NAME = "block-5000"
COST_FRAMES = 300


@dataclass(frozen=True)
class Case:
    """One robot to measure and how to step it."""

    name: str
    description: RobotDescription
    params: BodyParams
    steps_per_run: int


def cases(quick: bool) -> list[Case]:
    """The three robots at the paper's 2 s control step, and the 5,000-voxel block at a short
    one (one 2 s step of it takes about two minutes here)."""
    small = [Case(n, load_robot(n), BodyParams(), 5 if quick else 12) for n in ROBOT_NAMES]
    big = Case(
        BIG_NAME,
        benchmark_block(BIG_SHAPE),
        BodyParams(control_interval_s=0.02, settle_s=0.02),
        4 if quick else 6,
    )
    return [*small, big]


def simulated_frames(case: Case, count: int) -> list[Frame]:
    body = SimBody(case.description, case.params)
    body.reset(seed=1)
    rng = np.random.default_rng(1)
    frames = []
    for step in range(1, count + 1):
        _, info = body.step(rng.uniform(-1, 1, body.n_motors))
        frames.append(_frame("bench", step, info))
    body.close()
    return frames


def _frame(session_id: str, step: int, info: dict) -> Frame:
    return Frame.of(
        session_id,
        step,
        info["time_s"],
        sensors=np.zeros(3),
        motors=info["motors"],
        stats={"tipi": 0.0},
        com_position_m=info["com_position_m"],
        voxel_position_m=info["voxel_position_m"],
        voxel_orientation=info["voxel_orientation"],
    )


def cost_per_frame(
    server: viser.ViserServer, case: Case, frames: list[Frame]
) -> tuple[float, float]:
    """(interpolation ms, publish ms) per frame."""
    scene = SessionScene(server, robot_look(case.description), name=f"/bench/{case.name}")
    fractions = np.linspace(0.0, 1.0, COST_FRAMES)
    started = time.perf_counter()
    poses = [interpolate(frames[0], frames[1], f) for f in fractions]
    interpolation = (time.perf_counter() - started) / COST_FRAMES
    started = time.perf_counter()
    for pose in poses:
        scene.show(pose)
    publish = (time.perf_counter() - started) / COST_FRAMES
    scene.remove()
    return interpolation * 1e3, publish * 1e3


def threads_cpu_s(excluded: set[int]) -> float:
    """CPU seconds used so far by this process's threads, except those (native ids) excluded."""
    ticks = os.sysconf("SC_CLK_TCK")
    total = 0
    for task in Path("/proc/self/task").iterdir():
        if int(task.name) in excluded:
            continue
        with contextlib.suppress(OSError):
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])  # utime, stime
    return total / ticks


class RawPeer:
    """A websocket peer of viser that reads everything sent (not a "client": no camera)."""

    def __init__(self, port: int) -> None:
        self.url = f"ws://127.0.0.1:{port}"
        self.bytes = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._read()), daemon=True)

    @property
    def native_id(self) -> int:
        """The OS id of the peer's thread (it stands for the browser: not the viewer's cost)."""
        return self._thread.native_id or -1

    def __enter__(self) -> RawPeer:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    async def _read(self) -> None:
        async with websockets.connect(
            self.url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None
        ) as socket:
            while not self._stop.is_set():
                with contextlib.suppress(TimeoutError):
                    message = await asyncio.wait_for(socket.recv(), 0.2)
                    self.bytes += len(message)


def simulation_rate(
    case: Case, bus: FrameBus, session_id: str, on_step: Callable[[int], None] | None = None
) -> float:
    """Control steps per wall second of a loop stepping the body and publishing frames."""
    body = SimBody(case.description, case.params)
    body.reset(seed=1)
    rng = np.random.default_rng(2)
    started = time.perf_counter()
    for step in range(1, case.steps_per_run + 1):
        _, info = body.step(rng.uniform(-1, 1, body.n_motors))
        bus.publish(_frame(session_id, step, info))
        if on_step is not None:
            on_step(step)
    elapsed = time.perf_counter() - started
    body.close()
    return case.steps_per_run / elapsed


class RenderCounter:
    """Scene updates per second once live playback knows the simulator's pace (two frames),
    until the run ends."""

    def __init__(self, viewer: Viewer) -> None:
        self._viewer = viewer
        self._from: tuple[float, int] | None = None
        self._to: tuple[float, int] | None = None

    def __call__(self, step: int) -> None:
        mark = (time.perf_counter(), self._viewer.frames_rendered)
        if step == 2:
            self._from = mark
        self._to = mark

    @property
    def rate(self) -> float:
        if self._from is None or self._to is None or self._to[0] <= self._from[0]:
            return float("nan")
        return (self._to[1] - self._from[1]) / (self._to[0] - self._from[0])


def measure_live(case: Case, data_dir: Path, repeats: int) -> dict[str, float]:
    """Publish rate of a running viewer and the simulation's slowdown, for one robot."""
    settings = Settings(data_dir=data_dir / case.name)
    storage = Storage(settings.database_path)
    manager = SessionManager(storage, FrameBus(), settings)
    manager.start()
    robot = case.name
    if case.name not in ROBOT_NAMES:
        storage.add_robot(robot, f"{robot}.vxa", dump_vxa(case.description).encode())
    record = manager.create(SessionCreate(robot=robot))
    simulation_rate(case, FrameBus(), "warm-up")  # compile / load the kernels first
    off, on, rates, received, cpu = [], [], [], [], []
    for _ in range(repeats):
        off.append(simulation_rate(case, FrameBus(), "off"))
        with contextlib.redirect_stdout(io.StringIO()):
            viewer = Viewer(manager, manager.bus, port=0, render_without_browser=True).start()
        with RawPeer(viewer.port) as peer:
            deadline = time.monotonic() + 30
            while viewer.session_id != record.id and time.monotonic() < deadline:
                time.sleep(0.05)
            counter = RenderCounter(viewer)
            excluded = {threading.main_thread().native_id or -1, peer.native_id}
            cpu_before, sent_before = threads_cpu_s(excluded), peer.bytes
            started = time.perf_counter()
            on.append(simulation_rate(case, manager.bus, record.id, counter))
            elapsed = time.perf_counter() - started
            received.append((peer.bytes - sent_before) / elapsed)
            cpu.append((threads_cpu_s(excluded) - cpu_before) / elapsed)
            rates.append(counter.rate)
        viewer.stop()
    manager.close()
    storage.close()
    # Each on-run against the off-run just before it, so a change of the machine's load between
    # pairs cancels; the median of those ratios.
    ratio = statistics.median(b / a for a, b in zip(off, on, strict=True))
    return {
        "steps_off": statistics.median(off),
        "steps_on": statistics.median(on),
        "slowdown_pct": 100.0 * (1.0 - ratio),
        "cpu_pct": 100.0 * statistics.median(cpu),
        "publish_rate": statistics.median(rates),
        "received_mb_s": statistics.median(received) / 1e6,
    }


def main() -> None:
    """Print the figures, one line per robot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="interleaved off/on run pairs")
    parser.add_argument("--quick", action="store_true", help="fewer steps per run")
    parser.add_argument(
        "--robots", nargs="*", help=f"only these (of {', '.join(ROBOT_NAMES)}, {BIG_NAME})"
    )
    args = parser.parse_args()
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    print(
        f"{'robot':<18} {'voxels':>6} {'interp ms':>9} {'publish ms':>10} {'frames/s':>8} "
        f"{'sent MB/s':>9} {'viewer CPU':>10} {'steps/s off':>11} {'steps/s on':>10} "
        f"{'slowdown':>8}"
    )
    with tempfile.TemporaryDirectory() as data_dir:
        for case in cases(args.quick):
            if args.robots and case.name not in args.robots:
                continue
            frames = simulated_frames(case, 2)
            interpolation_ms, publish_ms = cost_per_frame(server, case, frames)
            live = measure_live(case, Path(data_dir), args.repeats)
            print(
                f"{case.name:<18} {frames[0].voxel_position_m.shape[0]:>6} "
                f"{interpolation_ms:>9.3f} {publish_ms:>10.3f} {live['publish_rate']:>8.1f} "
                f"{live['received_mb_s']:>9.2f} {live['cpu_pct']:>9.1f}% "
                f"{live['steps_off']:>11.2f} {live['steps_on']:>10.2f} "
                f"{live['slowdown_pct']:>7.1f}%",
                flush=True,
            )
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


if __name__ == "__main__":
    main()
