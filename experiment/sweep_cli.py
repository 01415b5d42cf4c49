"""The `sweep` sub-command of `voxplore`: a grid or list of cells on Ray or a process pool.

    voxplore sweep examples/smoke.toml [--out DIR] [--backend ray|pool] [--cpus N]
                                       [--address HOST:6379]

Re-running the same spec into the same folder skips its finished cells. Bad input (an unreadable
or invalid spec, a bad option) ends with one `error: ...` line and exit status 1.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from tqdm import tqdm

from experiment.sweep import BACKENDS, Progress, run_sweep
from experiment.sweep_spec import SweepSpecError, read_spec


def add_arguments(sweep_cmd: argparse.ArgumentParser) -> None:
    """The arguments of `sweep`."""
    sweep_cmd.add_argument("spec", type=Path, help="the sweep's TOML file (docs/sweeps.md)")
    sweep_cmd.add_argument("--out", type=Path, help="sweep folder (default sweep-NAME)")
    sweep_cmd.add_argument(
        "--backend", choices=BACKENDS, default="ray", help="ray (default) or a local process pool"
    )
    sweep_cmd.add_argument(
        "--cpus", type=int, help="workers of the local Ray or pool (default: all cores)"
    )
    sweep_cmd.add_argument(
        "--address",
        help="an existing Ray cluster (HEAD:6379, from `ray start --head`); default: a local "
        "Ray started here",
    )
    sweep_cmd.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep_cmd.set_defaults(run=sweep_command)


class ProgressBar:
    """A tqdm bar of cells: ended of total, with done / running / failed and an ETA."""

    def __init__(self, quiet: bool) -> None:
        self.bar: tqdm | None = None
        self.quiet = quiet

    def __call__(self, progress: Progress) -> None:
        if self.quiet:
            return
        if self.bar is None:
            self.bar = tqdm(total=progress.total, unit="cell", file=sys.stderr, dynamic_ncols=True)
        self.bar.n = progress.ended
        self.bar.set_postfix(
            done=progress.done,
            running=progress.running,
            diverged=progress.diverged,
            failed=progress.failed,
            refresh=False,
        )
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def sweep_command(args: argparse.Namespace) -> int:
    """Run a sweep spec; print where its table and report are."""
    try:
        spec = read_spec(args.spec)
        text = args.spec.read_text()
    except (SweepSpecError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    out = args.out or Path(f"sweep-{spec.name}")
    stop = threading.Event()
    bar = ProgressBar(args.quiet)

    def interrupted(signum: int, frame: Any) -> None:
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()  # first Ctrl-C / SIGTERM: finish the cells in flight, keep every row
        print("\nstopping after the cells in flight (again to abort)", file=sys.stderr)

    previous = {sig: signal.signal(sig, interrupted) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        result = run_sweep(
            spec, out, args.backend, args.cpus, args.address, bar, stop, spec_text=text
        )
    except (SweepSpecError, ValueError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"aborted; the cells that ended are in {out} (run again to go on)", file=sys.stderr)
        return 130
    finally:
        bar.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    p = result.progress
    print(
        f"{spec.name}: {p.done} done, {p.diverged} diverged, {p.failed} failed of {p.total} "
        f"cells ({result.executed} run now, {p.skipped} from before); wrote "
        f"{out / 'results.parquet'} and {out / 'report.md'}"
    )
    return 0 if p.state == "finished" else 1
