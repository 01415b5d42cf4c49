"""The `voxplore` command line: the composition root, the one module that imports both the
service (`server`), the viewer (`web`) and the batch pipeline (`experiment`)."""

from __future__ import annotations

import argparse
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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every `voxplore` sub-command."""
    from experiment.cli import add_commands as add_analysis_commands
    from server.remote_cli import add_commands as add_remote_commands
    from server.render_cli import add_commands as add_render_commands
    from server.rig_cli import add_commands as add_rig_commands

    parser = argparse.ArgumentParser(prog=PROGRAM, description=DESCRIPTION)
    commands = parser.add_subparsers(dest="command", required=True)
    sim_cmd = commands.add_parser("simulate", help="run the benchmark block and print its travel")
    sim_cmd.add_argument("--seconds", type=_positive_int, default=5, help="simulated seconds")
    sim_cmd.add_argument(
        "--shape", type=_positive_int, nargs=3, default=[12, 3, 2], metavar=("NX", "NY", "NZ")
    )
    sim_cmd.add_argument(
        "--robot", default=None, help="a VoxCAD .vxa/.vxc file, run with its own actuation"
    )
    sim_cmd.set_defaults(run=simulate)
    add_analysis_commands(commands)
    add_rig_commands(commands)
    add_remote_commands(commands)
    add_render_commands(commands)
    serve_cmd = commands.add_parser(
        "serve", help="run the exploration service (settings also from VOXPLORE_* variables)"
    )
    serve_cmd.add_argument(
        "--host",
        help="interface to bind (default 127.0.0.1; any other needs VOXPLORE_API_TOKEN, "
        "docs/remote.md)",
    )
    serve_cmd.add_argument("--port", type=int, help="TCP port (default 8000)")
    serve_cmd.add_argument("--data-dir", help="folder of the database (default ./data)")
    serve_cmd.set_defaults(run=serve)
    return parser


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{value} must be positive")
    return value


def remote_parser() -> argparse.ArgumentParser:
    """The parser of `voxplore remote …` alone. The client of a service needs none of the
    simulator, the pipeline or the viewer, whose imports take seconds (4 s for `voxplore remote
    --help` with them on an idle core, 25 s on a busy machine)."""
    from server.remote_cli import add_commands as add_remote_commands

    parser = argparse.ArgumentParser(prog=PROGRAM, description=DESCRIPTION)
    add_remote_commands(parser.add_subparsers(dest="command", required=True))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `voxplore` console script."""
    arguments = sys.argv[1:] if argv is None else list(argv)
    parser = remote_parser() if arguments[:1] == ["remote"] else build_parser()
    args = parser.parse_args(arguments)
    return args.run(args)


if __name__ == "__main__":
    raise SystemExit(main())
