"""The `explore`, `analyse` and `reproduce` sub-commands of `voxplore` (the paper's experiment).

    voxplore explore --robot inchworm --steps 200 --seed 1 [--eps-c 5 --noise 0.05 ...]
    voxplore analyse SOURCE [--service URL --robot PATH --out DIR --replays 3 --workers 2]
    voxplore reproduce [--robot inchworm --seeds 5 --steps 200 --out DIR --workers 2]
    voxplore sweep SPEC.toml [--out DIR --backend ray|pool --cpus N --address HEAD:6379]

`analyse` reads a recorded run (`exploration.records`): SOURCE is a run directory written by
`explore`, a `steps.parquet` exported by the service, or, with `--service URL`, the id of a
session on that running service (downloaded from `GET URL/sessions/{id}/steps.parquet`).

`server.cli` adds their arguments (`add_explore_arguments` and the like). Bad input ends with
a one-line ``error: ...`` on stderr and exit status 1 (2 for arguments argparse refuses), never
a traceback.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from experiment.explore import ExploreSettings
from experiment.kernels import announce_compilation, prepare_kernels
from experiment.progress import progress_bar
from experiment.replay import ReplaySettings
from experiment.robot_files import SHA256_PARAM, SOURCE_PARAM, keep_robot_file, replay_robot
from exploration.errors import ExplorationError
from exploration.loop import StepRecord
from exploration.records import RunRecord
from exploration.robots import load_robot
from sim.robots import ROBOT_NAMES

PROGRESS_WIDTH = 30
"""Characters of the progress bar."""

REPLAY_INTERVAL_S = 0.5
"""Default control interval of the replays: the crawl is quasi-static, so a 0.5 s step moves
the inchworm as far per cycle as a 2 s step (checked in every report), in a quarter of the time."""

# (option, ExplorationParameters field, type, help); the defaults are the parameters' own.
EXPLORE_OPTIONS: tuple[tuple[str, str, type, str], ...] = (
    ("--steps", "steps", int, "control steps"),
    ("--interval", "control_interval_s", float, "control interval (s)"),
    ("--amplitude", "actuation_amplitude", float, "rest-size change at |motor| = 1"),
    ("--reduction", "sensor_reduction", str, "sensor vector of a step: mean or last sample"),
    ("--jitter", "initial_jitter_m", float, "s.d. of the voxel displacement at reset (m)"),
    ("--tipi-tau", "tipi_tau", int, "TiPI time window (steps)"),
    ("--eps-c", "eps_c", float, "TiPI controller learning rate (also --epsC)"),
    ("--eps-a", "eps_a", float, "TiPI model learning rate (also --epsA)"),
    ("--sense", "sense", float, "TiPI sensitivity (anti-Hebbian factor)"),
    ("--damping", "damping", float, "TiPI cubic pull of C to 1.2·I"),
    ("--noise", "noise", float, "sensor noise strength (controller units)"),
    ("--noise-tau", "noise_tau", float, "noise colour, (0, 1], 1 = white"),
    ("--sensor-scaling", "sensor_scaling", str, "calibrated (unit rms) or fixed"),
    ("--calibration-steps", "calibration_steps", int, "random-command steps of the calibration"),
    ("--acceleration-scale", "acceleration_scale_g", float, "fixed scaling: g per controller unit"),
    ("--strain-scale", "strain_scale", float, "fixed scaling: strain per controller unit"),
    ("--start", "start", str, "initial C: neutral (TiPI's identity) or seeded_wave (a control)"),
    ("--initial-feedback", "initial_feedback", float, "gain of the initial C's diagonal"),
    ("--initial-rotation", "initial_rotation", float, "seeded_wave start: ring gain"),
)
ALIASES = {"--eps-c": ("--epsC",), "--eps-a": ("--epsA",)}
ROBOT_HELP = "a built-in robot (inchworm, legged, non-bio-inspired) or a VoxCAD .vxa/.vxc file"


def add_explore_arguments(explore_cmd: argparse.ArgumentParser) -> None:
    """The arguments of `explore` (one TiPI exploration into a run directory)."""
    explore_cmd.add_argument("--robot", default=_default("robot"), help=ROBOT_HELP)
    explore_cmd.add_argument("--seed", type=int, default=_default("seed"))
    explore_cmd.add_argument("--out", type=Path, help="run directory (default runs/ROBOT-seedN)")
    _add_explore_options(explore_cmd)
    explore_cmd.set_defaults(run=explore)


def add_analyse_arguments(analyse_cmd: argparse.ArgumentParser) -> None:
    """The arguments of `analyse` (patterns, replays, MI, figures and report of a run)."""
    analyse_cmd.add_argument(
        "source",
        help="a run directory written by `explore`, a steps.parquet exported by the service, "
        "or with --service the id of a session",
    )
    analyse_cmd.add_argument(
        "--service",
        metavar="URL",
        help="analyse session SOURCE of the service at URL (token from $VOXPLORE_API_TOKEN)",
    )
    analyse_cmd.add_argument(
        "--robot",
        type=Path,
        metavar="PATH",
        help="VoxCAD file of the run's robot for the replays, when it is not a built-in one "
        "(e.g. the file of a robot uploaded to the service)",
    )
    analyse_cmd.add_argument(
        "--out",
        type=Path,
        help="report folder (default RUN_DIR/analysis, FILE_STEM-analysis beside an exported "
        "file, or analysis-SESSION_ID with --service)",
    )
    _add_replay_options(analyse_cmd)
    analyse_cmd.set_defaults(run=analyse)


def add_reproduce_arguments(reproduce_cmd: argparse.ArgumentParser) -> None:
    """The arguments of `reproduce` (the paper's experiment over seeds)."""
    reproduce_cmd.add_argument("--robot", default=_default("robot"), help=ROBOT_HELP)
    reproduce_cmd.add_argument(
        "--seeds",
        type=seed_list,
        default=seed_list("5"),
        help="a count (5: seeds 1..5), a range (101-105) or a list (3,7,11); default 5",
    )
    reproduce_cmd.add_argument(
        "--no-controls",
        dest="controls",
        action="store_false",
        help="skip the learning-off control run of each seed",
    )
    reproduce_cmd.add_argument("--out", type=Path, help="output folder (default reproduce-ROBOT)")
    _add_explore_options(reproduce_cmd)
    _add_replay_options(reproduce_cmd)
    reproduce_cmd.set_defaults(run=reproduce_command)


def _add_explore_options(parser: argparse.ArgumentParser) -> None:
    for option, name, kind, text in EXPLORE_OPTIONS:
        default = _default(name)
        parser.add_argument(
            option,
            *ALIASES.get(option, ()),
            dest=name,
            type=_finite(kind),
            default=default,
            help=f"{text} (default {default})",
        )


def _add_replay_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--replays", type=int, default=ReplaySettings.replays)
    parser.add_argument("--measured-cycles", type=int, default=ReplaySettings.measured_cycles)
    parser.add_argument("--warmup-cycles", type=int, default=ReplaySettings.warmup_cycles)
    parser.add_argument("--mi-steps", type=int, default=ReplaySettings.mi_steps)
    parser.add_argument("--mi-surrogates", type=int, default=ReplaySettings.mi_surrogates)
    parser.add_argument(
        "--replay-interval",
        type=_finite(float),
        default=REPLAY_INTERVAL_S,
        help=f"control interval of the replays (s, default {REPLAY_INTERVAL_S})",
    )
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bars and no compile note on stderr (bars are off anyway when stderr "
        "is not a terminal)",
    )


def seed_list(text: str) -> list[int]:
    """Seeds from `--seeds`: a count N (1..N), a range A-B (both included) or a list A,B,C."""
    try:
        if "," in text:
            seeds = [int(part) for part in text.split(",")]
        elif "-" in text.strip("-"):
            first, last = (int(part) for part in text.split("-", 1))
            seeds = list(range(first, last + 1))
        else:
            seeds = list(range(1, int(text) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--seeds {text!r}: give a count (5), a range (101-105) or a list (3,7,11)"
        ) from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(
            f"--seeds {text!r} gives no seeds, a negative one or one twice: "
            "--seeds must be at least 1 seed, each ≥ 0 and distinct"
        )
    return seeds


def _default(name: str) -> Any:
    """The default of a setting: `ExploreSettings`' own, i.e. `ExplorationParameters`'."""
    return ExploreSettings.model_fields[name].default


def _finite(kind: type) -> Any:
    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a {kind.__name__}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        return value

    return parse


def _explore_settings(args: argparse.Namespace, seed: int) -> ExploreSettings:
    values = {name: getattr(args, name) for _, name, _, _ in EXPLORE_OPTIONS}
    return ExploreSettings(robot=args.robot, seed=seed, **values)


def _replay_settings(args: argparse.Namespace, settings: ExploreSettings) -> ReplaySettings:
    if args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    return ReplaySettings(
        replays=args.replays,
        measured_cycles=args.measured_cycles,
        warmup_cycles=args.warmup_cycles,
        mi_steps=args.mi_steps,
        mi_surrogates=args.mi_surrogates,
        control_interval_s=args.replay_interval,
        actuation_amplitude=settings.actuation_amplitude,
    )


class ProgressBar:
    """A one-line progress bar on stderr: step, TiPI, distance so far along x."""

    def __init__(self) -> None:
        self.started = time.perf_counter()

    def __call__(self, record: StepRecord, total: int, start_com_m: np.ndarray) -> None:
        filled = round(PROGRESS_WIDTH * record.step / total)
        distance_mm = 1e3 * (record.com_position_m[0] - start_com_m[0])
        line = (
            f"\r[{'#' * filled}{'.' * (PROGRESS_WIDTH - filled)}] step {record.step}/{total}"
            f"  TiPI {record.stats.get('tipi', math.nan):6.3f} nats"
            f"  distance {distance_mm:+7.2f} mm  {time.perf_counter() - self.started:5.0f} s"
        )
        print(line, end="\n" if record.step == total else "", file=sys.stderr, flush=True)


def validation_message(error: ValidationError) -> str:
    """A refused setting in one line: which setting, why, and the value given."""
    parts = []
    for problem in error.errors():
        where = ".".join(str(part) for part in problem["loc"]) or "settings"
        message = problem["msg"][0].lower() + problem["msg"][1:]
        parts.append(f"{where}: {message}, got {problem.get('input')!r}")
    return "; ".join(parts)


def _guarded(command: Any) -> Any:
    """Turn bad input into `error: ...` and exit status 1."""

    def run(args: argparse.Namespace) -> int:
        try:
            return command(args)
        except ValidationError as error:
            print(f"error: {validation_message(error)}", file=sys.stderr)
            return 1
        except (ValueError, OSError) as error:
            print(f"error: {error}", file=sys.stderr)
            return 1

    run.__doc__ = command.__doc__
    return run


@_guarded
def explore(args: argparse.Namespace) -> int:
    """Run one exploration and write its run directory."""
    from experiment.explore import run_exploration
    from experiment.runs import write_run

    settings = _explore_settings(args, args.seed)
    out = args.out or Path("runs") / f"{Path(settings.robot).stem}-seed{settings.seed}"
    # A robot file is copied into the run directory first and the run reads the copy, so that
    # `analyse` replays on the very robot explored (checked by the recorded SHA-256).
    kept = keep_robot_file(settings, out)
    prepare_kernels()
    with announce_compilation():  # a kernel the warm-up did not cover
        record = run_exploration(kept, progress=ProgressBar())
    if kept.robot != settings.robot:
        record = replace(record, params=record.params | {SOURCE_PARAM: settings.robot})
    write_run(out, record)
    moved = 1e3 * record.displacement_m()[-1]
    print(f"wrote {out} ({record.n_steps} steps, moved x {moved[0]:+.2f} mm, y {moved[1]:+.2f} mm)")
    return 0


@_guarded
def analyse(args: argparse.Namespace) -> int:
    """Analyse a recorded run (directory, exported file or service session): figures, report."""
    from experiment.reproduce import analyse_run

    run, default_out = _recorded_run(args.source, args.service)
    out = args.out or default_out
    if args.service is not None and args.robot is None:
        from experiment.remote import fetch_session_robot

        run = fetch_session_robot(run, args.service, out)  # an uploaded robot's file
    run_path = None if args.service is not None else Path(args.source)
    run = _with_loadable_robot(run, args.robot, run_path)
    settings = ExploreSettings.from_dict(run.params)
    prepare_kernels(quiet=args.quiet)  # before the workers fork: they inherit the kernels
    replay = _replay_settings(args, settings)
    report = analyse_run(run, replay, out, args.workers, progress_bar(args.quiet))
    _print_summary(report, out)
    return 0


def _recorded_run(source: str, service_url: str | None) -> tuple[RunRecord, Path]:
    """The run `analyse` was given and the default folder of its report."""
    if service_url is not None:
        from experiment.remote import fetch_session_run

        folder = re.sub(r"[^A-Za-z0-9_.-]", "_", source).lstrip(".")  # an id, never a path
        return fetch_session_run(service_url, source), Path(f"analysis-{folder}")
    from experiment.runs import read_run

    path = Path(source)
    run = read_run(path)
    return run, path / "analysis" if path.is_dir() else path.with_name(f"{path.stem}-analysis")


def _with_loadable_robot(
    run: RunRecord, robot_file: Path | None, run_path: Path | None
) -> RunRecord:
    """The run with a robot the replays can load, the same the run explored (`replay_robot`):
    `--robot PATH` when given, else the run directory's copy or the path it recorded."""
    recorded = str(run.params.get("robot", _default("robot")))
    if robot_file is None and recorded not in ROBOT_NAMES and SHA256_PARAM not in run.params:
        try:
            load_robot(recorded)
        except ExplorationError as error:
            raise ValueError(
                f"the run's robot {recorded!r} is not a built-in robot ({', '.join(ROBOT_NAMES)}) "
                f"and cannot be loaded ({error}); give its VoxCAD file with --robot PATH (for a "
                "robot uploaded to the service, GET /robots/{name}.vxa downloads it)"
            ) from None
    robot = replay_robot(run, run_path, robot_file)
    return run if robot == recorded else replace(run, params=run.params | {"robot": robot})


@_guarded
def reproduce_command(args: argparse.Namespace) -> int:
    """The paper's experiment over seeds 1..N."""
    from experiment.reproduce import reproduce

    settings = _explore_settings(args, seed=args.seeds[0])
    replay = _replay_settings(args, settings)
    out = args.out or Path(f"reproduce-{Path(settings.robot).stem}")
    prepare_kernels(quiet=args.quiet)  # before the workers fork: they inherit the kernels
    progress = progress_bar(args.quiet)
    report = reproduce(settings, args.seeds, replay, out, args.workers, args.controls, progress)
    _print_summary(report, out)
    return 0


def _print_summary(report: dict[str, Any], out: Path) -> None:
    for run in report["runs"]:
        print(
            f"seed {run['seed']}: {run['patterns']} patterns "
            f"(cycles {run['cycle_lengths']}), {run['travelling_patterns']} travel"
        )
    print(f"wrote {out / 'report.md'} and {out / 'report.json'} in {report['wall_time_s']:.0f} s")
