"""The paper's experiment end to end: explorations, analysis, figures, JSON + Markdown report.

    reproduce(ExploreSettings(robot="inchworm", steps=200), seeds=[1, 2, 3, 4, 5],
              replay=ReplaySettings(control_interval_s=0.5), out_dir=Path("out"), workers=2)

Every seed runs twice: TiPI learning, and its learning-off control (eps_c = eps_a = 0, the same
seed, noise and start), so the report can state what learning adds; the controls' patterns are
replayed like the learned ones. Explorations and replays
(one job per pattern and replay) run in a process pool of `workers` processes (1 = in this
process). `analyse_run` does the analysis and report of one recorded run (`analyse_run_dir`: of
a run directory written by `voxplore explore`).

When the replays use a shorter control interval than the exploration, the pattern that travels
furthest is replayed once more at the exploration's interval and both distances per cycle go
into the report (`replay_interval_check`): the inchworm's crawl is quasi-static, so they agree.
"""

from __future__ import annotations

import multiprocessing
import sys
import time
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from experiment.explore import ExploreSettings, run_exploration
from experiment.replay import ReplaySettings, replay_pattern
from experiment.report import write_report
from experiment.robot_files import copy_kept_file, keep_robot_file
from experiment.run_analysis import Mapper, RunAnalysis, analyse_runs, control_summary
from experiment.runs import RunRecord, read_run, write_run


@contextmanager
def worker_pool(workers: int) -> Iterator[Mapper]:
    """A `map` over `workers` processes (fork: children reuse the loaded numba kernels)."""
    if workers <= 1:
        yield map
        return
    context = multiprocessing.get_context("fork")
    pool: Executor = ProcessPoolExecutor(max_workers=workers, mp_context=context)
    with pool:
        yield pool.map


def reproduce(
    settings: ExploreSettings,
    seeds: list[int],
    replay: ReplaySettings,
    out_dir: Path,
    workers: int = 2,
    controls: bool = True,
) -> dict[str, Any]:
    """Run one exploration per seed, and with `controls` its learning-off control (eps_c =
    eps_a = 0, the same seed, noise and start); analyse them; write runs, figures and report."""
    started = time.perf_counter()
    # A robot file is copied into out_dir first, and every run and replay reads the copy.
    settings = keep_robot_file(settings, out_dir)
    learning = [settings.replace(seed=seed) for seed in seeds]
    control = [run.replace(eps_c=0.0, eps_a=0.0) for run in learning] if controls else []
    with worker_pool(workers) as mapper:
        runs = list(mapper(run_exploration, learning + control))
        explored = time.perf_counter()
        _log(f"explored {len(runs)} runs in {explored - started:.0f} s; replaying patterns")
        learned_runs, control_runs = runs[: len(learning)], runs[len(learning) :]
        for run, suffix in [(r, "") for r in learned_runs] + [
            (r, "-control") for r in control_runs
        ]:
            run_dir = out_dir / f"run-seed{run.params['seed']}{suffix}"
            write_run(run_dir, run)
            copy_kept_file(settings.robot, run_dir)  # `analyse RUN_DIR` finds it there
        # The controls' patterns are replayed too, so that "travelling" compares like with like.
        analysed = analyse_runs(learned_runs + control_runs, replay, mapper)
        analyses, control_analyses = analysed[: len(learned_runs)], analysed[len(learned_runs) :]
    check = replay_interval_check(analyses, settings, replay)
    extra = {
        "wall_time_s": time.perf_counter() - started,
        "exploration_wall_time_s": explored - started,
        "workers": workers,
        "check": check,
    }
    summaries = [
        control_summary(a.run) | {"travelling_patterns": sum(p.travels for p in a.patterns)}
        for a in control_analyses
    ]
    return write_report(analyses, settings, replay, out_dir, extra, summaries, control_runs)


def analyse_run_dir(
    run_dir: Path, replay: ReplaySettings, out_dir: Path, workers: int = 2
) -> dict[str, Any]:
    """Analyse one run directory (or exported `.parquet` file) and write its figures and report
    into `out_dir`."""
    return analyse_run(read_run(run_dir), replay, out_dir, workers)


def analyse_run(
    run: RunRecord, replay: ReplaySettings, out_dir: Path, workers: int = 2
) -> dict[str, Any]:
    """Analyse one recorded run and write its figures and report into `out_dir`."""
    started = time.perf_counter()
    settings = ExploreSettings.from_dict(run.params)
    with worker_pool(workers) as mapper:
        analyses = analyse_runs([run], replay, mapper)
    check = replay_interval_check(analyses, settings, replay)
    timing = {"wall_time_s": time.perf_counter() - started, "workers": workers}
    return write_report(analyses, settings, replay, out_dir, timing | {"check": check})


def replay_interval_check(
    analyses: list[RunAnalysis], settings: ExploreSettings, replay: ReplaySettings
) -> dict[str, Any] | None:
    """The furthest-travelling pattern replayed once at the exploration's interval."""
    if replay.control_interval_s == settings.control_interval_s:
        return None
    results = [p for a in analyses for p in a.patterns]
    if not results:
        return None
    furthest = max(results, key=lambda p: p.distance_per_cycle_m)
    slow = replay_pattern(
        settings.robot,
        furthest.pattern.motor_prototype,
        replay.replace(control_interval_s=settings.control_interval_s),
        seed=0,
    )
    return {
        "pattern_key": list(furthest.pattern.key),
        "replay_interval_s": replay.control_interval_s,
        "distance_per_cycle_mm": 1e3 * furthest.replays[0].distance_per_cycle_m,
        "heading_deg": furthest.replays[0].heading_deg,
        "exploration_interval_s": settings.control_interval_s,
        "distance_per_cycle_at_exploration_interval_mm": 1e3 * slow.distance_per_cycle_m,
        "heading_at_exploration_interval_deg": slow.heading_deg,
    }


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)
