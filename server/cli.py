"""The `voxplore` command line: the composition root, the one module that imports both the
service (`server`), the viewer (`web`) and the batch pipeline (`experiment`)."""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Sequence


def simulate(args: argparse.Namespace) -> int:
    """Run the benchmark block (or a VoxCAD file with its own thermal actuation, as written)
    for a while and print what it did."""
    from sim import advance, build_model, centre_of_mass, initial_state
    from sim.errors import RobotFileError, SimulationDiverged
    from sim.scenes import benchmark_block, benchmark_wave
    from sim.voxcad import load_robot_file, thermal_control

    if args.robot is None:
        robot, control = benchmark_block(tuple(args.shape)), benchmark_wave()
        name = f"benchmark block {args.shape[0]}x{args.shape[1]}x{args.shape[2]}"
    else:
        try:
            robot = load_robot_file(args.robot)
        except (RobotFileError, OSError) as error:
            print(f"error: {args.robot}: {error}", file=sys.stderr)
            return 1
        control, name = thermal_control(robot), f"{robot.name} (its own thermal actuation)"
    model = build_model(robot)
    state = initial_state(model)
    print(f"{name}: {model.voxel_count} voxels, {model.link_count} links, dt = {model.dt_s:.4g} s")
    start = centre_of_mass(model, state)
    started = time.perf_counter()
    try:
        for second in range(1, int(args.seconds) + 1):
            advance(model, state, control, 1.0)
            com = centre_of_mass(model, state)
            print(f"  t = {second:3d} s   centre of mass x = {com[0] * 100:+7.3f} cm")
    except SimulationDiverged as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - started
    travel = centre_of_mass(model, state)[0] - start[0]
    print(
        f"moved {travel * 100:+.2f} cm along x in {int(args.seconds)} simulated s "
        f"({wall:.2f} s wall, including compilation on a first run)"
    )
    return 0


def serve(args: argparse.Namespace) -> int:
    """Run the exploration service and the viewer until SIGTERM or Ctrl-C.

    A start that cannot succeed (an address this machine lacks, a port in use, a non-loopback
    address without a token, a bad TLS pair, invalid settings) ends at once with one line on
    stderr and exit status 2, before anything listens.
    """
    from pydantic import ValidationError

    from server.app import create_app
    from server.serve import BAD_START_EXIT_CODE, ServeError, prepare, run_service
    from server.settings import Settings
    from web.wiring import start_viewer

    overrides = {
        name: value
        for name, value in (("host", args.host), ("port", args.port), ("data_dir", args.data_dir))
        if value is not None
    }
    try:
        settings = Settings(**overrides)
        sock = prepare(settings)
    except ValidationError as error:
        problems = "; ".join(
            f"{'.'.join(str(part) for part in problem['loc']) or 'settings'}: {problem['msg']}"
            for problem in error.errors()
        )
        print(f"voxplore serve: invalid settings: {problems}", file=sys.stderr)
        return BAD_START_EXIT_CODE
    except ServeError as error:
        print(f"voxplore serve: {error}", file=sys.stderr)
        return BAD_START_EXIT_CODE
    print(f"voxplore data folder: {settings.data_dir}", flush=True)
    if settings.api_token is None:
        print(
            "no VOXPLORE_API_TOKEN set: every change is open to whoever can reach the service's "
            "port or the viewer's (both answer only this machine's names and pages)",
            flush=True,
        )
    if settings.tls_certfile is not None and settings.viewer_enabled:
        print(
            "TLS on: the viewer (no TLS of its own) listens on 127.0.0.1 only; reach it from "
            "elsewhere through a TLS reverse proxy (docs/remote.md)",
            flush=True,
        )
    app = create_app(settings, viewer=start_viewer)
    code = run_service(app, settings, sock)
    print("voxplore stopped", flush=True)
    return code


PROGRAM, DESCRIPTION = "voxplore", "Self-organised locomotion of soft voxel robots."

# The sub-commands: name, one-line help, and the function ("module:name") that adds the
# command's arguments to its parser. `main` imports only the module of the command it runs: the
# pipeline's, the rig's and the viewer's imports take seconds together (6.8 s for
# `voxplore --help` with all of them on an idle core), which no command should wait for.
COMMANDS: tuple[tuple[str, str, str], ...] = (
    (
        "simulate",
        "run the benchmark block and print its travel",
        "server.cli:add_simulate_arguments",
    ),
    (
        "explore",
        "run one TiPI exploration on the simulator into a run directory",
        "experiment.cli:add_explore_arguments",
    ),
    (
        "analyse",
        "patterns, replays, MI, figures and report of a recorded run",
        "experiment.cli:add_analyse_arguments",
    ),
    (
        "reproduce",
        "the paper's experiment: explorations over seeds, analysis, report",
        "experiment.cli:add_reproduce_arguments",
    ),
    (
        "sweep",
        "run a grid or list of explorations (each analysed, with its control)",
        "experiment.sweep_cli:add_arguments",
    ),
    ("rig", "the lab rig: check its link, or emulate one", "server.rig_cli:add_arguments"),
    (
        "remote",
        "drive a voxplore service elsewhere: status, start, stop, estop, watch (token from "
        "VOXPLORE_API_TOKEN)",
        "server.remote_cli:add_arguments",
    ),
    (
        "render",
        "a video (MP4 or GIF) of a recorded run directory or session",
        "server.render_cli:add_arguments",
    ),
    (
        "serve",
        "run the exploration service (settings also from VOXPLORE_* variables)",
        "server.cli:add_serve_arguments",
    ),
)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of `voxplore`: every sub-command, each with its arguments where
    `command` is None, else only `command`'s (the others are listed, without arguments)."""
    parser = argparse.ArgumentParser(prog=PROGRAM, description=DESCRIPTION)
    commands = parser.add_subparsers(dest="command", required=True)
    for name, text, adder in COMMANDS:
        command_parser = commands.add_parser(name, help=text)
        if command is None or command == name:
            module, function = adder.split(":")
            getattr(importlib.import_module(module), function)(command_parser)
    return parser


def add_simulate_arguments(sim_cmd: argparse.ArgumentParser) -> None:
    """The arguments of `simulate`."""
    sim_cmd.add_argument("--seconds", type=_positive_int, default=5, help="simulated seconds")
    sim_cmd.add_argument(
        "--shape", type=_positive_int, nargs=3, default=[12, 3, 2], metavar=("NX", "NY", "NZ")
    )
    sim_cmd.add_argument(
        "--robot", default=None, help="a VoxCAD .vxa/.vxc file, run with its own actuation"
    )
    sim_cmd.set_defaults(run=simulate)


def add_serve_arguments(serve_cmd: argparse.ArgumentParser) -> None:
    """The arguments of `serve`."""
    serve_cmd.add_argument(
        "--host",
        help="interface to bind (default 127.0.0.1; any other needs VOXPLORE_API_TOKEN, "
        "docs/remote.md)",
    )
    serve_cmd.add_argument("--port", type=int, help="TCP port (default 8000)")
    serve_cmd.add_argument("--data-dir", help="folder of the database (default ./data)")
    serve_cmd.set_defaults(run=serve)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{value} must be positive")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `voxplore` console script."""
    arguments = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(arguments[0] if arguments else "").parse_args(arguments)
    return args.run(args)


if __name__ == "__main__":
    raise SystemExit(main())
